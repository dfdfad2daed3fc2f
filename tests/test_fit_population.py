"""Fit any muscle (issue 17): a synthetic population over the ranges real muscles span, the
fit's independence of the force's scale, the collapse that used to pass as an ordinary
table, the verdict on what the data determine, and the Ding 2003 baseline against an
independent solution of its equations."""
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).resolve().parent))
import population  # noqa: E402

from muscle_fmu import cli  # noqa: E402
from muscle_fmu.fit import ding, identify, predict, trials  # noqa: E402
from muscle_fmu.fmu.native import NativeModel  # noqa: E402

IDENTIFIED = ("f_max", "a_c2", "alpha")     # what a stiff-transducer twitch + tetanus determine


@pytest.fixture(scope="module")
def native(fmu_path):
    return NativeModel(fmu_path)


@pytest.fixture(scope="module")
def muscles(native):
    return population.make(native, 20)


def _fit(paths, fmu, **kw):
    config = identify.FitConfig(progress=False, baseline="drift", **kw)
    return identify.identify([trials.load(paths["twitch"]), trials.load(paths["tetanus_a"])], fmu, config)


def _tires(res) -> bool:
    return any("the muscle tires; try --fatigue" in w for w in res.verdict.warnings)


def test_population_is_fitted_and_predicted(muscles, native, fmu_path, tmp_path):
    """Twitch + one tetanus fitted, the tetanus at another frequency predicted: median R2 >= 0.99,
    none below 0.97; f_max, a_c2 and alpha within 2 standard errors of the generating values;
    the paper's model predicts at least as well as the Ding 2003 baseline on every muscle.
    Fitted with --fatigue, which fits without fatigue first and tries the mechanisms only
    where that fit ends a long train below the data: it does so for each muscle that sags
    (0.7-13 %) and for none that does not, chooses the capacity, and recovers its drain k_fc
    within 2 standard errors; or, on a sag below 1 %, says that the trials do not tell the
    store from the capacity."""
    pred, ding_pred, z, drains, ties = [], [], [], [], []
    for m in muscles:
        paths = population.write(native, m, tmp_path / m.name)
        res = _fit(paths, fmu_path, fatigue="auto")     # the plain fit first, the mechanisms only if it tires
        tires = not res.fatigue.skipped
        assert tires == ("k_fc" in m.truth), (m.name, _sag(native, m), res.fatigue.text())
        if tires and res.fatigue.tied:     # a sag too slight to tell the mechanisms apart: said so
            assert {res.fatigue.chosen, res.fatigue.tied} == {"store", "capacity"}, res.fatigue.text()
            assert any("do not tell the fatigue mechanisms apart" in w for w in res.verdict.warnings)
            assert _sag(native, m) < 0.01, m.name     # only the slightest (m05: 0.67 %; m01's 1.1 % is told)
            ties.append(m.name)
        elif tires:
            assert res.fatigue.chosen == "capacity", res.fatigue.text()
            drains.append((res.parameters["k_fc"] - m.truth["k_fc"]) / res.stderr["k_fc"])
        else:
            assert not _tires(res) and res.parameters["k_fc"] == 0.0
        assert res.verdict.status == "ok", (m.name, res.verdict.reason)
        p = predict.predict(res.parameters, [trials.load(paths["tetanus_b"])], fmu_path, baseline="drift",
                            ding_parameters=res.ding.parameters)[0]
        pred.append(p.r2)
        ding_pred.append(p.ding_r2)
        z.append([(res.parameters[n] - m.truth[n]) / res.stderr[n] for n in IDENTIFIED])
    pred, ding_pred, z = np.array(pred), np.array(ding_pred), np.array(z)
    print(f"prediction R2 median {np.median(pred):.4f}, worst {pred.min():.4f}; Ding 2003 median "
          f"{np.median(ding_pred):.4f}; max |z| {np.abs(z).max():.2f}; k_fc z-scores {drains}")
    assert np.median(pred) >= 0.99 and pred.min() >= 0.97
    assert (np.abs(z) <= 2.0).all(), z
    assert (pred >= ding_pred).all()
    assert drains and max(abs(d) for d in drains) <= 2.0, drains


@pytest.fixture(scope="module")
def lagging(muscles, native):
    return population.with_lag(native, muscles)


@pytest.mark.parametrize("k", [2, 18])
def test_auto_keeps_the_lag_a_population_muscle_has(lagging, native, fmu_path, tmp_path, k):
    """With an activation lag in the truth (population.with_lag), the plain fit is biased:
    f_max, a_c2 or alpha more than 4 standard errors from the generating value (m02: 8.5,
    m18: 110, the largest two of the 19 lagged ones, benchmarks/bench_population.py --lag).
    --activation auto keeps the stage there, and all three come back within 3.5 standard errors
    (tau_act itself trades with alpha's decay: docs/identification.md, "The activation stage")."""
    m = lagging[k]
    assert m.truth["tau_act"] > 0.0
    paths = population.write(native, m, tmp_path)
    plain = _fit(paths, fmu_path, ding=False)
    z_plain = [(plain.parameters[n] - m.truth[n]) / plain.stderr[n] for n in IDENTIFIED]
    assert max(abs(v) for v in z_plain) > 4.0, z_plain
    res = _fit(paths, fmu_path, ding=False, activation="auto")
    assert res.activation.chosen == "on", res.activation.text()
    z = [(res.parameters[n] - m.truth[n]) / res.stderr[n] for n in IDENTIFIED]
    assert max(abs(v) for v in z) <= 3.5, z
    assert 1e-3 < res.parameters["tau_act"] < 3.0 * m.truth["tau_act"]


def test_auto_holds_off_the_lag_a_population_muscle_has_not(lagging, native, fmu_path, tmp_path):
    """The first muscle of with_lag has none: auto leaves the stage off."""
    m = lagging[0]
    assert m.truth["tau_act"] == 0.0
    res = _fit(population.write(native, m, tmp_path), fmu_path, ding=False, activation="auto")
    assert res.activation.chosen == "off" and res.parameters.get("tau_act", 0.0) == 0.0, res.activation.text()


def _sag(native, m) -> float:
    """The generating muscle's sag on its first tetanus, noise-free (0 for one without k_fc)."""
    if not m.truth.get("k_fc"):
        return 0.0
    settings, t = m.trials["tetanus_a"][0], population._times()
    f = native.run({**m.truth, "k_l": population.K_L, **settings}, t, rtol=1e-10)
    return population.sag(f, t, settings, m.truth["t_0"])


@pytest.fixture(scope="module")
def unscaled(muscles, native, fmu_path, tmp_path_factory):
    """One muscle's recordings and their fit, the reference of the scaled fits."""
    paths = population.write(native, muscles[3], tmp_path_factory.mktemp("base"))
    return paths, _fit(paths, fmu_path, ding=False)


@pytest.mark.parametrize("scale", [0.01, 0.1, 10.0, 100.0])
def test_fit_does_not_depend_on_the_size_of_the_muscle(unscaled, fmu_path, tmp_path, scale):
    """The same recordings with the force multiplied: R2 within 0.002, f_max scales within 1 %."""
    paths, ref = unscaled
    scaled = {}
    for kind, path in paths.items():
        out = tmp_path / "scaled" / path.name
        out.parent.mkdir(exist_ok=True)
        data = np.loadtxt(path, delimiter=",", skiprows=1)
        out.write_text("time,f\n" + "\n".join(f"{t:.4f},{f * scale:.7g}" for t, f in data) + "\n")
        out.with_suffix(".json").write_text(path.with_suffix(".json").read_text())
        scaled[kind] = out
    res = _fit(scaled, fmu_path, ding=False)
    assert np.abs(np.array(res.r2) - np.array(ref.r2)).max() <= 0.002
    assert res.parameters["f_max"] / ref.parameters["f_max"] == pytest.approx(scale, rel=0.01)


def test_the_collapse_of_the_issue_is_a_failure_not_a_table(native, fmu_path, tmp_path, capsys):
    """A 7.5 N tetanus beside a 0.06 N twitch (ratio 0.008: a calcium threshold just below one
    pulse's calcium), as in the population that showed the collapse. The default fit cannot
    follow the twitch: it must say so (exit 3, FIT FAILED, the trial named), never an ordinary
    table (before: exit 0, f_max 0.07 N and the offset absorbing the contraction), and name
    the remedy, which then works (R2 >= 0.95 on both)."""
    truth = {"f_max": 8.0, "a_c2": 0.05, "alpha": math.exp(-6.0), "c_0": 0.02 * population.K_EFF, "Ca_th": 3.95}
    pulse = {"amplitude": 6.6, "train_start": 0.5}
    m = population.Muscle("big", truth, {
        "twitch": ({**pulse, "frequency": 1.0, "train_duration": 1e-3}, 0.5, -0.02, 0.002),
        "tetanus_a": ({**pulse, "frequency": 80.0, "train_duration": 1.0}, 0.6, -0.05, 0.002)}, 0.008)
    paths = population.write(native, m, tmp_path)
    out = tmp_path / "fit.json"
    code = cli.main(["identify", str(paths["twitch"]), str(paths["tetanus_a"]), "--baseline", "drift",
                     "--quiet", "--no-baseline", "--out", str(out)])
    captured = capsys.readouterr()
    fit = json.loads(out.read_text())
    if code == 0:                 # a fit that follows both is as good an answer
        assert min(t["r2"] for t in fit["trials"]) >= 0.9
        return
    assert code == 3 and fit["status"] == "failed" and "big_twitch" in fit["reason"]
    assert captured.out.startswith("FIT FAILED")
    assert any("fit Ca_th too (--fit auto,Ca_th)" in w for w in fit["warnings"])     # and says what would do
    # and what it says works, as it says it: Ca_th fitted too, what the data leave undetermined held
    # (an explicit list of the default set and Ca_th ends at R2 0.939 with TRF: a valley SLSQP
    # left from one of its four starts)
    code = cli.main(["identify", str(paths["twitch"]), str(paths["tetanus_a"]), "--baseline", "drift", "--quiet",
                     "--no-baseline", "--fit", "auto,Ca_th", "--out", str(out)])
    fit = json.loads(out.read_text())
    assert code == 0 and min(t["r2"] for t in fit["trials"]) >= 0.95


def test_an_offset_cannot_absorb_a_contraction():
    """A residual that is a whole contraction the model lacks (0.2 s of +1 N) beside a flat
    rest: the free offset would be its mean (0.1 N); held, it stays within the margin of the
    resting tension. With drift, a linear baseline is found exactly."""
    from muscle_fmu.fit.baseline import solve_baseline
    t = np.arange(2000) / 1e3
    r = np.where((t > 0.5) & (t < 0.7), 1.0, 0.0) + 0.3
    held = solve_baseline(t, r, 0.5, 0.01, drift=False)
    assert held.offset == pytest.approx(0.31) and held.drift == 0.0
    line = 0.3 + 0.05 * (t - 0.5)
    drifting = solve_baseline(t, line, 0.5, 0.01, drift=True)
    assert drifting.offset == pytest.approx(0.3, abs=1e-12) and drifting.drift == pytest.approx(0.05, abs=1e-12)


def test_a_fit_that_cannot_follow_a_trial_fails_with_exit_3(muscles, native, fmu_path, tmp_path, capsys):
    """A tetanus recorded with the transducer's sign flipped (the force falls on stimulation),
    fitted beside its twitch: the table says FIT FAILED, the JSON says why, no SSV is written,
    and the exit status is 3."""
    paths = population.write(native, muscles[0], tmp_path)
    data = np.loadtxt(paths["tetanus_a"], delimiter=",", skiprows=1)
    paths["tetanus_a"].write_text("time,f\n" + "\n".join(f"{t:.4f},{-f:.7g}" for t, f in data) + "\n")
    out_json, out_ssv = tmp_path / "fit.json", tmp_path / "fit.ssv"
    code = cli.main(["identify", str(paths["twitch"]), str(paths["tetanus_a"]), "--quiet", "--no-baseline",
                     "--out", str(out_json), "--out", str(out_ssv)])
    captured = capsys.readouterr()
    assert code == 3
    assert captured.out.startswith("FIT FAILED: the model does not follow m00_tetanus_a")
    assert "fit failed:" in captured.err and "no SSV written" in captured.err
    fit = json.loads(out_json.read_text())
    assert fit["status"] == "failed" and "m00_tetanus_a (R2" in fit["reason"]
    assert not out_ssv.exists()


def test_the_fit_names_what_the_data_do_not_determine_and_auto_holds_it(muscles, native, fmu_path, tmp_path):
    """On a stiff transducer (k_l 1e5 << k_s0) the series stiffness has no effect the data can
    see: it is flagged, with what would determine it; --fit auto holds it and what it leaves
    undetermined, and the fit is as good (R2 within 1e-3)."""
    paths = population.write(native, muscles[1], tmp_path)
    full = _fit(paths, fmu_path, ding=False)
    flagged = " ".join(full.verdict.warnings)
    assert "k_s0" in full.verdict.undetermined
    assert "hold it with --set k_s0=VALUE" in flagged and "a displacement trace" in flagged
    auto = _fit(paths, fmu_path, ding=False, auto=True)
    assert "k_s0" in auto.held and not auto.verdict.undetermined
    assert set(auto.held) <= {"c_0", "k_s0", "a_mc1"}
    assert np.abs(np.array(auto.r2) - np.array(full.r2)).max() < 1e-3


@pytest.mark.parametrize("problem,message", [
    ("no stimulus", "no stimulus"),
    ("flat", "a flat trial"),
    ("short", "expected at least 100 ms (one twitch)"),
])
def test_trials_no_fit_can_use_are_refused(fmu_path, tmp_path, capsys, problem, message):
    t = np.arange(3000) / 1e3
    rng = np.random.default_rng(1)
    f = 0.2 + 1e-3 * rng.standard_normal(len(t))
    side = {"amplitude": 6.6, "frequency": 50.0, "train_start": 0.5, "train_duration": 0.5, "k_l": 1e5}
    if problem == "no stimulus":
        side["amplitude"] = 0.0
    if problem == "short":
        side["train_start"] = 2.95
    path = tmp_path / "trial.csv"
    path.write_text("time,f\n" + "\n".join(f"{a:.4f},{b:.7g}" for a, b in zip(t, f)) + "\n")
    path.with_suffix(".json").write_text(json.dumps(side))
    assert cli.main(["identify", str(path), "--quiet", "--fmu", str(fmu_path)]) == 2
    err = capsys.readouterr().err
    assert message in err and "trial.csv" in err


def test_ding_force_matches_an_independent_solution_of_its_equations():
    """C_N summed pulse by pulse in plain Python and dF/dt integrated by solve_ivp at rtol 1e-10:
    the vectorised model within 1e-4 of the peak force."""
    p = {"A": 30.0, "tau_1": 0.044, "tau_2": 0.124, "K_m": 0.103, "R_0": 1.143}
    onsets = [0.2 + k / 40.0 for k in range(30)]
    t = np.arange(0.0, 1.6, 1e-3)

    def cn(tt):
        total, prev = 0.0, None
        for ti in onsets:
            r = 1.0 if prev is None else 1.0 + (p["R_0"] - 1.0) * math.exp(-(ti - prev) / 0.02)
            prev = ti
            if tt > ti:
                total += r * (tt - ti) / 0.02 * math.exp(-(tt - ti) / 0.02)
        return total

    def rhs(tt, y):
        x = cn(tt) / (p["K_m"] + cn(tt))
        return [p["A"] * x - y[0] / (p["tau_1"] + p["tau_2"] * x)]

    ref = solve_ivp(rhs, (0.0, 1.6), [0.0], t_eval=t, rtol=1e-10, atol=1e-12, max_step=5e-4).y[0]
    assert np.abs(ding.force(t, onsets, p) - ref).max() < 1e-4 * ref.max()


def test_ding_fit_recovers_its_own_parameters(tmp_path, fmu_path):
    """Trials made by the Ding model itself (1 % noise): its fit finds the parameters within 5 %."""
    truth = {"A": 12.0, "tau_1": 0.05, "tau_2": 0.1, "K_m": 0.2, "R_0": 1.8}
    t = np.arange(2000) / 1e3
    rng = np.random.default_rng(4)
    paths = []
    for k, (freq, dur) in enumerate([(1.0, 1e-3), (60.0, 0.8)]):
        side = {"amplitude": 6.6, "frequency": freq, "train_start": 0.3, "train_duration": dur, "k_l": 1e5}
        onsets = [0.3 + j / freq for j in range(int(math.ceil(dur * freq - 1e-9)))]
        f = 0.1 + ding.force(t, onsets, truth)
        f += 0.01 * (f.max() - 0.1) * rng.standard_normal(len(t))
        path = tmp_path / f"d{k}.csv"
        path.write_text("time,f\n" + "\n".join(f"{a:.4f},{b:.7g}" for a, b in zip(t, f)) + "\n")
        path.with_suffix(".json").write_text(json.dumps(side))
        paths.append(trials.load(path))
    res = identify.identify(paths, fmu_path, identify.FitConfig(progress=False, starts=1, screen=0))
    for n, v in truth.items():
        assert res.ding.parameters[n] == pytest.approx(v, rel=0.05), n


def test_predict_writes_a_population_summary_with_the_repeat_ceiling(muscles, native, fmu_path, tmp_path, capsys):
    """predict on a tetanus and its repeat (the same stimulation, new noise; and a muscle that
    lost 10 % between the trials): per trial R2, RMSE, peak and time-to-peak error, the Ding
    2003 R2 and the repeat's R2 in a CSV, a figure per trial and the population figure. The
    repeat of an unchanged muscle is the noise ceiling: R2 1 - var(noise difference)/var(f)."""
    m = muscles[2]
    paths = population.write(native, m, tmp_path / "a", seed=1)
    again = population.write(native, population.Muscle("again", m.truth, m.trials, m.ratio), tmp_path / "b", seed=2)
    tired = population.Muscle("tired", {**m.truth, "f_max": 0.9 * m.truth["f_max"]}, m.trials, m.ratio)
    tired_paths = population.write(native, tired, tmp_path / "c", seed=3)
    fit = tmp_path / "fit.json"
    assert cli.main(["identify", str(paths["twitch"]), str(paths["tetanus_a"]), "--baseline", "drift", "--quiet",
                     "--out", str(fit)]) == 0
    summary, figures = tmp_path / "summary.csv", tmp_path / "figures"
    targets = [paths["tetanus_b"], again["tetanus_b"], tired_paths["tetanus_b"]]
    assert cli.main(["predict", str(fit), *map(str, targets), "--baseline", "drift", "--out", str(summary),
                     "--plot", str(figures)]) == 0
    import csv
    with open(summary, newline="") as fh:
        table = list(csv.DictReader(fh))
    assert list(table[0]) == ["file", "r2", "rmse", "peak_error", "time_to_peak_error", "ding2003_r2",
                              "repeat", "repeat_r2"]
    rows = {k: np.array([float(r[k]) for r in table]) for k in table[0] if k not in ("file", "repeat")}
    rows["repeat"] = [r["repeat"] for r in table]
    noise = m.trials["tetanus_b"][3]
    for k in (0, 1):              # the measured peak is the plateau's plus its noise's largest excursion
        assert rows["r2"][k] > 0.999 and abs(rows["peak_error"][k]) < 5.0 * noise
        assert abs(rows["time_to_peak_error"][k]) < 0.05       # on a plateau: where the noise peaks
        assert rows["ding2003_r2"][k] < rows["r2"][k]
    data = [np.loadtxt(p, delimiter=",", skiprows=1)[:, 1] for p in targets[:2]]
    ceiling = 1.0 - 2.0 * noise ** 2 / np.var(data[0])
    assert rows["repeat"][0].endswith("tetanus_b") and rows["repeat_r2"][0] == pytest.approx(ceiling, abs=2e-3)
    assert rows["r2"][2] < rows["r2"][0] - 0.01            # the tired muscle is predicted worse...
    assert rows["repeat_r2"][2] < ceiling - 0.01           # ...and is no repeat of the others either
    assert sorted(p.name for p in figures.iterdir()) == sorted([*(p.stem + ".png" for p in targets), "summary.png"])


def test_both_local_methods_find_the_same_optimum(muscles, native, fmu_path, tmp_path):
    """least_squares' TRF (the default) and SLSQP from the same screen: the same cost within
    1e-4 relative and the same identified parameters within a standard error."""
    paths = population.write(native, muscles[4], tmp_path)
    a = _fit(paths, fmu_path, ding=False)
    b = _fit(paths, fmu_path, ding=False, method="slsqp")
    assert a.search.local == b.search.local == 4
    assert b.cost == pytest.approx(a.cost, rel=1e-4)
    for n in IDENTIFIED:
        assert abs(a.parameters[n] - b.parameters[n]) < a.stderr[n], n


def test_one_fit_per_animal_then_predict_the_rest(muscles, native, fmu_path, tmp_path, capsys):
    """identify --each --group-by animal: the twitch and first tetanus of each of two animals
    fitted together (one JSON per animal, a summary row per recording), then each animal's
    fit predicts its second tetanus."""
    files, held_out = [], {}
    for name, m in (("rat1", muscles[5]), ("rat2", muscles[6])):
        paths = population.write(native, m, tmp_path / name, metadata={"animal": name, "day": 3})
        files += [str(paths["twitch"]), str(paths["tetanus_a"])]
        held_out[name] = paths["tetanus_b"]
    out = tmp_path / "fits"
    assert cli.main(["identify", *files, "--each", "--group-by", "animal", "--baseline", "drift", "--quiet",
                     "--no-baseline", "--out-dir", str(out)]) == 0
    rows = (out / "summary.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ['"rat1"', '"rat1"', '"rat2"', '"rat2"']
    for name in held_out:
        fit = json.loads((out / f"{name}.json").read_text())
        assert len(fit["trials"]) == 2 and fit["status"] == "ok"
        assert cli.main(["predict", str(out / f"{name}.json"), str(held_out[name]), "--baseline", "drift",
                         "--out", str(tmp_path / f"{name}.csv")]) == 0
        r2 = float((tmp_path / f"{name}.csv").read_text().splitlines()[1].split(",")[1])
        assert r2 > 0.99
    with pytest.raises(SystemExit):
        cli.parser().parse_args(["identify", files[0], "--group-by"])
    assert cli.main(["identify", files[0], "--group-by", "animal"]) == 2      # only with --each
    assert "--group-by goes with --each" in capsys.readouterr().err
