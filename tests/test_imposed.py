"""The imposed-length port and the force-length extension (docs/model.md, section 6).

- The load-spring mode (mechanics = 0, the default) is the FMU it was before the port: golden
  traces from commit d64c4e0 (tests/data/make_spring_golden.py): in Model Exchange bit for bit
  until the force depression's state fd joined x_ce_rel (issue 35), now within the host's
  tolerance (calcium exact); in Co-Simulation within 5e-9 N, since the release's step cap
  follows the charge's transient (cosim.c, issue 33; measured 2.6e-9 N at most, calcium
  unchanged).
- At an imposed length the batch library and the FMUs follow the reference model (scipy,
  an independent integration of the same equations), and steady states follow from the
  equations solved by hand here.
- A master that closes the imposed length through a spring is the load-spring mode: in
  Model Exchange exactly (the same ODE); in Co-Simulation at first order in the step with
  the last step's speed, and within 1e-6 N (second order) when the master iterates each
  step and the series element is compliant.
- Bad settings are refused with the name and the expected value.
"""
from __future__ import annotations

import math
import os
from ctypes import c_double
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from fmu_util import open_fmu, start
from muscle_fmu.model import equations as eq
from muscle_fmu.model import reference, reference_files
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.params import resolve
from muscle_fmu.model.protocols import load_all
from muscle_fmu.model.traces import Trace
from muscle_fmu.model.variables import VALUE_REFERENCE as VR

GOLDEN = Path(__file__).parent / "data" / "spring_golden.npz"
RAT = dict(mechanics=1.0, f_max=15.0, k_s0=2.0e4, c_0=50.0, a_mc1=2.0, amplitude=6.6, frequency=100.0)
FL = dict(fl_w=3e-3, x_opt=0.0, a_cl=100.0, f_pe=0.2, l_pe=1e-3)


def _golden_module():
    import importlib.util
    spec = importlib.util.spec_from_file_location("make_spring_golden", GOLDEN.with_name("make_spring_golden.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("version", ["fmi2", "fmi3"])
@pytest.mark.parametrize("kind", ["CoSimulation", "ModelExchange"])
def test_load_spring_mode_is_the_fmu_before_the_port(fmu_path, fmu3_path, version, kind):
    golden = _golden_module()
    fmu = fmu_path if version == "fmi2" else fmu3_path
    data = np.load(GOLDEN)
    for k, case in enumerate(golden.CASES):
        now, before = golden.run(str(fmu), kind, case), data[f"{version}_{kind}_{k}"]
        if kind == "ModelExchange":
            # the host integrates two states now (x_ce_rel and the force depression fd, 0 here):
            # at the output times both runs share (a state event can move one), calcium is
            # exact in both (to rounding: its closed form starts from the last event) and the
            # force moves within the host's rtol 1e-8 (measured 7.6e-8 N)
            _, i, j = np.intersect1d(now[:, 0], before[:, 0], return_indices=True)
            assert len(i) >= 300, (version, kind, case)
            assert np.allclose(now[i, 4], before[j, 4], rtol=1e-12, atol=1e-300), (version, kind, case)
            assert np.abs(now[i, 1] - before[j, 1]).max() <= 2e-7, (version, kind, case)
            continue
        # columns: time, f, x, f_ce, Ca (golden.OUTPUTS)
        assert np.array_equal(now[:, [0, 4]], before[:, [0, 4]]), (version, kind, case)
        assert np.abs(now[:, 1] - before[:, 1]).max() <= 5e-9, (version, kind, case)


CASES = {   # name: settings, length knots (t, x_in)
    "triangle": ({**RAT, "train_duration": 0.2, "train_start": 0.05},
                 ([0.0, 0.1, 0.2, 0.3], [0.0, 1e-3, -1e-3, 0.0])),
    "force_length": ({**RAT, **FL, "train_duration": 0.2, "k_p0": 100.0, "a_mc2": 0.5, "a_ms": 50.0},
                     ([0.0, 0.05, 0.25, 0.3], [-1e-3, -1e-3, 2e-3, 2e-3])),
}


@pytest.mark.parametrize("name", list(CASES))
def test_batch_follows_the_reference_at_an_imposed_length(native, name):
    """The C core (batch library, default rtol 1e-9) against scipy's Radau at rtol 1e-12:
    within 1e-7 N (measured 1.6e-8 N and 9.6e-9 N), x exactly the imposed length."""
    settings, length = CASES[name]
    ref = reference.simulate(settings, 0.35, 1e-3, length=length)
    out = native.run(settings, ref.time, outputs=("f", "x", "f_ce"), length=length)
    assert np.abs(out[:, 0] - ref["f"]).max() <= 1e-7
    assert np.abs(out[:, 1] - np.interp(ref.time, *length)).max() <= 1e-15
    assert np.abs(out[:, 2] - ref["f_ce"]).max() <= 1e-7
    assert ref["f"].max() > 10.0                        # a real contraction


def steady_isometric(p: dict, x: float) -> float:
    """The plateau of a fused tetanus held at x, solved here: calcium's plateau saturates
    f_ce(Ca) at f_max, so with v_ce = 0 the force balance is f_max FL(x_ce) + f_pe(x_ce) =
    k_s (x_ce - x), k_s = a_ms f_ce + k_s0: one equation in x_ce."""
    def balance(xc):
        fl = math.exp(-((xc - p["x_opt"]) / p["fl_w"]) ** 2)
        fce = p["f_max"] * fl
        return fce + p["f_pe"] * math.exp(-(xc - p["x_opt"]) / p["l_pe"]) - (p["a_ms"] * fce + p["k_s0"]) * (xc - x)
    xc = brentq(balance, x - 1e-2, x + 1e-2, xtol=1e-16)
    return (p["a_ms"] * p["f_max"] * math.exp(-((xc - p["x_opt"]) / p["fl_w"]) ** 2) + p["k_s0"]) * (xc - x)


@pytest.mark.parametrize("x", [2e-3, 0.0, -2e-3])
def test_isometric_plateau_follows_the_force_length_relation(native, x):
    """A 1 s, 300 Hz tetanus saturates calcium (f_ce within 1e-9 of f_max FL); its plateau is
    the balance of active, passive and series forces, solved independently."""
    settings = {**RAT, **FL, "a_cl": 0.0, "frequency": 300.0, "train_duration": 1.0, "x_in": x, "a_c2": 50.0}
    p = resolve(settings)
    f = native.run(settings, [0.9], length=([0.0], [x]))[0]
    assert f == pytest.approx(steady_isometric(p, x), rel=1e-6)
    # and the resting (passive) force before any pulse: f_ce(0) FL + f_pe at the balance
    rest = native.run({**settings, "amplitude": 0.0}, [0.1], length=([0.0], [x]))[0]
    xc = eq.rest_x_ce(p, 0.0, x)
    assert rest == pytest.approx(eq.k_s(eq.active(0.0, xc, 1.0, p)[0], p) * (xc - x), rel=1e-9, abs=1e-12)


def test_quick_release_drops_the_force_by_the_series_stiffness(native):
    """A release much faster than the CE (0.2 mm in 20 us, against c/k_s = 2.5 ms) drops the
    force by k_s times the step, before the CE moves (within 2 %: the CE moves 0.8 % of the
    time constant)."""
    settings = {**RAT, "train_duration": 0.3, "a_c2": 50.0}
    step = 2e-4
    length = ([0.0, 0.2, 0.2 + 2e-5], [0.0, 0.0, step])
    f = native.run(settings, [0.2, 0.2 + 2e-5], length=length)
    ks = settings["k_s0"] + resolve(settings)["a_ms"] * settings["f_max"]
    assert f[0] - f[1] == pytest.approx(ks * step, rel=0.02)


SPRING = dict(frequency=35.0, amplitude=6.6, train_duration=0.3, a_mc2=0.0, f_load=0.05)   # k_l 100 N/m
T_OUT = np.arange(1, 401) * 1e-3


def spring_mode_force(unzipped, settings):
    """The built-in load spring (mechanics = 0), CS at 1e-4 s (its own rtol 1e-9)."""
    from muscle_fmu.fmu.run import simulate_fmu
    tr = simulate_fmu(unzipped, settings, T_OUT[-1], "CoSimulation", 1e-4)
    return np.interp(T_OUT, tr.time, tr["f"]), tr["x"][0]


def consistent_end(fmu, k_l, f_load):
    """x_in with k_l x_in + f_load = f(x_in): f is affine in x_in at a fixed state, so two
    evaluations solve it."""
    x0 = fmu.getReal([VR["x_in"]])[0]
    fmu.setReal([VR["x_in"]], [x0])
    f0 = fmu.getReal([VR["f"]])[0]
    fmu.setReal([VR["x_in"]], [x0 + 1e-6])
    slope = (fmu.getReal([VR["f"]])[0] - f0) / 1e-6
    x = x0 + (k_l * x0 + f_load - f0) / (slope - k_l)
    fmu.setReal([VR["x_in"]], [x])
    return x


def ce_at(fmu, x_ce, k_l, f_load):
    """Set the CE at x_ce and x_in where k_l x_in + f_load = f: the FMU's state counts x_ce
    from the imposed end (x_ce_rel = x_ce - x_in), so each trial end sets both; f is affine in
    x_in at a fixed x_ce, so two evaluations solve it."""
    def at(x):
        fmu.setReal([VR["x_in"]], [x])
        fmu.setContinuousStates((c_double * 2)(x_ce - x, 0.0), 2)   # (x_ce_rel, fd: no depression)
        return fmu.getReal([VR["f"]])[0]
    x0 = fmu.getReal([VR["x_in"]])[0]
    f0 = at(x0)
    slope = (at(x0 + 1e-6) - f0) / 1e-6
    at(x0 + (k_l * x0 + f_load - f0) / (slope - k_l))


def closure_me(unzipped, settings, x_rest):
    """A Model Exchange master closing the imposed length through the load spring: at every
    evaluation x_in solves the spring's equation; scipy's Radau (rtol 1e-10) between the
    FMU's time events, Event Mode at each. Its x_in is algebraic (no mass), and so is v_in:
    it integrates x_ce itself, from der(x_ce), which does not read v_in when a_mc2 = 0 (the
    FMU's state x_ce - x_in would: its rate is der(x_ce) - v_in; docs/hosts.md)."""
    from scipy.integrate import solve_ivp
    k_l, f_load = resolve(settings)["k_l"], settings["f_load"]
    me = open_fmu(unzipped, "ME", name="closure")
    start(me, {**settings, "mechanics": 1.0, "x_in": x_rest})

    def event_mode():
        while True:
            r = me.newDiscreteStates()
            if not r[0]:
                return r[5] if r[4] else math.inf

    def at(t, x_ce):
        me.setTime(t)
        ce_at(me, x_ce, k_l, f_load)

    def rhs(t, y):
        at(t, y[0])
        return me.getReal([VR["der(x_ce)"]])

    nxt = event_mode()
    me.enterContinuousTimeMode()
    t, y, f = 0.0, me.getReal([VR["x_ce"]])[0], []
    while t < T_OUT[-1]:
        t_b = min(nxt, T_OUT[-1])
        grid = T_OUT[(T_OUT > t) & (T_OUT <= t_b)]
        sol = solve_ivp(rhs, (t, t_b), [y], method="Radau", rtol=1e-10, atol=1e-18,
                        t_eval=np.unique(np.append(grid, t_b)))
        for tk, yk in zip(sol.t, sol.y[0]):
            if tk in grid:
                at(tk, yk)
                f.append(me.getReal([VR["f"]])[0])
        t, y = t_b, sol.y[0, -1]
        at(t, y)
        me.enterEventMode()
        nxt = event_mode()
        me.enterContinuousTimeMode()
        y = me.getReal([VR["x_ce"]])[0]
    return np.array(f)


def test_a_model_exchange_master_closing_the_length_through_a_spring_is_the_load_spring_mode(unzipped):
    """The same ODE through the other port: within 1e-6 N of the built-in load spring on a
    tetanus (measured in the note)."""
    spring, x_rest = spring_mode_force(unzipped, SPRING)
    closed = closure_me(unzipped, SPRING, x_rest)
    assert np.abs(closed - spring).max() <= 1e-6
    assert spring.max() > 0.5


def closure_cs(unzipped, settings, x_rest, h):
    """A Co-Simulation master: at each communication point x_in solves the spring's equation
    and v_in is its backward difference; within the step the FMU ramps x_in at v_in."""
    k_l, f_load = resolve(settings)["k_l"], settings["f_load"]
    cs = open_fmu(unzipped, "CS", name="closure_cs")
    start(cs, {**settings, "mechanics": 1.0, "x_in": x_rest})
    n = int(round(T_OUT[-1] / h))
    every = int(round(1e-3 / h))
    x_prev, f = x_rest, []
    for k in range(n):
        x = consistent_end(cs, k_l, f_load)
        cs.setReal([VR["v_in"]], [(x - x_prev) / h if k else 0.0])
        x_prev = x
        cs.doStep(k * h, h)
        if (k + 1) % every == 0:
            consistent_end(cs, k_l, f_load)
            f.append(cs.getReal([VR["f"]])[0])
    return np.array(f)


def test_a_co_simulation_master_closing_the_length_converges_to_the_load_spring_mode(unzipped):
    """In CS the length is a ramp within each step (x_in + v_in (t - t_k)) while the spring's x
    curves: the CE's damper sees the ramp's speed, so the force errs by about c * dv, first
    order in the step or better: 0.19 N at 1e-4 s, 2.3e-3 N at 1e-5 s (measured; c ~ 4.8 N.s/m,
    dv ~ a h / 2 with a ~ 20 m/s^2). The 1e-6 N of the ME closure is out of reach of a ramp
    contract in CS (h ~ 1e-8 s): couple a massless spring in ME, or a body with a state."""
    spring, x_rest = spring_mode_force(unzipped, SPRING)
    errors = [float(np.abs(closure_cs(unzipped, SPRING, x_rest, h) - spring).max()) for h in (1e-4, 1e-5)]
    assert errors[0] > 5 * errors[1], errors
    assert errors[1] < 5e-3, errors


def closure_cs_iterated(unzipped, settings, x_rest, h):
    """A Co-Simulation master that iterates each step (rollback through fmi2Get/SetFMUstate):
    the step's end x_1 is solved so that the spring's equation holds there too, the FMU
    ramping from x_k to x_1 (secant on x_1, from the linear extrapolation, at most 8 tries)."""
    k_l, f_load = resolve(settings)["k_l"], settings["f_load"]
    cs = open_fmu(unzipped, "CS", name="closure_iterated")
    start(cs, {**settings, "mechanics": 1.0, "x_in": x_rest})
    x_k = consistent_end(cs, k_l, f_load)
    x_prev, f, every = x_k, [], int(round(1e-3 / h))
    for k in range(int(round(T_OUT[-1] / h))):
        saved = cs.getFMUstate()

        def residual(x_1):
            cs.setFMUstate(saved)
            cs.setReal([VR["x_in"], VR["v_in"]], [x_k, (x_1 - x_k) / h])
            cs.doStep(k * h, h)
            cs.setReal([VR["x_in"]], [x_1])
            return cs.getReal([VR["f"]])[0] - (k_l * x_1 + f_load)

        a = 2.0 * x_k - x_prev
        r_a, b = residual(a), a + 1e-9
        for _ in range(8):
            if abs(r_a) <= 1e-12:
                break
            r_b = residual(b)
            if r_b == r_a:
                break
            a, r_a, b = b, r_b, b - r_b * (b - a) / (r_b - r_a)
        cs.freeFMUstate(saved)
        x_prev, x_k = x_k, a
        if (k + 1) % every == 0:
            f.append(cs.getReal([VR["f"]])[0])
    return np.array(f)


def test_an_iterating_co_simulation_master_closing_the_length_is_the_load_spring_mode(unzipped):
    """With a compliant series element (k_s0 = 1e3 N/m, as in a body: c/k_s ~ 5 ms, many steps)
    a master that solves each step's end point reproduces the built-in load spring within
    1e-6 N, at second order (measured 8.3e-7 N at 5e-5 s, 1.8e-7 N at 2.5e-5 s). With the
    paper's 6.15e6 N/m (c/k_s ~ 1 us, shorter than any step) the CE follows the ramp's speed
    at the step's end and the iterated closure stays first order (1.1e-3 N at 1e-4 s)."""
    tendon = {**SPRING, "k_s0": 1e3}
    spring, x_rest = spring_mode_force(unzipped, tendon)
    errors = [float(np.abs(closure_cs_iterated(unzipped, tendon, x_rest, h) - spring).max()) for h in (5e-5, 2.5e-5)]
    assert errors[1] <= 1e-6, errors
    assert errors[0] > 3.0 * errors[1], errors       # second order: 4x per halving
    assert spring.max() > 0.4


def test_refusals_name_the_setting_and_the_expected_value(native):
    with pytest.raises(ModelError, match=r"mechanics = 0.5; expected 0 \(the load spring\) or 1"):
        resolve({"mechanics": 0.5})
    with pytest.raises(ModelError, match="mechanics = 0.5; expected 0"):
        native.run({"mechanics": 0.5}, [0.1])
    with pytest.raises(ModelError, match="an imposed length needs mechanics = 1"):
        native.run({}, [0.1], length=([0.0, 1.0], [0.0, 1e-3]))
    with pytest.raises(ModelError, match="an imposed length needs mechanics = 1"):
        reference.simulate({}, 0.01, length=([0.0, 1.0], [0.0, 1e-3]))
    with pytest.raises(ModelError, match=r"x_in = 2 m is outside its range \[-1, 1\]"):
        resolve({"x_in": 2.0})
    with pytest.raises(ModelError, match="a_c2 = 200 L/mol with a_cl = 10 1/m: the length-dependent threshold "
                                         "needs a_c2 <= s_Ca = 100"):
        native.run({"a_c2": 200.0, "a_cl": 10.0, "mechanics": 1.0}, [0.1])
    with pytest.raises(ModelError, match="length knots must be finite"):
        native.run({"mechanics": 1.0}, [0.1], length=([0.0, 0.0], [0.0, 1e-3]))


# ---- the Model Exchange state: x_ce counted from the imposed end

def test_the_state_counts_x_ce_from_the_imposed_end(unzipped):
    """x_ce_rel = x_ce - x_in, its rate der(x_ce) - v_in. In Continuous-Time Mode the host holds
    the state, so a new x_in moves x_ce with it and the force stays (force-length off); in Event
    Mode x_ce is continuous, so the state jumps, the force drops by k_s dx, and the event update
    says the states changed."""
    fmu = open_fmu(unzipped, kind="ME")
    start(fmu, {"mechanics": 1.0, "k_s0": 1e3, "x_in": 1e-3, "v_in": 0.01})
    fmu.newDiscreteStates()
    fmu.enterContinuousTimeMode()
    fmu.setTime(0.1)                                        # mid-train (the FMU catches up on its events)
    state, der = (c_double * 2)(2e-4, 0.0), (c_double * 2)()   # the series spring stretched by 0.2 mm
    fmu.setContinuousStates(state, 2)
    x_ce, f, v_ce = fmu.getReal([VR["x_ce"], VR["f"], VR["der(x_ce)"]])
    assert x_ce == pytest.approx(1.2e-3, rel=1e-12) and f == pytest.approx(0.2, rel=1e-3)
    fmu.getDerivatives(der, 2)
    assert der[0] == pytest.approx(v_ce - 0.01, rel=1e-12)
    fmu.setReal([VR["x_in"]], [1.5e-3])
    moved = (c_double * 2)()
    fmu.getContinuousStates(moved, 2)
    assert moved[0] == pytest.approx(state[0], rel=1e-12)   # within rounding of x_ce + dx - x_in
    assert fmu.getReal([VR["x_ce"]])[0] == pytest.approx(x_ce + 5e-4, rel=1e-12)
    assert fmu.getReal([VR["f"]])[0] == pytest.approx(f, rel=1e-12)
    fmu.enterEventMode()
    fmu.setReal([VR["x_in"]], [2e-3])                       # a jump: the CE stays where it is
    changed = fmu.newDiscreteStates()[3]
    fmu.getContinuousStates(moved, 2)
    assert changed and moved[0] == pytest.approx(state[0] - 5e-4, rel=1e-12)
    ks = 1e3 + resolve({})["a_ms"] * fmu.getReal([VR["f_ce"]])[0]
    assert fmu.getReal([VR["f"]])[0] == pytest.approx(f - ks * 5e-4, rel=1e-9)


@pytest.mark.parametrize("fmi", ["2.0", "3.0"])
def test_model_exchange_does_not_depend_on_the_hosts_length_origin(unzipped, unzipped3, fmi):
    """The paper's own tendon (k_s0 6.15e6 N/m) on the isovelocity ramp, its length counted
    from 50 mm as a servo or a body model counts it: CVode at rtol 1e-6 within 1e-5 N of the
    reference with the origin at 0 (without length-dependent terms the muscle cannot tell).
    With x_ce as the state it missed by 0.43 N (the force is k_s times a 0.1 um stretch,
    which that tolerance measured against 50 mm)."""
    from muscle_fmu.fmu.length_host import simulate_length
    p = load_all()["imposed_isovelocity"]
    settings = {k: v for k, v in p.settings.items() if k != "k_s0"}
    ref = reference.simulate(settings, p.stop_time, 1e-4, length=p.length)
    shifted = (p.length[0], [x + 0.05 for x in p.length[1]])
    tr = simulate_length(unzipped if fmi == "2.0" else unzipped3, {**settings, "x_in": 0.05}, p.stop_time,
                         1e-6, shifted)
    on = np.isin(np.round(tr.time / 1e-4), np.round(ref.time / 1e-4))
    k = np.rint(tr.time[on] / 1e-4).astype(int)
    assert on.sum() == len(ref.time)
    assert np.abs(tr["f"][on] - ref["f"][k]).max() <= 1e-5     # measured 1.6e-6 N
    assert ref["f"].max() > 0.5


@pytest.mark.parametrize("name,k_s0", [("imposed_isovelocity", 2e4),
                                        pytest.param("imposed_paper_tendon", None, marks=pytest.mark.slow)])
def test_fmpys_own_model_exchange_follows_a_moving_length(unzipped, name, k_s0):
    """fmpy.simulate_fmu applies its input table between solver calls only, so x_in and v_in
    are held over each output interval. The state x_ce - x_in integrates v_in, so the force
    is still within 5e-5 N of the reference at rtol 1e-6 (measured 4.6e-6 N on the 20 mm/s
    ramp with a 2e4 N/m tendon, 3.0e-5 N on the paper's tendon; with x_ce as the state 4.5e-3 N,
    and CVode gave up on the paper's tendon). (The paper's tendon: fmpy's ME takes 18 s, -m slow.)"""
    from muscle_fmu.fmu.run import simulate_fmu
    p = load_all()[name]
    settings = {**p.settings, **({"k_s0": k_s0} if k_s0 else {})}
    ref = reference.simulate(settings, p.stop_time, 1e-4, p.v_ext, length=p.length)
    tr = simulate_fmu(unzipped, settings, p.stop_time, "ModelExchange", 1e-4, p.v_ext, relative_tolerance=1e-6,
                      length=p.length)
    k = np.rint(tr.time / 1e-4).astype(int)
    on = (np.abs(tr.time - k * 1e-4) < 1e-9) & (k < len(ref.time))
    assert on.sum() == len(ref.time)
    assert np.abs(tr["f"][on] - ref["f"][k[on]]).max() <= 5e-5
    assert ref["f"].max() > 0.5


RAT_GM = Path(os.environ.get("MUSCLE_FMU_RAT_GM_DIR", Path(__file__).resolve().parents[2] / "shared" / "data" / "rat_gm"))


def test_a_recorded_rat_cycle_in_model_exchange_follows_the_batch_library(unzipped, native):
    """A real stretch-shortening trial (GMe2 PB06_2, its length 40-48 mm from the servo's
    origin, 1011 knots) with the committed GMe2 fit: CVode at rtol 1e-6 through length_host
    within 1e-3 N of the batch library at rtol 1e-11 (measured 2.4e-4 N of a 9.7 N peak, 5.7e-4
    before the host stopped CVode at the knots; with
    x_ce as the state 4.8e-3 N: the lengths are 45 mm from the origin, the stretch 1 mm)."""
    import json
    from muscle_fmu.fit import trials
    from muscle_fmu.fmu.length_host import simulate_length
    from muscle_fmu.model.protocols import project_root
    path = RAT_GM / "GMe2" / "SSC" / "GMe2_SSC_PB06_2_OR.csv"
    if not path.exists():
        pytest.skip(f"rat_gm recordings not found at {RAT_GM} (set MUSCLE_FMU_RAT_GM_DIR)")
    fit = json.loads((project_root() / "docs" / "identification" / "rat_gm" / "GMe2_summary.json").read_text())
    trial = trials.load(path, {"time": "Time [s]", "L": "Lmtc [m]", "stim": "STIM [ ]", "f": "fGM [N]"})
    settings, steps = trials.stimulation(trial, {**fit["parameters"], **fit["base"]})
    t = np.arange(0.0, float(trial.length[0][-1]), 1e-4)
    ref = native.run(settings, t, steps, rtol=1e-11, length=trial.length)
    me = simulate_length(unzipped, dict(settings), t[-1], 1e-6, trial.length, steps)
    k = np.rint(me.time / 1e-4).astype(int)
    on = (np.abs(me.time - k * 1e-4) < 1e-9) & (k < len(t))
    assert on.sum() == len(t) and ref.max() > 9.0
    assert np.abs(me["f"][on] - ref[k[on]]).max() <= 1e-3


@pytest.mark.parametrize("rtol", [1e-6, 1e-3])
def test_the_length_host_does_not_step_past_a_knot(unzipped, capfd, rtol):
    """length_host stops CVode at each knot and evaluates its step's own slope there: the FMU never
    sees x_in move by more than v_in explains (before, CVode stepped past the knots and came back,
    and 22 of the 39 ME runs of the 13 imposed protocols warned of a length step; the ME error
    halved with the fix: at rtol 1e-6 at most 1.36e-5 N against 2.7e-5)."""
    from muscle_fmu.fmu.length_host import simulate_length
    p = load_all()["imposed_ssc_triangle"]
    ref = Trace.read_csv(reference_files.path_for("imposed_ssc_triangle"))
    tr = simulate_length(unzipped, dict(p.settings), p.stop_time, rtol, p.length, p.v_ext)
    assert "jumped" not in capfd.readouterr().out
    k = np.rint(tr.time / 1e-4).astype(int)
    on = (np.abs(tr.time - k * 1e-4) < 1e-9) & (k < len(ref.time))
    assert np.abs(tr["f"][on] - ref["f"][k[on]]).max() <= (1e-5 if rtol == 1e-6 else 3e-3)


def _table(rows):
    return np.array(rows, dtype=[("time", float), ("x_in", float), ("v_in", float)])


# docs/hosts.md's form of a quick release for fmpy's input table: a ramp of x_in with v_in its
# slope, v_in's steps as repeated times (0.5 mm in 1 ms, as imposed_quick_release)
RELEASE_TABLE = _table([(0, 0, 0), (0.15, 0, 0), (0.15, 0, 0.5), (0.151, 5e-4, 0.5), (0.151, 5e-4, 0.0),
                        (0.5, 5e-4, 0.0)])


@pytest.mark.parametrize("which,kind", [("2.0", "ModelExchange"), ("2.0", "CoSimulation"), ("3.0", "ModelExchange")])
def test_a_quick_release_through_fmpys_input_table_follows_the_reference(fmu_path, fmu3_path, which, kind):
    """Plain fmpy.simulate_fmu with the release as hosts.md writes it: within 1e-5 N of the
    reference (measured 5.8e-6 N in ME at rtol 1e-6, 2.2e-9 N in CS), and no warning."""
    import fmpy
    p = load_all()["imposed_quick_release"]
    ref = reference.simulate(p.settings, p.stop_time, 1e-4, length=p.length)
    logs = []
    res = fmpy.simulate_fmu(str(fmu_path if which == "2.0" else fmu3_path), fmi_type=kind, stop_time=p.stop_time,
                            output_interval=1e-4, relative_tolerance=1e-6, start_values=p.settings,
                            input=RELEASE_TABLE, output=["f"], logger=lambda *a: logs.append(a[-1]))
    assert np.abs(np.interp(ref.time, res["time"], res["f"]) - ref["f"]).max() <= 1e-5
    assert ref["f"].max() > 0.3 and not [m for m in logs if b"jumped" in m]


def test_a_length_step_in_continuous_time_mode_is_warned_once(fmu_path):
    """The step hosts.md warns against: two rows at 0.36 s. fmpy's output grid reaches
    0.36000000000000004, it sets the new x_in in Continuous-Time Mode, and the FMU (by its rule)
    moves x_ce with it; it says so once, naming the jump and the remedy."""
    import fmpy
    p = load_all()["imposed_quick_release"]
    step = _table([(0, 0, 0), (0.36, 0, 0), (0.36, 5e-4, 0), (0.5, 5e-4, 0)])
    logs = []
    fmpy.simulate_fmu(str(fmu_path), fmi_type="ModelExchange", stop_time=0.5, output_interval=0.02,
                      relative_tolerance=1e-6, start_values={**p.settings, "train_duration": 0.5}, input=step,
                      output=["f"], logger=lambda *a: logs.append(a[-1]))
    said = [m.decode() for m in logs if b"jumped" in m]
    assert len(said) == 1 and "5e-04 m" in said[0].replace("0.0005", "5e-04") and "ramp of x_in" in said[0]
    assert "5e-04 m beyond what v_in = 0 m/s explains" in said[0].replace("0.0005", "5e-04")
