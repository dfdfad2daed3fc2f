"""The activation's second lag (tau_act2; docs/model.md, section 7): Ca_act follows calcium
through two first-order lags in series. The core carries it on the store's Taylor panels on
every piece; these tests hold it to the ODE reference, to the analytic impulse response of two
lags and to the symmetry of two linear lags in series, and check the fit's choice of it."""
from __future__ import annotations

import json

import numpy as np
import pytest

from muscle_fmu.fit import activation
from fmu_util import model_exchange_on_reference
from muscle_fmu.model import equations as eq, paper_scheme, reference_files
from muscle_fmu.model.params import resolve
from muscle_fmu.model.protocols import load_all
from muscle_fmu.model.traces import Trace
from test_activation import _rat_command, _rat_like

PROTOCOLS = ["second_lag_tetanus", "imposed_ssc_second_lag"]
TWITCH = {"amplitude": 6.6, "train_duration": 1e-3}       # one pulse at t = 0; its release ends by 40 ms
AFTER = np.array([0.04, 0.045, 0.05, 0.06, 0.07, 0.09, 0.12, 0.2, 0.3])   # s: calcium only decays here


@pytest.mark.parametrize("name", PROTOCOLS)
def test_batch_follows_the_reference(native, name):
    """Measured: |df| <= 1.2e-10 N, |dCa| <= 2.5e-9, |dCa_act| <= 1.5e-9 mol/L (the load spring
    with the store, and the imposed length with the buffer)."""
    p, ref = load_all()[name], Trace.read_csv(reference_files.path_for(name))
    out = native.run(p.settings, ref.time, p.v_ext, outputs=("f", "Ca", "Ca_act"), rtol=1e-11, length=p.length)
    assert np.abs(out[:, 0] - ref["f"]).max() <= 1e-8
    assert np.abs(out[:, 1] - ref["Ca"]).max() <= 5e-9
    assert np.abs(out[:, 2] - ref["Ca_act"]).max() <= 5e-9
    one = load_all()[name].settings | {"tau_act2": 0.0}
    single = native.run(one, ref.time, p.v_ext, outputs=("f", "Ca_act"), rtol=1e-11, length=p.length)[:, 1]
    peak = lambda y: ref.time[np.argmax(y)]
    assert peak(ref["Ca_act"]) > peak(single)       # the second lag does lag: Ca_act peaks later


@pytest.mark.parametrize("name", PROTOCOLS)
def test_two_lags_in_series_commute(native, name):
    """Two linear lags from rest give the same output in either order (their transfer functions
    multiply), while the core's intermediate state differs: tau_act and tau_act2 swapped give
    the same Ca_act and force (measured: 2.6e-15 of Ca_act's peak, 1.8e-14 N)."""
    p = load_all()[name]
    t = np.arange(1, 1201) * 5e-4
    swapped = {**p.settings, "tau_act": p.settings["tau_act2"], "tau_act2": p.settings["tau_act"]}
    a = native.run(p.settings, t, p.v_ext, outputs=("f", "Ca_act"), rtol=1e-11, length=p.length)
    b = native.run(swapped, t, p.v_ext, outputs=("f", "Ca_act"), rtol=1e-11, length=p.length)
    assert np.abs(a[:, 1] - b[:, 1]).max() <= 1e-12 * np.abs(a[:, 1]).max()
    assert np.abs(a[:, 0] - b[:, 0]).max() <= 1e-11


@pytest.mark.parametrize("lags", [(0.012, 0.004), (0.006, 0.006)], ids=["distinct", "equal"])
def test_after_the_release_ca_act_is_two_lags_of_a_decaying_exponential(native, lags):
    """After the twitch's release calcium is Ca(t1) e^{-k s}; through lags of rates b, b2 it gives
    Ca_act(t1 + s) = A e^{-k s} + B e^{-b s} + D e^{-b2 s} with A = Ca(t1) b b2 / ((b - k)(b2 - k))
    (equal rates: B e^{-b s} + D s e^{-b s}), B and D set by the lags' states at t1. A is fixed
    by theory; B and D by least squares: the rest is rounding (measured 1e-15 of Ca_act)."""
    tau, tau2 = lags
    s_set = {**TWITCH, "tau_act": tau, "tau_act2": tau2}
    k, b, b2 = eq.k_rec(resolve(s_set)), 1.0 / tau, 1.0 / tau2
    out = native.run(s_set, AFTER, outputs=("Ca", "Ca_act"), rtol=1e-12)
    s, ca1 = AFTER - AFTER[0], out[0, 0]
    assert out[:, 0] == pytest.approx(ca1 * np.exp(-k * s), rel=1e-12)
    rest = out[:, 1] - ca1 * b * b2 / ((b - k) * (b2 - k)) * np.exp(-k * s)
    basis = np.column_stack([np.exp(-b * s), (s if b == b2 else 1.0) * np.exp(-b2 * s)])
    coef = np.linalg.lstsq(basis, rest, rcond=None)[0]
    assert np.abs(basis @ coef - rest).max() <= 1e-12 * np.abs(out[:, 1]).max()


def test_a_held_release_takes_both_lags_to_calcium_s_equilibrium(native):
    """v_ext = -3.6 V from 0.1 s on: calcium goes to a_c1 d / k_rec, and Ca_act through both lags
    to the same value (the long release piece is on the panels throughout)."""
    s = {"amplitude": 0.0, "tau_act": 0.02, "tau_act2": 0.008}
    p = resolve(s)
    ca_inf = p["a_c1"] * (p["C"] * 3.6 - p["q_th"]) / eq.k_rec(p)
    out = native.run(s, [1.2], [(0.1, -3.6)], outputs=("Ca", "Ca_act"), rtol=1e-11)[0]
    assert out == pytest.approx([ca_inf, ca_inf], rel=1e-9)


def test_model_exchange_ca_act_is_exact_whatever_the_host_tolerance(unzipped):
    """Ca_lag and Ca_act are stages, not host states: at rtol 1e-3 Ca_act is the reference's."""
    run, ref = model_exchange_on_reference(unzipped, "second_lag_tetanus", 1e-3)
    assert np.abs(run["Ca_act"] - ref["Ca_act"]).max() <= 5e-9


def test_the_paper_scheme_carries_the_second_lag():
    """Euler at dt = 1e-5 s: within 1 % of the reference's peak force, and Ca_act no further off
    than the scheme's calcium (two lags smooth the error they are given)."""
    p = load_all()["second_lag_tetanus"]
    ref = Trace.read_csv(reference_files.path_for("second_lag_tetanus"))
    euler = paper_scheme.simulate(p.settings, p.stop_time)
    assert np.abs(euler["f"] - ref["f"]).max() <= 0.01 * ref["f"].max()
    rel = {c: np.abs(euler[c] - ref[c]).max() / ref[c].max() for c in ("Ca", "Ca_act")}
    assert rel["Ca_act"] <= rel["Ca"]


@pytest.mark.parametrize("settings, message", [
    ({"tau_act2": 0.005}, r"tau_act2 = 0.005 s with tau_act = 0: the second lag is the activation's; "
                          r"expected tau_act2 = 0 or tau_act at least 0.0001 s"),
    ({"tau_act": 0.01, "tau_act2": 5e-5}, r"tau_act2 = 5e-05 s; expected 0 \(one lag\) or at least 0.0001 s"),
])
def test_a_second_lag_the_core_cannot_take_is_refused(native, settings, message):
    with pytest.raises(eq.ModelError, match=message):
        native.run(settings, [0.1])


# --- in a fit: --activation auto tries the second lag where it keeps the first

@pytest.mark.slow
@pytest.mark.parametrize("lags, kept", [({"tau_act": 0.012, "tau_act2": 0.006}, "on"),
                                        ({"tau_act": 0.012}, "off")], ids=["two_lags", "one_lag"])
def test_auto_keeps_the_second_lag_only_where_the_muscle_has_it(native, fmu_path, tmp_path, lags, kept):
    """A rat-like muscle with two lags (12 and 6 ms): auto keeps the first, then the second, which
    takes the cost to 1.6 % of the one-lag fit's; with one lag it keeps the first and holds the
    second off (it lowers the cost by no more than chance). The JSON says which.
    Measured with two lags: tau_act 13.1, tau_act2 5.2 ms, the lags' sum (the mean delay) within
    2 % of the truth's and their product within 6 %; the cost 37x the noise's, not at it: the
    search stops early in the lags' narrow valley (tests/test_buffer.py's xfail names the cause,
    the difference step), so the split between the lags is looser than their sum.
    Laid beside the rats: the one-lag muscle's 100 Hz plateau ripples as they do (median period RMS
    above 50 Hz 5.6 and 6.2 mN; the rats' ISOM trains 5.2 and 7.5 mN), the two-lag one less (1.45
    and 1.73 mN): a smoother muscle than either rat, where the second lag is easy to see."""
    out = tmp_path / "fit.json"
    more = {n: v for n, v in lags.items() if n != "tau_act"}
    paths = _rat_like(native, tmp_path, lags["tau_act"], more, seed=11)   # test_activation's pair, two lags
    assert _rat_command(paths, out, fmu_path, "--activation", "auto") == 0
    doc = json.loads(out.read_text())
    act = doc["activation"]
    assert act["chosen"] == "on" and act["second"] == kept
    assert ("tau_act2" in doc["fitted"]) == (kept == "on")
    if kept == "on":
        assert act["cost"]["two"] < 0.05 * act["cost"]["on"]
        fitted = doc["parameters"]["tau_act"], doc["parameters"]["tau_act2"]
        assert sum(fitted) == pytest.approx(sum(lags.values()), rel=0.05)
        assert fitted[0] * fitted[1] == pytest.approx(lags["tau_act"] * lags["tau_act2"], rel=0.15)
    else:
        assert act["cost"]["two"] >= activation.SUPPORT * act["cost"]["on"]
        assert doc["parameters"]["tau_act2"] == 0.0
        assert doc["parameters"]["tau_act"] == pytest.approx(lags["tau_act"], rel=0.1)


@pytest.mark.parametrize("mode", ["auto", "smooth"])
def test_a_held_second_lag_with_a_mode_that_fits_the_stage_off_first_is_refused(mode):
    """auto and smooth fit without the stage first, where tau_act2 > 0 is refused by the core: they
    say so before any fit, and name --activation on."""
    from muscle_fmu.fit import identify
    config = identify.FitConfig(fitted=["f_max"], base={"tau_act2": 0.005}, activation=mode, progress=False)
    runs = []
    with pytest.raises(eq.ModelError, match=rf"--set tau_act2 with --activation {mode}: .* give --activation on"):
        (activation.choose if mode == "auto" else activation.smooth)([], b"", config, lambda *a: runs.append(a))
    assert runs == []

