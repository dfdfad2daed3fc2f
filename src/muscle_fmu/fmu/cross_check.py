"""`muscle-fmu cross-check DIR`: the FMI Cross-Check repository layout for this exporting tool
(rules 4.1: https://github.com/modelica/fmi-cross-check, FMI-CROSS-CHECK-RULES.md).

    fmus/2.0/{cs,me}/{linux64,win64}/muscle-fmu/{version}/{model}/
        {model}.fmu  {model}_ref.csv  {model}_ref.opt  [{model}_in.csv]  ReadMe.md
    results/2.0/{cs,me}/linux64/FMPy/{fmpy version}/muscle-fmu/{version}/{model}/
        {model}_out.csv  passed  ReadMe.md

and the FMI 3.0 FMU in the same layout under fmus/3.0 and results/3.0, as far as the rules
go: they define FMI 1.0 and 2.0 only, so the platform folders are the FMI 3.0 binary
folders (x86_64-linux, x86_64-windows), and fmpy's validate_repo counts those folders but
skips them; check_fmi3_tree applies to them the two checks validate_repo applies per folder
(fmpy's validate_test_fmu and validate_cross_check_result).

The importing tool FMPy cannot set parameters from the rules' files, so every model is the
FMU's defaults plus its inputs from _in.csv: the tetanus (the defaults), the incomplete
tetanus (amplitude 4.2 V and frequency 20 Hz as constant inputs) and a tetanus under load
steps (f_load from _in.csv). The reference is the reference solver's (model/reference.py);
the results are fmpy's runs of the FMU on this machine, each checked against the reference
by fmpy's own validate_result before its `passed` is written.
"""
from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path

import fmpy
import numpy as np
from fmpy.cross_check import validate_result

from muscle_fmu import __version__, files as io
from muscle_fmu.model import reference
from muscle_fmu.model.equations import ModelError

TOOL = "muscle-fmu"
OUTPUTS = ("f", "x", "Ca")
STOP, STEP, OUT_DT, RELTOL = 0.6, 1e-4, 1e-3, 1e-6


@dataclass(frozen=True)
class CrossModel:
    name: str
    description: str
    inputs: dict = field(default_factory=dict)        # constant inputs other than the defaults
    f_load_steps: tuple = ()                          # (t, N): the load from t on


MODELS = (
    CrossModel("tetanus", "the paper's Fig. 7 left: 6.6 V pulses at 35 Hz for 0.3 s against a 100 N/m load "
               "(the FMU's defaults)"),
    CrossModel("incomplete_tetanus", "the paper's Fig. 7 right: 4.2 V pulses at 20 Hz (inputs amplitude and "
               "frequency from _in.csv)", {"amplitude": 4.2, "frequency": 20.0}),
    CrossModel("load_steps", "the tetanus under a load that steps from 0 to 0.05 N at 0.15 s and to 0.1 N at "
               "0.45 s (input f_load from _in.csv)", f_load_steps=((0.15, 0.05), (0.45, 0.1))),
)


def _input_rows(m: CrossModel) -> list[tuple]:
    """_in.csv's rows (time, inputs...): a repeated time marks a step (the rules' convention)."""
    names = list(m.inputs) + (["f_load"] if m.f_load_steps else [])
    level = {**m.inputs, "f_load": 0.0}
    rows = [(0.0, *[level[n] for n in names])]
    for t, v in m.f_load_steps:
        rows.append((t, *[level[n] for n in names]))
        level["f_load"] = v
        rows.append((t, *[level[n] for n in names]))
    rows.append((STOP, *[level[n] for n in names]))
    return [("time", *names)] + rows


def _write_csv(path: Path, header, rows) -> None:
    io.write_text(path, ",".join(header) + "\n"
                  + "".join(",".join(f"{v:.12g}" for v in row) + "\n" for row in rows))


def _reference(m: CrossModel) -> tuple[np.ndarray, dict]:
    tr = reference.simulate(m.inputs, STOP, OUT_DT, f_load_steps=m.f_load_steps)
    return tr.time, {o: tr[o] for o in OUTPUTS}


def _structured(path: Path) -> np.ndarray:
    return np.genfromtxt(path, delimiter=",", names=True, deletechars="")


def write_fmu_dir(out: Path, fmu: Path, m: CrossModel, kind: str, ref) -> Path:
    d = out / m.name
    d.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(fmu, d / f"{m.name}.fmu")
    t, cols = ref
    _write_csv(d / f"{m.name}_ref.csv", ("time", *OUTPUTS), zip(t, *(cols[o] for o in OUTPUTS)))
    io.write_text(d / f"{m.name}_ref.opt", f"StartTime,0\nStopTime,{STOP!r}\nStepSize,{STEP!r}\nRelTol,{RELTOL!r}\n")
    if m.inputs or m.f_load_steps:
        header, *rows = _input_rows(m)
        _write_csv(d / f"{m.name}_in.csv", header, rows)
    io.write_text(d / "ReadMe.md", f"# {m.name}\n\n{m.description}.\n\nExported by {TOOL} {__version__} "
                  f"({'Co-Simulation' if kind == 'cs' else 'Model Exchange'}). The reference ({m.name}_ref.csv) is "
                  "the project's reference solver (scipy solve_ivp at rtol 1e-12 between the pulse and threshold "
                  f"events), sampled every {OUT_DT:g} s. Outputs: f (force, N), x (displacement, m), Ca "
                  "(calcium, mol/L).\n")
    return d


def run_fmpy(fmu_dir: Path, m: CrossModel, kind: str) -> np.ndarray:
    """The FMU as fmpy imports it, with the .opt settings and the _in.csv inputs."""
    inputs = fmu_dir / f"{m.name}_in.csv"
    return fmpy.simulate_fmu(str(fmu_dir / f"{m.name}.fmu"), fmi_type="CoSimulation" if kind == "cs" else
                             "ModelExchange", stop_time=STOP, step_size=STEP, output_interval=OUT_DT,
                             relative_tolerance=RELTOL, output=list(OUTPUTS),
                             input=_structured(inputs) if inputs.is_file() else None)


PLATFORMS = {"2.0": ("linux64", "win64"), "3.0": ("x86_64-linux", "x86_64-windows")}   # the first runs here


def write(out: Path, fmu: Path | None, fmu3: Path | None = None, platforms=None) -> dict:
    """The tree under out for the FMI 2.0 FMU and the FMI 3.0 one (either may be None), on
    every platform each has a binary for (or only those in `platforms`); returns
    {(fmi version, kind, model): problem or None} of the fmpy results."""
    refs = {m.name: _reference(m) for m in MODELS}
    checked = {}
    for version, f in (("2.0", fmu), ("3.0", fmu3)):
        if f is not None:
            chosen = [p for p in PLATFORMS[version] if platforms is None or p in platforms]
            checked.update({(version, *k): v for k, v in _write_version(out, f, version, refs, chosen).items()})
    return checked


def _write_version(out: Path, fmu: Path, version: str, refs: dict, platforms) -> dict:
    import zipfile
    names = zipfile.ZipFile(fmu).namelist()
    checked = {}
    here = PLATFORMS[version][0]
    for kind in ("cs", "me"):
        for platform in platforms:
            if not any(n.startswith(f"binaries/{platform}/") for n in names):
                continue
            base = out / "fmus" / version / kind / platform / TOOL / __version__
            for m in MODELS:
                d = write_fmu_dir(base, fmu, m, kind, refs[m.name])
                if platform == here:
                    checked[(kind, m.name)] = _result(out, d, m, kind, version)
    if not checked:
        raise ModelError(f"{fmu}: no {here} binary to cross-check")
    return checked


def check_fmi3_tree(out: Path) -> list[str]:
    """fmpy's per-folder checks of validate_repo on fmus/3.0 and results/3.0."""
    from fmpy.cross_check.validate_vendor_repo import validate_cross_check_result, validate_test_fmu
    problems = []
    for d in sorted((out / "fmus" / "3.0").glob("*/*/*/*/*")):
        problems += validate_test_fmu(str(d))
    for d in sorted((out / "results" / "3.0").glob("*/*/*/*/*/*/*")):
        problems += validate_cross_check_result(str(d))
    return problems


def _result(out: Path, fmu_dir: Path, m: CrossModel, kind: str, version: str):
    res = run_fmpy(fmu_dir, m, kind)
    platform = PLATFORMS[version][0]
    d = out / "results" / version / kind / platform / "FMPy" / fmpy.__version__ / TOOL / __version__ / m.name
    d.mkdir(parents=True, exist_ok=True)
    _write_csv(d / f"{m.name}_out.csv", ("time", *OUTPUTS), zip(res["time"], *(res[o] for o in OUTPUTS)))
    problem = validate_result(_structured(d / f"{m.name}_out.csv"), _structured(fmu_dir / f"{m.name}_ref.csv"),
                              0.0, STOP)
    io.write_text(d / "ReadMe.md", f"# {m.name}\n\nImported by FMPy {fmpy.__version__} on {platform}.\n")
    if problem is None:
        io.write_text(d / "passed", "")
    return problem
