"""A faulty partner in the closed loop: the controller sends 5 V for 0.1 s, then NaN, +inf
or 1e300 V. The muscle refuses the amplitude with fmi2Error and a message naming it and
its range; every master stops cleanly (an exception, no crash) and keeps, where it keeps
anything, the steps completed before the fault; the CLI writes them and exits 3."""
import sys
from pathlib import Path

import numpy as np
import pytest

from muscle_fmu.control import closed_loop as loop
from muscle_fmu.control.systems import build_python_fmu, write_ssp
from muscle_fmu.model.variables import BY_NAME

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fmu_util import Log  # noqa: E402

FAULTY = Path(__file__).with_name("data") / "faulty_controller.py"
FAULTS = {0: "nan", 1: "inf", 2: "1e+300"}
H, FAULT_TIME, STOP = 1e-3, 0.1, 0.3
GOOD_STEPS = 101        # the steps ending at 0.001 .. 0.101 s: the bad value is set at the 102nd


@pytest.fixture(scope="module")
def faulty(tmp_path_factory, fmu_path):
    d = tmp_path_factory.mktemp("faulty")
    fmu = build_python_fmu(FAULTY, d / "faulty_controller.fmu")
    return fmu, write_ssp(d / "faulty.ssp", fmu_path, fmu)


def _expected_message(fault: int) -> str:
    amp = BY_NAME["amplitude"]
    if fault == 2:
        return f"amplitude = 1e+300 V is outside its range {amp.range_text()}"
    return f"amplitude = {FAULTS[fault]} is not finite; expected a number in {amp.range_text()} V"


def _check_partial(trace):
    assert len(trace.time) == GOOD_STEPS
    assert np.allclose(trace.time, (np.arange(GOOD_STEPS) + 1) * H)
    assert np.isfinite(trace.force).all() and trace.force.max() > 1e-3     # the muscle contracted at 5 V
    assert (trace.amplitude[:-1] == 5.0).all()


@pytest.mark.parametrize("fault", sorted(FAULTS))
def test_plain_master_stops_with_the_muscles_refusal(fault, faulty, fmu_path):
    log = Log()         # fmpy's logger proxy sends every FMU's messages to the newest Log
    with pytest.raises(loop.LoopStopped) as stop:
        loop.run_plain(fmu_path, faulty[0], STOP, H, controller_values={"fault": fault, "fault_time": FAULT_TIME})
    assert "fmi2SetReal" in str(stop.value) and "status 3" in str(stop.value)   # 3: fmi2Error
    assert _expected_message(fault) in log.text()
    _check_partial(stop.value.trace)


@pytest.mark.parametrize("fault", sorted(FAULTS))
def test_fmpy_ssp_stops_cleanly(fault, faulty):
    log = Log()
    with pytest.raises(loop.LoopStopped) as stop:
        loop.run_fmpy(faulty[1], STOP, H, controller_values={"fault": fault, "fault_time": FAULT_TIME})
    assert stop.value.trace is None           # fmpy.ssp returns nothing from a failed run
    assert "status 3" in str(stop.value)
    assert _expected_message(fault) in log.text()


@pytest.mark.parametrize("fault", sorted(FAULTS))
def test_libcosim_stops_and_keeps_the_completed_steps(fault, faulty, capfd):
    pytest.importorskip("libcosimpy")
    with pytest.raises(loop.LoopStopped) as stop:
        loop.run_libcosim(faulty[1], STOP, H, controller_values={"fault": fault, "fault_time": FAULT_TIME})
    _check_partial(stop.value.trace)          # its observer keeps every completed step
    captured = capfd.readouterr()
    assert _expected_message(fault) in captured.out + captured.err    # libcosim logs the muscle's refusal


def test_the_cli_writes_the_steps_before_the_stop(faulty, tmp_path, monkeypatch, capsys):
    """closed-loop with a partner that fails: exit 3, the reason, and a readable CSV."""
    from muscle_fmu import cli
    monkeypatch.setattr(loop, "run", lambda *a, **k: loop.run_plain(
        a[1], faulty[0], STOP, H, controller_values={"fault": 0, "fault_time": FAULT_TIME}))
    out = tmp_path / "loop.csv"
    assert cli.main(["closed-loop", "--master", "plain", "--out", str(out)]) == 3
    assert "master plain stopped after 101 completed steps" in capsys.readouterr().err
    rows = np.genfromtxt(out, delimiter=",", names=True)
    assert len(rows) == GOOD_STEPS and np.isfinite(rows["f"]).all()
