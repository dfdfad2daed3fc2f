"""The rat gastrocnemius at imposed lengths (issues 25, 33): per rat of ../shared/data/rat_gm,
fit the quick-release, step-ramp and isometric trials (QR + SR + ISOM) with the one command a
user runs, from scratch,

    muscle-fmu identify RAT/QR/*.csv RAT/SR/*.csv RAT/ISOM/*.csv \
        --columns "time=Time [s],L=Lmtc [m],stim=STIM [ ],f=fGM [N]" --set amplitude=6.6 --out RAT.json

predict every stretch-shortening cycle (SSC), and report the RMSD as a percentage of the
maximal isometric force on the anchor's interval, beside the data authors' Hill-type model.
Run by hand (about 40 s a rat on 2 cores):

    .venv/bin/python docs/make_rat_gm.py [GMe1 GMe2] [--out DIR] [-- identify's options]
    .venv/bin/python docs/make_rat_gm.py GMe1 GMe2 --from DIR   # table, figure (the fits as they are)
    .venv/bin/python docs/make_rat_gm.py --ssc-every 4 --out DIR  # every 4th SSC trial fitted too, the rest predicted

The SSC cell also gives the mean without the trials where the muscle did not answer a burst
(fit/responses.py; GMe1 SSC PB02_2's third), which the anchor's figure keeps.
Writes DIR/<rat>.json (identify's), DIR/<rat>_summary.json (parameters, RMSD per trial),
DIR/table.md and the figure beside DIR, DIR/../rat_ssc.png (DIR defaults to
docs/identification/rat_gm).

The interval and the scale are the anchor's (its analysis `analysis/model-pred`, in the
data's source repository): from the first pulse's onset to the end of the last pulse, plus
0.1 s for ISOM (for SSC, to the end of the last burst's last pulse, without a tail), as a
percentage of the fitted model's maximal isometric force. The anchor's is its Hill model's
F_CE^max; ours is the model's own: the largest active force (peak less rest) of a 0.5 s,
100 Hz isometric tetanus over muscle lengths 35-55 mm. Beside it, the percentage of the
measured maximum (the largest active force of the rat's ISOM trials). Nerve stimulation has
no recorded voltage: every pulse is taken at a fixed 6.6 V (supramaximal for the model's
threshold of 3.4 V), as the workloopR and frog trials are.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from muscle_fmu.fit.responses import bursts   # pulses closer than its BURST_GAP make a burst

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "rat_gm"
COLUMNS = {"time": "Time [s]", "L": "Lmtc [m]", "stim": "STIM [ ]", "f": "fGM [N]"}
BASE = {"amplitude": 6.6}             # the command's --set: the nerve's pulses have no recorded voltage
ANCHOR = {"QR": 3.4, "SR": 2.5, "ISOM": 4.8, "SSC": 4.9}          # % of maximal isometric force, 3 rats
ANCHOR_SSC = {"GMe1": 5.4, "GMe2": 4.2}
TAIL = 0.1   # s after the last pulse (ISOM)


def trials(rat: str, kind: str):
    from muscle_fmu.fit import trials as tr
    return [tr.load(p, COLUMNS) for p in sorted((DATA / rat / kind).glob("*.csv"))]


def onsets_of(trial) -> list[float]:
    """The times the trial's pulses begin (its stimulation's non-zero steps), in order."""
    return sorted(a for a, v in trial.v_ext_steps if v != 0.0)


def interval(trial, kind: str, t: np.ndarray) -> np.ndarray:
    """The anchor's RMSD interval on the times t: first onset to the last pulse's end (+ TAIL for ISOM)."""
    onsets = onsets_of(trial)
    ends = [a for a, v in trial.v_ext_steps if v == 0.0 and a > min(onsets)]
    end = max(ends) + (TAIL if kind == "ISOM" else 0.0)
    return (t >= min(onsets)) & (t <= end)


def max_isometric(isom) -> float:
    """The measured maximal isometric force: the largest active force of the ISOM trials."""
    from muscle_fmu.fit.lengths import per_trial
    return max(per_trial(tr, BASE)[2] for tr in isom)


ISO_LENGTHS = np.arange(0.035, 0.0551, 0.00025)   # m: the model's maximal isometric force is sought here


def model_max_isometric(parameters: dict, held: dict, fmu) -> tuple[float, float]:
    """(force [N], length [m]): the fitted model's largest active force (peak less rest) in a
    0.5 s, 100 Hz isometric tetanus of 5 ms pulses at 6.6 V, over ISO_LENGTHS; `held`: the
    settings the fit held (BASE less its fitted names)."""
    from muscle_fmu.fit.trials import pulse_steps
    from muscle_fmu.fmu.native import NativeModel
    t = np.arange(0.0, 1.0, 5e-4)
    steps = pulse_steps([(0.2 + 0.01 * k, 0.005) for k in range(50)], BASE["amplitude"])
    settings = {**parameters, **held, "amplitude": 0.0, "mechanics": 1.0}
    model = NativeModel(fmu)
    try:
        active = []
        for L in ISO_LENGTHS:
            f = model.run(settings, t, steps, length=(np.array([0.0, 1.0]), np.array([-L, -L])))
            active.append(float(f.max() - f[t < 0.2][-1]))
    finally:
        model.close()
    k = int(np.argmax(active))
    return active[k], float(ISO_LENGTHS[k])


def rmsd(pred, kind: str, fmax: float) -> float:
    """RMSD [% of fmax] on the anchor's interval."""
    w = interval(pred.trial, kind, pred.time)
    return 100.0 * float(np.sqrt(np.mean((pred.predicted[w] - pred.measured[w]) ** 2))) / fmax


def ripple(pred, kind: str) -> float:
    """The issue's ripple: the predicted force's RMS above fit/ripple.RIPPLE_HZ over the
    measured's, on the anchor's interval (identify's --activation smooth takes the median
    pulse period of the trains' plateaus instead: fit/ripple.py)."""
    from muscle_fmu.fit.ripple import high_passed
    w = interval(pred.trial, kind, pred.time)
    hp = [high_passed(pred.time, y)[w] for y in (pred.predicted, pred.measured)]
    return float(np.sqrt(np.mean(hp[0] ** 2)) / max(np.sqrt(np.mean(hp[1] ** 2)), 1e-300))


def burst_ratios(pred) -> list[float]:
    """Per burst (responses.bursts), the measured peak over the predicted peak,
    each less the force before the burst, from its first onset to the next burst (or +0.2 s)."""
    onsets = onsets_of(pred.trial)
    starts = [burst[0] for burst in bursts(onsets)]
    ends = starts[1:] + [onsets[-1] + 0.2]
    out = []
    for a, b in zip(starts, ends):
        w, before = (pred.time >= a) & (pred.time < b), (pred.time < a) & (pred.time >= a - 0.02)
        if not w.any() or not before.any():
            continue
        meas = pred.measured[w].max() - pred.measured[before].mean()
        model = pred.predicted[w].max() - pred.predicted[before].mean()
        out.append(float(meas / model) if model > 0.0 else float("nan"))
    return out


def relaxation(pred) -> tuple[int, float, float]:
    """(pulses, measured, predicted [ms]): an isometric train's relaxation, from the force's peak
    to half its active force (peak less the force before the first pulse); the misfit the calcium
    buffer is for (docs/identification.md, "The calcium buffer")."""
    onsets = onsets_of(pred.trial)
    before = pred.time < onsets[0]

    def half(force):
        k = int(np.argmax(force))
        level = 0.5 * (force[k] + force[before].mean())
        return 1e3 * (pred.time[k + int(np.argmax(force[k:] < level))] - pred.time[k])
    return len(onsets), half(pred.measured), half(pred.predicted)


def rest_misfit(pred) -> float:
    """The RMS of predicted less measured force [N] where the muscle rests (lengths.rest_windows:
    from 0.1 s after a burst to the next): an SSC's passive stretches, the drag's measure."""
    from muscle_fmu.fit import lengths
    w = np.zeros(len(pred.time), dtype=bool)
    for a, b in lengths.rest_windows(pred.trial, BASE):
        w |= (pred.time > a) & (pred.time < b)
    return float(np.sqrt(np.mean((pred.predicted[w] - pred.measured[w]) ** 2))) if w.any() else float("nan")


def ssc_fitted(rat: str, every: int) -> list[Path]:
    """With --ssc-every K, every K-th SSC trial (sorted by name) joins the fitted set; the
    others are predicted (0: none, the SSC trials are all predicted)."""
    return sorted((DATA / rat / "SSC").glob("*.csv"))[::every] if every > 0 else []


def identify_command(rat: str, out: Path, extra: list[str], every: int = 0) -> list[str]:
    """The one command, as a user types it (less the program's name)."""
    paths = [str(p) for k in ("QR", "SR", "ISOM") for p in sorted((DATA / rat / k).glob("*.csv"))]
    paths += [str(p) for p in ssc_fitted(rat, every)]
    columns = ",".join(f"{k}={v}" for k, v in COLUMNS.items())
    return ["identify", *paths, "--columns", columns, "--set", f"amplitude={BASE['amplitude']}",
            "--out", str(out), "--quiet", *extra]


def run(rat: str, out: Path, fmu, extra: list[str], earlier: Path | None = None, every: int = 0) -> dict:
    """Fit (the one command) and predict one rat; with `earlier` (a folder of this script's
    outputs) the fit is read from there and only the predictions run. every > 0: every
    every-th SSC trial is fitted too, and the SSC figures are the other trials' (held out)."""
    from muscle_fmu import cli
    from muscle_fmu.fit import param_files, predict
    kinds = {k: trials(rat, k) for k in ("QR", "SR", "ISOM", "SSC")}
    fit_json = (earlier or out) / f"{rat}.json"
    if earlier is None:
        out.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        code = cli.main(identify_command(rat, fit_json, ["--fmu", str(fmu), *extra], every))
        fit_seconds = time.perf_counter() - t0
        if code not in (0, 3):      # 3: a trial the model does not follow; the fit is written and judged here
            raise SystemExit(f"identify exited with {code}")
    else:
        fit_seconds = json.loads((earlier / f"{rat}_summary.json").read_text())["fit_seconds"]
    doc = json.loads(fit_json.read_text())
    parameters = param_files.read(fit_json)
    held = dict(BASE)
    measured_max = max_isometric(kinds["ISOM"])
    fmax, fmax_length = model_max_isometric(parameters, held, fmu)
    in_fit = {p.stem for p in ssc_fitted(rat, every)}
    kinds["SSC"] = [tr for tr in kinds["SSC"] if tr.name not in in_fit]      # predicted: held out of the fit
    rows = {}
    for kind, group in kinds.items():
        preds = predict.predict(parameters, group, fmu, held, baseline="rest")
        rows[kind] = {"rmsd": [rmsd(p, kind, fmax) for p in preds],
                      "rmsd_measured": [rmsd(p, kind, measured_max) for p in preds],
                      "r2": [p.r2 for p in preds], "names": [p.trial.name for p in preds]}
        if kind == "SSC":
            rows[kind]["preds"] = preds
            rows[kind]["ripple"] = [ripple(p, kind) for p in preds]
            rows[kind]["bursts"] = [burst_ratios(p) for p in preds]
            rows[kind]["rest"] = [rest_misfit(p) for p in preds]
            rows[kind]["unanswered"] = [p.trial.name for p in preds if p.unanswered]   # responses.py
        if kind == "ISOM":
            rows[kind]["relaxation"] = [relaxation(p) for p in preds]
    summary = {"rat": rat, "command": "muscle-fmu " + " ".join(identify_command(rat, Path(f"{rat}.json"), extra, every)),
               "ssc_in_fit": sorted(in_fit),
               "fit_seconds": fit_seconds, "model_runs": doc["model_runs"], "f_iso_max": fmax,
               "f_iso_max_length": fmax_length, "f_iso_max_measured": measured_max,
               "parameters": parameters, "stderr": doc["standard_error"], "fitted": doc["fitted"],
               "weights": doc["weighting"], "base": held, "chosen": [w for w in doc["warnings"]
                                                                    if w.startswith(("chosen", "held"))],
               "rmsd_mean": {k: float(np.mean(v["rmsd"])) for k, v in rows.items()},
               "rmsd_measured_mean": {k: float(np.mean(v["rmsd_measured"])) for k, v in rows.items()},
               "per_trial": {k: dict(zip(v["names"], v["rmsd"])) for k, v in rows.items()},
               "ssc_ripple": dict(zip(rows["SSC"]["names"], rows["SSC"]["ripple"])),
               "ssc_bursts": dict(zip(rows["SSC"]["names"], rows["SSC"]["bursts"])),
               "ssc_rest": dict(zip(rows["SSC"]["names"], rows["SSC"]["rest"])),
               "ssc_unanswered": rows["SSC"]["unanswered"],
               "isom_relaxation": dict(zip(rows["ISOM"]["names"], rows["ISOM"]["relaxation"]))}
    if earlier is None:
        (out / f"{rat}_summary.json").write_text(json.dumps(summary, indent=1, default=float))
    summary["ssc_preds"] = rows["SSC"]["preds"]
    return summary


def table(summaries: list[dict]) -> str:
    lines = ["| rat | trials | QR | SR | ISOM | SSC (predicted) | SSC, % of the measured maximum | "
             "maximal isometric force: fitted / measured | SSC ripple, predicted / measured (median) | "
             "SSC per-burst measured / predicted peak, median by burst (1st, 2nd, 3rd) | "
             "SSC at rest: RMS predicted - measured (median) | "
             "ISOM relaxation, 10 over 4 pulses: measured / fitted | fit time |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in summaries:
        m, n = s["rmsd_mean"], s["rmsd_measured_mean"]
        counts = "/".join(str(len(s["per_trial"][k])) for k in ("QR", "SR", "ISOM", "SSC"))
        if s.get("ssc_in_fit"):
            counts += f" (+{len(s['ssc_in_fit'])} SSC fitted)"
        lines.append(f"| {s['rat']} (this model) | {counts} | {m['QR']:.2f} | {m['SR']:.2f} | {m['ISOM']:.2f} | "
                     f"**{m['SSC']:.2f}**{_answered_text(s)} | {n['SSC']:.2f} | {s['f_iso_max']:.2f} / {s['f_iso_max_measured']:.2f} N | "
                     f"{np.median(list(s['ssc_ripple'].values())):.2f} | {_bursts_text(s['ssc_bursts'])} | "
                     f"{_rest_text(s)} | {_relaxation_text(s)} | {s['fit_seconds']:.0f} s |")
        lines.append(f"| {s['rat']} (Hill-type, anchor) | | | | | {ANCHOR_SSC.get(s['rat'], float('nan')):.1f} | | | | | | | |")
    lines.append(f"| 3 rats (Hill-type, anchor) | | {ANCHOR['QR']} | {ANCHOR['SR']} | {ANCHOR['ISOM']} | "
                 f"{ANCHOR['SSC']} | | | | | | | |")
    return "\n".join(lines)


def _answered_text(summary: dict) -> str:
    """The SSC mean without the trials with a burst the muscle did not answer (responses.py:
    the stimulus channel marks it, the force stays at rest), which no model predicts; the
    anchor's figure keeps them, so the headline does too."""
    skip = summary.get("ssc_unanswered") or []        # summaries written before the column have none
    rest = [v for k, v in summary["per_trial"]["SSC"].items() if k not in skip]
    names = ", ".join(n.split("_SSC_")[-1].removesuffix("_OR") for n in skip)
    return f" ({np.mean(rest):.2f} without {names}: a burst not answered)" if skip else ""


def _rest_text(summary: dict) -> str:
    rest = summary.get("ssc_rest")          # summaries written before the column have none
    return f"{1e3 * np.nanmedian(list(rest.values())):.0f} mN" if rest else ""


def _relaxation_text(summary: dict) -> str:
    """The median relaxation after 10 pulses over the median after 4, measured / fitted."""
    rows = list((summary.get("isom_relaxation") or {}).values())   # summaries written before have none
    by = {n: [r[1:] for r in rows if r[0] == n] for n in (4, 10)}
    if not (by[4] and by[10]):
        return ""
    (m4, p4), (m10, p10) = np.median(by[4], axis=0), np.median(by[10], axis=0)
    return f"{m10 / m4:.2f} / {p10 / p4:.2f}"


def _bursts_text(bursts: dict) -> str:
    """The median of measured / predicted peak over the trials, for each burst index."""
    by_index = {}
    for ratios in bursts.values():
        for k, r in enumerate(ratios):
            by_index.setdefault(k, []).append(r)
    return ", ".join(f"{np.nanmedian(by_index[k]):.3f}" for k in sorted(by_index) if k < 3)


def figure(summaries: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(summaries), 2, figsize=(10, 3.2 * len(summaries)), squeeze=False)
    for row, s in zip(axes, summaries):
        preds = sorted(s["ssc_preds"], key=lambda p: s["per_trial"]["SSC"][p.trial.name])
        for ax, p in zip(row, (preds[len(preds) // 2], preds[-1])):
            ax.plot(p.time, p.measured, color="0.3", lw=1, label="measured")
            ax.plot(p.time, p.predicted, color="C3", lw=1, label="predicted")
            w = interval(p.trial, "SSC", p.time)
            ax.set_xlim(p.time[w][0] - 0.1, p.time[w][-1] + 0.1)
            ax.set_title(f"{p.trial.name}: RMSD {s['per_trial']['SSC'][p.trial.name]:.1f} % "
                         f"(median and worst of {len(preds)})", fontsize=8)
            ax.set_xlabel("time [s]")
            ax.set_ylabel("force [N]")
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description="the rat fits with the one command; after --, identify's options")
    ap.add_argument("rats", nargs="*", default=["GMe1", "GMe2"])
    ap.add_argument("--from", dest="earlier", help="a folder of earlier outputs: predict from their fits")
    ap.add_argument("--ssc-every", type=int, default=0, help="fit every K-th SSC trial too (by name) and predict "
                    "the others (default 0: the SSC trials are all predicted)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "identification" / "rat_gm"),
                    help="the fits, summaries and table.md; the figure goes beside it (its parent)")
    args, extra = ap.parse_known_args()
    extra = [a for a in extra if a != "--"]
    from muscle_fmu.fmu.build import build
    fmu = build()
    earlier = Path(args.earlier) if args.earlier else None
    summaries = [run(rat, Path(args.out), fmu, extra, earlier, args.ssc_every) for rat in args.rats]
    print(table(summaries))
    (Path(args.out) / "table.md").write_text(table(summaries) + "\n")
    figure(summaries, Path(args.out).parent / "rat_ssc.png")   # docs/identification/ by default


if __name__ == "__main__":
    main()
