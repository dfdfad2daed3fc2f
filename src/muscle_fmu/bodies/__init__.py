"""Bodies: the structure FMU (a mass on a spring and a damper), the actuator system and its
monolithic reference, the muscle as a MuJoCo tendon actuator, and the machines."""
