"""Extreme but legal settings: no NaN, no stall, agreement with the reference model."""
import numpy as np
import pytest

from muscle_fmu.model import reference
from muscle_fmu.fmu.run import simulate_fmu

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
    fmu = simulate_fmu(fmu_path, settings, t_stop, "CoSimulation", 1e-3, relative_tolerance=1e-8)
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


def test_late_start_times_give_the_same_twitch(unzipped):
    """Far from t = 0 a time step is coarse in absolute terms (ulp(1e3 s) = 1.1e-13 s):
    a threshold crossing closer than that to a piece start once made fmi2DoStep spin
    (first at t0 = 1030 s). 301 start times from 1000 to 4000 s must all run and agree."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).parent))
    from fmu_util import open_fmu, run_cs, start
    base = open_fmu(unzipped, name="t0")
    start(base, {"train_duration": 0.001})
    a = np.array(run_cs(base, 0.3, 1e-3))
    late = open_fmu(unzipped, name="late")
    for t0 in np.linspace(1000.0, 4000.0, 301):
        late.reset()
        start(late, {"train_duration": 0.001, "train_start": float(t0)}, t0=float(t0))
        b = np.array(run_cs(late, float(t0) + 0.3, 1e-3, t0=float(t0)))   # raises on fmi2Discard
        assert np.abs(a - b).max() < 1e-6, t0
