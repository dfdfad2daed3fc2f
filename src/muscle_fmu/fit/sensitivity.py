"""`muscle-fmu sensitivity`: normalised local sensitivities of the force trace.

S_p = RMS over the trace of df/d(ln p), divided by f_max, by central
differences (p * exp(+-0.01)) through the FMU's native library. alpha is
taken through the rate it sets, k_rec = -ln(alpha) (d/d ln k_rec): a 1 %
change of alpha itself moves k_rec by 0.014 % only. Parameters that are 0
(k_p0 by default) have no logarithmic sensitivity and are listed as such.
"""
from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from muscle_fmu import files  # noqa: E402
from muscle_fmu.model import protocols  # noqa: E402
from muscle_fmu.fmu.native import NativeModel  # noqa: E402
from muscle_fmu.model.variables import PARAMETERS  # noqa: E402

DEFAULT_PROTOCOLS = ("tetanus", "incomplete_tetanus")
DELTA = 0.01
DT = 5e-4
# the stimulus timing and load are the experiment, not the muscle
SKIP = {"k_l", "pulse_width", "train_start", "train_duration"}


def _trace(native, proto, extra):
    times = np.arange(1, int(round(proto.stop_time / DT)) + 1) * DT
    return native.run({**proto.settings, **extra}, times, proto.v_ext)


def compute(fmu, names) -> list[tuple[str, float | None]]:
    """[(parameter, S_p or None when p = 0)], largest first."""
    native = NativeModel(fmu)
    try:
        protos = [protocols.get(n) for n in names]
        out = []
        for var in PARAMETERS:
            if var.name in SKIP:
                continue
            s = [_one(native, pr, var.name) for pr in protos]
            out.append((var.name, None if s[0] is None else float(np.sqrt(np.mean(np.square(s))))))
    finally:
        native.close()
    return sorted(out, key=lambda r: -1.0 if r[1] is None else r[1], reverse=True)


def _perturbed(p, name, sign):
    if name == "alpha":     # alpha acts through k_rec = -ln(alpha): perturb k_rec by 1 %
        return p["alpha"] ** math.exp(sign * DELTA)
    return p[name] * math.exp(sign * DELTA)


def _one(native, proto, name):
    p = proto.params()
    # no scale, no store to refill, or no capacity for the gain to act on (g_fc's range also ends at 1)
    if p[name] == 0.0 or (name == "tau_sr" and p["k_sr"] == 0.0) or (name == "g_fc" and p["k_fc"] == 0.0):
        return None
    up, down = (_trace(native, proto, {name: _perturbed(p, name, s)}) for s in (1, -1))
    return float(np.sqrt(np.mean(((up - down) / (2 * DELTA)) ** 2)) / p["f_max"])


def format_table(ranked, names) -> str:
    lines = [f"normalised sensitivity of f (RMS of df/dln p / f_max) over {', '.join(names)}:"]
    for name, s in ranked:
        label = "alpha (as k_rec)" if name == "alpha" else name
        undefined = "not defined (fatigue extension off)" if name in ("tau_sr", "g_fc") else "not defined (value 0)"
        lines.append(f"  {label:16s} {undefined if s is None else f'{s:.3g}'}")
    return "\n".join(lines)


def plot(ranked, names, path) -> None:
    rows = [(n, s) for n, s in ranked if s is not None]
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.bar([n for n, _ in rows], [max(s, 1e-12) for _, s in rows], color="C0")
    ax.set_yscale("log")
    ax.set_ylabel("RMS(df/dln p) / f_max")
    ax.set_title(f"local sensitivity of the force ({', '.join(names)})", fontsize=9)
    ax.tick_params(axis="x", rotation=60)
    fig.tight_layout()
    files.save_figure(fig, path)
