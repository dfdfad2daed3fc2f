"""The muscle under PI force control: build/controller.fmu (pythonfmu) and
build/closed_loop.ssp, run by a plain Jacobi master, fmpy.ssp and libcosim."""
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from muscle_fmu.control import closed_loop as loop
from muscle_fmu.control.systems import build_system
from muscle_fmu.ssp.write import bindings_of

LEVEL = 0.35


@pytest.fixture(scope="module")
def system(fmu_path):
    controller, ssp = build_system(fmu_path.parent, fmu_path)
    return fmu_path, controller, ssp


@pytest.fixture(scope="module")
def step_run(system):
    return loop.run_plain(system[0], system[1])


def period_trace(tr, t_from, period=0.02):
    """Force and target averaged over each whole pulse period after t_from."""
    k = np.floor((tr.time - 1e-12 - t_from) / period).astype(int)
    keep = k >= 0
    n = np.bincount(k[keep])
    return (np.bincount(k[keep], tr.force[keep]) / n)[:-1], (np.bincount(k[keep], tr.target[keep]) / n)[:-1]


def test_default_step_is_tracked_without_a_limit_cycle(step_run):
    """Step to 0.35 N at 0.1 s, pulses at 50 Hz, 1e-3 s steps: over [1.0, 1.5] s the mean
    error is within 1 % and every pulse period's mean force within 3 % of the target."""
    m = loop.metrics(step_run, LEVEL, 0.1)
    assert abs(m["mean_error"]) <= 0.01 * LEVEL                   # measured 1e-6 N
    assert m["period_mean_deviation"] <= 0.03                     # measured 0.01 %
    assert 0.03 < m["ripple"] < 0.10                              # the muscle's own ripple: +-5.3 %
    assert m["rise_time"] < 0.1 and m["overshoot"] < 0.15          # 56 ms, 6.7 % (with the ripple)
    before = step_run.time <= 0.1
    assert (step_run.amplitude[before] == 0.0).all()              # no pulses before the controller speaks
    assert step_run.amplitude[~before].min() >= 3.3 and step_run.amplitude.max() <= 4.5


def test_three_masters_give_the_same_force(system, step_run):
    for master in ("fmpy", "libcosim"):
        tr = loop.run(master, *system)
        assert np.abs(tr.time - step_run.time).max() < 1e-12
        assert np.abs(tr.force - step_run.force).max() <= 1e-9, master   # measured 1.9e-11, 7.4e-13 N
        assert np.abs(tr.amplitude - step_run.amplitude).max() <= 1e-8, master


def test_ramp_and_sine_are_tracked(system):
    ramp = loop.run_plain(system[0], system[1], controller_values=loop.parse_target("ramp:0.35:0.5@0.1"))
    after = ramp.time >= 0.7
    assert abs(np.mean(ramp.force[after] - ramp.target[after])) <= 0.002           # measured 0.6 mN
    f, r = period_trace(ramp, 0.3)
    assert np.abs(f - r).max() <= 0.08                # lag behind the 0.7 N/s ramp: measured 58 mN
    sine = loop.run_plain(system[0], system[1], controller_values=loop.parse_target("sine:0.3:0.1:1@0.1"))
    f, r = period_trace(sine, 0.5)
    assert np.abs(f - r).max() <= 0.04 and np.sqrt(np.mean((f - r) ** 2)) <= 0.025  # 29 mN, rms 20 mN


def test_a_target_out_of_reach_saturates_without_windup(system):
    """1 N (above f_max) until 0.6 s, then 0.3 N: the amplitude sits at its upper limit,
    and within 0.5 s of the drop every period's mean force is within 3 % of 0.3 N."""
    spec = loop.parse_target("table:0=0,0.1=1.0,0.6=1.0,0.6001=0.3,1.5=0.3")
    tr = loop.run_plain(system[0], system[1], controller_values=spec)
    assert tr.amplitude.max() == 4.5 and tr.force.max() < 0.704
    f, _ = period_trace(tr, 0.6)
    assert np.all(np.abs(f[25:] - 0.3) <= 0.03 * 0.3)   # from 1.1 s on (measured: from 1.02 s)
    assert "target out of reach" in loop.report(tr, spec, "plain")


CHILD = """
import json, sys, tempfile
sys.path.insert(0, {tests!r})
from fmpy.fmi1 import FMICallException
from fmu_util import Log
from muscle_fmu.control.closed_loop import _Slave
log = Log()
slave = _Slave({fmu!r}, "controller", tempfile.mkdtemp(), log.callbacks)
try:
    slave.start(json.loads(sys.argv[1]))
    slave.fmu.doStep(0.0, 1e-3)
    status = "ok"
except FMICallException:
    status = "refused"
print(json.dumps({{"status": status, "log": log.text()}}))
"""


def start_in_a_child(fmu, values) -> dict:
    """pythonfmu's binary does not survive freeing an instance whose initialisation failed
    (a segmentation fault in the next fmi2Instantiate), so each case runs in its own process."""
    import json
    import subprocess
    import sys
    from pathlib import Path
    code = CHILD.format(tests=str(Path(__file__).parent), fmu=str(fmu))
    done = subprocess.run([sys.executable, "-c", code, json.dumps(values)], capture_output=True, text=True,
                          timeout=120)
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("values, message", [
    ({"kp": -1.0}, "kp = -1.0; expected a finite gain >= 0"),
    ({"ki": -2.0}, "ki = -2.0; expected a finite gain >= 0"),
    ({"u_min": 5.0}, "u_max = 4.5 V must exceed u_min = 5.0 V"),
    ({"profile": 3, "table": "0.2=1"}, "table: '0.2=1' is not TIME:FORCE"),
])
def test_bad_controller_parameters_fail_at_initialisation(system, values, message):
    got = start_in_a_child(system[1], values)
    assert got["status"] == "refused" and message in got["log"]


def test_a_target_above_reach_is_warned_of(system):
    got = start_in_a_child(system[1], {"target_level": 0.9})
    assert got["status"] == "ok" and "out of reach" in got["log"]


def test_controller_and_ssp_as_described(system):
    _, controller, ssp = system
    assert validate_fmu(str(controller)) == []
    md = read_model_description(str(controller))
    by = {v.name: v for v in md.modelVariables}
    assert by["f_measured"].causality == "input" and by["f_measured"].unit == "N"
    assert by["amplitude"].causality == "output" and by["amplitude"].unit == "V"
    assert all(by[n].description for n in ("kp", "ki", "u_min", "u_max", "f_measured", "amplitude"))
    names = zipfile.ZipFile(ssp).namelist()
    assert {"SystemStructure.ssd", "resources/muscle.fmu", "resources/controller.fmu"} <= set(names)
    ssd = zipfile.ZipFile(ssp).read("SystemStructure.ssd").decode()
    assert 'startElement="controller" startConnector="amplitude" endElement="muscle" endConnector="amplitude"' in ssd
    assert 'startElement="muscle" startConnector="f" endElement="controller" endConnector="f_measured"' in ssd
    assert '<oms:FixedStepMaster description="oms-ma" stepSize="0.001"' in ssd
    assert '<ssd:DefaultExperiment startTime="0.0" stopTime="1.5"/>' in ssd
    assert bindings_of(ssp) == {"muscle.frequency": 50.0, "muscle.train_duration": 1000.0, "muscle.amplitude": 0.0}


def test_closed_loop_command(fmu_path, tmp_path, capsys):
    from muscle_fmu import cli
    out, png = tmp_path / "loop.csv", tmp_path / "loop.png"
    assert cli.main(["closed-loop", "--master", "plain", "--out", str(out), "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert "rise time" in text and "pulse-period means" in text and "raw ripple" in text
    rows = out.read_text().splitlines()
    assert rows[0] == "time,f,target,amplitude,Ca" and len(rows) == 1501 and png.stat().st_size > 10_000
    assert cli.main(["closed-loop", "--target", "wobble:1"]) == 2
    assert "--target wobble:1: expected step:LEVEL[@T0]" in capsys.readouterr().err


NATIVE_TARGETS = ["step:0.35@0.1", "ramp:0.35:0.5@0.1", "sine:0.3:0.1:1@0.1",
                  "table:0=0,0.1=1.0,0.6=1.0,0.6001=0.3,1.5=0.3"]


@pytest.mark.parametrize("spec", NATIVE_TARGETS)
def test_native_controller_equals_the_python_one(system, spec):
    """The C twin (fmu_src/controller/) against the pythonfmu controller: the same force
    within 1e-9 N (measured: bit-identical) for every profile."""
    native = system[1].with_name("controller_native.fmu")
    values = loop.parse_target(spec)
    a = loop.run_plain(system[0], system[1], controller_values=values)
    b = loop.run_plain(system[0], native, controller_values=values)
    assert np.abs(a.force - b.force).max() <= 1e-9 and np.abs(a.amplitude - b.amplitude).max() <= 1e-9


def test_native_controller_and_system_for_c_hosts(system, step_run, tmp_path):
    from fmu_util import Log
    native = system[1].with_name("controller_native.fmu")
    assert validate_fmu(str(native)) == []
    a, b = read_model_description(str(system[1])), read_model_description(str(native))
    assert [(v.name, v.valueReference, v.type, v.unit, v.description) for v in a.modelVariables] == \
           [(v.name, v.valueReference, v.type, v.unit, v.description) for v in b.modelVariables]
    ssp = system[2].with_name("closed_loop_native.ssp")
    for master in ("fmpy", "libcosim"):
        tr = loop.run(master, system[0], native, ssp)
        assert np.abs(tr.force - step_run.force).max() <= 1e-9, master
    log = Log()
    slave = loop._Slave(native, "native", str(tmp_path), log.callbacks)
    with pytest.raises(FMICallException):
        slave.start({"u_min": 5.0})
    slave.close(terminate=False)
    assert "u_max = 4.5 V must exceed u_min = 5 V" in log.text()


def test_a_fit_parameterises_the_muscle_inside_the_system(system, tmp_path):
    """An SSV from `identify` (here written by its writer, with a weaker muscle) goes into
    the SSP's bindings: the three masters apply it alike, and the loop differs from the
    default muscle's."""
    from muscle_fmu.fit import param_files
    from muscle_fmu.model.params import resolve
    from muscle_fmu.model.variables import PARAMETERS
    from muscle_fmu.control.systems import write_ssp
    ssv = tmp_path / "fit.ssv"
    fitted = resolve({"f_max": 0.5, "c_0": 3.0})
    ssv.write_text(param_files.ssv_text({v.name: fitted[v.name] for v in PARAMETERS}))   # as identify writes
    fit = param_files.read(ssv)
    ssp = write_ssp(tmp_path / "fit.ssp", system[0], system[1], fit)
    assert bindings_of(ssp)["muscle.f_max"] == 0.5
    plain = loop.run_plain(system[0], system[1], muscle_values=fit)
    for master in ("fmpy", "libcosim"):
        tr = loop.run(master, system[0], system[1], ssp)
        assert np.abs(tr.force - plain.force).max() <= 1e-9, master
    default = loop.run_plain(system[0], system[1])
    assert np.abs(plain.amplitude - default.amplitude).max() > 0.05     # a weaker muscle needs more


@pytest.mark.parametrize("name", ["tetanus", "external_dc", "stiff_load", "preload_stretched",
                                  "fatigue_high_frequency"])
def test_python_muscle_fmu_matches_the_reference(system, name):
    """build/muscle_py.fmu (pythonfmu, the reference model step by step) at 1e-3 s steps, the
    store too where the protocol has it (all 12 protocols at 1e-4, 1e-3 and 1e-2 s:
    `muscle-fmu validate --fmu build/muscle_py.fmu`)."""
    from muscle_fmu.fmu import validate
    rows = validate.validate(system[0].with_name("muscle_py.fmu"), [name], steps=(1e-3,))
    assert [r.mode for r in rows] == ["CS"] and rows[0].ok and rows[0].df < 1e-8     # measured 4e-12 N


def test_the_controller_holds_a_fading_muscle_until_it_runs_out_of_amplitude(system):
    """The fatigue extension on: a mild store (k_sr 0.05 L/mol, tau_sr 1 s) is compensated by
    a rising amplitude, the force held within 2 % of the 0.35 N target; a strong one (0.3 L/mol,
    0.5 s) drives the amplitude to u_max = 4.5 V and the force falls short (measured: mean
    amplitude 3.643 -> 3.683 V with the force 0.3447-0.3485 N; then 4.49 V and 0.293 N)."""
    windows = [(0.5, 1.0), (2.0, 3.0)]

    def means(values):
        tr = loop.run_plain(system[0], system[1], stop=3.0, muscle_values=values)
        sel = [(tr.time > a) & (tr.time <= b) for a, b in windows]
        return [(tr.force[k].mean(), tr.amplitude[k].mean(), tr.amplitude[k].max()) for k in sel]

    (f1, u1, _), (f2, u2, _) = means({"k_sr": 0.05, "tau_sr": 1.0})
    assert u2 > u1 + 0.02                                   # the controller makes up for the fade
    assert abs(f1 - 0.35) < 0.007 and abs(f2 - 0.35) < 0.007
    _, (f3, u3, u3_max) = means({"k_sr": 0.3, "tau_sr": 0.5})
    assert u3_max == pytest.approx(4.5, abs=1e-12) and u3 > 4.4
    assert f3 < 0.35 * 0.9
