"""Running an SSP: libcosim's master (libcosim_series) and fmpy's, started from the system's
initial state (simulate_fmpy).

fmpy's own simulate_ssp starts every connector at 0: in its first step each input is 0, not
the output it is connected to (the actuator's structure got no force from the muscle and the
muscle saw x_in = v_in = 0, so with x_start != 0 its end jumped; fmpy and libcosim differed by
5.2e-7 m and 1.3e-4 N for this alone). simulate_fmpy is the same Jacobi loop, with fmpy's own
SSD reader, instances and step function, but the connectors start at the components' outputs
after initialisation, as libcosim's do.
"""
from __future__ import annotations

import shutil
import tempfile
from types import SimpleNamespace

import numpy as np
from fmpy import extract, read_model_description


def parameter_set(values: dict):
    """fmpy's SSP master takes a parameter set object: names with the component's path."""
    return SimpleNamespace(parameters=[SimpleNamespace(name=k, value=v) for k, v in values.items()])


def simulate_fmpy(ssp, stop: float, step: float, values: dict) -> np.ndarray:
    """fmpy's fixed-step master (fmpy.ssp.simulation's parts) on `ssp` with the parameter
    `values` ({"muscle.k_s0": ...}), its connectors started from the outputs after
    initialisation: rows of (time, every connector) with the values after each step under the
    step's start time, as fmpy's simulate_ssp gives them."""
    from fmpy.ssp import simulation as fs
    ssd = fs.read_ssd(str(ssp))
    fs.add_path(ssd.system)
    components, connectors = fs.find_components(ssd.system), fs.find_connectors(ssd.system)
    connections = fs.get_connections(ssd.system)
    unzipped = extract(str(ssp))
    try:
        for c in components:
            fs.instantiate_fmu(c, unzipped, 0.0, stop, parameter_set(values))
        for c in components:        # the outputs after initialisation start their connections
            for k in c.connectors:
                if k.kind == "output":
                    k.value = fs.get_value(c, k.name)
        for a, b in connections:
            b.value = a.value
        rows, time = [], 0.0
        while time < stop:
            for c in components:
                fs.do_step(c, time, step)
            for a, b in connections:
                b.value = a.value
            rows.append((time, *(k.value for k in connectors)))
            time += step
        for c in components:
            fs.free_fmu(c)
    finally:
        shutil.rmtree(unzipped, ignore_errors=True)
    return np.array(rows, dtype=[("time", float)] + [(k.path, float) for k in connectors])


def libcosim_series(ssp, components, watched, stop, h, initial: dict | None = None):
    """libcosimpy's CosimExecution on an SSP: the `watched` (component, variable) Reals after
    every step, their times, and whether it reached the stop time (the observer keeps every
    completed step, also after a failure); `initial`: {component: {variable: value}}."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    step_ns = int(round(h * 1e9))
    n = int(round(stop / h))
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=step_ns)
    vrs, types = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in components:
            md = read_model_description(_extracted(ssp, name, tmp), validate=False)
            vrs[name] = {v.name: v.valueReference for v in md.modelVariables}
            types[name] = {v.name: v.type for v in md.modelVariables}
    idx = {name: ex.slave_index_from_instance_name(name) for name in vrs}
    for comp, values in (initial or {}).items():
        for name, value in values.items():
            vr, kind = vrs[comp][name], types[comp][name]
            if kind == "Integer":
                ex.integer_initial_value(idx[comp], vr, int(value))
            elif kind == "String":
                ex.string_initial_value(idx[comp], vr, str(value))
            else:
                ex.real_initial_value(idx[comp], vr, float(value))
    obs = CosimObserver.create_time_series(buffer_size=n + 10)
    ex.add_observer(obs)
    for comp, var in watched:
        obs.start_time_series(idx[comp], vrs[comp][var], CosimVariableType.REAL)
    finished = ex.simulate_until(n * step_ns)
    cols = []
    for comp, var in watched:
        times, _, values = obs.time_series_real_samples(idx[comp], vrs[comp][var], from_step=1, sample_count=n)
        cols.append(np.array(values))
    k = min(len(times), *(len(c) for c in cols))
    return np.array(times[:k]) * 1e-9, [c[:k] for c in cols], finished


def _extracted(ssp, component: str, tmp: str) -> str:
    """The component's FMU, extracted from the SSP into tmp (to read its value references)."""
    import zipfile
    out = f"{tmp}/{component}.fmu"
    with zipfile.ZipFile(ssp) as z, open(out, "wb") as fh:
        fh.write(z.read(f"resources/{component}.fmu"))
    return out
