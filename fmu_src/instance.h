/* One FMU instance, FMI version aside: the call states, logging, the argument and call-state
 * checks, get/set, the Model Exchange and Co-Simulation steps, the FMU state and the
 * directional derivatives. fmi2.c and fmi3.c are thin layers that map their API onto these
 * functions; each passes its function's name (fn), with which every message starts, and
 * checks the call state with INST_ENTER first. No FMI types: statuses are the numbers
 * fmi2Status and fmi3Status share. */
#ifndef MUSCLE_INSTANCE_H
#define MUSCLE_INSTANCE_H

#include <stddef.h>

#include "model.h"

enum { ST_OK = 0, ST_WARNING = 1, ST_DISCARD = 2, ST_ERROR = 3 };

/* Call states as bits, so each function lists where it may be called. */
enum {
    S_INSTANTIATED = 1 << 0,
    S_INIT = 1 << 1,
    S_EVENT = 1 << 2,         /* ME, and CS with event mode (FMI 3.0) */
    S_CONTINUOUS = 1 << 3,    /* ME */
    S_STEP = 1 << 4,          /* CS: Step Complete (2.0), Step Mode (3.0) */
    S_TERMINATED = 1 << 5,
    S_ERROR = 1 << 6,
    S_STEP_FAILED = 1 << 7,   /* CS: the last step was discarded */
};
#define S_ANY (S_INSTANTIATED | S_INIT | S_EVENT | S_CONTINUOUS | S_STEP | S_STEP_FAILED | S_TERMINATED \
               | S_ERROR)
#define S_RUNNING (S_INIT | S_EVENT | S_CONTINUOUS | S_STEP | S_STEP_FAILED | S_TERMINATED | S_ERROR)
#define S_SETTABLE (S_INSTANTIATED | S_INIT | S_EVENT | S_CONTINUOUS | S_STEP)

enum { KIND_ME, KIND_CS };

typedef struct Instance Instance;

/* What differs between the FMI versions' hosts: how to log, how to allocate, what names. */
typedef struct {
    void (*log)(const Instance *inst, int status, const char *category, const char *message);
    void *(*alloc)(const Instance *inst, size_t size);   /* zeroed memory, or NULL */
    void (*release)(const Instance *inst, void *p);
    const char *step_state;         /* the name of S_STEP in this version */
    const char *exit_init;          /* the name of this version's fmiXExitInitializationMode */
} HostHooks;

struct Instance {
    Model m;
    const HostHooks *host;
    int kind;
    int state;
    int event_mode;           /* CS: the host handles the events in Event Mode (FMI 3.0) */
    int early_return;         /* CS with event mode: a step may end at an event inside it */
    unsigned log_mask;        /* categories switched on by fmiXSetDebugLogging */
    double start_time;
    double reported_next;     /* ME: nextEventTime given at the last event update */
    int rhs_changed;          /* ME: a value set in Event Mode changes der(x_ce) */
    int nominal_changed;      /* ME: k_l set in Event Mode changes the nominal of x_ce */
    /* ME host check (docs/hosts.md): a time that is set and then set back before anything
     * was evaluated at it means the host evaluates at a time other than its integrator's */
    double time_set;
    int time_unused;
    int time_set_back;
    int length_jump_warned;   /* ME: x_in jumped in Continuous-Time Mode by more than the stretch (once) */
    char name[128];
};

/* The call-state check every entry point starts with, on the host's handle; `refused` is
 * the version's error status. */
#define INST_ENTER(handle, fn, allowed, refused)                 \
    Instance *inst = (Instance *)(handle);                       \
    if (!inst) return refused;                                   \
    if (inst_bad_call(inst, fn, allowed)) return refused

/* Why an instance cannot be made (NULL: it can); the glue logs it after its fn. */
MUSCLE_INTERNAL const char *inst_instantiation_problem(const char *name, const char *token);
MUSCLE_INTERNAL void inst_init(Instance *inst, const HostHooks *host, const char *name, int kind, int logging_on);
MUSCLE_INTERNAL int inst_bad_call(Instance *inst, const char *fn, int allowed);
/* A refused call: logged as an error, the instance stays as it was. */
MUSCLE_INTERNAL int inst_refuse(Instance *inst, const char *fmt, ...);
/* A model failure: logged as an error, the instance moves to the Error state. */
#define inst_fail(inst, ...) (inst_refuse((inst), __VA_ARGS__), (inst)->state = S_ERROR, ST_ERROR)
MUSCLE_INTERNAL int inst_set_logging(Instance *inst, const char *fn, int on, size_t n, const char *const cats[]);

MUSCLE_INTERNAL int inst_setup(Instance *inst, const char *fn, int tol_defined, double tol, double start,
                               int stop_defined, double stop);
MUSCLE_INTERNAL int inst_exit_init(Instance *inst, const char *fn);
MUSCLE_INTERNAL void inst_reset(Instance *inst);

MUSCLE_INTERNAL int inst_get_real(Instance *inst, const char *fn, const unsigned int vr[], size_t n,
                                  double value[]);
MUSCLE_INTERNAL int inst_set_real(Instance *inst, const char *fn, const unsigned int vr[], size_t n,
                                  const double value[]);
/* A getter or setter of a type this FMU has none of. */
MUSCLE_INTERNAL int inst_no_such_type(Instance *inst, const char *fn, const char *type, size_t n,
                                      const unsigned int vr[]);

/* Model Exchange (and CS Event Mode) */
typedef struct {
    int values_changed, nominals_changed, next_defined;
    double next;
} EventUpdate;
MUSCLE_INTERNAL int inst_update_discrete(Instance *inst, const char *fn, EventUpdate *ev);
MUSCLE_INTERNAL int inst_completed_step(Instance *inst, const char *fn, int *enter_event);
MUSCLE_INTERNAL int inst_set_time(Instance *inst, const char *fn, double time);
MUSCLE_INTERNAL int inst_set_states(Instance *inst, const char *fn, const double x[], size_t nx);
MUSCLE_INTERNAL int inst_get_states(Instance *inst, const char *fn, double x[], size_t nx);
MUSCLE_INTERNAL int inst_get_nominals(Instance *inst, const char *fn, double x[], size_t nx);
MUSCLE_INTERNAL int inst_get_derivatives(Instance *inst, const char *fn, double dx[], size_t nx);
MUSCLE_INTERNAL int inst_get_indicators(Instance *inst, const char *fn, double z[], size_t nz);

/* Co-Simulation */
typedef struct {
    int event_needed;     /* event mode: an event is due where the step ended */
    int early;            /* the step ended before t + h, at that event */
    double reached;       /* the time the step reached */
} StepResult;
MUSCLE_INTERNAL int inst_do_step(Instance *inst, const char *fn, double t, double h, StepResult *res);

/* FMU state (snapshot.c): a copy of the model; the call state is not part of it. */
MUSCLE_INTERNAL int inst_get_state(Instance *inst, const char *fn, void **state);
MUSCLE_INTERNAL int inst_set_state(Instance *inst, const char *fn, const void *state);
MUSCLE_INTERNAL int inst_free_state(Instance *inst, void **state);
MUSCLE_INTERNAL int inst_state_size(Instance *inst, const char *fn, const void *state, size_t *size);
MUSCLE_INTERNAL int inst_serialize(Instance *inst, const char *fn, const void *state, unsigned char out[],
                                   size_t size);
MUSCLE_INTERNAL int inst_deserialize(Instance *inst, const char *fn, const unsigned char in[], size_t size,
                                     void **state);

/* The directional derivative sensitivity = J seed, J = d unknowns / d knowns at this instant
 * (analytic, partials.c): knowns are the state x_ce and the inputs, unknowns the outputs and
 * der(x_ce). */
MUSCLE_INTERNAL int inst_directional(Instance *inst, const char *fn, const unsigned int unknowns[], size_t nu,
                                     const unsigned int knowns[], size_t nk, const double seed[],
                                     double sensitivity[]);

#endif
