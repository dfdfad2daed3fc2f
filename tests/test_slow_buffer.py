"""The second, slow calcium buffer (k_buf2, Ca_buf2, tau_buf2; docs/model.md, section 10a): the
same law as the buffer's, beside it, from the same free calcium. The core carries it on the
Taylor panels with the other stages; these tests hold it to the ODE reference and to two
identities of the law that no implementation detail shares: either buffer alone with the same
values gives the same muscle, and two equal buffers are one of twice the rate and capacity."""
from __future__ import annotations

import numpy as np
import pytest

from fmu_util import model_exchange_on_reference
from muscle_fmu.model import equations as eq, paper_scheme, reference, reference_files
from muscle_fmu.model.protocols import load_all
from muscle_fmu.model.traces import Trace

PROTOCOLS = ["slow_buffer_tetanus", "imposed_ssc_slow_buffer"]
T = np.arange(1, 1201) * 5e-4
TETANUS = {"amplitude": 6.6, "frequency": 35.0, "k_l": 100.0}
BUFFER = {"k": 60.0, "Ca_buf": 3.0, "tau_buf": 0.25}     # the calcium of TETANUS peaks at 5.1 mol/L


def _buffer(which: str, k: float, cap: float, tau: float) -> dict:
    return {f"k_buf{which}": k, f"Ca_buf{which}": cap, f"tau_buf{which}": tau}


@pytest.mark.parametrize("name", PROTOCOLS)
def test_batch_follows_the_reference(native, name):
    """Measured: |df| <= 1.4e-10 N, |dCa| <= 2.4e-9 mol/L (both buffers on the load spring; the
    slow one alone with the store and the activation at an imposed length); the slow buffer
    lowers calcium's peak there by 0.06 and 1.05 mol/L, so the comparison sees it."""
    p, ref = load_all()[name], Trace.read_csv(reference_files.path_for(name))
    out = native.run(p.settings, ref.time, p.v_ext, outputs=("f", "Ca", "Ca_act"), rtol=1e-11, length=p.length)
    assert np.abs(out[:, 0] - ref["f"]).max() <= 1e-8
    assert np.abs(out[:, 1] - ref["Ca"]).max() <= 5e-9
    if "Ca_act" in ref.data:
        assert np.abs(out[:, 2] - ref["Ca_act"]).max() <= 5e-9
    without = native.run(p.settings | {"k_buf2": 0.0}, ref.time, p.v_ext, outputs=("Ca",), length=p.length)
    assert ref["Ca"].max() < without.max() - 0.05


@pytest.mark.parametrize("mechanics", ["spring", "imposed"])
def test_either_buffer_alone_is_the_same_muscle(native, mechanics):
    """The two buffers obey one law: the slow one alone with the buffer's values gives the buffer's
    calcium and force, through the core's separate series and panel bounds (measured: equal to
    rounding, 1e-15 of calcium's peak)."""
    s = dict(TETANUS)
    length = None
    if mechanics == "imposed":
        proto = load_all()["imposed_ssc_slow_buffer"]
        s = {n: v for n, v in proto.settings.items() if not n.endswith("buf2")}
        length = proto.length
    a = native.run(s | _buffer("", *BUFFER.values()), T, outputs=("f", "Ca"), rtol=1e-11, length=length)
    b = native.run(s | _buffer("2", *BUFFER.values()), T, outputs=("f", "Ca"), rtol=1e-11, length=length)
    assert np.abs(a[:, 1] - b[:, 1]).max() <= 1e-12 * np.abs(a[:, 1]).max()
    assert np.abs(a[:, 0] - b[:, 0]).max() <= 1e-11


def test_two_equal_buffers_are_one_of_twice_the_rate_and_capacity(native):
    """Both buffers at (k, C, tau) bind alike (their fractions obey the same equation from the same
    rest), and together take 2 (k Ca (1 - b) - C b/tau) from calcium: the buffer of (2k, 2C, tau)
    alone, whose fraction obeys that equation too. The core sums two coupled Taylor series where
    the single buffer has one (measured: 2e-15 of calcium's peak)."""
    k, cap, tau = BUFFER.values()
    both = native.run(TETANUS | _buffer("", k, cap, tau) | _buffer("2", k, cap, tau), T, outputs=("f", "Ca", "buf"),
                      rtol=1e-11)
    one = native.run(TETANUS | _buffer("", 2 * k, 2 * cap, tau), T, outputs=("f", "Ca", "buf"), rtol=1e-11)
    assert np.abs(both[:, 1] - one[:, 1]).max() <= 1e-12 * one[:, 1].max()
    assert np.abs(both[:, 2] - one[:, 2]).max() <= 1e-12
    assert np.abs(both[:, 0] - one[:, 0]).max() <= 1e-11
    single = native.run(TETANUS | _buffer("", k, cap, tau), T, outputs=("Ca",), rtol=1e-11)
    assert np.abs(one[:, 1] - single).max() > 0.1       # the second buffer does change calcium


def test_off_ignores_its_other_values(native):
    """k_buf2 = 0 is off whatever Ca_buf2 and tau_buf2 say: the same numbers as the defaults."""
    a = native.run(TETANUS, T, outputs=("f", "Ca", "Ca_act"))
    b = native.run(TETANUS | {"Ca_buf2": 1e-3, "tau_buf2": 1e-4}, T, outputs=("f", "Ca", "Ca_act"))
    assert np.array_equal(a, b)


def test_a_slow_buffer_too_fast_for_the_solver_is_refused(native):
    """Its binding rate above STORE_MAX_RATE_TAU/tau: an error naming k_buf2 and Ca_buf2."""
    with pytest.raises(eq.ModelError, match=r"calcium buffer: k_buf2 = 100000 1/s with Ca_buf2 = 0.01 mol/L.*"
                                            r"expected a larger Ca_buf2 or a smaller k_buf2"):
        native.run(TETANUS | {"k_buf2": 1e5, "Ca_buf2": 0.01}, [0.3])


def test_model_exchange_calcium_is_exact_whatever_the_host_tolerance(unzipped):
    """buf2 is a stage, not a host state: at rtol 1e-3 calcium is still the reference's."""
    run, ref = model_exchange_on_reference(unzipped, "slow_buffer_tetanus", 1e-3)
    assert np.abs(run["Ca"] - ref["Ca"]).max() <= 5e-9


def test_the_paper_scheme_carries_the_slow_buffer():
    """Euler at dt = 1e-5 s: force within 1 % of the reference's peak, and calcium no further off
    than the scheme is without the slow buffer (its own error, the pulse edges on the grid; measured
    4.43 % and 4.42 % of the peak)."""
    p = load_all()["slow_buffer_tetanus"]
    ref = Trace.read_csv(reference_files.path_for("slow_buffer_tetanus"))
    euler = paper_scheme.simulate(p.settings, p.stop_time)
    assert np.abs(euler["f"] - ref["f"]).max() <= 0.01 * ref["f"].max()
    fast = p.settings | {"k_buf2": 0.0}
    own = np.abs(paper_scheme.simulate(fast, p.stop_time)["Ca"] - reference.simulate(fast, p.stop_time)["Ca"]).max()
    assert np.abs(euler["Ca"] - ref["Ca"]).max() <= 1.05 * own


# --- in a fit: --slow-buffer auto on rat-like isometric trials (tests/test_activation.py's
# synthetic rat, the rats' 5 ms stimulator marks): six bursts of 3 pulses at 100 Hz, one every
# 1/14 s, and a 10-pulse train at 100 Hz.

SLOW_TRUTH = {"k_buf2": 45.0, "Ca_buf2": 340.0, "tau_buf2": 1.0}   # k_buf2 at RAT's k_rec, tau_buf2 longer
# than the trials; the bursts' calcium (its integral about 7.5 mol.s/L) half fills it
PERIOD, T_STOP = 1.0 / 14.0, 0.7


def _bursts():
    return [0.1 + c * PERIOD + j / 100.0 for c in range(6) for j in range(3)]


def _slow_trials(native, folder, extra: dict) -> list:
    from test_activation import rat_trial
    rng = np.random.default_rng(5)
    folder.mkdir()
    t = np.arange(0.0, T_STOP, 5e-4)
    return [rat_trial(native, folder / f"{name}.csv", t, np.full(len(t), 0.045), onsets, extra, rng)
            for name, onsets in (("bursts", _bursts()), ("train", [0.1 + j * 0.01 for j in range(10)]))]


def _burst_peaks(native, extra: dict) -> np.ndarray:
    """Each burst's peak above rest on the bursts trial, without noise."""
    from muscle_fmu.fit import trials
    from test_activation import RAT, marked_pulses
    t = np.arange(0.0, T_STOP, 5e-4)
    _, steps = marked_pulses(t, _bursts())
    f = native.run({**RAT, **extra, "amplitude": 0.0}, t, steps, length=trials.length_knots(t, np.full(len(t), 0.045)))
    windows = [(t >= 0.1 + c * PERIOD) & (t < 0.1 + (c + 1) * PERIOD) for c in range(6)]
    return np.array([f[w].max() for w in windows]) - f[t < 0.1].mean()


def test_the_synthetic_bursts_grow_as_workloopr_s_do(native):
    """Laid beside workloopR's loops, whose bursts' peaks above rest grow by 21-38 % from the first
    to the sixth and whose work grows on every cycle (docs/identification.md): the synthetic
    muscle with the slow buffer grows by 35 %, burst after burst; without it by 7 %, all of it by
    the second burst (the mechanics' summation), as the fits without it predict the loops."""
    slow, plain = _burst_peaks(native, SLOW_TRUTH), _burst_peaks(native, {})
    assert 0.21 <= slow[-1] / slow[0] - 1.0 <= 0.38
    assert np.all(np.diff(slow) > 0.02 * slow[0])
    assert plain[-1] / plain[0] - 1.0 < 0.1 and abs(plain[-1] - plain[1]) < 0.01 * plain[1]


def fit_bursts(native, fmu_path, tmp_path, truth: dict, flag: str) -> dict:
    """identify's JSON for the bursts and the train made with `truth`, fitted with `flag` (a stage's
    auto choice) and everything but RAT_FITTED held at the truth."""
    import json

    from muscle_fmu import cli
    from test_activation import RAT, RAT_COLUMNS, RAT_FITTED
    paths = _slow_trials(native, tmp_path / "trials", truth)
    out = tmp_path / "fit.json"
    held = [a for n, v in RAT.items() if n not in RAT_FITTED and n != "mechanics" for a in ("--set", f"{n}={v}")]
    assert cli.main(["identify", *map(str, paths), "--columns", RAT_COLUMNS, "--fit", ",".join(RAT_FITTED),
                     "--fmu", str(fmu_path), "--out", str(out), "--workers", "1", "--quiet", flag, *held]) == 0
    return json.loads(out.read_text())


def check_stage(doc: dict, field: str, label: str, names, truth: dict, kept: str, off: str) -> None:
    """The stage's choice as the truth asks: kept and found within 10 %, or held off (`off` at 0)
    with its fit no better than the rule allows."""
    from muscle_fmu.fit import buffer
    choice = doc[field]
    assert choice["chosen"] == kept and choice["label"] == label
    assert (set(names) <= set(doc["fitted"])) == (kept == "on")
    if kept == "on":
        for name, value in truth.items():
            assert doc["parameters"][name] == pytest.approx(value, rel=0.10)
    else:
        assert doc["parameters"][off] == 0.0
        assert not choice["error"] and choice["cost"]["on"] >= buffer.SUPPORT * choice["cost"]["off"]


@pytest.mark.slow
@pytest.mark.parametrize("truth, kept", [(SLOW_TRUTH, "on"), ({}, "off")], ids=["slow_buffer", "none"])
def test_auto_keeps_the_slow_buffer_only_where_the_muscle_has_it(native, fmu_path, tmp_path, truth, kept):
    """--slow-buffer auto keeps it where the truth has one (and finds it within 10 %) and holds it
    off where the truth has none; the JSON says which. Measured: from its start the search reaches
    k_buf2 44.99 1/s, Ca_buf2 340 mol/L, tau_buf2 1.00 s, the cost from R2 0.959 to the noise's;
    without one the slow buffer's fit ends at 1.015 of the cost without it (27 s for both)."""
    from muscle_fmu.fit import buffer
    doc = fit_bursts(native, fmu_path, tmp_path, truth, "--slow-buffer")
    check_stage(doc, "slow_buffer", "slow calcium buffer", buffer.SLOW_NAMES, truth, kept, "k_buf2")
