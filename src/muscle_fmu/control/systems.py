"""The control systems: build/controller.fmu (pythonfmu) and build/closed_loop.ssp, the muscle
and the controller as one system, and build/plan.ssp, the muscle driven by the stimulator
that plays a plan (the SSD text itself: ssp/write.py).

The SSP holds both FMUs in resources/ as components `muscle` and `controller`, the
connections controller.amplitude -> muscle.amplitude and muscle.f -> controller.f_measured,
the muscle's parameter bindings (pulses at 50 Hz for the whole run, amplitude 0 before
the controller speaks; a fit's SSV can replace or extend them), a DefaultExperiment of
0 to 1.5 s and OMSimulator's annotation with the 1e-3 s communication step (other tools
ignore foreign annotations; OMSimulator will not import the system without it).
"""
from __future__ import annotations

import hashlib
import tempfile
from pathlib import Path

from muscle_fmu import files as io
from muscle_fmu.model.equations import ModelError
from muscle_fmu.control.closed_loop import MUSCLE_BINDINGS, STEP, STOP
from muscle_fmu.ssp.write import component, system_text

CONTROLLER_SOURCE = Path(__file__).with_name("controller_fmu.py")
CONTROLLER3_SOURCE = Path(__file__).with_name("controller_fmu3.py")
PI_LAW = Path(__file__).with_name("pi_law.py")          # shipped beside either controller script
MUSCLE_PY_SOURCE = Path(__file__).with_name("muscle_py_fmu.py")


def build_python_fmu(source: Path, out: Path, project_files=(), fmi3: bool = False) -> Path:
    """pythonfmu (pythonfmu3 with fmi3) builds an FMU from a script and the project files it
    imports; written whole or not at all, and not again while they, the variable table its
    modelDescription is made from and the builder are the same (pythonfmu gives every build
    a new GUID and date, so a rebuild would change the file for nothing)."""
    import importlib
    builder = importlib.import_module("pythonfmu3" if fmi3 else "pythonfmu")
    FmuBuilder = importlib.import_module(f"{builder.__name__}.builder").FmuBuilder
    from muscle_fmu.model import variables
    key = hashlib.sha256(b"".join(Path(f).read_bytes() for f in (source, *project_files))
                         + Path(variables.__file__).read_bytes() + builder.__version__.encode()).hexdigest()
    stamp = out.parent / "gen" / f"{out.stem}.key"
    if out.is_file() and stamp.is_file() and stamp.read_text() == key:
        return out
    with tempfile.TemporaryDirectory() as tmp:
        built = FmuBuilder.build_FMU(source, dest=tmp, project_files=list(project_files))
        io.write_bytes(out, io.normalised_zip(built))
    stamp.parent.mkdir(parents=True, exist_ok=True)
    io.write_text(stamp, key)
    return out


def build_controller(out: Path) -> Path:
    """build/controller.fmu from controller_fmu.py and pi_law.py."""
    return build_python_fmu(CONTROLLER_SOURCE, out, [PI_LAW])


def build_controller3(out: Path) -> Path:
    """build/controller_fmi3.fmu, the same controller as an FMI 3.0 Co-Simulation FMU
    (pythonfmu3), from controller_fmu3.py and pi_law.py."""
    return build_python_fmu(CONTROLLER3_SOURCE, out, [PI_LAW], fmi3=True)


def ssd_text(bindings: dict[str, float]) -> str:
    """The closed loop: the muscle's pulse amplitude from the controller, its force back."""
    muscle = component("muscle", [("amplitude", "input", "V"), ("f", "output", "N"), ("Ca", "output", "mol/L")],
                        bindings)
    controller = component("controller", [("f_measured", "input", "N"), ("amplitude", "output", "V"),
                                           ("target", "output", "N")], None)
    return system_text("closed_loop", "muscle under PI force control of its pulse amplitude", [muscle, controller],
                       [("controller", "amplitude", "muscle", "amplitude"), ("muscle", "f", "controller", "f_measured")],
                       STEP, STOP)


PLAN_BINDINGS = {"amplitude": 0.0, "train_duration": 0.0}    # the muscle's generator off: v_ext drives it


def plan_ssd_text(bindings: dict[str, float], step: float, stop: float) -> str:
    """A plan in a system: the stimulator's v_ext drives the muscle's."""
    stimulator = component("stimulator", [("v_ext", "output", "V")], None)
    muscle = component("muscle", [("v_ext", "input", "V"), ("f", "output", "N"), ("Ca", "output", "mol/L")],
                        bindings)
    return system_text("plan", "the muscle driven by a planned pulse schedule (muscle-fmu plan)",
                       [stimulator, muscle], [("stimulator", "v_ext", "muscle", "v_ext")], step, stop)


def write_plan_ssp(out: Path, muscle: Path, stimulator: Path, stop: float, muscle_params: dict | None = None,
                   step: float = 2e-4) -> Path:
    """build/plan.ssp: the stimulator FMU (carrying the plan) and the muscle with its bindings."""
    bindings = {**(muscle_params or {}), **PLAN_BINDINGS}
    io.write_bytes(out, io.zip_bytes({"SystemStructure.ssd": plan_ssd_text(bindings, step, stop).encode(),
                                      "resources/stimulator.fmu": Path(stimulator).read_bytes(),
                                      "resources/muscle.fmu": Path(muscle).read_bytes()}))
    return out


def write_ssp(out: Path, muscle: Path, controller: Path, muscle_params: dict | None = None) -> Path:
    """The SSP, with the muscle's bindings plus `muscle_params` (e.g. a fit's parameters)."""
    bindings = {**(muscle_params or {}), **MUSCLE_BINDINGS}
    for path in (muscle, controller):
        if not Path(path).is_file():
            raise ModelError(f"{path}: no such FMU for the system")
    io.write_bytes(out, io.zip_bytes({"SystemStructure.ssd": ssd_text(bindings).encode(),
                                      "resources/muscle.fmu": Path(muscle).read_bytes(),
                                      "resources/controller.fmu": Path(controller).read_bytes()}))
    return out


def build_system(build_dir: Path, muscle: Path) -> tuple[Path, Path]:
    """build/controller.fmu and build/closed_loop.ssp beside the muscle's FMU, their native
    twins build/controller_native.fmu and build/closed_loop_native.ssp, the controller as an
    FMI 3.0 FMU (build/controller_fmi3.fmu: no SSP, the masters here import FMI 2.0 only), and
    build/stimulator.fmu (with no pulses: `muscle-fmu plan` writes one with its plan)."""
    from muscle_fmu.control.native_controller import build_native_controller
    from muscle_fmu.control.stimulator import build_stimulator
    with io.build_lock(build_dir):
        build_stimulator(build_dir / "stimulator.fmu")
        build_python_fmu(MUSCLE_PY_SOURCE, build_dir / "muscle_py.fmu")
        controller = build_controller(build_dir / "controller.fmu")
        build_controller3(build_dir / "controller_fmi3.fmu")
        native = build_native_controller(build_dir / "controller_native.fmu", controller)
        write_ssp(build_dir / "closed_loop_native.ssp", muscle, native)
        return controller, write_ssp(build_dir / "closed_loop.ssp", muscle, controller)
