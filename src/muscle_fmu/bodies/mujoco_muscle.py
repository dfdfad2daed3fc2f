"""The muscle as a tendon actuator of a MuJoCo model (the `mujoco` package).

At each physics step the tendon's length and velocity are read, the muscle advances one
step with them (its imposed-length port, mechanics = 1: x_in = -(L - L_0), v_in = -dL/dt,
shortening positive; L_0 the tendon's length at the start, where the muscle is at rest)
and its tension goes back as the actuator's force (negative: a muscle pulls). The coupling
is the co-simulation one (docs/bodies.md): the muscle and the engine step from the same
instant, each with the other's value there, so no algebraic loop arises.

Two ways to run the muscle, chosen by `backend`:
- "batch": the model core in-process through the batch library's step interface
  (fmu/native.py Stepper): one C call per physics step;
- "fmu": the FMU through fmpy (set x_in and v_in, doStep, get f).
benchmarks/bench_bodies.py measures both; batch is the default (the faster one).
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.params import resolve

# MuJoCo picks its OpenGL platform when first imported: headless EGL unless the user chose
os.environ.setdefault("MUJOCO_GL", "egl")
BACKENDS = ("batch", "fmu")
# the inputs a host may change between steps besides the length (a controller's amplitude)
STEP_INPUTS = ("amplitude", "frequency", "v_ext")


class BatchMuscle:
    """The muscle through the batch library, one call per step."""

    def __init__(self, fmu: Path | None, settings: dict, inputs=(), native=None):
        from muscle_fmu.fmu.native import NativeModel, Stepper
        self.own = native is None          # a NativeModel given (a sweep worker's) stays open
        self.model = NativeModel(fmu) if native is None else native
        self.stepper = Stepper(self.model, ("x_in", "v_in", *inputs), ("f",))
        self.f0 = float(self.stepper.begin(settings)[0])

    def step(self, h: float, x_in: float, v_in: float, *extra: float) -> float:
        return float(self.stepper.advance(h, x_in, v_in, *extra)[0])

    def close(self):
        if self.own:
            self.model.close()


class FmuMuscle:
    """The muscle's FMU (FMI 2.0 Co-Simulation) through fmpy."""

    def __init__(self, fmu: Path, settings: dict, inputs=()):
        import fmpy
        from fmpy.fmi2 import FMU2Slave
        self.md = fmpy.read_model_description(str(fmu))
        self.unzipped = fmpy.extract(str(fmu))
        vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipped,
                               modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="muscle")
        self.slave.instantiate()
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        names = list(settings)
        self.slave.setReal([vr[n] for n in names], [float(settings[n]) for n in names])
        self.slave.exitInitializationMode()
        self.vr_in, self.vr_f = [vr[n] for n in ("x_in", "v_in", *inputs)], [vr["f"]]
        self.t = 0.0
        self.f0 = self.slave.getReal(self.vr_f)[0]

    def step(self, h: float, x_in: float, v_in: float, *extra: float) -> float:
        self.slave.setReal(self.vr_in, [x_in, v_in, *extra])
        self.slave.doStep(self.t, h)
        self.t += h
        return self.slave.getReal(self.vr_f)[0]

    def close(self):
        import shutil
        self.slave.terminate()
        self.slave.freeInstance()
        shutil.rmtree(self.unzipped, ignore_errors=True)


class TendonMuscle:
    """The muscle driving actuator `actuator` (a motor on tendon `tendon`, gear 1) of a MuJoCo
    model; `settings` are the muscle's parameters (mechanics = 1 is implied); x_in is
    x_offset at the tendon's starting length."""

    def __init__(self, model, data, tendon: str, actuator: str, settings: dict | None = None,
                 fmu: Path | None = None, backend: str = "batch", inputs=(), x_offset: float = 0.0, native=None):
        import mujoco
        if backend not in BACKENDS:
            raise ModelError(f"backend {backend!r}: expected one of {', '.join(BACKENDS)}")
        bad = [n for n in inputs if n not in STEP_INPUTS]
        if bad:
            raise ModelError(f"step inputs {bad}: expected some of {', '.join(STEP_INPUTS)}")
        self.tendon = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, tendon)
        self.actuator = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, actuator)
        if self.tendon < 0 or self.actuator < 0:
            raise ModelError(f"the MuJoCo model has no tendon {tendon!r} or no actuator {actuator!r}")
        if int(model.actuator_trntype[self.actuator]) != int(mujoco.mjtTrn.mjTRN_TENDON) or \
                model.actuator_trnid[self.actuator, 0] != self.tendon:
            raise ModelError(f"actuator {actuator!r} must act on tendon {tendon!r}")
        self.model, self.data = model, data
        self.settings = {**(settings or {}), "mechanics": 1.0, "x_in": x_offset}
        self.x_offset = x_offset
        resolve(self.settings)
        if fmu is None and native is None:
            from muscle_fmu.fmu.installed import fmu_path
            fmu = fmu_path()
        mujoco.mj_forward(model, data)
        self.length0 = float(data.ten_length[self.tendon])
        if backend == "batch":
            self.muscle = BatchMuscle(fmu, self.settings, inputs, native)
        else:
            self.muscle = FmuMuscle(Path(fmu), self.settings, inputs)
        self.f = self.muscle.f0
        self.x_in, self.v_in = 0.0, 0.0

    def end(self) -> tuple[float, float]:
        """The muscle's end now: (x_in, v_in) from the tendon."""
        return (self.x_offset - (float(self.data.ten_length[self.tendon]) - self.length0),
                -float(self.data.ten_velocity[self.tendon]))

    def apply(self) -> None:
        """The muscle's present force onto the actuator (before mj_step)."""
        self.data.ctrl[self.actuator] = -self.f

    def advance(self, h: float, *extra: float) -> float:
        """Advance the muscle by h from the tendon's present state; the force at the step's end."""
        self.x_in, self.v_in = self.end()
        self.f = self.muscle.step(h, self.x_in, self.v_in, *extra)
        return self.f

    def close(self):
        self.muscle.close()


def step(model, data, muscles: list[TendonMuscle], extra: list[tuple] | None = None) -> None:
    """One physics step of the coupled system: each muscle's force at t onto its actuator, the
    muscles advanced to t + dt from the bodies at t (with their step inputs `extra`, one tuple
    per muscle), then MuJoCo's step to t + dt."""
    import mujoco
    h = model.opt.timestep
    for m in muscles:
        m.apply()
    for k, m in enumerate(muscles):
        m.advance(h, *(extra[k] if extra else ()))
    mujoco.mj_step(model, data)


def slider_xml(mass: float, k: float, d: float, x_rest: float = 0.0, dt: float = 1e-4,
               integrator: str = "RK4") -> str:
    """A body on a slider (the structure FMU's mass, spring and damper as MuJoCo's joint
    stiffness and damping), a fixed tendon equal to minus the slider's position (so the
    muscle's shortening is the position) and a motor on it. No gravity, no contact."""
    return f"""<mujoco model="slider">
  <option timestep="{dt!r}" integrator="{integrator}" gravity="0 0 0"/>
  <worldbody>
    <body name="mass">
      <joint name="slide" type="slide" axis="1 0 0" stiffness="{k!r}" springref="{x_rest!r}" damping="{d!r}"/>
      <geom type="box" size="0.005 0.005 0.005" mass="{mass!r}" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <tendon>
    <fixed name="muscle"><joint joint="slide" coef="-1"/></fixed>
  </tendon>
  <actuator>
    <motor name="muscle" tendon="muscle" gear="1" ctrllimited="false"/>
  </actuator>
</mujoco>"""


def run_slider(body: dict, settings: dict, t_stop: float, dt: float, fmu: Path | None = None,
               backend: str = "batch") -> dict[str, np.ndarray]:
    """The actuator's system (bodies/actuator.py) with the body in MuJoCo: time, x, v, f on the
    physics steps (the values after each step, under its end). The body starts at its
    x_start, v_start (actuator.at_rest: the resting system)."""
    import mujoco
    model = mujoco.MjModel.from_xml_string(slider_xml(body["m"], body["k"], body["d"], body["x_rest"], dt))
    data = mujoco.MjData(model)
    data.qpos[0], data.qvel[0] = body["x_start"], body["v_start"]
    muscle = TendonMuscle(model, data, "muscle", "muscle", settings, fmu, backend, x_offset=body["x_start"])
    n = int(round(t_stop / dt))
    out = {k: np.empty(n) for k in ("time", "x", "v", "f")}
    try:
        for i in range(n):
            step(model, data, [muscle])
            out["time"][i], out["x"][i], out["v"][i], out["f"][i] = data.time, data.qpos[0], data.qvel[0], muscle.f
    finally:
        muscle.close()
    return out
