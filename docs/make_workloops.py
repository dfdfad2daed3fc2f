"""Work loops predicted on workloopR's recordings (issue 25): fit the isometric twitch and
tetanus and one work loop (wl_01: an isometric transducer cannot tell the mechanics,
c_0, k_s0 and a_mc1; a changing length can) with the length imposed at the recorded
lever position, then run the other work-loop recordings (28 Hz sine, 2-6 pulses per
cycle) from their recorded position and stimulus, and compare the net work per cycle,
measured and predicted; wl_04 repeats wl_01 (the muscle's own repeat, 20 min later in the
run order). Run by hand (a few minutes on 2 cores):

    .venv/bin/python docs/make_workloops.py [--activation auto|smooth] [--depression auto|off] [--buffer auto]
        [--slow-buffer auto] [--potentiation auto] [--fit-trials twitch,tetanus,wl_01_4pulse]
        [--refit-loop wl_01_4pulse] [--fatigue auto|store|capacity|off] [--fit-more a_mc2]
        [--per-trial amplitude] [--work-weight 1] [--start LOG] [--warm-start LOG] [--plot PNG]

Prints the table and writes docs/identification/workloops.png (or PNG). --activation is
identify's: the activation stage off (default), on, or kept where the fit asks for it;
--depression auto fits the force depression by identify's rule (fit/depression.py: wl_01 is
stimulated in each of its shortening phases); off (default, the committed figure) holds it
off. Measured with auto: tau_fd goes to its 1 ms bound (no depression the loops can see) and
the net work per cycle moves by at most 0.02 mJ (docs/identification.md). --fatigue is
identify's (auto by default); --fit-more fits names the script otherwise holds (a_mc2);
--per-trial fits names per recording (identify's default for amplitude where only a gate is
recorded), and every loop is then predicted with the first fitted loop's values;
--work-weight is identify's (each fitted loop's net work per stimulated cycle fitted too);
--start LOG runs one local search from the fit printed to LOG, its names fitted; --warm-start
LOG is identify's: the recipe's own fit and that search, the one the significance rule prefers
kept (fit/warm.py).

Units as workloopR's vignettes use them: the files are as recorded through a lever of gear
ratio 2, so the force is doubled and the position halved (fix_GR(GR = 2)). The position is
the lever's (larger is longer, relative): it enters as x_in = -L, the length change being
what matters. Cycles are split at the length's maxima (the start of shortening); the net
work is -integral of F dL over the cycle (the trapezoid on the 10 kHz samples), positive
when the muscle does work. Stimulation: the gate's pulses at a fixed 6.6 V (amplitude not
recorded), as for the other workloopR fits.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "workloopR"
COLUMNS = {"time": "time_s", "f": "force_N", "stim": "stim", "L": "position_m"}
GEAR = 2.0
BASE = {"amplitude": 6.6, "a_mc2": 0.0}
LOOPS = ["wl_01_4pulse", "wl_02_2pulse", "wl_03_6pulse", "wl_04_4pulse", "workloop"]
CYCLE_HZ = 28.0
FITTED_TRIALS = ["twitch", "tetanus", "wl_01_4pulse"]


def load(name: str):
    from muscle_fmu.fit import trials
    tr = trials.load(DATA / f"{name}.csv", COLUMNS)
    tr.data["f"] = tr.data["f"] * GEAR
    tr.data["L"] = tr.data["L"] / GEAR
    tr.length = trials.length_knots(tr.time, tr.data["L"])
    return tr


def cycle_bounds(t: np.ndarray, L: np.ndarray) -> list[tuple[int, int]]:
    """Sample ranges between successive maxima of the length (one per full cycle)."""
    period = 1.0 / CYCLE_HZ
    peaks, k = [], int(np.argmax(L[t < t[0] + period]))
    while t[k] + 0.5 * period < t[-1]:
        w = (t > t[k] + 0.5 * period) & (t < t[k] + 1.5 * period)
        if not w.any():
            break
        idx = np.nonzero(w)[0]
        nxt = int(idx[np.argmax(L[idx])])
        if nxt <= k:
            break
        peaks.append((k, nxt))
        k = nxt
    return peaks


def stimulated(t: np.ndarray, bounds, onsets) -> np.ndarray:
    """Which cycles hold a pulse's onset (the loops' last cycles are passive)."""
    return np.array([any(t[a] <= o < t[b] for o in onsets) for a, b in bounds])


def work(f: np.ndarray, L: np.ndarray, bounds) -> np.ndarray:
    from muscle_fmu.fit.work import net_work
    return net_work(f, L, bounds)


def start_values(path: Path) -> dict[str, float]:
    """The fitted parameters this script printed on its "parameters:" line."""
    import ast
    lines = [ln for ln in path.read_text().splitlines() if ln.startswith("parameters:")]
    if not lines:
        raise SystemExit(f"{path}: expected the output of docs/make_workloops.py with a 'parameters:' line")
    return {k: float(v) for k, v in ast.literal_eval(lines[-1].split(":", 1)[1].strip()).items()}


def predict(native, tr, values: dict) -> tuple[np.ndarray, dict]:
    """(the model's force on the recording's samples with its rest level moved to the
    recording's, the settings it ran with) for the merged parameter values."""
    from muscle_fmu.fit.baseline import rest_level
    from muscle_fmu.fit.trials import first_stimulus, stimulation
    settings, steps = stimulation(tr, values)
    model = native.run(settings, tr.time, steps, length=tr.length)
    s = first_stimulus(tr, settings)
    return model + (rest_level(tr.time, tr.data["f"], s)[0] - model[tr.time < s].mean()), settings


REFIT = ["f_max", "alpha"]      # --refit-loop: the activation's scale and calcium's removal


def refit_loop(joint, loop, fmu, potentiation: str, base: dict[str, float], work_weight: float = 0.0):
    """The joint fit's mechanics and stages held, REFIT (and the potentiation, by its choice)
    fitted on one loop: the isometric pair sets the rest, the loop its own activation."""
    from muscle_fmu.fit import identify
    held = {k: v for k, v in joint.parameters.items() if k not in REFIT}
    config = identify.FitConfig(fitted=list(REFIT), base={**held, **base}, ding=False, progress=False,
                                potentiation=potentiation, work_weight=work_weight)
    return identify.identify([loop], fmu, config)


def first_loop(names: list[str]) -> int | None:
    """Where the first loop is among the fitted recordings (None: no loop)."""
    return next((k for k, n in enumerate(names) if n in LOOPS), None)


def loop_values(res, names: list[str], per_trial: list[str]) -> dict[str, float]:
    """The per-trial values every loop is predicted with: the first fitted loop's (the loops
    are one session, the isometric pair another)."""
    if not per_trial:
        return {}
    k = first_loop(names)
    print(f"per trial ({names[k]}'s values predict the loops):", "; ".join(
        f"{n} " + ", ".join(f"{p} {v[p]:.4g}" for p in per_trial) for n, v in zip(names, res.per_trial)))
    return {p: float(res.per_trial[k][p]) for p in per_trial}


def main() -> None:
    import argparse
    ap = argparse.ArgumentParser(description="workloopR's loops predicted from a fit of twitch, tetanus and wl_01")
    ap.add_argument("--activation", default="off", choices=["off", "on", "auto", "smooth"], help="identify's --activation")
    ap.add_argument("--depression", default="off", choices=["auto", "off"],
                    help="the force depression: off (the committed figure), or fitted by identify's rule (auto)")
    ap.add_argument("--buffer", default="off", choices=["off", "on", "auto"], help="identify's --buffer")
    ap.add_argument("--slow-buffer", default="off", choices=["off", "on", "auto"], help="identify's --slow-buffer")
    ap.add_argument("--fatigue", default="auto", choices=["auto", "store", "capacity", "off"],
                    help="identify's --fatigue (off: no fatigue mechanism)")
    ap.add_argument("--potentiation", default="off", choices=["off", "on", "auto"], help="identify's --potentiation")
    ap.add_argument("--fit-trials", default=",".join(FITTED_TRIALS),
                    help=f"the recordings fitted, comma-separated (default {','.join(FITTED_TRIALS)})")
    ap.add_argument("--refit-loop", metavar="RECORDING",
                    help="after the joint fit, fit f_max and alpha again on this loop alone with every other "
                    "parameter held, the --potentiation choice made there instead of in the joint fit")
    ap.add_argument("--fit-more", default="",
                    help="more parameters fitted, comma-separated (e.g. a_mc2, held at 0 otherwise)")
    ap.add_argument("--per-trial", default="",
                    help="identify's --per-trial (e.g. amplitude: not recorded); every loop is predicted "
                    "with the values of the first loop fitted, the session the loops were recorded in")
    ap.add_argument("--work-weight", type=float, default=0.0,
                    help="identify's --work-weight: each stimulated cycle's net work fitted beside the force")
    ap.add_argument("--start", type=Path, metavar="LOG",
                    help="one local search from the fit this script printed to LOG, every parameter of its "
                    "'parameters:' line fitted and nothing else chosen (the extension options are not used: "
                    "the start's names are the form)")
    ap.add_argument("--warm-start", type=Path, metavar="LOG",
                    help="identify's --warm-start from the fit this script printed to LOG: the recipe's own fit, "
                    "one local search from LOG's in LOG's form, the one the significance rule prefers kept")
    ap.add_argument("--plot", default=str(ROOT / "docs" / "identification" / "workloops.png"), help="the figure")
    args = ap.parse_args()
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from muscle_fmu.fit import depression, identify, warm
    from muscle_fmu.fit.trials import pulse_onsets
    from muscle_fmu.fmu.build import build
    from muscle_fmu.fmu.native import NativeModel
    fmu = build()
    names = [n for n in args.fit_trials.split(",") if n]
    if args.refit_loop and not (DATA / f"{args.refit_loop}.csv").exists():
        ap.error(f"--refit-loop {args.refit_loop}: expected a recording of {DATA} (e.g. wl_01_4pulse)")
    unknown = [n for n in names if not (DATA / f"{n}.csv").exists()]
    if unknown or not names:
        ap.error(f"--fit-trials {args.fit_trials}: expected recordings of {DATA} (e.g. {','.join(FITTED_TRIALS)})")
    per_trial = [n for n in args.per_trial.split(",") if n]
    if args.warm_start and (args.start or args.refit_loop):
        ap.error("--warm-start: expected without --start and --refit-loop")
    if args.start and (args.refit_loop or per_trial or args.fit_more):
        ap.error("--start: expected without --refit-loop, --per-trial and --fit-more (the start's names are fitted)")
    if per_trial and first_loop(names) is None:
        ap.error(f"--per-trial {args.per_trial}: expected a loop among --fit-trials {args.fit_trials} "
                 f"(its values predict the loops)")
    fit_set = [load(n) for n in names]
    fitted = list(identify.DEFAULT_FITTED) + ["f_pe", "l_pe"]     # the loops are mostly passive force
    if args.depression == "auto":       # wl_01 is stimulated in each of its shortening phases
        more, notes = depression.choose(fit_set, BASE)
        fitted += more
        print("\n".join(notes))
    joint_potentiation = "off" if args.refit_loop else args.potentiation
    fitted += [n for n in args.fit_more.split(",") if n and n not in fitted]
    base = {k: v for k, v in BASE.items() if k not in per_trial and k not in fitted}   # what is fitted wins
    config = identify.FitConfig(fitted=fitted, per_trial=per_trial, base=base,
                                fatigue=None if args.fatigue == "off" else args.fatigue, ding=False, progress=False,
                                activation=args.activation, buffer=args.buffer, slow_buffer=args.slow_buffer,
                                potentiation=joint_potentiation, work_weight=args.work_weight)
    if args.warm_start:
        values = start_values(args.warm_start)
        config.warm = warm.Start(str(args.warm_start), values, list(values))
    if args.start:
        start = start_values(args.start)
        base = {k: v for k, v in BASE.items() if k not in start}
        config = identify.FitConfig(fitted=list(start), base=base, start=start, starts=0, screen=0, ding=False,
                                    progress=False, work_weight=args.work_weight)
        print(f"from {args.start}: one local search, {', '.join(start)} fitted")
    res = identify.identify(fit_set, fmu, config)
    print(f"fit R2 ({', '.join(names)}):", ", ".join(f"{r:.4f}" for r in res.r2))
    if args.refit_loop:
        res = refit_loop(res, load(args.refit_loop), fmu, args.potentiation, base, args.work_weight)
        print(f"refit on {args.refit_loop} ({', '.join(REFIT)} with the rest held): R2 {res.r2[0]:.4f}")
    if res.activation:
        print(res.activation.text())
    if res.buffer:
        print(res.buffer.text())
    if res.slow_buffer:
        print(res.slow_buffer.text())
    if res.potentiation:
        print(res.potentiation.text())
    if res.warm:
        print(res.warm.text())
    print(f"cost: {res.cost:.6g} (the fit's summed squared residual, force and work)")
    print("parameters:", {n: float(f"{res.parameters[n]:.6g}") for n in res.fitted if n in res.parameters})
    session = loop_values(res, names, per_trial)
    native = NativeModel(fmu)
    rows, measured_works = [], {}
    fig, axes = plt.subplots(1, len(LOOPS), figsize=(3.0 * len(LOOPS), 3.2), squeeze=False)
    for ax, name in zip(axes[0], LOOPS):
        tr = load(name)
        model, settings = predict(native, tr, {**res.parameters, **base, **tr.settings, **session})
        bounds = cycle_bounds(tr.time, tr.data["L"])
        wm, wp = work(tr.data["f"], tr.data["L"], bounds), work(model, tr.data["L"], bounds)
        measured_works[name] = wm
        rows.append((name, wm, wp, stimulated(tr.time, bounds, pulse_onsets(tr, settings))))
        for k, (a, b) in enumerate(bounds):
            ax.plot(1e3 * tr.data["L"][a:b], tr.data["f"][a:b], color="0.3", lw=0.8,
                    label="measured" if k == 0 else None)
            ax.plot(1e3 * tr.data["L"][a:b], model[a:b], color="C3", lw=0.8, label="predicted" if k == 0 else None)
        ax.set_title(name, fontsize=8)
        ax.set_xlabel("length [mm] (lever, /2)")
    axes[0][0].set_ylabel("force [N] (x2)")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    out = Path(args.plot)
    fig.savefig(out, dpi=110)
    print("| recording | cycles | measured net work per cycle [mJ] | predicted [mJ] | mean error [mJ] | "
          "mean error, stimulated cycles [mJ] | stimulated cycles within 0.45 mJ |")
    print("|---|---|---|---|---|---|---|")
    for name, wm, wp, on in rows:
        err = 1e3 * (wp - wm)
        print(f"| {name} | {len(wm)} | {' '.join(f'{1e3 * w:.3f}' for w in wm)} | "
              f"{' '.join(f'{1e3 * w:.3f}' for w in wp)} | {np.mean(err):+.3f} | {np.mean(err[on]):+.3f} | "
              f"{int(np.sum(np.abs(err[on]) <= 0.45))} of {int(on.sum())} |")
    a, b = measured_works["wl_01_4pulse"], measured_works["wl_04_4pulse"]
    n = min(len(a), len(b))
    print(f"repeat wl_04 - wl_01 (measured, per cycle) [mJ]: {' '.join(f'{1e3 * d:+.3f}' for d in b[:n] - a[:n])}")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
