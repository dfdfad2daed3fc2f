"""Directional derivatives (FMI 2.0 and 3.0): the exact Jacobian of der(x_ce_rel), der(fd) and of
the outputs with respect to the states x_ce_rel, fd and the inputs, against central finite differences
of the FMU's own right-hand side at instants that exercise every branch of eqs. (10)-(16):
rising, plateau and relaxing force, the parallel spring when stretched, the
velocity-dependent viscosity, both fatigue extensions, the force depression and the calcium buffer."""
from ctypes import c_double

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from fmu_util import open_fmu, open_fmu3, start, start3
from muscle_fmu.model.protocols import load_all
from muscle_fmu.model.variables import STATE_NAMES, VALUE_REFERENCE as VR

UNKNOWNS = ["der(x_ce_rel)", "f", "x", "v", "i", "Ca", "Ca_act", "buf", "f_ce", "stretch", "der(x_ce)", "x_ce", "der(fd)"]
KNOWNS = ["x_ce_rel", "f_load", "x_in", "v_in", "v_ext", "amplitude", "fd"]
STEP = {"x_ce_rel": 1e-7, "f_load": 1e-5, "x_in": 1e-7, "v_in": 1e-4, "v_ext": 1e-3, "amplitude": 1e-3,
        "fd": 1e-6}   # central
SEED = [1.0, 2.0, -3.0, 0.5, -0.25, 4.0, -1.5]
STATES = ("x_ce_rel", "fd")
# the force-length on the load spring: f_ce moves with x_ce, and so do k_s and the speed terms
LENGTH_ON = {"fl_w": 4e-3, "x_opt": 5e-3, "a_cl": 200.0, "f_pe": 0.05, "l_pe": 2e-3, "a_ms": 500.0}
# at an imposed length: v_in through eq. 13, k_p's switch on x_in (stretched by 0.1 mm: off the
# switch's 1e-11 m width, which a difference cannot resolve)
VISCOUS = {"a_mc2": 2.0, "k_p0": 200.0}
CASES = [("tetanus", 0.05, {}), ("tetanus", 0.25, {}), ("tetanus", 0.45, {}), ("preload_stretched", 0.01, {}),
         ("velocity_viscosity", 0.1, {}), ("fatigue_both", 0.3, {}), ("capacity_tetanus", 1.5, {}),
         ("tetanus", 0.1, LENGTH_ON), ("tetanus", 0.45, LENGTH_ON),
         ("imposed_isometric_long", 0.1, {}), ("imposed_ssc_triangle", 0.25, {**VISCOUS, "x_in": -1e-4}),
         ("imposed_isometric_short", 0.05, {**VISCOUS, "x_in": -1e-4, "v_in": 0.01}),
         ("activation_tetanus", 0.1, {}), ("activation_tetanus", 0.1, LENGTH_ON),
         ("imposed_ssc_activation", 0.25, {**VISCOUS, "x_in": -1e-4}),
         # the viscosity's floor a_mc3 f_ce: on the load spring (implicit eq. 13) at the rise and the
         # plateau, with the force-length (f_ce moves with x_ce, so does the floor), and imposed
         ("viscosity_floor", 0.1, {}), ("viscosity_floor", 0.1, LENGTH_ON),
         ("imposed_ssc_floor", 0.25, {**VISCOUS, "x_in": -1e-4}),
         ("imposed_ssc_floor", 0.25, {**VISCOUS, **LENGTH_ON, "mechanics": 1.0, "a_ms": 0.0, "x_in": -1e-4}),
         # the force depression: on the load spring (implicit eq. 13; k_s reads the force before the
         # depression) at the rise, with the force-length and the floor, and imposed while shortening
         ("depression_tetanus", 0.1, {}), ("depression_tetanus", 0.1, {**LENGTH_ON, "a_mc3": 2.0}),
         # (shortening at v_in = 10 mm/s, off eq. 13's |v_in| kink)
         ("imposed_ssc_depression", 0.25, {**VISCOUS, "x_in": -1e-4, "v_in": 0.01}),
         ("imposed_ssc_depression", 0.25, {**VISCOUS, **LENGTH_ON, "a_mc3": 2.0, "mechanics": 1.0, "a_ms": 0.0,
                                           "x_in": -1e-4, "v_in": 0.01}),
         # the calcium buffer: its binding enters dCa/dt, which k_s's rate term reads (a_ms > 0),
         # on the load spring during the rise and imposed with the activation stage
         ("buffer_tetanus", 0.1, {}), ("buffer_tetanus", 0.1, LENGTH_ON),
         ("imposed_ssc_buffer", 0.25, {**VISCOUS, "x_in": -1e-4}),
         # the activation's second lag: dCa_act/dt reads Ca_lag, which k_s's rate term reads (a_ms > 0)
         ("second_lag_tetanus", 0.1, {}), ("imposed_ssc_second_lag", 0.25, {**VISCOUS, "x_in": -1e-4}),
         # the slow buffer: its binding enters dCa/dt too (with the fast one, and alone at the imposed length)
         ("slow_buffer_tetanus", 0.1, {}), ("imposed_ssc_slow_buffer", 0.25, {**VISCOUS, "x_in": -1e-4}),
         ("potentiation_staircase", 0.35, {}), ("potentiation_above", 0.35, {}), ("imposed_ssc_potentiation", 0.25, {**VISCOUS, "x_in": -1e-4})]


def me_at(unzipped3, name, t, extra=None):
    """An FMI 3.0 ME instance in Continuous-Time Mode at time t of protocol `name` (its state
    taken from a CS run of the same build: the FMU state is the same model for both)."""
    p = load_all()[name]
    settings = {**p.settings, **(extra or {})}
    cs = open_fmu3(unzipped3, "CS", name="cs")
    start3(cs, settings)
    h = t / 100
    for k in range(100):
        cs.doStep(k * h, (k + 1) * h - k * h)
    state = cs.deserializeFMUState(cs.serializeFMUState(cs.getFMUState()))
    me = open_fmu3(unzipped3, "ME", name="me")
    start3(me, settings)
    me.updateDiscreteStates()
    me.enterContinuousTimeMode()
    me.setFMUState(me.deserializeFMUState(cs.serializeFMUState(state)))
    me.setTime(t)
    return me


def finite_differences(me):
    """d unknowns / d knowns by central differences, each from the saved FMU state."""
    saved = me.getFMUState()
    out = np.zeros((len(UNKNOWNS), len(KNOWNS)))
    for j, known in enumerate(KNOWNS):
        vals = []
        for sign in (1, -1):
            me.setFMUState(saved)
            if known in STATES:               # a state; x_in then moves x_ce with it
                x = me.getFloat64([VR[n] for n in STATES])
                x[STATES.index(known)] += sign * STEP[known]
                me.setContinuousStates((c_double * 2)(*x), 2)
            else:
                base = me.getFloat64([VR[known]])[0]
                me.setFloat64([VR[known]], [base + sign * STEP[known]])
            vals.append(np.array(me.getFloat64([VR[u] for u in UNKNOWNS])))
        out[:, j] = (vals[0] - vals[1]) / (2 * STEP[known])
    me.setFMUState(saved)
    return out


def jacobian(me):
    return np.array([me.getDirectionalDerivative([VR[u] for u in UNKNOWNS], [VR[k]], [1.0]) for k in KNOWNS]).T


@pytest.mark.parametrize("name,t,extra", CASES)
def test_directional_derivatives_match_finite_differences(unzipped3, name, t, extra):
    me = me_at(unzipped3, name, t, extra)
    exact, fd = jacobian(me), finite_differences(me)
    scale = np.abs(exact).max(axis=1, keepdims=True) + 1e-300
    assert (np.abs(exact - fd) / scale).max() <= 1e-6, (exact, fd)
    assert abs(exact[0, 0]) > 0                             # der(x_ce_rel) does depend on the state here
    combined = me.getDirectionalDerivative([VR[u] for u in UNKNOWNS], [VR[k] for k in KNOWNS], SEED)
    assert np.allclose(combined, exact @ SEED, rtol=1e-14, atol=1e-300)


def test_fmi2_gives_the_same_directional_derivatives(unzipped, unzipped3):
    p = load_all()["preload_stretched"]
    two = open_fmu(unzipped, "ME")
    start(two, p.settings)
    two.newDiscreteStates()
    two.enterContinuousTimeMode()
    three = open_fmu3(unzipped3, "ME")
    start3(three, p.settings)
    three.updateDiscreteStates()
    three.enterContinuousTimeMode()
    for fmu in (two, three):
        fmu.setTime(0.0)
    u, k = [VR[n] for n in UNKNOWNS], [VR[n] for n in KNOWNS]
    a = [two.getDirectionalDerivative(u, [kk], [1.0]) for kk in k]
    b = [three.getDirectionalDerivative(u, [kk], [1.0]) for kk in k]
    assert a == b and np.abs(np.array(a)).max() > 0


def test_directional_derivative_refuses_what_it_cannot_give(unzipped3):
    me = open_fmu3(unzipped3, "ME")
    me.enterInitializationMode()
    with pytest.raises(FMICallException):
        me.getDirectionalDerivative([VR["f"]], [VR["x_ce_rel"]], [1.0])
    assert "in Initialization Mode" in me.log.text()
    me.exitInitializationMode()
    for unknowns, knowns, seed, what in (([VR["f"]], [VR["k_l"]], [1.0], f"known {VR['k_l']} is not a state"),
                                        ([VR["k_l"]], [VR["x_ce_rel"]], [1.0], f"unknown {VR['k_l']} is not an output"),
                                        ([VR["f"]], [VR["x_ce_rel"]], [float("nan")], "seed[0] = nan"),
                                        ([999], [VR["x_ce_rel"]], [1.0], "unknown 999")):
        me.log.clear()
        with pytest.raises(FMICallException):
            me.getDirectionalDerivative(unknowns, knowns, seed)
        assert what in me.log.text()
    assert me.getDirectionalDerivative([VR["v"]], [VR["v_ext"]], [2.0]) == [2.0]   # still usable


def test_cvode_uses_the_analytic_jacobian(unzipped):
    """fmpy's CVode (BDF, dense) with the FMU's Jacobian instead of its difference quotient:
    the same steps and force, and no right-hand side spent on Jacobians
    (benchmarks/bench_jacobian.py has the figures per protocol and tolerance)."""
    from cvode_host import simulate_me
    p = load_all()["preload_stretched"]
    dq, c_dq = simulate_me(unzipped, dict(p.settings), p.stop_time, 1e-6)
    jac, c_jac = simulate_me(unzipped, dict(p.settings), p.stop_time, 1e-6, jacobian=True)
    # a difference quotient costs one right-hand side per state (x_ce_rel, fd) and Jacobian
    assert c_dq["lin_rhs"] == len(STATE_NAMES) * c_dq["jac"] and c_dq["jac"] > 10
    assert c_jac["lin_rhs"] == 0 and c_jac["jac"] > 10
    assert abs(c_jac["steps"] - c_dq["steps"]) <= 0.02 * c_dq["steps"]
    # measured 7.4e-7 N with two states (the Newton iterations part where fd's column enters)
    assert np.abs(jac["f"] - dq["f"]).max() <= 2e-6


SET_CASES = [(v, mode) for v in ("2.0", "3.0") for mode in ("CS", "ME event", "ME continuous")]


def _imposed_instance(unzipped, unzipped3, version, mode):
    """An instance at an imposed length (paper's defaults but k_s0 = 2e3 N/m, x_in = -1e-4 m),
    stimulated: CS at its communication point 0.1 s; ME in Event Mode after initialization,
    or in Continuous-Time Mode with the state stretched off rest."""
    settings = {**load_all()["imposed_isometric_long"].settings, "k_s0": 2e3, "x_in": -1e-4}
    kind = "CS" if mode == "CS" else "ME"
    if version == "2.0":
        fmu = open_fmu(unzipped, kind, name="set")
        start(fmu, settings)
    else:
        fmu = open_fmu3(unzipped3, kind, name="set")
        start3(fmu, settings)
    get = fmu.getReal if version == "2.0" else fmu.getFloat64
    setr = fmu.setReal if version == "2.0" else fmu.setFloat64
    if mode == "CS":
        for k in range(100):
            fmu.doStep(k * 1e-3, 1e-3)
    elif mode == "ME continuous":
        (fmu.newDiscreteStates if version == "2.0" else fmu.updateDiscreteStates)()
        fmu.enterContinuousTimeMode()
        fmu.setTime(0.02)
        x, fd = get([VR["x_ce_rel"], VR["fd"]])
        fmu.setContinuousStates((c_double * 2)(x + 2e-5, fd), 2)
    return fmu, get, setr


@pytest.mark.parametrize("version,mode", SET_CASES)
def test_the_derivative_by_x_in_is_what_a_set_of_x_in_does(unzipped, unzipped3, version, mode):
    """At a communication point and in Event Mode a set of x_in holds x_ce, so f moves by -k_s
    (a master solving a coupling loop needs exactly that); in Continuous-Time Mode it holds the
    state x_ce_rel. The directional derivative equals the central difference of the set."""
    fmu, get, setr = _imposed_instance(unzipped, unzipped3, version, mode)
    unknowns = ["f", "x", "x_ce"] + ([] if mode == "CS" else ["der(x_ce_rel)"])
    saved, h = fmu.getFMUState(), 1e-8
    x_in = get([VR["x_in"]])[0]
    vals = []
    for sign in (1, -1):
        fmu.setFMUState(saved)
        setr([VR["x_in"]], [x_in + sign * h])
        vals.append(np.array(get([VR[u] for u in unknowns])))
    fmu.setFMUState(saved)
    fd = (vals[0] - vals[1]) / (2 * h)
    exact = np.array(fmu.getDirectionalDerivative([VR[u] for u in unknowns], [VR["x_in"]], [1.0]))
    assert np.allclose(exact, fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max()), (exact, fd)
    holds_state = mode == "ME continuous"
    assert exact[2] == (1.0 if holds_state else 0.0)                   # x_ce moves with x_in, or holds
    if not holds_state:
        k_s = get([VR["k_s0"]])[0]
        assert exact[0] == pytest.approx(-k_s, rel=0.05)    # k_s grows with f_ce (a_ms): within 5 %
