/* Equations (1)-(16) as implemented; see docs/model.md for every reading. */
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "model.h"

#define P(name) (m->r[VR_##name])

#define SIGMOID_ONE 37.0   /* exp(-37) = 8.5e-17 < 2^-53 */

/* max and min of two numbers for the right-hand side's hot paths, where the operands are
 * finite: inline, where fmax and fmin are library calls (their NaN rules need them). */
static inline double larger(double a, double b) { return a > b ? a : b; }
static inline double smaller(double a, double b) { return a < b ? a : b; }

static int fail(Model *m, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(m->message, MODEL_MESSAGE_SIZE, fmt, ap);
    va_end(ap);
    return -1;
}

/* 1/(1+exp(-z)) without overflow for any z. From z = 37 on, exp(-z) < 2^-53 and 1 + exp(-z)
 * rounds to 1: the value is 1.0 exactly, without the exp (half the calls on a tetanus's plateau). */
static double sigmoid(double z)
{
    if (z >= SIGMOID_ONE)
        return 1.0;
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

/* f_ce of eq. (8) with threshold th (Ca_th, or its value at the CE length) and its slope
 * df_ce/dCa (= -df_ce/dth), from the same two exponentials. */
static inline double f_ce_at(const Model *m, double ca, double th, double *slope)
{
    double d = ca - th, a = P(a_c2), s = P(s_Ca);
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

static double f_ce_slope(const Model *m, double ca, double *slope)
{
    return f_ce_at(m, ca, P(Ca_th), slope);
}

static double f_ce(const Model *m, double ca)
{
    double slope;
    return f_ce_slope(m, ca, &slope);
}

/* --- force-length (docs/model.md, section 6); with fl_w = a_cl = f_pe = 0 the paper's model */

static int length_on(const Model *m)
{
    return P(fl_w) > 0.0 || P(a_cl) != 0.0;
}

/* The force depression's factor 1/(1 + fd) on the contractile force (docs/model.md, section 9);
 * off (k_fd = 0) it is 1, the paper's model. A state a host sets below 0 depresses nothing. */
static inline double depression(const Model *m, double fd)
{
    return P(k_fd) > 0.0 ? 1.0 / (1.0 + larger(fd, 0.0)) : 1.0;
}

/* What the capacity multiplies f_ce by: 1 - g_fc (1 - fc); fc itself at g_fc = 1 (fatigue,
 * section 5 of docs/model.md), above 1 for a negative g_fc (a potentiation, section 5a). */
static inline double capacity_factor(const Model *m, double fc)
{
    return P(g_fc) == 1.0 ? fc : 1.0 - P(g_fc) * (1.0 - fc);
}

/* The contractile force w FL(x_ce) f_ce(Ca; Ca_th(x_ce)), w = capacity_factor(fc), and its slopes
 * (model.h: Active), before the depression fd, and the depression's factor d. With dCa_fc > 0 the
 * capacity acts only on the calcium above th + dCa_fc: FL (f_ce(Ca; th) + (w - 1) f_ce(Ca; th + dCa_fc)). */
static inline void active(const Model *m, double ca, double fc_state, double x_ce, double fd, Active *a)
{
    double fc = capacity_factor(m, fc_state);
    double fl = 1.0, dfl = 0.0, th = P(Ca_th), dth = 0.0, slope;
    if (P(fl_w) > 0.0) {
        double z = (x_ce - P(x_opt)) / P(fl_w);
        fl = fabs(z) < 27.0 ? exp(-z * z) : 0.0;
        dfl = -2.0 * z / P(fl_w) * fl;
    }
    if (P(a_cl) != 0.0) {
        th = P(Ca_th) * exp(fmin(P(a_cl) * (x_ce - P(x_opt)), EXP_MAX));
        dth = P(a_cl) * th;
    }
    double base = f_ce_at(m, ca, th, &slope);
    a->d = depression(m, fd);
    if (P(dCa_fc) > 0.0) {   /* the capacity on the calcium above th + dCa_fc only (section 5b) */
        double slope_hi, hi = f_ce_at(m, ca, th + P(dCa_fc), &slope_hi);
        double f = base + (fc - 1.0) * hi, df = slope + (fc - 1.0) * slope_hi;
        a->fresh = fl * hi;                        /* what the capacity's rate multiplies */
        a->f = fl * f;
        a->by_ca = fl * df;
        a->by_x = dfl * f - fl * df * dth;
        return;
    }
    a->fresh = fl * base;
    a->f = fc * a->fresh;
    a->by_ca = fc * fl * slope;
    a->by_x = fc * (dfl * base - fl * slope * dth);
}

double model_depression_rate(const Model *m, double f_ce, double dx_ce, double fd)
{
    double grow = P(k_fd) > 0.0 ? P(k_fd) * larger(f_ce, 0.0) * larger(dx_ce, 0.0) : 0.0;
    return grow - fd / P(tau_fd);
}

/* The parallel element's passive force f_pe exp(-(x_ce - x_opt)/l_pe) and its slope by x_ce. */
static inline double passive(const Model *m, double x_ce, double *slope)
{
    if (!(P(f_pe) > 0.0)) {
        *slope = 0.0;
        return 0.0;
    }
    double f = P(f_pe) * exp(fmin(-(x_ce - P(x_opt)) / P(l_pe), EXP_MAX));
    *slope = -f / P(l_pe);
    return f;
}

/* The imposed end displacement and velocity at time t (mechanics = 1): in co-simulation the
 * input ramps from the time it was set (x_in + v_in (t - t_in)); in Model Exchange it is
 * the value set. */
void model_end(const Model *m, double t, double *x, double *v)
{
    *v = P(v_in);
    *x = P(x_in) + (m->ramp ? P(v_in) * (t - m->t_in) : 0.0);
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

int model_imposed(const Model *m)
{
    return P(mechanics) == 1.0;
}

double model_state_origin(const Model *m)
{
    double x = 0.0, v;
    if (model_imposed(m))
        model_end(m, m->time, &x, &v);
    return x;
}

static inline double k_p(const Model *m, double x)
{
    return P(k_p0) > 0.0 ? P(k_p0) * sigmoid(-P(s_x) * x) : 0.0;   /* acts when stretched, x < 0 */
}

#define E_MINUS_2 0.1353352832366127   /* e^-2 */

/* The viscosity's velocity-independent part c_0 + a_mc3 f_ce (docs/model.md, section 8):
 * with a_mc3 = 0 it is c_0 itself, the paper's eq. (13). */
static inline double visc_floor(const Model *m, double fce)
{
    return P(a_mc3) > 0.0 ? P(c_0) + P(a_mc3) * fce : P(c_0);
}

/* c(u)(u - g) increasing in u = dx/dt, so the viscosity equation has one root. */
static int check_viscosity(Model *m, double A, double kappa, double c0)
{
    if (A > 0.0 && !(c0 > A * E_MINUS_2 / decay(kappa)))
        return fail(m, "viscosity not monotonic: c_0 + a_mc3*f_ce = %g N.s/m must exceed "
                    "a_mc1*f_ce*e^-2 = %g N.s/m", c0, A * E_MINUS_2 / decay(kappa));
    if (A < 0.0 && !(c0 > -A * (1.0 + kappa)))
        return fail(m, "viscosity c = a_mc1*f_ce*exp(..) + a_mc3*f_ce + c_0 not positive: c_0 + a_mc3*f_ce = "
                    "%g N.s/m must exceed |a_mc1*f_ce|*(1 + a_mc2*|g|) = %g N.s/m", c0, -A * (1.0 + kappa));
    return 0;
}

/* Root of (A e^{-b|u|} + c0)(u - g) = rhs: Newton kept inside a shrinking bracket. */
static int solve_u(Model *m, double A, double b, double c0, double g, double rhs, double *root)
{
    double lo = g + rhs / (c0 + larger(A, 0.0)), hi = g + rhs / (c0 + smaller(A, 0.0));
    if (lo > hi) { double t = lo; lo = hi; hi = t; }
    double tol = 8e-16 * larger(larger(fabs(lo), fabs(hi)), fabs(g));   /* a few ulps of u's scale */
    double u = smaller(larger(g + rhs / (A * decay(b * fabs(g + rhs / (A + c0))) + c0), lo), hi);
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
    double A = P(a_mc1) * fce, b = P(a_mc2), c0 = visc_floor(m, fce);
    if (b == 0.0) {
        if (!(A + c0 > 0.0))
            return fail(m, "viscosity c = a_mc1*f_ce + a_mc3*f_ce + c_0 = %g N.s/m; expected > 0", A + c0);
        *v = net / (A + c0);
        return 0;
    }
    double u = 0.0;
    if (check_viscosity(m, A, b * fabs(g), c0) || solve_u(m, A, b, c0, g, beta * net, &u))
        return -1;
    *v = (u - g) / beta;
    return 0;
}

/* The load spring's rates: dx/dt = beta v_ce + gw w, w = k_l x_ce + f_load (eqs. 10-16
 * differentiated in time): gw from calcium's and the capacity's rates through k_s, beta with
 * the force-length slope of k_s. */
static inline void spring_rates(const Model *m, const PieceValues *c, const Active *a, double x_ce, double ks,
                         double *beta, double *gw)
{
    double s = ks + P(k_l);
    *gw = P(a_ms) * a->by_ca * c->dact / (s * s);
    if (P(k_fc) > 0.0)   /* k_s also moves with the capacity: d f_ce/dt = w f' dCa_act/dt + f g_fc dfc/dt */
        *gw += P(a_ms) * a->fresh * P(g_fc) * c->dfc / (s * s);
    *beta = ks / s;
    if (length_on(m))
        *beta += (P(k_l) * x_ce + P(f_load)) * P(a_ms) * a->by_x / (s * s);
}

/* beta and gw at x_ce for the calcium c (the same as above, with f_ce and k_s recomputed). */
static void spring_rates_at(const Model *m, const PieceValues *c, double x_ce, double *beta, double *gw)
{
    Active a;
    active(m, c->act, c->fc, x_ce, 0.0, &a);   /* k_s reads the force before the depression */
    spring_rates(m, c, &a, x_ce, P(a_ms) * a.f + P(k_s0), beta, gw);
}

int model_ce_rate(Model *m, const PieceValues *c, double t, double x_ce, double fd, double *dx_ce,
                  double *speed, double *force)
{
    Active a;
    double ks, dpe;
    active(m, c->act, c->fc, x_ce, fd, &a);
    if (k_s(m, a.f, &ks))
        return -1;
    double fpe = passive(m, x_ce, &dpe), fa = a.d * a.f;   /* fa: the force balance's, depressed */
    if (force)
        *force = fa;
    if (model_imposed(m)) {   /* eq. (13) at the imposed speed: explicit */
        double x, v;
        model_end(m, t, &x, &v);
        double visc = P(a_mc1) * fa * decay(P(a_mc2) * fabs(v)) + visc_floor(m, fa);
        if (!(visc > 0.0))
            return fail(m, "viscosity c = a_mc1*f_ce*exp(-a_mc2|v_in|) + a_mc3*f_ce + c_0 = %g N.s/m; "
                        "expected > 0", visc);
        *dx_ce = (fa + fpe - k_p(m, x) * x_ce - ks * (x_ce - x)) / visc;
        if (speed)
            *speed = v;
        return 0;
    }
    double f = tension(m, x_ce, ks), x = x_ce - f / ks;
    double net = fa + fpe - k_p(m, x) * x_ce - f, beta, gw;
    spring_rates(m, c, &a, x_ce, ks, &beta, &gw);
    double g = (P(k_l) * x_ce + P(f_load)) * gw;
    if (!(beta > 0.0))
        return fail(m, "the force-length slope makes the muscle's speed fall as its CE shortens "
                    "(dx/dx_ce = %g); expected > 0: lower a_ms or widen fl_w", beta);
    if (ce_velocity(m, net, fa, g, beta, dx_ce))
        return -1;
    if (speed)
        *speed = beta * *dx_ce + g;
    return 0;
}

/* d(dx_ce/dt) from the differentials of net, A = a_mc1 f_ce, beta, g and c0 = c_0 + a_mc3 f_ce
 * (eqs. 13-14), at the solved rate v: implicit differentiation of (A e^{-b|u|} + c0)(u - g) =
 * beta net, u = beta v + g. */
static double ce_velocity_change(const Model *m, double fce, double g, double beta, double v, double net,
                                 const double d[5])
{
    double dnet = d[0], dA = d[1], dbeta = d[2], dg = d[3], dc0 = d[4];
    double A = P(a_mc1) * fce, b = P(a_mc2), c0 = visc_floor(m, fce);
    if (b == 0.0)
        return dnet / (A + c0) - (dA + dc0 != 0.0 ? net * (dA + dc0) / ((A + c0) * (A + c0)) : 0.0);
    double u = beta * v + g, e = decay(b * fabs(u));
    double num = (A * e + c0) * dg + beta * dnet;
    if (dbeta != 0.0 || dA != 0.0)
        num += net * dbeta - e * (u - g) * dA;
    if (dc0 != 0.0)
        num -= (u - g) * dc0;
    double du = num / (c0 + A * e * (1.0 - b * copysign(1.0, u) * (u - g)));
    return (du - dg) / beta - (dbeta != 0.0 ? (u - g) * dbeta / (beta * beta) : 0.0);
}

/* d f_ce / d fd: the force before the depression times d(1/(1 + fd))/d fd. */
static double by_depression(const Model *m, const Active *a, double fd)
{
    return P(k_fd) > 0.0 && fd >= 0.0 ? -a->d * a->d * a->f : 0.0;
}

/* Imposed mechanics: f = k_s (x_ce - x), der = net / c(v), by x_ce, f_load, x_in, v_in, fd. */
static void imposed_partials(const Model *m, const Active *a, double ks, double x_ce, double fd, double t,
                             Partials *p)
{
    double x, v, dpe, kp_slope = 0.0;
    model_end(m, t, &x, &v);
    double fpe = passive(m, x_ce, &dpe), kp = k_p(m, x);
    if (P(k_p0) > 0.0)
        kp_slope = -P(s_x) * kp * (1.0 - sigmoid(-P(s_x) * x));
    double fa = a->d * a->f, fa_x = a->d * a->by_x, fa_d = by_depression(m, a, fd);   /* depressed */
    double e = decay(P(a_mc2) * fabs(v)), visc = P(a_mc1) * fa * e + visc_floor(m, fa);
    double f = ks * (x_ce - x), net = fa + fpe - kp * x_ce - f, dks = P(a_ms) * a->by_x;
    double df[NUM_KNOWNS] = {ks + dks * (x_ce - x), 0.0, -ks, 0.0, 0.0};
    double dnet[NUM_KNOWNS] = {fa_x + dpe - kp - df[0], 0.0, -kp_slope * x_ce - df[2], 0.0, fa_d};
    double dvisc[NUM_KNOWNS] = {P(a_mc1) * fa_x * e + P(a_mc3) * fa_x, 0.0, 0.0,
                                -P(a_mc1) * fa * P(a_mc2) * copysign(1.0, v) * e,
                                P(a_mc1) * fa_d * e + P(a_mc3) * fa_d};
    for (int j = 0; j < NUM_KNOWNS; j++) {
        p->f[j] = df[j];
        p->x[j] = j == 2 ? 1.0 : 0.0;
        p->der[j] = dnet[j] / visc - net * dvisc[j] / (visc * visc);
    }
}

/* der(fd) = k_fd max(f_ce, 0) max(der(x_ce), 0) - fd/tau_fd by the knowns, from f_ce's and
 * der(x_ce)'s partials (p->fce, p->der) at f_ce = fa, der(x_ce) = u. */
static void depression_partials(const Model *m, double fa, double u, Partials *p)
{
    for (int j = 0; j < NUM_KNOWNS; j++) {
        double by_force = fa > 0.0 ? p->fce[j] * larger(u, 0.0) : 0.0;
        double by_speed = u > 0.0 ? larger(fa, 0.0) * p->der[j] : 0.0;
        p->dfd[j] = (P(k_fd) > 0.0 ? P(k_fd) * (by_force + by_speed) : 0.0) - (j == 4 ? 1.0 / P(tau_fd) : 0.0);
    }
}

int model_partials(Model *m, Partials *p)
{
    StageValues sv;
    stages_at(m, m->time, &sv);
    const PieceValues *c = &sv.c;
    double x_ce = P(x_ce), fd = P(fd), ks, v;
    Active a;
    active(m, c->act, c->fc, x_ce, fd, &a);
    if (k_s(m, a.f, &ks) || model_ce_rate(m, c, m->time, x_ce, fd, &v, NULL, NULL))
        return -1;
    double fa = a.d * a.f, fa_x = a.d * a.by_x, fa_d = by_depression(m, &a, fd);   /* depressed */
    p->fce[0] = fa_x;   /* f_ce moves with x_ce only through the force-length */
    p->fce[1] = p->fce[2] = p->fce[3] = 0.0;
    p->fce[4] = fa_d;
    if (model_imposed(m)) {
        imposed_partials(m, &a, ks, x_ce, fd, m->time, p);
        depression_partials(m, fa, v, p);
        return 0;
    }
    double kl = P(k_l), s = ks + kl, beta, gw, dpe;
    spring_rates(m, c, &a, x_ce, ks, &beta, &gw);
    double w = kl * x_ce + P(f_load);          /* the springs' load: f = (ks/s) w */
    double x = x_ce - w / s, fpe = passive(m, x_ce, &dpe);
    double kp = k_p(m, x), dkp = P(k_p0) > 0.0 ? -P(s_x) * kp * (1.0 - sigmoid(-P(s_x) * x)) : 0.0;
    double net = fa + fpe - kp * x_ce - tension(m, x_ce, ks);
    /* with the force-length on, f_ce moves with x_ce, so do k_s and s, and beta and gw through
     * second derivatives of f_ce: those two come from a central difference (they carry a_ms,
     * 3e-9 1/m by default); with it off they do not depend on x_ce */
    double dbeta_x = 0.0, dgw_x = 0.0, dks = P(a_ms) * a.by_x;
    if (length_on(m)) {
        double hx = 1e-5 * (fabs(x_ce) + P(fl_w) + (P(a_cl) != 0.0 ? 1.0 / fabs(P(a_cl)) : 0.0));
        double bp, gp, bm, gm;
        spring_rates_at(m, c, x_ce + hx, &bp, &gp);
        spring_rates_at(m, c, x_ce - hx, &bm, &gm);
        dbeta_x = (bp - bm) / (2.0 * hx);
        dgw_x = (gp - gm) / (2.0 * hx);
    }
    const double dw[2] = {kl, 1.0}, dxc[2] = {1.0, 0.0};
    const double ds[2] = {dks, 0.0};
    const double dbeta[2] = {dbeta_x, length_on(m) ? P(a_ms) * a.by_x / (s * s) : 0.0};
    for (int j = 0; j < 2; j++) {
        p->f[j] = ks / s * dw[j] + (ds[j] != 0.0 ? ds[j] * w * kl / (s * s) : 0.0);
        p->x[j] = dxc[j] - dw[j] / s + (ds[j] != 0.0 ? w * ds[j] / (s * s) : 0.0);
        double dnet = (j == 0 ? fa_x + dpe : 0.0) - dkp * p->x[j] * x_ce - kp * dxc[j] - p->f[j];
        const double d[5] = {dnet, j == 0 ? P(a_mc1) * fa_x : 0.0, dbeta[j],
                             gw * dw[j] + (j == 0 ? w * dgw_x : 0.0), j == 0 ? P(a_mc3) * fa_x : 0.0};
        p->der[j] = ce_velocity_change(m, fa, gw * w, beta, v, net, d);
    }
    /* by fd: only the force balance and the viscosity read the depressed force (k_s does not) */
    const double dd[5] = {fa_d, P(a_mc1) * fa_d, 0.0, 0.0, P(a_mc3) * fa_d};
    p->der[4] = ce_velocity_change(m, fa, gw * w, beta, v, net, dd);
    p->f[2] = p->f[3] = p->x[2] = p->x[3] = p->der[2] = p->der[3] = 0.0;
    p->f[4] = p->x[4] = 0.0;
    depression_partials(m, fa, v, p);
    return 0;
}

double model_x_scale(const Model *m, double force)
{
    double k_eff = model_imposed(m) ? P(k_s0) : P(k_l) * P(k_s0) / (P(k_l) + P(k_s0));
    k_eff += P(k_p0) + (P(f_pe) > 0.0 ? P(f_pe) / P(l_pe) : 0.0);
    return force / k_eff;
}

double model_x(const Model *m, double ca, double fc, double t, double x_ce)
{
    if (model_imposed(m)) {
        double x, v;
        model_end(m, t, &x, &v);
        return x;
    }
    Active a;
    active(m, ca, fc, x_ce, 0.0, &a);   /* k_s: the force before the depression */
    double ks = P(a_ms) * a.f + P(k_s0);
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

int var_in_range(const VarInfo *v, double x)
{
    if (x < v->low || (v->low_open && x == v->low))
        return 0;
    return !(x > v->high || (v->high_open && x == v->high));
}

void var_range_text(const VarInfo *v, char *buf, size_t n)
{
    snprintf(buf, n, "%s%g, %g%s", v->low_open ? "(" : "[", v->low, v->high, v->high_open ? ")" : "]");
}

int model_check(Model *m)
{
    char range[64];
    for (unsigned vr = 0; vr < FIRST_OUTPUT; vr++) {
        const VarInfo *v = var_info(vr);
        var_range_text(v, range, sizeof range);
        if (!isfinite(m->r[vr]))
            return fail(m, "%s = %g is not finite; expected a number in %s %s", v->name, m->r[vr], range, v->unit);
        if (!var_in_range(v, m->r[vr]))
            return fail(m, "%s = %g %s is outside its range %s", v->name, m->r[vr], v->unit, range);
    }
    if (P(frequency) > 0.0 && !(P(pulse_width) < 1.0 / P(frequency)))
        return fail(m, "pulse_width = %g s must be shorter than the pulse period 1/frequency = %g s",
                    P(pulse_width), 1.0 / P(frequency));
    if (P(a_cl) != 0.0 && P(a_c2) > P(s_Ca))
        return fail(m, "a_c2 = %g L/mol with a_cl = %g 1/m: the length-dependent threshold needs a_c2 <= s_Ca "
                    "= %g L/mol, or eq. (8) overflows at short lengths", P(a_c2), P(a_cl), P(s_Ca));
    if ((P(a_c2) - P(s_Ca)) * P(Ca_th) > 700.0)
        return fail(m, "(a_c2 - s_Ca)*Ca_th = %g overflows eq. (8) at rest; expected <= 700",
                    (P(a_c2) - P(s_Ca)) * P(Ca_th));
    if (P(tau_act) > 0.0 && P(tau_act) < TAU_ACT_MIN)
        return fail(m, "tau_act = %g s; expected 0 (the activation off) or at least %g s", P(tau_act), TAU_ACT_MIN);
    if (P(tau_act2) > 0.0 && !(P(tau_act) > 0.0))
        return fail(m, "tau_act2 = %g s with tau_act = 0: the second lag is the activation's; expected tau_act2 = 0 "
                    "or tau_act at least %g s", P(tau_act2), TAU_ACT_MIN);
    if (P(tau_act2) > 0.0 && P(tau_act2) < TAU_ACT_MIN)
        return fail(m, "tau_act2 = %g s; expected 0 (one lag) or at least %g s", P(tau_act2), TAU_ACT_MIN);
    if (P(mechanics) != 0.0 && P(mechanics) != 1.0)
        return fail(m, "mechanics = %g; expected 0 (the load spring) or 1 (the imposed length)", P(mechanics));
    double fce0 = f_ce(m, 0.0), ks;
    if (k_s(m, fce0, &ks))
        return -1;
    /* monotonic in dx/dt for the load spring's implicit eq. (13); imposed, it is explicit */
    /* (the condition is linear in f_ce, a_mc3's part included: its two ends cover the range) */
    if (P(a_mc2) > 0.0 && !model_imposed(m) && check_viscosity(m, P(a_mc1) * P(f_max), 0.0, visc_floor(m, P(f_max))))
        return -1;
    return check_viscosity(m, P(a_mc1) * fce0, 0.0, visc_floor(m, fce0));
}

/* Net force on the damper at rest (Ca = 0) as a function of x_ce, in either mechanics. */
static double rest_net(Model *m, double x_ce, double t)
{
    Active a;
    double dpe;
    active(m, 0.0, 1.0, x_ce, 0.0, &a);   /* at rest: no depression */
    double ks = P(a_ms) * a.f + P(k_s0), fpe = passive(m, x_ce, &dpe);
    if (model_imposed(m)) {
        double x, v;
        model_end(m, t, &x, &v);
        return a.f + fpe - k_p(m, x) * x_ce - ks * (x_ce - x);
    }
    double f = tension(m, x_ce, ks);
    return a.f + fpe - k_p(m, x_ce - f / ks) * x_ce - f;
}

/* The root of rest_net in [lo, hi] (widened until it brackets one), by bisection. */
static double rest_root(Model *m, double lo, double hi, double t)
{
    double s_lo = rest_net(m, lo, t);
    for (int k = 0; k < 60 && (s_lo < 0.0) == (rest_net(m, hi, t) < 0.0); k++) {
        double w = hi - lo;
        lo -= w;
        hi += w;
        s_lo = rest_net(m, lo, t);
    }
    for (int k = 0; k < 2000 && hi - lo > 4e-16 * fmax(fabs(lo), fabs(hi)); k++) {
        double mid = 0.5 * (lo + hi), s = rest_net(m, mid, t);
        if (s == 0.0) return mid;
        if ((s < 0.0) == (s_lo < 0.0)) { lo = mid; s_lo = s; } else hi = mid;
    }
    return 0.5 * (lo + hi);
}

int model_start(Model *m, double t)
{
    double fce0 = f_ce(m, 0.0), ks;
    if (k_s(m, fce0, &ks))
        return -1;
    m->t_in = t;
    P(fd) = 0.0;     /* the depression starts from none */
    double x_ce;
    int extended = length_on(m) || P(f_pe) > 0.0;
    if (model_imposed(m)) {
        double x, v;
        model_end(m, t, &x, &v);
        x_ce = x + fce0 / ks;
        if (extended || P(k_p0) > 0.0) {
            double span = fabs(fce0) / ks + 1e-3 * fabs(x) + 1e-12 + (P(fl_w) > 0.0 ? P(fl_w) : 0.0);
            x_ce = rest_root(m, x_ce - 10.0 * span, x_ce + 10.0 * span, t);
        }
    } else {
        x_ce = (fce0 * (1.0 + P(k_l) / ks) - P(f_load)) / P(k_l);
        if (P(k_p0) > 0.0 && !extended) {   /* bisection on a bracket wide enough for any k_p in [0, k_p0] */
            double span = fabs(x_ce) + fabs(fce0 - P(f_load)) / P(k_l) + 1e-12;
            x_ce = rest_root(m, -10.0 * span, 10.0 * span, t);
        } else if (extended) {
            double span = fabs(x_ce) + fabs(fce0 - P(f_load)) / P(k_l) + 1e-12;
            x_ce = rest_root(m, x_ce - 10.0 * span, x_ce + 10.0 * span, t);
        }
    }
    m->time = t;
    m->h = 0.0;
    P(q) = P(q_d) = P(Ca) = P(Ca_act) = P(buf) = 0.0;
    P(sr) = P(fc) = 1.0;
    P(x_ce) = x_ce;
    /* rest: no charge, no calcium, the store full, the capacity whole, the buffers empty */
    m->st = (Stages){t, 0.0, 0.0, t, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0};
    m->piece_valid = 0;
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

/* With a calcium buffer on, its binding rate k_buf + (k_buf/Ca_buf) total (the total calcium
 * Ca + Ca_buf buf + Ca_buf2 buf2 bounds Ca until the next release) must stay within
 * STORE_MAX_RATE_TAU/tau, where the Taylor panels are short enough (fatigue.c). `which` is ""
 * for the buffer, "2" for the slow one, with its rate k and capacity cap. */
static int check_buffer(Model *m, const char *which, double k, double cap)
{
    double tau = P(R_in) * P(C), total = fabs(m->st.ca) + P(Ca_buf) * m->st.buf + P(Ca_buf2) * m->st.buf2;
    double rate = k + k / cap * total, limit = STORE_MAX_RATE_TAU / tau;
    if (!(rate > limit))
        return 0;
    return fail(m, "calcium buffer: k_buf%s = %g 1/s with Ca_buf%s = %g mol/L binds at k_buf%s (1 + total/Ca_buf%s) "
                "= %g 1/s at t = %g s (the total calcium %g mol/L), above the %g 1/s (%g/tau) its solver resolves; "
                "expected a larger Ca_buf%s or a smaller k_buf%s", which, k, which, cap, which, which, rate, m->time,
                total, limit, STORE_MAX_RATE_TAU, which, which);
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
    if (P(k_buf) > 0.0 && check_buffer(m, "", P(k_buf), P(Ca_buf)))
        return -1;
    if (P(k_buf2) > 0.0 && check_buffer(m, "2", P(k_buf2), P(Ca_buf2)))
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
    P(Ca_act) = sv->c.act;
    P(buf) = sv->c.buf;
    Active a;
    active(m, sv->c.act, sv->c.fc, P(x_ce), P(fd), &a);
    double ks;
    if (k_s(m, a.f, &ks))
        return -1;
    double v = m->stim.v;
    P(f_ce) = a.d * a.f;
    if (model_imposed(m)) {
        double x_end, v_end;
        model_end(m, m->time, &x_end, &v_end);
        P(x) = x_end;
        P(f) = ks * (P(x_ce) - x_end);
    } else {
        P(f) = tension(m, P(x_ce), ks);
        P(x) = P(x_ce) - P(f) / ks;
    }
    P(v) = v;
    P(i) = (v - sv->q / P(C)) / P(R_in) + v / P(R_ex);
    P(q_c) = fabs(sv->q);
    P(x_ce_rel) = P(x_ce) - model_state_origin(m);   /* the FMI state (model.h) */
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
    if (model_ce_rate(m, &sv.c, m->time, P(x_ce), P(fd), &P(der_x_ce), NULL, NULL))
        return -1;
    P(der_x_ce_rel) = P(der_x_ce) - (model_imposed(m) ? P(v_in) : 0.0);
    P(der_fd) = model_depression_rate(m, P(f_ce), P(der_x_ce), P(fd));
    return 0;
}

double model_next_event(const Model *m, double after)
{
    return fmin(stim_next_event(&m->stim, m->r, after), stages_next_crossing(m));
}

void model_event_indicators(const Model *m, double z[NUM_EVENT_INDICATORS])
{
    z[0] = P(stretch);   /* set by model_outputs_from */
}
