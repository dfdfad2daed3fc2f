/* The FMI-version-neutral instance (instance.h): logging, call states, get/set, the Model
 * Exchange and Co-Simulation steps. The model itself is in model.c, stimulus.c and cosim.c. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "cosim.h"
#include "guid.h"
#include "instance.h"

/* Logging categories, as declared in modelDescription.xml. */
static const char *const CATEGORIES[] = {"logEvents", "logStatusWarning", "logStatusError", "logAll"};
#define N_CATEGORIES 4
enum { LOG_EVENTS = 1, LOG_WARNING = 2, LOG_ERROR = 4, LOG_ALL = 8,
       LOG_HOST = 16 /* a warning about the host's calls: logged as logStatusWarning, always */ };
#define STALE_TIME_WARN 3     /* set-backs of an unused time before the host warning */

/* ---- logging */

static void vlog(Instance *inst, int status, unsigned category, const char *fmt, va_list ap)
{
    int always = status >= ST_DISCARD || (category & LOG_HOST);   /* and discards and errors */
    if (!always && !(inst->log_mask & (category | LOG_ALL)))
        return;
    char msg[MODEL_MESSAGE_SIZE + 128];
    vsnprintf(msg, sizeof msg, fmt, ap);
    const char *cat = category == LOG_EVENTS ? "logEvents"
                    : category & (LOG_WARNING | LOG_HOST) ? "logStatusWarning" : "logStatusError";
    inst->host->log(inst, status, cat, msg);
}

static void say(Instance *inst, int status, unsigned category, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(inst, status, category, fmt, ap);
    va_end(ap);
}

int inst_refuse(Instance *inst, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(inst, ST_ERROR, LOG_ERROR, fmt, ap);
    va_end(ap);
    return ST_ERROR;
}

static const char *state_name(const Instance *inst)
{
    switch (inst->state) {
    case S_INSTANTIATED: return "Instantiated";
    case S_INIT: return "Initialization Mode";
    case S_EVENT: return "Event Mode";
    case S_CONTINUOUS: return "Continuous-Time Mode";
    case S_STEP: return inst->host->step_state;
    case S_TERMINATED: return "Terminated";
    case S_STEP_FAILED: return "Step Failed (the last step was discarded)";
    default: return "Error";
    }
}

int inst_bad_call(Instance *inst, const char *fn, int allowed)
{
    if (inst->state & allowed)
        return 0;
    inst_refuse(inst, "%s: not allowed in state %s", fn, state_name(inst));
    return 1;
}

/* ---- instantiation, set-up, initialisation */

const char *inst_instantiation_problem(const char *name, const char *token)
{
    if (!name || !name[0])
        return "instanceName must be a non-empty string";
    if (!token || strcmp(token, MODEL_GUID) != 0)
        return "the GUID (instantiation token) does not match this binary (expected " MODEL_GUID ")";
    return NULL;
}

void inst_init(Instance *inst, const HostHooks *host, const char *name, int kind, int logging_on)
{
    inst->host = host;
    inst->kind = kind;
    snprintf(inst->name, sizeof inst->name, "%s", name);
    inst->log_mask = logging_on ? (LOG_EVENTS | LOG_WARNING | LOG_ERROR) : 0;
    model_defaults(&inst->m);
    inst->m.ramp = kind != KIND_ME;   /* co-simulation: x_in ramps at v_in within a step */
    inst->state = S_INSTANTIATED;
}

int inst_set_logging(Instance *inst, const char *fn, int on, size_t n, const char *const cats[])
{
    unsigned mask = 0;
    if (n == 0)
        mask = LOG_EVENTS | LOG_WARNING | LOG_ERROR | LOG_ALL;
    for (size_t k = 0; k < n; k++) {
        unsigned bit = 0;
        for (unsigned j = 0; j < N_CATEGORIES; j++)
            if (cats && cats[k] && strcmp(cats[k], CATEGORIES[j]) == 0)
                bit = 1u << j;
        if (!bit)
            return inst_refuse(inst, "%s: unknown logging category '%s'; expected one of logEvents, "
                               "logStatusWarning, logStatusError, logAll", fn, cats && cats[k] ? cats[k] : "(null)");
        mask |= bit;
    }
    inst->log_mask = on ? (inst->log_mask | mask) : (inst->log_mask & ~mask);
    return ST_OK;
}

int inst_setup(Instance *inst, const char *fn, int tol_defined, double tol, double start, int stop_defined,
               double stop)
{
    if (tol_defined && !(tol > 0.0 && tol <= MODEL_MAX_RTOL))
        return inst_refuse(inst, "%s: tolerance = %g; expected a relative tolerance in (0, %g]", fn, tol,
                           MODEL_MAX_RTOL);
    if (!isfinite(start))
        return inst_refuse(inst, "%s: startTime = %g; expected a finite time", fn, start);
    if (stop_defined && !(stop >= start))
        return inst_refuse(inst, "%s: stopTime = %g must not be before startTime = %g", fn, stop, start);
    inst->start_time = start;
    /* Co-Simulation: the internal integrator works to a tenth of the host's tolerance, so
     * the force's global error stays below tol x 1 N (floored at MODEL_MIN_RTOL); undefined
     * keeps MODEL_DEFAULT_RTOL */
    inst->m.rtol = tol_defined ? fmax(TOLERANCE_SAFETY * tol, MODEL_MIN_RTOL) : MODEL_DEFAULT_RTOL;
    return ST_OK;
}

int inst_exit_init(Instance *inst, const char *fn)
{
    Model *m = &inst->m;
    if (model_check(m) || model_start(m, inst->start_time))
        return inst_fail(inst, "%s: %s", fn, m->message);
    /* the events at the start time (a pulse onset) happen in the first step or event
     * update, with the inputs the host sets before it */
    inst->state = inst->kind == KIND_ME || inst->event_mode ? S_EVENT : S_STEP;
    return ST_OK;
}

void inst_reset(Instance *inst)
{
    model_defaults(&inst->m);
    inst->m.ramp = inst->kind != KIND_ME;
    inst->start_time = 0.0;
    inst->time_unused = inst->time_set_back = inst->length_jump_warned = 0;
    inst->rhs_changed = inst->nominal_changed = 0;
    inst->state = S_INSTANTIATED;
}

/* ---- getting and setting values */

/* Outputs and derivatives from the current state; never a NaN or inf with ST_OK. */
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

/* compute(), or the error it gives: refused in Initialization Mode (the host can still mend
 * the values), an error otherwise; in the error state the last values stand. */
static int computed(Instance *inst, const char *fn)
{
    if (inst->state == S_ERROR || !compute(inst))
        return ST_OK;
    if (inst->state == S_INIT)
        return inst_refuse(inst, "%s at t = %.17g s: %s", fn, inst->m.time, inst->m.message);
    return inst_fail(inst, "%s at t = %.17g s: %s", fn, inst->m.time, inst->m.message);
}

static int unknown_vr(Instance *inst, const char *fn, size_t n, const unsigned int vr[])
{
    for (size_t k = 0; k < n; k++)
        if (vr[k] >= NUM_VARS)
            return inst_refuse(inst, "%s: unknown value reference %u; expected 0..%d", fn, vr[k], NUM_VARS - 1);
    return ST_OK;
}

int inst_get_real(Instance *inst, const char *fn, const unsigned int vr[], size_t n, double value[])
{
    if (n > 0 && (!vr || !value))
        return inst_refuse(inst, "%s: the value references and values must not be NULL", fn);
    if (unknown_vr(inst, fn, n, vr) || computed(inst, fn))
        return ST_ERROR;
    for (size_t k = 0; k < n; k++)
        value[k] = inst->m.r[vr[k]];
    return ST_OK;
}

static const char FIXED[] = "is a fixed parameter; it can only be set before ";   /* + fmiXExitInit... */

/* Why variable vr cannot be set now, or NULL. */
static const char *not_settable(const Instance *inst, unsigned vr)
{
    const VarInfo *v = var_info(vr);
    if (v->causality == CAUS_OUTPUT || v->causality == CAUS_LOCAL)
        return "is calculated by the model and cannot be set";
    if (v->causality == CAUS_INDEPENDENT)
        return "is the independent variable; the host sets the time through the step or SetTime";
    if (v->causality == CAUS_INPUT || (inst->state & (S_INSTANTIATED | S_INIT)))
        return NULL;
    if (v->variability == VAR_FIXED)
        return FIXED;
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
    /* Continuous-Time Mode: the host holds the state x_ce_rel = x_ce - x_in, so x_ce moves with
     * x_in; in Event Mode x_ce is continuous and the state jumps (rhs_changed tells the host) */
    if (vr == VR_x_in && inst->state == S_CONTINUOUS && model_imposed(m)) {
        /* a ramp's sets follow v_in since the last set: only the part beyond that is a jump */
        double jump = value - m->r[VR_x_in], stretch = m->r[VR_x_ce] - m->r[VR_x_in];
        double unexplained = jump - m->r[VR_v_in] * (m->time - m->t_in);
        if (fabs(unexplained) > fabs(stretch) && !inst->length_jump_warned) {
            inst->length_jump_warned = 1;   /* a step the host meant, taken as a move of the whole muscle */
            say(inst, ST_WARNING, LOG_HOST, "x_in jumped by %.6g m in Continuous-Time Mode at t = %.17g s: "
                "%.6g m beyond what v_in = %.6g m/s explains since it was set at t = %.17g s, more than the "
                "series spring's stretch (%.6g m): x_ce moved with it (the state x_ce_rel is held there), so a "
                "length step gave no release. A step belongs in Event Mode; with fmpy's input table write it "
                "as a ramp of x_in with v_in its slope (docs/hosts.md). Said once",
                jump, m->time, unexplained, m->r[VR_v_in], m->t_in, stretch);
        }
        m->r[VR_x_ce] += jump;
    }
    m->r[vr] = value;
    if (!running)
        return;
    if (vr == VR_x_in)   /* co-simulation: the ramp x_in + v_in (t - t_in) starts from the value set, now */
        m->t_in = m->time;
    else if (vr == VR_v_ext)
        stim_set_v_ext(&m->stim, m->r, value, m->time);
    else if (vr == VR_frequency || var_info(vr)->variability == VAR_TUNABLE)
        stim_reschedule(&m->stim, m->r, m->time);
}

/* Running: would the new values make an invalid model? (Tried in place, then undone.) */
static int invalid_set(Instance *inst, const char *fn, const unsigned int vr[], size_t n, const double value[])
{
    Model *m = &inst->m;
    if (m->stim.count >= HISTORY_CAPACITY)
        return inst_refuse(inst, "%s: delay history full (%d pending voltage changes)", fn, HISTORY_CAPACITY);
    double old[NUM_VARS];
    memcpy(old, m->r, sizeof old);
    for (size_t k = 0; k < n; k++)
        m->r[vr[k]] = value[k];
    int bad = model_check(m);
    memcpy(m->r, old, sizeof old);
    return bad ? inst_refuse(inst, "%s: %s", fn, m->message) : ST_OK;
}

int inst_set_real(Instance *inst, const char *fn, const unsigned int vr[], size_t n, const double value[])
{
    if (n > 0 && (!vr || !value))
        return inst_refuse(inst, "%s: the value references and values must not be NULL", fn);
    if (unknown_vr(inst, fn, n, vr))
        return ST_ERROR;
    for (size_t k = 0; k < n; k++) {   /* check everything first: all or nothing */
        const char *why = not_settable(inst, vr[k]);
        if (why)
            return inst_refuse(inst, "%s: %s (value reference %u) %s%s", fn, var_info(vr[k])->name, vr[k], why,
                               why == FIXED ? inst->host->exit_init : "");
    }
    if (!(inst->state & (S_INSTANTIATED | S_INIT)) && invalid_set(inst, fn, vr, n, value))
        return ST_ERROR;
    for (size_t k = 0; k < n; k++)
        apply_change(inst, vr[k], value[k]);
    return ST_OK;
}

int inst_no_such_type(Instance *inst, const char *fn, const char *type, size_t n, const unsigned int vr[])
{
    if (n == 0)
        return ST_OK;
    return inst_refuse(inst, "%s: unknown value reference %u: this FMU has no %s variables", fn, vr ? vr[0] : 0u,
                       type);
}

/* ---- Model Exchange, and the events of Co-Simulation's Event Mode */

int inst_update_discrete(Instance *inst, const char *fn, EventUpdate *ev)
{
    Model *m = &inst->m;
    double v_before = m->stim.v, vd_before = m->st.v_d;
    int crossings = model_events(m);
    if (crossings < 0)
        return inst_fail(inst, "%s: %s", fn, m->message);
    if (m->stim.v != v_before || m->st.v_d != vd_before || crossings)
        say(inst, ST_OK, LOG_EVENTS, "t = %.17g s: v = %g V, delayed v = %g V, %d threshold crossing(s)",
            m->time, m->stim.v, m->st.v_d, crossings);
    double next = model_next_event(m, m->time);
    /* der(x_ce) changes its form where the delayed side does: a host must restart there */
    ev->values_changed = crossings > 0 || m->st.v_d != vd_before || inst->rhs_changed;
    ev->nominals_changed = inst->nominal_changed;
    inst->rhs_changed = inst->nominal_changed = 0;
    ev->next_defined = next < INFINITY;
    ev->next = next < INFINITY ? next : 0.0;
    inst->reported_next = next;
    return ST_OK;
}

int inst_completed_step(Instance *inst, const char *fn, int *enter_event)
{
    (void)fn;
    /* an input change scheduled a time event before the one the host knows of */
    Model *m = &inst->m;
    *enter_event = stim_next_event(&m->stim, m->r, m->time) < inst->reported_next;
    return ST_OK;
}

int inst_set_time(Instance *inst, const char *fn, double time)
{
    if (!isfinite(time))
        return inst_refuse(inst, "%s: time = %g; expected a finite time", fn, time);
    if (inst->state == S_CONTINUOUS && inst->time_unused && time < inst->time_set
        && ++inst->time_set_back == STALE_TIME_WARN)
        say(inst, ST_WARNING, LOG_HOST, "%s: the host set t = %.17g s, then t = %.17g s before evaluating "
            "anything (%d times so far): the derivatives are evaluated at the time set last, not at its "
            "integrator's. OpenModelica's OMSimulator 2.1.3 does this in Model Exchange (a host defect, "
            "fixed after that release) and its results are then wrong: use Co-Simulation there "
            "(docs/hosts.md)", fn, inst->time_set, time, STALE_TIME_WARN);
    inst->time_set = time;
    inst->time_unused = 1;
    inst->m.time = time;
    return ST_OK;
}

static const unsigned int STATES[NUM_STATES] = STATE_VRS;
static const unsigned int DERS[NUM_STATES] = DERIVATIVE_VRS;

static int bad_size(Instance *inst, const char *fn, const char *what, size_t n, size_t expected,
                    const void *array)
{
    if (n == expected && array)
        return 0;
    inst_refuse(inst, "%s: %s = %u%s; expected %u", fn, what, (unsigned)n, array ? "" : " with a NULL array",
                (unsigned)expected);
    return 1;
}

int inst_set_states(Instance *inst, const char *fn, const double x[], size_t nx)
{
    if (bad_size(inst, fn, "nx", nx, NUM_STATES, x))
        return ST_ERROR;
    for (size_t k = 0; k < nx; k++)
        if (!isfinite(x[k]))
            return inst_refuse(inst, "%s: %s = %g; expected a finite value", fn, var_info(STATES[k])->name, x[k]);
    inst->m.r[VR_x_ce] = x[0] + model_state_origin(&inst->m);
    inst->m.r[VR_fd] = x[1];
    return ST_OK;
}

int inst_get_states(Instance *inst, const char *fn, double x[], size_t nx)
{
    if (bad_size(inst, fn, "nx", nx, NUM_STATES, x))
        return ST_ERROR;
    x[0] = inst->m.r[VR_x_ce] - model_state_origin(&inst->m);
    x[1] = inst->m.r[VR_fd];
    return ST_OK;
}

int inst_get_nominals(Instance *inst, const char *fn, double x[], size_t nx)
{
    if (bad_size(inst, fn, "nx", nx, NUM_STATES, x))
        return ST_ERROR;
    /* the state's scale follows the stiffness it works against (the table's value before) */
    int known = !(inst->state & (S_INSTANTIATED | S_INIT));
    x[0] = known ? model_x_scale(&inst->m, FORCE_NOMINAL) : var_info(STATES[0])->nominal;
    x[1] = var_info(STATES[1])->nominal;
    return ST_OK;
}

int inst_get_derivatives(Instance *inst, const char *fn, double dx[], size_t nx)
{
    if (bad_size(inst, fn, "nx", nx, NUM_STATES, dx) || computed(inst, fn))
        return ST_ERROR;
    for (size_t k = 0; k < nx; k++)
        dx[k] = inst->m.r[DERS[k]];
    return ST_OK;
}

int inst_get_indicators(Instance *inst, const char *fn, double z[], size_t nz)
{
    if (bad_size(inst, fn, "the number of event indicators", nz, NUM_EVENT_INDICATORS, z)
        || computed(inst, fn))
        return ST_ERROR;
    model_event_indicators(&inst->m, z);
    if (!isfinite(z[0]))
        return inst_fail(inst, "%s at t = %.17g s: an indicator is not finite (x_ce = %g m, Ca = %g mol/L)", fn,
                     inst->m.time, inst->m.r[VR_x_ce], inst->m.r[VR_Ca]);
    return ST_OK;
}

/* ---- Co-Simulation */

/* Times within rounding of each other: the same communication point. */
static int same_time(double a, double b)
{
    return fabs(a - b) <= 1e-13 * fmax(1.0, fabs(b));
}

int inst_do_step(Instance *inst, const char *fn, double t, double h, StepResult *res)
{
    Model *m = &inst->m;
    res->event_needed = res->early = 0;
    res->reached = m->time;
    if (!(h > 0.0) || !isfinite(h))
        return inst_refuse(inst, "%s: communicationStepSize = %g; expected > 0", fn, h);
    if (!isfinite(t) || fabs(t - m->time) > 1e-12 * fmax(1.0, fabs(m->time)))
        return inst_refuse(inst, "%s: currentCommunicationPoint = %.17g; expected the FMU time %.17g", fn,
                           t, m->time);
    double t_end = t + h;
    if (!isfinite(t_end) || !(t_end > m->time))
        return inst_refuse(inst, "%s: step of %g s from %.17g s does not advance time", fn, h, t);
    if (inst->event_mode && inst->early_return) {   /* stop at the first event inside the step */
        if (model_events(m) < 0)
            return inst_fail(inst, "%s at t = %.17g s: %s", fn, t, m->message);
        double next = model_next_event(m, -INFINITY);
        if (next < t_end && !same_time(next, t_end) && next > m->time) {
            t_end = next;
            res->early = 1;
        }
    }
    int done = cosim_step(m, t_end, NULL);
    if (done == COSIM_BUDGET) {
        inst->state = S_STEP_FAILED;
        res->reached = m->time;
        say(inst, ST_DISCARD, LOG_WARNING, "%s: stopped at t = %.17g s after %d internal steps; the step to "
            "%.17g s is too long (the last successful time is the time reached)", fn, m->time, COSIM_MAX_STEPS,
            t_end);
        return ST_DISCARD;
    }
    if (done)
        return inst_fail(inst, "%s from t = %.17g s: %s", fn, t, m->message);
    m->time = t_end;
    res->reached = t_end;
    /* the events at t_end are handled in Event Mode, or at the start of the next step */
    res->event_needed = inst->event_mode && same_time(model_next_event(m, -INFINITY), t_end);
    return ST_OK;
}
