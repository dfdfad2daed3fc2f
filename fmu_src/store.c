/* See store.h. On a release piece, with s the time since its start,
 *     d(s) = d_inf + b e^{-a s},   b = d_0 - d_inf,
 *     sr'  = -(g d + r) sr + r,    Ca' = a_c1 d sr - k Ca,
 * (g = k_sr a_c1, r = 1/tau_sr, k = k_rec). The store decays as the exponential of an
 * exponential, so there is no closed form: the piece is cut into panels on each of which
 * sr and Ca are Taylor series, summed until the next term is below double rounding. Once
 * b e^{-a s} is negligible the coefficients are constant, and the rest is in closed form. */
#include <math.h>

#include "model.h"
#include "store.h"

#define PANEL 0.25        /* every rate x panel length <= 1/4: about 13 terms reach 2^-60 */
#define TERMS 24          /* at most; (1/4)^24/24! = 4.6e-39 */
#define EPS_TERM 8.673617379884035e-19   /* 2^-60 */
#define TAIL 1e-17        /* |b e^{-a s}| below this times |d_inf|: d is constant */

/* Advance (ca, sr) over one panel of length h, where b e^{-a s} = B at its start. The
 * series are summed forwards and stopped once two successive terms of both are below
 * 2^-60 of their sums (a short panel needs few). */
static void panel(CaPiece *p, double a_c1, double B, double h, double *ca, double *sr)
{
    double D[TERMS], S[TERMS + 1], C[TERMS + 1], term = B;
    D[0] = p->d_inf + B;
    for (int n = 1; n < TERMS; n++) {
        term *= -p->a / n;
        D[n] = term;
    }
    S[0] = *sr;
    C[0] = *ca;
    double sum_s = S[0], sum_c = C[0], hn = 1.0;
    int small = 0;
    for (int n = 0; n < TERMS && small < 2; n++) {
        double ds = 0.0;    /* the n-th coefficient of d * sr */
        for (int j = 0; j <= n; j++)
            ds += D[j] * S[n - j];
        S[n + 1] = (-p->g * ds - p->r * S[n] + (n == 0 ? p->r : 0.0)) / (n + 1);
        C[n + 1] = (a_c1 * ds - p->k * C[n]) / (n + 1);
        hn *= h;
        double ts = S[n + 1] * hn, tc = C[n + 1] * hn;
        sum_s += ts;
        sum_c += tc;
        small = fabs(ts) <= EPS_TERM * fabs(sum_s) && fabs(tc) <= EPS_TERM * fabs(sum_c) ? small + 1 : 0;
    }
    *sr = sum_s;
    *ca = sum_c;
}

/* Constant d = d_inf > 0 for a time u: sr relaxes to r/lambda at lambda = g d_inf + r. */
static void constant_tail(CaPiece *p, double a_c1, double u, double *ca, double *sr)
{
    double lambda = p->g * p->d_inf + p->r, s_inf = p->r / lambda, s0 = *sr;
    *ca = *ca * exp(-p->k * u) + a_c1 * p->d_inf * (s_inf * -expm1(-p->k * u) / p->k
                                                    + (s0 - s_inf) * decay_convolution(p->k, lambda, u));
    *sr = s_inf + (s0 - s_inf) * exp(-lambda * u);
}

void store_release(CaPiece *p, double a_c1, double dt, double *ca, double *sr)
{
    double b = p->d_0 - p->d_inf, d_max = fmax(fabs(p->d_0), fabs(p->d_inf));
    /* capped for a host that evaluates past an event it has not handled yet: model_events
     * refuses a faster store when it handles it (STORE_MAX_RATE_TAU) */
    double rate = fmin(fmax(fmax(p->a, p->k), p->g * d_max + p->r), 2.0 * STORE_MAX_RATE_TAU * p->a);
    double h = PANEL / rate, c = p->ca_a, s = p->sr_a;
    long n = (long)fmin(floor(dt / h), p->panels);   /* resume at the last cached panel end before dt */
    while (n > 0 && n * h > dt)
        n--;
    if (n > 0) {
        c = p->panel_ca[n - 1];
        s = p->panel_sr[n - 1];
    }
    for (;; n++) {
        double s0 = n * h;    /* panel starts on a fixed grid: every evaluation walks the same panels */
        if (s0 >= dt)
            break;
        double B = b * exp(-p->a * s0);
        if (fabs(B) <= TAIL * fabs(p->d_inf)) {
            constant_tail(p, a_c1, dt - s0, &c, &s);
            break;
        }
        int whole = dt - s0 >= h;
        panel(p, a_c1, B, whole ? h : dt - s0, &c, &s);
        if (whole && n == p->panels && n < STORE_CACHE) {
            p->panel_ca[n] = c;
            p->panel_sr[n] = s;
            p->panels++;
        }
    }
    *ca = c;
    *sr = fmin(fmax(s, 0.0), 1.0);
}
