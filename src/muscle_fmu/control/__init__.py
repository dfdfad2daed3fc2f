"""Control: the PI force controller (its law, the pythonfmu FMUs and the native twin), the pulse
schedule and the stimulator FMU that plays it, the closed loop and its masters, and the
systems (SSPs) of the muscle with a controller or a stimulator."""
