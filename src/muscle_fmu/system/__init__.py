"""The muscle in a loop: a force controller FMU (pythonfmu), the muscle and controller as
one SSP system, and the masters that run it."""
