/* The muscle model core: equations (1)-(16) as in docs/model.md, the resting
 * state, derivatives, outputs and parameter checks. No FMI types. */
#ifndef MUSCLE_MODEL_H
#define MUSCLE_MODEL_H

#include <stddef.h>

#include "stages.h"
#include "stimulus.h"
#include "variables.h"

#define MODEL_MESSAGE_SIZE 512
/* Relative tolerance of the co-simulation integrator when no host asks for one, and the
 * range a request is held to (a looser one is refused; a tighter one is floored). */
#define MODEL_DEFAULT_RTOL 1e-9
#define MODEL_MIN_RTOL 1e-13
#define MODEL_MAX_RTOL 1e-2
#define TOLERANCE_SAFETY 0.1   /* internal rtol per unit of the requested tolerance */
#define STORE_MAX_RATE_TAU 64.0   /* fatigue: the store's depletion rate times tau, at most */
/* The activation's shortest time constant: faster than calcium binding is not a lag, and the
 * release pieces' panels are 1/4 of it long (fatigue.c). */
#define TAU_ACT_MIN 1e-4

typedef struct Model {
    double r[NUM_VARS];   /* every variable by value reference; states included */
    double time;
    double h;             /* last step of the co-simulation integrator */
    double rtol;          /* its relative tolerance (cosim.h: COSIM_RTOL unless a host asks) */
    Stages st;            /* charge, delayed charge and calcium at the last event */
    int ramp;             /* mechanics = 1: 1 in co-simulation, where x_in ramps at v_in from t_in */
    double t_in;          /* when x_in or v_in was last set (or the start) */
    char message[MODEL_MESSAGE_SIZE];   /* why the last call failed */
    /* the calcium piece from the anchor, for the stages at many times after it (stages.c); valid
     * while the anchor is piece_anchor (model_start clears it: parameters may have changed) */
    int piece_valid;
    Stages piece_anchor;
    CaPiece piece;
    PieceMemory piece_memory;   /* what it remembers of its panels */
    PieceMemory step_memory;    /* ... and the co-simulation step's current piece (cosim.c) */
    Stimulus stim;        /* last: its delay ring is most of the struct */
} Model;

/* Every function returning int gives 0 on success and -1 with m->message set. */

MUSCLE_INTERNAL void model_defaults(Model *m);
MUSCLE_INTERNAL int model_check(Model *m);                 /* ranges and derived conditions */
MUSCLE_INTERNAL int var_in_range(const VarInfo *v, double x);            /* within the table's range */
MUSCLE_INTERNAL void var_range_text(const VarInfo *v, char *buf, size_t n);   /* "[low, high]" */
MUSCLE_INTERNAL int model_start(Model *m, double t);       /* resting equilibrium at time t */
/* The events due at m->time: anchor the stages, apply pulse edges and delayed changes.
 * Returns the number of threshold crossings passed since the last call, or -1 with the
 * message set (delay history full, or the SR store depleted faster than it is resolved). */
MUSCLE_INTERNAL int model_events(Model *m);

/* The contractile force fc FL(x_ce) f_ce(Ca; a(x_ce)) (f), its slopes by Ca and by x_ce, and
 * FL f_ce at unit capacity (fresh; the capacity's rate term of k_s), all before the force
 * depression; d = 1/(1 + fd), the depression's factor, which the force balance and the
 * viscosity read (d f) and k_s does not (docs/model.md, section 9). */
typedef struct {
    double f, by_ca, by_x, fresh, d;
} Active;

/* dx_ce/dt at time t for calcium ca, its rate dca and the states x_ce, fd (eqs. 10-16); with
 * speed not NULL also the muscle's speed dx/dt, where the viscosity of eq. (13) has its |dx/dt|
 * kink, and with force not NULL the contractile force f_ce after the depression (fd's rate). */
MUSCLE_INTERNAL int model_ce_rate(Model *m, const PieceValues *c, double t, double x_ce, double fd,
                                  double *dx_ce, double *speed, double *force);
/* dfd/dt = k_fd max(f_ce, 0) max(dx_ce/dt, 0) - fd/tau_fd, f_ce the depressed contractile force. */
MUSCLE_INTERNAL double model_depression_rate(const Model *m, double f_ce, double dx_ce, double fd);
/* The length is imposed (mechanics = 1), not the load spring's. */
MUSCLE_INTERNAL int model_imposed(const Model *m);
/* Where the FMI state x_ce_rel counts x_ce from at m->time: the imposed end, or 0 on the load spring. */
MUSCLE_INTERNAL double model_state_origin(const Model *m);
/* The imposed end displacement and velocity at time t (mechanics = 1). */
MUSCLE_INTERNAL void model_end(const Model *m, double t, double *x, double *v);
/* Stages at m->time, then every output and der(x_ce) into r[] (for x_ce in r[]). The FMI state
 * is x_ce_rel: x_ce counted from the imposed end, x_ce - x (mechanics = 1), else x_ce; hosts
 * control its error relative to its size, which at an imposed length is then the series stretch
 * that makes the force, not the host's length origin (model_state_origin; instance.c maps it). */
MUSCLE_INTERNAL int model_evaluate(Model *m);
MUSCLE_INTERNAL int model_outputs(Model *m);               /* the same without der(x_ce) */
MUSCLE_INTERNAL int model_outputs_from(Model *m, const StageValues *sv);   /* ... for known stages */
/* The first time event (pulse edge, delayed edge, threshold crossing) still to come: with
 * after = m->time those after now (model_events has run), with -INFINITY also one due now. */
MUSCLE_INTERNAL double model_next_event(const Model *m, double after);
#define NUM_EVENT_INDICATORS 1
MUSCLE_INTERNAL void model_event_indicators(const Model *m, double z[NUM_EVENT_INDICATORS]);

/* The partial derivatives at this instant (stages at m->time, the states x_ce and fd in r[]) of
 * the force f, the displacement x, der(x_ce), f_ce and der(fd), by x_ce ([0]), f_load ([1]),
 * x_in ([2]), v_in ([3]) and fd ([4]): the Jacobian of the Model Exchange right-hand side and
 * outputs (instance.h). */
#define NUM_KNOWNS 5
typedef struct {
    double f[NUM_KNOWNS], x[NUM_KNOWNS], der[NUM_KNOWNS], fce[NUM_KNOWNS], dfd[NUM_KNOWNS];
} Partials;
MUSCLE_INTERNAL int model_partials(Model *m, Partials *p);

/* Charge on C after dt at constant voltage v, from q0 (eq. 1, exact). */
MUSCLE_INTERNAL double model_charge_after(const Model *m, double q0, double v, double dt);
/* First time in (0, dt) at which |charge| crosses q_th, or INFINITY. */
MUSCLE_INTERNAL double model_threshold_time(const Model *m, double q0, double v, double dt);
MUSCLE_INTERNAL double model_x(const Model *m, double ca, double fc, double t, double x_ce);   /* displacement */
/* The shortening x_ce (imposed: x_ce - x) that makes `force` in the springs at rest (the state's scale). */
MUSCLE_INTERNAL double model_x_scale(const Model *m, double force);
#define FORCE_NOMINAL 0.1   /* N: the state's nominal is model_x_scale(FORCE_NOMINAL) */

#endif
