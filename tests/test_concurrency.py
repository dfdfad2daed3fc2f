"""Many runs at once in one checkout: builds serialise on a lock, every file is written
under a unique name and renamed, an up-to-date build writes nothing, and the outputs of
concurrent runs equal those of the same runs one after the other."""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from muscle_fmu import files
from muscle_fmu.model import reference

ROOT = Path(__file__).resolve().parents[1]
BUILT = ["muscle.fmu", "muscle_fmi3.fmu", "muscle_batch.so", "controller.fmu", "controller_fmi3.fmu", "controller_native.fmu", "muscle_py.fmu",
         "closed_loop.ssp", "closed_loop_native.ssp"]


def _checkout(dst: Path) -> Path:
    """A fresh copy of what the project runs from: no build/ yet."""
    for name in ("src", "fmu_src", "validation", "docs"):
        shutil.copytree(ROOT / name, dst / name, ignore=shutil.ignore_patterns("__pycache__", "report"))
    shutil.copy(ROOT / "pyproject.toml", dst)
    return dst


def _twitch_trial(path: Path) -> Path:
    """A twitch from the reference model, 1 kHz, as a recording with a sidecar."""
    settings = {"amplitude": 6.6, "frequency": 35.0, "train_duration": 0.001, "f_max": 0.8}
    tr = reference.simulate(settings, 0.3)
    rows = [f"{t:.6f},{f:.9g}" for t, f in zip(tr.time[::10], tr["f"][::10])]
    path.write_text("time,f\n" + "\n".join(rows) + "\n")
    path.with_suffix(".json").write_text(json.dumps({"amplitude": 6.6, "frequency": 35.0, "train_duration": 0.001}))
    return path


def _commands(tag: str) -> list[list[str]]:
    cli = [sys.executable, "-m", "muscle_fmu.cli"]
    return [
        cli + ["build"],
        cli + ["build"],
        cli + ["identify", "twitch.csv", "--fit", "f_max,c_0", "--starts", "1", "--workers", "1",
               "--quiet", "--out", f"fit_{tag}1.json"],
        cli + ["identify", "twitch.csv", "--fit", "f_max,a_c2", "--starts", "1", "--workers", "1",
               "--quiet", "--out", f"fit_{tag}2.json"],
        cli + ["validate", "--protocol", "twitch", "--steps", "1e-3"],
        cli + ["validate", "--protocol", "subthreshold", "--steps", "1e-3"],
        cli + ["sweep", "--protocol", "twitch", "--grid", "amplitude=4:7:3", "--workers", "1",
               "--out", f"sweep_{tag}1.csv"],
        cli + ["sweep", "--protocol", "twitch", "--grid", "f_max=0.5:0.9:3", "--workers", "1",
               "--out", f"sweep_{tag}2.csv"],
    ]


def _env(root: Path) -> dict:
    return {**os.environ, "PYTHONPATH": str(root / "src"), "MPLBACKEND": "Agg"}


def _run_all(root: Path, commands, at_once: bool) -> list[subprocess.CompletedProcess]:
    kw = dict(cwd=root, env=_env(root), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if not at_once:
        return [subprocess.run(c, **kw, timeout=300) for c in commands]
    procs = [subprocess.Popen(c, **kw) for c in commands]
    out = []
    for c, p in zip(commands, procs):
        stdout, stderr = p.communicate(timeout=300)
        out.append(subprocess.CompletedProcess(c, p.returncode, stdout, stderr))
    return out


def _fit(path: Path) -> dict:
    fit = json.loads(path.read_text())
    return {"parameters": fit["parameters"], "trials": [(t["r2"], t["rmse"]) for t in fit["trials"]]}


def _validation_rows(stdout: str) -> list[list[str]]:
    """The validate rows without their timing column."""
    return [line.split()[:-2] + line.split()[-1:] for line in stdout.splitlines()
            if line.split()[1:2] in (["twitch"], ["subthreshold"])]    # after the FMI version column


def test_eight_processes_at_once_equal_sequential_runs(tmp_path):
    root = _checkout(tmp_path / "checkout")
    _twitch_trial(root / "twitch.csv")
    together = _run_all(root, _commands("c"), at_once=True)
    for done in together:
        assert done.returncode == 0, f"{' '.join(done.args[3:])} failed:\n{done.stderr[-3000:]}"
    built = {n: (root / "build" / n).read_bytes() for n in BUILT}
    stamps = {n: (root / "build" / n).stat().st_mtime_ns for n in BUILT}
    one_by_one = _run_all(root, _commands("s"), at_once=False)
    for done in one_by_one:
        assert done.returncode == 0, done.stderr[-3000:]
    # the sequential builds found everything up to date: not a byte, not a timestamp moved
    assert {n: (root / "build" / n).read_bytes() for n in BUILT} == built
    assert {n: (root / "build" / n).stat().st_mtime_ns for n in BUILT} == stamps
    for k in (1, 2):
        assert _fit(root / f"fit_c{k}.json") == _fit(root / f"fit_s{k}.json")
        assert (root / f"sweep_c{k}.csv").read_text() == (root / f"sweep_s{k}.csv").read_text()
    for c, s in zip(together[4:6], one_by_one[4:6]):
        assert _validation_rows(c.stdout) == _validation_rows(s.stdout) != []
    leftovers = [p.name for p in root.rglob(".*") if p.name != ".build.lock"]     # no temporaries
    assert leftovers == []


def test_replacing_leaves_the_old_file_and_no_temporary_on_failure(tmp_path):
    target = tmp_path / "out.json"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with files.replacing(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("interrupted")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]


def test_unchanged_bytes_are_not_written(tmp_path):
    target = tmp_path / "a.txt"
    assert files.write_text(target, "x")
    before = target.stat().st_mtime_ns
    assert not files.write_text(target, "x")
    assert target.stat().st_mtime_ns == before
    assert files.write_text(target, "y") and target.read_text() == "y"


def test_zips_of_the_same_members_are_the_same_bytes():
    a = files.zip_bytes({"m.xml": b"<a/>", "b/c.so": b"\0\1"})
    b = files.zip_bytes({"m.xml": b"<a/>", "b/c.so": b"\0\1"})
    assert a == b and a != files.zip_bytes({"m.xml": b"<b/>", "b/c.so": b"\0\1"})


def test_progress_in_a_captured_log_is_not_a_line_of_bars(tmp_path):
    """identify and sweep with their progress on, stderr a pipe (a log): no carriage returns,
    no bars; --quiet is accepted by both."""
    root = ROOT
    _twitch_trial(tmp_path / "twitch.csv")
    cli = [sys.executable, "-m", "muscle_fmu.cli"]
    runs = [cli + ["identify", str(tmp_path / "twitch.csv"), "--fit", "f_max,c_0", "--starts", "2",
                   "--workers", "1", "--no-baseline"],
            cli + ["sweep", "--protocol", "twitch", "--grid", "amplitude=4:7:3", "--workers", "2",
                   "--out", str(tmp_path / "s.csv")]]
    for cmd in runs:
        done = subprocess.run(cmd, cwd=root, env=_env(root), capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        assert "\r" not in done.stderr and "fit: starts" not in done.stderr and "#" not in done.stderr
