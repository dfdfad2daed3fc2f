"""muscle-fmu plan (issue 15): pulse schedules planned for a force target. Checks with known
answers (targets the model made from known amplitudes or widths), the issue's tracking
checks on the default muscle (pulse-period means against the target's, relative to its
range), the fatigue hold, an unreachable target refused with where and by how much, and
the plan played by the FMU in fmpy giving the planner's force."""
import json

import numpy as np
import pytest

from muscle_fmu import cli, parallel
from muscle_fmu.fmu.native import NativeModel
from muscle_fmu.fmu.run import simulate_fmu
from muscle_fmu.model.equations import ModelError
from muscle_fmu.control import schedule
from muscle_fmu.plan import planner, targets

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


def _period_errors(t, force, target, period=0.02):
    """Per whole pulse period from t = 0: |mean force - mean target| / the target's range, and
    the periods' start times."""
    k = np.floor((t - 1e-12) / period).astype(int)
    counts = np.bincount(k)
    err = np.abs(np.bincount(k, force) - np.bincount(k, target)) / counts / np.ptp(target)
    whole = counts == round(period / (t[1] - t[0]))
    return err[whole], (np.arange(len(counts)) * period)[whole]


def _away_from(starts, jumps, before=0.04, after=0.06, period=0.02):
    """Periods that do not overlap [jump - before, jump + after] of any jump of the target:
    no pulse acts before t_0 and the force rises from 0.2 to 0.4 N in about 50 ms at best."""
    return np.all([(starts + period <= j - before) | (starts >= j + after) for j in jumps], axis=0)


@pytest.mark.parametrize("spec, jumps, limit", [
    ("ramp:0.4:0.5@0.0", [0.0], 0.02),                         # the issue's: from 50 ms on (t_0 = 21.5 ms)
    ("sine:0.3:0.1:1@0.1", [0.1], 0.03),                       # the sine starts with a jump 0 -> 0.3 N
    ("table:0.1=0.2,0.6=0.2,0.6001=0.4,1.5=0.4", [0.1, 0.6], 0.02)])
def test_the_issues_targets_are_tracked(library, spec, jumps, limit):
    """On the default muscle, to 1.5 s, pulse-period means: the ramp within 2 % of the range
    after the first 50 ms (whole periods from 60 ms; measured 1.33 % at 60-80 ms, then <=
    0.55 %), the sine within 3 % and the two-level step within 2 % away from the jumps
    (measured 1.74 % and 1.16 %; next to a jump 13-20 %, which the reach check allows: it
    averages over 50 ms)."""
    t = _times(1.5)
    target = targets.sampled(spec, t)
    res = planner.plan(target, t, {}, library, planner.PlanConfig(workers=2))
    err, starts = _period_errors(t, res.force, target)
    keep = _away_from(starts, jumps, before=0.0 if spec.startswith("ramp") else 0.04)
    print(f"{spec}: worst period error {100 * err[keep].max():.2f} %; RMSE {res.rmse:.3g} N; {res.seconds:.1f} s")
    assert err[keep].max() <= limit


def test_a_hold_under_fatigue_stays_within_3_percent(fmu_path, library, tmp_path):
    """The issue's check: the SR store on (k_sr 0.05 L/mol, tau_sr 1 s), 0.35 N held from 0.1 s
    to 3 s. A constant 50 Hz train that starts at the level (interpolated between 3.6 and
    3.8 V) sags by more than 10 % as the store drains; the plan stays within 3 % (measured
    0.8 %) away from the jump, and its amplitudes rise to make up for the store."""
    t = _times(3.0)
    fat = {"k_sr": 0.05, "tau_sr": 1.0}
    target = targets.sampled("step:0.35@0.1", t)
    res = planner.plan(target, t, fat, library, planner.PlanConfig(workers=2, solver="slsqp"))  # 12 s, least-squares 21 s
    err, starts = _period_errors(t, res.force, target)
    assert err[starts >= 0.16].max() <= 0.03
    nm = NativeModel(fmu_path)
    means = []
    for a in (3.6, 3.8):
        f = nm.run({**fat, "amplitude": a, "frequency": 50.0, "train_duration": 3.0}, t) - res.rest
        means.append(np.bincount(np.floor((t - 1e-12) / 0.02).astype(int), f) / 20.0)
    level_at = [np.interp(0.35, [m[10:30].max() for m in means], [3.6, 3.8])]
    constant = means[0] + (means[1] - means[0]) * (level_at[0] - 3.6) / 0.2
    loss = 1.0 - constant[145:150].mean() / 0.35
    print(f"fatigue: constant {level_at[0]:.3f} V loses {100 * loss:.1f} %; the plan's worst period "
          f"{100 * err[starts >= 0.16].max():.2f} %; amplitudes {res.schedule.amplitudes[5]:.3f} -> "
          f"{res.schedule.amplitudes[-5]:.3f} V; {res.seconds:.1f} s")
    assert loss > 0.10
    assert res.schedule.amplitudes[-5] > res.schedule.amplitudes[5] + 0.05
    assert res.fatigue["sr"][-1] < 0.8                      # the store did drain
    from muscle_fmu.plan import report
    report.plot(res, tmp_path / "plan.png")                  # with the store's panel
    assert (tmp_path / "plan.png").stat().st_size > 20_000


def test_a_target_made_from_known_widths_gives_them_back(fmu_path, library):
    """--vary width at a fixed 4 V: the target is the model's own train with widths 215 us
    then 290 us (the charges of 3.7 and 3.9 V pulses 0.4 ms wide, where the force is sensitive
    to them); the planner finds them within 1 % and the force within 1e-4 N."""
    t = _times(0.5)
    truth = np.where(np.arange(25) / 50.0 < 0.24, 2.15e-4, 2.9e-4)
    known = schedule.Schedule(np.arange(25) / 50.0, truth, np.full(25, 4.0))
    nm = NativeModel(fmu_path)
    target = nm.run({"amplitude": 0.0, "train_duration": 0.0}, t, known.v_ext_steps())
    rest = nm.run({"amplitude": 0.0}, t[:1])[0]
    res = planner.plan(target - rest, t, {}, library, planner.PlanConfig(workers=2, vary=("width",), level=4.0))
    w = res.schedule.widths
    sensitive = res.schedule.onsets + 0.0215 + 0.05 < t[-1]
    truth = truth[:len(w)]                          # the last pulse would act after the end
    assert len(w) == 24 and (np.abs(w - truth) <= 0.01 * truth)[sensitive].all(), (w, truth)
    assert np.abs(res.force + rest - target).max() <= 1e-4


def test_timing_plans_respect_the_interval_limits(library):
    """--vary amplitude,timing on a 0.35 s step: the onsets move (not a 50 Hz grid any more),
    every onset interval is at least 1/max_frequency and every off time at least the minimum
    interval, and the tracking is no worse than amplitudes alone on the grid."""
    t = _times(0.35)
    target = targets.sampled("step:0.3@0.1", t)
    grid = planner.plan(target, t, {}, library, planner.PlanConfig(workers=2))
    cfg = planner.PlanConfig(workers=2, vary=("amplitude", "timing"), max_frequency=80.0, min_interval=2e-3)
    res = planner.plan(target, t, {}, library, cfg)
    gaps = np.diff(res.schedule.onsets)
    assert gaps.min() >= 1 / 80.0 - 1e-9
    assert (gaps - res.schedule.widths[:-1]).min() >= 2e-3 - 1e-9
    assert np.abs(gaps - 0.02).max() > 1e-4
    assert res.cost <= grid.cost * 1.001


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


def test_every_solver_reaches_the_same_plan(library):
    """least-squares (the default here), SLSQP and Ipopt (through CasADi) on one 0.3 s step:
    each cost within 2 % of the lowest (measured within 5e-4). trust-constr is left out: it
    ends 64 % above them here (docs/planning.md); the speed comparison is
    benchmarks/bench_plan.py."""
    pytest.importorskip("casadi")
    t = _times(0.3)
    target = targets.sampled("step:0.3@0.1", t)
    costs = {s: planner.plan(target, t, {}, library, planner.PlanConfig(workers=1, solver=s)).cost
             for s in ("least-squares", "slsqp", "ipopt")}
    print(costs)
    assert max(costs.values()) <= 1.02 * min(costs.values()), costs
