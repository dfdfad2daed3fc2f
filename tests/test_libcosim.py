"""A second, independent importer: libcosim (Open Simulation Platform) via libcosimpy."""
import numpy as np
import pytest

from muscle_fmu.model import protocols
from muscle_fmu.fmu.run import simulate_fmu
from muscle_fmu.model.variables import VALUE_REFERENCE as VR

libcosim = pytest.importorskip("libcosimpy.CosimExecution")
from libcosimpy.CosimEnums import CosimVariableType  # noqa: E402
from libcosimpy.CosimObserver import CosimObserver  # noqa: E402
from libcosimpy.CosimSlave import CosimLocalSlave  # noqa: E402

from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: E402

log_output_level(CosimLogLevel.WARNING)
STEP_NS = 100_000      # 1e-4 s


def run_libcosim(fmu_path, settings, t_stop):
    ex = libcosim.CosimExecution.from_step_size(STEP_NS)
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=str(fmu_path), instance_name="muscle"))
    for name, value in settings.items():
        ex.real_initial_value(idx, VR[name], float(value))
    obs = CosimObserver.create_time_series(buffer_size=10_000)
    ex.add_observer(obs)
    for name in ("f", "x"):
        obs.start_time_series(idx, VR[name], CosimVariableType.REAL)
    n = int(round(t_stop * 1e9 / STEP_NS))
    assert ex.simulate_until(n * STEP_NS)
    out = {}
    for name in ("f", "x"):
        times, steps, values = obs.time_series_real_samples(idx, VR[name], from_step=1, sample_count=n)
        out["time"], out[name] = np.array(times) * 1e-9, np.array(values)
    return out


@pytest.mark.parametrize("name", ["tetanus", "incomplete_tetanus"])
def test_libcosim_equals_fmpy(fmu_path, name):
    proto = protocols.get(name)
    osp = run_libcosim(fmu_path, proto.settings, proto.stop_time)
    # libcosim sets no tolerance: the FMU's own (1e-9); fmpy asks 1e-8, i.e. 1e-9 inside
    fmpy_run = simulate_fmu(fmu_path, proto.settings, proto.stop_time, "CoSimulation", 1e-4,
                            relative_tolerance=1e-8)
    k = np.rint(osp["time"] / 1e-4).astype(int)
    assert len(k) == 6000 and k[0] == 1 and k[-1] == 6000
    assert np.abs(osp["f"] - fmpy_run["f"][k]).max() <= 1e-9     # measured 4e-14 / 1e-13 N
    assert np.abs(osp["x"] - fmpy_run["x"][k]).max() <= 1e-11
    assert osp["f"].max() > (0.69 if name == "tetanus" else 0.42)
