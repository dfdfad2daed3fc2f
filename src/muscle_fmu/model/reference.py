"""Converged reference solution of the continuous-time model.

The electrical stage is solved in closed form (stimulus.Charge). Calcium and
the contractile-element shortening are integrated with scipy's solve_ivp on
pieces whose ends are every delayed voltage edge and every threshold crossing
of the delayed charge, so no discontinuity or kink lies inside a piece, and
the few-ns window around each crossing in which the sigmoid of eq. (5)
switches the release is a piece of its own (an adaptive step over it would
miss it). The stretch switch of k_p (x = 0) is located as a solve_ivp event.
"""
from __future__ import annotations


import numpy as np
from scipy.integrate import solve_ivp

from muscle_fmu.model import equations as eq
from muscle_fmu.model.params import resolve
from muscle_fmu.model.stimulus import Charge, voltage_steps
from muscle_fmu.model.traces import Trace, output_times

RTOL = 1e-12


def rhs_factory(p, charge: Charge, length: "Length | None" = None, end_of=None):
    """y = [Ca, x_ce], then sr (store on, k_sr > 0), fc (capacity on, k_fc > 0), Ca_act
    (activation on, tau_act > 0), which eq. (8) then reads instead of Ca, fd (force
    depression on, k_fd > 0), buf (calcium buffer on, k_buf > 0), Ca_lag (the second
    lag on, tau_act2 > 0), which Ca_act then follows instead of Ca, and buf2 (the slow buffer
    on, k_buf2 > 0). With the mechanics imposed, `length` gives the end displacement and
    velocity at each time, or `end_of(t, y)` from the state (a body's states after the muscle's: bodies/actuator.py)."""
    at = {name: k for k, name in enumerate(eq.state_names(p))}
    kr, t0, f_load = eq.k_rec(p), p["t_0"], p["f_load"]
    store, capacity, activation = eq.store_on(p), eq.capacity_on(p), eq.activation_on(p)
    depression, buffer, second = eq.depression_on(p), eq.buffer_on(p), eq.second_lag_on(p)
    slow = eq.slow_buffer_on(p)

    def rhs(t, y):
        ca, x_ce = y[0], y[1]
        release = eq.release_rate(charge.q(t - t0), p)
        sr = y[at["sr"]] if store else 1.0
        fc = y[at["fc"]] if capacity else 1.0
        dca = release * sr - kr * ca
        dbuf = eq.buffer_rate(ca, y[at["buf"]], p) if buffer else 0.0
        dca -= p["Ca_buf"] * dbuf if buffer else 0.0
        dbuf2 = eq.buffer_rate(ca, y[at["buf2"]], p, "2") if slow else 0.0
        dca -= p["Ca_buf2"] * dbuf2 if slow else 0.0
        dfc = eq.capacity_rate(release, fc, p) if capacity else 0.0
        # the calcium eq. (8) reads and its rate: Ca_act with the activation on, else Ca
        ca_l = y[at["Ca_lag"]] if second else ca      # what Ca_act follows
        ca_f, dca_f = (y[at["Ca_act"]], eq.activation_rate(ca_l, y[at["Ca_act"]], p)) if activation else (ca, dca)
        end = length.at(t) if length is not None else end_of(t, y) if end_of is not None else None
        fd = y[at["fd"]] if depression else 0.0
        dx_ce = ce_speed(ca_f, x_ce, dca_f, p, f_load, fc, dfc, end, fd)
        out = [dca, dx_ce]
        if store:
            out.append(eq.store_rate(release, sr, p))
        if capacity:
            out.append(dfc)
        if activation:
            out.append(dca_f)
        if depression:
            fce = eq.depression(fd, p) * eq.active(ca_f, x_ce, fc, p)[0]
            out.append(eq.depression_rate(fce, dx_ce, fd, p))
        if buffer:
            out.append(dbuf)
        if second:
            out.append(eq.second_lag_rate(ca, ca_l, p))
        if slow:
            out.append(dbuf2)
        return out
    return rhs


def ce_speed(ca, x_ce, dca, p, f_load, fc=1.0, dfc=0.0, end=None, fd=0.0):
    """dx_ce/dt from the force balance, eq. (14), with c from eq. (13); the force capacity fc
    scales f_ce (and so k_s, whose rate gets the term of dfc/dt). end = (x, v): the imposed
    end displacement and velocity (mechanics = 1), where eq. (13) is explicit. fd: the force
    depression, which divides the force the balance and the viscosity read, not k_s's."""
    fce, by_ca, by_x, fresh = eq.active(ca, x_ce, fc, p)
    ks = eq.k_s(fce, p)
    fpe = eq.passive(x_ce, p)[0]
    fa = eq.depression(fd, p) * fce
    if end is not None:
        x, v = end
        net = eq.net_force(x_ce, fa, eq.end_tension(x_ce, ks, x), x, p, fpe)
        return net / eq.imposed_viscosity(fa, v, p)
    f = eq.tension(x_ce, ks, p, f_load)
    x = eq.displacement(x_ce, f, ks)
    net = eq.net_force(x_ce, fa, f, x, p, fpe)
    dks = p["a_ms"] * by_ca * dca                      # the paper's, exactly, with fc = 1
    if dfc:
        dks += p["a_ms"] * fresh * p["g_fc"] * dfc
    s = ks + p["k_l"]
    w = p["k_l"] * x_ce + f_load
    g = w * dks / (s * s)                              # dx/dt = beta*v_ce + g
    beta = ks / s + (w * p["a_ms"] * by_x / (s * s) if by_x else 0.0)
    if not beta > 0.0:
        raise eq.ModelError(f"the force-length slope makes the muscle's speed fall as its CE shortens "
                            f"(dx/dx_ce = {beta:g}); expected > 0: lower a_ms or widen fl_w")
    return eq.ce_velocity(net, fa, g, beta, p)


class Length:
    """The imposed end displacement: piecewise linear through knots (t, x), held outside them."""

    def __init__(self, times, values):
        self.t = np.asarray(times, dtype=float)
        self.x = np.asarray(values, dtype=float)
        if self.t.ndim != 1 or len(self.t) != len(self.x) or len(self.t) < 1:
            raise eq.ModelError("the imposed length needs matching 1-D arrays of times and displacements")
        if len(self.t) > 1 and not np.all(np.diff(self.t) > 0.0):
            raise eq.ModelError("the imposed length's times must be strictly increasing")
        self.slope = np.diff(self.x) / np.diff(self.t) if len(self.t) > 1 else np.zeros(0)

    def at(self, t: float, after: bool = True) -> tuple[float, float]:
        """(x_in, v_in) at t; at a knot the slope after it (after=False: before it)."""
        k = int(np.searchsorted(self.t, t, side="right" if after else "left")) - 1
        if k < 0:
            return float(self.x[0]), 0.0
        if k >= len(self.slope):
            return float(self.x[-1]), 0.0
        return float(self.x[k] + self.slope[k] * (t - self.t[k])), float(self.slope[k])

    def breaks(self, t_stop: float, stretch: bool) -> list[float]:
        """The knots, and with k_p's switch on the times where x crosses 0."""
        pts = [t for t in self.t if 0.0 < t < t_stop]
        if stretch:
            for k, v in enumerate(self.slope):
                if v != 0.0:
                    tc = self.t[k] - self.x[k] / v
                    if self.t[k] < tc < self.t[k + 1] and 0.0 < tc < t_stop:
                        pts.append(float(tc))
        return pts


def stiffness_rate(p) -> float:
    """Largest mechanical rate (1/s): (stiffest spring path) / (smallest viscosity)."""
    spring = p["k_s0"] if eq.imposed(p) else p["k_l"] * p["k_s0"] / (p["k_l"] + p["k_s0"])
    return (spring + p["k_p0"] + p["f_pe"] / p["l_pe"]) / p["c_0"]


SIGMOID_WINDOW = 60.0   # zeta_q differs from a step by < e^-60 where s_q |q' - q_th| > 60


def breakpoints(p, charge: Charge, t_stop: float) -> list[float]:
    t0 = p["t_0"]
    pts = {0.0, t_stop}
    pts.update(t + t0 for t in charge.times)
    for t in charge.threshold_crossings(p["q_th"], t_stop):
        speed = abs(p["C"] * charge.voltage(t) - charge.q(t)) / eq.tau_e(p)   # |dq/dt| there
        half = SIGMOID_WINDOW / (p["s_q"] * speed)
        pts.update((t + t0 - half, t + t0, t + t0 + half))
    return sorted(t for t in pts if 0.0 <= t <= t_stop)


def simulate(overrides: dict | None = None, t_stop: float = 0.6, dt_out: float = 1e-4,
             v_ext_steps=(), rtol: float = RTOL, method: str | None = None, f_load_steps=(),
             length=None) -> Trace:
    """Reference trace on the grid k*dt_out, k = 0..t_stop/dt_out. f_load_steps [(t, N)]: the
    load force from t on (before the first: the settings' f_load; the muscle starts at rest
    under it). length (times, x): the imposed end displacement, piecewise linear (mechanics = 1;
    without it the settings' x_in is held)."""
    p = resolve(overrides)
    charge = Charge.build(p, voltage_steps(p, v_ext_steps))
    if method is None:
        # imposed: the series spring alone holds x_ce (rate k_s/c, 1e4/s for a rat muscle, 2.6e6/s
        # for the paper's), where DOP853's step control loses 1e-5 N; on the paper's tendon Radau
        # misses 2e-4 N at rtol 1e-10 (2e-5 at 1e-12), LSODA 5.4e-8 N at 1e-12, while BDF at a
        # tenth of rtol is within 1.8e-9 N of the batch library converged (both 1e-10 elsewhere)
        if eq.imposed(p):
            method, rtol = "BDF", rtol / 10
        else:
            method = "Radau" if stiffness_rate(p) * t_stop > 1e4 else "DOP853"
    t_out = output_times(t_stop, dt_out)
    t_end = max(t_stop, t_out[-1])       # k*dt_out may round above t_stop
    pts = set(breakpoints(p, charge, t_end))
    if eq.imposed(p):
        if f_load_steps:
            raise eq.ModelError("f_load steps act on the load spring; with mechanics = 1 impose a length")
        length = Length(*length) if length is not None else Length([0.0], [p["x_in"]])
        pts |= set(length.breaks(t_end, p["k_p0"] > 0.0))
        y_out = _integrate(p, charge, sorted(pts), t_out, rtol, method, length=length)
        return _outputs(p, charge, t_out, y_out, length=length)
    if length is not None:
        raise eq.ModelError("an imposed length needs mechanics = 1 (the load spring is mechanics = 0)")
    load = _load(p, f_load_steps)
    pts = sorted(pts | {t for t, _ in f_load_steps if 0.0 < t < t_end})
    y_out = _integrate(p, charge, pts, t_out, rtol, method, load)
    return _outputs(p, charge, t_out, y_out, load)


class _Load:
    """f_load from steps [(t, N)] (before the first: p's): the parameters in effect."""

    def __init__(self, p, steps):
        self.p, self.times = p, np.array([t for t, _ in sorted(steps)])
        self.values = [p["f_load"]] + [float(v) for _, v in sorted(steps)]

    def segment(self, t):
        """Which load value holds at t (a step's own time is after it)."""
        return np.searchsorted(self.times, t, side="right")

    def __call__(self, t) -> dict:
        return {**self.p, "f_load": self.values[int(self.segment(t))]}


def _load(p, steps):
    return _Load(p, steps) if steps else None


def _integrate(p, charge, pts, t_out, rtol, method, load=None, length=None):
    atol = tolerances(p, rtol)
    y = rest_state(p, length.at(0.0)[0] if length is not None else 0.0)
    if length is not None:
        return _integrate_from_the_end(p, charge, length, pts, t_out, y, rtol, atol, method)
    rhs = rhs_factory(p, charge)
    y_out = np.empty((len(t_out), len(y)))
    y_out[0] = y
    events = _stretch_event(p)
    for a, b in zip(pts[:-1], pts[1:]):
        if load is not None:                 # each piece under the load in effect in it
            pp = load(0.5 * (a + b))
            rhs, new = rhs_factory(pp, charge), _stretch_event(pp)
            if new is not None and events is not None:
                new.direction = events.direction
            events = new
        y = integrate_piece(rhs, a, b, y, t_out, y_out, rtol, atol, method, events)
    return y_out


def _integrate_from_the_end(p, charge, length, pts, t_out, y, rtol, atol, method):
    """At an imposed length: x_ce integrated as x_ce - x_in(t), the series stretch that makes
    the force, so that the tolerance is relative to it and not to the length's origin (the
    paper's k_s0 6e6 N/m turns 1e-15 m into 1e-8 N); x_ce in the columns returned. Each piece
    ends at a knot, so x_in is linear in it (the switch of k_p is a breakpoint too)."""
    def piece(b):
        def end(t, _y=None):
            return length.at(t, after=t < b)           # at the piece's end, its own slope
        rhs = rhs_factory(p, charge, end_of=end)

        def relative(t, z):
            x, v = end(t)
            d = rhs(t, [z[0], z[1] + x, *z[2:]])
            return [d[0], d[1] - v, *d[2:]]
        return relative
    z = np.array([y[0], y[1] - length.at(0.0)[0], *y[2:]])
    z_out = np.empty((len(t_out), len(z)))
    z_out[0] = z
    for a, b in zip(pts[:-1], pts[1:]):
        z = integrate_piece(piece(b), a, b, z, t_out, z_out, rtol, atol, method)
    z_out[:, 1] += [length.at(t)[0] for t in t_out]
    return z_out


def rest_state(p, x_in: float = 0.0) -> np.ndarray:
    """The states at rest: no calcium, x_ce at equilibrium, the store full, the capacity whole,
    no depression, the buffers empty."""
    rest = {"Ca": 0.0, "x_ce": eq.rest_x_ce(p, p["f_load"], x_in), "sr": 1.0, "fc": 1.0, "Ca_act": 0.0,
            "fd": 0.0, "buf": 0.0, "Ca_lag": 0.0, "buf2": 0.0}
    return np.array([rest[n] for n in eq.state_names(p)])


ATOL = {"Ca": 1e-13, "x_ce": 1e-14, "sr": 1e-13, "fc": 1e-13, "Ca_act": 1e-13, "fd": 1e-13, "buf": 1e-13,
        "Ca_lag": 1e-13, "buf2": 1e-13}   # at rtol = RTOL


def tolerances(p, rtol: float = RTOL) -> list[float]:
    """Absolute tolerances of the states, scaled with rtol."""
    return [ATOL[n] * rtol / RTOL for n in eq.state_names(p)]


def integrate_piece(rhs, a, b, y, t_out, y_out, rtol, atol, method, events=None):
    """Integrate a..b (restarting at stretch events); fill y_out for a < t <= b."""
    while True:
        idx = np.nonzero((t_out > a) & (t_out <= b))[0]
        t_eval = np.unique(np.append(t_out[idx], b))
        with np.errstate(invalid="ignore"):   # scipy's first-step guess divides 0/0 at rest
            sol = solve_ivp(rhs, (a, b), y, method=method, rtol=rtol, atol=atol,
                            t_eval=t_eval, events=events)
        if sol.status < 0:
            raise eq.ModelError(f"reference solver failed at t = {sol.t[-1]:g} s: {sol.message}")
        ys = np.asarray(sol.y).reshape(len(y), -1)       # no output point reached: an empty list
        reached = min(ys.shape[1], len(idx))
        y_out[idx[:reached]] = ys.T[:reached]
        if sol.status == 0:
            return sol.y[:, -1]
        # x crossed 0: restart there, watching for the crossing back
        te, ye = sol.t_events[0][-1], sol.y_events[0][-1]
        events.direction = -(events.direction or _slope_sign(rhs, te, ye))
        a, y = te, ye


def _slope_sign(rhs, t, y):
    return 1.0 if rhs(t, y)[1] > 0 else -1.0


def _stretch_event(p):
    if p["k_p0"] == 0.0:
        return None

    names = eq.state_names(p)

    def x_event(t, y):
        ca, x_ce = y[0], y[1]
        fc = y[names.index("fc")] if eq.capacity_on(p) else 1.0
        ca_f = y[names.index("Ca_act")] if eq.activation_on(p) else ca
        ks = eq.k_s(eq.active(ca_f, x_ce, fc, p)[0], p)
        return eq.displacement(x_ce, eq.tension(x_ce, ks, p, p["f_load"]), ks)
    x_event.terminal = True
    x_event.direction = 0.0
    return x_event


def _outputs(p, charge, t_out, y_out, load=None, length=None) -> Trace:
    q = [charge.q(t) for t in t_out]
    v = [charge.voltage(t) for t in t_out]
    if load is None:
        ends = [length.at(t)[0] for t in t_out] if length is not None else None
        return outputs_trace(p, t_out, q, v, y_out, ends)
    seg, q, v = load.segment(t_out), np.asarray(q), np.asarray(v)
    parts = [outputs_trace({**p, "f_load": load.values[s]}, t_out[seg == s], q[seg == s], v[seg == s],
                           y_out[seg == s]) for s in np.unique(seg)]
    return Trace({c: np.concatenate([r[c] for r in parts]) for c in parts[0].data})


def outputs_trace(p, t_out, q, v, y, ends=None) -> Trace:
    """All outputs from charge, voltage and the states y (columns eq.state_names(p)) at each
    output time; ends: the imposed end displacement there (mechanics = 1; else p's x_in)."""
    y = np.atleast_2d(np.asarray(y, dtype=float))
    states = dict(zip(eq.state_names(p), y.T))
    ca, x_ce = states["Ca"], states["x_ce"]
    ca_f = states.get("Ca_act", ca)            # what eq. (8) reads
    cols = {k: np.empty(len(t_out)) for k in ("f", "x", "v", "i", "q_c", "Ca", "Ca_act", "f_ce")}
    for name in ("sr", "fc"):
        cols[name] = states[name] if name in states else np.ones(len(t_out))
    cols["buf"] = states["buf"] if "buf" in states else np.zeros(len(t_out))
    imposed = eq.imposed(p)
    fd = states.get("fd", np.zeros(len(t_out)))
    for n in range(len(t_out)):
        fce = eq.active(ca_f[n], x_ce[n], cols["fc"][n], p)[0]
        ks = eq.k_s(fce, p)                    # before the depression
        fce *= eq.depression(fd[n], p)
        if imposed:
            x = ends[n] if ends is not None else p["x_in"]
            f = eq.end_tension(x_ce[n], ks, x)
        else:
            f = eq.tension(x_ce[n], ks, p, p["f_load"])
            x = eq.displacement(x_ce[n], f, ks)
        cols["f"][n], cols["x"][n] = f, x
        cols["v"][n], cols["i"][n], cols["q_c"][n] = v[n], eq.current(q[n], v[n], p), abs(q[n])
        cols["Ca"][n], cols["Ca_act"][n], cols["f_ce"][n] = ca[n], ca_f[n], fce
    return Trace({"time": t_out, **cols})
