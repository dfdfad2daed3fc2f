"""A fit starts on any accepted set of trials at an imposed length (fit/repair.py): every
combination of the rat kinds (quick release, step-ramp, isometric, stretch-shortening; alone
and together) on a synthetic imposed-length muscle, and the shared rats' trials by name, run
their start (a fit whose budget is spent at once: the data's start values, one model run of
every trial, the standard errors), with the bare command's settings (only the amplitude)."""
from __future__ import annotations

import itertools
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from muscle_fmu import cli, parallel
from muscle_fmu.fit import identify, repair, trials
from muscle_fmu.model import equations as eq
from muscle_fmu.model.equations import ModelError
from test_fit_imposed import DT, make_trial

KINDS = ("QR", "SR", "ISOM", "SSC")
COLUMNS = {"time": "Time [s]", "L": "Lmtc [m]", "stim": "STIM [ ]", "f": "fGM [N]"}
RATS = Path(os.environ.get("MUSCLE_FMU_RAT_GM_DIR", Path(__file__).resolve().parents[2] / "shared" / "data"
                           / "rat_gm"))


def start_only(group, library, **config) -> identify.FitResult:
    """The bare command's fit of `group` (with `config`'s FitConfig fields) with its budget
    spent before the search."""
    config = identify.FitConfig(**{"base": {"amplitude": 6.6}, **config}, screen=0, starts=1, ding=False,
                                workers=1, progress=False, deadline=0.0)
    return identify.fit(group, library, config)


@pytest.fixture(scope="module")
def kinds(native, tmp_path_factory):
    """One synthetic trial of each rat kind, made as the rat recordings are (test_fit_imposed)."""
    rng = np.random.default_rng(11)
    d = tmp_path_factory.mktemp("kinds")
    t = np.arange(0.0, 0.8, DT)
    train = [0.2 + j * 0.01 for j in range(10)]
    lengths = {
        "ISOM": np.full(len(t), 0.046),
        "QR": np.where(t < 0.25, 0.046, np.where(t < 0.252, 0.046 - (t - 0.25), 0.044)),
        "SR": np.where(t < 0.25, 0.046, np.maximum(0.045 - 0.02 * (t - 0.25), 0.042)),
        "SSC": 0.044 + 2e-3 * (1.0 - np.abs(((t - 0.1) * 2.5) % 2.0 - 1.0)) * (t > 0.1),
    }
    out = {}
    for kind, length in lengths.items():
        p = d / f"{kind}.csv"
        make_trial(native, p, t, length, train, rng)
        out[kind] = trials.load(p, COLUMNS)
    return out


COMBINATIONS = [c for n in range(1, 5) for c in itertools.combinations(KINDS, n)]


@pytest.mark.parametrize("combo", COMBINATIONS, ids="+".join)
def test_every_combination_of_kinds_starts(combo, kinds, fmu_path):
    res = start_only([kinds[k] for k in combo], parallel.library_bytes(fmu_path))
    assert math.isfinite(res.cost) and res.cost > 0.0
    assert res.parameters["mechanics"] == 1.0
    assert "ran out" in res.stopped


def test_an_inconsistent_start_is_repaired_and_said():
    """The shape of GMe1's QR + ISOM start: c_0 = 6150 N.s/m against |a_mc1 f_ce(0)| = 50248.
    a_mc1 free: it moves to keep |a_mc1 f_ce(0)| = c_0/2; held: c_0 moves; both held: the error
    names them."""
    p = {"mechanics": 1.0, "c_0": 6150.0, "f_max": 20.0, "a_c2": 30.0, "s_Ca": 100.0, "Ca_th": 0.0303}
    fce0 = eq.f_ce(0.0, repair.resolve_loose(p))
    p["a_mc1"] = 50248.0 / -fce0
    notes: list[str] = []
    got = repair.consistent(p, {"a_mc1", "c_0"}, notes)
    assert got["a_mc1"] * -fce0 == pytest.approx(0.5 * 6150.0, rel=1e-12) and got["c_0"] == 6150.0
    assert "a_mc1" in notes[0] and "repaired" in notes[0]
    got = repair.consistent(p, {"c_0"}, notes)
    assert got["c_0"] == pytest.approx(2.0 * 50248.0, rel=1e-9)
    with pytest.raises(ModelError, match="held a_mc1"):
        repair.consistent(p, set(), notes)


needs_rats = pytest.mark.skipif(not RATS.is_dir(), reason=f"no rat recordings at {RATS}")


@needs_rats
@pytest.mark.parametrize("rat", ["GMe1", "GMe2"])
def test_the_shared_rats_kinds_start_in_every_combination(rat, fmu_path):
    first = {k: trials.load(sorted((RATS / rat / k).glob("*.csv"))[0], COLUMNS) for k in KINDS}
    library = parallel.library_bytes(fmu_path)
    for combo in COMBINATIONS:
        res = start_only([first[k] for k in combo], library)
        assert math.isfinite(res.cost), (rat, combo)


@needs_rats
def test_gme1_quick_releases_and_isometric_trials_start_from_a_series_strain(fmu_path):
    """The set the bare command once refused (every QR and ISOM trial of GMe1; its quick releases
    move the length by less than 0.5 mm, so they give no stiffness): k_s0 starts from a series
    spring stretched 4 % of the longest resting length at the largest force, computed here from
    the files, and the start needs no repair (it did while k_s0 started at the table's 6.15e6 N/m:
    c_0 = 6150 N.s/m against |a_mc1 f_ce(0)| = 50248)."""
    paths = [p for k in ("QR", "ISOM") for p in sorted((RATS / "GMe1" / k).glob("*.csv"))]
    group = [trials.load(p, COLUMNS) for p in paths]
    largest, longest = 0.0, 0.0
    for p in paths:
        data = np.genfromtxt(p, delimiter=",", names=True)
        first = data["Time_s"][np.argmax(data[data.dtype.names[2]] > 4.0)]
        longest = max(longest, float(np.interp(first, data["Time_s"], data["Lmtc_m"])))
        largest = max(largest, float(data["fGM_N"].max()))
    res = start_only(group, parallel.library_bytes(fmu_path))
    assert math.isfinite(res.cost)
    assert res.parameters["k_s0"] == pytest.approx(largest / (0.04 * longest), rel=0.01)
    assert not any("start repaired" in w for w in res.verdict.warnings), res.verdict.warnings


@needs_rats
def test_gme1_s_a_c2_starts_in_the_linear_regime_where_no_a_c2_makes_its_ratio(fmu_path):
    """GMe1's QR + ISOM start, with the bare command's names: its 4-pulse train at 40.5 mm rises
    to half its 36-pulse quick release's there (computed here from the files), and at the start
    every a_c2 of the scan makes 1.02-1.15 (the mechanics' and calcium's starts set that ratio,
    not a_c2). So a_c2 starts at the scan's linear end and the note says why; started at the
    nearest ratio's 39.8 L/mol, saturated, the cycles fit ended in a valley 35 % higher."""
    from muscle_fmu.fit import scales
    paths = [p for k in ("QR", "ISOM") for p in sorted((RATS / "GMe1" / k).glob("*.csv"))]
    group = [trials.load(p, COLUMNS) for p in paths]

    def rise(kind, name):
        data = np.genfromtxt(RATS / "GMe1" / kind / f"GMe1_{name}_OR.csv", delimiter=",", names=True)
        return float(data["fGM_N"].max() - data["fGM_N"][:100].mean())
    assert rise("ISOM", "ISOM06") / rise("QR", "QR06") == pytest.approx(0.50, abs=0.01)
    names, held, _ = identify.default_fitted(group, {"amplitude": 6.6})
    library = parallel.library_bytes(fmu_path)
    res = start_only(group, library, fitted=names, at_resolution=held)
    assert res.parameters["a_c2"] == scales.A_C2_GRID[0]
    assert any("twitch/tetanus ratio 0.504" in n for n in res.verdict.warnings), res.verdict.warnings
    # with the threshold fitted too (length-dependent activation): the same linear end, and the
    # threshold's scan, which cannot bring the ratio nearer here, leaves Ca_th at the table's
    res = start_only(group, library, fitted=names + ["Ca_th", "a_cl"], at_resolution=held)
    assert res.parameters["a_c2"] == scales.A_C2_GRID[0]
    assert res.parameters["Ca_th"] == identify.defaults()["Ca_th"]


@needs_rats
@pytest.mark.parametrize("rat", ["GMe1", "GMe2"])
@pytest.mark.parametrize("kind", ["ISOM", "QR"])
def test_one_kind_of_a_rat_s_trials_alone_is_fitted(rat, kind, fmu_path, tmp_path):
    """The bare command's fit of one kind alone, as a user with only isometric trials (or only
    quick releases) runs it, does not collapse: before k_s0 started from the series strain
    GMe2's isometric trials ended at f_max 0.027 N with every R2 below 0.04 (a screen and four
    searches too), its quick releases at R2 -1.1. The fit follows the trials: at most one below
    R2 0.5 (GMe1's 4-pulse train at 40.5 mm, which the model makes too strong, docs/identification.md),
    the median at least 0.95."""
    out = tmp_path / "fit.json"
    columns = ",".join(f"{k}={v}" for k, v in COLUMNS.items())
    code = cli.main(["identify", *map(str, sorted((RATS / rat / kind).glob("*.csv"))), "--columns", columns,
                     "--set", "amplitude=6.6", "--fmu", str(fmu_path), "--out", str(out), "--quiet"])
    doc = json.loads(out.read_text())
    r2 = [t["r2"] for t in doc["trials"]]
    assert code == 0 and doc["status"] == "ok", doc["reason"]
    assert sum(r < 0.5 for r in r2) <= 1 and float(np.median(r2)) >= 0.95, r2


def _rows(design, l_opt=0.046, width=0.005):
    """(resting length, passive, active peak, pulses) rows of a muscle whose peak is exactly
    level_n exp(-((L - l_opt)/width)^2): `design` maps a pulse count to (level, lengths)."""
    return [(L, 0.0, level * math.exp(-((L - l_opt) / width) ** 2), n)
            for n, (level, lengths) in design.items() for L in lengths]


def test_the_force_length_start_reads_every_train_with_a_level_per_pulse_count():
    """The active relation's start is exact on a muscle whose peaks are exactly Gaussian in the
    length with one level per train (the log is then exactly a shared parabola): isometric trains
    of 4, 7 and 10 pulses at 41-47 mm, and the longest trains, 46 pulses, only at 37.5-39.5 mm, as
    the rats' quick releases are. Read from the longest trains alone, as before, the start was
    the rising branch's: an optimum just past 39.5 mm."""
    from muscle_fmu.fit import lengths
    isometric = [0.041, 0.043, 0.045, 0.047]
    rows = _rows({4: (0.5, isometric), 7: (0.8, isometric), 10: (1.0, isometric),
                  46: (1.1, [0.0375, 0.0385, 0.0395]), 26: (1.05, [0.042, 0.044, 0.048])})
    l_opt, width = lengths._active(rows)
    assert l_opt == pytest.approx(0.046, rel=1e-9) and width == pytest.approx(0.005, rel=1e-9)
    # each train at its own lengths only (no length shared by two counts): still exact
    rows = _rows({46: (1.1, [0.0375, 0.0385, 0.0395, 0.0405]), 26: (1.05, [0.043, 0.045, 0.047, 0.0485])})
    assert lengths._active(rows) == pytest.approx((0.046, 0.005), rel=1e-9)


def test_the_force_length_start_takes_lengths_within_half_a_millimetre_for_one():
    """Moving trials' lengths at their first stimulus differ by microns: two lengths 3 mm apart
    with a few microns' jitter and the same peak are a flat relation (a width above their
    spread, the optimum beside them), not a parabola through the jitter (before: 0.01 mm); one
    length alone gives no start."""
    from muscle_fmu.fit import lengths
    rng = np.random.default_rng(3)
    near, far = 0.0445 + 2e-6 * rng.standard_normal(11), 0.0475 + 2e-6 * rng.standard_normal(12)
    rows = [(L, 0.0, 13.8 + 0.05 * rng.standard_normal(), 31) for L in np.concatenate([near, far])]
    l_opt, width = lengths._active(rows)
    assert width > 0.003 and 0.0445 - 0.0031 <= l_opt <= 0.0475 + 0.0031
    assert lengths._active([r for r in rows if r[0] < 0.046]) is None


def test_the_twitch_tetanus_pair_is_taken_at_one_length():
    """Without a one-pulse trial, the shortest train and the longest train at its own length
    (within half a millimetre) make the pair whose ratio starts a_c2: GMe1's layout, a 4-pulse
    train at 40.5 mm beside 36 pulses there and 46 pulses at 39.5 mm on the steep limb, pairs the
    36; a longer train elsewhere is taken only where no length has both. Without lengths, the
    longest train."""
    from muscle_fmu.fit import scales
    from muscle_fmu.fit.trials import Trial
    t = np.arange(0.0, 0.5, DT)

    def held(L):          # held at L [m] (x = -L)
        return Trial(f"at_{L}.csv", t, {"f": np.zeros(len(t))}, length=(np.array([0.0, 0.5]), np.array([-L, -L])))
    at = [held(0.0405), held(0.0405), held(0.0395), held(0.0425)]
    counts, stims = [4, 36, 46, 26], [0.1] * 4
    assert scales._short_train_pair(at, counts, stims) == ([0], [1, 2, 3])
    assert scales._short_train_pair(at[:1] + at[2:], [4, 46, 26], stims[:3]) == ([0], [1, 2])
    free = [Trial(f"{n}.csv", t, {"f": np.zeros(len(t))}) for n in range(3)]
    assert scales._short_train_pair(free, [4, 10, 46], stims[:3]) == ([0], [2, 1])


WORKLOOPR = Path(os.environ.get("MUSCLE_FMU_WORKLOOPR_DIR", Path(__file__).resolve().parents[2] / "shared" / "data"
                                / "workloopR"))


@pytest.mark.skipif(not WORKLOOPR.is_dir(), reason=f"no workloopR recordings at {WORKLOOPR}")
@pytest.mark.parametrize("stage", ["buffer", "potentiation"])
def test_a_start_is_repaired_before_a_stage_runs_the_model_for_its_own_start(stage, fmu_path):
    """workloopR's twitch and tetanus as docs/make_workloops.py fits them (gear ratio 2, the lever's
    length imposed, f_pe and l_pe fitted): the scales' start makes the viscosity non-positive at rest
    (a_mc1 41,510 s/m against c_0 6150 N.s/m), which the repair mends; the buffer's and the
    potentiation's starts run the model, and once ran it before the repair and refused the trials."""
    from muscle_fmu.fit import buffer, potentiation
    group = []
    for name in ("twitch", "tetanus"):
        tr = trials.load(WORKLOOPR / f"{name}.csv", {"time": "time_s", "f": "force_N", "stim": "stim",
                                                      "L": "position_m"})
        tr.data["f"], tr.data["L"] = 2.0 * tr.data["f"], tr.data["L"] / 2.0
        tr.length = trials.length_knots(tr.time, tr.data["L"])
        group.append(tr)
    names = {"buffer": buffer.NAMES, "potentiation": potentiation.NAMES}[stage]
    fitted = list(identify.DEFAULT_FITTED) + ["f_pe", "l_pe"] + names
    res = start_only(group, parallel.library_bytes(fmu_path), fitted=fitted, base={"amplitude": 6.6, "a_mc2": 0.0})
    assert math.isfinite(res.cost)
    assert any("start repaired: a_mc1" in w for w in res.verdict.warnings), res.verdict.warnings
    assert res.parameters["c_0"] > abs(res.parameters["a_mc1"] * eq.f_ce(0.0, res.parameters))
