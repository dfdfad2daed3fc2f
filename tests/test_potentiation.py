"""The force capacity's gain g_fc (docs/model.md, section 5a): f_ce is multiplied by
1 - g_fc (1 - fc), where fc follows the capacity's law. At g_fc = 1 (the default) that is fc,
the capacity's fatigue, bit for bit as before; a negative g_fc makes the same state a
potentiation that grows with the release, up to 1 - g_fc. The tests hold the batch library to the
ODE reference (which applies the gain in its own Python) and to identities of the law that no
implementation detail shares: the state does not depend on the gain, and a gain of 0 is no
capacity at all."""
from __future__ import annotations

import numpy as np
import pytest

from muscle_fmu.model import equations as eq, paper_scheme, reference, reference_files
from muscle_fmu.model.protocols import load_all
from muscle_fmu.model.traces import Trace

PROTOCOLS = ["potentiation_staircase", "imposed_ssc_potentiation"]
T = np.arange(1, 1501) * 1e-3


@pytest.mark.parametrize("name", PROTOCOLS)
def test_batch_follows_the_reference(native, name):
    """Measured: |df| <= 2.2e-10 N, |dfc| <= 4.7e-11 (on the load spring with a_ms = 500 1/m, so
    g_fc dfc/dt enters k_s's rate; at an imposed length with the store); the potentiation moves
    the force by more than 1 % of its peak there, so the comparison sees it."""
    p, ref = load_all()[name], Trace.read_csv(reference_files.path_for(name))
    out = native.run(p.settings, ref.time, p.v_ext, outputs=("f", "fc"), rtol=1e-11, length=p.length)
    assert np.abs(out[:, 0] - ref["f"]).max() <= 1e-8
    assert np.abs(out[:, 1] - ref["fc"]).max() <= 1e-9
    fatigue = native.run(p.settings | {"g_fc": 1.0}, ref.time, p.v_ext, outputs=("f",), length=p.length)
    assert np.abs(fatigue - ref["f"]).max() > 0.01 * ref["f"].max()


def test_the_staircase_grows(native):
    """10 Hz twitches: with the potentiation each twitch's peak is above the one before (the
    capacity's state falls with every release, so 2 - fc rises); without it the peaks settle
    (measured: 0.4376 to 0.4868 N, against 0.4606 N from the third twitch on, within 8e-9
    relative from the fifth)."""
    p = load_all()["potentiation_staircase"]
    t = np.arange(1, 10_001) * 1e-4
    peaks = lambda f: np.array([f[(t >= k * 0.1) & (t < (k + 1) * 0.1)].max() for k in range(10)])
    on = peaks(native.run(p.settings, t, p.v_ext, rtol=1e-10))
    off = peaks(native.run(p.settings | {"k_fc": 0.0}, t, p.v_ext, rtol=1e-10))
    assert np.all(np.diff(on) > 0.0)
    assert on[-1] > 1.05 * off[-1]
    assert np.abs(off[4:] - off[-1]).max() <= 1e-6 * off[-1]


def test_the_state_does_not_depend_on_the_gain(native):
    """The gain acts on the force only: the capacity's state fc and calcium are the same numbers
    at g_fc = 1 (fatigue) and -2 (potentiation) on the capacity's tetanus; the forces differ."""
    p = load_all()["capacity_tetanus"]
    a = native.run(p.settings, T, outputs=("fc", "Ca", "f"))
    b = native.run(p.settings | {"g_fc": -2.0}, T, outputs=("fc", "Ca", "f"))
    assert np.array_equal(a[:, :2], b[:, :2])
    assert a[:, 0].min() < 0.9                   # the capacity does move
    assert b[:, 2].max() > a[:, 2].max() + 0.01


def test_a_gain_of_zero_is_no_capacity(native):
    """g_fc = 0: 1 - 0 (1 - fc) is 1 whatever fc does, and the capacity's term in k_s's rate is
    0 times dfc/dt: the force of k_fc = 0 (a_ms = 500 1/m, so that term is live), to the rounding
    of calcium's Taylor panels, which a capacity on takes where k_fc = 0 has closed forms
    (measured 3.6e-15 N)."""
    s = load_all()["potentiation_staircase"].settings
    a = native.run(s | {"g_fc": 0.0}, T, outputs=("f", "x"))
    b = native.run(s | {"k_fc": 0.0}, T, outputs=("f", "x"))
    assert np.abs(a[:, 0] - b[:, 0]).max() <= 1e-12
    assert np.abs(a[:, 1] - b[:, 1]).max() <= 1e-14


def test_off_ignores_the_gain(native, protos):
    """k_fc = 0 (the paper's model): fc stays 1, so any g_fc gives the same numbers."""
    p = protos["tetanus"]
    a = native.run(p.settings, T, outputs=("f", "x", "fc"))
    b = native.run(p.settings | {"g_fc": -5.0}, T, outputs=("f", "x", "fc"))
    assert np.array_equal(a, b)
    assert np.all(a[:, 2] == 1.0)


def test_a_gain_above_one_is_refused(native):
    """Above 1 the factor would go negative as fc falls: refused, naming g_fc and its range."""
    with pytest.raises(eq.ModelError, match=r"g_fc = 1\.5.*1"):
        native.run({"amplitude": 6.6, "k_fc": 0.01, "g_fc": 1.5}, [0.1])


def scheme_errors(name: str, plain: dict) -> tuple[float, float]:
    """Euler's largest force error relative to the peak on protocol `name` against its reference
    trace, and on the same protocol with `plain` set against the reference solver's own run."""
    p = load_all()[name]
    ref = Trace.read_csv(reference_files.path_for(name))
    err = np.abs(paper_scheme.simulate(p.settings, p.stop_time)["f"] - ref["f"]).max() / ref["f"].max()
    settings = p.settings | plain
    own_ref = reference.simulate(settings, p.stop_time)["f"]
    return err, np.abs(paper_scheme.simulate(settings, p.stop_time)["f"] - own_ref).max() / np.max(own_ref)


def test_the_paper_scheme_carries_the_gain():
    """Euler at dt = 1e-5 s on the staircase, against the reference: its error relative to the peak
    no more than 1.2x its own without the capacity on the same twitches (measured 1.41 % and 1.29 %:
    the scheme's error here is the twitches' on the grid with a_ms = 500 1/m)."""
    err, own = scheme_errors("potentiation_staircase", {"k_fc": 0.0})
    assert err <= 1.2 * own
    assert err <= 0.015


@pytest.mark.parametrize("settings, message", [
    ({"potentiation": "on", "fatigue": "capacity"}, r"cannot be fitted beside --fatigue capacity"),
    ({"potentiation": "auto", "fatigue": "capacity"}, r"cannot be fitted beside --fatigue capacity"),
    ({"potentiation": "on", "fatigue": "auto"}, r"--potentiation on with --fatigue auto: .*--potentiation auto"),
    ({"potentiation": "maybe"}, r"--potentiation maybe: expected one of off, on, auto"),
    ({"potentiation": "auto", "activation": "smooth"}, r"--potentiation auto refines .*--activation smooth"),
])
def test_the_fit_refuses_what_does_not_combine(settings, message):
    """The potentiation takes the capacity's state: a clear error before any run, naming both."""
    from muscle_fmu.fit import identify
    with pytest.raises(eq.ModelError, match=message):
        identify.fit_any([], b"", identify.FitConfig(**settings))


# --- in a fit: tests/test_slow_buffer.py's synthetic rat bursts (six bursts of 3 pulses at 100 Hz,
# one every 1/14 s, and a 10-pulse train), with a potentiation in the truth or none.

POT_TRUTH = {"k_fc": 0.002, "tau_fc": 1.0, "g_fc": -1.0}


def test_the_synthetic_bursts_grow_as_workloopr_s_do(native):
    """Laid beside workloopR's loops, whose bursts' peaks above rest grow by 21-38 % from the first
    to the sixth (docs/identification.md): with the potentiation the synthetic muscle grows by
    36 %, every burst above the last (measured 1.195, 1.276, 1.321, 1.347, 1.362 of the first);
    without it by 7.5 %, all of it by the second burst."""
    from test_slow_buffer import _burst_peaks
    pot, plain = _burst_peaks(native, POT_TRUTH), _burst_peaks(native, {})
    assert 0.21 <= pot[-1] / pot[0] - 1.0 <= 0.38
    assert np.all(np.diff(pot) > 0.01 * pot[0])
    assert plain[-1] / plain[0] - 1.0 < 0.1 and abs(plain[-1] - plain[1]) < 0.01 * plain[1]


@pytest.mark.slow
@pytest.mark.parametrize("truth, kept", [(POT_TRUTH, "on"), ({}, "off")], ids=["potentiation", "none"])
def test_auto_keeps_the_potentiation_only_where_the_muscle_has_it(native, fmu_path, tmp_path, truth, kept):
    """--potentiation auto keeps it where the truth has one and finds it within 10 %, and holds it
    off where the truth has none; the JSON says which. Measured: from its start the search reaches
    k_fc 0.001999 L/mol, tau_fc 0.9997 s, g_fc -0.9998 (the cost from R2 0.987 to the noise's, 14 s);
    without one the potentiation's fit ends at 0.997 of the cost without it, g_fc -0.0006."""
    from muscle_fmu.fit import potentiation
    from test_slow_buffer import check_stage, fit_bursts
    doc = fit_bursts(native, fmu_path, tmp_path, truth, "--potentiation")
    check_stage(doc, "potentiation", "potentiation", potentiation.NAMES, truth, kept, "k_fc")
