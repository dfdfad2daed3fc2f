"""identify --warm-start FIT.json (fit/warm.py): the command's own fit beside one local search
from another fit's optimum in that fit's form, the preferred one kept by the significance rule."""
import json
from types import SimpleNamespace

import numpy as np
import pytest

from muscle_fmu import cli
from muscle_fmu.fit import significance, warm
from test_fit_fatigue import STORE, _trains


def _res(cost, count, samples=1000):
    return SimpleNamespace(cost=cost, fitted=[f"p{k}" for k in range(count)], times=[np.zeros(samples)])


@pytest.mark.parametrize("extra", [1, 2, 3])
def test_the_margin_is_the_chi_square_quantile_the_other_choices_use(extra):
    assert warm.margin(extra) == pytest.approx(significance.CHI2[extra], abs=0.01)


def test_of_equal_counts_the_lower_cost_wins():
    assert warm.prefer(_res(10.0, 5), _res(9.99, 5)) == ("warm", 0.0)
    assert warm.prefer(_res(10.0, 5), _res(10.01, 5)) == ("own", 0.0)


def test_a_larger_form_wins_only_by_the_margin():
    """Warm with 2 numbers more: its residual variance is cost / (1000 - 7); it must gain more than
    13.82 of them (chi-square 0.999, 2 dof) and reach below 0.99 of the own cost."""
    var = 90.0 / (1000 - 7)
    just_below = 90.0 + 13.82 * var * 0.98       # own cost whose gain is 2 % short of the margin
    just_above = 90.0 + 13.82 * var * 1.02
    assert warm.prefer(_res(just_below, 5), _res(90.0, 7))[0] == "own"
    assert warm.prefer(_res(just_above, 5), _res(90.0, 7))[0] == "warm"
    assert warm.prefer(_res(90.5, 5), _res(90.0, 7))[0] == "own"      # the gain below 1 % of the cost
    # the same rule with the roles swapped: the own fit is the larger form
    assert warm.prefer(_res(90.0, 7), _res(just_below, 5))[0] == "warm"
    assert warm.prefer(_res(90.0, 7), _res(just_above, 5))[0] == "own"


@pytest.mark.parametrize("content, message", [
    (None, "no such parameter file"),
    ("not json", "expected a JSON object"),
    ('{"parameters": {"f_max": 1.0}}', "expected a FIT.json"),
    ('{"parameters": {"f_maxx": 1.0}, "fitted": ["f_maxx"]}', "unknown parameter 'f_maxx'"),
    ('{"parameters": {"f_max": NaN}, "fitted": ["f_max"]}', "is not a finite number"),
    ('{"parameters": {"f_max": 1.0}, "fitted": ["amplitude[a]"]}', "none fitted"),
    ('{"parameters": {"f_max": 1.0}, "fitted": ["c_0"]}', "no value for c_0"),
])
def test_a_bad_start_file_is_refused_by_name_and_nothing_is_written(tmp_path, content, message, capsys):
    start = tmp_path / "start.json"
    if content is not None:
        start.write_text(content)
    trial = tmp_path / "t.csv"
    trial.write_text("time,f\n0,0\n0.1,0\n")
    out = tmp_path / "fit.json"
    assert cli.main(["identify", str(trial), "--warm-start", str(start), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and "--warm-start" in err
    assert not out.exists()


def test_warm_start_and_each_do_not_combine(tmp_path, capsys):
    trial = tmp_path / "t.csv"
    trial.write_text("time,f\n0,0\n0.1,0\n")
    assert cli.main(["identify", str(trial), "--each", "--out-dir", str(tmp_path), "--warm-start", "x.json"]) == 2
    assert "--warm-start goes with a joint fit" in capsys.readouterr().err


def _fit(args, out, fmu_path, starts=1):
    assert cli.main(["identify", *map(str, args), "--set", "t_0=0.0215", "--starts", str(starts), "--dt", "1e-3",
                     "--no-baseline", "--quiet", "--fmu", str(fmu_path), "--out", str(out)]) == 0
    return json.loads(out.read_text())


def test_a_start_whose_form_the_trials_need_is_kept(fmu_path, tmp_path):
    """Trains made with the SR store: the own fit (f_max alone, no store) cannot follow the fade;
    the start, a store fit of the fast train alone, carries it to both trains."""
    fast, long_ = _trains(tmp_path, STORE, 11)[::-1]
    start = _fit([fast, "--fit", "f_max", "--fatigue", "store"], tmp_path / "start.json", fmu_path)
    assert start["fitted"] == ["f_max", "k_sr", "tau_sr"]
    got = _fit([long_, fast, "--fit", "f_max", "--warm-start", tmp_path / "start.json"], tmp_path / "fit.json",
               fmu_path)
    w = got["warm_start"]
    assert w["chosen"] == "warm" and got["fitted"] == ["f_max", "k_sr", "tau_sr"], w
    assert w["count"] == {"own": 1, "warm": 3} and w["margin"] == pytest.approx(13.82, abs=0.01)
    assert w["cost"]["warm"] < 0.5 * w["cost"]["own"]
    assert min(t["r2"] for t in got["trials"]) > 0.99
    for name, truth in STORE.items():
        assert got["parameters"][name] == pytest.approx(truth, rel=0.1), name


def test_a_start_whose_extra_numbers_do_not_pay_is_not_kept(fmu_path, tmp_path):
    """The same trains without fatigue: the store's two numbers do not lower the cost by the
    margin, so the own fit (f_max alone) is kept, and says so."""
    fast, long_ = _trains(tmp_path, {}, 12)[::-1]
    _fit([fast, "--fit", "f_max", "--fatigue", "store"], tmp_path / "start.json", fmu_path)
    got = _fit([long_, fast, "--fit", "f_max", "--warm-start", tmp_path / "start.json"], tmp_path / "fit.json",
               fmu_path)
    w = got["warm_start"]
    assert w["chosen"] == "own" and got["fitted"] == ["f_max"], w
    samples = sum(len(p.read_text().splitlines()) - 1 for p in (long_, fast))     # at the fit's dt
    gain, variance = w["cost"]["own"] - w["cost"]["warm"], w["cost"]["warm"] / (samples - 3)
    assert gain < 13.82 * variance or w["cost"]["warm"] >= 0.99 * w["cost"]["own"], (gain, variance)
    assert min(t["r2"] for t in got["trials"]) > 0.99


def test_starts_zero_runs_the_warm_search_alone(fmu_path, tmp_path):
    """--starts 0 with --warm-start: one local search from the start, no own fit; it ends where the
    warm search beside the own fit ends (the same optimum within 0.1 %), in fewer model runs."""
    fast, long_ = _trains(tmp_path, STORE, 11)[::-1]
    _fit([fast, "--fit", "f_max", "--fatigue", "store"], tmp_path / "start.json", fmu_path)
    both = _fit([long_, fast, "--fit", "f_max", "--warm-start", tmp_path / "start.json"], tmp_path / "both.json",
                fmu_path)
    alone = _fit([long_, fast, "--fit", "f_max", "--warm-start", tmp_path / "start.json"], tmp_path / "alone.json",
                 fmu_path, starts=0)
    assert alone["warm_start"]["alone"] and alone["warm_start"]["chosen"] == "warm"
    assert alone["search"]["local"] == 1 and alone["model_runs"] < both["model_runs"]
    for name in ("f_max", "k_sr", "tau_sr"):
        assert alone["parameters"][name] == pytest.approx(both["parameters"][name], rel=1e-3), name


def test_a_start_without_fitted_names_is_refused_by_its_type(tmp_path):
    with pytest.raises(warm.ModelError, match=r"--warm-start .*fit\.ssv: expected a FIT\.json"):
        warm.read(tmp_path / "fit.ssv")


def test_the_warm_search_adds_the_names_the_command_fits_and_the_start_lacks():
    """A start fitted f_max and c_0; the command fits f_max and dCa_fc: the warm search fits all
    three, dCa_fc from the command's base value, and the start's values win where both have one."""
    from muscle_fmu.fit import identify
    start = warm.Start("prev.json", {"f_max": 1.5, "c_0": 2.0, "k_s0": 900.0}, ["f_max", "c_0"])
    config = identify.FitConfig(fitted=["f_max", "dCa_fc"], base={"dCa_fc": 0.1, "f_max": 9.0, "a_ms": 1.0})
    cfg = warm.config_for(config, start)
    assert cfg.fitted == ["f_max", "c_0", "dCa_fc"]
    assert cfg.start == {"f_max": 1.5, "c_0": 2.0, "k_s0": 900.0, "dCa_fc": 0.1}
    assert cfg.base == {"a_ms": 1.0}
    same = warm.config_for(identify.FitConfig(fitted=["c_0"]), start)     # nothing to add
    assert same.fitted == ["f_max", "c_0"]
