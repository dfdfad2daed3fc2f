/* See cosim.h. */
#include <math.h>
#include <stdio.h>

#include "cosim.h"

#define P(name) (m->r[VR_##name])

/* On one piece calcium is in closed form (stages.c); only x_ce is integrated. */
static int rhs(Model *m, const CaPiece *pc, double t, double x_ce, double *dx_ce)
{
    double ca, dca;
    ca_piece_eval(m, pc, t, &ca, &dca);
    return model_ce_rate(m, ca, dca, x_ce, dx_ce);
}

static double piece_x(Model *m, const CaPiece *pc, double t, double x_ce)
{
    double ca, dca;
    ca_piece_eval(m, pc, t, &ca, &dca);
    return model_x(m, ca, x_ce);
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

static double atol_x(const Model *m)
{
    return model_x_scale(m, COSIM_ATOL_F);
}

/* One step of size h from (t, y) with k[0] = f(t, y): y_new, k[6] = f(t+h, y_new), error norm. */
static int dopri_step(Model *m, const CaPiece *pc, double t, double y, double h, double k[7],
                      double *y_new, double *err)
{
    const double c[4] = {C2, C3, C4, C5};
    double yt = y;
    for (int s = 1; s <= 6; s++) {
        double acc = 0.0;
        for (int j = 0; j < s; j++)
            acc += A[s - 1][j] * k[j];
        yt = y + h * acc;
        double ts = s <= 4 ? t + c[s - 1] * h : t + h;
        if (rhs(m, pc, ts, yt, &k[s]))
            return -1;
    }
    *y_new = yt;
    double e = 0.0;
    for (int j = 0; j < 7; j++)
        e += E[j] * k[j];
    double sc = atol_x(m) + COSIM_RTOL * fmax(fabs(y), fabs(yt));
    *err = isfinite(yt) ? fabs(h * e / sc) : INFINITY;
    return 0;
}

/* With k_p0 > 0 the stretch switch x = 0 ends a step: the largest h' <= h whose
 * end lies just across the switch (bisection; the piece past it is < 1e-15 s). */
static int stretch_crossing(Model *m, const CaPiece *pc, double t, double y, double *h,
                            double k[7], double *y_new, double *err)
{
    double x0 = piece_x(m, pc, t, y);
    if (!(P(k_p0) > 0.0) || (x0 < 0.0) == (piece_x(m, pc, t + *h, *y_new) < 0.0))
        return 0;
    double lo = 0.0, hi = *h;
    while (hi - lo > 1e-15 * fmax(1.0, fabs(t))) {
        double mid = 0.5 * (lo + hi);
        if (dopri_step(m, pc, t, y, mid, k, y_new, err))
            return -1;
        if ((piece_x(m, pc, t + mid, *y_new) < 0.0) == (x0 < 0.0)) lo = mid; else hi = mid;
    }
    *h = hi;
    return dopri_step(m, pc, t, y, hi, k, y_new, err);
}

/* Integrate x_ce across one smooth piece [m->time, t_b], or part of it
 * when *budget runs out (then the piece is shortened: *t_reached < t_b). */
static int integrate_piece(Model *m, const CaPiece *pc, double t_b, long *budget, double *t_reached)
{
    double t = m->time, y = P(x_ce), k[7], y_new, err;
    /* while calcium is released the force follows exp(-Ca(t)) with Ca(t) rising on the time
     * scale tau = R_in C: a step longer than that can jump the rise with every stage of the
     * error estimate agreeing, so it is capped there */
    double h_max = pc->on ? COSIM_RELEASE_STEP * P(R_in) * P(C) : INFINITY;
    double h = fmin(m->h > 0.0 ? m->h : 1e-5, h_max);
    if (rhs(m, pc, t, y, &k[0]))
        return -1;
    while (t < t_b && (*budget)-- > 0) {
        int last = h >= t_b - t;
        double step = last ? t_b - t : h;
        if (dopri_step(m, pc, t, y, step, k, &y_new, &err)
            || stretch_crossing(m, pc, t, y, &step, k, &y_new, &err))
            return -1;
        if (step < t_b - t) last = 0;
        double fac = err > 0.0 ? 0.9 * pow(err, -0.2) : 5.0;
        if (err <= 1.0) {
            t = last ? t_b : t + step;
            y = y_new;
            k[0] = k[6];
            if (!last || step == h)
                h = fmin(step * fmin(5.0, fmax(0.2, fac)), h_max);
        } else {
            h = step * fmax(0.2, fmin(1.0, fac));
            if (!(h > 1e-15 * fmax(1.0, fabs(t)))) {
                snprintf(m->message, MODEL_MESSAGE_SIZE,
                         "integrator step size underflow at t = %.17g s (x_ce = %g m)", t, y);
                return -1;
            }
        }
    }
    m->h = h;
    P(x_ce) = y;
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
        if (model_events(m) < 0)
            return history_full(m);
        if (!(m->time < t_end))
            return 0;
        double t_b = fmin(t_end, stim_next_event(&m->stim, m->r, m->time));
        double t_c = stages_next_crossing(m);
        if (t_c < t_b && t_c > m->time)   /* a crossing within rounding of now is now */
            t_b = t_c;
        if (budget-- <= 0)          /* every piece counts, so no pattern of pieces can spin */
            return COSIM_BUDGET;
        CaPiece pc;
        ca_piece_start(m, &pc, m->time, m->st.q_d, m->st.v_d, m->st.ca);
        double t_r;
        if (integrate_piece(m, &pc, t_b, &budget, &t_r))
            return -1;
        m->time = t_r;
        if (t_r < t_b)
            return COSIM_BUDGET;
    }
}
