"""The calcium buffer (docs/model.md, section 10): a saturable buffer that binds free calcium,
dbuf/dt = (k_buf/Ca_buf) Ca (1 - buf) - buf/tau_buf, and calcium loses Ca_buf dbuf/dt. Off
(k_buf = 0) nothing changes (the paper's protocols' references are unchanged and have no buf
column, tests/test_reference.py); on, the batch library agrees with the reference solver,
which integrates buf as an ODE state, and with analytic results: the total calcium falls only
through k_rec, a buffer far from full is linear (two exponentials), and a held release ends
at the equilibrium of release, recovery and binding."""
import numpy as np
import pytest
from scipy.linalg import expm

from muscle_fmu.model import equations as eq, paper_scheme, reference_files
from muscle_fmu.model.params import resolve
from muscle_fmu.model.protocols import load_all
from muscle_fmu.model.traces import Trace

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

