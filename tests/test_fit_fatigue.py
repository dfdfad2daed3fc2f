"""identify --fatigue: the store's parameters recovered from synthetic trains, and the real
workloopR recordings fitted with and without the extension (R2 targets of the issue)."""
import json

import numpy as np
import pytest

from muscle_fmu import cli, parallel
from muscle_fmu.fit import identify, initial, report, trials
from muscle_fmu.fit.problem import Problem
from muscle_fmu.model import equations as eq, reference
from muscle_fmu.model.params import resolve
from test_identify import DATA, WORKLOOP_COLUMNS, write_trial

STORE = {"k_sr": 0.05, "tau_sr": 1.0}
TRAINS = {"long_tetanus": {"amplitude": 6.6, "frequency": 35.0, "train_duration": 2.0},
          "fast_train": {"amplitude": 4.2, "frequency": 100.0, "train_duration": 0.5}}
DT = 1e-3


def _trains(folder, extra: dict, seed: int) -> list:
    """The two TRAINS from the reference solver with `extra` set, 1 % Gaussian noise."""
    rng = np.random.default_rng(seed)
    files = []
    for name, proto in TRAINS.items():
        tr = reference.simulate({**proto, **extra}, proto["train_duration"] + 0.5, dt_out=DT)
        f = tr["f"] + rng.normal(0.0, 0.01 * np.abs(tr["f"]).max(), len(tr.time))
        files.append(write_trial(folder / f"{name}.csv", tr.time, {"f": f}, proto))
    return files


@pytest.fixture(scope="module")
def fading(tmp_path_factory):
    """The two trains with the store on."""
    return _trains(tmp_path_factory.mktemp("fading"), STORE, 11)


def test_recovers_the_store_from_starts_30_percent_off(fmu_path, fading):
    loaded = [trials.load(f) for f in fading]
    start = {"k_sr": 1.3 * STORE["k_sr"], "tau_sr": 0.7 * STORE["tau_sr"], "t_0": 0.0215}
    config = identify.FitConfig(fitted=[], fatigue="store", base=start, starts=1, dt=DT, progress=False)
    res = identify.identify(loaded, fmu_path, config)
    assert res.fitted == ["k_sr", "tau_sr"]
    for name, truth in STORE.items():
        assert res.parameters[name] == pytest.approx(truth, rel=0.05), name
        assert 0.0 < res.stderr[name] < 0.05 * truth, name      # and the data pin it down
    assert min(res.r2) > 0.99


def test_fatigue_start_comes_from_the_first_pulse(fmu_path, fading):
    """k_sr = 0 (off) has no scale: the fit starts where the first pulse uses 1/10 of the store."""
    loaded = [trials.load(fading[0])]
    problem = Problem(loaded, {**resolve({}), "t_0": 0.0215}, [],
                               parallel.library_bytes(fmu_path), DT)
    release = initial.first_release(problem)
    # one 0.4 ms pulse at 6.6 V releases a_c1 times the area of (|q(t - t_0)| - q_th)+
    p = resolve({})
    tau, t = p["R_in"] * p["C"], np.linspace(0.0, 3e-3, 300001)
    q = np.where(t < 4e-4, p["C"] * 6.6 * -np.expm1(-t / tau),
                 p["C"] * 6.6 * -np.expm1(-4e-4 / tau) * np.exp(-(t - 4e-4) / tau))
    area = np.trapezoid(np.clip(q - p["q_th"], 0.0, None), t)
    decay = np.exp(-eq.k_rec(p) * 4e-4)        # calcium decays a little while it rises
    assert release == pytest.approx(p["a_c1"] * area, rel=2 * (1 - decay))
    initial.add_fatigue(problem, {})
    k = next(e for e in problem.entries if e.name == "k_sr")
    assert k.start == pytest.approx(initial.FATIGUE_FIRST_PULSE / release)


def test_fit_k_sr_alone_starts_from_the_first_pulse_too(fmu_path, fading):
    """--fit k_sr (tau_sr held at its default, here the truth) switches the store on as
    --fatigue does, from the first-pulse start, and finds k_sr from there."""
    loaded = [trials.load(f) for f in fading]
    config = identify.FitConfig(fitted=["k_sr"], base={"t_0": 0.0215}, starts=1, dt=DT, progress=False)
    res = identify.identify(loaded, fmu_path, config)
    assert res.fitted == ["k_sr"]
    assert res.parameters["k_sr"] == pytest.approx(STORE["k_sr"], rel=0.05)


def test_cli_fatigue_writes_the_store_to_json(fmu_path, fading, tmp_path, capsys):
    out = tmp_path / "fit.json"
    assert cli.main(["identify", str(fading[1]), "--fatigue", "store", "--fit", "f_max", "--starts", "1",
                     "--set", "t_0=0.0215", "--fmu", str(fmu_path), "--out", str(out)]) == 0
    fit = json.loads(out.read_text())
    assert fit["fitted"] == ["f_max", "k_sr", "tau_sr"]
    assert fit["parameters"]["k_sr"] > 0.0 and "k_sr" in fit["standard_error"]
    assert "k_sr" in capsys.readouterr().out


def test_a_fatigue_fit_predicts_the_other_train(fmu_path, fading, tmp_path):
    """Fit the store on the fast train, predict the 2 s tetanus: the store's refill over
    2 s is what the 0.5 s train could only hint at; the same truth made both (measured R2
    0.9992; the same parameters with the store off: 0.922)."""
    fit = tmp_path / "fit.json"
    assert cli.main(["identify", str(fading[1]), "--fatigue", "store", "--fit", "f_max", "--starts", "1",
                     "--set", "t_0=0.0215", "--set", "k_sr=0.065", "--set", "tau_sr=0.7",
                     "--fmu", str(fmu_path), "--out", str(fit)]) == 0
    pred = tmp_path / "pred.json"
    assert cli.main(["predict", str(fit), str(fading[0]), "--out", str(pred), "--fmu", str(fmu_path)]) == 0
    got = json.loads(pred.read_text())["trials"][0]
    assert got["r2"] > 0.99, got
    # without the store (the paper's model) the same parameters cannot follow the fade
    no_store = tmp_path / "no_store.json"
    data = json.loads(fit.read_text())
    data["parameters"]["k_sr"] = 0.0
    no_store.write_text(json.dumps(data))
    assert cli.main(["predict", str(no_store), str(fading[0]), "--out", str(pred), "--fmu", str(fmu_path)]) == 0
    assert json.loads(pred.read_text())["trials"][0]["r2"] < got["r2"] - 0.05


def _workloopr(names):
    if not (DATA / "tetanus.csv").exists():
        pytest.skip(f"workloopR recordings not found at {DATA} (set MUSCLE_FMU_WORKLOOPR_DIR)")
    return [trials.load(DATA / f"{n}.csv", WORKLOOP_COLUMNS) for n in names]


def test_real_fading_tetanus_alone(fmu_path):
    """Without fatigue R2 0.81 (a plateau under the fade); --fatigue chooses the store
    (measured R2 0.9964; the capacity 0.9932)."""
    loaded = _workloopr(["tetanus"])
    config = identify.FitConfig(base={"amplitude": 6.6}, fatigue="auto", progress=False)
    res = identify.identify(loaded, fmu_path, config)
    assert res.fatigue.chosen == "store", res.fatigue.text()
    assert res.r2[0] >= 0.99


def test_real_twitch_and_tetanus_together(fmu_path):
    """Range weights and a fitted amplitude per trial (the recordings give a gate, not volts):
    measured 0.987 and 0.992 with the extension; without it the tetanus stays near 0.75."""
    loaded = _workloopr(["twitch", "tetanus"])
    res = identify.identify(loaded, fmu_path, identify.FitConfig(fatigue="store", progress=False))
    assert min(res.r2) >= 0.95, res.r2
    auto = identify.identify(loaded, fmu_path, identify.FitConfig(fatigue="auto", progress=False, ding=False))
    assert auto.fatigue.chosen == "store" and min(auto.r2) >= 0.98, auto.fatigue.text()   # measured 0.9935/0.9890


def test_real_twitch_series_as_good_with_the_extension(fmu_path):
    """Single pulses hardly deplete the store: the extension must not cost the twitches fit
    quality. Measured with numpy 2.4.6 and scipy 1.17.1: without 0.993/0.997/0.993/0.994 (cost
    0.01469), with 0.993/0.997/0.993/0.994 (0.01442). Before --fatigue store also searched from
    the fit without fatigue (mechanism.nested) it ended at 0.01681, twitch001 at 0.989."""
    loaded = _workloopr(["twitch001", "twitch002", "twitch003", "twitch"])
    without = identify.identify(loaded, fmu_path, identify.FitConfig(progress=False))
    with_ext = identify.identify(loaded, fmu_path, identify.FitConfig(fatigue="store", progress=False))
    for a, b in zip(without.r2, with_ext.r2):
        assert b >= a - 0.002, (without.r2, with_ext.r2)


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    """The same two trains without any fatigue."""
    return _trains(tmp_path_factory.mktemp("fresh"), {}, 12)


def test_auto_chooses_the_store_for_a_fading_release(fmu_path, fading):
    """Trains made with the store: --fatigue auto keeps the store (the capacity cannot empty
    the release), and says so with both candidates' costs."""
    loaded = [trials.load(f) for f in fading]
    config = identify.FitConfig(fitted=["f_max"], fatigue="auto", base={"t_0": 0.0215}, dt=DT, progress=False)
    res = identify.identify(loaded, fmu_path, config)
    assert res.fatigue.chosen == "store", res.fatigue.text()
    assert res.fatigue.cost["store"] < res.fatigue.cost["capacity"] < res.fatigue.cost["none"]
    assert res.parameters["k_sr"] == pytest.approx(STORE["k_sr"], rel=0.1) and res.parameters["k_fc"] == 0.0
    assert min(res.r2) > 0.99
    assert "fatigue mechanism chosen: store" in report.table(res, loaded)
    assert report.as_json(res, loaded)["fatigue"]["chosen"] == "store"


def test_auto_keeps_no_fatigue_when_the_muscle_does_not_tire(fmu_path, fresh):
    loaded = [trials.load(f) for f in fresh]
    config = identify.FitConfig(fitted=["f_max"], fatigue="auto", base={"t_0": 0.0215}, dt=DT, progress=False)
    res = identify.identify(loaded, fmu_path, config)
    assert res.fatigue.chosen == "none", res.fatigue.text()
    assert res.parameters["k_sr"] == 0.0 and res.parameters["k_fc"] == 0.0
    assert not any("tires" in w for w in res.verdict.warnings)


def test_a_mechanism_is_supported_only_by_a_significant_and_real_drop():
    """2 extra parameters: the drop must exceed the chi-square(2) 0.999 quantile (13.82) in
    residual variances, and 1 % of the cost (a model's own misfit is not fatigue)."""
    from types import SimpleNamespace as Fit
    from muscle_fmu.fit.mechanism import _supported
    times = [np.zeros(5000), np.zeros(5000)]                # 10,000 residuals, 9 fitted numbers
    base = Fit(cost=1.0)
    variance = 0.97 / (10_000 - 9)
    assert _supported(base, Fit(cost=0.97, times=times, fitted=["x"] * 9))         # 3 %: 300 variances
    assert not _supported(base, Fit(cost=0.995, times=times, fitted=["x"] * 9))    # 0.5 %: below 1 %
    small = [np.zeros(500)]                                  # 500 residuals: 1.5 % is 7.6 variances
    assert not _supported(base, Fit(cost=0.985, times=small, fitted=["x"] * 9))
    assert 0.03 / variance > 13.82


def test_two_supported_mechanisms_closer_than_chance_are_not_told_apart():
    """Both mechanisms supported: costs within chi-square(1) 0.999 (10.83) residual variances
    of each other are a tie, said in the choice and the verdict; farther apart they are not."""
    from types import SimpleNamespace as Fit
    from muscle_fmu.fit.mechanism import Choice, _tie
    times = [np.zeros(5000), np.zeros(5000)]                # 10,000 residuals, 9 fitted numbers

    def fit(cost):
        return Fit(cost=cost, times=times, fitted=["x"] * 9, verdict=Fit(warnings=[]))
    variance = 0.9 / (10_000 - 9)
    for gap, tied in ((10.0, True), (11.0, False)):          # in residual variances
        results = {"store": fit(0.9), "capacity": fit(0.9 + gap * variance)}
        choice = Choice(chosen="store", cost={"none": 1.0, **{n: r.cost for n, r in results.items()}},
                        r2={"none": [0.98], "store": [0.99], "capacity": [0.99]})
        _tie(results, ["store", "capacity"], choice)
        assert (choice.tied == "capacity") == tied, gap
        said = [w for w in results["store"].verdict.warnings if "do not tell the fatigue mechanisms apart" in w]
        assert len(said) == (1 if tied else 0)
        assert ("not told apart from the capacity" in choice.text()) == tied
    one = {"store": fit(0.9)}
    choice = Choice(chosen="store")
    _tie(one, ["store"], choice)                             # one supported mechanism: nothing to tell apart
    assert choice.tied == ""


def test_a_hint_to_try_fatigue_is_answered_once_fatigue_was_tried():
    """--fatigue auto kept the fit without fatigue after fitting both mechanisms (GMe1's QR + SR +
    ISOM: 8 trials end 2-7 % below it, the store reached 1.000 of its cost): the hint no longer
    sends the user to --fatigue; it says what the mechanisms reached. Other warnings stay."""
    from types import SimpleNamespace as Fit
    from muscle_fmu.fit import trust
    from muscle_fmu.fit.mechanism import Choice, _tried
    hint = f"QR01: the force ends the train 2.9 % of its range below the fit: {trust.TIRES}"
    base = Fit(verdict=Fit(warnings=[hint, "QR10: R2 -0.652 < 0.9"]))
    _tried(base, Choice(cost={"none": 2.0, "store": 2.0004, "capacity": 1.99}))
    said = base.verdict.warnings
    assert said[1] == "QR10: R2 -0.652 < 0.9" and "--fatigue" not in said[0]
    assert said[0].startswith("QR01: the force ends the train 2.9 % of its range below the fit: not a fatigue")
    assert "the store 1.000, the capacity 0.995 of the fit without fatigue" in said[0]


def test_a_plain_fit_of_a_fading_train_says_the_muscle_tires(fmu_path, fading):
    loaded = [trials.load(fading[0])]
    res = identify.identify(loaded, fmu_path, identify.FitConfig(fitted=["f_max"], base={"t_0": 0.0215}, dt=DT,
                                                                 progress=False, ding=False))
    assert any("long_tetanus: the force ends the train" in w and "try --fatigue" in w for w in res.verdict.warnings)

