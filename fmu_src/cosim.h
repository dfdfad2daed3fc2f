/* Co-simulation stepping of the model core: the electrical stage and calcium in
 * closed form (stages.c), an embedded Runge-Kutta method (Dormand-Prince 5(4)) for
 * the mechanics, with every pulse edge, delayed edge and threshold crossing as an
 * exact sub-step boundary. */
#ifndef MUSCLE_COSIM_H
#define MUSCLE_COSIM_H

#include <stddef.h>

#include "model.h"

/* The absolute tolerance of x_ce is set through the force it makes: COSIM_ATOL_PER_RTOL *
 * rtol newtons divided by the effective stiffness, so stiff loads stay accurate in f
 * (1e-10 N at the default rtol 1e-9). */
#define COSIM_ATOL_PER_RTOL 0.1
/* Longest Runge-Kutta step while calcium is released, in units of tau = R_in C. */
#define COSIM_RELEASE_STEP 0.5

/* At most this many Runge-Kutta steps per call, so that no step size can hang
 * the host; beyond it cosim_step stops at a consistent time and returns COSIM_BUDGET. */
#define COSIM_MAX_STEPS 500000
#define COSIM_BUDGET 1

/* Sample times inside a step, filled from the integrator's dense output (batch runs). */
typedef struct Sampler Sampler;
struct Sampler {
    const double *t;       /* increasing sample times */
    size_t n, next;        /* count, and the first not yet emitted */
    int charge;            /* 0: the emitter reads no charge (q, q_d): they are not computed */
    /* called with m at a sample time (m->time and r[x_ce]) and the stages there; 0 or -1 */
    int (*emit)(Sampler *s, Model *m, const StageValues *sv);
};

/* Advance m from m->time to t_end (> m->time): 0, COSIM_BUDGET (m->time is where it
 * stopped), or -1 with m->message. Events due at m->time happen first (with the inputs
 * as they are now); events due at t_end are left for the next call. With a sampler,
 * every sample time in (m->time, t_end] is emitted on the way. */
MUSCLE_INTERNAL int cosim_step(Model *m, double t_end, Sampler *sampler);

#endif
