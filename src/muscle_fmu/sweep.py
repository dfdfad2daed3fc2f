"""`muscle-fmu sweep`: one protocol over a grid and/or random samples of settings.

Every run goes through the batch library on a local process pool or a Dask cluster
(parallel.Pool). One CSV row per run: the swept settings, then figures of the force
over the train as the muscle sees it (the window [train_start, train_start +
train_duration] delayed by t_0):

    peak_force      max f over the run [N]
    time_of_peak    when it is reached [s]
    force_at_end    f at the end of the window [N]
    mean_force      mean f over the window [N]
    ripple          (max - min)/(max + min) of f over the window's last pulse period:
                    the relative half-amplitude, 0 for a fused tetanus

A run the model refuses (an invalid combination) keeps its row, with the error, and the
sweep goes on. Specs are checked before anything runs; the CSV is written whole or not at all.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from muscle_fmu import files
from muscle_fmu import parallel
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.params import parse_number, resolve
from muscle_fmu.model.variables import BY_NAME, SETTABLE

METRICS = ("peak_force", "time_of_peak", "force_at_end", "mean_force", "ripple")
DT_OUT = 1e-4          # s: sampling of the force for the figures
CHUNK = 50             # runs per task: large enough that a task's overhead is small


@dataclass
class Spec:
    grids: list[tuple[str, np.ndarray]] = field(default_factory=list)
    random: list[tuple[str, float, float]] = field(default_factory=list)
    samples: int = 0
    seed: int = 0

    @property
    def names(self) -> list[str]:
        return [n for n, _ in self.grids] + [n for n, _, _ in self.random]


def _name(name: str, option: str) -> str:
    if name not in SETTABLE:
        raise ModelError(f"{option} {name}: unknown parameter or input; expected one of {', '.join(SETTABLE)}")
    return name


def parse_grid(spec: str) -> tuple[str, np.ndarray]:
    """NAME=LO:HI:N -> N evenly spaced values from LO to HI."""
    name, sep, rng = spec.partition("=")
    parts = rng.split(":")
    if not sep or len(parts) != 3:
        raise ModelError(f"--grid {spec}: expected NAME=LO:HI:N, e.g. frequency=5:100:20")
    lo, hi = (parse_number(p, f"--grid {spec}") for p in parts[:2])
    try:
        n = int(parts[2])
    except ValueError:
        raise ModelError(f"--grid {spec}: N = '{parts[2]}' is not a whole number") from None
    if n < 1 or (n == 1 and lo != hi):
        raise ModelError(f"--grid {spec}: N = {n}; expected 2 or more values (1 when LO = HI)")
    return _name(name.strip(), "--grid"), np.linspace(lo, hi, n)


def parse_random(spec: str) -> tuple[str, float, float]:
    """NAME=LO:HI -> uniform samples in [LO, HI]."""
    name, sep, rng = spec.partition("=")
    parts = rng.split(":")
    if not sep or len(parts) != 2:
        raise ModelError(f"--random {spec}: expected NAME=LO:HI, e.g. amplitude=3:8")
    lo, hi = (parse_number(p, f"--random {spec}") for p in parts)
    if not lo < hi:
        raise ModelError(f"--random {spec}: expected LO < HI")
    return _name(name.strip(), "--random"), lo, hi


def make_spec(grids=(), randoms=(), samples: int | None = None, seed: int = 0) -> Spec:
    spec = Spec([parse_grid(g) for g in grids], [parse_random(r) for r in randoms], samples or 0, seed)
    if spec.random and spec.samples < 1:
        raise ModelError("--random needs --samples N (N >= 1)")
    if spec.samples and not spec.random:
        raise ModelError("--samples goes with --random NAME=LO:HI")
    if not spec.grids and not spec.random:
        raise ModelError("nothing to sweep: give --grid NAME=LO:HI:N and/or --random NAME=LO:HI --samples N")
    if len(set(spec.names)) != len(spec.names):
        raise ModelError(f"a setting is swept twice: {', '.join(spec.names)}")
    return spec


def runs(spec: Spec) -> list[dict[str, float]]:
    """Every grid point (cartesian product), times every random sample when there are any."""
    grid = [dict(zip([n for n, _ in spec.grids], values))
            for values in itertools.product(*[v.tolist() for _, v in spec.grids])] if spec.grids else [{}]
    if not spec.random:
        return grid
    rng = np.random.default_rng(spec.seed)
    draws = [{n: float(rng.uniform(lo, hi)) for n, lo, hi in spec.random} for _ in range(spec.samples)]
    return [{**g, **d} for g in grid for d in draws]


def train_metrics(t: np.ndarray, f: np.ndarray, p: dict) -> dict[str, float | None]:
    """The figures above; None where one is not defined (no sample in the window, no full
    pulse period in it, or no positive force to take a ripple of)."""
    start = p["train_start"] + p["t_0"]
    end = start + p["train_duration"]
    inside = (t >= start) & (t <= end)
    k = int(np.argmax(f))
    out = {"peak_force": float(f[k]), "time_of_peak": float(t[k]),
           "force_at_end": float(np.interp(end, t, f)),
           "mean_force": float(f[inside].mean()) if inside.any() else None, "ripple": None}
    if p["frequency"] > 0.0 and p["train_duration"] >= 1.0 / p["frequency"]:
        last = (t >= end - 1.0 / p["frequency"]) & (t <= end)
        hi, lo = float(f[last].max()), float(f[last].min())
        out["ripple"] = (hi - lo) / (hi + lo) if hi + lo > 0.0 else None
    return out


def _run_chunk(shared, chunk: list[dict]) -> list[dict[str, float] | str]:
    library, base, t_stop, v_ext = shared
    native = parallel.native_for(library)
    t = np.arange(1, int(round(t_stop / DT_OUT)) + 1) * DT_OUT
    out = []
    for setting in chunk:
        settings = {**base, **setting}
        try:
            f = native.run(settings, t, v_ext)
            out.append(train_metrics(t, f, resolve(settings)))
        except ModelError as e:
            out.append(str(e))
    return out


def sweep(protocol, spec: Spec, fmu, params: dict | None = None, workers=None, scheduler=None,
          progress: bool = True) -> tuple[list[dict], list[dict | str]]:
    settings = runs(spec)
    base = {**protocol.settings, **(params or {})}     # as `simulate --params`: the file overrides
    shared = (parallel.library_bytes(fmu), base, protocol.stop_time, protocol.v_ext)
    chunks = [settings[k:k + CHUNK] for k in range(0, len(settings), CHUNK)]
    with parallel.Pool(shared, workers, scheduler) as pool:
        bar = parallel.Progress(f"sweep {protocol.name}: {len(settings)} runs, chunks", len(chunks), progress)
        done = pool.map(_run_chunk, chunks, bar)
        bar.close()
    return settings, [r for chunk in done for r in chunk]


def csv_text(spec: Spec, settings: list[dict], results: list) -> str:
    lines = [",".join([*spec.names, *METRICS, "error"])]
    for s, r in zip(settings, results):
        cells = [f"{s[n]:.10g}" for n in spec.names]
        if isinstance(r, str):
            cells += [""] * len(METRICS) + ['"' + r.replace('"', "'") + '"']
        else:
            cells += ["" if r[m] is None else f"{r[m]:.10g}" for m in METRICS] + [""]
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


def _label(name: str) -> str:
    return f"{name} [{BY_NAME[name].unit}]"


def plot(spec: Spec, settings: list[dict], results: list, path: Path, title: str) -> None:
    """Force against the setting for one grid, a map of the peak force for two."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def value(r, m):
        return math.nan if isinstance(r, str) or r[m] is None else r[m]
    names = [n for n, _ in spec.grids]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    if len(names) == 2 and not spec.random:
        (a, va), (b, vb) = spec.grids
        z = np.array([value(r, "peak_force") for r in results]).reshape(len(va), len(vb))
        mesh = ax.pcolormesh(vb, va, z, shading="nearest")
        fig.colorbar(mesh, ax=ax, label="peak force [N]")
        ax.set_xlabel(_label(b))
        ax.set_ylabel(_label(a))
    else:
        x_name = names[0] if names else spec.random[0][0]
        x = [s[x_name] for s in settings]
        style = "o-" if len(names) == 1 and not spec.random else "o"
        for m, label in (("peak_force", "peak"), ("mean_force", "mean over the train"),
                         ("force_at_end", "at the end of the train")):
            ax.plot(x, [value(r, m) for r in results], style, ms=3, label=label)
        ax.set_xlabel(_label(x_name))
        ax.set_ylabel("force [N]")
        ax.legend()
    ax.set_title(title)
    fig.tight_layout()
    files.save_figure(fig, path, dpi=120)
