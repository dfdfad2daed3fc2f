"""The FMU's stimulus, delay, rest and load semantics, checked against closed forms."""
import math
from ctypes import c_double

import numpy as np
import pytest

from fmu_util import get, open_fmu, run_cs, start
from muscle_fmu.model import protocols, reference
from muscle_fmu.fmu import validate
from muscle_fmu.model.variables import VALUE_REFERENCE as VR

TAU = 692.0 * 1.23e-7

SECOND_THRESHOLD = "potentiation_above"   # docs/model.md, section 5b


def test_every_protocol_validates_in_me_and_cs(fmu_path, tmp_path):
    """CI runs three of validate's four communication steps (not 1e-5 s, a third of the
    time; `muscle-fmu validate` runs it)."""
    steps = validate.CS_STEPS[1:]
    rows = validate.validate(fmu_path, report=tmp_path, steps=steps)
    protos = protocols.load_all()
    n = len(protos)
    cs_runs = sum(validate.lands_on_grid(p, h) for p in protos.values() for h in steps)
    assert len(rows) == n * len(validate.ME_TOLERANCES) + cs_runs
    bad = [r.line() for r in rows if not r.ok]
    assert not bad, "\n".join(bad)
    # CS at fmpy's default, the DefaultExperiment tolerance 1e-6 (1e-7 inside): <= 1e-6 N
    cs = [r for r in rows if r.mode == "CS"]
    # measured 1.8e-7 N; potentiation_above 1.21e-6 N (at h 1e-3, the last twitch's onset: the second
    # threshold's force turns on inside the calcium's rise, 2.6e-6 of its peak at the 1e-6 tolerance)
    assert max(r.df for r in cs if r.protocol != SECOND_THRESHOLD) < 1e-6
    assert max(r.df for r in cs if r.protocol == SECOND_THRESHOLD) < 1.5e-6
    me = [r for r in rows if r.mode == "ME" and r.setting == 1e-6]
    paper = [r.df for r in me if not r.protocol.startswith(("fatigue", "imposed", "activation"))]
    # the goal at the DefaultExperiment tolerance was 1e-5 N (8.3e-6 with one state); with the
    # force depression's state fd beside x_ce_rel CVode's RMS norm averages over two states
    # (src/muscle_fmu/fmu/validate.py): measured 2.8e-5 N (stiff_load)
    assert max(paper) < 4e-5
    # at an imposed length (length_host.py sets x_in at every evaluation) the host's own error
    # of the state x_ce - x_in: measured 1.56e-5 N on the work-loop sine (its 400 knots are
    # steps of the state's rate), 9.7e-7 N on the paper's tendon, 7.1e-6 N or less on the others;
    # with two states 1.96e-5 N at most
    imposed = {r.protocol: r.df for r in me if r.protocol.startswith("imposed")}
    assert max(imposed.values()) < 3e-5
    assert imposed["imposed_paper_tendon"] < 1e-5        # 7.6e-3 N with x_ce as the state
    # with the fatigue extension the tetanus ripples down the steep part of f_ce(Ca), and
    # the host's error grows with it (measured 2.5e-5 and 2.6e-5 N; it falls 8x per decade of rtol;
    # activation_tetanus, the store with the activation on, 1.8e-5 N)
    assert max(r.df for r in me) < 5e-5
    assert len(list(tmp_path.glob("*.png"))) == n


def test_every_protocol_validates_through_the_fmi3_fmu(fmu3_path, tmp_path):
    """The FMI 3.0 FMU under the same limits, its CS with and without Event Mode (CI runs
    one communication step of the four; `muscle-fmu validate` runs all of them)."""
    rows = validate.validate(fmu3_path, report=tmp_path, steps=(1e-3,))
    protos = protocols.load_all()
    n = len(protos)
    cs_runs = sum(validate.lands_on_grid(p, 1e-3) for p in protos.values())
    assert len(rows) == n * len(validate.ME_TOLERANCES) + 2 * cs_runs and {r.fmi for r in rows} == {"3.0"}
    bad = [r.line() for r in rows if not r.ok]
    assert not bad, "\n".join(bad)
    assert {r.mode for r in rows} == {"ME", "CS", "CS+E"}
    cs = [r for r in rows if r.mode.startswith("CS")]
    assert max(r.df for r in cs if r.protocol != SECOND_THRESHOLD) < 1e-6     # as the FMI 2.0 FMU's
    assert max(r.df for r in cs if r.protocol == SECOND_THRESHOLD) < 1.5e-6
    assert len(list(tmp_path.glob("*_fmi3.png"))) == n


@pytest.mark.parametrize("setting", [{"frequency": 0.0}, {"frequency": -5.0}, {"amplitude": 0.0}])
def test_no_pulses(unzipped, setting):
    fmu = open_fmu(unzipped)
    start(fmu, setting)
    rows = np.array(run_cs(fmu, 0.2, 1e-3, ("v", "q_c", "f")))
    assert np.all(rows[:, 0] == 0.0) and np.all(rows[:, 1] == 0.0)
    assert np.ptp(rows[:, 2]) == 0.0


def test_amplitude_and_frequency_are_read_at_onset(unzipped):
    fmu = open_fmu(unzipped)
    start(fmu, {"train_duration": 0.1})
    h = 1e-5
    fmu.doStep(0.0, h)
    fmu.setReal([VR["amplitude"], VR["frequency"]], [3.0, 100.0])   # during the first pulse
    t, seen = h, []
    while t < 0.06:
        fmu.doStep(t, h)
        t += h
        seen.append((t, get(fmu, "v")[0]))
    assert all(v == 6.6 for s, v in seen if s < 4e-4 - 1e-9)        # first pulse keeps 6.6 V
    on = [s for (s, v), (_, prev) in zip(seen[1:], seen) if v > 0 and prev == 0]
    assert on[0] == pytest.approx(1 / 35, abs=h)                     # next onset: old period
    assert on[1] == pytest.approx(1 / 35 + 0.01, abs=h)              # then the new one
    assert max(v for s, v in seen if s > 0.02) == 3.0


def test_pulses_resume_when_frequency_becomes_positive(unzipped):
    fmu = open_fmu(unzipped)
    start(fmu, {"frequency": 0.0})
    run_cs(fmu, 0.05, 1e-3)
    fmu.setReal([VR["frequency"]], [20.0])
    fmu.doStep(0.05, 1e-4)
    assert get(fmu, "v") == [6.6]


def test_v_ext_reaches_the_delayed_charge_after_t_0(unzipped):
    fmu = open_fmu(unzipped)
    start(fmu, {"amplitude": 0.0})
    h, t = 1e-4, 0.0
    run_cs(fmu, 0.1, h)
    fmu.setReal([VR["v_ext"]], [-3.6])
    delayed = {}
    for k in range(1000, 1400):
        fmu.doStep(k * h, h)
        delayed[k + 1] = get(fmu, "q_d", "q")
    t_0 = 0.0215
    for k, (q_d, q) in delayed.items():
        t = k * h - 0.1
        assert q == pytest.approx(-1.23e-7 * 3.6 * (1 - math.exp(-t / TAU)), rel=1e-12, abs=1e-22)
        s = t - t_0
        expect = 0.0 if s <= 0 else -1.23e-7 * 3.6 * (1 - math.exp(-s / TAU))
        assert q_d == pytest.approx(expect, rel=1e-9, abs=1e-18)   # 1e-18 C: 2e-16 s of timing


def test_starts_at_rest(unzipped):
    fmu = open_fmu(unzipped, kind="ME")
    start(fmu, {"train_start": 0.1})
    der, z = (c_double * 2)(), (c_double * 1)()
    fmu.getDerivatives(der, 2)
    assert abs(der[0]) < 1e-15       # x_ce at its resting equilibrium
    assert der[1] == 0.0 and get(fmu, "fd") == [0.0]   # no depression at rest
    fmu.getEventIndicators(z, 1)
    assert z[0] == 1.0               # no stretch switch with k_p0 = 0
    assert get(fmu, "q_c", "Ca") == [0.0, 0.0]
    f0 = get(fmu, "f")[0]
    assert f0 == pytest.approx(0.704 * (1 - math.exp(13.6 * 0.0303)) / (1 + math.exp(100 * 0.0303)), rel=1e-12)


def test_host_spring_through_f_load_equals_a_stiffer_load(unzipped):
    """Closing the loop f_load = k_h x from the host equals k_l + k_h inside the model."""
    k_h, h = 400.0, 1e-5
    fmu = open_fmu(unzipped)
    f_rest = reference.simulate({"k_l": 100.0 + k_h}, 0.001)["f"][0]
    start(fmu, {"f_load": k_h * f_rest / (100.0 + k_h)})     # the closed loop at rest
    f = []
    for k in range(int(0.4 / h)):
        x = get(fmu, "x")[0]
        fmu.setReal([VR["f_load"]], [k_h * x])
        fmu.doStep(k * h, h)
        f.append(get(fmu, "f")[0])
    ref = reference.simulate({"k_l": 100.0 + k_h}, 0.4, dt_out=h)
    # f_load only enters at communication points: first-order coupling error in h
    err = np.abs(np.array(f) - ref["f"][1:]).max()
    assert err < 1.5e-3          # measured 5.9e-4 at h = 1e-5
    assert max(f) == pytest.approx(ref["f"].max(), abs=1e-4)


def test_tunable_load_can_change_between_steps(unzipped):
    fmu = open_fmu(unzipped)
    start(fmu)
    run_cs(fmu, 0.2, 1e-3)
    fmu.setReal([VR["k_l"]], [1000.0])
    run_cs(fmu, 0.25, 1e-3, t0=0.2)
    assert get(fmu, "k_l") == [1000.0]


@pytest.mark.parametrize("signal,h,tolerance", [
    ("toggle", 1e-4, 1e-9),     # 215 changes within t_0: exact
    ("toggle", 1e-6, 0.02),     # 21,500: merged; the delayed side lacks the ripple (1.2 % measured)
    ("sine", 1e-6, 1e-5),       # 21,500 changes of a smooth 100 Hz input: 9e-7 measured
])
def test_delay_history_stays_bounded_whatever_the_step_pattern(unzipped, signal, h, tolerance):
    """v_ext changed at every step. Beyond 8192 pending changes, changes closer than
    t_0/8192 are merged keeping the voltage's integral, so the delayed charge keeps its mean."""
    fmu = open_fmu(unzipped)
    start(fmu, {"amplitude": 0.0})
    n, lag = int(round(0.05 / h)), int(round(0.0215 / h))
    q, q_d = np.empty(n), np.empty(n)
    for k in range(n):
        v = (-7.2 if k % 2 == 0 else 0.0) if signal == "toggle" else -3.6 - 3.6 * math.sin(200 * math.pi * k * h)
        fmu.setReal([VR["v_ext"]], [v])
        fmu.doStep(k * h, h)
        q[k], q_d[k] = get(fmu, "q", "q_d")
    err = np.abs(q_d[lag:] - q[:-lag]).max() / np.abs(q).max()
    assert err < tolerance


def test_closed_form_calcium_matches_the_reference(unzipped, protos, ref_traces):
    """Calcium in closed form (with the sigmoid's smoothing of the release added at each
    crossing, -1.8e-8 mol/L per pulse at 3.6 V) against the reference, which integrates the
    sigmoid itself: within 5e-9 mol/L (measured 2.3e-9 at Ca = 5.08, the reference's own
    convergence) on every protocol."""
    from muscle_fmu.fmu.run import simulate_fmu
    for name, p in protos.items():
        tr = simulate_fmu(unzipped, p.settings, p.stop_time, "CoSimulation", 1e-4, p.v_ext)
        k = np.rint(tr.time / 1e-4).astype(int)
        assert np.abs(tr["Ca"] - ref_traces[name]["Ca"][k]).max() < 5e-9, name


def test_an_input_set_before_a_step_holds_for_an_onset_at_its_start(unzipped):
    """CS: amplitude set before fmi2DoStep(t, h) is what a pulse with its onset at t reads,
    at t = 0 and at a later communication point on an onset (25 Hz: onsets every 0.04 s)."""
    fmu = open_fmu(unzipped)
    start(fmu, {"frequency": 25.0})
    h, seen = 1e-4, {}
    for k in range(1200):
        t = k * h
        if k == 0:
            fmu.setReal([VR["amplitude"]], [0.0])      # silences the pulse at t = 0
        if k == 400:
            fmu.setReal([VR["amplitude"]], [3.0])      # the onset at 0.04 s reads it
        fmu.doStep(t, h)
        seen[k] = get(fmu, "v", "f")
    assert seen[0][0] == 0.0 and seen[400][0] == 3.0 and seen[800][0] == 3.0
    assert max(abs(f - seen[0][1]) for _, f in seen.values()) < 1e-12   # below threshold: at rest


def test_an_input_set_in_event_mode_holds_for_the_onset_there(unzipped):
    """ME: the same rule; inputs set in Event Mode before fmi2NewDiscreteStates at an onset."""
    fmu = open_fmu(unzipped, kind="ME")
    start(fmu, {"frequency": 25.0})
    fmu.setReal([VR["amplitude"]], [0.0])
    info = fmu.newDiscreteStates()
    assert get(fmu, "v")[0] == 0.0
    fmu.enterContinuousTimeMode()
    while info[4] and info[5] < 0.04 + 1e-9:
        fmu.setTime(info[5])
        fmu.enterEventMode()
        if abs(info[5] - 0.04) < 1e-9:
            fmu.setReal([VR["amplitude"]], [3.0])
        info = fmu.newDiscreteStates()
        fmu.enterContinuousTimeMode()
    assert get(fmu, "v")[0] == 3.0
