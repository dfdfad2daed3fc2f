"""What the rat isometric trials say about force and length (issue 25, "force-length, as
the data demand"): per trial of ../shared/data/rat_gm/*/ISOM the imposed muscle-tendon
length, the passive force before the first pulse, the peak active force (peak less
passive) and the pulse count; per rat and pulse count, how the active peak grows with
length, and how the passive force does. Run by hand:

    .venv/bin/python docs/make_force_length.py

Writes docs/identification/rat_force_length.png and prints the table.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "rat_gm"
OUT = ROOT / "docs" / "identification" / "rat_force_length.png"
STIM_HIGH = 4.0     # V on the stimulator monitor: a pulse is marked
PASSIVE_WINDOW = 0.1  # s before the first pulse


def trial(path: Path) -> dict:
    d = np.loadtxt(path, delimiter=",", skiprows=1)
    t, length, stim, f = d[:, 0], d[:, 1], d[:, 2], d[:, 3]
    high = stim > STIM_HIGH
    onsets = t[1:][high[1:] & ~high[:-1]]
    first = float(onsets[0])
    before = (t >= first - PASSIVE_WINDOW) & (t < first)
    passive = float(f[before].mean())
    return dict(name=path.stem, length=1e3 * float(length[before].mean()), pulses=len(onsets),
                passive=passive, active=float(f.max()) - passive)


def main() -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from muscle_fmu import files
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.4))
    print("| rat | pulses | length mm | passive N | active peak N |")
    print("|---|---|---|---|---|")
    for k, rat in enumerate(sorted(p.name for p in DATA.iterdir() if (p / "ISOM").is_dir())):
        rows = sorted((trial(p) for p in sorted((DATA / rat / "ISOM").glob("*.csv"))),
                      key=lambda r: (r["pulses"], r["length"]))
        for r in rows:
            print(f"| {rat} | {r['pulses']} | {r['length']:.2f} | {r['passive']:.3f} | {r['active']:.2f} |")
        for n, marker in zip(sorted({r["pulses"] for r in rows}), "o^s"):
            sel = [r for r in rows if r["pulses"] == n]
            a.plot([r["length"] for r in sel], [r["active"] for r in sel], marker=marker, color=f"C{k}",
                   label=f"{rat}, {n} pulses")
        b.plot([r["length"] for r in rows], [r["passive"] for r in rows], "o", color=f"C{k}", label=rat)
    a.set_xlabel("muscle-tendon length [mm]")
    a.set_ylabel("peak active force [N]")
    a.legend(fontsize=7)
    b.set_xlabel("muscle-tendon length [mm]")
    b.set_ylabel("passive force before the train [N]")
    b.legend(fontsize=7)
    fig.tight_layout()
    files.save_figure(fig, OUT)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
