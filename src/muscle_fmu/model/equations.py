"""The model's algebraic relations, eqs. (1)-(16) as implemented (docs/model.md).

Plain functions of scalars; the reference solver and the paper's scheme both
call them. `p` is a full parameter dict (see params.resolve).
"""
from __future__ import annotations

import math

from scipy.optimize import brentq

_RTOL_ROOT = 4 * 2.220446049250313e-16  # brentq's smallest allowed rtol


class ModelError(ValueError):
    """A parameter or state outside what the model allows; names the culprit."""


def sigmoid(z: float) -> float:
    """1/(1+exp(-z)) without overflow for any finite z."""
    if z >= 0.0:
        return 1.0 / (1.0 + math.exp(-z))
    e = math.exp(z)
    return e / (1.0 + e)


def k_rec(p) -> float:
    """Calcium recovery rate of eq. (6): alpha is the per-second forgetting factor."""
    return -math.log(p["alpha"])


# --- electrical stage (eqs. 1-2): dq/dt = (v - q/C)/R_in, exact for constant v

def tau_e(p) -> float:
    return p["R_in"] * p["C"]


def charge_after(q0: float, v: float, dt: float, p) -> float:
    """Charge on C after dt at constant electrode voltage v."""
    q_inf = p["C"] * v
    return q_inf + (q0 - q_inf) * math.exp(-dt / tau_e(p))


def current(q: float, v: float, p) -> float:
    """Total electrode current: membrane branch plus extracellular path."""
    return (v - q / p["C"]) / p["R_in"] + v / p["R_ex"]


# --- physiological stage (eqs. 3-9)

def release_rate(q_delayed: float, p) -> float:
    """a_c1 (q' - q_th) zeta_q with q' = |q(t - t_0)|, eqs. (4)-(5)."""
    dq = abs(q_delayed) - p["q_th"]
    return p["a_c1"] * dq * sigmoid(p["s_q"] * dq)


# --- fatigue extensions (docs/model.md, sections 4-5): the releasable SR store sr and the
# force capacity fc, both in [0, 1], both driven by the release from a full store

def store_on(p) -> bool:
    return p["k_sr"] > 0.0


def capacity_on(p) -> bool:
    return p["k_fc"] > 0.0


def activation_on(p) -> bool:
    """The activation stage (docs/model.md, section 7): eq. (8) reads Ca lagged by tau_act."""
    return p["tau_act"] > 0.0


def second_lag_on(p) -> bool:
    """The activation's second lag: Ca_act follows Ca_lag, calcium lagged by tau_act2."""
    return p.get("tau_act2", 0.0) > 0.0


def depression_on(p) -> bool:
    """Force depression after shortening (docs/model.md, section 9)."""
    return p["k_fd"] > 0.0


def buffer_on(p) -> bool:
    """The calcium buffer (docs/model.md, section 10)."""
    return p["k_buf"] > 0.0


def slow_buffer_on(p) -> bool:
    """The second, slow calcium buffer (docs/model.md, section 10a)."""
    return p.get("k_buf2", 0.0) > 0.0


def state_names(p) -> list[str]:
    """Continuous states of the reference: Ca and x_ce, then sr, fc, Ca_act, fd, buf, Ca_lag and buf2 where
    they are on."""
    return (["Ca", "x_ce"] + (["sr"] if store_on(p) else []) + (["fc"] if capacity_on(p) else [])
            + (["Ca_act"] if activation_on(p) else []) + (["fd"] if depression_on(p) else [])
            + (["buf"] if buffer_on(p) else []) + (["Ca_lag"] if second_lag_on(p) else [])
            + (["buf2"] if slow_buffer_on(p) else []))


def buffer_rate(ca: float, buf: float, p, which: str = "") -> float:
    """dbuf/dt = (k_buf/Ca_buf) Ca (1 - buf) - buf/tau_buf: the buffer binds free calcium while it
    has room and gives it back with tau_buf; calcium loses Ca_buf dbuf/dt. which = "2": the slow
    buffer's, the same law with k_buf2, Ca_buf2 and tau_buf2."""
    return p["k_buf" + which] / p["Ca_buf" + which] * ca * (1.0 - buf) - buf / p["tau_buf" + which]


def depression(fd: float, p) -> float:
    """The factor 1/(1 + fd) on the contractile force that the force balance and the viscosity
    read (k_s reads the force before it); 1 with the depression off."""
    return 1.0 / (1.0 + max(fd, 0.0)) if depression_on(p) else 1.0


def depression_rate(fce: float, dx_ce: float, fd: float, p) -> float:
    """dfd/dt = k_fd max(f_ce, 0) max(dx_ce/dt, 0) - fd/tau_fd: the depression grows with the
    contractile element's shortening work and decays with tau_fd (f_ce after the depression)."""
    grow = p["k_fd"] * max(fce, 0.0) * max(dx_ce, 0.0) if depression_on(p) else 0.0
    return grow - fd / p["tau_fd"]


def activation_rate(ca: float, ca_act: float, p) -> float:
    """dCa_act/dt = (Ca - Ca_act)/tau_act: calcium reaching the contractile sites (Ca_lag in
    place of Ca with the second lag on)."""
    return (ca - ca_act) / p["tau_act"]


def second_lag_rate(ca: float, ca_lag: float, p) -> float:
    """dCa_lag/dt = (Ca - Ca_lag)/tau_act2: the activation's second lag."""
    return (ca - ca_lag) / p["tau_act2"]


def store_rate(release_full: float, sr: float, p) -> float:
    """dsr/dt = -k_sr R sr + (1 - sr)/tau_sr, R the release from a full store (>= 0)."""
    return -p["k_sr"] * max(release_full, 0.0) * sr + (1.0 - sr) / p["tau_sr"]


def capacity_rate(release_full: float, fc: float, p) -> float:
    """dfc/dt = -k_fc R fc + (1 - fc)/tau_fc: the same drive as the store, acting on f_max."""
    return -p["k_fc"] * max(release_full, 0.0) * fc + (1.0 - fc) / p["tau_fc"]


EXP_MAX = 700.0   # exp() arguments are capped here: only unphysical states get that far


def f_ce(ca: float, p, th: float | None = None) -> float:
    """Eq. (8)-(9), written so that no exponential can overflow below Ca_th; `th` replaces Ca_th
    (the force-length extension's length-dependent threshold)."""
    d = ca - (p["Ca_th"] if th is None else th)
    a, s = p["a_c2"], p["s_Ca"]
    if d >= 0.0:
        return p["f_max"] * (1.0 - math.exp(-a * d)) * sigmoid(s * d)
    u = -d   # (1 - e^{a u}) / (1 + e^{s u}), numerator and denominator scaled by e^{-s u}
    e_s, e_as = math.exp(-s * u), math.exp(min((a - s) * u, EXP_MAX))
    return p["f_max"] * (e_s - e_as) / (e_s + 1.0)


def df_ce_dCa(ca: float, p, th: float | None = None) -> float:
    d = ca - (p["Ca_th"] if th is None else th)
    a, s = p["a_c2"], p["s_Ca"]
    if d >= 0.0:
        sg = sigmoid(s * d)
        return p["f_max"] * (a * math.exp(-a * d) * sg + (1.0 - math.exp(-a * d)) * s * sg * (1.0 - sg))
    u = -d   # the same scaling as f_ce
    e_s, e_as = math.exp(-s * u), math.exp(min((a - s) * u, EXP_MAX))
    return p["f_max"] * (a * e_as / (1.0 + e_s) + s * (e_s - e_as) / (1.0 + e_s) ** 2)


# --- force-length (docs/model.md, section 6): off by default, the paper's model unchanged

def imposed(p) -> bool:
    """The mechanics: the end displacement imposed (1) or the paper's load spring (0)."""
    return p["mechanics"] == 1.0


def length_factor(x_ce: float, p) -> tuple[float, float]:
    """The active force-length factor exp(-z^2), z = (x_ce - x_opt)/fl_w, and its x_ce slope."""
    w = p["fl_w"]
    if w == 0.0:
        return 1.0, 0.0
    z = (x_ce - p["x_opt"]) / w
    e = math.exp(-z * z) if abs(z) < 27.0 else 0.0
    return e, -2.0 * z / w * e


def threshold(x_ce: float, p) -> tuple[float, float]:
    """Ca_th at the CE length, Ca_th exp(a_cl (x_ce - x_opt)), and its x_ce slope."""
    if p["a_cl"] == 0.0:
        return p["Ca_th"], 0.0
    th = p["Ca_th"] * math.exp(min(p["a_cl"] * (x_ce - p["x_opt"]), EXP_MAX))
    return th, p["a_cl"] * th


def capacity_factor(fc: float, p) -> float:
    """What the capacity multiplies f_ce by: 1 - g_fc (1 - fc); fc itself at g_fc = 1 (fatigue,
    section 5), above 1 for a negative g_fc (a potentiation, section 5a)."""
    return fc if p["g_fc"] == 1.0 else 1.0 - p["g_fc"] * (1.0 - fc)


def active(ca: float, x_ce: float, fc: float, p) -> tuple[float, float, float, float]:
    """The contractile force w FL(x_ce) f_ce(Ca; Ca_th(x_ce)), w = capacity_factor(fc), its slopes
    by Ca and x_ce, and FL f_ce at unit capacity (the capacity's rate term, times g_fc dfc/dt).
    With dCa_fc > 0 the capacity acts on the calcium above Ca_th + dCa_fc only: FL (f_ce(Ca; Ca_th)
    + (w - 1) f_ce(Ca; Ca_th + dCa_fc)), and the rate term's factor is FL f_ce(Ca; Ca_th + dCa_fc)."""
    fc = capacity_factor(fc, p)
    fl, dfl = length_factor(x_ce, p)
    th, dth = threshold(x_ce, p)
    base, slope = f_ce(ca, p, th), df_ce_dCa(ca, p, th)
    if p["dCa_fc"] > 0.0:       # the capacity on the calcium above th + dCa_fc only (section 5b)
        th_hi = th + p["dCa_fc"]
        hi, slope_hi = f_ce(ca, p, th_hi), df_ce_dCa(ca, p, th_hi)
        f, df = base + (fc - 1.0) * hi, slope + (fc - 1.0) * slope_hi
        return fl * f, fl * df, dfl * f - (fl * df * dth if dth else 0.0), fl * hi
    by_x = fc * (dfl * base - (fl * slope * dth if dth else 0.0))
    return fc * fl * base, fc * fl * slope, by_x, fl * base


def passive(x_ce: float, p) -> tuple[float, float]:
    """The parallel element's passive force f_pe exp(-(x_ce - x_opt)/l_pe), rising on stretch, and
    its slope."""
    if p["f_pe"] == 0.0:
        return 0.0, 0.0
    f = p["f_pe"] * math.exp(min(-(x_ce - p["x_opt"]) / p["l_pe"], EXP_MAX))
    return f, -f / p["l_pe"]


# --- mechanical stage (eqs. 10-16)

def k_s(fce: float, p) -> float:
    ks = p["a_ms"] * fce + p["k_s0"]
    if not ks > 0.0:
        raise ModelError(f"series stiffness k_s = a_ms*f_ce + k_s0 = {ks:g} N/m; expected > 0")
    return ks


def k_p(x: float, p) -> float:
    """Parallel spring, active when the muscle is stretched (x < 0)."""
    return p["k_p0"] * sigmoid(-p["s_x"] * x)


def tension(x_ce: float, ks: float, p, f_load: float) -> float:
    """f = (k_l x_ce + f_load) / (1 + k_l/k_s): series spring against load spring + force."""
    return (p["k_l"] * x_ce + f_load) / (1.0 + p["k_l"] / ks)


def end_tension(x_ce: float, ks: float, x: float) -> float:
    """Imposed mechanics: the series spring between the CE and the imposed end, k_s (x_ce - x)."""
    return ks * (x_ce - x)


def displacement(x_ce: float, f: float, ks: float) -> float:
    return x_ce - f / ks


def ce_velocity(net: float, fce: float, g: float, beta: float, p) -> float:
    """Solve c(|dx/dt|) * v_ce = net for v_ce, with dx/dt = beta*v_ce + g.

    c = a_mc1 f_ce exp(-a_mc2 |dx/dt|) + a_mc3 f_ce + c_0 (eq. 13, with the floor of
    docs/model.md section 8). The root is unique when c(u)(u - g) is increasing in u = dx/dt;
    the conditions are checked first.
    """
    A, b, c0 = p["a_mc1"] * fce, p["a_mc2"], viscosity_floor(fce, p)
    if b == 0.0:
        if not A + c0 > 0.0:
            raise ModelError(f"viscosity c = a_mc1*f_ce + a_mc3*f_ce + c_0 = {A + c0:g} N.s/m; expected > 0")
        return net / (A + c0)
    check_viscosity(A, b * abs(g), c0)
    return (_solve_u(A, b, c0, g, beta * net) - g) / beta


def _solve_u(A, b, c0, g, rhs):
    """Root of h(u) = (A e^{-b|u|} + c0)(u - g) - rhs, h increasing: Newton kept inside a bracket."""
    lo, hi = sorted((g + rhs / (c0 + max(A, 0.0)), g + rhs / (c0 + min(A, 0.0))))
    tol = 8e-16 * max(abs(lo), abs(hi), abs(g))   # a few ulps of u's scale; the root may be near 0
    u = min(max(g + rhs / (A * math.exp(-b * abs(g + rhs / (A + c0))) + c0), lo), hi)
    for _ in range(200):
        e = math.exp(-b * abs(u))
        h = (A * e + c0) * (u - g) - rhs
        if h == 0.0:
            return u
        lo, hi = (u, hi) if h < 0.0 else (lo, u)
        u_new = u - h / (c0 + A * e * (1.0 - b * math.copysign(1.0, u) * (u - g)))
        if not lo <= u_new <= hi:
            u_new = 0.5 * (lo + hi)
        if u_new == u or abs(u_new - u) <= tol or hi - lo <= tol:
            return u_new
        u = u_new
    raise ModelError(f"viscosity equation did not converge (a_mc1*f_ce = {A:g}, a_mc2 = {b:g})")


def viscosity_floor(fce: float, p) -> float:
    """The viscosity's velocity-independent part c_0 + a_mc3 f_ce (c_0 itself with a_mc3 = 0)."""
    return p["c_0"] + p["a_mc3"] * fce if p["a_mc3"] > 0.0 else p["c_0"]


def check_viscosity(A: float, kappa: float, c0: float) -> None:
    """Monotonicity of c(u)(u-g), c0 = c_0 + a_mc3 f_ce: A>0 needs c0 > A e^{kappa-2}; A<0
    needs c0 > |A|(1+kappa)."""
    if A > 0.0 and not c0 > A * math.exp(kappa - 2.0):
        raise ModelError(
            f"viscosity not monotonic: c_0 + a_mc3*f_ce = {c0:g} N.s/m must exceed a_mc1*f_ce*e^-2 = "
            f"{A * math.exp(kappa - 2.0):g} N.s/m")
    if A < 0.0 and not c0 > -A * (1.0 + kappa):
        raise ModelError(
            f"viscosity c = a_mc1*f_ce*exp(..) + a_mc3*f_ce + c_0 not positive: c_0 + a_mc3*f_ce = {c0:g} "
            f"N.s/m must exceed |a_mc1*f_ce|*(1 + a_mc2*|g|) = {-A * (1.0 + kappa):g} N.s/m")


def net_force(x_ce: float, fce: float, f: float, x: float, p, fpe: float = 0.0) -> float:
    """Force on the damper: f_ce + f_pe - k_p x_ce - f (eq. 14 with the parallel elements)."""
    return fce + fpe - k_p(x, p) * x_ce - f


def imposed_viscosity(fce: float, v: float, p) -> float:
    """Eq. (13) at the imposed speed dx/dt = v: explicit, so it need only be positive."""
    c = p["a_mc1"] * fce * math.exp(-p["a_mc2"] * abs(v)) + viscosity_floor(fce, p)
    if not c > 0.0:
        raise ModelError(f"viscosity c = a_mc1*f_ce*exp(-a_mc2|v_in|) + a_mc3*f_ce + c_0 = {c:g} N.s/m; "
                         "expected > 0")
    return c


def rest_x_ce(p, f_load: float, x_in: float = 0.0) -> float:
    """x_ce at the resting equilibrium (no charge, no calcium): net force zero. With the
    mechanics imposed, at the end displacement x_in; else under the load spring and f_load."""
    def net(xc):
        fce = active(0.0, xc, 1.0, p)[0]
        ks = k_s(fce, p)
        if imposed(p):
            return net_force(xc, fce, end_tension(xc, ks, x_in), x_in, p, passive(xc, p)[0])
        f = tension(xc, ks, p, f_load)
        return net_force(xc, fce, f, displacement(xc, f, ks), p, passive(xc, p)[0])

    fce0 = f_ce(0.0, p)
    ks = k_s(fce0, p)
    if imposed(p):
        guess = x_in + fce0 / ks
        k_eff = ks
    else:
        guess = (fce0 * (1.0 + p["k_l"] / ks) - f_load) / p["k_l"]
        k_eff = p["k_l"] * ks / (p["k_l"] + ks)
    if p["k_p0"] == 0.0 and p["fl_w"] == 0.0 and p["f_pe"] == 0.0 and p["a_cl"] == 0.0:
        return guess
    span = abs(guess) + abs(fce0) / k_eff + (abs(f_load) / p["k_l"] if not imposed(p) else 0.0) + 1e-12
    lo, hi = guess - 10 * span, guess + 10 * span
    while net(lo) * net(hi) > 0.0 and hi - lo < 10.0:   # the passive force can need a wider bracket
        lo, hi = lo - (hi - lo), hi + (hi - lo)
    return brentq(net, lo, hi, xtol=1e-300, rtol=_RTOL_ROOT, maxiter=500)
