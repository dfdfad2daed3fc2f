"""Real recordings as they are (issue 24): muscles that lose part of their resting tension when
they contract (tests/population.py, Loss), fitted with the default --baseline auto, against
the held baseline that refused them; predict on an unseen trial with the fit's time constant."""
import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import population  # noqa: E402

from muscle_fmu import cli  # noqa: E402
from muscle_fmu.fit import identify, predict, trials  # noqa: E402
from muscle_fmu.fmu.native import NativeModel  # noqa: E402

IDENTIFIED = ("f_max", "a_c2", "alpha")
N_MUSCLES = 8


@pytest.fixture(scope="module")
def native(fmu_path):
    return NativeModel(fmu_path)


@pytest.fixture(scope="module")
def lossy(native):
    return population.with_loss(population.make(native, N_MUSCLES))


def _ceiling(path, noise) -> float:
    """The R2 a perfect model reaches on a trial with white noise of this level."""
    f = np.loadtxt(path, delimiter=",", skiprows=1)[:, 1]
    return 1.0 - noise ** 2 / np.var(f)


def _pair(paths):
    return [trials.load(paths["twitch"]), trials.load(paths["tetanus_a"])]


# CI fits the muscles with a case of their own (m00 no loss, m01 no relaxed tail, m03 a 40 %
# loss, m05 fatigue confounded with the loss); the other four run with -m slow
IN_CI = (0, 1, 3, 5)


@pytest.mark.parametrize("k", [k if k in IN_CI else pytest.param(k, marks=pytest.mark.slow) for k in range(N_MUSCLES)])
def test_a_population_that_loses_resting_tension_is_fitted_and_predicted(k, lossy, native, fmu_path, tmp_path):
    """Eight muscles (the first without a loss; the others losing 0-45 % of a twitch's rise and
    0-12 % of a tetanus's, tau 0.1-0.5 s plus a slow part; m01 and m05 also tire), twitch +
    first tetanus fitted with the defaults (--baseline auto) and --fatigue auto: no fit fails;
    the twitch R2 >= 0.98 or, where the noise alone keeps a perfect model below that, within
    0.003 of that ceiling; the tetanus fitted >= 0.999; the second tetanus predicted >= 0.99;
    auto keeps the resting tension where nothing was lost and takes a step on every trial
    that lost more than 5 % of its rise (and has a relaxed tail).

    The parameters f_max, a_c2, alpha: a muscle that does not tire and whose records all relax
    has them within 2 standard errors. A muscle that tires may instead be one the fit says
    it cannot separate from its lost resting tension (the truth then lies between the two
    fits, within 2 standard errors of that span), or one whose record ends before it
    relaxes (no relaxed tail: its loss goes into the model, and the fit says why; f_max and
    a_c2 within 2 %, alpha within 10 %)."""
    m = lossy[k]
    paths = population.write(native, m, tmp_path / m.name)
    res = identify.identify(_pair(paths), fmu_path, identify.FitConfig(progress=False, fatigue="auto"))
    assert res.verdict.status != "failed", (m.name, res.verdict.reason)
    twitch_ceiling = _ceiling(paths["twitch"], m.trials["twitch"][3])
    assert res.r2[0] >= min(0.98, twitch_ceiling - 0.003), (m.name, res.r2, twitch_ceiling)
    assert res.r2[1] >= 0.999, (m.name, res.r2)
    for kind, form, tail in zip(("twitch", "tetanus_a"), res.baseline_forms, res.tails):
        fraction = m.loss[kind].fraction
        if fraction == 0.0:
            assert form == "rest", (m.name, kind, form)
        elif fraction > 0.05 and not tail:
            assert form in ("step", "step+drift"), (m.name, kind, fraction, form)
    taus = [(100, b.tau) for b in res.baselines if b.form in ("step", "step+drift")] or None
    p = predict.predict(res.parameters, [trials.load(paths["tetanus_b"])], fmu_path, step_taus=taus)[0]
    assert p.r2 >= 0.99, (m.name, p.r2)
    z = {n: (res.parameters[n] - m.truth[n]) / res.stderr[n] for n in IDENTIFIED}
    confounded = res.fatigue.confounded if res.fatigue else {}
    print(f"{m.name}: twitch {res.r2[0]:.4f} (ceiling {twitch_ceiling:.4f}), tetanus {res.r2[1]:.5f}, predicted "
          f"{p.r2:.5f}, z {z}, confounded {confounded}, tails {res.tails}")
    if "k_fc" not in m.truth and not any(res.tails):
        assert max(map(abs, z.values())) <= 2.0, (m.name, z, res.verdict.warnings)
    elif confounded:
        assert any("not told apart" in w for w in res.verdict.warnings), res.verdict.warnings
        for n in IDENTIFIED:
            ends = (res.parameters[n], confounded.get(n, res.parameters[n]))
            assert min(ends) - 2 * res.stderr[n] <= m.truth[n] <= max(ends) + 2 * res.stderr[n], (m.name, n)
    elif any(res.tails):
        for tail in filter(None, res.tails):
            assert any(w.endswith("baseline held to the resting tension: " + tail) for w in res.verdict.warnings)
        for n, tol in (("f_max", 0.02), ("a_c2", 0.02), ("alpha", 0.10)):
            assert res.parameters[n] == pytest.approx(m.truth[n], rel=tol), (m.name, n)
    else:
        assert max(map(abs, z.values())) <= 2.0, (m.name, z)


def test_the_held_baseline_refuses_what_auto_fits_and_says_why(lossy, native, fmu_path, tmp_path, capsys):
    """A muscle whose twitch loses 40 % of its rise: with --baseline rest the fit fails (exit 3)
    and names the step left after the contraction and the remedy; the default fits it (exit
    0), and the JSON and table report each trial's baseline with its change and time
    constant."""
    m = next(m for m in lossy if m.loss["twitch"].fraction > 0.3)
    paths = population.write(native, m, tmp_path)
    out = tmp_path / "fit.json"
    args = ["identify", str(paths["twitch"]), str(paths["tetanus_a"]), "--quiet", "--no-baseline", "--out", str(out)]
    code = cli.main(args + ["--baseline", "rest"])
    said = capsys.readouterr().out
    fit = json.loads(out.read_text())
    assert code == 3 and fit["status"] == "failed", fit["reason"]
    assert "a step left after the contraction" in fit["reason"] and "--baseline auto or step" in fit["reason"]
    assert said.startswith("FIT FAILED")
    assert cli.main(args) == 0
    said = capsys.readouterr().out
    fit = json.loads(out.read_text())
    twitch = fit["trials"][0]["baseline"]
    assert twitch["form"] in ("step", "step+drift") and 0.1 <= twitch["tau"] <= 1.0
    loss = m.loss["twitch"].fraction * (np.loadtxt(paths["twitch"], delimiter=",", skiprows=1)[:, 1].max()
                                        - fit["trials"][0]["baseline"]["offset"])
    assert twitch["step"] < 0 and abs(twitch["step"]) == pytest.approx(loss, rel=0.35)
    assert "tau" in said and "step" in said


def test_predict_uses_the_unseen_trials_own_rest_and_tail_and_the_fitted_tau(lossy, native, fmu_path, tmp_path,
                                                                              capsys):
    """predict FIT.json on a lossy tetanus: its baseline is a step with the time constant of the
    fitted tetanus (the table says so), equal to the unseen trial's own resting tension before
    the stimulus and to its own relaxed tail over the tail (means, less the model's rest)."""
    m = lossy[3]
    paths = population.write(native, m, tmp_path)
    out = tmp_path / "fit.json"
    assert cli.main(["identify", str(paths["twitch"]), str(paths["tetanus_a"]), "--quiet", "--no-baseline",
                     "--out", str(out)]) == 0
    fitted_tau = json.loads(out.read_text())["trials"][1]["baseline"]["tau"]
    capsys.readouterr()
    assert cli.main(["predict", str(out), str(paths["tetanus_b"]), "--out", str(tmp_path / "p.json")]) == 0
    said = capsys.readouterr().out
    got = json.loads((tmp_path / "p.json").read_text())["trials"][0]
    assert got["baseline"]["form"] in ("step", "step+drift") and got["baseline"]["tau"] == pytest.approx(fitted_tau)
    assert f"held at the fit's {fitted_tau:.3g} s" in said
    from muscle_fmu.fit import param_files
    p = predict.predict(param_files.read(out), [trials.load(paths["tetanus_b"])], fmu_path,
                        step_taus=param_files.step_taus(out))[0]
    t, f = p.time, p.measured
    b = p.baseline.curve(t, p.stim)
    model = p.predicted - b
    pre = t < p.stim
    tail = t >= t[-1] - 0.3
    assert b[pre].mean() == pytest.approx(f[pre].mean() - model[pre].mean(), abs=1e-9)
    assert b[tail].mean() == pytest.approx(f[tail].mean() - model[pre].mean(), abs=1e-9)
