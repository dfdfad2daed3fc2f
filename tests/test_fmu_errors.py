"""Bad input at the FMI level: fmi2Error with a message naming it, then fmi2Reset works."""
import math
from ctypes import c_double

import pytest
from fmpy.fmi1 import FMICallException

from fmu_util import Log, get, open_fmu, run_cs, start
from muscle_fmu.model.variables import VALUE_REFERENCE as VR, VARIABLES


def assert_reset_works(fmu):
    fmu.reset()
    start(fmu)
    peak = max(r[0] for r in run_cs(fmu, 0.4, 1e-3))
    assert peak == pytest.approx(0.703, abs=1e-3)


@pytest.mark.parametrize("name,value,message", [
    ("f_max", math.nan, "f_max = nan is not finite"),
    ("amplitude", math.inf, "amplitude = inf is not finite"),
    ("R_in", -1.0, "R_in = -1 Ohm is outside its range (0, inf]"),
    ("alpha", 1.0, "alpha = 1 1 is outside its range (0, 1)"),
    ("t_0", -0.01, "t_0 = -0.01 s is outside its range [0, 10]"),
    ("k_sr", -0.1, "k_sr = -0.1 L/mol is outside its range [0, 1e+06]"),
    ("tau_sr", 0.0, "tau_sr = 0 s is outside its range [0.0001, 10000]"),
    ("pulse_width", 0.05, "pulse_width = 0.05 s must be shorter than the pulse period"),
])
def test_bad_parameter_fails_exit_initialization(unzipped, name, value, message):
    fmu = open_fmu(unzipped)
    set_at_initialization_and_fail(fmu, name, value)
    assert message in fmu.log.text()
    assert_reset_works(fmu)


def set_at_initialization_and_fail(fmu, name, value):
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([VR[name]], [value])
    with pytest.raises(FMICallException):
        fmu.exitInitializationMode()


def test_wrong_guid_is_refused(unzipped):
    log = Log()
    with pytest.raises(Exception, match="Failed to instantiate"):
        open_fmu(unzipped, log=log, guid="{00000000-0000-0000-0000-000000000000}")
    assert "fmi2Instantiate: the GUID (instantiation token) does not match" in log.text()


def test_unknown_value_reference(unzipped):
    fmu = open_fmu(unzipped)
    start(fmu)
    with pytest.raises(FMICallException):
        fmu.getReal([999])
    assert f"unknown value reference 999; expected 0..{len(VARIABLES) - 1}" in fmu.log.text()
    with pytest.raises(FMICallException):
        fmu.setReal([VR["f"]], [1.0])
    assert f"f (value reference {VR['f']}) is calculated by the model" in fmu.log.text()
    with pytest.raises(FMICallException):
        fmu.getInteger([0])
    assert "no Integer variables" in fmu.log.text()
    assert_reset_works(fmu)


def test_fixed_parameter_after_initialisation(unzipped):
    fmu = open_fmu(unzipped)
    start(fmu)
    with pytest.raises(FMICallException):
        fmu.setReal([VR["k_l"], VR["f_max"]], [500.0, 1.0])
    assert "f_max (value reference 9) is a fixed parameter" in fmu.log.text()
    assert get(fmu, "k_l", "f_max") == [100.0, 0.704]     # all or nothing
    run_cs(fmu, 0.01, 1e-3)                               # still usable
    assert_reset_works(fmu)


def test_bad_input_after_initialisation_is_refused_and_harmless(unzipped):
    fmu = open_fmu(unzipped)
    start(fmu)
    with pytest.raises(FMICallException):
        fmu.setReal([VR["amplitude"]], [math.nan])
    assert "amplitude = nan is not finite" in fmu.log.text()
    with pytest.raises(FMICallException):
        fmu.setReal([VR["frequency"]], [5000.0])
    assert "pulse_width = 0.0004 s must be shorter" in fmu.log.text()
    peak = max(r[0] for r in run_cs(fmu, 0.4, 1e-3))
    assert peak == pytest.approx(0.703, abs=1e-3)


# physically absurd but finite inputs: refused with the input's declared range in the message
ABSURD = [("v_ext", 1e300, "v_ext = 1e+300 V is outside its range [-1000, 1000]"),
          ("f_load", -1e30, "f_load = -1e+30 N is outside its range [-10000, 10000]"),
          ("amplitude", -2e3, "amplitude = -2000 V is outside its range [-1000, 1000]"),
          ("frequency", 2e4, "frequency = 20000 Hz is outside its range [-inf, 10000]")]


@pytest.mark.parametrize("name,value,message", ABSURD)
@pytest.mark.parametrize("when", ["initialization", "running"])
def test_absurd_inputs_are_refused_with_their_range(unzipped, name, value, message, when):
    fmu = open_fmu(unzipped)
    if when == "running":
        start(fmu)
        with pytest.raises(FMICallException):
            fmu.setReal([VR[name]], [value])
    else:
        set_at_initialization_and_fail(fmu, name, value)
    assert message in fmu.log.text()
    assert_reset_works(fmu)


@pytest.mark.parametrize("name,value,message", ABSURD)
def test_absurd_inputs_are_refused_by_the_python_model(name, value, message):
    from muscle_fmu.model.params import ModelError, resolve
    with pytest.raises(ModelError, match=message.replace("+", r"\+").replace("[", r"\[")):
        resolve({name: value})


def test_calls_out_of_sequence(unzipped):
    fmu = open_fmu(unzipped)
    with pytest.raises(FMICallException):
        fmu.doStep(0.0, 1e-3)
    assert "fmi2DoStep: not allowed in state Instantiated" in fmu.log.text()
    start(fmu)
    with pytest.raises(FMICallException):
        fmu.exitInitializationMode()
    assert "fmi2ExitInitializationMode: not allowed in state Step Complete" in fmu.log.text()
    with pytest.raises(FMICallException):
        fmu.enterInitializationMode()
    assert "fmi2EnterInitializationMode: not allowed in state Step Complete" in fmu.log.text()
    assert_reset_works(fmu)


@pytest.mark.parametrize("t,h,message", [
    (0.0, 0.0, "communicationStepSize = 0; expected > 0"),
    (0.0, -1e-3, "communicationStepSize = -0.001; expected > 0"),
    (0.0, math.nan, "communicationStepSize = nan; expected > 0"),
    (0.5, 1e-3, "currentCommunicationPoint = 0.5; expected the FMU time 0"),
])
def test_bad_communication_step(unzipped, t, h, message):
    fmu = open_fmu(unzipped)
    start(fmu)
    with pytest.raises(FMICallException):
        fmu.doStep(t, h)
    assert message in fmu.log.text()
    assert_reset_works(fmu)


def test_me_rejects_non_finite_states(unzipped):
    fmu = open_fmu(unzipped, kind="ME")
    start(fmu)
    fmu.enterContinuousTimeMode()
    with pytest.raises(FMICallException):
        fmu.setContinuousStates((c_double * 2)(math.nan, 0.0), 2)
    assert "x_ce_rel = nan; expected a finite value" in fmu.log.text()
    with pytest.raises(FMICallException):
        fmu.setContinuousStates((c_double * 2)(0.0, math.inf), 2)
    assert "fd = inf; expected a finite value" in fmu.log.text()
    with pytest.raises(FMICallException):
        fmu.setContinuousStates((c_double * 4)(0.0, 0.0, 0.0, 0.0), 4)   # the old state set
    assert "nx = 4; expected 2" in fmu.log.text()
    fmu.reset()


def test_unknown_logging_category(unzipped):
    fmu = open_fmu(unzipped)
    with pytest.raises(FMICallException):
        fmu.setDebugLogging(True, ["logNonsense"])
    assert "unknown logging category 'logNonsense'" in fmu.log.text()
    fmu.setDebugLogging(True, ["logEvents"])


def test_no_nan_output_from_a_bad_parameter_in_initialization_mode(unzipped):
    fmu = open_fmu(unzipped)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([VR["C"]], [math.nan])
    with pytest.raises(FMICallException):
        fmu.getReal([VR["i"]])
    assert "C = nan is not finite" in fmu.log.text()
    fmu.setReal([VR["C"]], [1.23e-7])          # still in Initialization Mode: mend and go on
    fmu.exitInitializationMode()
    run_cs(fmu, 0.01, 1e-3)


def test_no_nan_output_from_an_overflowing_state(unzipped):
    fmu = open_fmu(unzipped, kind="ME")
    start(fmu)
    fmu.enterContinuousTimeMode()
    fmu.setContinuousStates((c_double * 2)(1e308, 0.0), 2)   # k_l x_ce overflows
    with pytest.raises(FMICallException):
        fmu.getReal([VR["x"]])
    assert "fmi2GetReal at t = 0 s: viscosity c = a_mc1*f_ce*exp(..) + a_mc3*f_ce + c_0 not positive" in fmu.log.text()
    fmu.reset()
    start(fmu, {"a_mc2": 0.0})                 # without the implicit viscosity: f overflows to inf
    fmu.enterContinuousTimeMode()
    fmu.setContinuousStates((c_double * 2)(1e308, 0.0), 2)
    with pytest.raises(FMICallException):
        fmu.getReal([VR["x"]])
    assert "f = inf at t = 0 s: the state" in fmu.log.text()
