"""What the machines share: the muscle's settings from a fit and the stimulation, the coupled
loop (bodies/mujoco_muscle.py) with its recording, progress bar, controller hook and
rendered frames."""
from __future__ import annotations

import numpy as np

from dataclasses import dataclass

from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.params import resolve

STIMULATION = ("amplitude", "frequency", "pulse_width", "train_start", "train_duration")
# the muscle's series element in a machine: a tendon and its attachment, as in the actuator
# (bodies/actuator.py: the paper's 6.15e6 N/m spring is too stiff for a 1e-4 s coupling)
MUSCLE = {"k_s0": 1e3}


@dataclass
class Run:
    """What a machine's run gives: the CSV's columns and the summary."""
    columns: dict[str, np.ndarray]
    summary: dict[str, float]


def muscle_xml(site_a: str, site_b: str, width: float) -> str:
    """The muscle's tendon between two sites and the motor on it: the names TendonMuscle drives."""
    return (f'  <tendon>\n    <spatial name="muscle" width="{width!r}" rgba="0.8 0.2 0.2 1"><site site="{site_a}"/>'
            f'<site site="{site_b}"/></spatial>\n  </tendon>\n'
            '  <actuator><motor name="muscle" tendon="muscle" gear="1" ctrllimited="false"/></actuator>')


def muscle_settings(params: dict | None, stim: dict, duration: float) -> dict:
    """The fit's parameters (or the paper's), the machine's series element unless the fit
    gives one, and the stimulation (a train over the whole run unless stim says otherwise);
    x_in the muscle's length at the start (its optimum x_opt where a force-length is fitted)."""
    bad = [k for k in stim if k not in STIMULATION]
    if bad:
        raise ModelError(f"stimulation {bad}: expected some of {', '.join(STIMULATION)}")
    if not duration > 0.0:
        raise ModelError(f"duration = {duration:g} s; expected > 0")
    fit = dict(params or {})
    settings = {**MUSCLE, **fit, "train_start": 0.05, "train_duration": duration, **stim, "mechanics": 1.0}
    full = {**resolve(settings), **settings}
    # a fit with a force-length relation (on absolute lengths: x_opt is minus a length) is
    # mounted at its optimum, where its force is; the paper's muscle at x = 0
    full["x_in"] = full["x_opt"] if full["fl_w"] > 0.0 else 0.0
    return full


PROBE = {"amplitude": 6.6, "frequency": 100.0, "train_start": 0.0, "train_duration": 0.3}


def strength(settings: dict, native=None, fmu=None) -> float:
    """The muscle's force [N]: its isometric tetanus at its starting length (supramaximal
    6.6 V at 100 Hz for 0.3 s, the run's pulse width), peak less rest. The machines scale to
    it rather than to f_max, which a fit can leave undetermined (eq. 8 in its linear limit:
    the rat fits' f_max runs to 1e4 N with a_c2 near 0, their force does not)."""
    from muscle_fmu.fmu.native import NativeModel
    model = native if native is not None else NativeModel(fmu if fmu is not None else _fmu())
    try:
        f = model.run({**settings, **PROBE}, np.linspace(0.0, 0.4, 801))
    finally:
        if native is None:
            model.close()
    peak = float(f.max() - f[0])
    if not peak > 0.0:
        raise ModelError(f"the muscle makes no force in an isometric tetanus ({peak:g} N): nothing to drive")
    return peak


def _fmu():
    from muscle_fmu.fmu.installed import fmu_path
    return fmu_path()


def simulate(model, data, settings: dict, duration: float, record, native=None, fmu=None, controller=None,
             progress: bool = False, label: str = "machine", frames: int = 0, camera: dict | None = None):
    """Run the coupled loop for `duration` s: columns time, f (the muscle's tension) and what
    record(data) returns at every physics step; controller(t, record history) -> volts once per
    stimulation period sets the pulse amplitude. Returns (columns, frames as RGB arrays)."""
    from muscle_fmu.bodies.mujoco_muscle import TendonMuscle, step
    inputs = ("amplitude",) if controller is not None else ()
    muscle = TendonMuscle(model, data, "muscle", "muscle", settings, fmu, native=native, inputs=inputs,
                          x_offset=settings["x_in"])
    balance_springs(model, data, muscle.actuator, muscle.f)
    h = model.opt.timestep
    n = int(round(duration / h))
    cols: dict[str, np.ndarray] = {"time": np.empty(n), "f": np.empty(n)}
    period = 1.0 / settings["frequency"] if settings["frequency"] > 0 else duration
    next_control, volts = 0.0, settings["amplitude"]
    renderer, shots, every = _renderer(model, frames), [], max(1, n // frames) if frames else 0
    bar = _bar(label, n, progress)
    try:
        for i in range(n):
            if controller is not None and data.time >= next_control - 1e-12:
                volts = controller(data.time, cols, i)
                next_control += period
            step(model, data, [muscle], [(volts,)] if controller is not None else None)
            row = record(data)
            if i == 0:
                cols.update({k: np.empty(n) for k in row})
            for k, v in row.items():
                cols[k][i] = v
            cols["time"][i], cols["f"][i] = data.time, muscle.f
            if not np.isfinite(muscle.f) or not all(np.isfinite(v) for v in row.values()):
                raise ModelError(f"{label}: the simulation diverged at t = {data.time:.4g} s")
            if renderer is not None and i % every == 0 and len(shots) < frames:
                shots.append(_shot(renderer, data, camera or {}))
            if bar is not None and i % 1000 == 0:
                bar.update(min(1000, n - i))
    finally:
        muscle.close()
        if bar is not None:
            bar.close()
        if renderer is not None:
            renderer.close()
    return cols, shots


def balance_springs(model, data, actuator: int, f0: float) -> None:
    """Move the rest angles of the sprung joints so that they hold the resting muscle's force
    (the paper's muscle rests at -1.9 % of f_max) where the model starts: no stimulation, no
    motion (the actuator's at_rest does the same to its spring)."""
    import mujoco
    data.ctrl[actuator] = -f0
    mujoco.mj_forward(model, data)
    sprung = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    for j in range(model.njnt):
        if int(model.jnt_type[j]) in sprung and model.jnt_stiffness[j] > 0:
            q, dof = model.jnt_qposadr[j], model.jnt_dofadr[j]
            model.qpos_spring[q] = data.qpos[q] - data.qfrc_actuator[dof] / model.jnt_stiffness[j]
    mujoco.mj_forward(model, data)


def _bar(label, n, on):
    if not on:
        return None
    import sys

    from tqdm import tqdm
    return tqdm(total=n, desc=label, unit="step", file=sys.stderr, disable=None, dynamic_ncols=True)


def _renderer(model, frames: int):
    if not frames:
        return None
    import mujoco
    return mujoco.Renderer(model, height=model.vis.global_.offheight, width=model.vis.global_.offwidth)


def _shot(renderer, data, camera: dict):
    import mujoco
    cam = mujoco.MjvCamera()
    cam.lookat[:] = camera.get("lookat", (0.0, 0.0, 0.0))
    cam.distance = camera.get("distance", 0.1)
    cam.elevation = camera.get("elevation", -20.0)
    cam.azimuth = camera.get("azimuth", 90.0)
    renderer.update_scene(data, camera=cam)
    return renderer.render().copy()


def period_amplitude(t: np.ndarray, angle: np.ndarray, period: float, upto: int) -> float:
    """Half the range of `angle` over the last stimulation period before index upto (0 at the start)."""
    if upto < 2:
        return 0.0
    w = t[:upto] >= t[upto - 1] - period
    return float(0.5 * (angle[:upto][w].max() - angle[:upto][w].min()))
