"""Stimulation planning: the pulse schedule that makes a muscle produce a force profile."""
