"""The activation stage (docs/model.md, section 7): eq. (8) reads Ca_act, calcium lagged by
tau_act. Off (tau_act = 0) nothing changes (tests/test_fatigue.py compares the FMU with the
one before any extension on the paper's protocols, and the validation references of those
protocols are unchanged); on, the batch library and both FMUs agree with the reference solver,
which integrates Ca_act as an ODE state; the closed forms agree with analytic solutions and
with the Taylor panels that carry Ca_act where the store is on; identify recovers tau_act and
--activation auto keeps it only where the trials have a lag."""
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings, strategies as st

from muscle_fmu import cli
from muscle_fmu.fit import activation, identify, trials
from muscle_fmu.fmu.run import simulate_fmu
from muscle_fmu.model import equations as eq, paper_scheme, reference, reference_files
from muscle_fmu.model.params import resolve
from muscle_fmu.model.protocols import load_all
from muscle_fmu.model.traces import Trace
from test_identify import write_trial

TWITCH = {"amplitude": 6.6, "train_duration": 1e-3}       # one pulse at t = 0


@pytest.mark.parametrize("name", ["activation_tetanus", "imposed_ssc_activation"])
def test_batch_follows_the_reference(native, name):
    """Measured: |df| <= 7.3e-10 N (load spring, with the store) and 4.2e-10 N (imposed length),
    |dCa_act| <= 2.3e-9 mol/L."""
    p, ref = load_all()[name], Trace.read_csv(reference_files.path_for(name))
    out = native.run(p.settings, ref.time, p.v_ext, outputs=("f", "Ca", "Ca_act"), rtol=1e-11, length=p.length)
    assert np.abs(out[:, 0] - ref["f"]).max() <= 1e-8
    assert np.abs(out[:, 1] - ref["Ca"]).max() <= 5e-9
    assert np.abs(out[:, 2] - ref["Ca_act"]).max() <= 5e-9
    lag = ref.time[np.argmax(ref["Ca_act"])] - ref.time[np.argmax(ref["Ca"])]
    assert lag > 0.0                       # the stage does lag: its peak comes after calcium's


def test_off_the_release_ca_act_is_the_analytic_convolution(native):
    """After the twitch's release (t_0 = 21.5 ms, one 0.4 ms pulse) calcium decays as
    Ca(t1) e^{-k s}, so Ca_act(t1 + s) = Ca_act(t1) e^{-s/T} + Ca(t1) (e^{-k s} - e^{-s/T}) / (1 - k T)."""
    T = 0.02
    s_set = {**TWITCH, "tau_act": T}
    p = resolve(s_set)
    k = eq.k_rec(p)
    t1, times = 0.04, np.array([0.04, 0.05, 0.08, 0.2])
    out = native.run(s_set, times, outputs=("Ca", "Ca_act"), rtol=1e-12)
    ca1, a1 = out[0]
    s = times - t1
    expected = a1 * np.exp(-s / T) + ca1 * (np.exp(-k * s) - np.exp(-s / T)) / (1.0 - k * T)
    assert out[:, 1] == pytest.approx(expected, rel=1e-12)
    assert out[:, 0] == pytest.approx(ca1 * np.exp(-k * s), rel=1e-12)


@pytest.mark.parametrize("steps", [(), ((0.1, -3.6), (0.2, 0.0))], ids=["tetanus", "held_voltage"])
def test_panels_and_closed_forms_agree(native, steps):
    """With the store on (a negligible k_sr) Ca_act is summed on the store's Taylor panels and
    never takes the closed-form tail; alone it is in closed form: the two agree to rounding
    (a held voltage makes one long release piece, where the tail takes over)."""
    base = {"tau_act": 0.01, **({"amplitude": 0.0} if steps else {})}
    t = np.arange(1, 601) * 1e-3 * 0.5
    closed = native.run(base, t, steps, outputs=("f", "Ca_act"), rtol=1e-12)
    panels = native.run({**base, "k_sr": 1e-12}, t, steps, outputs=("f", "Ca_act"), rtol=1e-12)
    assert np.abs(panels[:, 1] - closed[:, 1]).max() <= 1e-10 * np.abs(closed[:, 1]).max()
    assert np.abs(panels[:, 0] - closed[:, 0]).max() <= 1e-9


def test_a_held_release_takes_ca_act_to_calcium_s_equilibrium(native):
    """v_ext = -3.6 V from 0.1 s on: d = C 3.6 V - q_th is constant on the delayed side, calcium
    goes to a_c1 d / k_rec and Ca_act to the same value."""
    s = {"amplitude": 0.0, "tau_act": 0.02}
    p = resolve(s)
    ca_inf = p["a_c1"] * (p["C"] * 3.6 - p["q_th"]) / eq.k_rec(p)
    out = native.run(s, [1.2], [(0.1, -3.6)], outputs=("Ca", "Ca_act"), rtol=1e-11)[0]
    assert out == pytest.approx([ca_inf, ca_inf], rel=1e-9)


def test_model_exchange_ca_act_is_exact_whatever_the_host_tolerance(unzipped, protos):
    """Ca_act is a stage, not a host state: at rtol 1e-3 it is still the reference's."""
    p = protos["activation_tetanus"]
    ref = Trace.read_csv(reference_files.path_for("activation_tetanus"))
    tr = simulate_fmu(unzipped, p.settings, p.stop_time, mode="ModelExchange", relative_tolerance=1e-3)
    on_grid = np.isin(np.round(tr["time"], 9), np.round(ref.time, 9))
    assert on_grid.sum() == len(ref.time)
    assert np.abs(tr["Ca_act"][on_grid] - ref["Ca_act"]).max() <= 5e-9


def test_off_ca_act_is_calcium(native, protos):
    p = protos["tetanus"]
    out = native.run(p.settings, np.arange(1, 601) * 1e-3, outputs=("Ca", "Ca_act"))
    assert np.array_equal(out[:, 0], out[:, 1])


def test_the_paper_scheme_carries_the_stage(protos):
    """Euler at dt = 1e-5 s: within 1 % of the peak force of the reference (measured 0.46 %), and
    Ca_act no further off than the scheme's calcium (eq. 7's step; measured 2.3 % against 4.6 %
    of their peaks): the lag smooths the error it is given."""
    p = protos["activation_tetanus"]
    ref = Trace.read_csv(reference_files.path_for("activation_tetanus"))
    euler = paper_scheme.simulate(p.settings, p.stop_time)
    assert np.abs(euler["f"] - ref["f"]).max() <= 0.01 * ref["f"].max()
    rel = {c: np.abs(euler[c] - ref[c]).max() / ref[c].max() for c in ("Ca", "Ca_act")}
    assert rel["Ca_act"] <= rel["Ca"]


def test_a_lag_shorter_than_the_core_resolves_is_refused(native):
    with pytest.raises(eq.ModelError, match=r"tau_act = 5e-05 s; expected 0 \(the activation off\) or at "
                                            r"least 0.0001 s"):
        native.run({"tau_act": 5e-5}, [0.1])
    assert activation.BOUND_LO == 1e-4     # the fit's lower bound is the core's limit


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(amplitude=st.floats(0.0, 20.0), frequency=st.floats(1.0, 200.0), tau_act=st.floats(1e-4, 10.0),
       k_sr=st.sampled_from([0.0, 0.05]), v_ext=st.floats(-10.0, 10.0))
@example(amplitude=0.0, frequency=1.0, tau_act=1e-4, k_sr=0.05, v_ext=4.0)     # the case hypothesis found
def test_finite_and_between_zero_and_calcium_s_peak(native, amplitude, frequency, tau_act, k_sr, v_ext):
    s = {"amplitude": amplitude, "frequency": frequency, "pulse_width": min(4e-4, 0.5 / frequency),
         "tau_act": tau_act, "k_sr": k_sr}
    # Ca_act peaks where it meets falling calcium, so on one grid its largest sample is below
    # calcium's largest once a sample falls between calcium's peak and that meeting (a few
    # lags later): the grid is 10 us, 10x finer than the shortest lag. On a 1 ms grid
    # hypothesis found tau_act 1e-4 s with Ca_act at 10.42178 and calcium's samples at most 10.42131.
    t = np.arange(1, 30_001) * 1e-5
    out = native.run(s, t, [(0.05, v_ext), (0.15, 0.0)], outputs=("f", "Ca", "Ca_act"))
    assert np.isfinite(out).all()
    assert out[:, 2].min() >= -1e-12 and out[:, 2].max() <= out[:, 1].max() * (1 + 1e-9) + 1e-15


# --- in a fit

PAIR = {"twitch": {"amplitude": 6.6, "frequency": 35.0, "train_duration": 1e-3},
        "tetanus": {"amplitude": 6.6, "frequency": 35.0, "train_duration": 0.3}}
LAG = {"tau_act": 0.015}
# alpha held at the truth: for a twitch's calcium (an impulse decaying at k_rec) the lag and the
# recovery trade along a valley (measured: fitted together from the data's start they end at
# tau_act 9.3 ms, k_rec 58 1/s against the truth's 15 ms, 72 1/s, at a cost 3e-5 above the
# truth's), so one of the two must come from elsewhere (docs/identification.md)
FITTED = ["f_max", "c_0"]


def _pair(folder, extra: dict, seed: int) -> list:
    """A twitch and a tetanus from the reference solver with `extra`, 1 % Gaussian noise."""
    rng = np.random.default_rng(seed)
    out = []
    for name, proto in PAIR.items():
        tr = reference.simulate({**proto, **extra}, 0.6, dt_out=5e-4)
        f = tr["f"] + rng.normal(0.0, 0.01 * np.abs(tr["f"]).max(), len(tr.time))
        out.append(write_trial(folder / f"{name}.csv", tr.time, {"f": f}, proto))
    return out


def _config(**kw):
    return identify.FitConfig(fitted=list(FITTED), base={"t_0": 0.0215}, starts=1, screen=0, ding=False,
                              progress=False, **kw)


def test_identify_recovers_tau_act(fmu_path, tmp_path):
    loaded = [trials.load(f) for f in _pair(tmp_path, LAG, 3)]
    res = identify.identify(loaded, fmu_path, _config(activation="on"))
    assert res.fitted == FITTED + ["tau_act"]
    se = res.stderr["tau_act"]
    assert 0.0 < se < 0.1 * LAG["tau_act"]
    assert abs(res.parameters["tau_act"] - LAG["tau_act"]) <= 3.0 * se
    assert min(res.r2) > 0.99


def test_auto_keeps_the_stage_only_where_the_trials_lag(fmu_path, tmp_path, capsys):
    """The same pair with and without a lag: auto keeps the stage on the first (the fit
    without it is far worse) and holds it off on the second (it lowers the cost by no more
    than chance); the JSON and the table say which and why."""
    for sub in ("lag", "prompt"):
        (tmp_path / sub).mkdir()
    lagging, prompt = _pair(tmp_path / "lag", LAG, 5), _pair(tmp_path / "prompt", {}, 5)
    res = identify.identify([trials.load(f) for f in lagging], fmu_path, _config(activation="auto"))
    assert res.activation.chosen == "on" and "tau_act" in res.fitted
    assert res.activation.cost["on"] < 0.5 * res.activation.cost["off"]
    out = tmp_path / "fit.json"
    code = cli.main(["identify", *map(str, prompt), "--fit", ",".join(FITTED), "--set", "t_0=0.0215",
                     "--starts", "1", "--screen", "0", "--no-baseline", "--activation", "--fmu", str(fmu_path),
                     "--out", str(out), "--quiet"])
    assert code == 0
    doc = json.loads(out.read_text())
    assert doc["activation"]["chosen"] == "off" and "tau_act" not in doc["fitted"]
    assert doc["parameters"]["tau_act"] == 0.0
    # the search with the stage runs to the shortest lag (0.1 ms) and gains nothing (measured: cost
    # 1.0014 of the fit without it; the bound keeps it from reaching 0, which is off)
    assert doc["activation"]["cost"]["on"] >= activation.SUPPORT * doc["activation"]["cost"]["off"]
    assert doc["activation"]["tau_act"] <= 1e-3
    assert "activation stage: off" in capsys.readouterr().out


# --- --activation smooth: the data's ripple chooses the lag

# rat GMe1's fit (QR + SR + ISOM, the one command; docs/identification/rat_gm), rounded: calcium in
# eq. (8)'s linear part and decaying in 22 ms, the damper's time constant ~21 ms at 10 N. Its force
# follows each 100 Hz pulse, as the rat's fit does (the rat's plateau ripple: 9x the measured)
RAT = {"t_0": 0.008, "alpha": 2.9e-20, "a_c2": 9e-6, "f_max": 1.0e4, "k_s0": 1.0e4, "a_mc1": 17.0, "a_mc2": 0.0,
       "a_mc3": 4.2, "c_0": 3.2, "fl_w": 5.2e-3, "x_opt": -0.0448, "f_pe": 0.18, "l_pe": 3e-3, "amplitude": 6.6,
       "mechanics": 1.0}
RAT_FITTED = ["f_max", "alpha", "k_s0", "a_mc1", "t_0"]
RAT_NOISE = 4e-4      # N: the rats' force noise (GMe1 0.25-0.48 mN), far below their plateau ripple (9-16 mN)
RAT_COLUMNS = "time=Time [s],L=Lmtc [m],stim=STIM [ ],f=fGM [N]"


def marked_pulses(t: np.ndarray, onsets: list[float], width: float = 5e-3, volts: float = 6.6):
    """(gate, v_ext steps): 5 ms stimulator marks sampled on t, as the rats' STIM column has
    them, and the pulses identify reads off those marks (their edges at the samples)."""
    gate = np.array([any(o - 1e-9 <= tk < o + width - 1e-9 for o in onsets) for tk in t], dtype=float)
    edges = np.flatnonzero(np.diff(gate)) + 1
    return gate, [(float(t[k]), volts if gate[k] else 0.0) for k in edges]


def rat_trial(native, path, t, length, onsets, settings: dict, rng):
    """One synthetic rat trial at `path`: RAT with `settings` at the imposed length (an array on t)
    stimulated by the pulses read off 5 ms marks at `onsets`, with the rats' force noise, in the
    rats' columns."""
    gate, steps = marked_pulses(t, onsets)
    f = native.run({**RAT, **settings, "amplitude": 0.0}, t, steps, length=trials.length_knots(t, length))
    np.savetxt(path, np.column_stack([t, length, 8.0 * gate, f + rng.normal(0.0, RAT_NOISE, len(t))]),
               delimiter=",", header="Time [s],Lmtc [m],STIM [ ],fGM [N]", comments="")
    return path


def _rat_like(native, folder, tau_act: float, extra: dict | None = None, seed: int = 7) -> list:
    """A 10-pulse isometric train and a 30-pulse train with a 0.2 mm quick release (the rats'
    QR step), 5 ms gate marks at 100 Hz, 2 kHz, the rats' force noise; the muscle RAT with
    the lag tau_act, stimulated by the pulses identify reads off the marks (ideal onsets between
    samples would make data the truth cannot fit: the fit with the lag stopped at 3 % of the
    cost without it, where it now reaches the noise). `extra`: more of the muscle's settings."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 0.65, 5e-4)
    release = np.where(t < 0.4, 0.046, np.where(t < 0.402, 0.046 - (t - 0.4) * 0.1, 0.0458))
    paths = []
    for name, length, n in (("isom", np.full(len(t), 0.045), 10), ("qr", release, 30)):
        onsets = [0.2 + j * 0.01 for j in range(n)]
        paths.append(rat_trial(native, folder / f"{name}.csv", t, length, onsets,
                               {"tau_act": tau_act, **(extra or {})}, rng))
    return paths


def _rat_command(paths, out, fmu_path, *extra):
    held = [a for n, v in RAT.items() if n not in RAT_FITTED and n != "mechanics" for a in ("--set", f"{n}={v}")]
    return cli.main(["identify", *map(str, paths), "--columns", RAT_COLUMNS, "--fit", ",".join(RAT_FITTED),
                     "--fmu", str(fmu_path), "--out", str(out), "--workers", "1", "--quiet", *held, *extra])


def test_smooth_holds_the_lag_a_fused_muscle_shows(native, fmu_path, tmp_path, capsys):
    """A rat-like muscle whose force lags calcium by 10 ms: fitted without the stage, its
    plateau ripples about 5x the measured; --activation smooth holds the first lag tried
    (10 ms, the truth), which brings the ripple to the measured's (the truth's structure:
    1 within its noise) and the cost far down. The JSON and the report say so; the FMU's
    parameters carry the lag."""
    out, ssv = tmp_path / "fit.json", tmp_path / "fit.ssv"
    assert _rat_command(_rat_like(native, tmp_path, 0.01), out, fmu_path, "--activation", "smooth",
                        "--out", str(ssv)) == 0
    doc = json.loads(out.read_text())
    act = doc["activation"]
    assert act["mode"] == "smooth" and act["chosen"] == "on"
    assert act["ripple"]["off"] > 3.0                 # measured 5.03
    assert act["ripple"]["on"] == pytest.approx(1.0, abs=0.05)    # measured 0.996
    assert doc["parameters"]["tau_act"] == pytest.approx(activation.START)
    assert act["cost"]["on"] < 1e-3 * act["cost"]["off"]          # the noise floor: measured 1.2e-5 of it
    assert "tau_act" not in doc["fitted"]             # held, not fitted
    text = capsys.readouterr().out
    assert "activation stage: on (--activation smooth: without it the force ripples" in text
    from fmpy.ssp.ssd import read_ssv
    values = {p.name: float(p.value) for p in read_ssv(str(ssv)).parameters}
    assert values["tau_act"] == pytest.approx(activation.START)      # the FMU runs with the held lag


def test_auto_names_a_ripple_it_leaves():
    """--activation auto chooses by the cost; where the fit it keeps ripples more than 2x the
    measured, its report says so and names the mode that smooths it; within 2x it says nothing."""
    rough = activation.Choice(chosen="off", cost={"off": 10.0, "on": 9.99}, r2={"off": [0.99], "on": [0.99]},
                              tau_act=3e-4, ripple={"off": 4.2, "on": 4.1})
    assert "ripples 4.20x the measured above 50 Hz" in rough.text() and "--activation smooth" in rough.text()
    smooth = activation.Choice(chosen="off", cost={"off": 10.0, "on": 9.99}, r2={"off": [0.99], "on": [0.99]},
                               tau_act=3e-4, ripple={"off": 1.4, "on": 1.4})
    assert "ripples" not in smooth.text()


def test_auto_says_when_its_search_ended_above_the_fit_without_the_stage():
    """A local search from the optimum without the stage, with a lag added, that ends above that
    optimum has stopped in another valley (workloopR's twitch + tetanus: 2.53x from 10 ms, where
    SLSQP reaches the lag's lower bound): the report says so, not only the cost ratio."""
    lost = activation.Choice(chosen="off", cost={"off": 1.0, "on": 2.53}, r2={"off": [0.99], "on": [0.98]},
                             tau_act=6.9e-3)
    assert "ended above the fit without it, in another valley (from tau_act 10 ms)" in lost.text()
    assert "--activation on" in lost.text()
    kept = activation.Choice(chosen="on", cost={"off": 1.0, "on": 0.9}, r2={"off": [0.99], "on": [0.995]},
                             tau_act=6.9e-3)
    assert "another valley" not in kept.text()


def test_smooth_holds_no_lag_where_the_force_is_as_smooth_as_the_muscle(native, fmu_path, tmp_path, capsys):
    """The same muscle without a lag: the fit's ripple is the measured's, no lag is held; and a
    lag given with --set as well is refused, naming both."""
    paths = _rat_like(native, tmp_path, 0.0)
    out = tmp_path / "fit.json"
    assert _rat_command(paths, out, fmu_path, "--activation", "smooth") == 0
    doc = json.loads(out.read_text())
    assert doc["activation"]["chosen"] == "off" and doc["parameters"]["tau_act"] == 0.0
    assert doc["activation"]["ripple"]["off"] == pytest.approx(1.0, abs=0.1)
    assert "within 2x: no lag held" in capsys.readouterr().out
    loaded = [trials.load(p, dict(kv.split("=") for kv in RAT_COLUMNS.split(","))) for p in paths]
    config = identify.FitConfig(fitted=RAT_FITTED, base={**RAT, "tau_act": 0.01}, starts=1, screen=0, ding=False,
                                progress=False, workers=1, activation="smooth")
    with pytest.raises(eq.ModelError, match="--activation smooth chooses tau_act from the ripple; --set tau_act"):
        identify.identify(loaded, fmu_path, config)


def test_smooth_measures_no_ripple_on_unfused_trains(fmu_path, tmp_path):
    """A twitch and a 35 Hz tetanus: no train is faster than 50 Hz, so there is no fused
    plateau whose ripple could choose a lag; the stage stays off and the report says why."""
    loaded = [trials.load(f) for f in _pair(tmp_path, {}, 5)]
    res = identify.identify(loaded, fmu_path, _config(activation="smooth"))
    assert res.activation.chosen == "off" and res.parameters["tau_act"] == 0.0
    assert res.activation.ripple["off"] is None
    assert "no train faster than 50 Hz" in res.activation.text()


# --- smooth's ladder, on stand-in fits whose ripple is known

def _ladder(ripples: dict, failing: float = -1.0):
    """smooth() with a stand-in fit: at each held lag (off: None) the predicted force is the
    measured one's slow part with a 100 Hz ripple ripples[lag] times the measured's; the lag
    `failing` raises as a model the core refuses. Returns the result and the lags fitted."""
    from types import SimpleNamespace
    from muscle_fmu.fit.trials import Trial
    t = np.arange(0.0, 1.0, 5e-4)
    onsets = [0.3 + 0.01 * k for k in range(40)]
    tr = Trial(file="train.csv", time=t, data={}, v_ext_steps=[s for a in onsets for s in ((a, 1.0), (a + 1e-3, 0.0))])
    slow = 10.0 * np.exp(-((t - 0.5) / 0.15) ** 2)
    wave = 0.01 * np.sin(2 * np.pi * 100.0 * t)
    tried = []

    def fit(trials_, library, config):
        lag = config.base.get("tau_act")
        tried.append(lag)
        if lag == failing:
            raise eq.ModelError("refused")
        return SimpleNamespace(parameters={"tau_act": lag or 0.0}, fitted=["f_max"], per_trial=[{}], times=[t],
                               measured=[slow + wave], predicted=[slow + ripples[lag] * wave], cost=1.0 + (lag or 0.0),
                               r2=[0.99], stopped="", seconds=1.0, model_runs=10, ding=None, fatigue=None,
                               baseline_forms=["rest"])

    config = identify.FitConfig(fitted=["f_max"], activation="smooth")
    return activation.smooth([tr], b"", config, fit), tried


def test_smooth_keeps_the_first_lag_within_and_tries_no_more():
    a, b, c = activation.LAGS
    res, tried = _ladder({None: 8.0, a: 1.5, b: 1.0, c: 1.0})
    assert tried == [None, a] and res.activation.tau_act == a and res.activation.ripple["on"] == pytest.approx(1.5)
    assert res.seconds == 2.0 and res.model_runs == 20        # both fits counted


def test_smooth_keeps_the_least_ripple_where_no_lag_is_within():
    a, b, c = activation.LAGS
    res, tried = _ladder({None: 8.0, a: 3.0, b: 2.5, c: 6.0})
    assert tried == [None, a, b, c] and res.activation.tau_act == b and res.activation.chosen == "on"
    assert "still above 2x" in res.activation.text()


def test_a_lag_the_core_refuses_ends_the_ladder_and_is_said():
    a, b, c = activation.LAGS
    res, tried = _ladder({None: 8.0, a: 3.0, b: 1.0, c: 1.0}, failing=b)
    assert tried == [None, a, b] and res.activation.tau_act == a and res.activation.chosen == "on"
    assert "14.1 ms: not fitted" in res.activation.text() and "failed" not in res.activation.text()
    res, tried = _ladder({None: 8.0, a: 3.0}, failing=a)       # the first lag refused: off, and why
    assert res.activation.chosen == "off" and "its fit failed: tau_act held at 10 ms: refused" in res.activation.text()
