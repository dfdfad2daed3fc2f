"""The force depression after shortening (docs/model.md, section 9): a state fd that grows
with the contractile element's shortening work, dfd/dt = k_fd f_ce max(dx_ce/dt, 0) - fd/tau_fd,
and divides the force the force balance and the viscosity read. Off (k_fd = 0) fd stays 0 and
nothing changes (the CS validation figures of every earlier protocol are the same to the digit,
tests/test_fmu_semantics.py runs them); on, the batch library follows the reference solver,
fd is the quadrature of its own equation over the model's f_ce and dx_ce/dt, f_ce is the
undepressed force over 1 + fd, and identify fits it where a trial is stimulated in two or more
shortening phases, and recovers it there."""
import json

import numpy as np
import pytest

from muscle_fmu import cli
from muscle_fmu.fit import depression, identify, trials
from muscle_fmu.model import equations as eq, paper_scheme, reference_files
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.params import resolve
from muscle_fmu.model.protocols import load_all
from muscle_fmu.model.traces import Trace
from test_activation import marked_pulses

PROTOCOLS = ["depression_tetanus", "imposed_ssc_depression"]


def test_off_the_state_stays_zero_and_tau_fd_changes_nothing(native):
    p = load_all()["imposed_ssc_triangle"]
    t = np.arange(0.0, p.stop_time, 1e-3)
    a = native.run(p.settings, t, p.v_ext, outputs=("f", "f_ce", "fd"), length=p.length)
    b = native.run({**p.settings, "tau_fd": 50.0}, t, p.v_ext, outputs=("f", "f_ce", "fd"), length=p.length)
    assert np.array_equal(a, b) and not a[:, 2].any() and a[:, 0].max() > 0.5


@pytest.mark.parametrize("name", PROTOCOLS)
def test_batch_follows_the_reference(native, name):
    """Measured: |df| 1.3e-9 N on the load spring, 1.2e-10 N at the imposed length."""
    p, ref = load_all()[name], Trace.read_csv(reference_files.path_for(name))
    out = native.run(p.settings, ref.time, p.v_ext, outputs=("f", "f_ce"), rtol=1e-11, length=p.length)
    off = native.run({**p.settings, "k_fd": 0.0}, ref.time, p.v_ext, outputs=("f",), rtol=1e-11, length=p.length)
    assert np.abs(out[:, 0] - ref["f"]).max() <= 1e-8
    assert np.abs(out[:, 1] - ref["f_ce"]).max() <= 1e-8
    assert off.max() - out[:, 0].max() > 0.02        # it does depress: 0.07 N and 0.05 N


@pytest.mark.parametrize("name", PROTOCOLS)
def test_the_state_is_the_quadrature_of_its_equation(native, name):
    """fd(t) = int_0^t e^{-(t-s)/tau_fd} k_fd f_ce max(dx_ce/dt, 0) ds, summed by the trapezoid
    rule over the model's own f_ce and x_ce (its rate by central differences) on a 10 us grid:
    a second integration of the same equation, not the integrator's."""
    p = load_all()[name]
    prm = resolve(p.settings)
    t = np.arange(0.0, p.stop_time, 1e-5)
    out = native.run(p.settings, t, p.v_ext, outputs=("fd", "f_ce", "x_ce"), rtol=1e-11, length=p.length)
    speed = np.gradient(out[:, 2], t)
    fd, growth = out[:, 0], prm["k_fd"] * np.maximum(out[:, 1], 0.0) * np.maximum(speed, 0.0)
    quad = np.zeros(len(t))
    decay = np.exp(-np.diff(t) / prm["tau_fd"])
    for k in range(1, len(t)):                  # exact decay, the growth by the trapezoid rule
        quad[k] = quad[k - 1] * decay[k - 1] + 0.5 * (growth[k - 1] * decay[k - 1] + growth[k]) * (t[k] - t[k - 1])
    assert fd.max() > 0.05
    assert np.abs(fd - quad).max() <= 2e-4 * fd.max()


@pytest.mark.parametrize("name", PROTOCOLS)
def test_the_contractile_force_is_divided_by_one_plus_fd(native, name):
    """f_ce = FL(x_ce) f_ce(Ca_act) / (1 + fd), eq. (8) evaluated here from the outputs."""
    p = load_all()[name]
    prm = resolve(p.settings)
    t = np.arange(0.0, p.stop_time, 1e-3)
    out = native.run(p.settings, t, p.v_ext, outputs=("f_ce", "fd", "Ca_act", "x_ce"), length=p.length)
    undepressed = np.array([eq.active(ca, x, 1.0, prm)[0] for ca, x in out[:, 2:4]])
    assert out[:, 0] * (1.0 + out[:, 1]) == pytest.approx(undepressed, rel=1e-12, abs=1e-15)


def test_after_the_muscle_relaxes_the_depression_decays_with_tau_fd(native):
    p = load_all()["imposed_ssc_depression"]
    tau = resolve(p.settings)["tau_fd"]
    times = np.array([0.45, 0.5, 0.55])                  # the burst ended at 0.3 s
    fd = native.run(p.settings, times, p.v_ext, outputs=("fd",), rtol=1e-12, length=p.length)
    assert fd[0] > 1e-3
    assert fd[1:] / fd[:-1] == pytest.approx(np.exp(-0.05 / tau), rel=1e-6)


def test_the_paper_scheme_converges_to_the_reference():
    """Euler on the fd state beside the mechanics converges at first order, as it does without
    it (measured: 2.8 and 1.4 mN at 4 and 2 us; imposed_ssc_triangle, off, 2.2 mN at 2 us)."""
    p = load_all()["imposed_ssc_depression"]
    ref = Trace.read_csv(reference_files.path_for(p.name))
    err = [np.abs(paper_scheme.simulate(p.settings, p.stop_time, dt=dt, dt_out=1e-4, length=p.length)["f"]
                  - ref["f"]).max() for dt in (4e-6, 2e-6)]
    assert err[1] <= 2e-3 and 1.8 <= err[0] / err[1] <= 2.2


@pytest.mark.parametrize("name,value,expected", [("k_fd", -1.0, "k_fd"), ("tau_fd", 0.0, "tau_fd")])
def test_a_setting_out_of_range_is_refused_by_name(native, name, value, expected):
    with pytest.raises(ModelError, match=expected):
        native.run({name: value}, np.array([0.0, 0.01]))
    with pytest.raises(ModelError, match=expected):
        resolve({name: value})


# --- identify: chosen where the trials show it, and recovered there

# rat GMe1's fit with every 4th cycle (docs/identification.md), rounded; the force depression
# as its cycles gave it
RAT = {"t_0": 0.009, "alpha": 4e-20, "a_c2": 1e-5, "f_max": 8.0e3, "k_s0": 1.0e4, "a_mc1": 12.0, "a_mc2": 50.0,
       "a_mc3": 8.5, "c_0": 1.6, "fl_w": 4.7e-3, "x_opt": -0.0445, "f_pe": 0.14, "l_pe": 3.8e-3, "amplitude": 6.6,
       "mechanics": 1.0, "k_fd": 13.8, "tau_fd": 0.27}
FITTED = ["f_max", "k_s0", "a_mc1", "k_fd", "tau_fd"]
NOISE = 4e-4      # N: the rats' force noise
COLUMNS = "time=Time [s],L=Lmtc [m],stim=STIM [ ],f=fGM [N]"


def _cycles(native, folder, n_cycles: int = 2) -> list:
    """Stretch-shortening cycles as the rats' SSC trials are recorded (GMe1's PB family): a
    triangle of 8 mm at 40 mm/s between 39.5 and 47.5 mm, a 20-pulse burst of 5 ms gate marks
    at 100 Hz from the top of each shortening, 2 kHz, the rats' noise; and one 10-pulse
    isometric train at 45 mm."""
    rng = np.random.default_rng(11)
    period, t_end = 0.4, 0.3 + 0.4 * n_cycles
    t = np.arange(0.0, t_end, 5e-4)
    phase = np.mod(t - 0.1, period) / period
    cyc = np.where(phase < 0.5, 0.0395 + 0.008 * 2 * phase, 0.0475 - 0.008 * 2 * (phase - 0.5))
    ssc = np.where(t < 0.1, 0.0395, cyc)
    onsets_ssc = [0.1 + k * period + 0.2 + 0.01 * j for k in range(n_cycles) for j in range(20)]
    paths = []
    for name, length, onsets in (("ssc", ssc, onsets_ssc),
                                 ("isom", np.full(len(t), 0.045), [0.2 + 0.01 * j for j in range(10)])):
        gate, steps = marked_pulses(t, onsets)
        f = native.run({**RAT, "amplitude": 0.0}, t, steps, length=trials.length_knots(t, length))
        path = folder / f"{name}.csv"
        np.savetxt(path, np.column_stack([t, length, 8.0 * gate, f + rng.normal(0.0, NOISE, len(t))]),
                   delimiter=",", header="Time [s],Lmtc [m],STIM [ ],fGM [N]", comments="")
        paths.append(path)
    return paths


def _load(paths):
    return [trials.load(p, dict(kv.split("=") for kv in COLUMNS.split(","))) for p in paths]


def test_chosen_where_the_muscle_is_stimulated_in_two_shortening_phases(native, tmp_path):
    paths = _cycles(native, tmp_path)
    both, isom = _load(paths), _load(paths[1:])
    names, _, notes = identify.default_fitted(both, {"amplitude": 6.6})
    assert {"k_fd", "tau_fd"} <= set(names)
    assert any(n.startswith("chosen: the force depression (k_fd, tau_fd): 1 trial(s) are stimulated") for n in notes)
    assert depression.active_phases(both[0], {"amplitude": 6.6}) == 2 and len(depression.shortening_phases(both[0])) == 2
    names, _, notes = identify.default_fitted(isom, {"amplitude": 6.6})
    assert "k_fd" not in names and any(n.startswith("held: the force depression off") for n in notes)
    # the start: one phase's measured work (5.9 N over its 8 mm of shortening: 0.047 J) inverted
    work = depression.phase_work(both[0], {"amplitude": 6.6})
    assert 0.03 < work < 0.06
    assert depression.starts(both, {"amplitude": 6.6}, {"k_fd"}) == {"k_fd": pytest.approx(1.0 / work)}
    # a step-ramp's one shortening phase is no cycle: the same train, the length ramped once
    ramp = both[0]
    ramp.length = (np.array([0.0, 0.3, 0.5, 1.1]), np.array([-0.0475, -0.0475, -0.0395, -0.0395]))
    assert depression.active_phases(ramp, {"amplitude": 6.6}) == 1 and not depression.cycles([ramp], {"amplitude": 6.6})


def test_identify_recovers_the_depression_from_cycles(native, fmu_path, tmp_path):
    """The cycles and the isometric train, the other parameters held at the truth: from the
    data's start (1/the phase work: 21 1/J), k_fd and tau_fd within 0.1 % of the truth and 4
    standard errors (measured: 13.8015 +- 0.0008 1/J, 0.269986 +- 0.000017 s)."""
    paths = _cycles(native, tmp_path)
    out = tmp_path / "fit.json"
    held = [a for n, v in RAT.items() if n not in FITTED and n != "mechanics" for a in ("--set", f"{n}={v}")]
    code = cli.main(["identify", *map(str, paths), "--columns", COLUMNS, "--fit", ",".join(FITTED),
                     "--fmu", str(fmu_path), "--out", str(out), "--workers", "1", "--quiet", *held])
    assert code == 0
    doc = json.loads(out.read_text())
    for name in ("k_fd", "tau_fd"):
        got, se = doc["parameters"][name], doc["standard_error"][name]
        assert got == pytest.approx(RAT[name], rel=1e-3) and abs(got - RAT[name]) <= 4.0 * se
