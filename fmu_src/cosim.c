/* See cosim.h. */
#include <math.h>
#include <stdio.h>

#include "cosim.h"

#define P(name) (m->r[VR_##name])

/* The delayed charge on one piece: constant delayed voltage from (t_a, q_a). */
typedef struct {
    double t_a, q_a, v_d;
} Piece;

static int rhs(Model *m, const Piece *pc, double t, const double y[2], double dy[2])
{
    double q_d = model_charge_after(m, pc->q_a, pc->v_d, t - pc->t_a);
    return model_rates(m, q_d, y[0], y[1], &dy[0], &dy[1]);
}

/* Dormand-Prince 5(4) tableau (Hairer, Norsett, Wanner, Solving ODEs I). */
static const double C2 = 1.0 / 5, C3 = 3.0 / 10, C4 = 4.0 / 5, C5 = 8.0 / 9;
static const double A[6][6] = {
    {1.0 / 5},
    {3.0 / 40, 9.0 / 40},
    {44.0 / 45, -56.0 / 15, 32.0 / 9},
    {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729},
    {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656},
    {35.0 / 384, 0.0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84},
};
static const double E[7] = {71.0 / 57600, 0.0, -71.0 / 16695, 71.0 / 1920,
                            -17253.0 / 339200, 22.0 / 525, -1.0 / 40};

/* One step of size h from (t, y) with k[0] = f(t, y): y_new, k[6] = f(t+h, y_new), error norm. */
static double atol_x(const Model *m)
{
    double k_eff = P(k_l) * P(k_s0) / (P(k_l) + P(k_s0)) + P(k_p0);
    return COSIM_ATOL_F / k_eff;
}

static int dopri_step(Model *m, const Piece *pc, double t, const double y[2], double h,
                      double k[7][2], double y_new[2], double *err)
{
    const double c[4] = {C2, C3, C4, C5};
    double yt[2];
    for (int s = 1; s <= 6; s++) {
        for (int i = 0; i < 2; i++) {
            double acc = 0.0;
            for (int j = 0; j < s; j++)
                acc += A[s - 1][j] * k[j][i];
            yt[i] = y[i] + h * acc;
        }
        double ts = s <= 4 ? t + c[s - 1] * h : t + h;
        if (rhs(m, pc, ts, yt, k[s]))
            return -1;
        if (s == 6) { y_new[0] = yt[0]; y_new[1] = yt[1]; }
    }
    double atol[2] = {COSIM_ATOL_CA, atol_x(m)}, sum = 0.0;
    for (int i = 0; i < 2; i++) {
        double e = 0.0;
        for (int j = 0; j < 7; j++)
            e += E[j] * k[j][i];
        double sc = atol[i] + COSIM_RTOL * fmax(fabs(y[i]), fabs(y_new[i]));
        sum += (h * e / sc) * (h * e / sc);
    }
    *err = sqrt(0.5 * sum);
    if (!isfinite(y_new[0]) || !isfinite(y_new[1]))
        *err = INFINITY;
    return 0;
}

/* With k_p0 > 0 the stretch switch x = 0 ends a step: the largest h' <= h whose
 * end lies just across the switch (bisection; the piece past it is < 1e-15 s). */
static int stretch_crossing(Model *m, const Piece *pc, double t, const double y[2], double *h,
                            double k[7][2], double y_new[2], double *err)
{
    double x0 = model_x(m, y[0], y[1]);
    if (!(P(k_p0) > 0.0) || (x0 < 0.0) == (model_x(m, y_new[0], y_new[1]) < 0.0))
        return 0;
    double lo = 0.0, hi = *h;
    while (hi - lo > 1e-15 * fmax(1.0, fabs(t))) {
        double mid = 0.5 * (lo + hi);
        if (dopri_step(m, pc, t, y, mid, k, y_new, err))
            return -1;
        if ((model_x(m, y_new[0], y_new[1]) < 0.0) == (x0 < 0.0)) lo = mid; else hi = mid;
    }
    *h = hi;
    return dopri_step(m, pc, t, y, hi, k, y_new, err);
}

/* Integrate Ca and x_ce across one smooth piece [m->time, t_b], or part of it
 * when *budget runs out (then the piece is shortened: *t_reached < t_b). */
static int integrate_piece(Model *m, const Piece *pc, double t_b, long *budget, double *t_reached)
{
    double t = m->time, y[2] = {P(Ca), P(x_ce)}, k[7][2], y_new[2], err;
    double h = m->h > 0.0 ? m->h : 1e-5;
    if (rhs(m, pc, t, y, k[0]))
        return -1;
    while (t < t_b && (*budget)-- > 0) {
        int last = h >= t_b - t;
        double step = last ? t_b - t : h;
        if (dopri_step(m, pc, t, y, step, k, y_new, &err)
            || stretch_crossing(m, pc, t, y, &step, k, y_new, &err))
            return -1;
        if (step < t_b - t) last = 0;
        double fac = err > 0.0 ? 0.9 * pow(err, -0.2) : 5.0;
        if (err <= 1.0) {
            t = last ? t_b : t + step;
            y[0] = y_new[0]; y[1] = y_new[1];
            k[0][0] = k[6][0]; k[0][1] = k[6][1];
            if (!last || step == h)
                h = step * fmin(5.0, fmax(0.2, fac));
        } else {
            h = step * fmax(0.2, fmin(1.0, fac));
            if (!(h > 1e-15 * fmax(1.0, fabs(t)))) {
                snprintf(m->message, MODEL_MESSAGE_SIZE,
                         "integrator step size underflow at t = %.17g s (Ca = %g mol/L, x_ce = %g m)",
                         t, y[0], y[1]);
                return -1;
            }
        }
    }
    m->h = h;
    P(Ca) = y[0];
    P(x_ce) = y[1];
    *t_reached = t;
    return 0;
}

static int history_full(Model *m)
{
    snprintf(m->message, MODEL_MESSAGE_SIZE,
             "delay history full at t = %.17g s: more than %d pending voltage changes within t_0 = %g s",
             m->time, HISTORY_CAPACITY, P(t_0));
    return -1;
}

int cosim_step(Model *m, double t_end)
{
    long budget = COSIM_MAX_STEPS;
    for (;;) {
        if (stim_events(&m->stim, m->r, m->time))
            return history_full(m);
        if (!(m->time < t_end))
            return 0;
        double t_b = fmin(t_end, stim_next_event(&m->stim, m->r, m->time));
        double t_c = model_threshold_time(m, P(q_d), m->stim.v_d, t_b - m->time);
        if (t_c < INFINITY && m->time + t_c > m->time)   /* a crossing within rounding of now is now */
            t_b = m->time + t_c;
        if (budget-- <= 0)          /* every piece counts, so no pattern of pieces can spin */
            return COSIM_BUDGET;
        Piece pc = {m->time, P(q_d), m->stim.v_d};
        double t_r;
        if (integrate_piece(m, &pc, t_b, &budget, &t_r))
            return -1;
        P(q) = model_charge_after(m, P(q), m->stim.v, t_r - m->time);
        P(q_d) = model_charge_after(m, P(q_d), m->stim.v_d, t_r - m->time);
        m->time = t_r;
        if (t_r < t_b)
            return COSIM_BUDGET;
    }
}
