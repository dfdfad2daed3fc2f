"""The batch library (fmu_src/batch.c through muscle_fmu.fmu.native) and the tolerance that
follows the request: against the FMU's CS run, against the reference, and bad input."""
import math

import numpy as np
import pytest

from fmu_util import VR, get, open_fmu, start
from muscle_fmu.fmu.run import simulate_fmu
from muscle_fmu.model import reference_files
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.protocols import load_all
from muscle_fmu.model.traces import Trace

PROTOCOLS = load_all()


@pytest.mark.parametrize("name", list(PROTOCOLS))
def test_batch_equals_the_fmu_cs_run(native, unzipped, name):
    """Dense output at 6000 sample times against fmi2DoStep at every one of them, both with
    the integrator at rtol 1e-11 (the FMU takes a tenth of the tolerance it is given)."""
    p = PROTOCOLS[name]
    t = np.arange(1, 6001) * 1e-4
    batch = native.run(p.settings, t, p.v_ext, outputs=("f", "x", "Ca"), rtol=1e-11, length=p.length)
    cs = simulate_fmu(unzipped, p.settings, 0.6, "CoSimulation", 1e-4, p.v_ext, relative_tolerance=1e-10,
                      length=p.length)
    assert np.abs(batch[:, 0] - cs["f"][1:]).max() <= 1e-9
    assert np.abs(batch[:, 1] - cs["x"][1:]).max() <= 1e-11
    assert np.abs(batch[:, 2] - cs["Ca"][1:]).max() <= 1e-12 * max(1.0, cs["Ca"].max())


def test_error_falls_with_the_tolerance(native):
    """Against the converged reference, every protocol: max |df| at rtol 1e-5 ... 1e-11 falls
    (each step at least 3x on the protocols with a force): <= 2e-6 N at 1e-7 (soft_series
    1.0e-6 N), 2e-8 N at 1e-9 and 5e-9 N at 1e-11."""
    for name, p in PROTOCOLS.items():
        ref = Trace.read_csv(reference_files.path_for(name))
        errors = []
        for rtol in (1e-5, 1e-7, 1e-9, 1e-11):
            f = native.run(p.settings, ref.time, p.v_ext, rtol=rtol, length=p.length)
            errors.append(float(np.abs(f - ref["f"]).max()))
        if name == "subthreshold":
            assert max(errors) < 1e-13
            continue
        assert all(a > 3 * b for a, b in zip(errors[:2], errors[1:3])), (name, errors)
        assert errors[1] <= 2e-6 and errors[2] <= 2e-8 and errors[3] <= 5e-9, (name, errors)


def test_cs_tolerance_follows_fmi2_setup_experiment(unzipped):
    """A loose requested tolerance gives a larger error than a tight one, both within it."""
    ref = Trace.read_csv(reference_files.path_for("tetanus"))
    err = {}
    for tol in (1e-3, 1e-8):
        tr = simulate_fmu(unzipped, PROTOCOLS["tetanus"].settings, 0.6, "CoSimulation", 1e-2,
                          relative_tolerance=tol)
        k = np.rint(tr.time / 1e-4).astype(int)
        err[tol] = float(np.abs(tr["f"] - ref["f"][k]).max())
    assert err[1e-3] <= 1e-3 * 0.704 and err[1e-8] <= 1e-8
    assert err[1e-3] > 100 * err[1e-8]


@pytest.mark.parametrize("tol", [0.0, -1e-6, math.nan, 0.5])
def test_bad_tolerance_is_refused(unzipped, tol):
    from fmpy.fmi1 import FMICallException
    fmu = open_fmu(unzipped)
    with pytest.raises(FMICallException):
        fmu.setupExperiment(tolerance=tol, startTime=0.0)
    assert "tolerance" in fmu.log.text() and "expected a relative tolerance in (0, 0.01]" in fmu.log.text()
    fmu.setupExperiment(startTime=0.0)               # the instance is still usable
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.doStep(0.0, 0.1)
    assert get(fmu, "f")[0] > 0.5


def test_batch_bad_input_names_the_problem(native):
    with pytest.raises(ModelError, match="strictly increasing"):
        native.run({}, [0.1, 0.1])
    with pytest.raises(ModelError, match="k_l"):
        native.run({"k_l": -1.0}, [0.1])
    with pytest.raises(ModelError, match="rtol"):
        native.run({}, [0.1], rtol=0.5)
    with pytest.raises(ModelError, match="v_ext step times"):
        native.run({}, [0.1], v_ext_steps=[(0.05, 1.0), (0.05, 0.0)])
    assert native.run({}, [0.1])[0] > 0.5               # and the handle still works


def test_stepping_equals_the_fmu_stepped_alike(native, unzipped):
    """The step interface (fmu/native.Stepper: one C call per host step, the co-simulation
    contract) against fmi2DoStep at the same points with the same ramped length: within 1e-9 N.
    An input outside its range is refused with its name and range, and the stepper then
    needs a new begin."""
    from muscle_fmu.fmu.native import Stepper
    settings = {"mechanics": 1.0, "k_s0": 1e3, "f_pe": 0.01, "l_pe": 1e-3, "fl_w": 4e-3}
    stepper = Stepper(native, ("x_in", "v_in"), ("f",))
    f0 = stepper.begin(settings)[0]
    fmu = open_fmu(unzipped, "CS")
    start(fmu, settings)
    vr = VR
    assert abs(get(fmu, "f")[0] - f0) <= 1e-12
    h, worst = 1e-4, 0.0
    for k in range(3000):
        t = k * h
        x, v = 1e-3 * math.sin(2 * math.pi * 5 * t), 1e-3 * 2 * math.pi * 5 * math.cos(2 * math.pi * 5 * t)
        f = stepper.advance(h, x, v)[0]
        fmu.setReal([vr["x_in"], vr["v_in"]], [x, v])
        fmu.doStep(t, h)
        worst = max(worst, abs(fmu.getReal([vr["f"]])[0] - f))
    fmu.terminate()
    fmu.freeInstance()
    assert worst <= 1e-9 and abs(stepper.time - 0.3) < 1e-9
    with pytest.raises(ModelError, match=r"x_in = 5 m; expected x_in in \[-1, 1\] m"):
        stepper.advance(h, 5.0, 0.0)
    with pytest.raises(ModelError, match="muscle_batch_begin first"):
        stepper.advance(h, 0.0, 0.0)
    stepper.begin(settings)
    assert stepper.advance(h, 0.0, 0.0)[0] == pytest.approx(f0, abs=1e-9)
