"""build/stimulator.fmu and plan.ssp (issue 15, item 3): a plan played in a host. The
stimulator (native C, fmu_src/stimulator/ over fmu_src/small_cs/) plays plan.csv from its
resources/ as v_ext; plan.ssp wires it to the muscle. In fmpy (FMU and SSP) and libcosim the
muscle's force equals the planner's prediction within 1e-6 N; a schedule outside the
ranges is refused at initialisation with the row and the value."""
import subprocess
import zipfile

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.ssp.simulation import simulate_ssp
from fmpy.validation import validate_fmu

from fmu_util import Log
from muscle_fmu import cli, parallel
from muscle_fmu.model.params import resolve
from muscle_fmu.control import schedule
from muscle_fmu.plan import planner, targets
from muscle_fmu.control import closed_loop as loop
from muscle_fmu.control.systems import write_plan_ssp
from muscle_fmu.ssp.masters import libcosim_series, parameter_set
from muscle_fmu.ssp.write import bindings_of
from muscle_fmu.control.stimulator import STEP, build_stimulator

STOP = 0.5


@pytest.fixture(scope="module")
def planned(fmu_path, tmp_path_factory):
    """A plan for a 0.3 N step, the stimulator carrying it and plan.ssp."""
    tmp = tmp_path_factory.mktemp("plan")
    t = np.arange(1, int(round(STOP / 1e-3)) + 1) * 1e-3
    res = planner.plan(targets.sampled("step:0.3@0.1", t), t, {}, parallel.library_bytes(fmu_path),
                       planner.PlanConfig(workers=2))
    stim = build_stimulator(tmp / "stimulator.fmu", res.schedule, resolve({}), fmu_path.parent / "gen")
    return res, t, stim, write_plan_ssp(tmp / "plan.ssp", fmu_path, stim, STOP)


def _on(times, values, t, shift=0):
    """values at the times t (rows indexed by step number, `shift` steps later)."""
    by = {int(round(x / STEP)): v for x, v in zip(times, values)}
    return np.array([by[int(round(x / STEP)) - shift] for x in t])


def test_the_stimulator_is_a_valid_fmu_that_exports_only_fmi2(planned):
    stim = planned[2]
    assert validate_fmu(str(stim)) == []
    names = zipfile.ZipFile(stim).namelist()
    assert {"resources/plan.csv", "sources/fmi2.c", "sources/schedule.c", "binaries/linux64/stimulator.so"} <= set(names)
    with zipfile.ZipFile(stim) as z:
        z.extract("binaries/linux64/stimulator.so", planned[2].parent)
    syms = subprocess.run(["nm", "-D", "--defined-only", str(planned[2].parent / "binaries/linux64/stimulator.so")],
                          capture_output=True, text=True).stdout.split()
    exported = [s for s in syms if s[0].isalpha() and len(s) > 2 and not s.startswith("_")]
    assert exported and all(s.startswith("fmi2") for s in exported), exported


def test_alone_it_outputs_the_schedule(planned):
    """fmpy Co-Simulation at 0.2 ms: v_ext after each step is the pulse under way (the
    schedule's own onsets and widths), 0 elsewhere."""
    res, _, stim, _ = planned
    r = fmpy.simulate_fmu(str(stim), stop_time=STOP, output_interval=STEP)
    s = res.schedule
    t = np.arange(1, int(round(STOP / STEP))) * STEP
    want = np.zeros(len(t))
    for on, w, a in zip(s.onsets, s.widths, s.amplitudes):
        want[(t >= on - 1e-9) & (t < on + w - 1e-9)] = a
    assert np.array_equal(_on(r["time"], r["v_ext"], t), want)       # fmpy records after the step to t


def test_plan_ssp_in_fmpy_and_libcosim_gives_the_planned_force(planned):
    """The muscle's force in the system equals the planner's prediction within 1e-6 N
    (measured 1.05e-8 N in both): fmpy.ssp's rows hold the values after each step under the
    step's start time, libcosim's under its end."""
    res, t, _, ssp = planned
    predicted = res.force + res.rest
    r = simulate_ssp(str(ssp), stop_time=STOP, step_size=STEP, parameter_set=parameter_set(bindings_of(ssp)))
    assert np.abs(_on(r["time"], r["muscle.f"], t, shift=1) - predicted).max() <= 1e-6
    times, (f,), finished = libcosim_series(ssp, ("stimulator", "muscle"), [("muscle", "f")], STOP, STEP)
    assert finished and np.abs(_on(times, f, t) - predicted).max() <= 1e-6


@pytest.mark.parametrize("rows, v_max, message", [
    ("0,4e-4,5\n0.02,4e-4,2000\n", None, "row 2: amplitude 2000 V; expected |amplitude| <= 1000 V (v_max)"),
    ("0,4e-4,5\n0.02,4e-4,6\n", 5.0, "row 2: amplitude 6 V; expected |amplitude| <= 5 V (v_max)"),
    ("0,4e-4,5\n0.0001,4e-4,5\n", None, "row 2: onset 0.0001 s before the previous pulse ends (0.0004 s)"),
    ("0,0,5\n", None, "row 1: width 0 s; expected a finite width > 0"),
    ("0,4e-4,abc\n", None, "row 1: expected numbers in onset_s, width_s, amplitude_V"),
])
def test_a_schedule_outside_the_ranges_is_refused_at_initialisation(planned, tmp_path, rows, v_max, message):
    """The error names the row and the value; after fmi2Reset the instance takes a good one."""
    bad, good = tmp_path / "bad.csv", tmp_path / "good.csv"
    bad.write_text("onset_s,width_s,amplitude_V\n" + rows)
    good.write_text("onset_s,width_s,amplitude_V\n0,4e-4,5\n")
    stim = planned[2]                           # any schedule in resources/: this one names a file
    log = Log()
    slave = loop._Slave(stim, "stimulator", str(tmp_path), log.callbacks)
    values = {"schedule": str(bad), **({"v_max": v_max} if v_max else {})}
    with pytest.raises(FMICallException):
        slave.start(values)
    assert f"stimulator: schedule {bad} {message}" in log.text()
    slave.fmu.reset()
    slave.start({"schedule": str(good)})
    assert slave.fmu.getInteger([3]) == [1] and slave.get("v_ext") == [5.0]
    slave.close()


def test_a_missing_column_or_file_is_named(tmp_path):
    stim = build_stimulator(tmp_path / "stimulator.fmu")
    (tmp_path / "cols.csv").write_text("onset_s,amplitude_V\n0,5\n")
    for name, message in ((str(tmp_path / "cols.csv"), "no column width_s in the header"),
                          (str(tmp_path / "none.csv"), "cannot open")):
        log = Log()
        slave = loop._Slave(stim, "stimulator", str(tmp_path), log.callbacks)
        with pytest.raises(FMICallException):
            slave.start({"schedule": name})
        assert message in log.text()
        slave.close(terminate=False)


def test_plan_writes_the_system(fmu_path, tmp_path):
    out = tmp_path / "plan.ssp"
    assert cli.main(["plan", "step:0.3@0.1", "--stop-time", "0.3", "--fmu", str(fmu_path), "--ssp", str(out),
                     "--out", str(tmp_path / "plan.csv")]) == 0
    with zipfile.ZipFile(out) as z:
        inner = tmp_path / "stim.fmu"
        inner.write_bytes(z.read("resources/stimulator.fmu"))
    with zipfile.ZipFile(inner) as z:
        carried = z.read("resources/plan.csv").decode()
    assert carried == (tmp_path / "plan.csv").read_text()
    assert len(schedule.read_csv(tmp_path / "plan.csv").onsets) == len(carried.splitlines()) - 1
