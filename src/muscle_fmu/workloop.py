"""`muscle-fmu workloop`: the muscle at an imposed, cyclic length with bursts of pulses, and
the work it does per cycle (Josephson's work loop; workloopR's definitions).

The length: from rest at its longest (for `lead` s), a sine (a cosine from the longest
length) or a triangle of half peak-to-peak `amplitude` about `x_mean`, for `cycles`
cycles of `frequency`. The FMU's CS contract ramps the length between knots: the sine is a
polyline of KNOTS_PER_CYCLE knots per cycle (within 1.2e-4 of its amplitude); the triangle,
on the same knots, is exact. Each cycle begins at the longest length (the start of shortening): cycles are
split at length extremes, as workloopR's select_cycles does.
The stimulation: in each cycle a burst of `pulses` pulses at `rate`, each `width` long at
`volts`, its first at `phase` of a cycle after the cycle's start (negative: before it).
Work per cycle: the loop's signed area, W = integral of f dx over the cycle (x the
shortening, the FMU's sign): positive when the muscle does work on the motor (the loop
runs counter-clockwise in force against length). Mean power: W times the frequency.
Integrated exactly on the imposed polyline: on each knot segment dx = v dt with v constant,
and the force by Simpson's rule on SUBSTEPS sub-intervals.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from muscle_fmu import files, parallel
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.params import resolve

KNOTS_PER_CYCLE = 200
SUBSTEPS = 10                  # Simpson sub-intervals per knot segment (even)
SWEEPABLE = ("phase", "pulses", "frequency", "rate", "volts", "amplitude")


@dataclass(frozen=True)
class Loop:
    shape: str = "sine"        # sine | triangle
    amplitude: float = 1e-3    # m: half the peak-to-peak length change
    frequency: float = 5.0     # Hz
    cycles: int = 3
    phase: float = 0.0         # of a cycle after its start (the longest length)
    pulses: int = 4
    rate: float = 100.0        # Hz within a burst
    width: float = 1e-3        # s per pulse
    volts: float = 6.6         # V per pulse
    x_mean: float = 0.0        # m: the mean end displacement x_in (shortening positive)
    lead: float = 0.1          # s at rest, at the longest length, before the first cycle

    def check(self) -> None:
        if self.shape not in ("sine", "triangle"):
            raise ModelError(f"workloop shape '{self.shape}': expected sine or triangle")
        for name in ("amplitude", "frequency", "rate", "width"):
            if not (getattr(self, name) > 0.0 and math.isfinite(getattr(self, name))):
                raise ModelError(f"workloop {name} = {getattr(self, name)}; expected a finite number > 0")
        if self.cycles < 1 or self.pulses < 0:
            raise ModelError(f"workloop: cycles = {self.cycles}, pulses = {self.pulses}; expected cycles >= 1, "
                             "pulses >= 0")
        if not self.width < 1.0 / self.rate:
            raise ModelError(f"workloop width = {self.width:g} s must be shorter than the pulse period "
                             f"1/rate = {1.0 / self.rate:g} s")
        if self.pulses and not (self.pulses - 1) / self.rate + self.width < 1.0 / self.frequency:
            raise ModelError(f"workloop: a burst of {self.pulses} pulses at {self.rate:g} Hz lasts longer than a "
                             f"cycle ({1.0 / self.frequency:g} s)")
        if self.lead + self.phase / self.frequency < 0.0:
            raise ModelError(f"workloop phase = {self.phase:g}: the first burst would start before t = 0; "
                             f"expected phase >= {-self.lead * self.frequency:g} (lead {self.lead:g} s)")

    @property
    def period(self) -> float:
        return 1.0 / self.frequency

    def cycle_start(self, k: int) -> float:
        return self.lead + k * self.period

    @property
    def stop_time(self) -> float:
        return self.cycle_start(self.cycles)

    def knots(self) -> tuple[np.ndarray, np.ndarray]:
        """(t, x_in) of the imposed length; x_in = x_mean - amplitude at the longest."""
        n = KNOTS_PER_CYCLE                                        # even: the triangle's corners are knots
        s = np.arange(self.cycles * n + 1) / n                     # cycles elapsed
        if self.shape == "sine":
            length = np.cos(2.0 * np.pi * s)                       # 1 at the longest
        else:
            length = 1.0 - 4.0 * np.abs(s - np.floor(s + 0.5))     # 1, -1, 1, ...
        t = np.concatenate([[0.0], self.lead + s * self.period])
        x = self.x_mean - self.amplitude * np.concatenate([[length[0]], length])
        return t, x

    def v_ext_steps(self) -> list[tuple[float, float]]:
        steps = []
        for k in range(self.cycles):
            first = self.cycle_start(k) + self.phase * self.period
            for j in range(self.pulses):
                on = first + j / self.rate
                steps += [(on, self.volts), (on + self.width, 0.0)]
        return steps


def sample_times(knots_t: np.ndarray) -> np.ndarray:
    """SUBSTEPS + 1 points on every knot segment (shared ends once), from the first knot on."""
    a, b = knots_t[:-1], knots_t[1:]
    inner = a[:, None] + (b - a)[:, None] * (np.arange(SUBSTEPS) / SUBSTEPS)[None, :]
    return np.append(inner.ravel(), knots_t[-1])


def cycle_work(loop: Loop, t: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Net work [J] per cycle: sum over the cycle's knot segments of v times Simpson's
    integral of f over the segment (t, f on sample_times of loop.knots())."""
    kt, kx = loop.knots()
    seg = f[:-1].reshape(-1, SUBSTEPS)
    ends = np.append(seg[1:, 0], f[-1])
    w = np.ones(SUBSTEPS + 1)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    per = np.column_stack([seg, ends]) @ w * (np.diff(kt) / (3.0 * SUBSTEPS))
    segment_work = per * np.diff(kx) / np.diff(kt)             # v * integral of f dt
    starts = kt[:-1]
    return np.array([segment_work[(starts >= loop.cycle_start(k) - 1e-12) &
                                  (starts < loop.cycle_start(k + 1) - 1e-12)].sum() for k in range(loop.cycles)])


@dataclass
class Result:
    loop: Loop
    time: np.ndarray
    x: np.ndarray              # the imposed end displacement x_in (shortening positive) [m]
    force: np.ndarray          # [N]
    work: np.ndarray           # per cycle [J]

    @property
    def power(self) -> np.ndarray:
        return self.work * self.loop.frequency

    def table(self) -> str:
        lines = ["cycle  net work [J]  mean power [W]"]
        lines += [f"{k + 1:5d}  {w:12.5g}  {p:14.5g}" for k, (w, p) in enumerate(zip(self.work, self.power))]
        return "\n".join(lines)

    def csv_text(self) -> str:
        rows = ["time,x_in,length_change,f,cycle"]
        cyc = np.floor((self.time - self.loop.lead) * self.loop.frequency).astype(int) + 1
        cyc = np.where(self.time < self.loop.lead, 0, np.minimum(cyc, self.loop.cycles))
        rows += [f"{t:.8g},{x:.10g},{-(x - self.loop.x_mean):.10g},{f:.10g},{c}"
                 for t, x, f, c in zip(self.time, self.x, self.force, cyc)]
        return "\n".join(rows) + "\n"


def run(loop: Loop, params: dict, native) -> Result:
    """One work loop through the batch library (`native`: a NativeModel)."""
    loop.check()
    settings = {**params, "mechanics": 1.0, "amplitude": 0.0, "v_ext": 0.0}
    resolve(settings)
    knots = loop.knots()
    t = sample_times(knots[0])
    out = native.run(settings, t, loop.v_ext_steps(), outputs=("f", "x"), length=knots)
    return Result(loop, t, out[:, 1], out[:, 0], cycle_work(loop, t, out[:, 0]))


def _sweep_task(shared, loop: Loop):
    library, params = shared
    try:
        r = run(loop, params, parallel.native_for(library))
    except ModelError as e:
        return str(e)
    return r.work


def sweep(loop: Loop, name: str, values, params: dict, fmu, workers=None, scheduler=None,
          progress: bool = True) -> list:
    """Net work per cycle for each value of `name` (a Loop field): arrays, or the error."""
    if name not in SWEEPABLE:
        raise ModelError(f"--sweep {name}: expected one of {', '.join(SWEEPABLE)}")
    loops = [replace(loop, **{name: int(v) if name == "pulses" else float(v)}) for v in values]
    for lp in loops:
        lp.check()
    with parallel.Pool((parallel.library_bytes(fmu), params), workers, scheduler) as pool:
        bar = parallel.Progress(f"workloop sweep of {name}", len(loops), progress)
        out = pool.map(_sweep_task, loops, bar)
        bar.close()
    return out


def sweep_csv(loop: Loop, name: str, values, results) -> str:
    """One row per value: the mean and the last cycle's net work, and the mean power."""
    lines = [f"{name},mean_net_work_J,last_cycle_work_J,mean_power_W,error"]
    for v, r in zip(values, results):
        if isinstance(r, str):
            lines.append(f"{v:.10g},,,,\"{r}\"")
            continue
        freq = float(v) if name == "frequency" else loop.frequency
        lines.append(f"{v:.10g},{np.mean(r):.10g},{r[-1]:.10g},{np.mean(r) * freq:.10g},")
    return "\n".join(lines) + "\n"


def plot(result: Result, path: Path, title: str) -> None:
    """Force against the length change, one loop per cycle (lengthening to the right)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    lp = result.loop
    fig, ax = plt.subplots(figsize=(5.2, 4))
    for k in range(lp.cycles):
        w = (result.time >= lp.cycle_start(k)) & (result.time <= lp.cycle_start(k + 1))
        ax.plot(1e3 * -(result.x[w] - lp.x_mean), result.force[w], lw=1.2,
                label=f"cycle {k + 1}: {1e3 * result.work[k]:.3g} mJ")
    ax.set_xlabel("length change [mm] (longer to the right)")
    ax.set_ylabel("force [N]")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def describe(loop: Loop) -> str:
    return ", ".join(f"{k}={v}" for k, v in asdict(loop).items())
