"""The reference solver: physics the paper states, analytic values, convergence."""
import math

import numpy as np
import pytest

from muscle_fmu.model import paper_scheme, reference, reference_files
from muscle_fmu.model.summary import onset_time
from muscle_fmu.model.traces import Trace

TAU = 692.0 * 1.23e-7
V_TH = 4.12e-7 / (1.23e-7 * (1 - math.exp(-4e-4 / TAU)))   # threshold voltage, 0.4 ms pulse


def test_threshold_voltage():
    assert V_TH == pytest.approx(3.3804, abs=1e-4)
    below = reference.simulate({"amplitude": 3.35}, 0.2)
    above = reference.simulate({"amplitude": 3.45}, 0.2)
    assert below["Ca"].max() < 1e-100          # no calcium ever released
    assert above["Ca"].max() > 1e-2
    assert np.ptp(below["f"]) == 0.0           # force flat at rest


def test_electrode_current_on_the_grid(ref_traces):
    tr = ref_traces["tetanus"]
    assert tr["i"][0] == pytest.approx(6.6 / 692 + 6.6 / 558, rel=1e-12)   # t = 0: onset
    k = int(round(5e-4 / 1e-4))       # 0.1 ms after the pulse ended
    q = 1.23e-7 * 6.6 * (1 - math.exp(-4e-4 / TAU)) * math.exp(-1e-4 / TAU)
    assert tr["i"][k] == pytest.approx(-q / (1.23e-7 * 692), rel=1e-9)
    assert tr["q_c"][k] == pytest.approx(q, rel=1e-9)


def test_tetanus_reaches_f_max(ref_traces):
    f = ref_traces["tetanus"]["f"]
    assert f.max() == pytest.approx(0.70, abs=0.01)
    assert f.max() == pytest.approx(0.704, rel=0.01)    # plateau = f_max (reading 1)


def test_incomplete_tetanus_ripples(ref_traces):
    tr = ref_traces["incomplete_tetanus"]
    t, f = tr.time, tr["f"]
    # between two pulses late in the train the force falls by a visible amount
    for k in (4, 5):
        a, b = 0.0215 + k / 20, 0.0215 + (k + 1) / 20
        seg = f[(t >= a) & (t < b)]
        peak = int(np.argmax(seg))
        assert seg[peak] - seg[peak:].min() > 0.01
    assert f.max() < 0.6


def test_twitch_onset_after_dead_time(ref_traces):
    t_on = onset_time(ref_traces["twitch"])
    assert 0.0215 <= t_on <= 0.0215 + 1e-3


def test_dead_time_shifts_force_exactly():
    shift = 0.0123
    a = reference.simulate({"train_duration": 0.001}, 0.3)
    b = reference.simulate({"train_duration": 0.001, "t_0": 0.0215 + shift}, 0.3)
    n = int(round(shift / 1e-4))
    assert np.abs(b["f"][n:] - a["f"][:-n]).max() < 1e-7
    assert np.ptp(b["f"][: n + 215]) == 0.0


def test_printed_a_c1_gives_no_contraction():
    printed = reference.simulate({"a_c1": 4.00e-10}, 0.6)
    # release per pulse <= a_c1 * C*V * pulse_width = 1.3e-19 mol/L: below the solver's
    # absolute calcium tolerance (1e-13 per step), so only that noise is seen
    assert printed["Ca"].max() < 1e-10
    assert np.ptp(printed["f"]) < 1e-9
    assert reference.simulate({}, 0.6)["f"].max() > 0.69


def test_larger_s_Ca_removes_resting_force():
    assert reference.simulate({"amplitude": 0.0}, 0.01)["f"][0] == pytest.approx(-0.0165463, abs=1e-7)
    assert abs(reference.simulate({"amplitude": 0.0, "s_Ca": 1e3}, 0.01)["f"][0]) < 1e-13


def test_reference_is_converged(protos, ref_traces):
    """A 10x tighter tolerance (1e-13, near double precision) moves force by < 1e-8 N
    (measured 3.8e-9 N at most, on velocity_viscosity) and calcium by < 1e-8 mol/L."""
    for name, pr in protos.items():
        fine = reference.simulate(pr.settings, pr.stop_time, v_ext_steps=pr.v_ext,
                                  rtol=reference.RTOL / 10)
        assert np.abs(fine["f"] - ref_traces[name]["f"]).max() < 1e-8, name
        assert np.abs(fine["x"] - ref_traces[name]["x"]).max() < 1e-10, name
        assert np.abs(fine["Ca"] - ref_traces[name]["Ca"]).max() < 1e-8, name


def test_paper_scheme_converges_to_reference_at_first_order():
    """An independent fixed-step implementation approaches the reference as dt -> 0."""
    base = {"train_duration": 0.001}
    ref = reference.simulate(base, 0.15)
    err = [np.abs(paper_scheme.simulate(base, 0.15, dt=dt)["f"] - ref["f"]).max()
           for dt in (1e-5, 5e-6, 2.5e-6)]
    assert 1e-3 < err[0] < 1e-2
    for coarse, fine in zip(err, err[1:]):
        assert 1.8 < coarse / fine < 2.2


def test_committed_references_equal_a_fresh_run(protos, ref_traces):
    for name, pr in protos.items():
        committed = Trace.read_csv(reference_files.path_for(name))
        fresh = ref_traces[name]
        assert len(committed.time) == int(round(pr.stop_time / 1e-4)) + 1
        p = pr.params()
        assert ("sr" in committed.data) == (p["k_sr"] > 0.0)              # sr only where it moves
        assert ("Ca_act" in committed.data) == (p["tau_act"] > 0.0)       # Ca_act only where it is not Ca
        assert ("buf" in committed.data) == (p["k_buf"] > 0.0)            # buf only where the buffer is on
        for col in committed.data:
            scale = max(np.abs(fresh[col]).max(), 1e-300)
            assert np.abs(committed[col] - fresh[col]).max() <= 1e-10 * scale, (name, col)


def test_paper_scheme_with_the_store_converges_at_first_order():
    """The store's Euler update in the fixed-step scheme against the reference's ODE state:
    a 100 Hz train that takes the store to 0.18 (measured max abs(dsr) 1.30e-2, 6.3e-3, 3.2e-3)."""
    base = {"amplitude": 6.6, "frequency": 100.0, "train_duration": 0.1, "k_sr": 0.05, "tau_sr": 0.3}
    ref = reference.simulate(base, 0.15)
    assert ref["sr"].min() < 0.5
    err = [np.abs(paper_scheme.simulate(base, 0.15, dt=dt)["sr"] - ref["sr"]).max()
           for dt in (1e-5, 5e-6, 2.5e-6)]
    assert 1e-4 < err[0] < 1e-1
    for coarse, fine in zip(err, err[1:]):
        assert 1.8 < coarse / fine < 2.2
