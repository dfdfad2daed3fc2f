"""Identification: recovery from synthetic data, electrical stage, round trip, bad input, real data."""
import json
import math
import os
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssv

from muscle_fmu import cli

from muscle_fmu.model import equations as eq

from muscle_fmu.fit import report as fit_report, identify, initial, param_files
from muscle_fmu.fit.entries import PARAMETER_NAMES

from muscle_fmu.model import reference

from muscle_fmu.fit import sensitivity, trials
from muscle_fmu.model.params import resolve
from muscle_fmu.model.stimulus import Charge, voltage_steps

# the recordings are not ours to ship (workloopR, GPL): they sit in ../shared beside the checkout
DATA = Path(os.environ.get("MUSCLE_FMU_WORKLOOPR_DIR",
                           Path(__file__).resolve().parents[2] / "shared" / "data" / "workloopR"))
WORKLOOP_COLUMNS = {"time": "time_s", "f": "force_N", "stim": "stim"}
DT = 5e-4
TRUTH = {"f_max": 0.704 * 1.3, "c_0": 2.37 * 0.7, "a_c2": 13.6 * 1.3,
         "alpha": 4.41e-32 ** 0.7}       # k_rec 30 % slower
PROTOCOL = {"twitch": {"amplitude": 6.6, "frequency": 35.0, "train_duration": 0.001},
            "incomplete": {"amplitude": 4.2, "frequency": 20.0, "train_duration": 0.3}}


def write_trial(path: Path, t, columns: dict, sidecar: dict | None = None):
    header = ",".join(["time", *columns])
    rows = [",".join(f"{v:.12g}" for v in row) for row in zip(t, *columns.values())]
    path.write_text("\n".join([header, *rows]) + "\n")
    if sidecar is not None:
        path.with_suffix(".json").write_text(json.dumps(sidecar))
    return path


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """Two trials from the truth with 1 % Gaussian noise (sigma = 1 % of the peak force)."""
    d = tmp_path_factory.mktemp("synthetic")
    rng = np.random.default_rng(7)
    files, sigma = [], {}
    for name, proto in PROTOCOL.items():
        tr = reference.simulate({**TRUTH, **proto}, 0.5, dt_out=DT)
        s = 0.01 * np.abs(tr["f"]).max()
        f = tr["f"] + rng.normal(0.0, s, len(tr.time))
        files.append(write_trial(d / f"{name}.csv", tr.time, {"f": f}, proto))
        sigma[name] = s
    return files, sigma


def test_recovers_identifiable_parameters(fmu_path, synthetic):
    files, sigma = synthetic
    loaded = [trials.load(f) for f in files]
    fitted = list(TRUTH)
    config = identify.FitConfig(fitted=fitted, starts=2, dt=DT, progress=False)
    res = identify.identify(loaded, fmu_path, config)
    for tr, rmse in zip(loaded, res.rmse):
        assert rmse <= 1.5 * sigma[tr.name], (tr.name, rmse, sigma[tr.name])
    ranked = dict(sensitivity.compute(fmu_path, ["twitch", "incomplete_tetanus"]))
    identifiable = [n for n in fitted if (ranked.get(n) or 0.0) >= 0.05]
    assert set(identifiable) == set(fitted)          # all four move the force visibly
    for n in identifiable:
        got, want = res.parameters[n], TRUTH[n]
        if n == "alpha":                             # compare the rate it sets
            got, want = -math.log(got), -math.log(want)
        assert got == pytest.approx(want, rel=0.05), n


def test_electrical_stage_recovers_R_in_C_R_ex():
    truth = {"R_in": 692.0 * 1.2, "C": 1.23e-7 * 0.8, "R_ex": 558.0 * 1.1}
    p = resolve({**truth, "train_duration": 0.05})
    t = np.arange(0, 0.05, 1e-5)
    v = np.array([Charge.build(p, voltage_steps(p)).voltage(s) for s in t])   # the recorded voltage
    charge = Charge.build(p, trials.voltage_steps(t, v))                      # drives the true current
    i = np.array([eq.current(charge.q(s), charge.voltage(s), p) for s in t])
    rng = np.random.default_rng(3)
    i_noisy = i + rng.normal(0.0, 0.01 * np.abs(i).max(), len(t))
    tr = trials.Trial("synthetic.csv", t, {"f": np.zeros(len(t)), "v": v, "i": i_noisy})
    tr.v_ext_steps = trials.voltage_steps(t, v)
    fit = initial.fit_electrical([tr], resolve())
    for n, want in truth.items():
        assert fit[n] == pytest.approx(want, rel=0.01), n


def test_cli_writes_json_and_ssv(fmu_path, synthetic, tmp_path):
    files, _ = synthetic
    out_json, out_ssv = tmp_path / "fit.json", tmp_path / "fit.ssv"
    assert cli.main(["identify", str(files[0]), "--fit", "f_max,c_0", "--starts", "1", "--dt", str(DT),
                     "--out", str(out_json), "--out", str(out_ssv), "--fmu", str(fmu_path),
                     "--plot", str(tmp_path / "fit.png")]) == 0
    fit = json.loads(out_json.read_text())
    assert set(fit["parameters"]) == set(PARAMETER_NAMES)
    assert fit["fitted"] == ["f_max", "c_0"] and 0.9 < fit["trials"][0]["r2"] <= 1.0
    ssv = {p.name: float(p.value) for p in read_ssv(str(out_ssv)).parameters}   # schema-validated
    assert ssv == fit["parameters"]
    assert cli.main(["simulate", "--protocol", "twitch", "--params", str(out_ssv)]) == 0
    assert cli.main(["simulate", "--protocol", "twitch", "--params", str(out_json), "--fmu", str(fmu_path)]) == 0


def test_round_trip_identify_ssv_fmu(fmu_path, synthetic, tmp_path):
    """identify -> .ssv -> the documented fmpy call on the FMU reproduces the fitted trace."""
    files, _ = synthetic
    tr = trials.load(files[0])
    res = identify.identify([tr], fmu_path, identify.FitConfig(fitted=["f_max", "c_0"], starts=1, dt=DT,
                                                                 progress=False))
    out = tmp_path / "fit.ssv"
    fit_report.write(res, [tr], [out])
    start_values = {p.name: float(p.value) for p in read_ssv(str(out)).parameters}
    run = fmpy.simulate_fmu(str(fmu_path), fmi_type="CoSimulation", output_interval=DT, stop_time=0.5,
                            start_values={**start_values, **PROTOCOL["twitch"]}, output=["f"])
    k = np.rint(res.times[0] / DT).astype(int)
    fitted = res.predicted[0] - res.offsets[0]
    assert np.abs(np.asarray(run["f"])[k] - fitted).max() < 1e-6


@pytest.mark.parametrize("content,sidecar,message", [
    ("t,f\n0,1\n0.1,2\n", {"amplitude": 6.6}, "line 1: missing column 'time'"),
    ("time,force\n0,1\n0.1,2\n", {"amplitude": 6.6}, "line 1: missing column 'f'"),
    ("time,f\n0,1\n0.1,2\n0.1,3\n", {"amplitude": 6.6}, "line 4, column 'time': time 0.1 s is not after"),
    ("time,f\n0,1\n0.2,2\n0.1,3\n", {"amplitude": 6.6}, "line 4, column 'time'"),
    ("time,f\n0,1\n0.1,nan\n", {"amplitude": 6.6}, "line 3, column 'f': nan is not a finite number"),
    ("time,f\n0,1\n0.1,abc\n", {"amplitude": 6.6}, "line 3, column 'f': 'abc' is not a number"),
    ("time,f\n0,1\n0.1,2\n", None, "no stimulation information"),
    ("time,f\n0,1\n0.1,2\n", {"settings": {"bogus": 1}}, "unknown parameter 'bogus'"),
])
def test_bad_trial_files(tmp_path, content, sidecar, message, capsys):
    path = tmp_path / "trial.csv"
    path.write_text(content)
    if sidecar is not None:
        path.with_suffix(".json").write_text(json.dumps(sidecar))
    out = tmp_path / "fit.json"
    assert cli.main(["identify", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and "trial" in err
    assert not out.exists() and not list(tmp_path.glob(".*"))     # no temporaries left


@pytest.mark.parametrize("args,message", [
    (["--fit", "f_max,bogus"], "--fit: unknown parameter 'bogus'"),
    (["--bounds", "k_s0=1:2"], "bounds for k_s0 [1, 2] N/m exclude the start value 6.15e+06"),
    (["--bounds", "f_max=1"], "--bounds expects NAME=LOW:HIGH"),
    (["--out", "fit.txt"], "expected a .json or .ssv file name"),
])
def test_bad_options(fmu_path, synthetic, tmp_path, args, message, capsys):
    files, _ = synthetic
    out = tmp_path / "fit.json"
    full = ["identify", str(files[0]), "--starts", "1", "--fmu", str(fmu_path), *args]
    if "--out" not in args:
        full += ["--out", str(out)]
    assert cli.main(full) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_real_twitch_fits_with_r2_above_098(fmu_path):
    if not (DATA / "twitch.csv").exists():
        pytest.skip(f"workloopR recordings not found at {DATA} (set MUSCLE_FMU_WORKLOOPR_DIR)")
    tr = trials.load(DATA / "twitch.csv", WORKLOOP_COLUMNS)
    assert tr.ignored_keys and not tr.amplitude_known          # metadata in the sidecar, no amplitude
    assert tr.v_ext_steps == [(0.1001, 1.0), (0.1003, 0.0)]    # the gate: one 0.2 ms pulse
    config = identify.FitConfig(starts=1, base={"amplitude": 6.6}, progress=False)
    res = identify.identify([tr], fmu_path, config)
    assert res.r2[0] >= 0.98
    baseline = 0.2230895                                        # force_baseline_N in twitch.json
    rest = eq.f_ce(0.0, resolve({n: res.parameters[n] for n in identify.DEFAULT_FITTED}))
    assert res.offsets[0] == pytest.approx(baseline - rest, abs=2e-3)


def test_sensitivity_ranks_a_ms_and_a_mc2_negligible(fmu_path):
    ranked = dict(sensitivity.compute(fmu_path, ["tetanus", "incomplete_tetanus"]))
    big = min(ranked[n] for n in ("f_max", "c_0", "a_c1", "Ca_th", "a_c2", "alpha"))
    assert big > 0.05
    assert ranked["a_ms"] < 1e-6 * big and ranked["a_mc2"] < 1e-6 * big
    assert ranked["k_p0"] is None


def test_param_file_errors(tmp_path):
    bad = tmp_path / "p.json"
    bad.write_text(json.dumps({"parameters": {"R_in": -1.0}}))
    with pytest.raises(eq.ModelError, match="R_in = -1 Ohm is outside its range"):
        param_files.read(bad)
    bad.write_text(json.dumps({"parameters": {"nope": 1.0}}))
    with pytest.raises(eq.ModelError, match="unknown parameter 'nope'"):
        param_files.read(bad)


def test_recorded_voltage_and_current_drive_both_stages(fmu_path, tmp_path):
    """A trial with v and i columns: stage 1 finds R_in, C, R_ex from the current; the recorded
    voltage is the stimulation of stage 2."""
    truth = {"R_in": 692.0 * 1.15, "C": 1.23e-7 * 0.9, "R_ex": 558.0 * 1.2, "f_max": 0.6}
    dt = 1e-5
    ref = reference.simulate({**truth, "frequency": 20.0, "amplitude": 5.0}, 0.4, dt_out=dt)
    rng = np.random.default_rng(11)
    i = ref["i"] + rng.normal(0.0, 0.005 * np.abs(ref["i"]).max(), len(ref.time))
    path = write_trial(tmp_path / "vi.csv", ref.time, {"f": ref["f"], "v": ref["v"], "i": i})
    tr = trials.load(path)
    res = identify.identify([tr], fmu_path, identify.FitConfig(fitted=["f_max"], starts=1, progress=False))
    for n in ("R_in", "C", "R_ex"):
        assert res.parameters[n] == pytest.approx(truth[n], rel=0.01), n
    assert res.parameters["f_max"] == pytest.approx(0.6, rel=0.01)
    assert res.r2[0] > 0.999


def test_result_does_not_depend_on_the_workers(fmu_path, synthetic):
    """The same fit in one process, with its 2 starts on 2 worker processes, and with 1 start
    and its gradient columns on 2 workers: bit-identical parameters and residuals."""
    loaded = [trials.load(f) for f in synthetic[0]]

    def run(workers, starts):
        config = identify.FitConfig(fitted=["f_max", "c_0"], starts=starts, dt=DT, progress=False,
                                    workers=workers)
        return identify.identify(loaded, fmu_path, config)

    for starts in (2, 1):
        one, two = run(1, starts), run(2, starts)
        assert one.parameters == two.parameters and one.rmse == two.rmse, starts
        assert one.model_runs == two.model_runs


def test_starts_zero_searches_from_the_given_start_alone(fmu_path, synthetic):
    """starts = 0 with a given start (another fit's optimum): one local search, from it; with
    starts = 1 the data's start runs too. Both find the same optimum (within 0.1 %)."""
    loaded = [trials.load(f) for f in synthetic[0]]

    def run(starts):
        config = identify.FitConfig(fitted=["f_max", "c_0"], starts=starts, dt=DT, progress=False, workers=1,
                                    start={"f_max": TRUTH["f_max"], "c_0": TRUTH["c_0"]})
        return identify.identify(loaded, fmu_path, config)

    alone, both = run(0), run(1)
    assert (alone.search.local, both.search.local) == (1, 2)
    assert alone.model_runs < both.model_runs
    for n in ("f_max", "c_0"):
        assert alone.parameters[n] == pytest.approx(both.parameters[n], rel=1e-3), n


def test_fit_tolerance_follows_the_noise_and_residuals_are_at_default_accuracy(fmu_path, synthetic):
    loaded = [trials.load(f) for f in synthetic[0]]
    res = identify.identify(loaded, fmu_path, identify.FitConfig(fitted=["f_max"], starts=1, dt=DT,
                                                                 progress=False, workers=1))
    assert res.fit_rtol == 1e-6           # 1 % noise allows the loosest tolerance
    # the reported RMSE is that of the fitted parameters rerun at rtol 1e-9
    from muscle_fmu.fmu.native import NativeModel
    nm = NativeModel(fmu_path)
    for tr, rmse, off in zip(loaded, res.rmse, res.offsets):
        t, f = trials.resample(tr, DT)
        m = nm.run({**res.parameters, **tr.settings}, t)
        assert math.sqrt(np.mean((f - m - off) ** 2)) == pytest.approx(rmse, rel=1e-9)


def test_identify_each_fits_every_recording_and_writes_a_summary(fmu_path, synthetic, tmp_path):
    files = [str(f) for f in synthetic[0]]
    bad = write_trial(tmp_path / "flat.csv", np.arange(1, 200) * DT, {"f": np.zeros(199)},
                      {"amplitude": 6.6, "k_l": -1.0})        # a bad setting: its own row, an error
    out = tmp_path / "fits"
    code = cli.main(["identify", *files, str(bad), "--each", "--out-dir", str(out), "--fit", ",".join(TRUTH),
                     "--starts", "1", "--workers", "2", "--fmu", str(fmu_path)])
    assert code == 1                                        # one recording failed
    rows = (out / "summary.csv").read_text().splitlines()
    assert rows[0].split(",")[:6] == ["group", "file", "status", "error", "r2", "rmse"] and len(rows) == 4
    for f, row in zip(files, rows[1:3]):
        cells = row.split(",")
        assert cells[:2] == ['"' + Path(f).stem + '"', f] and cells[2:4] == ["ok", ""] and float(cells[4]) > 0.99
        fit = json.loads((out / f"{Path(f).stem}.json").read_text())
        assert fit["trials"][0]["r2"] == pytest.approx(float(cells[4]), rel=1e-5)
    assert rows[3].split(",")[2] == "error" and "k_l" in rows[3] and not (out / "flat.json").exists()


def test_range_weights_let_a_small_trial_count(fmu_path, tmp_path):
    """A twitch fitted with an incomplete tetanus of 5x the force (f_max 5x; more would leave
    the viscosity invalid at rest): unweighted, the larger trial dominates the cost; weighted
    by each trial's range, the twitch fits at least as well. Weights are recorded."""
    rng = np.random.default_rng(3)
    truth = {**TRUTH, "a_mc2": 0.0}          # a_mc2 = 0: a 5x f_max keeps the viscosity valid
    files = []
    for name, proto, scale in (("small", PROTOCOL["twitch"], 1.0), ("large", PROTOCOL["incomplete"], 5.0)):
        tr = reference.simulate({**truth, **proto, "f_max": truth["f_max"] * scale}, 0.5, dt_out=DT)
        f = tr["f"] + rng.normal(0.0, 0.01 * np.abs(tr["f"]).max(), len(tr.time))
        files.append(write_trial(tmp_path / f"{name}.csv", tr.time, {"f": f}, proto))
    loaded = [trials.load(f) for f in files]
    loaded[0].settings["f_max"] = truth["f_max"]              # each trial's own f_max, held
    loaded[1].settings["f_max"] = truth["f_max"] * 5.0

    def fit(weights):
        return identify.identify(loaded, fmu_path, identify.FitConfig(
            fitted=["c_0", "a_c2", "alpha"], starts=1, dt=DT, progress=False, workers=1, weights=weights,
            base={"a_mc2": 0.0}))
    plain, weighted = fit("none"), fit("range")
    assert weighted.weighting == "range" and plain.weights == [1.0, 1.0]
    ranges = [np.ptp(trials.resample(tr, DT)[1]) for tr in loaded]
    assert weighted.weights[0] / weighted.weights[1] == pytest.approx(ranges[1] / ranges[0], rel=1e-12)
    assert weighted.r2[0] > 0.99 and weighted.r2[1] > 0.99
    assert weighted.r2[0] >= plain.r2[0]
    with pytest.raises(eq.ModelError, match="--weights sideways: expected one of range, noise, none"):
        identify.identify(loaded, fmu_path, identify.FitConfig(fitted=["c_0"], starts=1, weights="sideways"))


def test_predict_a_trial_the_fit_did_not_see(fmu_path, synthetic, tmp_path):
    """Fit the twitch alone, predict the incomplete tetanus: the same truth made both, so the
    prediction's RMSE is the noise (1.5 sigma at most) and R2 high; JSON and plot written."""
    files, sigma = synthetic
    out = tmp_path / "fit.json"
    assert cli.main(["identify", str(files[0]), "--fit", ",".join(TRUTH), "--starts", "2", "--workers", "1",
                     "--out", str(out), "--fmu", str(fmu_path)]) == 0
    pred, png = tmp_path / "pred.json", tmp_path / "pred.png"
    assert cli.main(["predict", str(out), str(files[1]), "--out", str(pred), "--plot", str(png),
                     "--fmu", str(fmu_path)]) == 0
    got = json.loads(pred.read_text())["trials"][0]
    assert got["file"] == str(files[1]) and got["r2"] > 0.99
    assert got["rmse"] <= 1.5 * sigma["incomplete"]
    assert png.stat().st_size > 10_000


def test_predict_says_what_is_missing(fmu_path, tmp_path, capsys):
    fit = tmp_path / "fit.json"
    fit.write_text(json.dumps({"parameters": {"f_max": 0.7}}))
    gate = write_trial(tmp_path / "gate.csv", np.arange(1, 400) * 1e-3,
                       {"f": np.zeros(399), "stim": (np.arange(399) % 100 == 0).astype(float)})
    assert cli.main(["predict", str(fit), str(gate), "--fmu", str(fmu_path)]) == 2
    assert "stim gate gives the pulse times, not their amplitude" in capsys.readouterr().err
    assert cli.main(["predict", str(tmp_path / "nofit.json"), str(gate), "--fmu", str(fmu_path)]) == 2
    assert "no such parameter file" in capsys.readouterr().err


def test_identify_on_a_dask_cluster_equals_one_process(fmu_path, synthetic):
    distributed = pytest.importorskip("distributed")
    loaded = [trials.load(f) for f in synthetic[0]]

    def run(**where):
        return identify.identify(loaded, fmu_path, identify.FitConfig(fitted=["f_max", "c_0"], starts=2, dt=DT,
                                                                      progress=False, **where))
    local = run(workers=1)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        remote = run(scheduler=cluster.scheduler_address)
    assert remote.parameters == local.parameters and remote.rmse == local.rmse
