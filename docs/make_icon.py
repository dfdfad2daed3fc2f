"""Draws the FMU's icon, src/muscle_fmu/fmu/model.png (256 x 256): a muscle between two
tendons above the tetanus force it makes. Run by hand when the design changes:
    .venv/bin/python docs/make_icon.py
"""
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from muscle_fmu.model import reference  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "src" / "muscle_fmu" / "fmu" / "model.png"


def main() -> None:
    fig = plt.figure(figsize=(2.56, 2.56), dpi=100)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.axis("off")
    s = np.linspace(-1, 1, 200)
    half = 0.16 * (1 - s ** 2) ** 1.3           # a spindle-shaped belly
    x = 0.5 + 0.34 * s
    ax.fill_between(x, 0.70 - half, 0.70 + half, color="#b5322e")
    for k in range(-2, 3):                      # fibres
        ax.plot(x, 0.70 + 0.55 * k / 2.5 * half, color="#e8a09a", lw=1.2)
    ax.plot([0.04, 0.16], [0.70, 0.70], color="#6b6b6b", lw=5, solid_capstyle="round")
    ax.plot([0.84, 0.96], [0.70, 0.70], color="#6b6b6b", lw=5, solid_capstyle="round")
    tr = reference.simulate({}, 0.6)
    ax.plot(0.08 + 0.84 * tr.time / 0.6, 0.10 + 0.32 * tr["f"] / 0.704, color="#1f4e99", lw=3)
    fig.savefig(OUT, dpi=100, transparent=True)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
