"""Machines the stimulation drives, as MuJoCo models coupled to the muscle (docs/bodies.md).
Importing this package (through bodies/mujoco_muscle.py) makes MuJoCo render headless (EGL)
unless MUJOCO_GL says otherwise."""
from muscle_fmu.bodies import mujoco_muscle  # noqa: F401  (sets MUJOCO_GL before mujoco loads)
