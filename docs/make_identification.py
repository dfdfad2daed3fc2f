"""Fits of the real workloopR recordings for docs/identification.md (run by hand, ~5 min).

    .venv/bin/python docs/make_identification.py

Writes docs/identification/*.png and prints the tables pasted into the page.
"""
from __future__ import annotations

import math
from pathlib import Path

from muscle_fmu.fit import report as fit_report, identify, initial, trials
from muscle_fmu.fmu.build import build

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "workloopR"
OUT = ROOT / "docs" / "identification"
COLUMNS = {"time": "time_s", "f": "force_N", "stim": "stim"}
TWITCHES = ["twitch001", "twitch002", "twitch003", "twitch"]
SHOWN = ["f_max", "c_0", "k_s0", "alpha", "a_c2", "a_mc1", "t_0"]


def fit(names, config, fmu):
    loaded = [trials.load(DATA / f"{n}.csv", COLUMNS) for n in names]
    res = identify.identify(loaded, fmu, config)
    return loaded, res


def row(label, res, k=None):
    ks = [-math.log(res.parameters["alpha"])]
    vals = " | ".join(f"{res.parameters[n]:.4g}" for n in SHOWN if n != "alpha")
    r2 = res.r2 if k is None else [res.r2[k]]
    return f"| {label} | {', '.join(f'{x:.4f}' for x in r2)} | {vals} | {ks[0]:.1f} | {', '.join(res.at_bound) or '-'} |"


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    fmu = build()
    header = "| fit | R2 | " + " | ".join(n for n in SHOWN if n != "alpha") + " | k_rec 1/s | at bound |"
    print(header)
    print("|" + "---|" * (len(SHOWN) + 3))
    fixed_amp = identify.FitConfig(base={"amplitude": 6.6}, progress=False)
    for n in TWITCHES:
        loaded, res = fit([n], fixed_amp, fmu)
        fit_report.plot(res, loaded, OUT / f"{n}_alone.png")
        print(row(f"{n} alone", res))
    loaded, res = fit(TWITCHES, identify.FitConfig(progress=False), fmu)
    fit_report.plot(res, loaded, OUT / "twitch_series.png")
    print(row("series together", res))
    print("series amplitudes:", {k: round(v["amplitude"], 4) for k, v in zip(TWITCHES, res.per_trial)})
    print("series R2:", [round(r, 4) for r in res.r2], "RMSE:", [round(r, 5) for r in res.rmse])
    loaded, res = fit(["tetanus"], fixed_amp, fmu)
    fit_report.plot(res, loaded, OUT / "tetanus_alone.png")
    print(row("tetanus alone", res))
    print("tetanus RMSE:", res.rmse, "seconds", res.seconds)
    compare_fatigue(fmu)


def side_by_side(without, with_, loaded, path):
    """Each trial twice: the paper's model, then with the fatigue extension."""
    panels = []
    for k, tr in enumerate(loaded):
        for label, res in (("paper model", without), ("with fatigue", with_)):
            panels.append((f"{tr.name}, {label}", res.times[k], res.measured[k], res.predicted[k],
                           f"fitted (R2 {res.r2[k]:.3f})"))
    fit_report.plot_traces(panels, path, per_row=2)


def compare_fatigue(fmu):
    """The fits with and without the extension (identify --fatigue), side by side."""
    cases = [("tetanus alone", ["tetanus"], {"amplitude": 6.6}, "range"),
             ("twitch and tetanus", ["twitch", "tetanus"], {}, "range"),
             ("twitch and tetanus, unweighted", ["twitch", "tetanus"], {}, "none"),
             ("twitch series", TWITCHES, {}, "range")]
    print("| fit | trial | R2 paper model | R2 with fatigue | k_sr L/mol | tau_sr s | seconds (without, with) |")
    print("|---|---|---|---|---|---|---|")
    for label, names, base, weights in cases:
        out = []
        for fatigue in (False, True):
            config = identify.FitConfig(base=base, weights=weights, fatigue=fatigue, progress=False)
            loaded, res = fit(names, config, fmu)
            out.append(res)
        without, with_ = out
        if weights == "range":
            side_by_side(without, with_, loaded, OUT / f"fatigue_{label.replace(' ', '_')}.png")
        store = " | ".join(f"{with_.parameters[n]:.4g} +- {with_.stderr[n]:.2g}" for n in initial.FATIGUE)
        for k, tr in enumerate(loaded):
            print(f"| {label} | {tr.name} | {without.r2[k]:.4f} | {with_.r2[k]:.4f} | {store} | "
                  f"{without.seconds:.1f}, {with_.seconds:.1f} |")


if __name__ == "__main__":
    main()
