/* FMI 2.0 glue: instance life cycle, call-state checks, get/set, Model Exchange
 * and Co-Simulation entry points, FMU state, logging. The model itself lives
 * in model.c, stimulus.c and cosim.c. */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"

#include "cosim.h"
#include "guid.h"
#include "model.h"

/* Instance states as bits, so each function lists where it may be called. */
enum {
    S_INSTANTIATED = 1 << 0,
    S_INIT = 1 << 1,
    S_EVENT = 1 << 2,        /* ME */
    S_CONTINUOUS = 1 << 3,   /* ME */
    S_STEP_COMPLETE = 1 << 4, /* CS */
    S_TERMINATED = 1 << 5,
    S_ERROR = 1 << 6,
    S_STEP_FAILED = 1 << 7,  /* CS: fmi2DoStep returned fmi2Discard */
};
#define S_ANY (S_INSTANTIATED | S_INIT | S_EVENT | S_CONTINUOUS | S_STEP_COMPLETE | S_STEP_FAILED \
               | S_TERMINATED | S_ERROR)
#define S_RUNNING (S_INIT | S_EVENT | S_CONTINUOUS | S_STEP_COMPLETE | S_STEP_FAILED | S_TERMINATED | S_ERROR)

/* Logging categories, as declared in modelDescription.xml. */
static const char *const CATEGORIES[] = {"logEvents", "logStatusWarning", "logStatusError", "logAll"};
#define N_CATEGORIES 4
enum { LOG_EVENTS = 1, LOG_WARNING = 2, LOG_ERROR = 4, LOG_ALL = 8,
       LOG_HOST = 16 /* a warning about the host's calls: logged as logStatusWarning, always */ };
#define STALE_TIME_WARN 3     /* set-backs of an unused time before the host warning */

typedef struct {
    Model m;
    fmi2CallbackFunctions cb;
    fmi2Type type;
    int state;
    unsigned log_mask;        /* categories switched on by fmi2SetDebugLogging */
    double start_time;
    double reported_next;     /* ME: nextEventTime given at the last fmi2NewDiscreteStates */
    int rhs_changed;          /* ME: a value set in Event Mode changes der(x_ce) */
    int nominal_changed;      /* ME: k_l set in Event Mode changes the nominal of x_ce */
    /* ME host check (docs/hosts.md): a time that is set and then set back before anything
     * was evaluated at it means the host evaluates at a time other than its integrator's */
    double time_set;          /* the last fmi2SetTime's time */
    int time_unused;          /* 1: no evaluation since that fmi2SetTime */
    int time_set_back;        /* how often the host did so; warned at STALE_TIME_WARN */
    char name[128];
} Instance;

#define SERIAL_MAGIC "MUSCLEFS"
#define SERIAL_VERSION 1u

typedef struct {
    char magic[8];
    uint32_t version;
    uint32_t model_size;
    uint64_t checksum;
    char guid[64];
} SerialHeader;

/* ---- logging */

static void vlog(Instance *inst, fmi2Status status, unsigned category, const char *fmt, va_list ap)
{
    if (!inst->cb.logger)
        return;
    int always = status >= fmi2Discard || (category & LOG_HOST);   /* and discards and errors */
    if (!always && !(inst->log_mask & (category | LOG_ALL)))
        return;
    char msg[MODEL_MESSAGE_SIZE + 128];
    vsnprintf(msg, sizeof msg, fmt, ap);
    const char *cat = category == LOG_EVENTS ? "logEvents"
                    : category & (LOG_WARNING | LOG_HOST) ? "logStatusWarning" : "logStatusError";
    inst->cb.logger(inst->cb.componentEnvironment, inst->name, status, cat, "%s", msg);
}

static void log_event(Instance *inst, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(inst, fmi2OK, LOG_EVENTS, fmt, ap);
    va_end(ap);
}

/* Log an error, move to the error state, return fmi2Error. */
static fmi2Status error(Instance *inst, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(inst, fmi2Error, LOG_ERROR, fmt, ap);
    va_end(ap);
    inst->state = S_ERROR;
    return fmi2Error;
}

static void warn_host(Instance *inst, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(inst, fmi2Warning, LOG_HOST, fmt, ap);
    va_end(ap);
}

static void vlog_discard(Instance *inst, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(inst, fmi2Discard, LOG_WARNING, fmt, ap);
    va_end(ap);
}

/* A refused call that leaves the instance as it was (bad argument, not a model failure). */
static fmi2Status refuse(Instance *inst, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(inst, fmi2Error, LOG_ERROR, fmt, ap);
    va_end(ap);
    return fmi2Error;
}

static const char *state_name(int state)
{
    switch (state) {
    case S_INSTANTIATED: return "Instantiated";
    case S_INIT: return "Initialization Mode";
    case S_EVENT: return "Event Mode";
    case S_CONTINUOUS: return "Continuous-Time Mode";
    case S_STEP_COMPLETE: return "Step Complete";
    case S_TERMINATED: return "Terminated";
    case S_STEP_FAILED: return "Step Failed";
    default: return "Error";
    }
}

/* The call-state check every entry point starts with. */
static int bad_call(Instance *inst, const char *fn, int allowed)
{
    if (inst->state & allowed)
        return 0;
    refuse(inst, "%s: not allowed in state %s", fn, state_name(inst->state));
    return 1;
}

#define ENTER(fn, allowed)                              \
    Instance *inst = (Instance *)c;                     \
    if (!inst) return fmi2Error;                        \
    if (bad_call(inst, fn, allowed)) return fmi2Error

/* ---- version, instantiation */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging_on)
{
    (void)resources;
    (void)visible;
    const char *who = name && name[0] ? name : "muscle";
    if (!cb || !cb->allocateMemory || !cb->freeMemory) {
        if (cb && cb->logger)
            cb->logger(cb->componentEnvironment, who, fmi2Error, "logStatusError",
                       "fmi2Instantiate: allocateMemory and freeMemory callbacks are required");
        return NULL;
    }
    const char *problem = NULL;
    if (!name || !name[0])
        problem = "fmi2Instantiate: instanceName must be a non-empty string";
    else if (type != fmi2ModelExchange && type != fmi2CoSimulation)
        problem = "fmi2Instantiate: fmuType must be fmi2ModelExchange or fmi2CoSimulation";
    else if (!guid || strcmp(guid, MODEL_GUID) != 0)
        problem = "fmi2Instantiate: GUID does not match this binary (expected " MODEL_GUID ")";
    if (problem) {
        if (cb->logger)
            cb->logger(cb->componentEnvironment, who, fmi2Error, "logStatusError", "%s", problem);
        return NULL;
    }
    Instance *inst = cb->allocateMemory(1, sizeof *inst);
    if (!inst)
        return NULL;
    inst->cb = *cb;
    inst->type = type;
    snprintf(inst->name, sizeof inst->name, "%s", name);
    inst->log_mask = logging_on ? (LOG_EVENTS | LOG_WARNING | LOG_ERROR) : 0;
    model_defaults(&inst->m);
    inst->state = S_INSTANTIATED;
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst)
        inst->cb.freeMemory(inst);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    ENTER("fmi2SetDebugLogging", S_ANY);
    unsigned mask = 0;
    if (n == 0)
        mask = LOG_EVENTS | LOG_WARNING | LOG_ERROR | LOG_ALL;
    for (size_t k = 0; k < n; k++) {
        unsigned bit = 0;
        for (unsigned j = 0; j < N_CATEGORIES; j++)
            if (cats && cats[k] && strcmp(cats[k], CATEGORIES[j]) == 0)
                bit = 1u << j;
        if (!bit)
            return refuse(inst, "fmi2SetDebugLogging: unknown logging category '%s'; expected one of "
                          "logEvents, logStatusWarning, logStatusError, logAll",
                          cats && cats[k] ? cats[k] : "(null)");
        mask |= bit;
    }
    inst->log_mask = on ? (inst->log_mask | mask) : (inst->log_mask & ~mask);
    return fmi2OK;
}

/* ---- initialisation, termination, reset */

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop)
{
    ENTER("fmi2SetupExperiment", S_INSTANTIATED);
    if (tol_defined && !(tol > 0.0 && tol <= MODEL_MAX_RTOL))
        return refuse(inst, "fmi2SetupExperiment: tolerance = %g; expected a relative tolerance in (0, %g]",
                      tol, MODEL_MAX_RTOL);
    if (!isfinite(start))
        return refuse(inst, "fmi2SetupExperiment: startTime = %g; expected a finite time", start);
    if (stop_defined && !(stop >= start))
        return refuse(inst, "fmi2SetupExperiment: stopTime = %g must not be before startTime = %g", stop, start);
    inst->start_time = start;
    /* Co-Simulation: the internal integrator works to a tenth of the host's tolerance, so
     * the force's global error stays below tol x 1 N (floored at MODEL_MIN_RTOL); undefined
     * keeps MODEL_DEFAULT_RTOL */
    inst->m.rtol = tol_defined ? fmax(TOLERANCE_SAFETY * tol, MODEL_MIN_RTOL) : MODEL_DEFAULT_RTOL;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    ENTER("fmi2EnterInitializationMode", S_INSTANTIATED);
    inst->state = S_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    ENTER("fmi2ExitInitializationMode", S_INIT);
    Model *m = &inst->m;
    if (model_check(m) || model_start(m, inst->start_time))
        return error(inst, "fmi2ExitInitializationMode: %s", m->message);
    /* the events at the start time (a pulse onset) happen in the first fmi2DoStep or
     * fmi2NewDiscreteStates, with the inputs the host sets before it */
    inst->state = inst->type == fmi2ModelExchange ? S_EVENT : S_STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    ENTER("fmi2Terminate", S_EVENT | S_CONTINUOUS | S_STEP_COMPLETE | S_STEP_FAILED);
    inst->state = S_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    ENTER("fmi2Reset", S_ANY);
    model_defaults(&inst->m);
    inst->start_time = 0.0;
    inst->time_unused = inst->time_set_back = 0;
    inst->state = S_INSTANTIATED;
    return fmi2OK;
}

/* ---- getting and setting values */

/* Outputs and derivatives from the current state; never a NaN or inf with fmi2OK. */
static int compute(Instance *inst)
{
    Model *m = &inst->m;
    inst->time_unused = 0;
    if (inst->state == S_INIT && (model_check(m) || model_start(m, inst->start_time)))
        return -1;    /* initialization mode: the rest state of the values set so far */
    if (model_evaluate(m))
        return -1;
    for (unsigned vr = FIRST_OUTPUT; vr < NUM_VARS; vr++)
        if (!isfinite(m->r[vr])) {
            snprintf(m->message, MODEL_MESSAGE_SIZE, "%s = %g at t = %.17g s: the state (x_ce = %g m, "
                     "with Ca = %g mol/L, q_d = %g C) is outside what the model can evaluate",
                     var_info(vr)->name, m->r[vr], m->time, m->r[VR_x_ce], m->r[VR_Ca], m->r[VR_q_d]);
            return -1;
        }
    return 0;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[])
{
    ENTER("fmi2GetReal", S_RUNNING);
    if (n > 0 && (!vr || !value))
        return refuse(inst, "fmi2GetReal: vr[] and value[] must not be NULL");
    for (size_t k = 0; k < n; k++)
        if (vr[k] >= NUM_VARS)
            return refuse(inst, "fmi2GetReal: unknown value reference %u; expected 0..%d", vr[k], NUM_VARS - 1);
    if (inst->state != S_ERROR && compute(inst))   /* in Initialization Mode the host can still mend it */
        return (inst->state == S_INIT ? refuse : error)(inst, "fmi2GetReal: %s", inst->m.message);
    for (size_t k = 0; k < n; k++)
        value[k] = inst->m.r[vr[k]];
    return fmi2OK;
}

/* Why variable vr cannot be set now, or NULL. */
static const char *not_settable(const Instance *inst, unsigned vr)
{
    const VarInfo *v = var_info(vr);
    int before_init = inst->state & (S_INSTANTIATED | S_INIT);
    if (v->causality == CAUS_OUTPUT || v->causality == CAUS_LOCAL)
        return "is calculated by the model and cannot be set";
    if (v->causality == CAUS_INPUT)
        return NULL;
    if (before_init)
        return NULL;
    if (v->variability == VAR_FIXED)
        return "is a fixed parameter; it can only be set before fmi2ExitInitializationMode";
    if (inst->state == S_CONTINUOUS)
        return "is a tunable parameter; it can only be set in Event Mode or between steps";
    return NULL;
}

static void apply_change(Instance *inst, unsigned vr, double value)
{
    Model *m = &inst->m;
    int running = !(inst->state & (S_INSTANTIATED | S_INIT));
    if (inst->state == S_EVENT && m->r[vr] != value && vr != VR_amplitude && vr != VR_frequency)
        inst->rhs_changed = 1;   /* the host must restart its integrator (amplitude, frequency act at onsets) */
    if (inst->state == S_EVENT && vr == VR_k_l && m->r[vr] != value)
        inst->nominal_changed = 1;
    m->r[vr] = value;
    if (!running)
        return;
    if (vr == VR_v_ext)
        stim_set_v_ext(&m->stim, m->r, value, m->time);
    else if (vr == VR_frequency || var_info(vr)->variability == VAR_TUNABLE)
        stim_reschedule(&m->stim, m->r, m->time);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[])
{
    ENTER("fmi2SetReal", S_INSTANTIATED | S_INIT | S_EVENT | S_CONTINUOUS | S_STEP_COMPLETE);
    if (n > 0 && (!vr || !value))
        return refuse(inst, "fmi2SetReal: vr[] and value[] must not be NULL");
    for (size_t k = 0; k < n; k++) {   /* check everything first: all or nothing */
        if (vr[k] >= NUM_VARS)
            return refuse(inst, "fmi2SetReal: unknown value reference %u; expected 0..%d", vr[k], NUM_VARS - 1);
        const char *why = not_settable(inst, vr[k]);
        if (why)
            return refuse(inst, "fmi2SetReal: %s (value reference %u) %s", var_info(vr[k])->name, vr[k], why);
    }
    if (!(inst->state & (S_INSTANTIATED | S_INIT))) {   /* running: the new set must be valid */
        Model trial = inst->m;
        for (size_t k = 0; k < n; k++)
            trial.r[vr[k]] = value[k];
        if (model_check(&trial))
            return refuse(inst, "fmi2SetReal: %s", trial.message);
        if (inst->m.stim.count >= HISTORY_CAPACITY)
            return refuse(inst, "fmi2SetReal: delay history full (%d pending voltage changes)", HISTORY_CAPACITY);
    }
    for (size_t k = 0; k < n; k++)
        apply_change(inst, vr[k], value[k]);
    return fmi2OK;
}

static fmi2Status no_such_type(Instance *inst, const char *fn, const char *type, size_t n,
                               const fmi2ValueReference vr[])
{
    if (n == 0)
        return fmi2OK;
    return refuse(inst, "%s: unknown value reference %u: this FMU has no %s variables", fn,
                  vr ? vr[0] : 0u, type);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{
    ENTER("fmi2GetInteger", S_RUNNING);
    (void)v;
    return no_such_type(inst, "fmi2GetInteger", "Integer", n, vr);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{
    ENTER("fmi2GetBoolean", S_RUNNING);
    (void)v;
    return no_such_type(inst, "fmi2GetBoolean", "Boolean", n, vr);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{
    ENTER("fmi2GetString", S_RUNNING);
    (void)v;
    return no_such_type(inst, "fmi2GetString", "String", n, vr);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{
    ENTER("fmi2SetInteger", S_INSTANTIATED | S_INIT | S_EVENT | S_CONTINUOUS | S_STEP_COMPLETE);
    (void)v;
    return no_such_type(inst, "fmi2SetInteger", "Integer", n, vr);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{
    ENTER("fmi2SetBoolean", S_INSTANTIATED | S_INIT | S_EVENT | S_CONTINUOUS | S_STEP_COMPLETE);
    (void)v;
    return no_such_type(inst, "fmi2SetBoolean", "Boolean", n, vr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{
    ENTER("fmi2SetString", S_INSTANTIATED | S_INIT | S_EVENT | S_CONTINUOUS | S_STEP_COMPLETE);
    (void)v;
    return no_such_type(inst, "fmi2SetString", "String", n, vr);
}

/* ---- FMU state: a copy of the model (the FMI call state is not part of it) */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    ENTER("fmi2GetFMUstate", S_ANY);
    if (!state)
        return refuse(inst, "fmi2GetFMUstate: FMUstate pointer must not be NULL");
    Model *copy = *state ? (Model *)*state : inst->cb.allocateMemory(1, sizeof(Model));
    if (!copy)
        return error(inst, "fmi2GetFMUstate: out of memory (%u bytes)", (unsigned)sizeof(Model));
    *copy = inst->m;
    *state = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    ENTER("fmi2SetFMUstate", S_ANY);
    if (!state)
        return refuse(inst, "fmi2SetFMUstate: FMUstate must not be NULL");
    inst->m = *(const Model *)state;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    ENTER("fmi2FreeFMUstate", S_ANY);
    if (state && *state) {
        inst->cb.freeMemory(*state);
        *state = NULL;
    }
    return fmi2OK;
}

static uint64_t checksum(const void *data, size_t n)   /* FNV-1a, 64 bit */
{
    const unsigned char *p = data;
    uint64_t h = 1469598103934665603ull;
    for (size_t k = 0; k < n; k++)
        h = (h ^ p[k]) * 1099511628211ull;
    return h;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    ENTER("fmi2SerializedFMUstateSize", S_ANY);
    if (!state || !size)
        return refuse(inst, "fmi2SerializedFMUstateSize: FMUstate and size must not be NULL");
    *size = sizeof(SerialHeader) + sizeof(Model);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte out[], size_t size)
{
    ENTER("fmi2SerializeFMUstate", S_ANY);
    if (!state || !out)
        return refuse(inst, "fmi2SerializeFMUstate: FMUstate and buffer must not be NULL");
    if (size < sizeof(SerialHeader) + sizeof(Model))
        return refuse(inst, "fmi2SerializeFMUstate: buffer of %u bytes; expected %u", (unsigned)size,
                      (unsigned)(sizeof(SerialHeader) + sizeof(Model)));
    SerialHeader h;
    memset(&h, 0, sizeof h);
    memcpy(h.magic, SERIAL_MAGIC, 8);
    h.version = SERIAL_VERSION;
    h.model_size = (uint32_t)sizeof(Model);
    h.checksum = checksum(state, sizeof(Model));
    snprintf(h.guid, sizeof h.guid, "%s", MODEL_GUID);
    memcpy(out, &h, sizeof h);
    memcpy(out + sizeof h, state, sizeof(Model));
    return fmi2OK;
}

/* A deserialized model must be one this build could have made. */
static const char *implausible(const Model *m)
{
    const Stimulus *s = &m->stim;
    if (s->first < 0 || s->first >= HISTORY_CAPACITY || s->count < 0 || s->count > HISTORY_CAPACITY)
        return "delay history indices out of range";
    for (int vr = 0; vr < NUM_VARS; vr++)
        if (isnan(m->r[vr]))
            return "a variable is NaN";
    return NULL;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte in[], size_t size, fmi2FMUstate *state)
{
    ENTER("fmi2DeSerializeFMUstate", S_ANY);
    SerialHeader h;
    if (!in || !state)
        return refuse(inst, "fmi2DeSerializeFMUstate: buffer and FMUstate pointer must not be NULL");
    if (size < sizeof h)
        return refuse(inst, "fmi2DeSerializeFMUstate: %u bytes is too short for a state header (%u)",
                      (unsigned)size, (unsigned)sizeof h);
    memcpy(&h, in, sizeof h);
    if (memcmp(h.magic, SERIAL_MAGIC, 8) != 0)
        return refuse(inst, "fmi2DeSerializeFMUstate: not a muscle FMU state (bad magic)");
    if (h.version != SERIAL_VERSION)
        return refuse(inst, "fmi2DeSerializeFMUstate: state version %u; expected %u", h.version, SERIAL_VERSION);
    h.guid[sizeof h.guid - 1] = '\0';
    if (strcmp(h.guid, MODEL_GUID) != 0)
        return refuse(inst, "fmi2DeSerializeFMUstate: state from another build (GUID %s; expected %s)",
                      h.guid, MODEL_GUID);
    if (h.model_size != sizeof(Model) || size != sizeof h + sizeof(Model))
        return refuse(inst, "fmi2DeSerializeFMUstate: %u bytes; expected %u", (unsigned)size,
                      (unsigned)(sizeof h + sizeof(Model)));
    if (checksum(in + sizeof h, sizeof(Model)) != h.checksum)
        return refuse(inst, "fmi2DeSerializeFMUstate: checksum mismatch (corrupted state)");
    const char *why = implausible((const Model *)(const void *)(in + sizeof h));
    if (why)
        return refuse(inst, "fmi2DeSerializeFMUstate: %s", why);
    Model *copy = *state ? (Model *)*state : inst->cb.allocateMemory(1, sizeof(Model));
    if (!copy)
        return error(inst, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(copy, in + sizeof h, sizeof(Model));
    *state = copy;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[])
{
    ENTER("fmi2GetDirectionalDerivative", S_RUNNING);
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return refuse(inst, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative=false)");
}

/* ---- Model Exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    ENTER("fmi2EnterEventMode", S_EVENT | S_CONTINUOUS);
    inst->state = S_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    ENTER("fmi2NewDiscreteStates", S_EVENT);
    Model *m = &inst->m;
    if (!info)
        return refuse(inst, "fmi2NewDiscreteStates: eventInfo must not be NULL");
    double v_before = m->stim.v, vd_before = m->st.v_d;
    int crossings = model_events(m);
    if (crossings < 0)
        return error(inst, "fmi2NewDiscreteStates: %s", m->message);
    if (m->stim.v != v_before || m->st.v_d != vd_before || crossings)
        log_event(inst, "t = %.17g s: v = %g V, delayed v = %g V, %d threshold crossing(s)", m->time,
                  m->stim.v, m->st.v_d, crossings);
    double next = fmin(stim_next_event(&m->stim, m->r, m->time), stages_next_crossing(m));
    /* der(x_ce) changes its form where the delayed side does: a host must restart there */
    int restart = crossings > 0 || m->st.v_d != vd_before || inst->rhs_changed;
    info->nominalsOfContinuousStatesChanged = inst->nominal_changed ? fmi2True : fmi2False;
    inst->rhs_changed = inst->nominal_changed = 0;
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->valuesOfContinuousStatesChanged = restart ? fmi2True : fmi2False;
    info->nextEventTimeDefined = next < INFINITY;
    info->nextEventTime = next < INFINITY ? next : 0.0;
    inst->reported_next = next;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    ENTER("fmi2EnterContinuousTimeMode", S_EVENT);
    inst->state = S_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean no_set_prior, fmi2Boolean *enter_event,
                                       fmi2Boolean *terminate)
{
    ENTER("fmi2CompletedIntegratorStep", S_CONTINUOUS);
    (void)no_set_prior;
    if (!enter_event || !terminate)
        return refuse(inst, "fmi2CompletedIntegratorStep: output pointers must not be NULL");
    /* an input change scheduled a time event before the one the host knows of */
    Model *m = &inst->m;
    *enter_event = stim_next_event(&m->stim, m->r, m->time) < inst->reported_next ? fmi2True : fmi2False;
    *terminate = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    ENTER("fmi2SetTime", S_EVENT | S_CONTINUOUS);
    if (!isfinite(time))
        return refuse(inst, "fmi2SetTime: time = %g; expected a finite time", time);
    if (inst->state == S_CONTINUOUS && inst->time_unused && time < inst->time_set
        && ++inst->time_set_back == STALE_TIME_WARN)
        warn_host(inst, "fmi2SetTime: the host set t = %.17g s, then t = %.17g s before evaluating anything "
                  "(%d times so far): the derivatives are evaluated at the time set last, not at its "
                  "integrator's. OpenModelica's OMSimulator 2.1.3 does this in Model Exchange (a host defect, "
                  "fixed after that release) and its results are then wrong: use Co-Simulation there "
                  "(docs/hosts.md)", inst->time_set, time, STALE_TIME_WARN);
    inst->time_set = time;
    inst->time_unused = 1;
    inst->m.time = time;
    return fmi2OK;
}

static const fmi2ValueReference STATES[NUM_STATES] = STATE_VRS;

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    ENTER("fmi2SetContinuousStates", S_CONTINUOUS);
    if (nx != NUM_STATES || !x)
        return refuse(inst, "fmi2SetContinuousStates: nx = %u; expected %d", (unsigned)nx, NUM_STATES);
    for (size_t k = 0; k < nx; k++)
        if (!isfinite(x[k]))
            return refuse(inst, "fmi2SetContinuousStates: %s = %g; expected a finite value",
                          var_info(STATES[k])->name, x[k]);
    for (size_t k = 0; k < nx; k++)
        inst->m.r[STATES[k]] = x[k];
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    ENTER("fmi2GetContinuousStates", S_RUNNING);
    if (nx != NUM_STATES || !x)
        return refuse(inst, "fmi2GetContinuousStates: nx = %u; expected %d", (unsigned)nx, NUM_STATES);
    for (size_t k = 0; k < nx; k++)
        x[k] = inst->m.r[STATES[k]];
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    ENTER("fmi2GetNominalsOfContinuousStates", S_ANY);
    if (nx != NUM_STATES || !x)
        return refuse(inst, "fmi2GetNominalsOfContinuousStates: nx = %u; expected %d", (unsigned)nx, NUM_STATES);
    /* the scale of x_ce follows the stiffness it works against (the table's value before) */
    int known = !(inst->state & (S_INSTANTIATED | S_INIT));
    x[0] = known ? model_x_scale(&inst->m, FORCE_NOMINAL) : var_info(STATES[0])->nominal;
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx)
{
    ENTER("fmi2GetDerivatives", S_RUNNING);
    static const fmi2ValueReference DERS[NUM_STATES] = DERIVATIVE_VRS;
    if (nx != NUM_STATES || !dx)
        return refuse(inst, "fmi2GetDerivatives: nx = %u; expected %d", (unsigned)nx, NUM_STATES);
    if (inst->state != S_ERROR && compute(inst))   /* Error: the last values */
        return (inst->state == S_INIT ? refuse : error)(inst, "fmi2GetDerivatives at t = %.17g s: %s",
                                                         inst->m.time, inst->m.message);
    for (size_t k = 0; k < nx; k++)
        dx[k] = inst->m.r[DERS[k]];
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t ni)
{
    ENTER("fmi2GetEventIndicators", S_RUNNING);
    if (ni != NUM_EVENT_INDICATORS || !z)
        return refuse(inst, "fmi2GetEventIndicators: ni = %u; expected %d", (unsigned)ni, NUM_EVENT_INDICATORS);
    if (inst->state != S_ERROR && compute(inst))
        return (inst->state == S_INIT ? refuse : error)(inst, "fmi2GetEventIndicators at t = %.17g s: %s",
                                                         inst->m.time, inst->m.message);
    model_event_indicators(&inst->m, z);
    if (!isfinite(z[0]))
        return error(inst, "fmi2GetEventIndicators at t = %.17g s: an indicator is not finite (x_ce = %g m, "
                     "Ca = %g mol/L)", inst->m.time, inst->m.r[VR_x_ce], inst->m.r[VR_Ca]);
    return fmi2OK;
}

/* ---- Co-Simulation */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior)
{
    ENTER("fmi2DoStep", S_STEP_COMPLETE);
    (void)no_set_prior;
    Model *m = &inst->m;
    if (!(h > 0.0) || !isfinite(h))
        return refuse(inst, "fmi2DoStep: communicationStepSize = %g; expected > 0", h);
    if (!isfinite(t) || fabs(t - m->time) > 1e-12 * fmax(1.0, fabs(m->time)))
        return refuse(inst, "fmi2DoStep: currentCommunicationPoint = %.17g; expected the FMU time %.17g",
                      t, m->time);
    double t_end = t + h;
    if (!isfinite(t_end) || !(t_end > m->time))
        return refuse(inst, "fmi2DoStep: step of %g s from %.17g s does not advance time", h, t);
    int done = cosim_step(m, t_end, NULL);
    if (done == COSIM_BUDGET) {
        inst->state = S_STEP_FAILED;
        vlog_discard(inst, "fmi2DoStep: stopped at t = %.17g s after %d internal steps; the step to %.17g s "
                     "is too long (fmi2GetRealStatus(fmi2LastSuccessfulTime) gives the time reached)",
                     m->time, COSIM_MAX_STEPS, t_end);
        return fmi2Discard;
    }
    if (done)
        return error(inst, "fmi2DoStep from t = %.17g s: %s", t, m->message);
    m->time = t_end;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    ENTER("fmi2CancelStep", S_RUNNING);
    return refuse(inst, "fmi2CancelStep: fmi2DoStep is synchronous; there is no step to cancel");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    ENTER("fmi2SetRealInputDerivatives", S_ANY);
    (void)vr; (void)n; (void)order; (void)value;
    return refuse(inst, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs=false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[])
{
    ENTER("fmi2GetRealOutputDerivatives", S_ANY);
    (void)vr; (void)n; (void)order; (void)value;
    return refuse(inst, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder=0)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    ENTER("fmi2GetStatus", S_ANY);
    (void)s; (void)value;
    return refuse(inst, "fmi2GetStatus: no asynchronous step; status kinds are not provided");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    ENTER("fmi2GetRealStatus", S_ANY);
    if (s != fmi2LastSuccessfulTime || !value)
        return refuse(inst, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is provided");
    *value = inst->m.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    ENTER("fmi2GetIntegerStatus", S_ANY);
    (void)s; (void)value;
    return refuse(inst, "fmi2GetIntegerStatus: no integer status is provided");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    ENTER("fmi2GetBooleanStatus", S_ANY);
    if (s != fmi2Terminated || !value)
        return refuse(inst, "fmi2GetBooleanStatus: only fmi2Terminated is provided");
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    ENTER("fmi2GetStringStatus", S_ANY);
    (void)s; (void)value;
    return refuse(inst, "fmi2GetStringStatus: no string status is provided");
}
