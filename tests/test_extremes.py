"""Extreme but legal settings: no NaN, no stall, agreement with the reference model."""
import numpy as np
import pytest

from muscle_fmu import reference
from muscle_fmu.fmu_run import simulate_fmu

CASES = [
    {"k_l": 1e-3},                                  # almost no load: the muscle shortens freely
    {"k_l": 1e9},                                   # isometric contraction
    {"pulse_width": 1e-5, "amplitude": 40.0},       # 10 us pulses need ~30 V to reach threshold
    {"pulse_width": 1e-2},
    {"frequency": 1000.0},
    {"t_0": 0.0},
    {"t_0": 1.0},
]


@pytest.mark.parametrize("settings", CASES, ids=lambda s: ",".join(f"{k}={v:g}" for k, v in s.items()))
def test_extreme_setting_agrees_with_reference(fmu_path, settings):
    t_stop = 0.6 + settings.get("t_0", 0.0)
    ref = reference.simulate(settings, t_stop)
    fmu = simulate_fmu(fmu_path, settings, t_stop, "CoSimulation", 1e-3)
    assert np.isfinite(np.column_stack([fmu[c] for c in ("f", "x", "v", "i", "Ca")])).all()
    k = np.rint(fmu.time / 1e-4).astype(int)
    assert np.abs(fmu["f"] - ref["f"][k]).max() < 1e-8
    assert np.abs(fmu["x"] - ref["x"][k]).max() < 1e-6 * max(1.0, np.abs(ref["x"]).max())


def test_isometric_contraction_reaches_f_max(fmu_path):
    me = simulate_fmu(fmu_path, {"k_l": 1e9}, 0.6, "ModelExchange")
    assert me["f"].max() == pytest.approx(0.704, abs=1e-4)
    assert np.abs(me["x"]).max() < 1e-9            # the load does not let it move


def test_dead_time_zero_in_model_exchange(fmu_path):
    ref = reference.simulate({"t_0": 0.0}, 0.6)
    me = simulate_fmu(fmu_path, {"t_0": 0.0}, 0.6, "ModelExchange")
    k = np.rint(me.time / 1e-4).astype(int)
    on = np.abs(me.time - k * 1e-4) < 1e-9
    assert np.abs(me["f"][on] - ref["f"][k[on]]).max() < 1e-4
