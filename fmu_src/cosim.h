/* Co-simulation stepping of the model core: exact electrical stage, embedded
 * Runge-Kutta (Dormand-Prince 5(4)) for calcium and mechanics, with every pulse
 * edge, delayed edge and threshold crossing as an exact sub-step boundary. */
#ifndef MUSCLE_COSIM_H
#define MUSCLE_COSIM_H

#include "model.h"

/* Relative tolerance and absolute tolerances: Ca in mol/L; x_ce through the force
 * it makes, COSIM_ATOL_F / (effective stiffness), so stiff loads stay accurate in f. */
#define COSIM_RTOL 1e-9
#define COSIM_ATOL_CA 1e-10
#define COSIM_ATOL_F 1e-10

/* At most this many Runge-Kutta steps per call, so that no step size can hang
 * the host; beyond it cosim_step stops at a consistent time and returns COSIM_BUDGET. */
#define COSIM_MAX_STEPS 500000
#define COSIM_BUDGET 1

/* Advance m from m->time to t_end (> m->time): 0, COSIM_BUDGET (m->time is where it
 * stopped), or -1 with m->message. */
MUSCLE_INTERNAL int cosim_step(Model *m, double t_end);

#endif
