/* Equations (1)-(16) as implemented; see docs/model.md for every reading. */
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "model.h"

#define P(name) (m->r[VR_##name])

static int fail(Model *m, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(m->message, MODEL_MESSAGE_SIZE, fmt, ap);
    va_end(ap);
    return -1;
}

/* 1/(1+exp(-z)) without overflow for any z. */
static double sigmoid(double z)
{
    if (z >= 0.0)
        return 1.0 / (1.0 + exp(-z));
    double e = exp(z);
    return e / (1.0 + e);
}

/* --- physiological stage (eqs. 8-9); calcium itself is in closed form (stages.c) */

#define EXP_MAX 700.0   /* exp() arguments are capped here: only unphysical states get that far */

/* e^{-z} for z >= 0; below 1e-5 its Taylor polynomial, exact to double precision
 * (the viscosity's a_mc2 |dx/dt| is ~1e-11 at the defaults: no exp per Newton step). */
static double decay(double z)
{
    return z < 1e-5 ? 1.0 - z * (1.0 - z * (0.5 - z / 6.0)) : exp(-z);
}

/* f_ce of eq. (8) and its slope df_ce/dCa, from the same two exponentials. */
static double f_ce_slope(const Model *m, double ca, double *slope)
{
    double d = ca - P(Ca_th), a = P(a_c2), s = P(s_Ca);
    if (d >= 0.0) {
        double e_a = exp(-a * d), sg = sigmoid(s * d);
        *slope = P(f_max) * (a * e_a * sg + (1.0 - e_a) * s * sg * (1.0 - sg));
        return P(f_max) * (1.0 - e_a) * sg;
    }
    double u = -d;   /* numerator and denominator scaled by e^{-s u}: no overflow */
    double e_s = exp(-s * u), e_as = exp(fmin((a - s) * u, EXP_MAX));
    *slope = P(f_max) * (a * e_as / (1.0 + e_s) + s * (e_s - e_as) / ((1.0 + e_s) * (1.0 + e_s)));
    return P(f_max) * (e_s - e_as) / (e_s + 1.0);
}

static double f_ce(const Model *m, double ca)
{
    double slope;
    return f_ce_slope(m, ca, &slope);
}

/* --- mechanical stage (eqs. 10-16) */

static int k_s(Model *m, double fce, double *ks)
{
    *ks = P(a_ms) * fce + P(k_s0);
    if (!(*ks > 0.0))
        return fail(m, "series stiffness k_s = a_ms*f_ce + k_s0 = %g N/m; expected > 0", *ks);
    return 0;
}

static double tension(const Model *m, double x_ce, double ks)
{
    return (P(k_l) * x_ce + P(f_load)) / (1.0 + P(k_l) / ks);
}

static double k_p(const Model *m, double x)
{
    return P(k_p0) > 0.0 ? P(k_p0) * sigmoid(-P(s_x) * x) : 0.0;   /* acts when stretched, x < 0 */
}

#define E_MINUS_2 0.1353352832366127   /* e^-2 */

/* c(u)(u - g) increasing in u = dx/dt, so the viscosity equation has one root. */
static int check_viscosity(Model *m, double A, double kappa)
{
    double c0 = P(c_0);
    if (A > 0.0 && !(c0 > A * E_MINUS_2 / decay(kappa)))
        return fail(m, "viscosity not monotonic: c_0 = %g N.s/m must exceed "
                    "a_mc1*f_ce*e^-2 = %g N.s/m", c0, A * E_MINUS_2 / decay(kappa));
    if (A < 0.0 && !(c0 > -A * (1.0 + kappa)))
        return fail(m, "viscosity c = a_mc1*f_ce*exp(..) + c_0 not positive: c_0 = %g N.s/m "
                    "must exceed |a_mc1*f_ce|*(1 + a_mc2*|g|) = %g N.s/m", c0, -A * (1.0 + kappa));
    return 0;
}

/* Root of (A e^{-b|u|} + c0)(u - g) = rhs: Newton kept inside a shrinking bracket. */
static int solve_u(Model *m, double A, double b, double g, double rhs, double *root)
{
    double c0 = P(c_0);
    double lo = g + rhs / (c0 + fmax(A, 0.0)), hi = g + rhs / (c0 + fmin(A, 0.0));
    if (lo > hi) { double t = lo; lo = hi; hi = t; }
    double tol = 8e-16 * fmax(fmax(fabs(lo), fabs(hi)), fabs(g));   /* a few ulps of u's scale */
    double u = fmin(fmax(g + rhs / (A * decay(b * fabs(g + rhs / (A + c0))) + c0), lo), hi);
    for (int k = 0; k < 200; k++) {
        double e = decay(b * fabs(u)), h = (A * e + c0) * (u - g) - rhs;
        if (h == 0.0) { *root = u; return 0; }
        if (h < 0.0) lo = u; else hi = u;
        double un = u - h / (c0 + A * e * (1.0 - b * copysign(1.0, u) * (u - g)));
        if (!(un >= lo && un <= hi))
            un = 0.5 * (lo + hi);
        if (un == u || fabs(un - u) <= tol || hi - lo <= tol) { *root = un; return 0; }
        u = un;
    }
    return fail(m, "viscosity equation did not converge (a_mc1*f_ce = %g, a_mc2 = %g)", A, b);
}

/* dx_ce/dt from c v_ce = net with dx/dt = beta v_ce + g (eqs. 13-14). */
static int ce_velocity(Model *m, double net, double fce, double g, double beta, double *v)
{
    double A = P(a_mc1) * fce, b = P(a_mc2), c0 = P(c_0);
    if (b == 0.0) {
        if (!(A + c0 > 0.0))
            return fail(m, "viscosity c = a_mc1*f_ce + c_0 = %g N.s/m; expected > 0", A + c0);
        *v = net / (A + c0);
        return 0;
    }
    double u = 0.0;
    if (check_viscosity(m, A, b * fabs(g)) || solve_u(m, A, b, g, beta * net, &u))
        return -1;
    *v = (u - g) / beta;
    return 0;
}

int model_ce_rate(Model *m, const PieceValues *c, double x_ce, double *dx_ce, double *speed)
{
    double slope, fresh = f_ce_slope(m, c->ca, &slope), ks;
    double fce = fresh * c->fc;    /* the force capacity scales f_max (exact when it is 1) */
    slope *= c->fc;
    if (k_s(m, fce, &ks))
        return -1;
    double f = tension(m, x_ce, ks), x = x_ce - f / ks;
    double net = fce - k_p(m, x) * x_ce - f;
    double s = ks + P(k_l);
    double g = (P(k_l) * x_ce + P(f_load)) * P(a_ms) * slope * c->dca / (s * s);
    if (P(k_fc) > 0.0)   /* k_s also moves with the capacity: d f_ce/dt = fc f' dCa/dt + f dfc/dt */
        g += (P(k_l) * x_ce + P(f_load)) * P(a_ms) * fresh * c->dfc / (s * s);
    if (ce_velocity(m, net, fce, g, ks / s, dx_ce))
        return -1;
    if (speed)
        *speed = ks / s * *dx_ce + g;
    return 0;
}

/* d(dx_ce/dt) from the differentials of net and g (eqs. 13-14), at the solved rate v:
 * implicit differentiation of (A e^{-b|u|} + c_0)(u - g) = beta net, u = beta v + g. */
static double ce_velocity_change(const Model *m, double fce, double g, double beta, double v, double dnet,
                                 double dg)
{
    double A = P(a_mc1) * fce, b = P(a_mc2), c0 = P(c_0);
    if (b == 0.0)
        return dnet / (A + c0);
    double u = beta * v + g, e = decay(b * fabs(u));
    double du = ((A * e + c0) * dg + beta * dnet) / (c0 + A * e * (1.0 - b * copysign(1.0, u) * (u - g)));
    return (du - dg) / beta;
}

int model_partials(Model *m, Partials *p)
{
    StageValues sv;
    stages_at(m, m->time, &sv);
    const PieceValues *c = &sv.c;
    double slope, fresh = f_ce_slope(m, c->ca, &slope), ks, v;
    double fce = fresh * c->fc;
    if (k_s(m, fce, &ks) || model_ce_rate(m, c, P(x_ce), &v, NULL))
        return -1;
    double kl = P(k_l), s = ks + kl, beta = ks / s, x_ce = P(x_ce);
    double w = kl * x_ce + P(f_load);          /* the springs' load: f = beta w */
    double x = x_ce - w / s;
    double gw = P(a_ms) * slope * c->fc * c->dca / (s * s);   /* g = gw w (model_ce_rate) */
    if (P(k_fc) > 0.0)
        gw += P(a_ms) * fresh * c->dfc / (s * s);
    double kp = k_p(m, x), dkp = P(k_p0) > 0.0 ? -P(s_x) * kp * (1.0 - sigmoid(-P(s_x) * x)) : 0.0;
    const double dw[2] = {kl, 1.0}, dx_ce[2] = {1.0, 0.0};
    for (int j = 0; j < 2; j++) {
        p->f[j] = beta * dw[j];
        p->x[j] = dx_ce[j] - dw[j] / s;
        double dnet = -dkp * p->x[j] * x_ce - kp * dx_ce[j] - p->f[j];
        p->der[j] = ce_velocity_change(m, fce, gw * w, beta, v, dnet, gw * dw[j]);
    }
    return 0;
}

double model_x_scale(const Model *m, double force)
{
    double k_eff = P(k_l) * P(k_s0) / (P(k_l) + P(k_s0)) + P(k_p0);
    return force / k_eff;
}

double model_x(const Model *m, double ca, double fc, double x_ce)
{
    double ks = P(a_ms) * f_ce(m, ca) * fc + P(k_s0);
    return x_ce - tension(m, x_ce, ks) / ks;
}

/* --- electrical stage (eqs. 1-2) */

double model_charge_after(const Model *m, double q0, double v, double dt)
{
    double q_inf = P(C) * v;
    return q_inf + (q0 - q_inf) * exp(-dt / (P(R_in) * P(C)));
}

double model_threshold_time(const Model *m, double q0, double v, double dt)
{
    double q_inf = P(C) * v, a = q0 - q_inf, best = INFINITY;
    for (int k = 0; k < 2 && a != 0.0; k++) {
        double level = k ? -P(q_th) : P(q_th), ratio = (level - q_inf) / a;
        if (ratio > 0.0 && ratio < 1.0) {
            double t = -P(R_in) * P(C) * log(ratio);
            if (t > 1e-9 * P(R_in) * P(C) && t < dt && t < best)   /* not the crossing just left */
                best = t;
        }
    }
    return best;
}

/* --- life cycle */

void model_defaults(Model *m)
{
    /* everything but the delay ring (256 KiB), whose entries past `count` are never read */
    memset(m, 0, offsetof(Model, stim) + offsetof(Stimulus, ring));
    for (unsigned vr = 0; vr < NUM_VARS; vr++)
        m->r[vr] = var_info(vr)->start;
    m->rtol = MODEL_DEFAULT_RTOL;
}

static int in_range(const VarInfo *v, double x)
{
    if (x < v->low || (v->low_open && x == v->low))
        return 0;
    return !(x > v->high || (v->high_open && x == v->high));
}

static void range_text(const VarInfo *v, char *buf, size_t n)
{
    snprintf(buf, n, "%s%g, %g%s", v->low_open ? "(" : "[", v->low, v->high, v->high_open ? ")" : "]");
}

int model_check(Model *m)
{
    char range[64];
    for (unsigned vr = 0; vr < FIRST_OUTPUT; vr++) {
        const VarInfo *v = var_info(vr);
        range_text(v, range, sizeof range);
        if (!isfinite(m->r[vr]))
            return fail(m, "%s = %g is not finite; expected a number in %s %s", v->name, m->r[vr], range, v->unit);
        if (!in_range(v, m->r[vr]))
            return fail(m, "%s = %g %s is outside its range %s", v->name, m->r[vr], v->unit, range);
    }
    if (P(frequency) > 0.0 && !(P(pulse_width) < 1.0 / P(frequency)))
        return fail(m, "pulse_width = %g s must be shorter than the pulse period 1/frequency = %g s",
                    P(pulse_width), 1.0 / P(frequency));
    if ((P(a_c2) - P(s_Ca)) * P(Ca_th) > 700.0)
        return fail(m, "(a_c2 - s_Ca)*Ca_th = %g overflows eq. (8) at rest; expected <= 700",
                    (P(a_c2) - P(s_Ca)) * P(Ca_th));
    double fce0 = f_ce(m, 0.0), ks;
    if (k_s(m, fce0, &ks))
        return -1;
    if (P(a_mc2) > 0.0 && check_viscosity(m, P(a_mc1) * P(f_max), 0.0))
        return -1;
    return check_viscosity(m, P(a_mc1) * fce0, 0.0);
}

/* Net force on the damper at rest (Ca = 0) as a function of x_ce. */
static double rest_net(Model *m, double x_ce, double fce0, double ks)
{
    double f = tension(m, x_ce, ks);
    return fce0 - k_p(m, x_ce - f / ks) * x_ce - f;
}

int model_start(Model *m, double t)
{
    double fce0 = f_ce(m, 0.0), ks;
    if (k_s(m, fce0, &ks))
        return -1;
    double x_ce = (fce0 * (1.0 + P(k_l) / ks) - P(f_load)) / P(k_l);
    if (P(k_p0) > 0.0) {   /* bisection on a bracket wide enough for any k_p in [0, k_p0] */
        double span = fabs(x_ce) + fabs(fce0 - P(f_load)) / P(k_l) + 1e-12;
        double lo = -10.0 * span, hi = 10.0 * span;
        double s_lo = rest_net(m, lo, fce0, ks);
        for (int k = 0; k < 2000 && hi - lo > 4e-16 * fmax(fabs(lo), fabs(hi)); k++) {
            double mid = 0.5 * (lo + hi), s = rest_net(m, mid, fce0, ks);
            if (s == 0.0) { lo = hi = mid; break; }
            if ((s < 0.0) == (s_lo < 0.0)) { lo = mid; s_lo = s; } else hi = mid;
        }
        x_ce = 0.5 * (lo + hi);
    }
    m->time = t;
    m->h = 0.0;
    P(q) = P(q_d) = P(Ca) = 0.0;
    P(sr) = P(fc) = 1.0;
    P(x_ce) = x_ce;
    /* rest: no charge, no calcium, the store full, the capacity whole */
    m->st = (Stages){t, 0.0, 0.0, t, 0.0, 0.0, 0.0, 1.0, 1.0};
    stim_start(&m->stim, m->r, t);
    return 0;
}

/* With a fatigue extension on, the depletion rate of the store (or of the capacity) under
 * the delayed voltage must stay within STORE_MAX_RATE_TAU/tau, where the Taylor panels
 * (fatigue.c) are short enough. Every piece's d lies between levels reached under voltages
 * checked here. `name` is k_sr or k_fc, `what` the state it drains. */
static int check_drain(Model *m, const char *name, double k, const char *what)
{
    double tau = P(R_in) * P(C), d = fabs(P(C) * m->st.v_d) - P(q_th);
    double rate = k * P(a_c1) * fmax(d, 0.0), limit = STORE_MAX_RATE_TAU / tau;
    if (!(rate > limit))
        return 0;
    return fail(m, "fatigue extension: %s = %g L/mol under the delayed electrode voltage %g V depletes "
                "%s at %s*a_c1*(C|v| - q_th) = %g 1/s, above the %g 1/s (%g/tau) its solver "
                "resolves (it would empty in %g s); expected %s <= %g L/mol for this stimulation",
                name, k, m->st.v_d, what, name, rate, limit, STORE_MAX_RATE_TAU, 1.0 / rate, name, k * limit / rate);
}

int model_events(Model *m)
{
    int crossings = stages_anchor(m, m->time);
    if (stim_events(&m->stim, m->r, m->time)) {
        snprintf(m->message, MODEL_MESSAGE_SIZE, "delay history full at t = %.17g s: more than %d pending "
                 "voltage changes within t_0 = %g s", m->time, HISTORY_CAPACITY, P(t_0));
        return -1;
    }
    stages_set_voltages(m);
    if (P(k_sr) > 0.0 && check_drain(m, "k_sr", P(k_sr), "the SR store"))
        return -1;
    if (P(k_fc) > 0.0 && check_drain(m, "k_fc", P(k_fc), "the force capacity"))
        return -1;
    return crossings;
}

int model_outputs_from(Model *m, const StageValues *sv)
{
    P(q) = sv->q;
    P(q_d) = sv->q_d;
    P(Ca) = sv->c.ca;
    P(sr) = sv->c.sr;
    P(fc) = sv->c.fc;
    double fce = f_ce(m, sv->c.ca) * sv->c.fc, ks;
    if (k_s(m, fce, &ks))
        return -1;
    double v = m->stim.v;
    P(f_ce) = fce;
    P(f) = tension(m, P(x_ce), ks);
    P(x) = P(x_ce) - P(f) / ks;
    P(v) = v;
    P(i) = (v - sv->q / P(C)) / P(R_in) + v / P(R_ex);
    P(q_c) = fabs(sv->q);
    P(stretch) = P(k_p0) > 0.0 ? P(x) : 1.0;   /* the stretch switch x = 0 */
    P(time) = m->time;
    return 0;
}

int model_outputs(Model *m)
{
    StageValues sv;
    stages_at(m, m->time, &sv);
    return model_outputs_from(m, &sv);
}

int model_evaluate(Model *m)
{
    StageValues sv;
    stages_at(m, m->time, &sv);
    if (model_outputs_from(m, &sv))
        return -1;
    return model_ce_rate(m, &sv.c, P(x_ce), &P(der_x_ce), NULL);
}

double model_next_event(const Model *m, double after)
{
    return fmin(stim_next_event(&m->stim, m->r, after), stages_next_crossing(m));
}

void model_event_indicators(const Model *m, double z[NUM_EVENT_INDICATORS])
{
    z[0] = P(stretch);   /* set by model_outputs_from */
}
