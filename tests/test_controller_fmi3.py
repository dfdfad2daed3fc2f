"""build/controller_fmi3.fmu: the PI force controller as an FMI 3.0 Co-Simulation FMU
(pythonfmu3), the same law as build/controller.fmu (FMI 2.0). There is no FMI 3.0 closed
loop here: fmpy's SSP master and libcosim import FMI 2.0 only (docs/hosts.md)."""
import math

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from fmu_util import Log3
from muscle_fmu.control.pi_law import DEFAULTS

H, N = 1e-3, 500


def force(t):      # a muscle-like rise towards 0.4 N
    return 0.4 * (1.0 - math.exp(-max(t - 0.12, 0.0) / 0.05))


def drive(fmu, vr, is3, settings=None):
    """f_measured from force(t) at each communication point; the amplitude after each step."""
    setter, getter = (fmu.setFloat64, fmu.getFloat64) if is3 else (fmu.setReal, fmu.getReal)
    if is3:
        fmu.enterInitializationMode()
    else:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
    for name, value in (settings or {}).items():
        setter([vr[name]], [value])
    fmu.exitInitializationMode()
    out = []
    for k in range(N):
        setter([vr["f_measured"]], [force(k * H)])
        fmu.doStep(k * H, H)
        out.append(getter([vr["amplitude"], vr["target"]]))
    return np.array(out)


def open_controller(path, is3, log=None):
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    cls = FMU3Slave if is3 else FMU2Slave
    import fmpy
    fmu = cls(guid=md.guid, unzipDirectory=fmpy.extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="c")
    if is3:
        fmu.instantiate(logMessage=(log or Log3()).message)
    else:
        fmu.instantiate()
    return fmu, vr, md


@pytest.fixture(scope="module")
def controllers(fmu_path):
    from muscle_fmu.control.systems import build_system
    controller, _ = build_system(fmu_path.parent, fmu_path)
    return controller, fmu_path.parent / "controller_fmi3.fmu"


def test_the_fmi3_controller_is_valid_and_has_the_2_0_variables(controllers):
    two, three = controllers
    assert validate_fmu(str(three)) == []
    md2, md3 = read_model_description(str(two)), read_model_description(str(three))
    assert md3.fmiVersion == "3.0" and md3.coSimulation is not None
    names2 = {v.name: (v.causality, v.unit, v.description) for v in md2.modelVariables}
    names3 = {v.name: (v.causality, v.unit, v.description) for v in md3.modelVariables if v.name != "time"}
    assert names3 == names2 and set(DEFAULTS) <= set(names3)


def test_the_fmi3_controller_gives_the_2_0_amplitudes(controllers):
    two, three = controllers
    f2, vr2, _ = open_controller(two, False)
    f3, vr3, _ = open_controller(three, True)
    a2, a3 = drive(f2, vr2, False, {"target_level": 0.3}), drive(f3, vr3, True, {"target_level": 0.3})
    assert np.array_equal(a2, a3)
    assert a3[:100, 0].max() == 0.0                 # no pulses before the step at target_time = 0.1 s
    # the first PI step by hand: error 0.3 N, u = u_bias + kp e + ki e h
    assert a3[100, 0] == pytest.approx(3.38 + 0.5 * 0.3 + 8.0 * 0.3 * H, abs=1e-12)
    assert a3[-1, 0] == DEFAULTS["u_min"][0]        # the force (0.4 N) overshoots: held at u_min
    assert a3[-1, 1] == 0.3


def test_a_bad_setting_is_refused_at_initialisation(controllers):
    log = Log3()
    f3, vr3, _ = open_controller(controllers[1], True, log)
    f3.enterInitializationMode()
    f3.setFloat64([vr3["kp"]], [-1.0])
    with pytest.raises(FMICallException):
        f3.exitInitializationMode()
    assert "controller: kp = -1.0; expected a finite gain >= 0" in log.text()
