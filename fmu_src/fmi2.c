/* FMI 2.0 glue: each fmi2 function checks its call state and maps onto the instance layer
 * (instance.h), which holds everything the FMI 2.0 and 3.0 FMUs share. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2Functions.h"

#include "instance.h"

typedef struct {
    Instance core;            /* first: an fmi2Component is an Instance */
    fmi2CallbackFunctions cb;
} Fmi2Instance;

static void host_log(const Instance *inst, int status, const char *category, const char *message)
{
    const Fmi2Instance *g = (const Fmi2Instance *)inst;
    if (g->cb.logger)
        g->cb.logger(g->cb.componentEnvironment, inst->name, (fmi2Status)status, category, "%s", message);
}

static void *host_alloc(const Instance *inst, size_t size)
{
    return ((const Fmi2Instance *)inst)->cb.allocateMemory(1, size);
}

static void host_release(const Instance *inst, void *p)
{
    ((const Fmi2Instance *)inst)->cb.freeMemory(p);
}

static const HostHooks HOOKS = {host_log, host_alloc, host_release, "Step Complete", "fmi2ExitInitializationMode"};

#define ENTER(fn, allowed) INST_ENTER(c, fn, allowed, fmi2Error)
#define RETURN(call) return (fmi2Status)(call)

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
    const char *problem = inst_instantiation_problem(name, guid);
    if (!problem && type != fmi2ModelExchange && type != fmi2CoSimulation)
        problem = "fmuType must be fmi2ModelExchange or fmi2CoSimulation";
    if (problem) {
        if (cb->logger)
            cb->logger(cb->componentEnvironment, who, fmi2Error, "logStatusError", "fmi2Instantiate: %s", problem);
        return NULL;
    }
    Fmi2Instance *g = cb->allocateMemory(1, sizeof *g);
    if (!g)
        return NULL;
    g->cb = *cb;
    inst_init(&g->core, &HOOKS, name, type == fmi2ModelExchange ? KIND_ME : KIND_CS, logging_on);
    return g;
}

void fmi2FreeInstance(fmi2Component c)
{
    Fmi2Instance *g = (Fmi2Instance *)c;
    if (g)
        g->cb.freeMemory(g);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    ENTER("fmi2SetDebugLogging", S_ANY);
    RETURN(inst_set_logging(inst, "fmi2SetDebugLogging", on, n, cats));
}

/* ---- initialisation, termination, reset */

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop)
{
    ENTER("fmi2SetupExperiment", S_INSTANTIATED);
    RETURN(inst_setup(inst, "fmi2SetupExperiment", tol_defined, tol, start, stop_defined, stop));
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
    RETURN(inst_exit_init(inst, "fmi2ExitInitializationMode"));
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    ENTER("fmi2Terminate", S_EVENT | S_CONTINUOUS | S_STEP | S_STEP_FAILED);
    inst->state = S_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    ENTER("fmi2Reset", S_ANY);
    inst_reset(inst);
    return fmi2OK;
}

/* ---- getting and setting values */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[])
{
    ENTER("fmi2GetReal", S_RUNNING);
    RETURN(inst_get_real(inst, "fmi2GetReal", vr, n, value));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[])
{
    ENTER("fmi2SetReal", S_SETTABLE);
    RETURN(inst_set_real(inst, "fmi2SetReal", vr, n, value));
}

#define NO_SUCH_TYPE(fn, allowed, type)     \
    ENTER(fn, allowed);                     \
    (void)v;                                \
    RETURN(inst_no_such_type(inst, fn, type, n, vr))

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{
    NO_SUCH_TYPE("fmi2GetInteger", S_RUNNING, "Integer");
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{
    NO_SUCH_TYPE("fmi2GetBoolean", S_RUNNING, "Boolean");
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{
    NO_SUCH_TYPE("fmi2GetString", S_RUNNING, "String");
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{
    NO_SUCH_TYPE("fmi2SetInteger", S_SETTABLE, "Integer");
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{
    NO_SUCH_TYPE("fmi2SetBoolean", S_SETTABLE, "Boolean");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{
    NO_SUCH_TYPE("fmi2SetString", S_SETTABLE, "String");
}

/* ---- FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    ENTER("fmi2GetFMUstate", S_ANY);
    RETURN(inst_get_state(inst, "fmi2GetFMUstate", state));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    ENTER("fmi2SetFMUstate", S_ANY);
    RETURN(inst_set_state(inst, "fmi2SetFMUstate", state));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    ENTER("fmi2FreeFMUstate", S_ANY);
    RETURN(inst_free_state(inst, state));
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    ENTER("fmi2SerializedFMUstateSize", S_ANY);
    RETURN(inst_state_size(inst, "fmi2SerializedFMUstateSize", state, size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte out[], size_t size)
{
    ENTER("fmi2SerializeFMUstate", S_ANY);
    RETURN(inst_serialize(inst, "fmi2SerializeFMUstate", state, (unsigned char *)out, size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte in[], size_t size, fmi2FMUstate *state)
{
    ENTER("fmi2DeSerializeFMUstate", S_ANY);
    RETURN(inst_deserialize(inst, "fmi2DeSerializeFMUstate", (const unsigned char *)in, size, state));
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference z[], size_t nz,
                                        const fmi2ValueReference u[], size_t nu, const fmi2Real du[], fmi2Real dz[])
{
    ENTER("fmi2GetDirectionalDerivative", S_RUNNING);
    RETURN(inst_directional(inst, "fmi2GetDirectionalDerivative", z, nz, u, nu, du, dz));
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
    if (!info)
        RETURN(inst_refuse(inst, "fmi2NewDiscreteStates: eventInfo must not be NULL"));
    EventUpdate ev;
    int status = inst_update_discrete(inst, "fmi2NewDiscreteStates", &ev);
    if (status != ST_OK)
        RETURN(status);
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = ev.nominals_changed ? fmi2True : fmi2False;
    info->valuesOfContinuousStatesChanged = ev.values_changed ? fmi2True : fmi2False;
    info->nextEventTimeDefined = ev.next_defined ? fmi2True : fmi2False;
    info->nextEventTime = ev.next;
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
        RETURN(inst_refuse(inst, "fmi2CompletedIntegratorStep: output pointers must not be NULL"));
    int enter = 0;
    inst_completed_step(inst, "fmi2CompletedIntegratorStep", &enter);
    *enter_event = enter ? fmi2True : fmi2False;
    *terminate = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    ENTER("fmi2SetTime", S_EVENT | S_CONTINUOUS);
    RETURN(inst_set_time(inst, "fmi2SetTime", time));
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    ENTER("fmi2SetContinuousStates", S_CONTINUOUS);
    RETURN(inst_set_states(inst, "fmi2SetContinuousStates", x, nx));
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    ENTER("fmi2GetContinuousStates", S_RUNNING);
    RETURN(inst_get_states(inst, "fmi2GetContinuousStates", x, nx));
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    ENTER("fmi2GetNominalsOfContinuousStates", S_ANY);
    RETURN(inst_get_nominals(inst, "fmi2GetNominalsOfContinuousStates", x, nx));
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx)
{
    ENTER("fmi2GetDerivatives", S_RUNNING);
    RETURN(inst_get_derivatives(inst, "fmi2GetDerivatives", dx, nx));
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t ni)
{
    ENTER("fmi2GetEventIndicators", S_RUNNING);
    RETURN(inst_get_indicators(inst, "fmi2GetEventIndicators", z, ni));
}

/* ---- Co-Simulation */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior)
{
    ENTER("fmi2DoStep", S_STEP);
    (void)no_set_prior;
    StepResult res;
    RETURN(inst_do_step(inst, "fmi2DoStep", t, h, &res));
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    ENTER("fmi2CancelStep", S_RUNNING);
    RETURN(inst_refuse(inst, "fmi2CancelStep: fmi2DoStep is synchronous; there is no step to cancel"));
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    ENTER("fmi2SetRealInputDerivatives", S_ANY);
    (void)vr; (void)n; (void)order; (void)value;
    RETURN(inst_refuse(inst, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs=false)"));
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[])
{
    ENTER("fmi2GetRealOutputDerivatives", S_ANY);
    (void)vr; (void)n; (void)order; (void)value;
    RETURN(inst_refuse(inst, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder=0)"));
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    ENTER("fmi2GetStatus", S_ANY);
    (void)s; (void)value;
    RETURN(inst_refuse(inst, "fmi2GetStatus: no asynchronous step; status kinds are not provided"));
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    ENTER("fmi2GetRealStatus", S_ANY);
    if (s != fmi2LastSuccessfulTime || !value)
        RETURN(inst_refuse(inst, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is provided"));
    *value = inst->m.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    ENTER("fmi2GetIntegerStatus", S_ANY);
    (void)s; (void)value;
    RETURN(inst_refuse(inst, "fmi2GetIntegerStatus: no integer status is provided"));
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    ENTER("fmi2GetBooleanStatus", S_ANY);
    if (s != fmi2Terminated || !value)
        RETURN(inst_refuse(inst, "fmi2GetBooleanStatus: only fmi2Terminated is provided"));
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    ENTER("fmi2GetStringStatus", S_ANY);
    (void)s; (void)value;
    RETURN(inst_refuse(inst, "fmi2GetStringStatus: no string status is provided"));
}
