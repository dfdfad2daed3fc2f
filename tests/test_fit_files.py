"""Fit files round-trip: every parameter file the project commits (docs/'s rat summaries) and
every one identify writes (FIT.json, FIT.ssv, and a budget-stopped fit's) reads back, predicts
a trial as it is (no --set: the file carries the settings its runs used), simulates, and loads
into both FMUs, whose force equals the batch library's run of the same values."""
from __future__ import annotations

import json
import subprocess
from pathlib import Path

import fmpy
import numpy as np
import pytest

from muscle_fmu import cli
from muscle_fmu.fit import param_files, trials
from test_fit_imposed import DT, make_trial

ROOT = Path(__file__).resolve().parents[1]
COLUMNS = "time=Time [s],L=Lmtc [m],stim=STIM [ ],f=fGM [N]"


def committed() -> list[Path]:
    """Every .json with "parameters" and every .ssv in the repository."""
    names = subprocess.run(["git", "ls-files", "*.json", "*.ssv"], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split()
    out = []
    for n in names:
        p = ROOT / n
        if p.suffix == ".ssv" or "parameters" in json.loads(p.read_text()):
            out.append(p)
    return out


@pytest.fixture(scope="module")
def cycle(native, tmp_path_factory):
    """A rat-like stretch-shortening trial (a stimulator gate, no amplitude in it)."""
    d = tmp_path_factory.mktemp("cycle")
    t = np.arange(0.0, 1.0, DT)
    length = 0.044 + 2e-3 * (1.0 - np.abs(((t - 0.1) * 2.5) % 2.0 - 1.0)) * (t > 0.1)
    p = d / "ssc.csv"
    make_trial(native, p, t, length, [0.35 + j * 0.01 for j in range(12)], np.random.default_rng(5))
    return p


def check_round_trip(path: Path, cycle: Path, fmu_path, fmu3_path, native, tmp_path) -> None:
    values = param_files.read(path)
    out = tmp_path / f"{path.stem}_pred.json"
    assert cli.main(["predict", str(path), str(cycle), "--fmu", str(fmu_path), "--columns", COLUMNS,
                     "--out", str(out)]) == 0
    r2 = json.loads(out.read_text())["trials"][0]["r2"]
    assert np.isfinite(r2)
    assert cli.main(["simulate", "--protocol", "tetanus", "--params", str(path)]) == 0
    # both FMUs take the values as start values; at a fixed imposed end their tetanus is the
    # batch library's (the same core: limit 1e-6 N, the CS step's tolerance)
    start = {**values, **param_files.settings(path), "x_in": -0.045}
    settings = {**start, "frequency": 100.0, "train_duration": 0.1, "train_start": 0.05}
    t = np.linspace(0.0, 0.3, 301)
    want = native.run(settings, t, [], length=(np.array([0.0, 0.3]), np.array([-0.045, -0.045])))
    for fmu in (fmu_path, fmu3_path):
        res = fmpy.simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=0.3, output_interval=1e-3,
                                start_values=settings, output=["f"])
        got = np.interp(t, res["time"], res["f"])
        assert np.all(np.isfinite(got))
        assert np.max(np.abs(got - want)) < 1e-6 * max(1.0, np.max(np.abs(want))), fmu


@pytest.mark.parametrize("path", committed(), ids=lambda p: p.name)
def test_every_committed_parameter_file_round_trips(path, cycle, fmu_path, fmu3_path, native, tmp_path):
    check_round_trip(path, cycle, fmu_path, fmu3_path, native, tmp_path)


def test_identifys_files_round_trip(cycle, fmu_path, fmu3_path, native, tmp_path):
    """A fit on gate trials with --set amplitude writes the amplitude into FIT.json's settings;
    both files carry it (the SSV as one more value), and both round-trip, stopped by the budget
    as this one is."""
    outs = [tmp_path / "fit.json", tmp_path / "fit.ssv"]
    code = cli.main(["identify", str(cycle), "--fmu", str(fmu_path), "--columns", COLUMNS, "--set", "amplitude=6.6",
                     "--budget", "0", "--screen", "0", "--starts", "1", "--no-baseline", "--workers", "1", "--quiet",
                     *[a for p in outs for a in ("--out", str(p))]])
    assert code == 0
    doc = json.loads(outs[0].read_text())
    assert doc["settings"] == {"amplitude": 6.6}
    assert "ran out" in doc["stopped"] and doc["parameters"]["mechanics"] == 1.0
    for p in outs:
        check_round_trip(p, cycle, fmu_path, fmu3_path, native, tmp_path)
    assert param_files.read(outs[1])["amplitude"] == 6.6
    assert trials.load(cycle, dict(kv.split("=") for kv in COLUMNS.split(","))).length is not None
