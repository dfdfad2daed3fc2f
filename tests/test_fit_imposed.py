"""identify and predict on trials at an imposed length (an `L` column): a synthetic
preparation made like the rat recordings (a servomotor's length, a stimulator gate of
5 ms marks at 100 Hz, isometric trains of 4 and 10 pulses at four lengths, here on both
sides of the optimum, a quick release; 2 mN force noise and 1 um length noise; a resting passive force), fitted through the command line, then a
stretch-shortening cycle it was not fitted to predicted. The truth is known: the fit
must recover the force-length and the series stiffness, and predict the cycle."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from muscle_fmu import cli
from muscle_fmu.fit import param_files

# c_0 as a resting rat's: c_0/k_s0 0.31 ms, within a 2 kHz sample (the rats' SSC trials, fitted, give
# 1.6 N.s/m: a passive stretch at 30 mm/s resists by 0.05 N); the active viscosity has a floor a_mc3
TRUTH = {"f_max": 12.0, "k_s0": 8000.0, "c_0": 2.5, "a_mc1": 4.0, "a_mc3": 0.5, "a_c2": 3.0, "alpha": 1e-15,
         "t_0": 0.006, "fl_w": 4e-3, "x_opt": -0.046, "f_pe": 0.1, "l_pe": 2.5e-3}
BASE = {"amplitude": 6.6, "s_Ca": 1000.0, "a_mc2": 0.0}
DT = 5e-4          # 2 kHz, as the rat recordings
NOISE = 2e-3       # N
LENGTH_NOISE = 1.5e-7   # m: the rat records' length noise at rest (sample std 0.14-0.18 um, GMe1 and GMe2)
FITTED = "f_max,k_s0,c_0,a_mc1,fl_w,x_opt"


def gate(t, onsets):
    return np.array([any(o <= tk < o + 5e-3 for o in onsets) for tk in t], dtype=float)


def make_trial(native, path: Path, t, length, onsets, rng):
    """A CSV with the rat files' header names: time, length (m, longer larger), stim, force."""
    from muscle_fmu.fit import trials
    # pulses on the sample grid, as the gate records them: 0.2 + 0.01 j is not always on it, and
    # the loader read such a pulse 0.5 ms late (a timing error of the generator that biased c_0)
    onsets = [round(o / DT) * DT for o in onsets]
    length = length + rng.normal(0.0, LENGTH_NOISE, len(t))     # the servomotor's, as recorded
    knots = trials.length_knots(t, length)
    steps = [s for o in onsets for s in ((o, 6.6), (o + 5e-3, 0.0))]
    f = native.run({**TRUTH, **BASE, "mechanics": 1.0, "amplitude": 0.0}, t, steps, length=knots)
    f = f + rng.normal(0.0, NOISE, len(t))
    table = np.column_stack([t, length, 8.0 * gate(t, onsets), f])
    np.savetxt(path, table, delimiter=",", header="Time [s],Lmtc [m],STIM [ ],fGM [N]", comments="")


@pytest.fixture(scope="module")
def preparation(native, tmp_path_factory):
    rng = np.random.default_rng(7)
    d = tmp_path_factory.mktemp("rat_like")
    t = np.arange(0.0, 0.8, DT)
    fit = []
    for k, L in enumerate((0.040, 0.044, 0.048, 0.052)):      # both limbs: the optimum is determined
        for n in (4, 10):
            p = d / f"isom_{k}_{n}.csv"
            make_trial(native, p, t, np.full(len(t), L), [0.2 + j * 0.01 for j in range(n)], rng)
            fit.append(p)
    release = np.where(t < 0.25, 0.046, np.where(t < 0.252, 0.046 - (t - 0.25) * 1.0, 0.044))
    p = d / "quick_release.csv"
    make_trial(native, p, t, release, [0.2 + j * 0.01 for j in range(10)], rng)
    fit.append(p)
    t2 = np.arange(0.0, 1.2, DT)
    tri = 0.044 + 2e-3 * (1.0 - np.abs(((t2 - 0.2) * 2.5) % 2.0 - 1.0)) * (t2 > 0.2)
    ssc = d / "ssc.csv"
    make_trial(native, ssc, t2, tri, [0.45 + j * 0.01 for j in range(12)], rng)
    return d, fit, ssc


COLUMNS = "time=Time [s],L=Lmtc [m],stim=STIM [ ],f=fGM [N]"


def test_identify_recovers_the_force_length_and_predicts_a_cycle(fmu_path, preparation, tmp_path, capsys):
    d, fit, ssc = preparation
    out = tmp_path / "fit.json"
    held = {n: v for n, v in TRUTH.items() if n not in FITTED.split(",")}
    sets = [a for n, v in {**BASE, **held}.items() for a in ("--set", f"{n}={v}")]
    code = cli.main(["identify", *map(str, fit), "--fmu", str(fmu_path), "--columns", COLUMNS, "--fit", FITTED,
                     "--baseline", "rest", "--no-baseline", "--out", str(out), "--workers", "1", "--quiet", *sets])
    text = capsys.readouterr().out
    assert code == 0, text
    got = param_files.read(out)
    stderr = json.loads(out.read_text())["standard_error"]
    # each within 4 reported standard errors or 0.5 % (the command's defaults at an imposed
    # length: one local search, unweighted; measured: every name within 1.4 of its SEs, c_0
    # 2.5001 +- 0.0065. The 3 % c_0 once needed came from the generator's late pulses, not noise)
    for name in FITTED.split(","):
        tol = max(4.0 * stderr[name], 5e-3 * abs(TRUTH[name]))
        assert abs(got[name] - TRUTH[name]) <= tol, (name, got[name], stderr[name])
    assert got["x_opt"] == pytest.approx(TRUTH["x_opt"], abs=1e-4)          # within 0.1 mm
    assert got["k_s0"] == pytest.approx(TRUTH["k_s0"], rel=0.02)
    assert got["mechanics"] == 1.0      # every trial at an imposed length: so is the fitted muscle
    report = tmp_path / "pred.csv"
    code = cli.main(["predict", str(out), str(ssc), "--fmu", str(fmu_path), "--columns", COLUMNS,
                     "--baseline", "rest", "--out", str(report), *sets[:6]])
    assert code == 0, capsys.readouterr()
    rows = np.genfromtxt(report, delimiter=",", names=True, dtype=None, encoding="utf-8")
    assert float(np.atleast_1d(rows["r2"])[0]) > 0.999


def test_a_length_column_without_mechanics_is_read_as_imposed(tmp_path):
    """The L column alone selects the imposed length, x_in = -L, and its knots average the
    motor's sample noise over 2.5 ms blocks; a length that does not move keeps its two ends."""
    from muscle_fmu.fit import trials
    t = np.arange(0.0, 0.1, DT)
    p = tmp_path / "t.csv"
    np.savetxt(p, np.column_stack([t, np.full(len(t), 0.04), gate(t, [0.02]), np.zeros(len(t))]), delimiter=",",
               header="time,L,stim,f", comments="")
    tr = trials.load(p)
    settings, _ = trials.stimulation(tr, {"amplitude": 6.6})
    assert settings["mechanics"] == 1.0
    assert np.allclose(tr.length[1], -0.04) and tr.length[0][0] == 0.0 and tr.length[0][-1] == t[-1]
    assert len(trials.length_knots(tr.time, tr.data["L"], tolerance=0.0)[0]) == len(t) // 5 + 2
    assert len(tr.length[0]) == 2


def test_predict_checks_an_imposed_length_trial_as_it_runs(fmu_path, native, preparation):
    """At an imposed length eq. 13 is explicit, so a_mc2 > 0 needs no bound on c_0 (the load
    spring's c_0 > a_mc1 f_max e^-2): predict accepts such a fit for trials with a length, and
    its force is the batch library's run of the same settings."""
    from muscle_fmu.fit import predict, trials
    from muscle_fmu.model.equations import ModelError
    from muscle_fmu.model.params import resolve
    _, _, ssc = preparation
    tr = trials.load(ssc, dict(kv.split("=") for kv in COLUMNS.split(",")))
    fast = {**TRUTH, **BASE, "a_mc2": 8.0, "c_0": 1.0, "a_mc3": 0.0}   # a_mc1 f_max e^-2 = 6.5 N.s/m > c_0
    with pytest.raises(ModelError, match="viscosity not monotonic"):
        resolve(fast)                                       # in the load-spring mode: refused
    pred = predict.predict(fast, [tr], fmu_path, baseline="rest")[0]
    settings, steps = trials.stimulation(tr, fast)
    t, _ = trials.resample(tr, 5e-4)
    model = native.run(settings, t, steps, length=tr.length)
    assert np.abs(pred.predicted - pred.offset - model).max() <= 1e-9
    assert np.ptp(model) > 5.0


def test_a_burst_the_muscle_did_not_answer_is_named(fmu_path, native, preparation, tmp_path):
    """A stretch-shortening trial whose stimulus channel marks a second burst (12 pulses at
    0.8 s) that the force does not answer (made without it), as GMe1 SSC PB02_2's third burst:
    identify's verdict and predict name the trial and the burst, and predict gives its figures
    with and without the trial. A trial that answers every burst is not named."""
    from muscle_fmu.fit import predict as pr, responses, trials
    rng = np.random.default_rng(9)
    t = np.arange(0.0, 1.4, DT)
    length = 0.044 + 2e-3 * (1.0 - np.abs(((t - 0.2) * 2.5) % 2.0 - 1.0)) * (t > 0.2)
    given = [0.45 + j * 0.01 for j in range(12)]
    marked = given + [0.8 + j * 0.01 for j in range(12)]
    path = tmp_path / "dropped.csv"
    make_trial(native, path, t, length, given, rng)
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    table[:, 2] = 8.0 * gate(t, marked)                  # the channel marks both bursts
    np.savetxt(path, table, delimiter=",", header="Time [s],Lmtc [m],STIM [ ],fGM [N]", comments="")
    cols = dict(kv.split("=") for kv in COLUMNS.split(","))
    dropped = trials.load(path, cols)
    _, _, ssc = preparation
    whole = trials.load(ssc, cols)
    params = {**TRUTH, **BASE}
    preds = pr.predict(params, [dropped, whole], fmu_path, {}, baseline="rest")
    assert len(preds[0].unanswered) == 1 and preds[1].unanswered == []
    said = preds[0].unanswered[0]
    assert said.startswith("dropped: burst 2 of 2 (12 pulses from 0.8 s) is not answered")
    text = pr.table(preds)
    assert "without the 1 trial(s) with a burst the muscle did not answer: 1 trials" in text and said in text
    assert responses.bursts(marked) == [given, marked[12:]]
    # identify names it too (a fit of the two trials, its budget spent at the start)
    from muscle_fmu.fit import identify
    from muscle_fmu import parallel
    config = identify.FitConfig(fitted=["f_max"], base=params, screen=0, starts=1, ding=False, workers=1,
                                progress=False, deadline=0.0, baseline="rest")
    res = identify.fit([dropped, whole], parallel.library_bytes(fmu_path), config)
    assert any(w.startswith("dropped: burst 2 of 2 (12 pulses from 0.8 s) is not answered")
               for w in res.verdict.warnings), res.verdict.warnings


def test_identify_chooses_what_the_trials_determine(preparation):
    """Without --fit: isometric trials at four lengths with a resting force that rises with
    length choose force-length and the passive force; none moves the length by 1 mm, so a_mc2
    is held; one length holds force-length; the 2 mm quick release (a moving length) chooses
    a_mc2. --set wins over a choice. Every choice and hold is said."""
    from muscle_fmu.fit import identify, lengths, trials
    cols = dict(kv.split("=") for kv in COLUMNS.split(","))
    _, fit, _ = preparation
    isometric = [trials.load(p, cols) for p in fit if p.name.startswith("isom_")]
    passive = [n for n in identify.DEFAULT_FITTED if n != "c_0"]    # no trial moves the muscle at rest
    names, floor, notes = identify.default_fitted(isometric, {"amplitude": 6.6})
    assert names == passive + ["fl_w", "x_opt", "f_pe", "l_pe"] and floor == ["c_0"]
    assert any(n.startswith("chosen: force-length") and "4 resting lengths" in n for n in notes)
    assert any(n.startswith("held: length-dependent activation (Ca_th, a_cl)") for n in notes)
    # fitted, the threshold's length dependence starts e-fold across the resting lengths (40-52 mm)
    assert lengths.starts(isometric, {**identify.defaults(), "amplitude": 6.6}, {"a_cl"}) == \
        {"a_cl": pytest.approx(1.0 / 0.012, rel=1e-3)}
    assert any(n.startswith("chosen: the passive force") for n in notes)
    assert any(n.startswith("held: the viscosity's velocity term a_mc2 and its floor a_mc3") for n in notes)
    assert any(n.startswith("held: the passive viscosity c_0 at the sampling's resolution") for n in notes)
    one = [tr for tr in isometric if tr.name.startswith("isom_1_")]
    names, floor, notes = identify.default_fitted(one, {"amplitude": 6.6})
    assert names == passive and any(n.startswith("held: force-length") for n in notes)
    every = [trials.load(p, cols) for p in fit]
    names, floor, notes = identify.default_fitted(every, {"amplitude": 6.6, "f_pe": 0.1})
    assert names[-2:] == ["a_mc2", "a_mc3"] and "f_pe" not in names and "l_pe" in names
    assert any(n.startswith("chosen: the viscosity's velocity term a_mc2") and "1 trial(s)" in n for n in notes)
    names, floor, notes = identify.default_fitted(every, {"amplitude": 6.6, "c_0": 3.0})   # --set wins
    assert "c_0" not in names and floor == []


def test_only_a_length_that_moves_the_resting_muscle_chooses_c_0():
    """lengths.rest_motion counts the length's change where the muscle rests: before the first
    pulse, from 0.1 s after a burst's last pulse (calcium has decayed) to the next burst, and not
    in the record's last 50 ms (no force sample sees a servo's return there). A 2 mm stretch at
    rest chooses c_0; the same stretch within 0.1 s of the burst, or in the last 20 ms, does not."""
    from muscle_fmu.fit import identify, lengths
    from muscle_fmu.fit.trials import Trial
    t = np.arange(0.0, 1.0, DT)
    onsets = [0.2 + 0.01 * j for j in range(10)]               # last pulse at 0.29 s
    steps = [s for o in onsets for s in ((o, 6.6), (o + 5e-3, 0.0))]

    def trial(name, a, b):                                      # x_in = -L: a 2 mm stretch from a to b
        knots = (np.array([0.0, a, b, t[-1]]), np.array([-0.044, -0.044, -0.046, -0.046]))
        return Trial(f"{name}.csv", t, {"f": np.zeros(len(t))}, v_ext_steps=steps, length=knots)

    rest, early, late = trial("rest", 0.45, 0.55), trial("early", 0.30, 0.35), trial("late", 0.985, 0.995)
    assert lengths.rest_motion(rest, {}) == pytest.approx(2e-3, rel=1e-12)
    assert lengths.rest_motion(early, {}) == 0.0 and lengths.rest_motion(late, {}) == 0.0
    names, floor, notes = identify.default_fitted([early, late], {"amplitude": 6.6})
    assert "c_0" not in names and floor == ["c_0"]
    names, floor, notes = identify.default_fitted([early, rest], {"amplitude": 6.6})
    assert "c_0" in names and floor == [] and any(n.startswith("chosen: the passive viscosity c_0: 1 trial")
                                                  for n in notes)


def test_length_knots_keep_the_movement_within_their_tolerance():
    """The knots' polyline stays within the tolerance of every block mean (checked here by
    interpolation, not by the simplification's own bookkeeping); a record at rest keeps its
    two ends, and a ramp keeps its corners."""
    from muscle_fmu.fit import trials
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 1.0, DT)
    ramp = 0.046 - 2e-3 * np.clip((t - 0.4) / 0.1, 0.0, 1.0)
    for length in (np.full(len(t), 0.046), ramp):
        noisy = length + rng.normal(0.0, LENGTH_NOISE, len(t))
        dense = trials.length_knots(t, noisy, tolerance=0.0)
        knots = trials.length_knots(t, noisy)
        assert np.abs(np.interp(dense[0], *knots) - dense[1]).max() <= trials.LENGTH_TOLERANCE
        assert len(dense[0]) == 402 and knots[0][0] == dense[0][0] and knots[0][-1] == dense[0][-1]
    assert len(trials.length_knots(t, np.full(len(t), 0.046))[0]) == 2
    corners = [np.argmin(np.abs(knots[0] - c)) for c in (0.4, 0.5)]
    assert all(abs(knots[0][k] - c) <= trials.LENGTH_KNOT_DT for k, c in zip(corners, (0.4, 0.5)))
    assert len(knots[0]) < 60      # the noise at rest is not kept: 402 block means


def test_the_fits_difference_jacobian_agrees_with_a_converged_one(fmu_path, preparation):
    """TRF's forward differences at the fit's tolerance 1e-6 (search.trf_points, trf_step), at
    the start z = 0 where every search begins, against central differences at rtol 1e-12: each
    column within 10 % (norm; measured 0.07-6 % on the rat-like trials). The step
    least_squares' relative rule gave there (1.5e-8) made columns of the integrator's noise:
    measured 0.1-1700 times the column; here at least one column is off by more than itself."""
    from muscle_fmu import parallel
    from muscle_fmu.fit import search, trials
    from muscle_fmu.fit.entries import make_entry
    from muscle_fmu.fit.problem import Problem
    from muscle_fmu.model.variables import defaults
    _, fit, _ = preparation
    names = {"time": "Time [s]", "L": "Lmtc [m]", "stim": "STIM [ ]", "f": "fGM [N]"}
    loaded = [trials.load(p, names) for p in (fit[1], fit[3], fit[-1])]   # two lengths, the quick release
    params = {**defaults(), **BASE, **{k: 1.3 * v for k, v in TRUTH.items()}, "mechanics": 1.0}
    entries = [make_entry(n, None, params[n], {}) for n in ("f_max", "c_0", "k_s0", "a_mc1", "x_opt", "t_0")]
    problem = Problem(loaded, params, entries, parallel.library_bytes(fmu_path), 5e-4, "rest")

    def residuals(z, rtol):
        problem.rtol = rtol
        return problem.residuals(z)[0]
    z = np.zeros(len(entries))
    r0 = residuals(z, 1e-6)
    lo, hi = [e.to_z(e.lo) for e in entries], [e.to_z(e.hi) for e in entries]
    points, steps = search.trf_points(z, lo, hi, search.trf_step(1e-6))
    old = []
    for k, (p, h) in enumerate(zip(points, steps)):
        e = np.zeros(len(z))
        e[k] = 1e-4
        exact = (residuals(z + e, 1e-12) - residuals(z - e, 1e-12)) / 2e-4
        column = (residuals(p, 1e-6) - r0) / h
        assert np.linalg.norm(column - exact) <= 0.1 * np.linalg.norm(exact), entries[k].name
        e[k] = np.sqrt(np.finfo(float).eps)
        old.append(np.linalg.norm((residuals(z + e, 1e-6) - r0) / e[k] - exact) / np.linalg.norm(exact))
    assert max(old) > 1.0


def test_search_defaults_follow_an_imposed_length_and_yield_to_the_user():
    """Every trial at an imposed length: baseline rest, unweighted, one local search from the
    data's start, no screen, no Ding yardstick, and a note that says so, with the general search
    to fit again with where that one fails (identify._wider); what the user gives
    wins and is not noted; isometric trials keep the general defaults, unnoted."""
    from muscle_fmu.fit import identify
    from muscle_fmu.fit.trials import Trial
    imposed = [Trial("a", "a.csv", np.zeros(3), {}, length=(np.zeros(2), np.zeros(2)))]
    isometric = [Trial("b", "b.csv", np.zeros(3), {})]
    chosen, notes = identify.search_defaults(imposed, {})
    assert chosen == {"baseline": "rest", "weights": "none", "starts": 1, "screen": 0, "ding": False,
                      "retry": {"starts": identify.DEFAULTS["starts"], "screen": identify.DEFAULTS["screen"]}}
    assert notes == ["chosen for trials at an imposed length: baseline rest, weights none, starts 1, screen 0, "
                     "ding False (docs/identification.md; give them to override)"]
    chosen, notes = identify.search_defaults(imposed, {"weights": "range", "starts": 3, "screen": None})
    assert chosen["weights"] == "range" and chosen["starts"] == 3 and "weights" not in notes[0]
    assert "retry" not in chosen           # the user's search is the one run, failed or not
    chosen, notes = identify.search_defaults(imposed + isometric, {})
    assert chosen == identify.DEFAULTS and notes == []


def test_a_failed_first_search_is_fitted_again_with_the_wider_one(monkeypatch):
    """identify: where the search chosen for imposed-length trials fails, the fit runs again with
    config.retry's search; the lower cost is kept, with both fits' time and runs, and the report
    says so; a fit that does not fail, or a search the user chose (no retry), runs once."""
    from muscle_fmu.fit import identify, trust
    calls = []

    def result(cost, status, seconds):
        v = trust.Verdict(status=status, reason="the model does not follow q (R2 -1.108 < 0.5)" if status == "failed" else "")
        return identify.FitResult(parameters={}, fitted=[], per_trial=[], offsets=[], rmse=[], r2=[], stderr={},
                                  at_bound=[], model_runs=10, seconds=seconds, cost=cost, times=[], measured=[],
                                  predicted=[], verdict=v)

    def fake(trials, library, config):
        calls.append((config.starts, config.screen))
        return result(*{1: (5e4, "failed", 1.0), 4: (7e3, "ok", 2.0)}[config.starts])
    monkeypatch.setattr(identify, "fit_any", fake)
    monkeypatch.setattr(identify.parallel, "library_bytes", lambda fmu: b"")
    retry = {"starts": 4, "screen": 256}
    res = identify.identify([], "x.fmu", identify.FitConfig(starts=1, screen=0, retry=retry, progress=False))
    assert calls == [(1, 0), (4, 256)] and res.cost == 7e3 and res.verdict.status == "ok"
    assert (res.seconds, res.model_runs) == (3.0, 20)
    assert any("the one local search from the data's start failed (the model does not follow q" in w
               and "fitted again with starts 4, screen 256: kept, cost 7000 against 5e+04" in w
               for w in res.verdict.warnings)
    calls.clear()
    res = identify.identify([], "x.fmu", identify.FitConfig(starts=1, screen=0, progress=False))
    assert calls == [(1, 0)] and res.verdict.status == "failed"


def test_the_bare_command_fits_a_muscle_at_imposed_lengths(fmu_path, preparation, tmp_path, capsys):
    """Only --columns and the settings of the synthetic muscle (its amplitude and s_Ca): the
    command chooses force-length, the passive force, a_mc2 and a_mc3 beside its default set and
    holds c_0 where its time constant is one sample (no trial moves the resting muscle), and every other name whose truth
    is inside its bounds comes back within 4 reported standard errors or 1 %; a_mc2 (truth 0,
    below its bounds) ends where its effect at the trials' top speed is below 3 % of the
    viscosity."""
    from muscle_fmu.fit import identify
    _, fit, _ = preparation
    out = tmp_path / "bare.json"
    code = cli.main(["identify", *map(str, fit), "--fmu", str(fmu_path), "--columns", COLUMNS, "--set",
                     "amplitude=6.6", "--set", "s_Ca=1000", "--out", str(out), "--workers", "1", "--quiet"])
    text = capsys.readouterr().out
    assert code == 0, text
    doc = json.loads(out.read_text())
    passive = [n for n in identify.DEFAULT_FITTED if n != "c_0"]
    assert doc["fitted"] == passive + ["fl_w", "x_opt", "f_pe", "l_pe", "a_mc2", "a_mc3"]
    assert any(w.startswith("chosen for trials at an imposed length: baseline rest") for w in doc["warnings"])
    got, se = doc["parameters"], doc["standard_error"]
    # no trial moves the muscle at rest: c_0 is held where c_0/k_s0 is one 0.5 ms sample, with the
    # quick release's k_s0 start (measured 3.31 N.s/m; 4.0 with the truth's k_s0)
    assert DT * 0.7 * TRUTH["k_s0"] <= got["c_0"] <= DT * TRUTH["k_s0"]
    # against the truth's 2.5 that moves the passive force's pair (measured -2.2 % and -0.9 %); with
    # a_mc2 at 0 the viscosity's two active terms act as one: their sum (measured 4.429 for 4.5)
    for name, rel in (("f_pe", 0.05), ("l_pe", 0.05)):
        assert got[name] == pytest.approx(TRUTH[name], rel=rel), name
    assert got["a_mc1"] + got["a_mc3"] == pytest.approx(TRUTH["a_mc1"] + TRUTH["a_mc3"], rel=0.04)
    for name, truth in TRUTH.items():
        if name in ("c_0", "f_pe", "l_pe", "a_mc1", "a_mc3"):
            continue
        if name == "alpha":            # its scaled coordinate is the recovery rate -ln(alpha)
            assert abs(math.log(got[name]) - math.log(truth)) <= max(4 * se[name] / got[name], 1e-2 * 34.5), name
            continue
        assert abs(got[name] - truth) <= max(4.0 * se[name], 1e-2 * abs(truth)), (name, got[name], se[name])
    assert got["a_mc2"] * 1.0 < 3e-2        # e^{-a_mc2 v} at the quick release's 1 m/s (2.2 % beside a_mc3)


def test_a_stretch_shortening_cycle_among_the_trials_leaves_the_starts_to_the_held_ones(fmu_path, preparation,
                                                                                      tmp_path, capsys):
    """The same bare command with the SSC trial added to the fitted set. Its burst (12 pulses)
    is the longest train and its length moves before the burst: the force-length start, the
    twitch/tetanus pair and the dead time's lag are read from the trials held at their length
    (on rat GMe1 with every 4th SSC trial added, the longest trains at one length gave no
    force-length start and the lag put t_0 on its bound, where TRF's first step was 3e-11 long:
    the fit ended at its start, every trial's R2 below 0). Every name whose truth is inside its
    bounds within 4 reported standard errors or 1 %."""
    _, fit, ssc = preparation
    out = tmp_path / "with_ssc.json"
    code = cli.main(["identify", *map(str, fit), str(ssc), "--fmu", str(fmu_path), "--columns", COLUMNS, "--set",
                     "amplitude=6.6", "--set", "s_Ca=1000", "--out", str(out), "--workers", "1", "--quiet"])
    assert code == 0, capsys.readouterr().out
    doc = json.loads(out.read_text())
    got, se = doc["parameters"], doc["standard_error"]
    for name, truth in TRUTH.items():
        if name == "alpha":
            assert abs(math.log(got[name]) - math.log(truth)) <= max(4 * se[name] / got[name], 1e-2 * 34.5), name
            continue
        assert abs(got[name] - truth) <= max(4.0 * se[name], 1e-2 * abs(truth)), (name, got[name], se[name])


def test_trf_starts_inside_its_bounds():
    """least_squares' TRF from a point on a bound moves it 1e-10 inside and its steps stay that
    short; the search starts at least 1e-3 of each finite range inside."""
    from muscle_fmu.fit.search import INSIDE, inside
    lo, hi = [0.0, -1.0, -np.inf], [1.0, 1.0, np.inf]
    z = inside([0.0, 2.0, 5.0], lo, hi)
    assert z.tolist() == [INSIDE * 1.0, 1.0 - INSIDE * 2.0, 5.0]
    assert inside([0.5, 0.0, -3.0], lo, hi).tolist() == [0.5, 0.0, -3.0]    # inside already: unchanged
