/* The muscle model core: equations (1)-(16) as in docs/model.md, the resting
 * state, derivatives, outputs and parameter checks. No FMI types. */
#ifndef MUSCLE_MODEL_H
#define MUSCLE_MODEL_H

#include "stimulus.h"
#include "variables.h"

#define MODEL_MESSAGE_SIZE 512

typedef struct {
    double r[NUM_VARS];   /* every variable by value reference; states included */
    double time;
    double h;             /* last step of the co-simulation integrator */
    Stimulus stim;
    char message[MODEL_MESSAGE_SIZE];   /* why the last call failed */
} Model;

/* Every function returning int gives 0 on success and -1 with m->message set. */

MUSCLE_INTERNAL void model_defaults(Model *m);
MUSCLE_INTERNAL int model_check(Model *m);                 /* ranges and derived conditions */
MUSCLE_INTERNAL int model_start(Model *m, double t);       /* resting equilibrium at time t */

/* Mechanics and calcium for a given delayed charge: dCa/dt and dx_ce/dt. */
MUSCLE_INTERNAL int model_rates(Model *m, double q_d, double ca, double x_ce, double *dca, double *dx_ce);
MUSCLE_INTERNAL int model_derivatives(Model *m);           /* fills r[der(...)] from the ME states */
MUSCLE_INTERNAL int model_outputs(Model *m);               /* fills f, x, v, i, q_c, f_ce */
MUSCLE_INTERNAL void model_event_indicators(const Model *m, double z[2]);

/* Charge on C after dt at constant voltage v, from q0 (eq. 1, exact). */
MUSCLE_INTERNAL double model_charge_after(const Model *m, double q0, double v, double dt);
/* First time in (0, dt) at which |charge| crosses q_th, or INFINITY. */
MUSCLE_INTERNAL double model_threshold_time(const Model *m, double q0, double v, double dt);
MUSCLE_INTERNAL double model_x(const Model *m, double ca, double x_ce);   /* displacement */

#endif
