/* The structure: what a muscle drives, a mass on a spring and a damper, over the small FMUs'
 * glue (small_cs/). The muscle's tension f pulls the mass in +x (the muscle's shortening):
 *
 *     m dv/dt = f - k (x - x_rest) - d v,    dx/dt = v
 *
 * Co-Simulation: f is held over a step and the step is exact (the matrix exponential of the
 * linear system, augmented by the constant forcing: exact for every m > 0, k >= 0, d >= 0,
 * including the free mass k = 0). The energy outputs are integrated separately, so that
 * their balance w_in = e_kin + e_spring + e_diss - (start values) is a check, not an
 * identity: the held force's work over a step is f (x(t+h) - x(t)) exactly; the damper's
 * dissipation, the integral of d v^2, is 5-point Gauss-Legendre over the exact v(t). */
#include <math.h>
#include <stdio.h>

#include "small_cs.h"
#include "structure_guid.h"

enum { VR_M, VR_K, VR_D, VR_X_REST, VR_X_START, VR_V_START, VR_F, VR_X, VR_V, VR_E_KIN, VR_E_SPRING,
       VR_E_DISS, VR_W_IN, N_VR };
enum { N_PAR = VR_F };              /* value references below this are fixed parameters */
static const char *const NAMES[N_VR] = {"m", "k", "d", "x_rest", "x_start", "v_start", "f", "x", "v",
                                        "e_kin", "e_spring", "e_diss", "w_in"};
static const double DEFAULTS[N_PAR] = {0.02, 100.0, 0.1, 0.0, 0.0, 0.0};
#define F_MAX 1e4          /* N: the largest force the input takes */
#define LIMIT 1e3          /* m, m/s: the largest |position|, |velocity| a start or step may reach */

typedef struct {
    SmallCS base;
    double par[N_PAR];
    double f, x, v, e_diss, w_in;
} Structure;

const char *sc_guid(void) { return STRUCTURE_GUID; }
size_t sc_size(void) { return sizeof(Structure); }
void sc_release(SmallCS *s) { (void)s; }

void sc_defaults(SmallCS *s)
{
    Structure *m = (Structure *)s;
    for (int k = 0; k < N_PAR; k++)
        m->par[k] = DEFAULTS[k];
    m->f = m->e_diss = m->w_in = 0.0;
    m->x = m->par[VR_X_START];
    m->v = m->par[VR_V_START];
}

static double kinetic(const Structure *m) { return 0.5 * m->par[VR_M] * m->v * m->v; }

static double spring(const Structure *m)
{
    double s = m->x - m->par[VR_X_REST];
    return 0.5 * m->par[VR_K] * s * s;
}

fmi2Status sc_initialize(SmallCS *s)
{
    Structure *m = (Structure *)s;
    const double *p = m->par;
    if (!(p[VR_M] > 0.0 && p[VR_M] <= 1e3))
        return sc_say(s, fmi2Error, "structure: m = %g kg; expected 0 < m <= 1000 kg", p[VR_M]);
    for (int k = VR_K; k <= VR_D; k++)
        if (!(p[k] >= 0.0 && p[k] <= 1e9))
            return sc_say(s, fmi2Error, "structure: %s = %g; expected 0 <= %s <= 1e9", NAMES[k], p[k], NAMES[k]);
    for (int k = VR_X_REST; k < N_PAR; k++)
        if (!(fabs(p[k]) <= LIMIT))
            return sc_say(s, fmi2Error, "structure: %s = %g; expected |%s| <= %g", NAMES[k], p[k], NAMES[k], LIMIT);
    m->x = p[VR_X_START];
    m->v = p[VR_V_START];
    m->e_diss = m->w_in = 0.0;
    return fmi2OK;
}

/* E = exp(M h) of the 3x3 augmented system z = (x, v, 1), dz/dt = M z: scaling and squaring
 * of the Taylor series (the scaled matrix has norm <= 1/2, so 24 terms are exact to rounding). */
static void expm3(double M[3][3], double h, double E[3][3])
{
    double norm = 0.0;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            norm = fmax(norm, fabs(M[i][j]) * h);
    int squarings = norm > 0.5 ? (int)ceil(log2(norm / 0.5)) : 0;
    double scale = h / ldexp(1.0, squarings), term[3][3], next[3][3];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            E[i][j] = term[i][j] = (i == j);
    for (int n = 1; n <= 24; n++) {
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) {
                double acc = 0.0;
                for (int k = 0; k < 3; k++)
                    acc += term[i][k] * M[k][j];
                next[i][j] = acc * scale / n;
            }
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
                E[i][j] += (term[i][j] = next[i][j]);
    }
    for (int q = 0; q < squarings; q++) {
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) {
                double acc = 0.0;
                for (int k = 0; k < 3; k++)
                    acc += E[i][k] * E[k][j];
                next[i][j] = acc;
            }
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
                E[i][j] = next[i][j];
    }
}

/* The integral of d v(t)^2 over the step, v(t) from the exact solution at the 5 Gauss-Legendre
 * nodes (Abramowitz and Stegun 25.4.30). */
static double dissipation(const Structure *m, double M[3][3], double h)
{
    static const double node[5] = {-0.9061798459386640, -0.5384693101056831, 0.0, 0.5384693101056831,
                                   0.9061798459386640};
    static const double weight[5] = {0.2369268850561891, 0.4786286704993665, 0.5688888888888889,
                                     0.4786286704993665, 0.2369268850561891};
    double sum = 0.0, E[3][3];
    for (int k = 0; k < 5; k++) {
        expm3(M, 0.5 * h * (1.0 + node[k]), E);
        double v = E[1][0] * m->x + E[1][1] * m->v + E[1][2];
        sum += weight[k] * v * v;
    }
    return m->par[VR_D] * 0.5 * h * sum;
}

fmi2Status sc_step(SmallCS *s, double t, double h)
{
    Structure *m = (Structure *)s;
    const double *p = m->par;
    double M[3][3] = {{0.0, 1.0, 0.0},
                      {-p[VR_K] / p[VR_M], -p[VR_D] / p[VR_M], (m->f + p[VR_K] * p[VR_X_REST]) / p[VR_M]},
                      {0.0, 0.0, 0.0}}, E[3][3];
    expm3(M, h, E);
    double x = E[0][0] * m->x + E[0][1] * m->v + E[0][2];
    double v = E[1][0] * m->x + E[1][1] * m->v + E[1][2];
    if (!(fabs(x) <= LIMIT && fabs(v) <= LIMIT))
        return sc_say(s, fmi2Error, "structure: fmi2DoStep at t = %g s: the mass would reach x = %g m, v = %g m/s; "
                      "expected |x|, |v| <= %g (the force, %g N, is too large for m, k, d)", t, x, v, LIMIT, m->f);
    m->e_diss += p[VR_D] > 0.0 ? dissipation(m, M, h) : 0.0;
    m->w_in += m->f * (x - m->x);
    m->x = x;
    m->v = v;
    return fmi2OK;
}

fmi2Status sc_get_real(SmallCS *s, fmi2ValueReference vr, double *v)
{
    Structure *m = (Structure *)s;
    if (vr < N_PAR)
        *v = m->par[vr];
    else if (vr == VR_F)
        *v = m->f;
    else if (vr == VR_X)
        *v = m->x;
    else if (vr == VR_V)
        *v = m->v;
    else if (vr == VR_E_KIN)
        *v = kinetic(m);
    else if (vr == VR_E_SPRING)
        *v = spring(m);
    else if (vr == VR_E_DISS)
        *v = m->e_diss;
    else if (vr == VR_W_IN)
        *v = m->w_in;
    else
        return sc_say(s, fmi2Error, "fmi2GetReal: value reference %u is not a Real of this FMU (0 to %d)", vr,
                      N_VR - 1);
    return fmi2OK;
}

fmi2Status sc_set_real(SmallCS *s, fmi2ValueReference vr, double v, int write)
{
    Structure *m = (Structure *)s;
    if (vr > VR_F)
        return sc_say(s, fmi2Error, "fmi2SetReal: value reference %u is not settable (parameters 0 to %d, "
                      "the input f %d)", vr, N_PAR - 1, VR_F);
    if (!isfinite(v))
        return sc_say(s, fmi2Error, "fmi2SetReal: %s = %g; expected a finite number", NAMES[vr], v);
    if (vr == VR_F) {
        if (!(fabs(v) <= F_MAX))
            return sc_say(s, fmi2Error, "fmi2SetReal: f = %g N; expected |f| <= %g N", v, F_MAX);
        if (write)
            m->f = v;
        return fmi2OK;
    }
    if (s->state == SC_STEP)
        return sc_say(s, fmi2Error, "fmi2SetReal: %s (value reference %u) is a fixed parameter", NAMES[vr], vr);
    if (write) {
        m->par[vr] = v;
        m->x = m->par[VR_X_START];         /* the start values show before initialisation */
        m->v = m->par[VR_V_START];
    }
    return fmi2OK;
}

fmi2Status sc_get_integer(SmallCS *s, fmi2ValueReference vr, int *v)
{
    (void)v;
    return sc_say(s, fmi2Error, "fmi2GetInteger: value reference %u: this FMU has no Integer", vr);
}

fmi2Status sc_set_integer(SmallCS *s, fmi2ValueReference vr, int v, int write)
{
    (void)v; (void)write;
    return sc_say(s, fmi2Error, "fmi2SetInteger: value reference %u: this FMU has no Integer", vr);
}

fmi2Status sc_get_string(SmallCS *s, fmi2ValueReference vr, const char **v)
{
    (void)v;
    return sc_say(s, fmi2Error, "fmi2GetString: value reference %u: this FMU has no String", vr);
}

fmi2Status sc_set_string(SmallCS *s, fmi2ValueReference vr, const char *v, int write)
{
    (void)v; (void)write;
    return sc_say(s, fmi2Error, "fmi2SetString: value reference %u: this FMU has no String", vr);
}
