"""The fatigue extension (docs/model.md, section 4). Off (the default) the model is the one
of every earlier release (in ME bit for bit until the force depression's state fd joined
x_ce_rel, now within the host's tolerance; in CS within 2e-9 N since issue 33's release
step cap); on, the FMU's store and calcium (Taylor panels on release pieces, closed form
elsewhere) agree with the reference solver, which integrates
the store as an ODE state, and with analytic limits; the store stays in [0, 1] and is
driven to both ends; a store too fast to resolve is refused with a message that says
which k_sr would do."""
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from hypothesis import HealthCheck, given, settings, strategies as st

from fmu_util import open_fmu, run_cs, start
from muscle_fmu.fmu.run import simulate_fmu
from muscle_fmu.model import reference, reference_files
from muscle_fmu.model.equations import ModelError, k_rec
from muscle_fmu.model.params import resolve
from muscle_fmu.model.traces import Trace

# The FMU's f and Ca on the 10 paper protocols, written by tests/data/make_fmu_before_fatigue.py
# with build/muscle.fmu of commit 7764891, before the extension existed.
BEFORE = Path(__file__).parent / "data" / "fmu_before_fatigue.npz"
CS_SINCE_THE_CAP = 2e-9    # N: CS against the FMU before the extension; measured max 6.2e-10 N (external_dc)
ME_SINCE_THE_SECOND_STATE = 5e-5   # N: ME (fmpy's CVode, rtol 1e-6) since the state fd; measured 2.9e-5 N
FATIGUE_PROTOCOLS = ["fatigue_tetanus", "fatigue_high_frequency", "capacity_tetanus", "fatigue_both"]
TRAIN = {"amplitude": 6.6, "frequency": 35.0, "train_duration": 0.3}
TIMES = np.arange(1, 6001) * 1e-4


@pytest.mark.parametrize("mode", ["CoSimulation", "ModelExchange"])
def test_fmu_without_the_extension_is_the_fmu_before_it(unzipped, protos, mode):
    before = np.load(BEFORE)
    names = sorted({k.split("/")[0] for k in before.files})
    assert len(names) == 10 and not any(n.startswith("fatigue") for n in names)
    for name in names:
        p = protos[name]
        tr = simulate_fmu(unzipped, p.settings, p.stop_time, mode=mode, step=1e-4, v_ext_steps=p.v_ext)
        assert np.array_equal(tr["time"][::10], before[f"{name}/{mode}/time"]), name
        # CS: the release's step cap follows the charge's transient since issue 33 (cosim.c); ME:
        # bit for bit until the force depression's state fd joined x_ce_rel (issue 35), now
        # within fmpy's integration error at its rtol 1e-6 (measured 2.9e-5 N, stiff_load)
        limit = ME_SINCE_THE_SECOND_STATE if mode == "ModelExchange" else CS_SINCE_THE_CAP
        assert np.abs(tr["f"][::10] - before[f"{name}/{mode}/f"]).max() <= limit, name
        assert np.abs(tr["Ca"][::10] - before[f"{name}/{mode}/Ca"]).max() <= 1e-12, name
        assert np.all(tr["sr"] == 1.0) and np.all(tr["fc"] == 1.0), name


def test_reference_without_the_extension_is_the_committed_trace(protos, ref_traces):
    """The committed traces predate the extension (and have no sr column); the activation
    stage's own protocols, which have the store on too, are tests/test_activation.py's and
    tests/test_second_lag.py's, and the potentiation's (the capacity on) tests/test_potentiation.py's."""
    for name, p in protos.items():
        if name in FATIGUE_PROTOCOLS or name.startswith(("activation", "second_lag", "potentiation")):
            continue
        committed = Trace.read_csv(reference_files.path_for(name))
        assert "sr" not in committed.data and np.all(ref_traces[name]["sr"] == 1.0)
        assert "fc" not in committed.data and np.all(ref_traces[name]["fc"] == 1.0)
        # 12 significant digits in the file (rounding <= 5e-13 N at |f| < 1 N) and the reference
        # integrator's own drift between numpy/scipy releases at rtol 1e-12: the traces were
        # written with older ones; numpy 2.4.6 and scipy 1.17.1 move them by up to 1.8e-11 N
        assert np.abs(ref_traces[name]["f"] - committed["f"]).max() <= 1e-10, name


@pytest.mark.parametrize("name", ["fatigue_tetanus", "fatigue_high_frequency"])
def test_batch_store_and_calcium_match_the_reference(native, protos, name):
    """Measured: |df| <= 4.8e-9 N, |dCa| <= 3.1e-9 mol/L, |dsr| <= 1.0e-9; the reference itself
    moves by 2.4e-9 mol/L and 1.2e-9 in sr when its rtol goes from 1e-12 to 1e-13."""
    p, ref = protos[name], Trace.read_csv(reference_files.path_for(name))
    out = native.run(p.settings, ref.time, p.v_ext, outputs=("f", "Ca", "sr"), rtol=1e-11)
    assert np.abs(out[:, 0] - ref["f"]).max() <= 1e-8
    assert np.abs(out[:, 1] - ref["Ca"]).max() <= 5e-9
    assert np.abs(out[:, 2] - ref["sr"]).max() <= 5e-9
    assert ref["sr"].min() < 0.5        # the protocol does empty the store


def test_model_exchange_store_is_exact_whatever_the_host_tolerance(unzipped, protos):
    """In ME the store, like calcium, is a function of time between events: the host's
    tolerance moves x_ce, not sr."""
    p = protos["fatigue_high_frequency"]
    ref = Trace.read_csv(reference_files.path_for("fatigue_high_frequency"))
    tr = simulate_fmu(unzipped, p.settings, p.stop_time, mode="ModelExchange", relative_tolerance=1e-3)
    on_grid = np.isin(np.round(tr["time"], 9), np.round(ref.time, 9))
    t, sr = tr["time"][on_grid], tr["sr"][on_grid]
    assert len(t) == len(ref.time)
    assert np.abs(sr - ref["sr"]).max() <= 5e-9


def test_constant_release_reaches_the_analytic_equilibrium(native):
    """v_ext = -3.6 V held from 0.1 s to 1.1 s: on the delayed side d = C*3.6 V - q_th is
    constant, so sr -> r/(g d + r) (g = k_sr a_c1, r = 1/tau_sr) and Ca -> a_c1 d sr / k_rec."""
    s = {"amplitude": 0.0, "k_sr": 0.5, "tau_sr": 0.05}
    p = resolve(s)
    d = p["C"] * 3.6 - p["q_th"]
    sr_inf = (1 / p["tau_sr"]) / (p["k_sr"] * p["a_c1"] * d + 1 / p["tau_sr"])
    ca_inf = p["a_c1"] * d * sr_inf / k_rec(p)
    steps = [(0.1, -3.6), (1.1, 0.0)]
    out = native.run(s, [1.0], steps, outputs=("Ca", "sr"), rtol=1e-11)[0]
    ref = reference.simulate(s, 1.0, dt_out=1e-2, v_ext_steps=steps)
    for ca, sr in ((out[0], out[1]), (ref["Ca"][-1], ref["sr"][-1])):
        assert sr == pytest.approx(sr_inf, rel=1e-9)
        assert ca == pytest.approx(ca_inf, rel=1e-9)


@pytest.mark.parametrize("state, drain, low", [("sr", {"k_sr": 0.2, "tau_sr": 0.1}, 0.5),
                                               ("fc", {"k_fc": 0.1, "tau_fc": 0.1}, 0.7)])
def test_a_fatigue_state_recovers_exponentially_after_the_train(native, state, drain, low):
    """After the last release the store (and likewise the force capacity) relaxes as
    1 - (1 - y_e) exp(-(t - t_e)/tau), tau = 0.1 s here."""
    t = np.linspace(0.36, 0.6, 25)         # the last delayed release ends before 0.33 s
    y = native.run({**TRAIN, **drain}, t, outputs=(state,), rtol=1e-11)
    expected = 1.0 - (1.0 - y[0]) * np.exp(-(t - t[0]) / 0.1)
    assert y[0] < low
    assert np.abs(y - expected).max() <= 1e-14


def test_store_is_driven_to_both_ends(native, unzipped):
    empty = {**TRAIN, "k_sr": 5.0, "tau_sr": 1e4}      # little refill: 1e-4 of the store per second
    sr = native.run(empty, TIMES, outputs=("sr",))
    cs = simulate_fmu(unzipped, empty, 0.6, step=1e-3)["sr"]
    ref = reference.simulate(empty, 0.6)["sr"]
    for trace in (sr, cs, ref):
        assert trace.min() < 1e-8 and np.all((trace >= 0.0) & (trace <= 1.0))
    full = {**TRAIN, "k_sr": 5.0, "tau_sr": 0.01}      # refills within 0.3 s of the train's end
    sr = native.run(full, TIMES, outputs=("sr",))
    assert sr.min() < 1e-2 and 1.0 - 1e-12 <= sr[-1] <= 1.0


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(amplitude=st.floats(0.0, 20.0), frequency=st.floats(1.0, 200.0),
       k_sr=st.floats(1e-3, 50.0), tau_sr=st.floats(1e-4, 1e4), v_ext=st.floats(-10.0, 10.0))
def test_store_stays_in_0_1_for_any_input_in_range(native, amplitude, frequency, k_sr, tau_sr, v_ext):
    """Any stimulation and store in range: sr in [0, 1] and every output finite, or the
    documented refusal of a store faster than its solver resolves."""
    s = {"amplitude": amplitude, "frequency": frequency, "pulse_width": min(4e-4, 0.5 / frequency),
         "k_sr": k_sr, "tau_sr": tau_sr}
    try:
        out = native.run(s, np.arange(1, 301) * 1e-3, [(0.05, v_ext), (0.15, 0.0)], outputs=("f", "Ca", "sr"))
    except ModelError as e:
        assert "fatigue extension: k_sr = " in str(e) and "expected k_sr <= " in str(e)
        return
    assert np.isfinite(out).all()
    assert np.all((out[:, 2] >= 0.0) & (out[:, 2] <= 1.0))


def test_a_store_too_fast_to_resolve_is_refused_with_the_k_sr_that_works(native, unzipped):
    p = resolve({})
    d = p["C"] * 6.6 - p["q_th"]                           # the delayed charge's excess at 6.6 V
    k_max = 64.0 / (p["R_in"] * p["C"] * p["a_c1"] * d)    # 64/tau of depletion rate
    with pytest.raises(ModelError, match=rf"k_sr = 1000 L/mol .* expected k_sr <= {k_max:.6g} L/mol"):
        native.run({**TRAIN, "k_sr": 1000.0}, TIMES)
    native.run({**TRAIN, "k_sr": 0.95 * k_max}, TIMES)    # just inside: runs
    fmu = open_fmu(unzipped)
    start(fmu, {"k_sr": 1000.0})
    with pytest.raises(FMICallException):      # fmi2Error at the first delayed onset, 21.5 ms
        run_cs(fmu, 0.05, 1e-3)
    assert "fmi2DoStep from t = 0.021" in fmu.log.text() and "expected k_sr <= 47" in fmu.log.text()
