"""The closed loop, muscle + controller, by three masters that use the same (Jacobi) scheme:
every step, each FMU's inputs are the other's outputs after the previous step (0 before
the first), then both step from t to t + h.

- `plain`: a loop written here with fmpy's FMU classes;
- `fmpy`: fmpy.ssp.simulation.simulate_ssp on build/closed_loop.ssp (it applies only the
  parameter set it is given, so the SSD's own bindings are passed to it);
- `libcosim`: libcosimpy's CosimExecution.from_ssp_file on the same SSP.
"""
from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass

import fmpy
import numpy as np

from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from muscle_fmu import files
from muscle_fmu.ssp.masters import libcosim_series, parameter_set
from muscle_fmu.ssp.write import bindings_of

# the muscle's settings in the loop: pulses at 50 Hz for the whole run, amplitude from the controller
MUSCLE_BINDINGS = {"frequency": 50.0, "train_duration": 1e3, "amplitude": 0.0}
STEP = 1e-3
STOP = 1.5


@dataclass
class LoopTrace:
    time: np.ndarray        # the end of each step
    force: np.ndarray       # muscle f
    amplitude: np.ndarray   # controller output held over the step
    target: np.ndarray
    calcium: np.ndarray
    seconds: float


class LoopStopped(Exception):
    """A master stopped before the stop time because a component refused a call (the muscle
    refuses a non-finite or out-of-range amplitude with fmi2Error and logs why). `trace`
    holds the steps completed until then, or None where the master keeps nothing
    (fmpy.ssp returns no partial result)."""

    def __init__(self, master: str, reason: str, trace: LoopTrace | None):
        done = f"after {len(trace.time)} completed steps" if trace is not None else "with no partial result"
        super().__init__(f"master {master} stopped {done}: {reason}")
        self.trace = trace


def _trace(rows: np.ndarray, t0: float) -> LoopTrace:
    return LoopTrace(rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3], rows[:, 4], time.perf_counter() - t0)


class _Slave:
    def __init__(self, path, name, tmp, callbacks=None):
        self.dir = fmpy.extract(str(path), unzipdir=f"{tmp}/{name}")
        md = read_model_description(self.dir)
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.dir, modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate(callbacks=callbacks, loggingOn=callbacks is not None)

    def start(self, values: dict):
        self.fmu.setupExperiment(startTime=0.0)
        for name, value in values.items():
            self.set(name, value)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def set(self, name, value):
        if self.types[name] == "Integer":
            self.fmu.setInteger([self.vr[name]], [int(value)])
        elif self.types[name] == "String":
            self.fmu.setString([self.vr[name]], [str(value)])
        else:
            self.fmu.setReal([self.vr[name]], [float(value)])

    def get(self, *names):
        return self.fmu.getReal([self.vr[n] for n in names])

    def close(self, terminate: bool = True):
        """Terminate (after a successful start) and free the instance; FMUs left to the
        garbage collector can be unloaded while another is running."""
        if terminate:
            self.fmu.terminate()
        self.fmu.freeInstance()


def run_plain(muscle, controller, stop=STOP, h=STEP, muscle_values=None, controller_values=None) -> LoopTrace:
    t0 = time.perf_counter()
    n = int(round(stop / h))
    out = np.zeros((n, 5))
    with tempfile.TemporaryDirectory() as tmp:
        m, c = _Slave(muscle, "muscle", tmp), _Slave(controller, "controller", tmp)
        m.start({**(muscle_values or {}), **MUSCLE_BINDINGS})    # the loop's stimulation wins, as in the SSP
        c.start(controller_values or {})
        f, u = 0.0, 0.0                      # connector values before the first step
        for k in range(n):
            t = k * h
            try:
                m.set("amplitude", u)
                c.set("f_measured", f)
                m.fmu.doStep(t, h)
                c.fmu.doStep(t, h)
            except FMICallException as e:    # after an error only freeing the instances is allowed
                for s in (m, c):
                    s.close(terminate=False)
                raise LoopStopped("plain", f"at t = {t:g} s, amplitude {u!r} V: {e}", _trace(out[:k], t0)) from None
            f, ca = m.get("f", "Ca")
            u, r = c.get("amplitude", "target")
            out[k] = (t + h, f, u, r, ca)
        for s in (m, c):
            s.close()
    return _trace(out, t0)


def run_fmpy(ssp, stop=STOP, h=STEP, controller_values=None) -> LoopTrace:
    """fmpy.ssp: it ignores the SSD's own bindings, so they are passed as its parameter set;
    its rows hold the values after each step under the step's start time."""
    from fmpy.ssp.simulation import simulate_ssp

    values = {**bindings_of(ssp), **{f"controller.{k}": v for k, v in (controller_values or {}).items()}}
    t0 = time.perf_counter()
    try:
        r = simulate_ssp(str(ssp), stop_time=stop * (1 - 1e-12), step_size=h, parameter_set=parameter_set(values))
    except FMICallException as e:
        raise LoopStopped("fmpy", str(e), None) from None
    n = int(round(stop / h))
    return LoopTrace((np.arange(n) + 1) * h, r["muscle.f"][:n], r["controller.amplitude"][:n],
                     r["controller.target"][:n], r["muscle.Ca"][:n], time.perf_counter() - t0)


def run_libcosim(ssp, stop=STOP, h=STEP, controller_values=None) -> LoopTrace:
    t0 = time.perf_counter()
    watched = [("muscle", "f"), ("controller", "amplitude"), ("controller", "target"), ("muscle", "Ca")]
    times, cols, finished = libcosim_series(ssp, ("muscle", "controller"), watched, stop, h,
                                            {"controller": controller_values or {}})
    trace = LoopTrace(times, *cols, time.perf_counter() - t0)
    if not finished:
        raise LoopStopped("libcosim", "a component's step failed (libcosim's log says which call)", trace)
    return trace


def period_means(trace: LoopTrace, period: float, t_from: float, values: np.ndarray | None = None) -> np.ndarray:
    """The force (or `values`) averaged over each whole pulse period after t_from."""
    k = np.floor((trace.time - 1e-12 - t_from) / period).astype(int)
    keep = k >= 0
    counts = np.bincount(k[keep])
    sums = np.bincount(k[keep], weights=(trace.force if values is None else values)[keep])
    full = counts == counts.max()
    return sums[full] / counts[full]


def metrics(trace: LoopTrace, level: float, t_step: float, window: float = 0.5, period: float = 0.02) -> dict:
    """Rise time (10-90 % of the level), overshoot (above the target's peak), and over the last
    `window`: mean and max |f - target|, the largest deviation of a pulse period's mean force
    from the period's mean target (relative to the level), and the raw ripple."""
    after = trace.time >= t_step
    t, f = trace.time[after], trace.force[after]
    t10 = t[np.argmax(f >= 0.1 * level)] if (f >= 0.1 * level).any() else np.nan
    t90 = t[np.argmax(f >= 0.9 * level)] if (f >= 0.9 * level).any() else np.nan
    last = trace.time > trace.time[-1] - window
    err = trace.force[last] - trace.target[last]
    means = period_means(trace, period, trace.time[-1] - window)
    wanted = period_means(trace, period, trace.time[-1] - window, trace.target)
    peak = float(trace.target[after].max()) if after.any() else level
    return {"rise_time": float(t90 - t10), "overshoot": float(max(0.0, f.max() - peak) / peak),
            "mean_error": float(err.mean()), "max_error": float(np.abs(err).max()),
            "period_mean_deviation": float(np.abs(means - wanted).max() / level),
            "ripple": float((trace.force[last].max() - trace.force[last].min()) / (2 * level)),
            "amplitude_range": (float(trace.amplitude.min()), float(trace.amplitude.max()))}


def parse_target(spec: str) -> dict:
    """--target text -> the controller's profile parameters (errors name the spec)."""
    from muscle_fmu.model.equations import ModelError
    from muscle_fmu.model.params import parse_number
    kind, _, rest = spec.partition(":")
    body, _, start = rest.partition("@")
    where = f"--target {spec}"
    out = {"target_time": parse_number(start, where)} if start else {}
    fields = body.split(":") if body else []
    shapes = {"step": ("target_level",), "ramp": ("target_level", "ramp_duration"),
              "sine": ("target_level", "sine_amplitude", "sine_frequency")}
    if kind == "table":
        points = [p.split("=") for p in body.split(",") if p]
        if not points or any(len(p) != 2 for p in points):
            raise ModelError(f"{where}: expected table:T=F,T=F,...")
        return {"profile": 3, "table": ",".join(f"{parse_number(t, where)!r}:{parse_number(f, where)!r}"
                                               for t, f in points)}
    if kind not in shapes or len(fields) != len(shapes[kind]):
        raise ModelError(f"{where}: expected step:LEVEL[@T0], ramp:LEVEL:DURATION[@T0], "
                         "sine:MEAN:AMPLITUDE:FREQUENCY[@T0] or table:T=F,...")
    out.update({name: parse_number(v, where) for name, v in zip(shapes[kind], fields)})
    out["profile"] = {"step": 0, "ramp": 1, "sine": 2}[kind]
    return out


def run(master: str, muscle, controller, ssp, stop=STOP, h=STEP, controller_values=None,
        muscle_values=None) -> LoopTrace:
    if master == "plain":
        return run_plain(muscle, controller, stop, h, muscle_values, controller_values)
    if master == "fmpy":
        return run_fmpy(ssp, stop, h, controller_values)
    return run_libcosim(ssp, stop, h, controller_values)


def report(trace: LoopTrace, target: dict, master: str) -> str:
    m = metrics(trace, target.get("target_level", trace.target.max()), target.get("target_time", 0.1))
    lines = [f"master {master}: {len(trace.time)} steps of {trace.time[0]:g} s in {trace.seconds:.2f} s",
             f"  rise time (10-90 %)        {m['rise_time'] * 1e3:.1f} ms",
             f"  overshoot                  {m['overshoot'] * 100:.1f} %",
             f"  error over the last 0.5 s  mean {m['mean_error'] * 1e3:.3f} mN, max |f - target| "
             f"{m['max_error'] * 1e3:.1f} mN",
             f"  pulse-period means         within {m['period_mean_deviation'] * 100:.2f} % of the target",
             f"  raw ripple                 +-{m['ripple'] * 100:.1f} %",
             f"  amplitude                  {m['amplitude_range'][0]:.3f} .. {m['amplitude_range'][1]:.3f} V"]
    if trace.target.max() > 1.02 * trace.force.max():
        lines.append(f"  target out of reach: it asks {trace.target.max():.3g} N, the force peaks at "
                     f"{trace.force.max():.3g} N with the amplitude at {trace.amplitude.max():.3g} V")
    return "\n".join(lines)


def write_csv(trace: LoopTrace, path) -> None:
    rows = ["time,f,target,amplitude,Ca"] + [f"{t:.6g},{f:.10g},{r:.10g},{u:.10g},{c:.10g}" for t, f, r, u, c in
                                            zip(trace.time, trace.force, trace.target, trace.amplitude, trace.calcium)]
    files.write_text(path, "\n".join(rows) + "\n")


def plot(trace: LoopTrace, path, title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    axes[0].plot(trace.time, trace.force, lw=0.8, label="force f")
    axes[0].plot(trace.time, trace.target, "k--", lw=1, label="target")
    axes[0].set_ylabel("force [N]")
    axes[0].legend(fontsize=8)
    axes[1].plot(trace.time, trace.amplitude, color="C2")
    axes[1].set_ylabel("amplitude [V]")
    axes[2].plot(trace.time, trace.calcium, color="C3")
    axes[2].set_ylabel("Ca [mol/L]")
    axes[2].set_xlabel("time [s]")
    axes[0].set_title(title)
    fig.tight_layout()
    files.save_figure(fig, path)
