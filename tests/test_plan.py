"""muscle-fmu plan (issue 15, first part): pulse amplitudes planned for a force target.
Checks with known answers (a target the model made from known amplitudes), tracking on
the default muscle, an unreachable target refused with where and by how much, and the
plan played by the FMU in fmpy giving the planner's force."""
import json

import numpy as np
import pytest

from muscle_fmu import cli, parallel
from muscle_fmu.fmu.native import NativeModel
from muscle_fmu.fmu.run import simulate_fmu
from muscle_fmu.model.equations import ModelError
from muscle_fmu.plan import planner, schedule, targets

DT = 1e-3


@pytest.fixture(scope="module")
def library(fmu_path):
    return parallel.library_bytes(fmu_path)


def _times(stop):
    return np.arange(1, int(round(stop / DT)) + 1) * DT


def test_a_target_made_from_known_amplitudes_gives_them_back(fmu_path, library):
    """The target is the pulse generator's own train (3.7 V for 0.3 s, then 3.9 V, where the
    force is sensitive to amplitude: +1 % moves it by 3-17 mN; above about 4.5 V calcium
    saturates and the amplitude has no effect to find); the planner finds those amplitudes
    within 1 % and the force within 1e-4 N."""
    t = _times(0.6)
    nm = NativeModel(fmu_path)
    first = nm.run({"amplitude": 3.7, "frequency": 50.0, "train_duration": 0.3}, t)
    # the second level as the generator would give it: amplitude read at each onset
    steps = [(k / 50.0, 3.7 if k / 50.0 < 0.3 else 3.9) for k in range(30)]
    target = nm.run({"amplitude": 0.0, "train_duration": 0.0}, t,
                    [s for t0, a in steps for s in ((t0, a), (t0 + 4e-4, 0.0))])
    assert np.abs(target[t < 0.3] - first[t < 0.3]).max() <= 1e-9     # the two ways agree where they overlap
    rest = nm.run({"amplitude": 0.0}, t[:1])[0]             # targets are above the resting tension
    res = planner.plan(target - rest, t, {}, library, planner.PlanConfig(workers=2))
    a = res.schedule.amplitudes
    truth = np.array([v for _, v in steps[:len(a)]])
    sensitive = res.schedule.onsets + 0.0215 + 0.05 < t[-1]     # pulses with 50 ms of force before the end
    assert (np.abs(a - truth) <= 0.01 * truth)[sensitive].all(), (a, truth)
    assert np.abs(res.force + rest - target).max() <= 1e-4


def test_a_ramp_and_hold_is_tracked(library):
    """0 -> 0.4 N over 0.3 s, held to 0.6 s, on the default muscle: each pulse period's mean
    force against the period's mean target, relative to the target's range. Measured: 3.5,
    10.2, 3.0 % in the first three periods (no pulse acts before t_0 = 21.5 ms; the 40-60 ms
    period straddles the issue's 50 ms), 0.54 % at 60-80 ms, <= 0.18 % from 80 ms on; on the
    issue's 1.5 s ramp (0.5 s rise) 2.4 % at 60-80 ms, then <= 0.3 %."""
    t = _times(0.6)
    target = targets.sampled("ramp:0.4:0.3@0.0", t)
    res = planner.plan(target, t, {}, library, planner.PlanConfig(workers=2))
    period = 1 / 50.0
    k = np.floor((t - 1e-12) / period).astype(int)
    counts = np.bincount(k)
    err = np.abs(np.bincount(k, res.force) - np.bincount(k, target)) / counts / 0.4
    whole = counts == round(period / DT)
    start = np.arange(len(counts)) * period
    print(f"ramp: period-mean errors {np.round(100 * err[:6], 2)} %; RMSE {res.rmse:.3g} N; {res.seconds:.1f} s")
    assert err[whole & (start >= 0.06)].max() <= 0.03
    assert err[whole & (start >= 0.08)].max() <= 0.005


def test_an_unreachable_target_says_where_and_by_how_much(library, fmu_path, capsys):
    t = _times(0.5)
    with pytest.raises(planner.OutOfReach, match=r"target out of reach: at t = .* it is 1 N, but every pulse at the "
                                                  r"10 V limit gives 0\.\d+ N \(short by 0\.\d+ N\)"):
        planner.plan(targets.sampled("step:1.0@0.1", t), t, {}, library)
    assert cli.main(["plan", "step:1.0@0.1", "--stop-time", "0.5", "--fmu", str(fmu_path)]) == 3
    assert "target out of reach" in capsys.readouterr().err


def test_the_plan_played_by_the_fmu_in_fmpy_gives_the_planned_force(fmu_path, tmp_path):
    """plan.csv as the FMU's v_ext input (amplitude 0) in fmpy Co-Simulation: the force equals
    the planner's within 1e-6 N."""
    out, js = tmp_path / "plan.csv", tmp_path / "plan.json"
    assert cli.main(["plan", "step:0.3@0.1", "--stop-time", "0.5", "--fmu", str(fmu_path), "--out", str(out),
                     "--json", str(js), "--plot", str(tmp_path / "plan.png")]) == 0
    s = schedule.read_csv(out)
    summary = json.loads(js.read_text())
    assert summary["pulses"] == len(s.onsets) and summary["tracking_rmse_N"] > 0.0
    tr = simulate_fmu(fmu_path, {"amplitude": 0.0, "train_duration": 0.0}, 0.5, step=DT, v_ext_steps=s.v_ext_steps())
    t = _times(0.5)
    planned = NativeModel(fmu_path).run({"amplitude": 0.0, "train_duration": 0.0}, t, s.v_ext_steps())
    assert abs(np.sqrt(np.mean((planned - planned[0] - targets.sampled("step:0.3@0.1", t)) ** 2))
               - summary["tracking_rmse_N"]) <= 1e-9          # the planner's force is this one, above rest
    on = np.isin(np.round(tr["time"], 9), np.round(t, 9))
    assert np.abs(tr["f"][on] - planned).max() <= 1e-6
    assert (tmp_path / "plan.png").stat().st_size > 10_000


def test_a_bad_schedule_is_refused_with_its_row():
    bad = schedule.Schedule(np.array([0.0, 0.0001]), np.array([4e-4, 4e-4]), np.array([5.0, 5.0]))
    with pytest.raises(ModelError, match=r"schedule row 2: onset 0.0001 s before the previous pulse ends"):
        bad.check()
    with pytest.raises(ModelError, match=r"schedule row 1: amplitude 2000 V"):
        schedule.Schedule(np.array([0.0]), np.array([4e-4]), np.array([2000.0])).check()
