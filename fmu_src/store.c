/* See store.h. On a release piece, with s the time since its start,
 *     d(s) = d_inf + b e^{-a s},   b = d_0 - d_inf,
 *     sr'  = -(g d + r) sr + r,    Ca' = a_c1 d sr - k Ca,
 * (g = k_sr a_c1, r = 1/tau_sr, k = k_rec). The store decays as the exponential of an
 * exponential, so there is no closed form: the piece is cut into panels on each of which
 * sr and Ca are Taylor series, summed until the next term is below double rounding. Once
 * b e^{-a s} is negligible the coefficients are constant, and the rest is in closed form. */
#include <math.h>

#include "store.h"

#define TERMS 24          /* with every rate x panel <= 1 the last term is < 1/24! = 1.6e-24 */
#define TAIL 1e-17        /* |b e^{-a s}| below this times |d_inf|: d is constant */

/* Advance (ca, sr) over one panel of length h, where b e^{-a s} = B at its start. */
static void panel(const CaPiece *p, double a_c1, double B, double h, double *ca, double *sr)
{
    double D[TERMS], S[TERMS + 1], C[TERMS + 1], term = B;
    D[0] = p->d_inf + B;
    for (int n = 1; n < TERMS; n++) {
        term *= -p->a / n;
        D[n] = term;
    }
    S[0] = *sr;
    C[0] = *ca;
    for (int n = 0; n < TERMS; n++) {
        double ds = 0.0;    /* the n-th coefficient of d * sr */
        for (int j = 0; j <= n; j++)
            ds += D[j] * S[n - j];
        S[n + 1] = (-p->g * ds - p->r * S[n] + (n == 0 ? p->r : 0.0)) / (n + 1);
        C[n + 1] = (a_c1 * ds - p->k * C[n]) / (n + 1);
    }
    double s = S[TERMS], c = C[TERMS];
    for (int n = TERMS - 1; n >= 0; n--) {
        s = s * h + S[n];
        c = c * h + C[n];
    }
    *sr = s;
    *ca = c;
}

/* Constant d = d_inf > 0 for a time u: sr relaxes to r/lambda at lambda = g d_inf + r. */
static void constant_tail(const CaPiece *p, double a_c1, double u, double *ca, double *sr)
{
    double lambda = p->g * p->d_inf + p->r, s_inf = p->r / lambda, s0 = *sr;
    *ca = *ca * exp(-p->k * u) + a_c1 * p->d_inf * (s_inf * -expm1(-p->k * u) / p->k
                                                    + (s0 - s_inf) * decay_convolution(p->k, lambda, u));
    *sr = s_inf + (s0 - s_inf) * exp(-lambda * u);
}

void store_release(const CaPiece *p, double a_c1, double dt, double *ca, double *sr)
{
    double b = p->d_0 - p->d_inf, d_max = fmax(fabs(p->d_0), fabs(p->d_inf));
    double rate = fmax(fmax(p->a, p->k), p->g * d_max + p->r);
    double h = 1.0 / rate, c = p->ca_a, s = p->sr_a;
    for (long n = 0;; n++) {
        double s0 = n * h;    /* panel starts on a fixed grid: every evaluation walks the same panels */
        if (s0 >= dt)
            break;
        double B = b * exp(-p->a * s0);
        if (fabs(B) <= TAIL * fabs(p->d_inf)) {
            constant_tail(p, a_c1, dt - s0, &c, &s);
            break;
        }
        panel(p, a_c1, B, fmin(h, dt - s0), &c, &s);
    }
    *ca = c;
    *sr = fmin(fmax(s, 0.0), 1.0);
}
