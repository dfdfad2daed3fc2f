"""The paper's own fixed-step scheme (dt = 1e-5 s), offered for comparison.

Explicit Euler for the RC membrane and the mechanics, the dead time as an
index shift of round(t_0/dt) steps, and eq. (7) for calcium:
Ca_n = dCa/dt'|_n dt + alpha^dt Ca_{n-1}. The voltage is sampled at each
step, so pulse edges are quantised to the grid: that is its main error.
"""
from __future__ import annotations


import numpy as np

from muscle_fmu.model import equations as eq
from muscle_fmu.model.params import resolve
from muscle_fmu.model.reference import Length, ce_speed, outputs_trace
from muscle_fmu.model.stimulus import Charge, voltage_steps
from muscle_fmu.model.traces import COLUMNS, Trace, output_times

DT = 1e-5


def simulate(overrides: dict | None = None, t_stop: float = 0.6, dt_out: float = 1e-4,
             v_ext_steps=(), dt: float = DT, length=None) -> Trace:
    """length (times, x): the imposed end displacement (mechanics = 1), as in reference.simulate."""
    p = resolve(overrides)
    end = None
    if eq.imposed(p):
        end = Length(*length) if length is not None else Length([0.0], [p["x_in"]])
    elif length is not None:
        raise eq.ModelError("an imposed length needs mechanics = 1 (the load spring is mechanics = 0)")
    volts = Charge.build(p, voltage_steps(p, v_ext_steps)).voltage
    n = int(round(t_stop / dt))
    lag = int(round(p["t_0"] / dt))
    decay = p["alpha"] ** dt
    q = np.zeros(n + 1)
    ca, x_ce, sr, fc = np.zeros(n + 1), np.zeros(n + 1), np.ones(n + 1), np.ones(n + 1)
    act = np.zeros(n + 1)     # Ca_act (the activation on), else calcium itself
    fd = np.zeros(n + 1)      # the force depression (0 while it is off)
    buf = np.zeros(n + 1)     # the calcium buffer's bound fraction (0 while it is off)
    ca_lag = np.zeros(n + 1)  # Ca_lag (the second lag on), else calcium itself
    buf2 = np.zeros(n + 1)    # the slow buffer's bound fraction (0 while it is off)
    x_ce[0] = eq.rest_x_ce(p, p["f_load"], end.at(0.0)[0] if end else 0.0)
    for k in range(1, n + 1):
        v = volts((k - 1) * dt)
        q[k] = q[k - 1] + dt * (v - q[k - 1] / p["C"]) / p["R_in"]
        q_d = q[k - lag] if k >= lag else 0.0
        rate = eq.release_rate(q_d, p)
        if eq.store_on(p):       # the extensions (not in the paper), Euler like the mechanics
            sr[k] = sr[k - 1] + dt * eq.store_rate(rate, sr[k - 1], p)
        dfc = eq.capacity_rate(rate, fc[k - 1], p) if eq.capacity_on(p) else 0.0
        fc[k] = fc[k - 1] + dt * dfc
        ca[k] = rate * sr[k - 1] * dt + decay * ca[k - 1]
        if eq.buffer_on(p):     # the buffer binds what calcium loses (Euler)
            buf[k] = buf[k - 1] + dt * eq.buffer_rate(ca[k - 1], buf[k - 1], p)
            ca[k] -= p["Ca_buf"] * (buf[k] - buf[k - 1])
        if eq.slow_buffer_on(p):     # likewise the slow buffer, from the same calcium
            buf2[k] = buf2[k - 1] + dt * eq.buffer_rate(ca[k - 1], buf2[k - 1], p, "2")
            ca[k] -= p["Ca_buf2"] * (buf2[k] - buf2[k - 1])
        dca = (ca[k] - ca[k - 1]) / dt
        if eq.second_lag_on(p):
            ca_lag[k] = ca_lag[k - 1] + dt * eq.second_lag_rate(ca[k - 1], ca_lag[k - 1], p)
        else:
            ca_lag[k] = ca[k]
        if eq.activation_on(p):
            dca = eq.activation_rate(ca_lag[k - 1], act[k - 1], p)
            act[k] = act[k - 1] + dt * dca
        else:
            act[k] = ca[k]
        at = end.at((k - 1) * dt) if end else None
        speed = ce_speed(act[k], x_ce[k - 1], dca, p, p["f_load"], fc[k], dfc, at, fd[k - 1])
        if eq.depression_on(p):
            fce = eq.depression(fd[k - 1], p) * eq.active(act[k], x_ce[k - 1], fc[k], p)[0]
            fd[k] = fd[k - 1] + dt * eq.depression_rate(fce, speed, fd[k - 1], p)
        x_ce[k] = x_ce[k - 1] + dt * speed
    states = {"Ca": ca, "x_ce": x_ce, "sr": sr, "fc": fc, "Ca_act": act, "fd": fd, "buf": buf, "Ca_lag": ca_lag,
              "buf2": buf2}
    return _sampled(p, volts, q, states, output_times(t_stop, dt_out), dt, end)


def _sampled(p, volts, q, states, t_out, dt, end=None) -> Trace:
    idx = np.minimum(np.rint(t_out / dt).astype(int), len(q) - 1)
    y = np.column_stack([states[n][idx] for n in eq.state_names(p)])
    ends = [end.at(t)[0] for t in idx * dt] if end else None
    trace = outputs_trace(p, t_out, q[idx], [volts(t) for t in t_out], y, ends)
    if not all(np.isfinite(trace[c]).all() for c in COLUMNS):
        raise eq.ModelError("the paper's fixed-step scheme diverged; use the reference solver")
    return trace
