"""<ModelStructure> is complete: perturbing each known changes only declared unknowns."""
from ctypes import c_double

import numpy as np

from fmu_util import open_fmu, start
from muscle_fmu.fmu import structure
from muscle_fmu.model.variables import PARAMETERS, STATE_NAMES, VALUE_REFERENCE as VR

INPUTS = ["amplitude", "frequency", "v_ext", "f_load"]
UNKNOWNS = structure.OUTPUTS + structure.DERIVATIVES


def unknowns(fmu):
    return np.array(fmu.getReal([VR[n] for n in UNKNOWNS]))


def changed(before, after):
    return {n for n, a, b in zip(UNKNOWNS, before, after) if a != b}


def test_continuous_dependencies_are_declared(unzipped):
    """Mid-tetanus in Continuous-Time Mode, the force depression on: each state and each input
    moved by 1e-3 relative."""
    fmu = open_fmu(unzipped, kind="ME")
    start(fmu, {"k_fd": 100.0})
    fmu.enterContinuousTimeMode()
    fmu.setTime(0.0225)                                  # calcium released, charge on
    x0 = (c_double * 2)(2e-3, 0.1)                      # shortened, depressed
    fmu.setContinuousStates(x0, 2)
    base = unknowns(fmu)
    for k, name in enumerate(STATE_NAMES):
        x = (c_double * 2)(*x0)
        x[k] *= 1.001
        fmu.setContinuousStates(x, 2)
        got = changed(base, unknowns(fmu))
        declared = {u for u in UNKNOWNS if name in structure.CONTINUOUS[u]}
        assert got <= declared, (name, got - declared)
        assert got, name                                   # and it does act on something
    fmu.setContinuousStates(x0, 2)
    for name in ("v_ext", "f_load"):                       # amplitude, frequency act at onsets only
        fmu.setReal([VR[name]], [0.01])
        got = changed(base, unknowns(fmu))
        declared = {u for u in UNKNOWNS if name in structure.CONTINUOUS[u]}
        assert got and got <= declared, (name, got - declared)
        fmu.setReal([VR[name]], [0.0])


def test_continuous_dependencies_at_an_imposed_length_are_declared(unzipped):
    """The imposed length with the force-length on (and a_mc2 > 0, so that v_in acts through
    eq. 13): the state, x_in and v_in moved; f_ce now moves with x_ce = x_ce_rel + x_in."""
    fmu = open_fmu(unzipped, kind="ME")
    start(fmu, {"mechanics": 1.0, "k_s0": 1e3, "fl_w": 3e-3, "a_cl": 100.0, "f_pe": 0.2, "a_mc2": 2.0,
                "x_in": 1e-3, "v_in": 0.01})
    fmu.enterContinuousTimeMode()
    fmu.setTime(0.0225)
    x0 = (c_double * 2)(2e-4, 0.0)                      # x_ce_rel = x_ce - x_in: x_ce 1.2 mm
    fmu.setContinuousStates(x0, 2)
    base = unknowns(fmu)
    fmu.setContinuousStates((c_double * 2)(2e-4 * 1.001, 0.0), 2)
    got = changed(base, unknowns(fmu))
    assert "f_ce" in got and got <= {u for u in UNKNOWNS if "x_ce_rel" in structure.CONTINUOUS[u]}, got
    fmu.setContinuousStates(x0, 2)
    for name, value in (("x_in", 1.001e-3), ("v_in", 0.02)):
        fmu.setReal([VR[name]], [value])
        got = changed(base, unknowns(fmu))
        declared = {u for u in UNKNOWNS if name in structure.CONTINUOUS[u]}
        assert got and got <= declared, (name, got - declared)
        fmu.setReal([VR[name]], [{"x_in": 1e-3, "v_in": 0.01}[name]])


def test_initial_dependencies_are_declared(unzipped):
    """In Initialization Mode: each parameter and input moved; initial unknowns that change
    must list it."""
    initial = structure.initial_unknowns()
    fmu = open_fmu(unzipped, kind="ME")
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()

    def values():
        return np.array(fmu.getReal([VR[n] for n in initial]))

    # both mechanics: the load spring (the defaults), then the imposed length with the force-length
    # and the activation on (tau_act2, its second lag, is refused without it: moved on the second pass)
    imposed = {"mechanics": 1.0, "k_s0": 1e3, "fl_w": 3e-3, "a_cl": 100.0, "f_pe": 0.2, "x_in": 1e-3,
               "tau_act": 0.01}
    for setting in ({}, imposed):
        for name, value in setting.items():
            fmu.setReal([VR[name]], [value])
        base = values()
        for name in [v.name for v in PARAMETERS if setting or v.name != "tau_act2"] + INPUTS:
            start_value = fmu.getReal([VR[name]])[0]
            new = start_value * 1.01 if start_value else 0.01
            if name == "t_0":
                new = 0.0                                      # t_0 = 0: the delayed side starts at once
            if name == "mechanics":
                new = 1.0 - start_value                        # the other mechanics
            if name == "g_fc":
                new = 0.99                                     # its range ends at 1, its default
            fmu.setReal([VR[name]], [new])
            got = {n for n, a, b in zip(initial, base, values()) if a != b}
            declared = {n for n in initial if name in structure.initial(n)}
            assert got <= declared, (setting.get("mechanics", 0.0), name, got - declared)
            fmu.setReal([VR[name]], [start_value])
