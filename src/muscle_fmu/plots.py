"""Figures: the three stages of one trace, and overlays of several traces."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")   # files only; no screen needed
import matplotlib.pyplot as plt  # noqa: E402

from muscle_fmu import files  # noqa: E402
from muscle_fmu.model.traces import Trace  # noqa: E402

STAGES = [  # (column, scale, axis label) per panel
    [("v", 1.0, "v [V]"), ("i", 1e3, "i [mA]")],
    [("q_c", 1e6, "q_c [uC]"), ("Ca", 1.0, "Ca [mol/L]")],
    [("f", 1.0, "f [N]"), ("x", 1e3, "x [mm]")],
]
# the stages' states of the extensions, with their values at rest
EXTENSIONS = [("sr", 1.0, "SR store sr [1]", 1.0), ("fc", 1.0, "force capacity fc [1]", 1.0),
              ("buf", 1.0, "calcium buffer, bound fraction buf [1]", 0.0)]


def _acting(trace: Trace) -> list:
    """Panels of two (an axis each side) with the extensions' states that move from rest."""
    moving = [c[:3] for c in EXTENSIONS if c[0] in trace.data and (trace[c[0]] != c[3]).any()]
    return [moving[k:k + 2] for k in range(0, len(moving), 2)]


def plot_stages(trace: Trace, path, title: str = "") -> None:
    panels = STAGES + _acting(trace)
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 8 * len(panels) / 3), sharex=True)
    for ax, panel in zip(axes, panels):
        sides = (ax, ax.twinx()) if len(panel) > 1 else (ax,)
        for a, (col, scale, label), color in zip(sides, panel, ("C0", "C3")):
            a.plot(trace.time, trace[col] * scale, color=color, lw=1)
            a.set_ylabel(label, color=color)
    axes[0].set_title(title or "electrical / physiological / mechanical stage")
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    files.save_figure(fig, path)


def plot_overlay(curves: dict[str, Trace], path, column: str = "f", title: str = "") -> None:
    """Several traces of one column on one axis (e.g. FMU vs reference)."""
    fig, ax = plt.subplots(figsize=(8, 4))
    for k, (label, tr) in enumerate(curves.items()):
        ax.plot(tr.time, tr[column], lw=1.5 if k == 0 else 1, ls="-" if k == 0 else "--", label=label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(column)
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    files.save_figure(fig, path)
