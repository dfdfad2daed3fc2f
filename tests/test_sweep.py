"""`muscle-fmu sweep`: specs checked before anything runs, figures against the reference,
refused runs kept as rows, the same numbers on 1 worker, 2 processes and a Dask cluster."""
import numpy as np
import pytest

from muscle_fmu import cli, sweep
from muscle_fmu.model import reference
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.protocols import load_all

TETANUS = load_all()["tetanus"]


@pytest.mark.parametrize("grid, message", [
    ("frequency=5:100", "expected NAME=LO:HI:N"),
    ("frequency=5:x:3", "'x' is not a number"),
    ("frequency=5:100:2.5", "is not a whole number"),
    ("frequency=5:100:1", "expected 2 or more values"),
    ("nonsense=1:2:3", "nonsense: unknown parameter or input"),
    ("f=1:2:3", "f: unknown parameter or input"),          # an output cannot be swept
])
def test_bad_grid_is_refused_before_anything_runs(fmu_path, tmp_path, capsys, grid, message):
    out = tmp_path / "s.csv"
    assert cli.main(["sweep", "--grid", grid, "--out", str(out), "--fmu", str(fmu_path)]) == 2
    assert message in capsys.readouterr().err and not out.exists()


def test_random_needs_samples_and_a_name_once():
    with pytest.raises(ModelError, match="--random needs --samples"):
        sweep.make_spec(randoms=["amplitude=3:8"])
    with pytest.raises(ModelError, match="swept twice"):
        sweep.make_spec(grids=["amplitude=3:8:2"], randoms=["amplitude=3:8"], samples=2)
    spec = sweep.make_spec(grids=["frequency=10:20:2"], randoms=["amplitude=3:8"], samples=3, seed=4)
    settings = sweep.runs(spec)
    assert len(settings) == 6 and all(3 <= s["amplitude"] <= 8 for s in settings)
    assert settings == sweep.runs(sweep.make_spec(grids=["frequency=10:20:2"], randoms=["amplitude=3:8"],
                                                  samples=3, seed=4))          # the seed fixes them


def test_figures_match_the_reference(fmu_path):
    """Peak and its time against the converged reference; the ripple of the incomplete
    tetanus (20 Hz) and of a fused one (100 Hz) from the reference's last pulse period."""
    spec = sweep.make_spec(grids=["frequency=20:100:2"])
    settings, results = sweep.sweep(TETANUS, spec, fmu_path, {"amplitude": 4.2}, workers=1, progress=False)
    for s, r in zip(settings, results):
        ref = reference.simulate({**TETANUS.settings, "amplitude": 4.2, **s}, TETANUS.stop_time)
        assert r["peak_force"] == pytest.approx(ref["f"].max(), abs=1e-6)
        assert r["time_of_peak"] == pytest.approx(ref.time[np.argmax(ref["f"])], abs=2e-4)
        end = 0.3 + 0.0215
        last = (ref.time >= end - 1 / s["frequency"]) & (ref.time <= end)
        hi, lo = ref["f"][last].max(), ref["f"][last].min()
        assert r["ripple"] == pytest.approx((hi - lo) / (hi + lo), abs=1e-4)
        assert r["force_at_end"] == pytest.approx(np.interp(end, ref.time, ref["f"]), abs=1e-6)
    assert results[0]["ripple"] > 0.2 and results[1]["ripple"] < 1e-3     # incomplete vs fused


def test_refused_runs_keep_their_row(fmu_path, tmp_path):
    """pulse_width 0.4 ms is longer than the period at 3 kHz: that row carries the error."""
    out = tmp_path / "s.csv"
    assert cli.main(["sweep", "--grid", "frequency=1000:3000:3", "--out", str(out), "--workers", "1",
                     "--fmu", str(fmu_path)]) == 0
    rows = out.read_text().splitlines()
    assert rows[0] == "frequency,peak_force,time_of_peak,force_at_end,mean_force,ripple,error"
    assert len(rows) == 4 and rows[1].endswith(",") and rows[2].endswith(",")
    assert "pulse_width" in rows[3] and "shorter than the pulse period" in rows[3]


def test_the_same_numbers_on_processes_and_on_a_dask_cluster(fmu_path):
    distributed = pytest.importorskip("distributed")
    spec = sweep.make_spec(grids=["frequency=10:60:6"], randoms=["amplitude=3:8"], samples=20, seed=1)
    _, local = sweep.sweep(TETANUS, spec, fmu_path, workers=1, progress=False)
    _, pooled = sweep.sweep(TETANUS, spec, fmu_path, workers=2, progress=False)
    assert pooled == local
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        _, dask = sweep.sweep(TETANUS, spec, fmu_path, scheduler=cluster.scheduler_address, progress=False)
    assert dask == local and len(local) == 120


def test_unreachable_scheduler_is_a_clear_error(fmu_path):
    pytest.importorskip("distributed")
    spec = sweep.make_spec(grids=["frequency=10:20:2"])
    with pytest.raises(ModelError, match="cannot reach the Dask scheduler"):
        sweep.sweep(TETANUS, spec, fmu_path, scheduler="tcp://127.0.0.1:9", progress=False)
