"""The force-capacity fatigue (docs/model.md, section 5). Off (k_fc = 0) nothing changes
(tests/test_fatigue.py compares with the FMU before any extension); on, the FMU's capacity
(Taylor panels on release pieces, closed form elsewhere) agrees with the reference solver,
(its recovery after a train: test_fatigue.py, beside the store's)
which integrates it as an ODE state, and with analytic limits; it stays in [0, 1]; one too
fast to resolve is refused with the k_fc that would do."""
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from hypothesis import HealthCheck, given, settings, strategies as st

from fmu_util import open_fmu, run_cs, start
from muscle_fmu.fmu.run import simulate_fmu
from muscle_fmu.model import equations as eq, reference, reference_files
from muscle_fmu.model.params import resolve
from muscle_fmu.model.traces import Trace

TRAIN = {"amplitude": 6.6, "frequency": 35.0, "train_duration": 0.3}


@pytest.mark.parametrize("name", ["capacity_tetanus", "fatigue_both"])
def test_batch_capacity_force_and_store_match_the_reference(native, protos, name):
    """Measured: |df| <= 7.4e-9 N, |dfc| <= 6.9e-11, |dsr| <= 1.1e-10."""
    p, ref = protos[name], Trace.read_csv(reference_files.path_for(name))
    out = native.run(p.settings, ref.time, p.v_ext, outputs=("f", "fc", "sr", "Ca"), rtol=1e-11)
    assert np.abs(out[:, 0] - ref["f"]).max() <= 1e-8
    assert np.abs(out[:, 1] - ref["fc"]).max() <= 5e-9
    assert np.abs(out[:, 3] - ref["Ca"]).max() <= 5e-9
    if "sr" in ref.data:
        assert np.abs(out[:, 2] - ref["sr"]).max() <= 5e-9
    assert ref["fc"].min() < 0.95          # the protocol does tire the muscle


def test_the_protocol_sags_while_calcium_saturates(protos):
    """What the mechanism is for: on capacity_tetanus the force falls by the end of the train
    while the store is off and calcium is the same from pulse to pulse; the plateau is
    f_max fc (1 - e^{-a_c2 (Ca - Ca_th)}) zeta_Ca, i.e. the force follows the capacity."""
    ref = Trace.read_csv(reference_files.path_for("capacity_tetanus"))
    p = resolve(protos["capacity_tetanus"].settings)
    t = ref.time
    late = (t > 1.9) & (t <= 2.0)
    peak = ref["f"].max()
    assert 0.10 < 1.0 - ref["f"][late].max() / peak < 0.20
    fresh = np.array([eq.f_ce(c, p) for c in ref["Ca"]])
    assert np.abs(ref["f_ce"] - ref["fc"] * fresh).max() <= 1e-11 * p["f_max"]   # 12 digits in the file


def test_constant_release_takes_the_capacity_to_its_analytic_equilibrium(native):
    """v_ext = -3.6 V held from 0.1 s to 1.1 s: on the delayed side d = C*3.6 V - q_th is
    constant, so fc -> rf/(gf d + rf) (gf = k_fc a_c1, rf = 1/tau_fc), calcium -> a_c1 d / k_rec
    as without the capacity, and f_ce -> fc f_ce(Ca)."""
    s = {"amplitude": 0.0, "k_fc": 0.5, "tau_fc": 0.05}
    p = resolve(s)
    d = p["C"] * 3.6 - p["q_th"]
    fc_inf = (1 / p["tau_fc"]) / (p["k_fc"] * p["a_c1"] * d + 1 / p["tau_fc"])
    ca_inf = p["a_c1"] * d / eq.k_rec(p)
    steps = [(0.1, -3.6), (1.1, 0.0)]
    out = native.run(s, [1.0], steps, outputs=("Ca", "fc", "f_ce"), rtol=1e-11)[0]
    ref = reference.simulate(s, 1.0, dt_out=1e-2, v_ext_steps=steps)
    for ca, fc, fce in ((out[0], out[1], out[2]), (ref["Ca"][-1], ref["fc"][-1], ref["f_ce"][-1])):
        assert fc == pytest.approx(fc_inf, rel=1e-9)
        assert ca == pytest.approx(ca_inf, rel=1e-9)
        assert fce == pytest.approx(fc_inf * eq.f_ce(ca_inf, p), rel=1e-9)
    assert fc_inf < 0.1


def test_model_exchange_capacity_is_exact_whatever_the_host_tolerance(unzipped, protos):
    p = protos["fatigue_both"]
    ref = Trace.read_csv(reference_files.path_for("fatigue_both"))
    tr = simulate_fmu(unzipped, p.settings, p.stop_time, mode="ModelExchange", relative_tolerance=1e-3)
    on_grid = np.isin(np.round(tr["time"], 9), np.round(ref.time, 9))
    assert on_grid.sum() == len(ref.time)
    assert np.abs(tr["fc"][on_grid] - ref["fc"]).max() <= 5e-9


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(amplitude=st.floats(0.0, 20.0), frequency=st.floats(1.0, 200.0),
       k_fc=st.floats(1e-4, 50.0), tau_fc=st.floats(1e-3, 1e5), v_ext=st.floats(-10.0, 10.0))
def test_capacity_stays_in_0_1_for_any_input_in_range(native, amplitude, frequency, k_fc, tau_fc, v_ext):
    s = {"amplitude": amplitude, "frequency": frequency, "pulse_width": min(4e-4, 0.5 / frequency),
         "k_fc": k_fc, "tau_fc": tau_fc}
    try:
        out = native.run(s, np.arange(1, 301) * 1e-3, [(0.05, v_ext), (0.15, 0.0)], outputs=("f", "fc"))
    except eq.ModelError as e:
        assert "fatigue extension: k_fc = " in str(e) and "expected k_fc <= " in str(e)
        return
    assert np.isfinite(out).all()
    assert np.all((out[:, 1] >= 0.0) & (out[:, 1] <= 1.0))


def test_a_capacity_too_fast_to_resolve_is_refused_with_the_k_fc_that_works(native, unzipped):
    p = resolve({})
    d = p["C"] * 6.6 - p["q_th"]
    k_max = 64.0 / (p["R_in"] * p["C"] * p["a_c1"] * d)    # 64/tau of depletion rate
    with pytest.raises(eq.ModelError, match=rf"k_fc = 1000 L/mol .* the force capacity .* "
                                           rf"expected k_fc <= {k_max:.6g} L/mol"):
        native.run({**TRAIN, "k_fc": 1000.0}, np.arange(1, 601) * 1e-4)
    native.run({**TRAIN, "k_fc": 0.95 * k_max}, np.arange(1, 601) * 1e-4)    # just inside: runs
    fmu = open_fmu(unzipped)
    start(fmu, {"k_fc": 1000.0})
    with pytest.raises(FMICallException):
        run_cs(fmu, 0.05, 1e-3)
    assert "expected k_fc <= 47" in fmu.log.text()
