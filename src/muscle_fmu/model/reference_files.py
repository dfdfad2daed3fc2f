"""validation/reference/<protocol>.csv: the converged traces the FMU is checked against."""
from __future__ import annotations

from pathlib import Path

from muscle_fmu.model import reference
from muscle_fmu.model.equations import activation_on, buffer_on, capacity_on, store_on
from muscle_fmu.model.protocols import Protocol, load_all, project_root
from muscle_fmu.model.traces import Trace

DT_OUT = 1e-4


def path_for(name: str) -> Path:
    return project_root() / "validation" / "reference" / f"{name}.csv"


def compute(proto: Protocol) -> Trace:
    """The trace; sr, fc, Ca_act and buf only where their extension is on (otherwise they are 1, 1,
    Ca and 0 throughout), so the paper's protocols' files stay as they were."""
    trace = reference.simulate(proto.settings, proto.stop_time, DT_OUT, proto.v_ext, length=proto.length)
    p = proto.params()
    for name, on in (("sr", store_on(p)), ("fc", capacity_on(p)), ("Ca_act", activation_on(p)),
                     ("buf", buffer_on(p))):
        if not on:
            del trace.data[name]
    return trace


def comment(proto: Protocol) -> str:
    sets = ", ".join(f"{k}={v:g}" for k, v in proto.settings.items()) or "defaults"
    ext = f"; v_ext steps {proto.v_ext}" if proto.v_ext else ""
    if proto.length:
        ext += f"; imposed x_in knots {list(zip(*proto.length))}"
    return (f"protocol {proto.name}: {proto.description}\n"
            f"made by `muscle-fmu reference` (muscle_fmu.model.reference.simulate, rtol {reference.RTOL:g}); "
            f"settings {sets}{ext}; output every {DT_OUT:g} s")


def write_all() -> list[Path]:
    out = []
    for proto in load_all().values():
        path = path_for(proto.name)
        path.parent.mkdir(parents=True, exist_ok=True)
        compute(proto).write_csv(path, comment(proto))    # atomic: never a half-written reference
        out.append(path)
    return out
