/* FMI 2.0 Co-Simulation glue of the native controller: the same variables and value
 * references as the pythonfmu controller (src/muscle_fmu/system/controller_fmu.py),
 * call-state checks, errors that name the variable. The law is in pi.c. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"

#include "controller_guid.h"
#include "pi.h"

enum { VR_PROFILE, VR_LEVEL, VR_TIME, VR_RAMP, VR_SINE_AMP, VR_SINE_FREQ, VR_KP, VR_KI, VR_BIAS, VR_UMIN,
       VR_UMAX, VR_REACH, VR_TABLE, VR_F, VR_AMPLITUDE, VR_TARGET, N_VR };
enum { ST_INSTANTIATED = 1, ST_INIT = 2, ST_STEP = 4, ST_TERMINATED = 8, ST_ERROR = 16 };

typedef struct {
    PIForce pi;
    fmi2CallbackFunctions cb;
    int state;
    double f_measured, amplitude, target;
    char table[4096];
    char name[64];
} Controller;

static fmi2Status say(Controller *c, fmi2Status status, const char *fmt, ...)
{
    char msg[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    if (c->cb.logger)
        c->cb.logger(c->cb.componentEnvironment, c->name, status, status == fmi2Warning ? "logStatusWarning"
                     : "logStatusError", "%s", msg);
    return status;
}

static int bad_state(Controller *c, const char *fn, int allowed)
{
    if (c->state & allowed)
        return 0;
    say(c, fmi2Error, "%s: not allowed in this state", fn);
    return 1;
}

#define ENTER(fn, allowed) \
    Controller *c = (Controller *)comp; \
    if (!c) return fmi2Error; \
    if (bad_state(c, fn, allowed)) return fmi2Error

static double *real_slot(Controller *c, fmi2ValueReference vr)
{
    PIForce *p = &c->pi;
    double *slots[N_VR] = {NULL, &p->target_level, &p->target_time, &p->ramp_duration, &p->sine_amplitude,
                           &p->sine_frequency, &p->kp, &p->ki, &p->u_bias, &p->u_min, &p->u_max, &p->f_reach,
                           NULL, &c->f_measured, &c->amplitude, &c->target};
    return vr < N_VR ? slots[vr] : NULL;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging)
{
    (void)resources; (void)visible; (void)logging;
    if (!cb || !cb->allocateMemory || !cb->freeMemory || type != fmi2CoSimulation || !guid
        || strcmp(guid, CONTROLLER_GUID) != 0)
        return NULL;
    Controller *c = cb->allocateMemory(1, sizeof *c);
    if (!c)
        return NULL;
    c->cb = *cb;
    snprintf(c->name, sizeof c->name, "%s", name ? name : "controller");
    pi_defaults(&c->pi);
    c->state = ST_INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component comp)
{
    Controller *c = (Controller *)comp;
    if (c)
        c->cb.freeMemory(c);
}

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    (void)on; (void)n; (void)cats;
    return comp ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean tol_defined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stop_defined, fmi2Real stop)
{
    ENTER("fmi2SetupExperiment", ST_INSTANTIATED);
    (void)tol_defined; (void)tol; (void)start; (void)stop_defined; (void)stop;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp)
{
    ENTER("fmi2EnterInitializationMode", ST_INSTANTIATED);
    c->state = ST_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp)
{
    ENTER("fmi2ExitInitializationMode", ST_INIT);
    if (pi_set_table(&c->pi, c->table) || pi_check(&c->pi)) {
        c->state = ST_ERROR;
        return say(c, fmi2Error, "controller: %s", c->pi.message);
    }
    double peak = pi_peak_target(&c->pi);
    if (peak > c->pi.f_reach)
        say(c, fmi2Warning, "controller: the target reaches %g N, above f_reach = %g N: out of reach, the "
            "amplitude will sit at u_max", peak, c->pi.f_reach);
    c->state = ST_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp)
{
    ENTER("fmi2Terminate", ST_STEP);
    c->state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp)
{
    ENTER("fmi2Reset", ST_INSTANTIATED | ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR);
    pi_defaults(&c->pi);
    c->f_measured = c->amplitude = c->target = 0.0;
    c->table[0] = '\0';
    c->state = ST_INSTANTIATED;
    return fmi2OK;
}

#define ANY (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR)

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    ENTER("fmi2GetReal", ANY);
    for (size_t k = 0; k < n; k++) {
        double *slot = real_slot(c, vr[k]);
        if (!slot)
            return say(c, fmi2Error, "fmi2GetReal: value reference %u is not a Real of this FMU", vr[k]);
        v[k] = *slot;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{
    ENTER("fmi2SetReal", ST_INSTANTIATED | ST_INIT | ST_STEP);
    for (size_t k = 0; k < n; k++) {
        double *slot = real_slot(c, vr[k]);
        if (!slot || vr[k] == VR_AMPLITUDE || vr[k] == VR_TARGET)
            return say(c, fmi2Error, "fmi2SetReal: value reference %u is not a settable Real", vr[k]);
        if (c->state == ST_STEP && vr[k] != VR_F)
            return say(c, fmi2Error, "fmi2SetReal: value reference %u is a fixed parameter", vr[k]);
    }
    for (size_t k = 0; k < n; k++)
        *real_slot(c, vr[k]) = v[k];
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{
    ENTER("fmi2GetInteger", ANY);
    for (size_t k = 0; k < n; k++) {
        if (vr[k] != VR_PROFILE)
            return say(c, fmi2Error, "fmi2GetInteger: value reference %u is not an Integer", vr[k]);
        v[k] = c->pi.profile;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{
    ENTER("fmi2SetInteger", ST_INSTANTIATED | ST_INIT);
    for (size_t k = 0; k < n; k++) {
        if (vr[k] != VR_PROFILE)
            return say(c, fmi2Error, "fmi2SetInteger: value reference %u is not an Integer", vr[k]);
        c->pi.profile = v[k];
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{
    ENTER("fmi2GetString", ANY);
    for (size_t k = 0; k < n; k++) {
        if (vr[k] != VR_TABLE)
            return say(c, fmi2Error, "fmi2GetString: value reference %u is not a String", vr[k]);
        v[k] = c->table;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{
    ENTER("fmi2SetString", ST_INSTANTIATED | ST_INIT);
    for (size_t k = 0; k < n; k++) {
        if (vr[k] != VR_TABLE || !v[k] || strlen(v[k]) >= sizeof c->table)
            return say(c, fmi2Error, "fmi2SetString: value reference %u: expected the table, < %u characters",
                       vr[k], (unsigned)sizeof c->table);
        snprintf(c->table, sizeof c->table, "%s", v[k]);
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{
    ENTER("fmi2GetBoolean", ANY);
    (void)vr; (void)v;
    return n ? say(c, fmi2Error, "fmi2GetBoolean: this FMU has no Boolean variables") : fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{
    ENTER("fmi2SetBoolean", ANY);
    (void)vr; (void)v;
    return n ? say(c, fmi2Error, "fmi2SetBoolean: this FMU has no Boolean variables") : fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean no_prior)
{
    ENTER("fmi2DoStep", ST_STEP);
    (void)no_prior;
    if (!(h > 0.0) || !isfinite(t))
        return say(c, fmi2Error, "fmi2DoStep: communicationStepSize = %g; expected > 0", h);
    c->amplitude = pi_step(&c->pi, t, h, c->f_measured);
    c->target = pi_target(&c->pi, t + h);
    return fmi2OK;
}

/* Not provided (canGetAndSetFMUstate, directional derivatives, input derivatives: false). */
#define NOT_PROVIDED(call) do { Controller *c = (Controller *)comp; \
    return c ? say(c, fmi2Error, "%s: not provided by this FMU", call) : fmi2Error; } while (0)

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *s) { (void)s; NOT_PROVIDED("fmi2GetFMUstate"); }
fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate s) { (void)s; NOT_PROVIDED("fmi2SetFMUstate"); }
fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *s) { (void)s; NOT_PROVIDED("fmi2FreeFMUstate"); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate s, size_t *n)
{ (void)s; (void)n; NOT_PROVIDED("fmi2SerializedFMUstateSize"); }
fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate s, fmi2Byte b[], size_t n)
{ (void)s; (void)b; (void)n; NOT_PROVIDED("fmi2SerializeFMUstate"); }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{ (void)b; (void)n; (void)s; NOT_PROVIDED("fmi2DeSerializeFMUstate"); }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[])
{ (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz; NOT_PROVIDED("fmi2GetDirectionalDerivative"); }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer o[], const fmi2Real v[])
{ (void)vr; (void)n; (void)o; (void)v; NOT_PROVIDED("fmi2SetRealInputDerivatives"); }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer o[], fmi2Real v[])
{ (void)vr; (void)n; (void)o; (void)v; NOT_PROVIDED("fmi2GetRealOutputDerivatives"); }
fmi2Status fmi2CancelStep(fmi2Component comp) { NOT_PROVIDED("fmi2CancelStep"); }
fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind k, fmi2Status *v)
{ (void)k; (void)v; NOT_PROVIDED("fmi2GetStatus"); }
fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind k, fmi2Real *v)
{ (void)k; (void)v; NOT_PROVIDED("fmi2GetRealStatus"); }
fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind k, fmi2Integer *v)
{ (void)k; (void)v; NOT_PROVIDED("fmi2GetIntegerStatus"); }
fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind k, fmi2Boolean *v)
{ (void)k; (void)v; NOT_PROVIDED("fmi2GetBooleanStatus"); }
fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind k, fmi2String *v)
{ (void)k; (void)v; NOT_PROVIDED("fmi2GetStringStatus"); }
