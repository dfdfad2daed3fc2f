/* See cosim.h. */
#include <math.h>
#include <stdio.h>

#include "cosim.h"

#define P(name) (m->r[VR_##name])

/* On one piece calcium is in closed form (stages.c); the states x_ce and fd (the force
 * depression) are integrated: y[0] = x_ce, y[1] = fd. With the depression off (k_fd = 0) fd
 * stays 0 and adds nothing to the error norm: x_ce takes the steps it took alone. */
#define NY 2

static int rhs(Model *m, CaPiece *pc, double t, const double y[NY], double dy[NY])
{
    PieceValues c;
    ca_piece_eval(m, pc, t, &c);
    double force;
    if (model_ce_rate(m, &c, t, y[0], y[1], &dy[0], NULL, &force))
        return -1;
    dy[1] = model_depression_rate(m, force, dy[0], y[1]);
    return 0;
}

static int speed(Model *m, CaPiece *pc, double t, const double y[NY], double *u)
{
    PieceValues c;
    double v;
    ca_piece_eval(m, pc, t, &c);
    return model_ce_rate(m, &c, t, y[0], y[1], &v, u, NULL);
}

static double piece_x(Model *m, CaPiece *pc, double t, const double y[NY])
{
    PieceValues c;
    ca_piece_eval(m, pc, t, &c);
    return model_x(m, c.act, c.fc, t, y[0]);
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
    return model_x_scale(m, COSIM_ATOL_PER_RTOL * m->rtol);
}

/* The scale of x_ce the relative tolerance applies to: x_ce itself, or with the length imposed
 * the series spring's stretch x_ce - x_in, which makes the force (x_in may be a muscle's
 * absolute length, 1e4 times the stretch). */
static double stretch_scale(const Model *m, double t, double y, double h, double yt)
{
    if (P(mechanics) != 1.0)
        return fmax(fabs(y), fabs(yt));
    double x0, x1, v;
    model_end(m, t, &x0, &v);
    model_end(m, t + h, &x1, &v);
    return fmax(fabs(y - x0), fabs(yt - x1));
}

/* fd's error scale: its nominal (the variable table's 0.1) as the absolute part. */
#define FD_SCALE 0.1

/* One step of size h from (t, y) with k[0] = f(t, y): y_new, k[6] = f(t+h, y_new), error norm. */
static int dopri_step(Model *m, CaPiece *pc, double t, const double y[NY], double h, double k[7][NY],
                      double y_new[NY], double *err)
{
    const double c[4] = {C2, C3, C4, C5};
    double yt[NY];
    for (int s = 1; s <= 6; s++) {
        for (int i = 0; i < NY; i++) {
            double acc = 0.0;
            for (int j = 0; j < s; j++)
                acc += A[s - 1][j] * k[j][i];
            yt[i] = y[i] + h * acc;
        }
        double ts = s <= 4 ? t + c[s - 1] * h : t + h;
        if (rhs(m, pc, ts, yt, k[s]))
            return -1;
    }
    double e[NY] = {0.0, 0.0};
    for (int i = 0; i < NY; i++) {
        y_new[i] = yt[i];
        for (int j = 0; j < 7; j++)
            e[i] += E[j] * k[j][i];
    }
    double sc = atol_x(m) + m->rtol * stretch_scale(m, t, y[0], h, yt[0]);
    double sd = m->rtol * (COSIM_ATOL_PER_RTOL * FD_SCALE + fmax(fabs(y[1]), fabs(yt[1])));
    double e0 = fabs(h * e[0] / sc), e1 = e[1] != 0.0 ? fabs(h * e[1] / sd) : 0.0;
    *err = isfinite(yt[0]) && isfinite(yt[1]) ? fmax(e0, e1) : INFINITY;
    return 0;
}

/* With k_p0 > 0 the stretch switch x = 0 ends a step: the largest h' <= h whose
 * end lies just across the switch (bisection; the piece past it is < 1e-15 s). */
static int stretch_crossing(Model *m, CaPiece *pc, double t, const double y[NY], double *h,
                            double k[7][NY], double y_new[NY], double *err)
{
    double x0 = piece_x(m, pc, t, y);
    if (!(P(k_p0) > 0.0) || (x0 < 0.0) == (piece_x(m, pc, t + *h, y_new) < 0.0))
        return 0;
    double lo = 0.0, hi = *h;
    while (hi - lo > 1e-15 * fmax(1.0, fabs(t))) {
        double mid = 0.5 * (lo + hi);
        if (dopri_step(m, pc, t, y, mid, k, y_new, err))
            return -1;
        if ((piece_x(m, pc, t + mid, y_new) < 0.0) == (x0 < 0.0)) lo = mid; else hi = mid;
    }
    *h = hi;
    return dopri_step(m, pc, t, y, hi, k, y_new, err);
}

/* Dense output of the step (t, y) -> (t + h, y1) at t + theta h: the continuous
 * extension of Dormand and Prince (Hairer, Norsett, Wanner, Solving ODEs I, II.6). */
static const double D[7] = {-12715105075.0 / 11282082432.0, 0.0, 87487479700.0 / 32700410799.0,
                            -10690763975.0 / 1880347072.0, 701980252875.0 / 199316789632.0,
                            -1453857185.0 / 822651844.0, 69997945.0 / 29380423.0};

static double dense_one(double y, double y1, double h, double k[7][NY], int i, double theta)
{
    double dy = y1 - y, b = h * k[0][i] - dy, c = dy - h * k[6][i] - b, d = 0.0;
    for (int j = 0; j < 7; j++)
        d += D[j] * k[j][i];
    d *= h;
    return y + theta * (dy + (1.0 - theta) * (b + theta * (c + (1.0 - theta) * d)));
}

static void dense(const double y[NY], const double y1[NY], double h, double k[7][NY], double theta,
                  double out[NY])
{
    for (int i = 0; i < NY; i++)
        out[i] = theta >= 1.0 ? y1[i] : dense_one(y[i], y1[i], h, k, i, theta);
}

/* Emit the samples in (t, t1] from the accepted step of size h; m is restored afterwards.
 * On a piece the voltages are constant: the stages come from the piece's closed forms. */
static int emit_samples(Model *m, Sampler *s, CaPiece *pc, double t, double t1, double h, const double y[NY],
                        const double y1[NY], double k[7][NY])
{
    double t_keep = m->time, x_keep = m->r[VR_x_ce], fd_keep = m->r[VR_fd];
    int status = 0;
    while (status == 0 && s->next < s->n && s->t[s->next] <= t1) {
        double ts = s->t[s->next], yy[NY];
        StageValues sv = {0.0, 0.0, {0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0}, 0};
        if (s->charge) {
            sv.q = model_charge_after(m, m->st.q, m->st.v_q, ts - m->st.t_q);
            sv.q_d = model_charge_after(m, m->st.q_d, m->st.v_d, ts - m->st.t_d);
        }
        ca_piece_eval(m, pc, ts, &sv.c);
        m->time = ts;
        dense(y, y1, h, k, fmin((ts - t) / h, 1.0), yy);
        m->r[VR_x_ce] = yy[0];
        m->r[VR_fd] = yy[1];
        status = s->emit(s, m, &sv);
        s->next++;
    }
    m->time = t_keep;
    m->r[VR_x_ce] = x_keep;
    m->r[VR_fd] = fd_keep;
    return status;
}

/* With a_mc2 > 0 the viscosity c(|dx/dt|) has a kink where the muscle's speed dx/dt changes
 * sign; a step across it is as accurate as its error estimate is blind to it. The step is
 * cut just past the sign change, found on the dense output (regula falsi, Illinois). The
 * kink changes c by about a_mc2 |dx/dt| relative, at most a_mc2 f_max / c_0: below the
 * tolerance (a_mc2 = 1e-10 s/m by default: 3e-11) it is left to the step control. */
static int kink_matters(const Model *m)
{
    return P(a_mc2) * P(f_max) / P(c_0) > m->rtol;
}

static int viscosity_kink(Model *m, CaPiece *pc, double t, const double y[NY], double *h, double k[7][NY],
                          double y_new[NY], double *err)
{
    double u_lo, u_hi;
    if (!kink_matters(m))
        return 0;
    if (speed(m, pc, t, y, &u_lo) || speed(m, pc, t + *h, y_new, &u_hi))
        return -1;
    if (!(u_lo * u_hi < 0.0))
        return 0;
    double lo = 0.0, hi = 1.0, y1[NY] = {y_new[0], y_new[1]}, floor = 1e-13 * fmax(1.0, fabs(t));
    for (int it = 0, side = 0; it < 60 && (hi - lo) * *h > floor; it++) {
        double theta = fmin(fmax(lo + (hi - lo) * u_lo / (u_lo - u_hi), lo + 1e-3 * (hi - lo)),
                            hi - 1e-3 * (hi - lo)), u, yy[NY];
        dense(y, y1, *h, k, theta, yy);
        if (speed(m, pc, t + theta * *h, yy, &u))
            return -1;
        if ((u < 0.0) == (u_lo < 0.0)) {
            lo = theta; u_lo = u;
            if (side == -1) u_hi *= 0.5;
            side = -1;
        } else {
            hi = theta; u_hi = u;
            if (side == 1) u_lo *= 0.5;
            side = 1;
        }
    }
    if (hi * *h <= floor)
        return 0;       /* the sign changes at the step's start: nothing to cut */
    *h *= hi;
    return dopri_step(m, pc, t, y, *h, k, y_new, err);
}

/* While calcium is released, the release follows the delayed charge's approach to its
 * asymptote, d = d_inf + (d_0 - d_inf) e^{-(t - t_a)/tau} (tau = R_in C): a step much longer
 * than the transient can jump the rise with every stage of the error estimate agreeing (the
 * 1e-8 N floor at large communication steps), so a step is at most COSIM_RELEASE_STEP times
 * the time since the transient was as large as the release itself, s = (t - t_a) +
 * tau ln(|d_inf| / |d_0 - d_inf|), and never below COSIM_RELEASE_STEP tau. Where the transient
 * has decayed the cap grows with s, and the error control alone sets the step (a 5 ms pulse
 * took 118 capped steps at 0.5 tau; it takes about 12). */
static double release_step_cap(const CaPiece *pc, double t)
{
    if (!pc->on)
        return INFINITY;
    double tau = 1.0 / pc->a, gap = fabs(pc->d_0 - pc->d_inf), level = fabs(pc->d_inf);
    if (!(gap > 0.0))
        return INFINITY;         /* no transient: the release is d_inf throughout */
    double s = (t - pc->t_a) + (level > 0.0 ? tau * log(level / gap) : 0.0);
    return COSIM_RELEASE_STEP * fmax(tau, s);
}

/* Integrate x_ce and fd across one smooth piece [m->time, t_b], or part of it
 * when *budget runs out (then the piece is shortened: *t_reached < t_b). */
static int integrate_piece(Model *m, CaPiece *pc, double t_b, long *budget, double *t_reached,
                           Sampler *sampler)
{
    double t = m->time, y[NY] = {P(x_ce), P(fd)}, k[7][NY], y_new[NY], err;
    double h_max, h = m->h > 0.0 ? m->h : 1e-5;    /* cut to the release's cap in the loop */
    if (rhs(m, pc, t, y, k[0]))
        return -1;
    while (t < t_b && (*budget)-- > 0) {
        h = fmin(h, h_max = release_step_cap(pc, t));
        int last = h >= t_b - t;
        double step = last ? t_b - t : h;
        if (dopri_step(m, pc, t, y, step, k, y_new, &err)
            || stretch_crossing(m, pc, t, y, &step, k, y_new, &err)
            || (err <= 1.0 && viscosity_kink(m, pc, t, y, &step, k, y_new, &err)))
            return -1;
        if (step < t_b - t) last = 0;
        double fac = err > 0.0 ? 0.9 * pow(err, -0.2) : 5.0;
        if (err <= 1.0) {
            if (sampler && emit_samples(m, sampler, pc, t, last ? t_b : t + step, step, y, y_new, k))
                return -1;
            t = last ? t_b : t + step;
            for (int i = 0; i < NY; i++) {
                y[i] = y_new[i];
                k[0][i] = k[6][i];
            }
            if (!last || step == h)
                h = fmin(step * fmin(5.0, fmax(0.2, fac)), h_max);
        } else {
            h = step * fmax(0.2, fmin(1.0, fac));
            if (!(h > 1e-15 * fmax(1.0, fabs(t)))) {
                snprintf(m->message, MODEL_MESSAGE_SIZE,
                         "integrator step size underflow at t = %.17g s (x_ce = %g m, fd = %g)", t, y[0], y[1]);
                return -1;
            }
        }
    }
    m->h = h;
    P(x_ce) = y[0];
    P(fd) = y[1];
    *t_reached = t;
    return 0;
}

int cosim_step(Model *m, double t_end, Sampler *sampler)
{
    long budget = COSIM_MAX_STEPS;
    for (;;) {
        /* events at t_end (within its rounding) are left to the next step, after the host
         * has set its inputs: a pulse whose onset is at a communication point reads them */
        if (!(m->time < t_end - 1e-13 * fmax(1.0, fabs(t_end))))
            return 0;
        if (model_events(m) < 0)
            return -1;           /* m->message says why */
        double t_b = fmin(t_end, stim_next_event(&m->stim, m->r, m->time));
        double t_c = stages_next_crossing(m);
        if (t_c < t_b && t_c > m->time)   /* a crossing within rounding of now is now */
            t_b = t_c;
        if (budget-- <= 0)          /* every piece counts, so no pattern of pieces can spin */
            return COSIM_BUDGET;
        CaPiece pc;   /* its memory is the model's: small on the host's stack */
        PieceValues at = stages_anchor_values(m);
        ca_piece_start(m, &pc, m->time, m->st.q_d, m->st.v_d, &at, &m->step_memory);
        double t_r;
        if (integrate_piece(m, &pc, t_b, &budget, &t_r, sampler))
            return -1;
        m->time = t_r;
        if (t_r < t_b)
            return COSIM_BUDGET;
    }
}
