"""`muscle-fmu validate`: every protocol through the FMU (fmpy) against validation/reference.

Model Exchange with fmpy's CVode at its default tolerance (the FMU's
DefaultExperiment tolerance) and Co-Simulation at four communication steps.
Prints one table, writes overlay plots to validation/report/, and returns
non-zero on any failure.
"""
from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import fmpy
import numpy as np

from muscle_fmu import plots

from muscle_fmu.model import reference_files
from muscle_fmu.fmu.run import simulate_fmu
from muscle_fmu.model.protocols import load_all, project_root
from muscle_fmu.model.traces import Trace

LIMIT_F = 1e-4   # N
LIMIT_X = 1e-6   # m
CS_STEPS = (1e-5, 1e-4, 1e-3, 1e-2)
GRID = reference_files.DT_OUT


@dataclass
class Row:
    protocol: str
    mode: str
    step: float | None
    df: float
    dx: float
    seconds: float

    @property
    def ok(self) -> bool:
        return self.df <= LIMIT_F and self.dx <= LIMIT_X

    def line(self) -> str:
        step = "-" if self.step is None else f"{self.step:g}"
        return (f"{self.protocol:20s} {self.mode:4s} {step:>6s} {self.df:11.3e} {self.dx:11.3e} "
                f"{self.seconds:7.2f}  {'pass' if self.ok else 'FAIL'}")


HEADER = f"{'protocol':20s} {'mode':4s} {'step':>6s} {'max|df| N':>11s} {'max|dx| m':>11s} {'time s':>7s}  result"


def compare(fmu: Trace, ref: Trace, expected: int) -> tuple[float, float]:
    """Max deviations at the FMU's output times on the reference grid (ME adds event
    instants between them); `expected` of them must be there."""
    k = np.rint(fmu.time / GRID).astype(int)
    on = (np.abs(fmu.time - k * GRID) < 1e-9) & (k < len(ref.time))
    if on.sum() < expected:
        raise ValueError(f"only {on.sum()} FMU output times on the reference grid; expected {expected}")
    k = k[on]
    return (float(np.abs(fmu["f"][on] - ref["f"][k]).max()),
            float(np.abs(fmu["x"][on] - ref["x"][k]).max()))


def runs():
    yield "ME", None
    for step in CS_STEPS:
        yield "CS", step


def validate(fmu: Path, names=None, report: Path | None = None) -> list[Row]:
    report = report or project_root() / "validation" / "report"
    report.mkdir(parents=True, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        unzipped = fmpy.extract(str(fmu), unzipdir=tmp)
        for proto in load_all().values():
            if names and proto.name not in names:
                continue
            ref = Trace.read_csv(reference_files.path_for(proto.name))
            curves = {"reference": ref}
            for mode, step in runs():
                t0 = time.perf_counter()
                tr = simulate_fmu(unzipped, proto.settings, proto.stop_time,
                                  "ModelExchange" if mode == "ME" else "CoSimulation",
                                  step or 1e-4, proto.v_ext)
                df, dx = compare(tr, ref, int(round(proto.stop_time / max(step or GRID, GRID))) + 1)
                rows.append(Row(proto.name, mode, step, df, dx, time.perf_counter() - t0))
                print(rows[-1].line(), flush=True)
                if mode == "ME" or step == 1e-3:
                    curves[f"FMU {mode}" + (f" {step:g} s" if step else "")] = tr
            plots.plot_overlay(curves, report / f"{proto.name}.png", "f", f"{proto.name}: FMU vs reference")
    return rows


def main(fmu: str | None = None, names=None) -> int:
    if fmu is None:
        from muscle_fmu.fmu.build import build
        fmu = build()
    print(HEADER, flush=True)
    rows = validate(Path(fmu), names)
    failed = [r for r in rows if not r.ok]
    text = "\n".join([HEADER] + [r.line() for r in rows]) + "\n"
    (project_root() / "validation" / "report" / "validation.txt").write_text(text)
    print(f"{len(rows) - len(failed)}/{len(rows)} runs within |df| <= {LIMIT_F:g} N and |dx| <= {LIMIT_X:g} m")
    return 1 if failed else 0
