"""A walker: a compliant skeleton (two legs joined by a flexible beam) with the muscle spanning
the legs, and feet of different friction. Each twitch bends the beam and draws the feet
together; the beam springs them apart again. Where one foot grips and the other slips, the
slipping foot slides in both phases while the gripping one slides only when the twitch's
peak overcomes it, so the walker creeps towards its slippery foot. Distance and mean speed
come out.

Geometry and scaling (docs/bodies.md): legs 10 mm tall, 20 mm apart, a beam of BEAM_LINKS
rigid links joined by sprung hinges (a discretised elastic beam); planar (x, z, pitch).
The legs carry weights (as Kinjo et al. 2024's biped carries brass wire on its legs) so
that the walker's weight is WEIGHT_RATIO of the muscle's strength (its isometric tetanus,
common.strength), and the beam's stiffness is scaled so that that force alone would bend it
by BEND_MAX: the motion is then the same for a
fitted muscle of a few millinewtons as for the paper's 0.7 N.
"""
from __future__ import annotations

import numpy as np

from muscle_fmu.bodies.machines import common

HEIGHT, SPAN = 0.010, 0.020        # m: leg height, the legs' spacing
BEAM_LINKS = 4                     # rigid links of the beam
ATTACH = 0.004                     # m: the muscle's attachment above the feet
FOOT = 0.0015                      # m: the feet's half length (flat pads: a round foot would roll)
WEIGHT_RATIO = 0.5                 # the walker's weight / the muscle's strength
BEND_MAX = 0.5                     # rad: the beam's total bend under that strength
GRIP, SLIP = 1.0, 0.2              # the feet's friction coefficients (rear grips, front slips)
DT = 1e-4


HINGES = BEAM_LINKS + 2              # in series from leg to leg: each half-beam's links and its leg


def beam_stiffness(force: float) -> float:
    """Each hinge's stiffness [N.m/rad]: the force's moment about the beam, (HEIGHT - ATTACH)
    force, bends the HINGES hinges in series by BEND_MAX in all."""
    return HINGES * force * (HEIGHT - ATTACH) / BEND_MAX


def _half(side: str, sign: int, k: float, damping: float, mass: float, friction: float) -> str:
    """One half of the skeleton from the beam's centre outwards (sign -1: to the rear leg, +1:
    to the front): BEAM_LINKS / 2 links, then the leg, a sprung hinge at the start of each."""
    link = SPAN / BEAM_LINKS
    joint = '<joint name="{}" type="hinge" axis="0 1 0" stiffness="{!r}" damping="{!r}"/>'
    out, close = [], []
    for n in range(BEAM_LINKS // 2):
        out.append(f'<body name="{side}_link{n}" pos="{0.0 if n == 0 else sign * link!r} 0 0">'
                   + joint.format(f"{side}_bend{n}", k, damping)
                   + f'<geom type="capsule" fromto="0 0 0 {sign * link!r} 0 0" size="0.0006" density="1100" '
                     'rgba="0.6 0.6 0.6 1"/>')
        close.append("</body>")
    out.append(f'<body name="{side}" pos="{sign * link!r} 0 0">' + joint.format(f"{side}_bend", k, damping)
               + f'<geom type="box" pos="0 0 {-HEIGHT / 2!r}" size="0.001 0.003 {HEIGHT / 2!r}" density="1100" '
                 'rgba="0.3 0.6 0.3 1"/>'
               + f'<geom name="{side}_foot" type="box" pos="0 0 {-HEIGHT + FOOT / 2!r}" '
                 f'size="{FOOT!r} 0.003 {FOOT / 2!r}" mass="{mass!r}" '
                 f'friction="{friction!r} 0.001 0.0001" rgba="{"0.2 0.4 0.9 1" if sign < 0 else "0.9 0.7 0.2 1"}"/>'
               + f'<site name="{side}_attach" pos="0 0 {-HEIGHT + ATTACH!r}" size="0.0006"/></body>')
    return "".join(out) + "".join(close)


def xml(force: float, rear_friction: float = GRIP, front_friction: float = SLIP, dt: float = DT) -> str:
    """The skeleton as a tree rooted at the beam's centre, so that it is its own mirror image
    as MuJoCo integrates it too (rooted at a leg, the discretisation alone walked it 0.1 mm
    in 1.5 s with equal feet)."""
    mass = WEIGHT_RATIO * force / 9.81 / 2                     # kg per leg (the weights)
    k = beam_stiffness(force)
    damping = 1.5e-3 * k                                       # s: the beam's losses (damping ratio about 0.1)
    halves = _half("rear", -1, k, damping, mass, rear_friction) + _half("front", 1, k, damping, mass, front_friction)
    return f"""<mujoco model="walker">
  <option timestep="{dt!r}" integrator="implicitfast" gravity="0 0 -9.81" cone="elliptic" impratio="10"/>
  <visual><global offwidth="480" offheight="240"/></visual>
  <!-- a contact takes the larger friction of its two geoms: the floor has none, so each foot its own -->
  <default><geom solref="0.001 1" solimp="0.95 0.99 0.0001" condim="3"/></default>
  <worldbody>
    <light pos="0.01 -0.1 0.1" dir="0 1 -1"/>
    <geom name="floor" type="plane" size="0.2 0.05 0.01" friction="0 0 0" rgba="0.9 0.9 0.9 1"/>
    <body name="centre" pos="{SPAN / 2!r} 0 {HEIGHT!r}">
      <joint name="x" type="slide" axis="1 0 0"/><joint name="z" type="slide" axis="0 0 1"/>
      <joint name="pitch" type="hinge" axis="0 1 0"/>
      <geom type="sphere" size="0.0008" density="1100" rgba="0.6 0.6 0.6 1"/>
      {halves}
    </body>
  </worldbody>
{common.muscle_xml("rear_attach", "front_attach", 0.0008)}
</mujoco>"""


SETTLE = 0.05      # s before the first pulse: the walker settles on its feet


def run(stim: dict, params: dict | None = None, duration: float = 2.0, rear_friction: float = GRIP,
        front_friction: float = SLIP, native=None, fmu=None, progress: bool = False, frames: int = 0) -> common.Run:
    """The walker under `stim` for `duration` s: the feet's and the centre's x, the muscle's force."""
    import mujoco
    settings = common.muscle_settings(params, {"train_start": SETTLE, **stim}, duration)
    force = common.strength(settings, native, fmu)
    model = mujoco.MjModel.from_xml_string(xml(force, rear_friction, front_friction))
    data = mujoco.MjData(model)
    rear, front = model.geom("rear_foot").id, model.geom("front_foot").id

    def record(d):
        return {"rear_x": d.geom_xpos[rear, 0], "front_x": d.geom_xpos[front, 0],
                "centre_x": 0.5 * (d.geom_xpos[rear, 0] + d.geom_xpos[front, 0]),
                "gap": d.geom_xpos[front, 0] - d.geom_xpos[rear, 0]}
    cols, shots = common.simulate(model, data, settings, duration, record, native=native, fmu=fmu,
                                  progress=progress, label="walker", frames=frames,
                                  camera=dict(lookat=(SPAN / 2, 0.0, 0.005), distance=0.04, elevation=-5.0,
                                              azimuth=90.0))
    return common.Run(cols, {**summarise(cols, settings), "strength_n": force, "frames": shots})


def summarise(cols: dict, settings: dict) -> dict:
    """Over the train's last half (the steady gait, past the first twitches' transient): the
    mean speed of the feet's midpoint, taken stroboscopically at the pulse onsets (the
    midpoint swings by more within a cycle than it gains per cycle, so ends at other phases
    would bias it), and the gap's range (how far the legs cycle); and the distance from the
    first pulse to the end."""
    t, c = cols["time"], cols["centre_x"]
    start = settings["train_start"]
    end = min(start + settings["train_duration"], t[-1])
    if not t[-1] > start:
        return {"distance_m": 0.0, "speed_m_per_s": 0.0, "speed_cycles": 0.0, "stroke_m": 0.0}
    late = (t >= 0.5 * (start + end)) & (t <= end)
    first = int(np.argmax(t >= start))
    marks = speed_marks(start, end, settings["frequency"])
    x = np.interp(marks, t, c) if len(marks) else np.array([])
    speed = float((x[-1] - x[0]) / (marks[-1] - marks[0])) if len(marks) > 1 else 0.0
    return {"distance_m": float(c[-1] - c[first]), "speed_m_per_s": speed,
            "speed_cycles": float(max(len(marks) - 1, 0)),
            "stroke_m": float(np.ptp(cols["gap"][late])) if late.any() else 0.0}


def speed_marks(start: float, end: float, frequency: float) -> np.ndarray:
    """The pulse onsets the speed is taken between, so that it spans whole cycles: those of the
    train's last half, or, where that holds fewer than two, the train's last two (one cycle);
    none where the run holds no whole cycle (the summary's speed_cycles is then 0)."""
    if not frequency > 0.0:
        return np.array([])
    onsets = start + np.arange(int(np.floor((end - start) * frequency * (1 + 1e-12))) + 1) / frequency
    onsets = onsets[onsets <= end * (1 + 1e-12)]
    late = onsets[onsets >= 0.5 * (start + end)]
    if len(late) >= 2:
        return late
    return onsets[-2:] if len(onsets) >= 2 else np.array([])
