"""`muscle-fmu simulate` end to end: summary, CSV and plot."""
import numpy as np

from muscle_fmu import cli

from muscle_fmu.model import reference_files
from muscle_fmu.model.traces import COLUMNS, Trace


def test_simulate_writes_csv_plot_and_summary(tmp_path, capsys):
    out, png = tmp_path / "t.csv", tmp_path / "t.png"
    assert cli.main(["simulate", "--protocol", "twitch", "--out", str(out), "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert "peak force [N]" in text and "onset lag [s]" in text
    tr = Trace.read_csv(out)
    assert out.read_text().splitlines()[1] == ",".join(COLUMNS)
    assert 0.40 < tr["f"].max() < 0.46
    assert png.stat().st_size > 10_000


def test_simulate_paper_scheme_and_override(tmp_path):
    out = tmp_path / "p.csv"
    assert cli.main(["simulate", "--scheme", "paper", "--set", "f_max=0.5", "--out", str(out)]) == 0
    assert np.isclose(Trace.read_csv(out)["f"].max(), 0.5, atol=0.01)


def test_fmpy_simulate_runs_the_fmu_on_its_defaults(fmu_path, tmp_path):
    """The main job as a user types it: `fmpy simulate build/muscle.fmu`."""
    import subprocess
    import sys
    from pathlib import Path

    out = tmp_path / "fmpy.csv"
    fmpy_cli = Path(sys.executable).parent / "fmpy"
    subprocess.run([str(fmpy_cli), "simulate", str(fmu_path), "--output-file", str(out)], check=True)
    data = np.genfromtxt(out, delimiter=",", names=True)
    assert 0.69 < data["f"].max() < 0.71


def test_simulate_with_fmu_matches_reference(fmu_path, tmp_path, capsys):
    out = tmp_path / "fmu.csv"
    assert cli.main(["simulate", "--protocol", "twitch", "--fmu", str(fmu_path), "--out", str(out)]) == 0
    assert "FMU" in capsys.readouterr().out
    ref = Trace.read_csv(reference_files.path_for("twitch"))
    fmu = Trace.read_csv(out)
    assert np.abs(fmu["f"] - ref["f"]).max() < 1e-7
