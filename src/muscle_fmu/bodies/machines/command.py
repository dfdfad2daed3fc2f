"""`muscle-fmu machine flapper|walker`: one run (CSV of the motion, the figure, a strip of
rendered frames) or a sweep of a stimulation setting on the parallel/Dask path; on the
flapper, `--target-amplitude` closes the loop with the project's PI law (control/pi_law.py)
on the flapping amplitude."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from muscle_fmu import files, parallel
from muscle_fmu.model.equations import ModelError
from muscle_fmu.bodies.machines import common, flapper, walker

MACHINES = {"flapper": flapper, "walker": walker}
SWEEPABLE = ("frequency", "amplitude", "pulse_width")
UNITS = {"amplitude_rad": "rad", "frequency_hz": "Hz", "thrust_n": "N", "mean_angle_rad": "rad",
         "distance_m": "m", "speed_m_per_s": "m/s", "stroke_m": "m", "strength_n": "N"}
# the flapper's amplitude controller: the PI law's gains in volts per radian of flapping
# amplitude, its output between the 0.4 ms pulses' threshold (3.38 V) and the supramaximal 6.6 V
PI_AMPLITUDE = {"kp": 2.0, "ki": 10.0, "u_bias": 3.8, "u_min": 3.3, "u_max": 6.6, "target_time": 0.0}


def machine(name: str):
    if name not in MACHINES:
        raise ModelError(f"machine {name!r}: expected one of {', '.join(MACHINES)}")
    return MACHINES[name]


def run_one(name: str, stim: dict, params: dict, duration: float, native=None, fmu=None, progress=False,
            frames: int = 0, target: float | None = None):
    """One run of machine `name`; target (flapper only): the flapping amplitude [rad] the PI law holds."""
    mod = machine(name)
    kwargs = dict(native=native, fmu=fmu, progress=progress, frames=frames)
    if target is not None:
        if name != "flapper":
            raise ModelError("--target-amplitude: only the flapper has a flapping amplitude to hold")
        kwargs["controller"] = amplitude_controller(target, stim.get("frequency", 35.0))
    return mod.run(stim, params, duration, **kwargs)


def amplitude_controller(target: float, frequency: float):
    """controller(t, columns, i) -> volts: the PI law on the last stimulation period's flapping
    amplitude (half the angle's range), stepped once per period."""
    from muscle_fmu.control.pi_law import DEFAULTS, PIForce
    if not target > 0.0:
        raise ModelError(f"--target-amplitude = {target:g} rad; expected > 0")
    if not frequency > 0.0:
        raise ModelError("--target-amplitude needs pulses: --frequency > 0")
    law = PIForce({**{k: v[0] for k, v in DEFAULTS.items()}, **PI_AMPLITUDE, "target_level": target, "profile": 0})
    period = 1.0 / frequency

    def control(t, cols, i):
        measured = common.period_amplitude(cols["time"], cols["angle"], period, i) if i else 0.0
        return law.step(t, period, measured)
    return control


def _sweep_task(shared, item):
    library, name, stim, params, duration = shared
    setting, value = item
    try:
        r = run_one(name, {**stim, setting: value}, params, duration, native=parallel.native_for(library))
    except ModelError as e:
        return str(e)
    return {k: v for k, v in r.summary.items() if k != "frames"}


def sweep(name: str, setting: str, values, stim: dict, params: dict, duration: float, fmu, workers=None,
          scheduler=None, progress=True) -> list:
    """The summary of machine `name` at each value of a stimulation setting (or the error)."""
    machine(name)
    if setting not in SWEEPABLE:
        raise ModelError(f"--sweep {setting}: expected one of {', '.join(SWEEPABLE)}")
    with parallel.Pool((parallel.library_bytes(fmu), name, stim, params, duration), workers, scheduler) as pool:
        bar = parallel.Progress(f"{name} sweep of {setting}", len(values), progress)
        out = pool.map(_sweep_task, [(setting, float(v)) for v in values], bar)
        bar.close()
    return out


def sweep_csv(setting: str, values, results) -> str:
    keys = sorted({k for r in results if isinstance(r, dict) for k in r})
    lines = [",".join([setting, *keys, "error"])]
    for v, r in zip(values, results):
        if isinstance(r, str):
            lines.append(f"{v:.10g}," + "," * len(keys) + f'"{r}"')
        else:
            lines.append(",".join([f"{v:.10g}", *(f"{r[k]:.10g}" for k in keys), ""]))
    return "\n".join(lines) + "\n"


def motion_csv(columns: dict) -> str:
    names = list(columns)
    rows = np.column_stack([columns[n] for n in names])
    return ",".join(names) + "\n" + "\n".join(",".join(f"{v:.10g}" for v in row) for row in rows) + "\n"


def describe(summary: dict) -> str:
    lines = [f"  {k}: {v:.6g} {UNITS.get(k, '')}" for k, v in summary.items() if k != "frames"]
    if summary.get("speed_cycles") == 0.0:
        lines.append("  (the run holds no whole stimulation cycle: too short to take a speed; run longer than "
                     "two pulse periods)")
    return "\n".join(lines)


def plot_motion(name: str, columns: dict, path: Path, title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = columns["time"]
    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
    a.plot(t, columns["f"], color="C3", lw=1)
    a.set_ylabel("muscle force [N]")
    if name == "flapper":
        b.plot(t, columns["angle"], lw=1, label="fin angle [rad]")
        b.set_ylabel("fin angle [rad]")
    else:
        b.plot(t, 1e3 * columns["rear_x"], lw=1, label="rear foot")
        b.plot(t, 1e3 * columns["front_x"], lw=1, label="front foot")
        b.plot(t, 1e3 * columns["centre_x"], lw=1.5, color="k", label="midpoint")
        b.set_ylabel("x [mm]")
        b.legend(fontsize=7)
    b.set_xlabel("time [s]")
    a.set_title(title, fontsize=9)
    fig.tight_layout()
    files.write_bytes(path, _png(fig))
    plt.close(fig)


def plot_sweep(name: str, setting: str, values, results, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    keys = {"flapper": ("amplitude_rad", "thrust_n"), "walker": ("speed_m_per_s", "stroke_m")}[name]
    fig, axes = plt.subplots(1, 2, figsize=(8, 3))
    for ax, key in zip(axes, keys):
        good = [(v, r[key]) for v, r in zip(values, results) if isinstance(r, dict)]
        ax.plot([g[0] for g in good], [g[1] for g in good], "o-")
        ax.set_xlabel(setting)
        ax.set_ylabel(f"{key} [{UNITS[key]}]")
    fig.suptitle(f"{name}: response against {setting}", fontsize=9)
    fig.tight_layout()
    files.write_bytes(path, _png(fig))
    plt.close(fig)


def write_strip(frames: list, path: Path, title: str) -> None:
    """The rendered frames side by side (PNG), or as an animation (a .gif name)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    if not frames:
        raise ModelError("no frames were rendered")
    if path.suffix == ".gif":
        from PIL import Image
        images = [Image.fromarray(f) for f in frames]
        import io
        buf = io.BytesIO()
        images[0].save(buf, format="GIF", save_all=True, append_images=images[1:], duration=80, loop=0)
        files.write_bytes(path, buf.getvalue())
        return
    fig, axes = plt.subplots(1, len(frames), figsize=(2.2 * len(frames), 1.6))
    for ax, f in zip(np.atleast_1d(axes), frames):
        ax.imshow(f)
        ax.axis("off")
    fig.suptitle(title, fontsize=8)
    fig.tight_layout()
    files.write_bytes(path, _png(fig))
    plt.close(fig)


def _png(fig) -> bytes:
    import io
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()
