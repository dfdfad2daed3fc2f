"""The calcium buffer (docs/model.md, section 10): a saturable buffer that binds free calcium,
dbuf/dt = (k_buf/Ca_buf) Ca (1 - buf) - buf/tau_buf, and calcium loses Ca_buf dbuf/dt. Off
(k_buf = 0) nothing changes (the paper's protocols' references are unchanged and have no buf
column, tests/test_reference.py); on, the batch library agrees with the reference solver,
which integrates buf as an ODE state, and with analytic results: the total calcium falls only
through k_rec, a buffer far from full is linear (two exponentials), and a held release ends
at the equilibrium of release, recovery and binding. In a fit, --buffer auto keeps it where
rat-like trials have one (and finds it from its start) and holds it off where they have none."""
import json
import os
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from muscle_fmu import cli
from muscle_fmu.fit import buffer, identify, trials
from fmu_util import model_exchange_on_reference, open_fmu3, start3
from muscle_fmu.model import equations as eq, paper_scheme, reference_files
from muscle_fmu.model.params import resolve
from muscle_fmu.model.protocols import load_all
from muscle_fmu.model.traces import Trace
from muscle_fmu.model.variables import VALUE_REFERENCE as VR
from test_activation import RAT, RAT_COLUMNS, RAT_NOISE, marked_pulses, rat_trial
from test_fit_starts import COLUMNS

TWITCH = {"amplitude": 6.6, "train_duration": 1e-3}       # one pulse at t = 0
BUFFER = {"k_buf": 50.0, "Ca_buf": 2.5, "tau_buf": 0.3}


@pytest.mark.parametrize("name", ["buffer_tetanus", "imposed_ssc_buffer"])
def test_batch_follows_the_reference(native, name):
    """Measured: |df| <= 4.5e-9 N, |dCa| <= 2.4e-9 mol/L, |dbuf| <= 1.8e-10 (load spring)."""
    p, ref = load_all()[name], Trace.read_csv(reference_files.path_for(name))
    out = native.run(p.settings, ref.time, p.v_ext, outputs=("f", "Ca", "buf"), rtol=1e-11, length=p.length)
    assert np.abs(out[:, 0] - ref["f"]).max() <= 2e-8
    assert np.abs(out[:, 1] - ref["Ca"]).max() <= 1e-8
    assert np.abs(out[:, 2] - ref["buf"]).max() <= 1e-9
    assert ref["buf"].max() > 0.9              # the protocols do fill the buffer: it saturates


def test_off_is_the_paper_model(native, protos):
    """k_buf = 0: the buffer's other parameters change nothing, bit for bit, and buf is 0."""
    p = protos["tetanus"]
    t = np.arange(1, 601) * 1e-3
    plain = native.run(p.settings, t, outputs=("f", "Ca", "buf"))
    other = native.run({**p.settings, "Ca_buf": 0.01, "tau_buf": 1e-4}, t, outputs=("f", "Ca", "buf"))
    assert np.array_equal(plain, other)
    assert np.all(plain[:, 2] == 0.0)


def test_total_calcium_falls_only_through_the_recovery(native):
    """After the twitch's release, d(Ca + Ca_buf buf)/dt = -k_rec Ca: the buffer moves calcium
    but makes or loses none. The integral of Ca by Simpson's rule on a 10 us grid (measured
    agreement 2.8e-15)."""
    s = {**TWITCH, **BUFFER}
    k = eq.k_rec(resolve(s))
    t = 0.04 + np.arange(0, 20_001) * 1e-5            # 40 ms to 240 ms: no release
    out = native.run(s, t, outputs=("Ca", "buf"), rtol=1e-12)
    total = out[:, 0] + BUFFER["Ca_buf"] * out[:, 1]
    h = t[1] - t[0]
    integral = h / 3 * (out[0, 0] + out[-1, 0] + 4 * out[1:-1:2, 0].sum() + 2 * out[2:-1:2, 0].sum())
    assert out[:, 1].max() > 0.01                     # the buffer holds calcium here
    assert total[-1] - total[0] == pytest.approx(-k * integral, rel=1e-9)


def test_a_buffer_far_from_full_is_linear(native):
    """Ca_buf = 1e6 mol/L against a peak calcium of about 5: (1 - buf) is 1 within 2e-6, so after
    the release (Ca, B = Ca_buf buf) follow d/dt (Ca, B) = [[-(k + k_buf), 1/tau_buf],
    [k_buf, -1/tau_buf]] (Ca, B): the matrix exponential from the values at 40 ms (measured
    within 9.7e-7, of the nonlinearity's 2e-6)."""
    s = {**TWITCH, "k_buf": 80.0, "Ca_buf": 1e6, "tau_buf": 0.05}
    k = eq.k_rec(resolve(s))
    times = np.array([0.04, 0.045, 0.06, 0.1, 0.3])
    out = native.run(s, times, outputs=("Ca", "buf"), rtol=1e-12)
    y0 = np.array([out[0, 0], s["Ca_buf"] * out[0, 1]])
    a = np.array([[-(k + s["k_buf"]), 1.0 / s["tau_buf"]], [s["k_buf"], -1.0 / s["tau_buf"]]])
    expected = np.array([expm(a * (t - times[0])) @ y0 for t in times])
    assert out[:, 0] == pytest.approx(expected[:, 0], rel=1e-5)
    assert s["Ca_buf"] * out[:, 1] == pytest.approx(expected[:, 1], rel=1e-5)
    assert expected[-1, 1] > expected[-1, 0]          # late on, most of the calcium is bound


def test_a_held_release_ends_at_the_equilibrium(native):
    """v_ext = -3.6 V from 0.1 s on: the release a_c1 d is constant on the delayed side. At
    equilibrium the buffer's binding balances its unbinding, so the recovery alone balances the
    release: Ca = a_c1 d / k_rec, and buf = kq Ca / (kq Ca + 1/tau_buf) with kq = k_buf/Ca_buf.
    Twelve tau_buf after the start: within 1e-9 (measured 3.8e-15). One long release piece of
    2.4 s: the panels' window slides, and past the transient they need not resolve tau."""
    s = {"amplitude": 0.0, **BUFFER, "tau_buf": 0.2}
    p = resolve(s)
    ca = p["a_c1"] * (p["C"] * 3.6 - p["q_th"]) / eq.k_rec(p)
    kq = s["k_buf"] / s["Ca_buf"]
    out = native.run(s, [2.5], [(0.1, -3.6)], outputs=("Ca", "buf"), rtol=1e-11)[0]
    assert out == pytest.approx([ca, kq * ca / (kq * ca + 1.0 / s["tau_buf"])], rel=1e-9)


def test_the_paper_scheme_carries_the_buffer(protos):
    """Euler at dt = 1e-5 s against the reference: within 1 % of the peak force and of the
    buffer's range (it integrates what the buffer binds out of its exact calcium step)."""
    p = protos["buffer_tetanus"]
    ref = Trace.read_csv(reference_files.path_for("buffer_tetanus"))
    euler = paper_scheme.simulate(p.settings, p.stop_time)
    assert np.abs(euler["f"] - ref["f"]).max() <= 0.01 * ref["f"].max()
    assert np.abs(euler["buf"] - ref["buf"]).max() <= 0.01


def test_a_buffer_too_fast_for_the_solver_is_refused(native):
    """k_buf (1 + (Ca + Ca_buf buf)/Ca_buf) above STORE_MAX_RATE_TAU/tau (7.5e5 1/s): a clear
    error that names both parameters, not a silently wrong panel."""
    with pytest.raises(eq.ModelError, match=r"calcium buffer: k_buf = 100000 1/s with Ca_buf = 0.01 mol/L.*"
                                            r"expected a larger Ca_buf or a smaller k_buf"):
        native.run({"amplitude": 6.6, "frequency": 35.0, "k_buf": 1e5, "Ca_buf": 0.01}, [0.3])


def test_an_evaluation_far_back_is_the_walks_number(unzipped3):
    """A stiff buffer (k_buf 5e4 1/s, Ca_buf 1.4 mol/L, tau_buf 1 ms: panels of about 2.5 us) on
    the twitch's relaxation, 30-70 ms (its release at t_0, 20 ms), one piece of some 16,000 panels: calcium and buf at 401
    times evaluated in Model Exchange forwards, then backwards (from 1.3 ms back on, before the
    window of the last 512 panel ends: the piece's marks) and in a shuffled order are the same
    numbers, bit for bit: a resumed panel starts from the values the walk made there."""
    settings = {**TWITCH, "k_buf": 5e4, "Ca_buf": 1.4, "tau_buf": 1e-3}
    cs = open_fmu3(unzipped3, "CS", name="cs")
    start3(cs, settings)
    for k in range(30):
        cs.doStep(k * 1e-3, 1e-3)
    me = open_fmu3(unzipped3, "ME", name="me")
    start3(me, settings)
    me.updateDiscreteStates()
    me.enterContinuousTimeMode()
    me.setFMUState(me.deserializeFMUState(cs.serializeFMUState(cs.getFMUState())))
    times = 0.03 + np.arange(401) * 1e-4
    vrs = [VR["Ca"], VR["buf"]]

    def at(order):
        values = {}
        for k in order:
            me.setTime(float(times[k]))
            values[k] = me.getFloat64(vrs)
        return np.array([values[k] for k in range(len(times))])

    forwards = at(range(len(times)))
    assert forwards[0, 1] > 0.5 and forwards[-1, 0] < 0.5 * forwards[0, 0]    # bound, and decaying
    assert np.array_equal(at(range(len(times) - 1, -1, -1)), forwards)
    assert np.array_equal(at(np.random.default_rng(3).permutation(len(times))), forwards)


# --- in a fit: rat-like isometric trains (tests/test_activation.py's synthetic rat), 4 and 10
# pulses at two lengths. With the buffer below the synthetic muscle relaxes as the rats do: half
# its force 13.0 ms after the peak of 4 pulses and 27.5 ms after 10 (GMe1 and GMe2's isometric
# trains: 12.5-21.0 and 20.0-28.5 ms); without it 25.5 and 29.0 ms, the mechanics' own decay.

RAT_BUFFER = {"k_buf": 150.0, "tau_buf": 0.3}      # Ca_buf: twice the 4-pulse train's calcium peak
RAT_FITTED = ["f_max", "alpha", "k_s0", "a_mc1", "t_0"]
RATS = Path(os.environ.get("MUSCLE_FMU_RAT_GM_DIR", Path(__file__).resolve().parents[2] / "shared" / "data"
                           / "rat_gm"))
LENGTHS = (0.045, 0.0465)


def _train(n: int):
    t = np.arange(0.0, 0.65, 5e-4)
    gate, steps = marked_pulses(t, [0.2 + j * 0.01 for j in range(n)])
    return t, gate, steps


def _relaxation(t, f, stim: float) -> float:
    """From the peak to where the force has fallen by half its rise above rest."""
    rest = f[t < stim].mean()
    k = int(np.argmax(f))
    below = np.flatnonzero(f[k:] < rest + 0.5 * (f[k] - rest))
    return float(t[k + below[0]] - t[k])


@pytest.fixture(scope="module")
def rat_buffer(native) -> dict:
    t, _, steps = _train(4)
    ca = native.run({**RAT, "amplitude": 0.0}, t, steps, outputs=("Ca",), length=trials.length_knots(t, np.full(len(t), LENGTHS[0])))
    return {**RAT_BUFFER, "Ca_buf": 2.0 * float(ca.max())}


def _rat_trials(native, folder: Path, extra: dict) -> list[Path]:
    rng = np.random.default_rng(11)
    folder.mkdir()
    paths = []
    t = np.arange(0.0, 0.65, 5e-4)
    for length in LENGTHS:
        for n in (4, 10):
            paths.append(rat_trial(native, folder / f"isom_{n}_{len(paths)}.csv", t, np.full(len(t), length),
                                   [0.2 + j * 0.01 for j in range(n)], extra, rng))
    return paths


def test_the_synthetic_muscle_relaxes_as_the_rats_do(native, rat_buffer):
    """Laid beside the rats' 4- and 10-pulse isometric trains: each relaxation within their range."""
    files = sorted(RATS.glob("GMe*/ISOM/*.csv"))
    if not files:
        pytest.skip(f"rat_gm recordings not found at {RATS} (set MUSCLE_FMU_RAT_GM_DIR)")
    measured = {4: [], 10: []}
    for path in files:
        tr = trials.load(path, COLUMNS)
        n = len(trials.pulse_onsets(tr, {"amplitude": 6.6}))
        if n in measured:
            measured[n].append(_relaxation(tr.time, tr.data["f"], trials.first_stimulus(tr, {"amplitude": 6.6})))
    for n, times in measured.items():
        t, _, steps = _train(n)
        f = native.run({**RAT, **rat_buffer, "amplitude": 0.0}, t, steps,
                       length=trials.length_knots(t, np.full(len(t), LENGTHS[0])))
        assert min(times) <= _relaxation(t, f, 0.2) <= max(times), (n, times)


def _fit(paths, out: Path, fmu_path, choices=("--buffer",)) -> dict:
    held = [a for n, v in RAT.items() if n not in RAT_FITTED and n != "mechanics" for a in ("--set", f"{n}={v}")]
    code = cli.main(["identify", *map(str, paths), "--columns", RAT_COLUMNS, "--fit", ",".join(RAT_FITTED),
                     "--fmu", str(fmu_path), "--out", str(out), "--workers", "1", "--quiet", *choices, *held])
    assert code == 0
    return json.loads(out.read_text())


def test_auto_keeps_the_buffer_where_the_trials_have_one(native, rat_buffer, fmu_path, tmp_path, capsys):
    """From its start (k_buf at k_rec 45 1/s, Ca_buf at the 4-pulse peak 161 mol/L, tau_buf
    0.5 s) the search reaches the truth (150 1/s, 322 mol/L, 0.3 s), and auto keeps it (the fit
    without it is far worse: measured cost 1579 against 8.2e-4 N^2)."""
    doc = _fit(_rat_trials(native, tmp_path / "buffered", rat_buffer), tmp_path / "fit.json", fmu_path)
    assert doc["buffer"]["chosen"] == "on" and set(buffer.NAMES) <= set(doc["fitted"])
    for name, truth in rat_buffer.items():
        assert doc["parameters"][name] == pytest.approx(truth, rel=0.02)
        assert abs(doc["parameters"][name] - truth) <= 3.0 * doc["standard_error"][name]
    assert doc["buffer"]["cost"]["on"] < 0.01 * doc["buffer"]["cost"]["off"]
    assert "calcium buffer: on" in capsys.readouterr().out


def test_auto_holds_the_buffer_off_where_the_trials_have_none(native, fmu_path, tmp_path):
    doc = _fit(_rat_trials(native, tmp_path / "plain", {}), tmp_path / "fit.json", fmu_path)
    assert doc["buffer"]["chosen"] == "off" and not set(buffer.NAMES) & set(doc["fitted"])
    assert doc["parameters"]["k_buf"] == 0.0
    assert doc["buffer"]["cost"]["on"] >= buffer.SUPPORT * doc["buffer"]["cost"]["off"]


LAG = 0.010     # s: the activation lag of the lagged synthetic rat


def _recipe_fit(native, rat_buffer, fmu_path, folder: Path, lag: float) -> dict:
    """The rats' recipe (docs/identification.md, "With the activation stage as well"), --buffer on
    --activation auto, on the synthetic rat with its buffer and, if lag, an activation lag."""
    truth = {**rat_buffer, **({"tau_act": lag} if lag else {})}
    return _fit(_rat_trials(native, folder / "trials", truth), folder / "fit.json", fmu_path,
                ("--buffer", "on", "--activation", "auto"))


@pytest.mark.parametrize("lag", [LAG, 0.0])
def test_with_the_buffer_on_activation_auto_keeps_a_lag_only_where_the_truth_has_one(
        native, rat_buffer, fmu_path, tmp_path, lag):
    """The lag is kept where the truth has one and held off where not; the lag and the buffer
    are found within 5 % (measured: tau_act -3.6 %, k_buf -2.5 %, Ca_buf -1 %, tau_buf -0.6 %
    with the lag; the search's shortfall is the test below)."""
    doc = _recipe_fit(native, rat_buffer, fmu_path, tmp_path, lag)
    assert doc["activation"]["chosen"] == ("on" if lag else "off")
    assert doc["parameters"]["tau_act"] == (pytest.approx(lag, rel=0.05) if lag else 0.0)
    for name, value in rat_buffer.items():
        assert doc["parameters"][name] == pytest.approx(value, rel=0.05)


@pytest.mark.xfail(strict=True, reason="known shortfall: with the buffer and a lag the local search stops at "
                   "2.0-4.4 mN RMSE where the truth gives the 0.4 mN noise (tau_act 9.64 ms for 10): TRF "
                   "ends at xtol with its gradient far from 0, in a valley narrower than the forward "
                   "difference's step (search.trf_step; a step 10x smaller reaches the noise in 10 "
                   "evaluations); docs/identification.md, 'With the activation stage as well'")
def test_with_the_buffer_and_a_lag_the_search_reaches_the_noise(native, rat_buffer, fmu_path, tmp_path):
    doc = _recipe_fit(native, rat_buffer, fmu_path, tmp_path, LAG)
    assert max(tr["rmse"] for tr in doc["trials"]) <= 1.5 * RAT_NOISE


def test_buffer_auto_refuses_a_lag_held_without_it():
    with pytest.raises(eq.ModelError, match="--buffer auto refines the fit without the buffer"):
        identify.fit_any([], b"", identify.FitConfig(buffer="auto", activation="smooth"))


def test_model_exchange_buf_is_exact_whatever_the_host_tolerance(unzipped):
    """buf is a stage, not a host state: at rtol 1e-3 it is still the reference's on every sample
    (the core keeps the piece from the last event, so CVode's evaluations through the rest after
    the train continue from the panels the last one reached; measured buf within 1.8e-10, Ca
    within 2.4e-9 mol/L)."""
    run, ref = model_exchange_on_reference(unzipped, "buffer_tetanus", 1e-3)
    assert np.abs(run["buf"] - ref["buf"]).max() <= 1e-9
    assert np.abs(run["Ca"] - ref["Ca"]).max() <= 1e-8
