"""The FMI 3.0 API in every state: a call the standard or this FMU does not allow is refused
with fmi3Error and a message that names the call and what was expected, and the instance
stays usable (it then computes exactly what an undisturbed instance does). FMU state,
serialization (shared with the FMI 2.0 FMU of the same build) and fmi3Reset."""
from ctypes import byref, c_bool, c_double, c_size_t

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave, fmi3ValueReference

from fmu_util import Log3, open_fmu, open_fmu3, start, start3
from muscle_fmu.model.variables import VALUE_REFERENCE as VR, VARIABLES

PULSE = {"amplitude": 6.6, "frequency": 35.0}
H, N_STEPS, MID = 1e-3, 100, 50      # communication points k H


def run_cs(fmu, first=0, last=N_STEPS):
    """f after each step from first H to last H, on the one grid k H."""
    out = []
    for k in range(first, last):
        fmu.doStep(k * H, (k + 1) * H - k * H)
        out.append(fmu.getFloat64([VR["f"]])[0])
    return np.array(out)


@pytest.fixture(scope="module")
def undisturbed(unzipped3):
    """f at every step of an instance that nobody disturbed."""
    fmu = open_fmu3(unzipped3, "CS")
    start3(fmu, PULSE)
    out = run_cs(fmu)
    assert out.max() > 0.1
    return out


def refused(fmu, call, message):
    fmu.log.clear()
    with pytest.raises(FMICallException):
        call()
    assert message in fmu.log.text(), fmu.log.text()


N = len(VARIABLES)
BEFORE_START = [     # (call on an Instantiated CS instance, message)
    (lambda f: f.doStep(0.0, H), "fmi3DoStep: not allowed in state Instantiated"),
    (lambda f: f.getFloat64([VR["f"]]), "fmi3GetFloat64: not allowed in state Instantiated"),
    (lambda f: f.enterConfigurationMode(), "fmi3EnterConfigurationMode: this FMU has no structural parameters"),
    (lambda f: f.updateDiscreteStates(), "fmi3UpdateDiscreteStates: not allowed in state Instantiated"),
    (lambda f: f.setFloat64([VR["f"]], [1.0]), f"fmi3SetFloat64: f (value reference {VR['f']}) is calculated by the model"),
    (lambda f: f.setFloat64([VR["time"]], [1.0]), f"time (value reference {VR['time']}) is the independent variable"),
    (lambda f: f.fmi3SetFloat64(f.component, (fmi3ValueReference * 1)(VR["k_l"]), 1, (c_double * 2)(1, 2), 2),
     "fmi3SetFloat64: nValues = 2; expected 1"),
    (lambda f: f.setFloat64([999], [1.0]), f"fmi3SetFloat64: unknown value reference 999; expected 0..{N - 1}"),
    (lambda f: f.enterStepMode(), "fmi3EnterStepMode: not allowed in state Instantiated"),
]


@pytest.mark.parametrize("k", range(len(BEFORE_START)))
def test_refused_before_initialisation_and_still_usable(unzipped3, undisturbed, k):
    call, message = BEFORE_START[k]
    fmu = open_fmu3(unzipped3, "CS")
    refused(fmu, lambda: call(fmu), message)
    start3(fmu, PULSE)
    assert np.array_equal(run_cs(fmu), undisturbed)


IN_STEP_MODE = [     # (call on a CS instance in Step Mode at t = 0.05 s, message)
    (lambda f: f.setFloat64([VR["R_in"]], [700.0]),
     "fmi3SetFloat64: R_in (value reference 0) is a fixed parameter; it can only be set before "
     "fmi3ExitInitializationMode"),
    (lambda f: f.setFloat64([VR["k_l"]], [-1.0]), "fmi3SetFloat64: k_l = -1 N/m is outside its range (0, inf]"),
    (lambda f: f.enterEventMode(), "fmi3EnterEventMode: this instance was made with eventModeUsed = false"),
    (lambda f: f.fmi3SetTime(f.component, 0.05), "fmi3SetTime: only for Model Exchange; this instance is "
                                                  "Co-Simulation"),
    (lambda f: f.getInt32([0]), "fmi3GetInt32: unknown value reference 0: this FMU has no Int32 variables"),
    (lambda f: f.setBoolean([0], [True]), "fmi3SetBoolean: unknown value reference 0: this FMU has no Boolean"),
    (lambda f: f.getString([0]), "fmi3GetString: unknown value reference 0: this FMU has no String variables"),
    (lambda f: f.doStep(0.04, H), "fmi3DoStep: currentCommunicationPoint = 0.040000000000000001; expected the "
                                   "FMU time 0.050000000000000003"),
    (lambda f: f.doStep(0.05, -1.0), "fmi3DoStep: communicationStepSize = -1; expected > 0"),
    (lambda f: f.getFloat64([VR["f"]], nValues=2), "fmi3GetFloat64: nValues = 2; expected 1"),
    (lambda f: f.getFloat64([999]), f"fmi3GetFloat64: unknown value reference 999; expected 0..{N - 1}"),
    (lambda f: f.fmi3GetNumberOfVariableDependencies(f.component, VR["f"], byref(c_size_t())),
     "the dependencies are in modelDescription.xml"),
    (lambda f: f.getAdjointDerivative([VR["f"]], [VR["x_ce_rel"]], [1.0]), "providesAdjointDerivatives = false"),
    (lambda f: f.getOutputDerivatives([VR["f"]], [1]), "maxOutputDerivativeOrder = 0"),
    (lambda f: f.exitConfigurationMode(), "fmi3ExitConfigurationMode: not in Configuration Mode"),
    (lambda f: f.enterInitializationMode(), "fmi3EnterInitializationMode: not allowed in state Step Mode"),
    (lambda f: f.setDebugLogging(True, ["logNothing"]), "unknown logging category 'logNothing'"),
    (lambda f: f.fmi3GetShiftDecimal(f.component, (fmi3ValueReference * 1)(0), 1, (c_double * 1)()), "has no clocks"),
]


@pytest.mark.parametrize("k", range(len(IN_STEP_MODE)))
def test_refused_in_step_mode_and_still_usable(unzipped3, undisturbed, k):
    call, message = IN_STEP_MODE[k]
    fmu = open_fmu3(unzipped3, "CS")
    start3(fmu, PULSE)
    first = run_cs(fmu, 0, MID)
    refused(fmu, lambda: call(fmu), message)
    rest = run_cs(fmu, MID)
    assert np.array_equal(np.concatenate([first, rest]), undisturbed)


IN_CONTINUOUS_TIME = [   # (call on an ME instance in Continuous-Time Mode, message)
    (lambda f: f.setFloat64([VR["k_l"]], [50.0]), f"fmi3SetFloat64: k_l (value reference {VR['k_l']}) is a tunable parameter; "
                                                  "it can only be set in Event Mode or between steps"),
    (lambda f: f.setContinuousStates((c_double * 1)(0.0), 1), "fmi3SetContinuousStates: nx = 1; expected 2"),
    (lambda f: f.setContinuousStates((c_double * 2)(float("inf"), 0.0), 2), "x_ce_rel = inf; expected a finite value"),
    (lambda f: f.getEventIndicators((c_double * 3)(), 3),
     "fmi3GetEventIndicators: the number of event indicators = 3; expected 1"),
    (lambda f: f.fmi3EnterStepMode(f.component), "fmi3EnterStepMode: only for Co-Simulation; this instance is "
                                                 "Model Exchange"),
    (lambda f: f.fmi3DoStep(f.component, 0.0, H, True, *[byref(c_bool()) for _ in range(3)], byref(c_double())),
     "fmi3DoStep: not allowed in state Continuous-Time Mode"),
    (lambda f: f.updateDiscreteStates(), "fmi3UpdateDiscreteStates: not allowed in state Continuous-Time Mode"),
    (lambda f: f.setTime(float("nan")), "fmi3SetTime: time = nan; expected a finite time"),
]


@pytest.mark.parametrize("k", range(len(IN_CONTINUOUS_TIME)))
def test_refused_in_continuous_time_mode_and_still_usable(unzipped3, undisturbed, k):
    call, message = IN_CONTINUOUS_TIME[k]
    fmu = open_fmu3(unzipped3, "ME")
    start3(fmu, PULSE)
    fmu.updateDiscreteStates()
    fmu.enterContinuousTimeMode()
    x0 = fmu.getFloat64([VR["x_ce"], VR["der(x_ce)"]])
    refused(fmu, lambda: call(fmu), message)
    assert fmu.getFloat64([VR["x_ce"], VR["der(x_ce)"]]) == x0
    fmu.enterEventMode()
    fmu.updateDiscreteStates()                      # the instance goes on as the standard says
    fmu.terminate()


def test_instantiation_refusals_name_the_reason(unzipped3):
    log = Log3()
    with pytest.raises(Exception, match="Failed to instantiate"):
        open_fmu3(unzipped3, "CS", log=log, token="{00000000-0000-0000-0000-000000000000}")
    assert "fmi3InstantiateCoSimulation: the GUID (instantiation token) does not match" in log.text()
    from fmpy import read_model_description
    md = read_model_description(unzipped3)
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=unzipped3, modelIdentifier="muscle", instanceName="m")
    log.clear()
    with pytest.raises(Exception, match="Failed to instantiate"):
        fmu.instantiate(logMessage=log.message, requiredIntermediateVariables=[VR["f"]])
    assert "requiredIntermediateVariables: this FMU has no intermediate-update variables" in log.text()
    from fmpy.fmi3 import FMU3ScheduledExecution
    se = FMU3ScheduledExecution(guid=md.guid, unzipDirectory=unzipped3, modelIdentifier="muscle", instanceName="s")
    log.clear()
    with pytest.raises(Exception, match="Failed to instantiate"):
        se.instantiate(logMessage=log.message)
    assert "fmi3InstantiateScheduledExecution: this FMU provides Model Exchange and Co-Simulation only" in log.text()


def test_terminated_refuses_steps_and_reset_reruns(unzipped3, undisturbed):
    fmu = open_fmu3(unzipped3, "CS")
    start3(fmu, PULSE)
    run_cs(fmu, 0, 20)
    fmu.terminate()
    refused(fmu, lambda: fmu.doStep(0.02, H), "fmi3DoStep: not allowed in state Terminated")
    assert np.isfinite(fmu.getFloat64([VR["f"]])[0])      # outputs stay readable after termination
    fmu.reset()
    start3(fmu, PULSE)
    assert np.array_equal(run_cs(fmu), undisturbed)


def test_error_state_then_reset_reruns(unzipped3, undisturbed):
    fmu = open_fmu3(unzipped3, "CS")
    start3(fmu, {**PULSE, "frequency": 1e4, "pulse_width": 1e-5, "k_sr": 1e6})   # drains the store too fast
    with pytest.raises(FMICallException):
        run_cs(fmu, 0, MID)
    assert "fatigue extension: k_sr" in fmu.log.text()
    refused(fmu, lambda: fmu.doStep(0.0, H), "fmi3DoStep: not allowed in state Error")
    fmu.reset()
    start3(fmu, PULSE)
    assert np.array_equal(run_cs(fmu), undisturbed)


def test_rollback_and_serialized_state_continue_bit_identically(unzipped3, undisturbed):
    fmu = open_fmu3(unzipped3, "CS")
    start3(fmu, PULSE)
    first = run_cs(fmu, 0, MID)
    state = fmu.getFMUState()
    blob = fmu.serializeFMUState(state)
    rest = run_cs(fmu, MID)
    fmu.setFMUState(state)
    assert np.array_equal(run_cs(fmu, MID), rest)
    fresh = open_fmu3(unzipped3, "CS", name="fresh")
    start3(fresh)                                      # other settings: the state brings its own
    fresh.setFMUState(fresh.deserializeFMUState(blob))
    assert np.array_equal(np.concatenate([first, run_cs(fresh, MID)]), undisturbed)
    fmu.freeFMUState(state)
    bad = bytearray(blob)
    bad[len(bad) // 2] ^= 0xFF
    refused(fresh, lambda: fresh.deserializeFMUState(bytes(bad)),
            "fmi3DeserializeFMUState: checksum mismatch (corrupted state)")
    refused(fresh, lambda: fresh.deserializeFMUState(blob[:10]), "is too short for a state header")


def test_a_state_serialized_by_the_fmi2_fmu_continues_in_the_fmi3_fmu(unzipped, unzipped3, undisturbed):
    """One build, one state format: a host can move a run between the two FMUs."""
    two = open_fmu(unzipped, "CS")
    start(two, PULSE)
    for k in range(MID):
        two.doStep(k * H, (k + 1) * H - k * H)
    blob = two.serializeFMUstate(two.getFMUstate())
    three = open_fmu3(unzipped3, "CS")
    start3(three)
    three.setFMUState(three.deserializeFMUState(blob))
    assert np.array_equal(run_cs(three, MID), undisturbed[MID:])
