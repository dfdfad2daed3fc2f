"""The capacity on the calcium above a second threshold (dCa_fc; docs/model.md, section 5b):
f_ce = f(Ca; Ca_th) + (w - 1) f(Ca; Ca_th + dCa_fc) with w = 1 - g_fc (1 - fc), so a
potentiation scales the calcium of the peaks and not the residue a train leaves between bursts.
The tests hold the batch library and the paper scheme to the ODE reference (its own Python) and
to identities of the form that no implementation detail shares: at dCa_fc -> 0 it is the
capacity acting on all of f_ce, above every calcium it acts on nothing, and the state fc does
not depend on dCa_fc."""
from __future__ import annotations

import numpy as np
import pytest

from muscle_fmu.model import equations as eq, reference, reference_files
from muscle_fmu.model.params import resolve
from muscle_fmu.model.protocols import load_all
from muscle_fmu.model.traces import Trace
from test_potentiation import scheme_errors

NAME = "potentiation_above"
T = np.arange(1, 15_001) * 1e-4


def peaks(f: np.ndarray) -> np.ndarray:
    """Each 10 Hz twitch's peak."""
    return np.array([f[(T >= k * 0.1) & (T < (k + 1) * 0.1)].max() for k in range(10)])


def test_batch_follows_the_reference(native):
    """The protocol's trace (reference.simulate at rtol 1e-12) within 1e-8 N and fc within 1e-9;
    the second threshold moves the force by more than 1 % of its peak there (against dCa_fc = 0),
    so the comparison sees it."""
    p = load_all()[NAME]
    ref = Trace.read_csv(reference_files.path_for(NAME))
    out = native.run(p.settings, ref.time, outputs=("f", "fc"), rtol=1e-11)
    assert np.abs(out[:, 0] - ref["f"]).max() <= 1e-8
    assert np.abs(out[:, 1] - ref["fc"]).max() <= 1e-9
    whole = native.run(p.settings | {"dCa_fc": 0.0}, ref.time, outputs=("f",))
    assert np.abs(whole - ref["f"]).max() > 0.01 * ref["f"].max()


def test_a_vanishing_offset_is_the_capacity_on_all_of_the_force(native):
    """dCa_fc = 1e-300 takes the new branch (two thresholds, a sum) where 0 takes the old one
    (one product): the same force within 1e-12 N (measured 5.1e-15)."""
    s = load_all()[NAME].settings
    a = native.run(s | {"dCa_fc": 0.0}, T, outputs=("f", "x"))
    b = native.run(s | {"dCa_fc": 1e-300}, T, outputs=("f", "x"))
    assert np.abs(a[:, 0] - b[:, 0]).max() <= 1e-12
    assert np.abs(a[:, 1] - b[:, 1]).max() <= 1e-14


def test_above_every_calcium_the_capacity_acts_on_nothing(native):
    """dCa_fc = 10 mol/L, above every calcium of the twitches (their peak 4.4): the force of
    k_fc = 0 within 1e-12 N (measured 3.6e-15), though fc itself moves."""
    s = load_all()[NAME].settings
    a = native.run(s | {"dCa_fc": 10.0}, T, outputs=("f", "fc", "Ca"))
    b = native.run(s | {"k_fc": 0.0}, T, outputs=("f",))
    assert a[:, 2].max() < 10.0
    assert np.abs(a[:, 0] - b).max() <= 1e-12
    assert a[:, 1].min() < 0.95


def test_the_state_and_calcium_do_not_depend_on_the_offset(native):
    """dCa_fc acts on the force only: fc and Ca the same numbers at dCa_fc 0 and 1."""
    s = load_all()[NAME].settings
    a = native.run(s | {"dCa_fc": 0.0}, T, outputs=("fc", "Ca"))
    b = native.run(s, T, outputs=("fc", "Ca"))
    assert np.array_equal(a, b)


def test_the_staircase_grows_less(native):
    """With the potentiation on the calcium above 1 mol/L only, each twitch still grows on the one
    before, but by less than with the potentiation on all of it, and more than with none (measured
    last peaks 0.4666 N, against 0.4868 and 0.4606)."""
    s = load_all()[NAME].settings
    above = peaks(native.run(s, T, rtol=1e-10))
    whole = peaks(native.run(s | {"dCa_fc": 0.0}, T, rtol=1e-10))
    none = peaks(native.run(s | {"k_fc": 0.0}, T, rtol=1e-10))
    assert np.all(np.diff(above) > 0.0)
    assert np.all(above[1:] < whole[1:]) and np.all(above[1:] > none[1:])


def test_the_reference_splits_the_force_as_the_form_says():
    """eq.active against eq. (8)'s f_ce at the two thresholds, composed here by hand, at calcium
    below, between and above the thresholds, with the force-length and a length-dependent
    threshold on (the slopes by Ca and x_ce against central differences)."""
    p = resolve({"dCa_fc": 0.5, "g_fc": -2.0, "k_fc": 0.01, "fl_w": 3e-3, "x_opt": 1e-3, "a_cl": 100.0})
    x_ce, fc = 2e-3, 0.8
    w = 1.0 - p["g_fc"] * (1.0 - fc)
    for ca in (0.01, 0.3, 0.7, 3.0):
        th = p["Ca_th"] * np.exp(p["a_cl"] * (x_ce - p["x_opt"]))
        fl = np.exp(-((x_ce - p["x_opt"]) / p["fl_w"]) ** 2)
        hand = fl * (eq.f_ce(ca, p, th) + (w - 1.0) * eq.f_ce(ca, p, th + p["dCa_fc"]))
        f, by_ca, by_x, fresh = eq.active(ca, x_ce, fc, p)
        assert f == pytest.approx(hand, rel=1e-13, abs=1e-15)
        assert fresh == pytest.approx(fl * eq.f_ce(ca, p, th + p["dCa_fc"]), rel=1e-13, abs=1e-15)
        h = 1e-7
        num_ca = (eq.active(ca + h, x_ce, fc, p)[0] - eq.active(ca - h, x_ce, fc, p)[0]) / (2 * h)
        hx = 1e-9
        num_x = (eq.active(ca, x_ce + hx, fc, p)[0] - eq.active(ca, x_ce - hx, fc, p)[0]) / (2 * hx)
        assert by_ca == pytest.approx(num_ca, rel=1e-6, abs=1e-9)
        assert by_x == pytest.approx(num_x, rel=1e-5, abs=1e-6)


def test_the_paper_scheme_carries_it():
    """Euler at dt = 1e-5 s against the reference: within 1.2x the scheme's own error on the same
    twitches with dCa_fc = 0 (the staircase's test, whose error is the twitches' on the grid)."""
    err, own = scheme_errors(NAME, {"dCa_fc": 0.0})
    assert err <= 1.2 * own
    assert err <= 0.015


def test_a_negative_offset_is_refused(native):
    """Below 0 the second threshold would sit under the first: refused, naming dCa_fc."""
    with pytest.raises(eq.ModelError, match=r"dCa_fc"):
        native.run({"amplitude": 6.6, "k_fc": 0.01, "g_fc": -1.0, "dCa_fc": -0.1}, [0.1])


def test_the_fit_takes_the_offset_into_the_potentiation_stage():
    """Named with --potentiation, dCa_fc is one of the stage's numbers: held (at its base value) in the
    fit without the potentiation, where it would act on nothing, and counted in its choice."""
    from muscle_fmu.fit import identify, potentiation
    named = identify.FitConfig(fitted=["f_max", "dCa_fc"], potentiation="auto")
    assert potentiation.stage_for(named).names == ("k_fc", "tau_fc", "g_fc", "dCa_fc")
    assert potentiation.stage_for(identify.FitConfig(fitted=["f_max"])).names == ("k_fc", "tau_fc", "g_fc")


@pytest.mark.parametrize("extra, refused", [([], True), (["--potentiation", "on"], False),
                                            (["--set", "k_fc=0.01", "--set", "g_fc=-1"], False)])
def test_the_offset_without_a_capacity_is_refused(tmp_path, capsys, extra, refused):
    """dCa_fc fitted where nothing turns the capacity on: an error naming dCa_fc and what would do,
    exit 2, no output; with the potentiation or a capacity set it passes that check."""
    from muscle_fmu import cli
    trial = tmp_path / "t.csv"
    tr = reference.simulate({"train_duration": 0.001}, 0.2, dt_out=1e-3)
    np.savetxt(trial, np.column_stack([tr.time, tr["f"]]), delimiter=",", header="time,f", comments="")
    trial.with_suffix(".json").write_text('{"amplitude": 6.6, "train_duration": 0.001}')
    out = tmp_path / "fit.json"
    code = cli.main(["identify", str(trial), "--fit", "f_max,dCa_fc", "--starts", "1", "--screen", "0",
                     "--workers", "1", "--budget", "3", "--no-baseline", "--out", str(out), *extra])
    err = capsys.readouterr().err
    assert ("dCa_fc: the capacity's second threshold acts only where the force capacity does" in err) == refused
    assert code == (2 if refused else 0), err[-2000:]
    assert out.exists() != refused
