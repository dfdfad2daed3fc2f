/* FMI 2.0 Co-Simulation glue of the small native FMUs (see small_cs.h): call-state checks,
 * errors that name the call and the variable; the model is in the sc_* hooks. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "small_cs.h"

fmi2Status sc_say(SmallCS *s, fmi2Status status, const char *fmt, ...)
{
    char msg[768];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    if (s->cb.logger)
        s->cb.logger(s->cb.componentEnvironment, s->name, status, status == fmi2Warning ? "logStatusWarning"
                     : "logStatusError", "%s", msg);
    return status;
}

static int bad_state(SmallCS *s, const char *fn, int allowed)
{
    if (s->state & allowed)
        return 0;
    sc_say(s, fmi2Error, "%s: not allowed in this state", fn);
    return 1;
}

#define ENTER(fn, allowed) \
    SmallCS *s = (SmallCS *)comp; \
    if (!s) return fmi2Error; \
    if (bad_state(s, fn, allowed)) return fmi2Error

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging)
{
    (void)visible; (void)logging;
    if (!cb || !cb->allocateMemory || !cb->freeMemory || type != fmi2CoSimulation || !guid
        || strcmp(guid, sc_guid()) != 0)
        return NULL;
    SmallCS *s = cb->allocateMemory(1, sc_size());
    if (!s)
        return NULL;
    s->cb = *cb;
    snprintf(s->name, sizeof s->name, "%s", name ? name : "fmu");
    if (resources && strlen(resources) < sizeof s->resources)
        snprintf(s->resources, sizeof s->resources, "%s", resources);
    sc_defaults(s);
    s->state = SC_INSTANTIATED;
    return s;
}

void fmi2FreeInstance(fmi2Component comp)
{
    SmallCS *s = (SmallCS *)comp;
    if (s) {
        sc_release(s);
        s->cb.freeMemory(s);
    }
}

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    (void)on; (void)n; (void)cats;
    return comp ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean tol_defined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stop_defined, fmi2Real stop)
{
    ENTER("fmi2SetupExperiment", SC_INSTANTIATED);
    (void)tol_defined; (void)tol; (void)start; (void)stop_defined; (void)stop;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp)
{
    ENTER("fmi2EnterInitializationMode", SC_INSTANTIATED);
    s->state = SC_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp)
{
    ENTER("fmi2ExitInitializationMode", SC_INIT);
    if (sc_initialize(s) != fmi2OK) {
        s->state = SC_ERROR;
        return fmi2Error;
    }
    s->state = SC_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp)
{
    ENTER("fmi2Terminate", SC_STEP);
    s->state = SC_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp)
{
    ENTER("fmi2Reset", SC_ANY);
    sc_release(s);
    sc_defaults(s);
    s->state = SC_INSTANTIATED;
    return fmi2OK;
}

/* Getters in any state; setters where `allowed`, after checking the whole array. */
#define GETTER(fn, type, hook) \
    fmi2Status fn(fmi2Component comp, const fmi2ValueReference vr[], size_t n, type v[]) \
    { \
        ENTER(#fn, SC_ANY); \
        for (size_t k = 0; k < n; k++) \
            if (hook(s, vr[k], &v[k]) != fmi2OK) \
                return fmi2Error; \
        return fmi2OK; \
    }
#define SETTER(fn, type, hook, allowed) \
    fmi2Status fn(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const type v[]) \
    { \
        ENTER(#fn, allowed); \
        for (int write = 0; write < 2; write++) \
            for (size_t k = 0; k < n; k++) \
                if (hook(s, vr[k], v[k], write) != fmi2OK) \
                    return fmi2Error; \
        return fmi2OK; \
    }

GETTER(fmi2GetReal, fmi2Real, sc_get_real)
GETTER(fmi2GetInteger, fmi2Integer, sc_get_integer)
GETTER(fmi2GetString, fmi2String, sc_get_string)
SETTER(fmi2SetReal, fmi2Real, sc_set_real, SC_INSTANTIATED | SC_INIT | SC_STEP)
SETTER(fmi2SetInteger, fmi2Integer, sc_set_integer, SC_INSTANTIATED | SC_INIT)
SETTER(fmi2SetString, fmi2String, sc_set_string, SC_INSTANTIATED | SC_INIT)

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{
    ENTER("fmi2GetBoolean", SC_ANY);
    (void)vr; (void)v;
    return n ? sc_say(s, fmi2Error, "fmi2GetBoolean: this FMU has no Boolean variables") : fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{
    ENTER("fmi2SetBoolean", SC_ANY);
    (void)vr; (void)v;
    return n ? sc_say(s, fmi2Error, "fmi2SetBoolean: this FMU has no Boolean variables") : fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean no_prior)
{
    ENTER("fmi2DoStep", SC_STEP);
    (void)no_prior;
    if (!(h > 0.0) || !isfinite(t) || !isfinite(h))
        return sc_say(s, fmi2Error, "fmi2DoStep: communicationStepSize = %g; expected > 0", h);
    return sc_step(s, t, h);
}

/* Not provided (canGetAndSetFMUstate, directional derivatives, input derivatives: false). */
#define NOT_PROVIDED(call) do { SmallCS *s = (SmallCS *)comp; \
    return s ? sc_say(s, fmi2Error, "%s: not provided by this FMU", call) : fmi2Error; } while (0)

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *st) { (void)st; NOT_PROVIDED("fmi2GetFMUstate"); }
fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate st) { (void)st; NOT_PROVIDED("fmi2SetFMUstate"); }
fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *st) { (void)st; NOT_PROVIDED("fmi2FreeFMUstate"); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate st, size_t *n)
{ (void)st; (void)n; NOT_PROVIDED("fmi2SerializedFMUstateSize"); }
fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate st, fmi2Byte b[], size_t n)
{ (void)st; (void)b; (void)n; NOT_PROVIDED("fmi2SerializeFMUstate"); }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte b[], size_t n, fmi2FMUstate *st)
{ (void)b; (void)n; (void)st; NOT_PROVIDED("fmi2DeSerializeFMUstate"); }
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
