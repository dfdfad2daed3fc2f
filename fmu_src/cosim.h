/* Co-simulation stepping of the model core: the electrical stage and calcium in
 * closed form (stages.c), an embedded Runge-Kutta method (Dormand-Prince 5(4)) for
 * the mechanics, with every pulse edge, delayed edge and threshold crossing as an
 * exact sub-step boundary. */
#ifndef MUSCLE_COSIM_H
#define MUSCLE_COSIM_H

#include "model.h"

/* Relative tolerance, and the absolute tolerance of x_ce through the force it makes,
 * COSIM_ATOL_F / (effective stiffness), so stiff loads stay accurate in f. */
#define COSIM_RTOL 1e-9
#define COSIM_ATOL_F 1e-10
/* Longest Runge-Kutta step while calcium is released, in units of tau = R_in C. */
#define COSIM_RELEASE_STEP 0.25

/* At most this many Runge-Kutta steps per call, so that no step size can hang
 * the host; beyond it cosim_step stops at a consistent time and returns COSIM_BUDGET. */
#define COSIM_MAX_STEPS 500000
#define COSIM_BUDGET 1

/* Advance m from m->time to t_end (> m->time): 0, COSIM_BUDGET (m->time is where it
 * stopped), or -1 with m->message. */
MUSCLE_INTERNAL int cosim_step(Model *m, double t_end);

#endif
