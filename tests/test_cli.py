"""`muscle-fmu simulate` end to end: summary, CSV and plot."""
import numpy as np

from muscle_fmu import cli
from muscle_fmu.traces import COLUMNS, Trace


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
