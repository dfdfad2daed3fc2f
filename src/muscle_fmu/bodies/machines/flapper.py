"""A flapping robot (the seed paper's named application): a fin on a hinge in water, pulled
one way by the muscle through a lever and returned by a torsional spring. Each twitch is a
flap; the stimulation's amplitude and frequency go in; the flapping amplitude, its
frequency and the mean fluid force along the swimming axis (thrust) come out.

Geometry and scaling (docs/bodies.md): a 20 x 10 x 0.5 mm plate (density 1100 kg/m^3, a
silicone or hydrogel fin), its hinge on a base held by a stiff tether along x (a force
transducer: the thrust is the mean fluid force on that axis); the muscle's line acts at
LEVER = 3 mm from the hinge; the return spring is scaled to the muscle's strength (its
isometric tetanus, common.strength) so that it would hold the fin at THETA_MAX = 0.5 rad
whatever the fitted force. In
water (density 1000, viscosity 1e-3 Pa.s: MuJoCo's ellipsoid fluid model), no gravity (a
neutrally buoyant swimmer in the horizontal plane).
"""
from __future__ import annotations

import numpy as np

from muscle_fmu.bodies.machines import common

FIN = (0.020, 0.010, 0.0005)       # m: length from the hinge, height, thickness
DENSITY = 1100.0                   # kg/m^3: the fin
LEVER = 0.003                      # m: the muscle's moment arm about the hinge
THETA_MAX = 0.5                    # rad: where the muscle's strength alone would hold the fin
DAMPING = 2e-6                     # N.m.s/rad: the hinge's own losses
TETHER = (1e3, 2.0)                # N/m, N.s/m: the base's mount along x (the transducer)
WATER = (1000.0, 1e-3)             # kg/m^3, Pa.s
DT = 1e-4                          # s


def spring(force: float) -> float:
    """The return spring [N.m/rad]: the muscle's strength at the lever holds the fin at THETA_MAX."""
    return force * LEVER / THETA_MAX


def xml(force: float, fluid: bool = True, damping: float = DAMPING, dt: float = DT, lossless: bool = False) -> str:
    """lossless: no fluid, no damping anywhere, RK4 and MuJoCo's energy computed (the check
    that the muscle's work all goes into the fin's and the tether's energy)."""
    length, height, thick = FIN
    density, viscosity = WATER if fluid and not lossless else (0.0, 0.0)
    damping, tether = (0.0, 0.0) if lossless else (damping, TETHER[1])
    options = 'integrator="RK4"><flag energy="enable"/></option>' if lossless else 'integrator="implicitfast"/>'
    return f"""<mujoco model="flapper">
  <option timestep="{dt!r}" gravity="0 0 0" density="{density!r}" viscosity="{viscosity!r}" {options}
  <visual><global offwidth="480" offheight="320"/></visual>
  <worldbody>
    <light pos="0 0 0.2" dir="0 0 -1"/>
    <site name="anchor" pos="0.012 {LEVER!r} 0" size="0.0008" rgba="0.8 0.2 0.2 1"/>
    <body name="base">
      <joint name="tether" type="slide" axis="1 0 0" stiffness="{TETHER[0]!r}" damping="{tether!r}"/>
      <geom type="box" size="0.003 0.003 0.006" density="1000" rgba="0.4 0.4 0.4 1" contype="0" conaffinity="0"
            fluidshape="none"/>
      <body name="fin">
        <joint name="hinge" type="hinge" axis="0 0 1" stiffness="{spring(force)!r}" damping="{damping!r}"/>
        <geom name="fin" type="box" pos="{-length / 2!r} 0 0" size="{length / 2!r} {thick / 2!r} {height / 2!r}"
              density="{DENSITY!r}" rgba="0.2 0.5 0.9 1" contype="0" conaffinity="0" fluidshape="ellipsoid"/>
        <geom type="cylinder" fromto="0 0 0 0 {LEVER!r} 0" size="0.0004" density="{DENSITY!r}" contype="0"
              conaffinity="0" fluidshape="none"/>
        <site name="lever" pos="0 {LEVER!r} 0" size="0.0008" rgba="0.8 0.2 0.2 1"/>
      </body>
    </body>
  </worldbody>
{common.muscle_xml("anchor", "lever", 0.0006)}
</mujoco>"""


def run(stim: dict, params: dict | None = None, duration: float = 1.0, fluid: bool = True, native=None,
        fmu=None, controller=None, progress: bool = False, frames: int = 0, damping: float = DAMPING,
        lossless: bool = False) -> common.Run:
    """The flapper under `stim` (the muscle's amplitude, frequency, pulse_width, train_start,
    train_duration) for `duration` s; `controller(t, amplitude_rad) -> volts` (called once per
    stimulation period) sets the pulse amplitude; frames > 0 also renders that many frames."""
    import mujoco
    settings = common.muscle_settings(params, stim, duration)
    force = common.strength(settings, native, fmu)
    model = mujoco.MjModel.from_xml_string(xml(force, fluid, damping, lossless=lossless))
    data = mujoco.MjData(model)
    hinge, tether = model.joint("hinge").dofadr[0], model.joint("tether").dofadr[0]
    angle, tendon = model.joint("hinge").qposadr[0], model.tendon("muscle").id

    def record(d):
        row = {"angle": d.qpos[angle], "omega": d.qvel[hinge], "thrust": -d.qfrc_fluid[tether],
               "tendon_length": d.ten_length[tendon]}
        if lossless:
            row["energy"] = d.energy[0] + d.energy[1]
        return row
    cols, shots = common.simulate(model, data, settings, duration, record, native=native, fmu=fmu,
                                  controller=controller, progress=progress, label="flapper", frames=frames,
                                  camera=dict(lookat=(-0.006, 0.003, 0.0), distance=0.035, elevation=-90.0,
                                              azimuth=90.0))
    summary = summarise(cols, settings)
    return common.Run(cols, {**summary, "strength_n": force, "frames": shots})


def summarise(cols: dict, settings: dict) -> dict:
    """Flapping amplitude (half the angle's range) over the stimulated train's last half,
    the dominant frequency of the angle there, and the mean thrust there."""
    t, angle = cols["time"], cols["angle"]
    start = settings["train_start"] + 0.5 * settings["train_duration"]
    end = min(settings["train_start"] + settings["train_duration"], t[-1])
    w = (t >= start) & (t <= end)
    if w.sum() < 8:
        return {"amplitude_rad": 0.0, "frequency_hz": 0.0, "thrust_n": 0.0}
    a = angle[w] - angle[w].mean()
    pad = 16 * len(a)                              # zero padding: the peak to 1/16 of the bin
    spectrum = np.abs(np.fft.rfft(a * np.hanning(len(a)), pad))
    freqs = np.fft.rfftfreq(pad, t[1] - t[0])
    return {"amplitude_rad": float(0.5 * (angle[w].max() - angle[w].min())),
            "frequency_hz": float(freqs[1:][np.argmax(spectrum[1:])]) if a.any() else 0.0,
            "thrust_n": float(cols["thrust"][w].mean()), "mean_angle_rad": float(angle[w].mean())}
