"""Stopping cleanly (stopping.py, parallel.Pool.close): identify, predict, sweep, plan and the
machines, started as a user starts them and stopped by SIGTERM, SIGINT or SIGHUP while they
work, exit with 128 + the signal's number and a line that says so, leave no process of their
tree behind after 5 s, and leave every output whole: as it was, or (identify) the best point
so far beside it as FIT.partial.json. A worker whose parent is killed ends itself."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from muscle_fmu.fit import param_files
from muscle_fmu.model import reference

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="reads the process tree from /proc")

OLD = "the output of an earlier run\n"
SIGNALS = [signal.SIGTERM, signal.SIGINT, signal.SIGHUP]


def session_members(sid: int) -> list[int]:
    """Every live process of session `sid` (the command and all it started), from /proc."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":      # field 6 of stat: the session; Z: reaped soon
            out.append(int(entry.name))
    return out


def start(args: list[str], cwd: Path) -> subprocess.Popen:
    """The command in a session of its own (so its whole tree can be found), stderr captured."""
    return subprocess.Popen([sys.executable, "-m", "muscle_fmu.cli", *args], cwd=cwd, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_work(proc: subprocess.Popen, workers: int, limit: float = 30.0) -> None:
    """Until the command has its worker processes (or, without workers, has run for 3 s)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < limit:
        assert proc.poll() is None, proc.communicate()
        if workers == 0 and time.monotonic() - t0 > 3.0:
            return
        if workers and len(session_members(proc.pid)) >= 1 + workers:
            time.sleep(1.0)          # the workers are at their tasks
            return
        time.sleep(0.05)
    raise AssertionError(f"no workers after {limit} s: {proc.args}")


def stop_and_check(proc: subprocess.Popen, sig: int) -> str:
    proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise AssertionError(f"{proc.args[3]} did not exit within 10 s of {sig.name}")
    assert proc.returncode == 128 + sig, (proc.returncode, err[-2000:])
    assert f"stopped by {signal.Signals(sig).name}" in err, err[-2000:]
    deadline = time.monotonic() + 5.0
    while session_members(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert session_members(proc.pid) == [], f"processes of {proc.args[3]} survived {sig.name} by 5 s"
    return err


def no_temporaries(folder: Path) -> None:
    left = [p.name for p in folder.iterdir() if p.name.startswith(".")]
    assert left == [], f"half-written temporary files left: {left}"


@pytest.fixture(scope="module")
def trials(tmp_path_factory):
    """A twitch and an incomplete tetanus of the table's muscle with 1 % noise."""
    d = tmp_path_factory.mktemp("stop_trials")
    rng = np.random.default_rng(3)
    paths = []
    for name, proto in {"twitch": {"amplitude": 6.6, "train_duration": 0.001},
                        "incomplete": {"amplitude": 4.2, "frequency": 20.0, "train_duration": 0.3}}.items():
        tr = reference.simulate(proto, 0.5, dt_out=5e-4)
        f = tr["f"] + rng.normal(0.0, 0.01 * np.abs(tr["f"]).max(), len(tr.time))
        p = d / f"{name}.csv"
        np.savetxt(p, np.column_stack([tr.time, f]), delimiter=",", header="time,f", comments="")
        p.with_suffix(".json").write_text(json.dumps(proto))
        paths.append(p)
    return paths


COMMANDS = {   # name: (arguments, worker processes, the output file)
    "identify": (lambda t, fmu: ["identify", *map(str, t), "--fmu", fmu, "--screen", "16384", "--workers", "2",
                                 "--no-baseline", "--out", "fit.json"], 2, "fit.json"),
    "predict": (lambda t, fmu: ["predict", "fit0.json", *map(str, t * 400), "--fmu", fmu, "--out", "pred.csv"],
                0, "pred.csv"),
    "sweep": (lambda t, fmu: ["sweep", "--protocol", "tetanus", "--random", "f_max=0.5:1", "--samples", "200000",
                              "--workers", "2", "--fmu", fmu, "--out", "sweep.csv"], 2, "sweep.csv"),
    "plan": (lambda t, fmu: ["plan", "sine:0.3:0.1:4@0.1", "--stop-time", "4", "--workers", "2", "--fmu", fmu,
                             "--out", "plan.csv", "--ssp", "plan.ssp"], 2, "plan.csv"),
    "machine": (lambda t, fmu: ["machine", "flapper", "--sweep", "frequency=5:20:64", "--duration", "2",
                                "--workers", "2", "--fmu", fmu, "--out", "machine.csv"], 2, "machine.csv"),
}


@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: s.name)
@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_stopped_command_ends_its_workers_and_writes_nothing_half_done(command, sig, fmu_path, trials, tmp_path):
    make, workers, out = COMMANDS[command]
    (tmp_path / "fit0.json").write_text(json.dumps({"parameters": {}}))
    (tmp_path / out).write_text(OLD)
    proc = start(make(trials, str(fmu_path)), tmp_path)
    wait_for_work(proc, workers)
    err = stop_and_check(proc, sig)
    assert (tmp_path / out).read_text() == OLD, f"{command} changed its output though stopped"
    no_temporaries(tmp_path)
    if command == "identify":       # the best point so far, whole, marked, and usable as it is
        partial = tmp_path / "fit.partial.json"
        assert partial.is_file(), err[-2000:]
        doc = json.loads(partial.read_text())
        assert doc["status"] == "partial" and signal.Signals(sig).name in doc["reason"]
        assert doc["cost"] > 0.0 and doc["model_runs"] > 0
        param_files.read(partial)       # every parameter, in range


SLOW_TASK = """
import os, sys, time
from muscle_fmu import parallel
def nap(shared, item):
    time.sleep(60)
with parallel.Pool(None, 2) as pool:
    print("started", flush=True)
    pool.map(nap, range(2))
"""


def test_workers_end_by_themselves_when_their_parent_is_killed(tmp_path):
    """SIGKILL leaves the parent no chance to clean up: the workers see they were adopted."""
    proc = subprocess.Popen([sys.executable, "-c", SLOW_TASK], start_new_session=True, stdout=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline().strip() == "started"
    wait_for_work(proc, 2)
    workers = [p for p in session_members(proc.pid) if p != proc.pid]
    assert len(workers) == 2
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(5)
    deadline = time.monotonic() + 5.0
    while session_members(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert session_members(proc.pid) == [], "workers outlived their killed parent by 5 s"


BIG_RESULTS = """
import os, signal, sys, threading
import numpy as np
from muscle_fmu import parallel, stopping
def big(shared, item):
    return np.full(400_000, float(item))     # 3.2 MB: sent through the result pipe in many pieces
with stopping.handled():
    try:
        with parallel.Pool(None, 2) as pool:
            threading.Timer(float(sys.argv[1]), os.kill, (os.getpid(), signal.SIGTERM)).start()
            while True:
                pool.map(big, range(8))
    except stopping.Stopped as e:
        print("stopped", file=sys.stderr)
        sys.exit(e.status)
"""


@pytest.mark.parametrize("delay", [0.4, 0.6, 0.8, 1.0, 1.2])
def test_a_pool_stopped_while_its_workers_send_large_results_exits(delay, tmp_path):
    """A worker terminated in the middle of sending a result larger than a pipe's buffer (a
    force trace) left half a message in the result pipe, and the executor's manager thread,
    which the interpreter joins at exit, waited for the rest for ever: before Pool._terminate
    closed the pipe's last write end, 24 of 30 such runs hung (random stop times, 0.3-1.3 s)."""
    script = tmp_path / "big.py"
    script.write_text(BIG_RESULTS)
    proc = subprocess.Popen([sys.executable, str(script), str(delay)], start_new_session=True,
                            stderr=subprocess.PIPE, text=True)
    try:
        _, err = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise AssertionError(f"the pool stopped at {delay} s did not exit within 20 s")
    assert proc.returncode == 128 + signal.SIGTERM, err[-2000:]
    assert "stopped" in err
