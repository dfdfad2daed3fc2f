/* See fatigue.h. On a release piece, with s the time since its start,
 *     d(s) = d_inf + b e^{-a s},   b = d_0 - d_inf,
 *     sr'  = -(g d + r) sr + r,    Ca' = a_c1 d sr - k Ca,    fc' = -(gf d + rf) fc + rf,
 *     Ca_act' = b_act (Ca - Ca_act)
 * (g = k_sr a_c1, r = 1/tau_sr, k = k_rec; gf = k_fc a_c1, rf = 1/tau_fc; b_act = 1/tau_act).
 * The store and the capacity decay as the exponential of an exponential, so there is no
 * closed form: the piece is cut into panels on each of which sr, Ca, fc and Ca_act are
 * Taylor series, summed until the next term is below double rounding. Once b e^{-a s} is
 * negligible the coefficients are constant, and the rest is in closed form (with both the
 * store and the activation on, the panels go on: Ca_act's form would need a third rate). */
#include <math.h>

#include "fatigue.h"
#include "model.h"

#define PANEL 0.25        /* every rate x panel length <= 1/4: about 13 terms reach 2^-60 */
#define TERMS 24          /* at most; (1/4)^24/24! = 4.6e-39 */
#define EPS_TERM 8.673617379884035e-19   /* 2^-60 */
#define TAIL 1e-17        /* |b e^{-a s}| below this times |d_inf|: d is constant */

/* The n-th Taylor coefficient of d * y from those of d (D) and of y (Y). */
static double product(const double *D, const double *Y, int n)
{
    double s = 0.0;
    for (int j = 0; j <= n; j++)
        s += D[j] * Y[n - j];
    return s;
}

static int negligible(double term, double sum)
{
    return fabs(term) <= EPS_TERM * fabs(sum);
}

/* Advance y = (ca, sr, fc, act) over one panel of length h, where b e^{-a s} = B at its
 * start. The series are summed forwards and stopped once two successive terms of all four
 * are below 2^-60 of their sums (a short panel needs few). */
static void panel(CaPiece *p, double a_c1, double B, double h, PieceValues *y)
{
    double D[TERMS], S[TERMS + 1], C[TERMS + 1], F[TERMS + 1], Q[TERMS + 1], term = B;
    D[0] = p->d_inf + B;
    for (int n = 1; n < TERMS; n++) {
        term *= -p->a / n;
        D[n] = term;
    }
    S[0] = y->sr;
    C[0] = y->ca;
    F[0] = y->fc;
    Q[0] = y->act;
    double sum_s = S[0], sum_c = C[0], sum_f = F[0], sum_q = Q[0], hn = 1.0;
    int small = 0;
    for (int n = 0; n < TERMS && small < 2; n++) {
        /* store off (g = 0): sr stays at 1, only S[0] is non-zero and the product is one term */
        double ds = p->g > 0.0 ? product(D, S, n) : D[n] * S[0];
        S[n + 1] = (-p->g * ds - p->r * S[n] + (n == 0 ? p->r : 0.0)) / (n + 1);
        C[n + 1] = (a_c1 * ds - p->k * C[n]) / (n + 1);
        F[n + 1] = p->gf > 0.0 ? (-p->gf * product(D, F, n) - p->rf * F[n] + (n == 0 ? p->rf : 0.0)) / (n + 1)
                               : 0.0;
        Q[n + 1] = p->b > 0.0 ? p->b * (C[n] - Q[n]) / (n + 1) : 0.0;
        hn *= h;
        double ts = S[n + 1] * hn, tc = C[n + 1] * hn, tf = F[n + 1] * hn, tq = Q[n + 1] * hn;
        sum_s += ts;
        sum_c += tc;
        sum_f += tf;
        sum_q += tq;
        small = negligible(ts, sum_s) && negligible(tc, sum_c) && negligible(tf, sum_f) && negligible(tq, sum_q)
                    ? small + 1 : 0;
    }
    y->sr = sum_s;
    y->ca = sum_c;
    y->fc = sum_f;
    y->act = sum_q;
}

/* y' = -(g d_inf + r) y + r for a time u: y relaxes to r/lambda at rate lambda. */
static double relax(double g, double r, double d_inf, double u, double y)
{
    double lambda = g * d_inf + r, y_inf = r / lambda;
    return y_inf + (y - y_inf) * exp(-lambda * u);
}

/* Constant d = d_inf > 0 for a time u: closed forms. With the store off (sr = 1), calcium is
 * Ca_inf + (Ca - Ca_inf) e^{-k u}, Ca_inf = a_c1 d_inf / k, and Ca_act follows it through
 * one convolution (the caller keeps the panels when both the store and the activation are on). */
static void constant_tail(CaPiece *p, double a_c1, double u, PieceValues *y)
{
    double lambda = p->g * p->d_inf + p->r, s_inf = p->r / lambda, s0 = y->sr, ca0 = y->ca;
    y->ca = ca0 * exp(-p->k * u) + a_c1 * p->d_inf * (s_inf * -expm1(-p->k * u) / p->k
                                                      + (s0 - s_inf) * decay_convolution(p->k, lambda, u));
    y->sr = relax(p->g, p->r, p->d_inf, u, s0);
    if (p->gf > 0.0)
        y->fc = relax(p->gf, p->rf, p->d_inf, u, y->fc);
    if (p->b > 0.0) {
        double ca_inf = a_c1 * p->d_inf / p->k;
        y->act = y->act * exp(-p->b * u) - ca_inf * expm1(-p->b * u)
                 + p->b * (ca0 - ca_inf) * decay_convolution(p->b, p->k, u);
    }
}

void fatigue_release(CaPiece *p, double a_c1, double dt, PieceValues *out)
{
    double b = p->d_0 - p->d_inf, d_max = fmax(fabs(p->d_0), fabs(p->d_inf));
    /* capped for a host that evaluates past an event it has not handled yet: model_events
     * refuses a faster store or capacity when it handles it (STORE_MAX_RATE_TAU) */
    double drain = fmax(p->g * d_max + p->r, p->gf > 0.0 ? p->gf * d_max + p->rf : 0.0);
    double rate = fmin(fmax(fmax(fmax(p->a, p->k), drain), p->b), 2.0 * STORE_MAX_RATE_TAU * p->a);
    double h = PANEL / rate;
    PieceValues y = {p->ca_a, 0.0, p->sr_a, p->fc_a, 0.0, p->act_a, 0.0};
    int tail_closed = !(p->b > 0.0 && p->g > 0.0);
    long n = (long)fmin(floor(dt / h), p->panels);   /* resume at the last cached panel end before dt */
    while (n > 0 && n * h > dt)
        n--;
    if (n > 0) {
        y.ca = p->panel_ca[n - 1];
        y.sr = p->panel_sr[n - 1];
        y.fc = p->panel_fc[n - 1];
        y.act = p->panel_act[n - 1];
    }
    for (;; n++) {
        double s0 = n * h;    /* panel starts on a fixed grid: every evaluation walks the same panels */
        if (s0 >= dt)
            break;
        double B = b * exp(-p->a * s0);
        if (tail_closed && fabs(B) <= TAIL * fabs(p->d_inf)) {
            constant_tail(p, a_c1, dt - s0, &y);
            break;
        }
        int whole = dt - s0 >= h;
        panel(p, a_c1, B, whole ? h : dt - s0, &y);
        if (whole && n == p->panels && n < STORE_CACHE) {
            p->panel_ca[n] = y.ca;
            p->panel_sr[n] = y.sr;
            p->panel_fc[n] = y.fc;
            p->panel_act[n] = y.act;
            p->panels++;
        }
    }
    out->ca = y.ca;
    out->sr = fmin(fmax(y.sr, 0.0), 1.0);
    out->fc = fmin(fmax(y.fc, 0.0), 1.0);
    out->act = y.act;
}
