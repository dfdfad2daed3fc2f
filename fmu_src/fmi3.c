/* FMI 3.0 glue: each fmi3 function checks its call state and maps onto the instance layer
 * (instance.h), which holds everything the FMI 2.0 and 3.0 FMUs share. Model Exchange and
 * Co-Simulation; CS with or without Event Mode (hasEventMode), returning early at an event
 * when the host allows it. No clocks, no structural parameters, no intermediate update. */
#include <stdio.h>
#include <stdlib.h>

#include "fmi3Functions.h"

#include "instance.h"

typedef struct {
    Instance core;            /* first: an fmi3Instance is an Instance */
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logger;
} Fmi3Instance;

static void host_log(const Instance *inst, int status, const char *category, const char *message)
{
    const Fmi3Instance *g = (const Fmi3Instance *)inst;
    if (g->logger)
        g->logger(g->env, (fmi3Status)status, category, message);
}

static void *host_alloc(const Instance *inst, size_t size)
{
    (void)inst;
    return calloc(1, size);
}

static void host_release(const Instance *inst, void *p)
{
    (void)inst;
    free(p);
}

static const HostHooks HOOKS = {host_log, host_alloc, host_release, "Step Mode", "fmi3ExitInitializationMode"};

#define ENTER(fn, allowed) INST_ENTER(instance, fn, allowed, fmi3Error)
#define RETURN(call) return (fmi3Status)(call)
/* The functions of one interface type only. */
#define ENTER_KIND(fn, allowed, want)                                                              \
    Instance *inst = (Instance *)instance;                                                         \
    if (!inst) return fmi3Error;                                                                   \
    if (inst->kind != (want))                                                                      \
        RETURN(inst_refuse(inst, "%s: only for %s; this instance is %s", fn, KIND_NAME(want),     \
                           KIND_NAME(inst->kind)));                                                \
    if (inst_bad_call(inst, fn, allowed)) return fmi3Error
#define KIND_NAME(k) ((k) == KIND_ME ? "Model Exchange" : "Co-Simulation")

static fmi3Status bad_count(Instance *inst, const char *fn, const char *what, size_t n, size_t expected)
{
    if (n == expected)
        return fmi3OK;
    RETURN(inst_refuse(inst, "%s: %s = %u; expected %u (one per scalar variable)", fn, what, (unsigned)n,
                       (unsigned)expected));
}

/* ---- version, instantiation */

const char *fmi3GetVersion(void) { return fmi3Version; }

static Fmi3Instance *instantiate(const char *fn, fmi3String name, fmi3String token, int kind, fmi3Boolean logging_on,
                                 fmi3InstanceEnvironment env, fmi3LogMessageCallback logger, const char *problem)
{
    if (!problem)
        problem = inst_instantiation_problem(name, token);
    if (problem) {
        char msg[256];
        snprintf(msg, sizeof msg, "%s: %s", fn, problem);
        if (logger)
            logger(env, fmi3Error, "logStatusError", msg);
        return NULL;
    }
    Fmi3Instance *g = calloc(1, sizeof *g);
    if (!g) {
        if (logger)
            logger(env, fmi3Error, "logStatusError", "out of memory");
        return NULL;
    }
    g->env = env;
    g->logger = logger;
    inst_init(&g->core, &HOOKS, name, kind, logging_on);
    return g;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String resources,
                                          fmi3Boolean visible, fmi3Boolean logging_on, fmi3InstanceEnvironment env,
                                          fmi3LogMessageCallback logger)
{
    (void)resources;
    (void)visible;
    return instantiate("fmi3InstantiateModelExchange", name, token, KIND_ME, logging_on, env, logger, NULL);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources,
                                         fmi3Boolean visible, fmi3Boolean logging_on, fmi3Boolean event_mode_used,
                                         fmi3Boolean early_return_allowed, const fmi3ValueReference required[],
                                         size_t n_required, fmi3InstanceEnvironment env,
                                         fmi3LogMessageCallback logger, fmi3IntermediateUpdateCallback update)
{
    (void)resources;
    (void)visible;
    (void)required;
    (void)update;      /* providesIntermediateUpdate = false: it is never called */
    const char *problem = n_required > 0 ? "requiredIntermediateVariables: this FMU has no intermediate-update "
                                           "variables; expected none" : NULL;
    Fmi3Instance *g = instantiate("fmi3InstantiateCoSimulation", name, token, KIND_CS, logging_on, env, logger,
                                  problem);
    if (g) {
        g->core.event_mode = event_mode_used;
        g->core.early_return = early_return_allowed;
    }
    return g;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String resources,
                                               fmi3Boolean visible, fmi3Boolean logging_on,
                                               fmi3InstanceEnvironment env, fmi3LogMessageCallback logger,
                                               fmi3ClockUpdateCallback clock_update,
                                               fmi3LockPreemptionCallback lock, fmi3UnlockPreemptionCallback unlock)
{
    (void)name; (void)token; (void)resources; (void)visible; (void)logging_on;
    (void)clock_update; (void)lock; (void)unlock;
    if (logger)
        logger(env, fmi3Error, "logStatusError", "fmi3InstantiateScheduledExecution: this FMU provides Model "
               "Exchange and Co-Simulation only (no <ScheduledExecution> in modelDescription.xml)");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    free(instance);
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean on, size_t n, const fmi3String cats[])
{
    ENTER("fmi3SetDebugLogging", S_ANY);
    RETURN(inst_set_logging(inst, "fmi3SetDebugLogging", on, n, cats));
}

/* ---- initialisation, termination, reset, configuration */

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean tol_defined, fmi3Float64 tol,
                                       fmi3Float64 start, fmi3Boolean stop_defined, fmi3Float64 stop)
{
    ENTER("fmi3EnterInitializationMode", S_INSTANTIATED);
    int status = inst_setup(inst, "fmi3EnterInitializationMode", tol_defined, tol, start, stop_defined, stop);
    if (status == ST_OK)
        inst->state = S_INIT;
    RETURN(status);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    ENTER("fmi3ExitInitializationMode", S_INIT);
    RETURN(inst_exit_init(inst, "fmi3ExitInitializationMode"));
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    ENTER("fmi3EnterEventMode", S_CONTINUOUS | S_STEP);
    if (inst->kind == KIND_CS && !inst->event_mode)
        RETURN(inst_refuse(inst, "fmi3EnterEventMode: this instance was made with eventModeUsed = false; "
                           "expected fmi3DoStep"));
    inst->state = S_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    ENTER("fmi3Terminate", S_EVENT | S_CONTINUOUS | S_STEP | S_STEP_FAILED);
    inst->state = S_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    ENTER("fmi3Reset", S_ANY);
    inst_reset(inst);
    return fmi3OK;
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    ENTER("fmi3EnterConfigurationMode", S_ANY);
    RETURN(inst_refuse(inst, "fmi3EnterConfigurationMode: this FMU has no structural parameters; "
                       "there is nothing to configure"));
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    ENTER("fmi3ExitConfigurationMode", S_ANY);
    RETURN(inst_refuse(inst, "fmi3ExitConfigurationMode: not in Configuration Mode (this FMU has no "
                       "structural parameters)"));
}

/* ---- getting and setting values */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Float64 values[],
                          size_t n_values)
{
    ENTER("fmi3GetFloat64", S_RUNNING);
    if (bad_count(inst, "fmi3GetFloat64", "nValues", n_values, n))
        return fmi3Error;
    RETURN(inst_get_real(inst, "fmi3GetFloat64", vr, n, values));
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                          const fmi3Float64 values[], size_t n_values)
{
    ENTER("fmi3SetFloat64", S_SETTABLE);
    if (bad_count(inst, "fmi3SetFloat64", "nValues", n_values, n))
        return fmi3Error;
    RETURN(inst_set_real(inst, "fmi3SetFloat64", vr, n, values));
}

/* The types this FMU has no variables of. */
#define NO_SUCH_TYPE(fn, allowed, type, ...)   \
    ENTER(fn, allowed);                        \
    (void)values;                              \
    __VA_ARGS__;                               \
    RETURN(inst_no_such_type(inst, fn, type, n, vr))

#define GETTER(T, ctype)                                                                                     \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, ctype values[],      \
                          size_t n_values)                                                                   \
    {                                                                                                        \
        NO_SUCH_TYPE("fmi3Get" #T, S_RUNNING, #T, (void)n_values);                                           \
    }
#define SETTER(T, ctype)                                                                                     \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const ctype values[], \
                          size_t n_values)                                                                   \
    {                                                                                                        \
        NO_SUCH_TYPE("fmi3Set" #T, S_SETTABLE, #T, (void)n_values);                                          \
    }
#define GETTER_SETTER(T, ctype) GETTER(T, ctype) SETTER(T, ctype)

GETTER_SETTER(Float32, fmi3Float32)
GETTER_SETTER(Int8, fmi3Int8)
GETTER_SETTER(UInt8, fmi3UInt8)
GETTER_SETTER(Int16, fmi3Int16)
GETTER_SETTER(UInt16, fmi3UInt16)
GETTER_SETTER(Int32, fmi3Int32)
GETTER_SETTER(UInt32, fmi3UInt32)
GETTER_SETTER(Int64, fmi3Int64)
GETTER_SETTER(UInt64, fmi3UInt64)
GETTER_SETTER(Boolean, fmi3Boolean)
GETTER_SETTER(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, size_t sizes[],
                         fmi3Binary values[], size_t n_values)
{
    NO_SUCH_TYPE("fmi3GetBinary", S_RUNNING, "Binary", (void)sizes, (void)n_values);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const size_t sizes[],
                         const fmi3Binary values[], size_t n_values)
{
    NO_SUCH_TYPE("fmi3SetBinary", S_SETTABLE, "Binary", (void)sizes, (void)n_values);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Clock values[])
{
    NO_SUCH_TYPE("fmi3GetClock", S_RUNNING, "Clock", (void)0);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3Clock values[])
{
    NO_SUCH_TYPE("fmi3SetClock", S_SETTABLE, "Clock", (void)0);
}

/* ---- variable dependencies: in modelDescription.xml */

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference vr, size_t *n)
{
    ENTER("fmi3GetNumberOfVariableDependencies", S_ANY);
    (void)n;
    RETURN(inst_refuse(inst, "fmi3GetNumberOfVariableDependencies(%u): not provided at run time; the "
                       "dependencies are in modelDescription.xml <ModelStructure>", vr));
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent, size_t element[],
                                       fmi3ValueReference independents[], size_t independent_elements[],
                                       fmi3DependencyKind kinds[], size_t n)
{
    ENTER("fmi3GetVariableDependencies", S_ANY);
    (void)element; (void)independents; (void)independent_elements; (void)kinds; (void)n;
    RETURN(inst_refuse(inst, "fmi3GetVariableDependencies(%u): not provided at run time; the "
                       "dependencies are in modelDescription.xml <ModelStructure>", dependent));
}

/* ---- FMU state */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    ENTER("fmi3GetFMUState", S_ANY);
    RETURN(inst_get_state(inst, "fmi3GetFMUState", state));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state)
{
    ENTER("fmi3SetFMUState", S_ANY);
    RETURN(inst_set_state(inst, "fmi3SetFMUState", state));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    ENTER("fmi3FreeFMUState", S_ANY);
    RETURN(inst_free_state(inst, state));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState state, size_t *size)
{
    ENTER("fmi3SerializedFMUStateSize", S_ANY);
    RETURN(inst_state_size(inst, "fmi3SerializedFMUStateSize", state, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState state, fmi3Byte out[], size_t size)
{
    ENTER("fmi3SerializeFMUState", S_ANY);
    RETURN(inst_serialize(inst, "fmi3SerializeFMUState", state, out, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte in[], size_t size, fmi3FMUState *state)
{
    ENTER("fmi3DeserializeFMUState", S_ANY);
    RETURN(inst_deserialize(inst, "fmi3DeserializeFMUState", in, size, state));
}

/* ---- partial derivatives */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nu,
                                        const fmi3ValueReference knowns[], size_t nk, const fmi3Float64 seed[],
                                        size_t n_seed, fmi3Float64 sensitivity[], size_t n_sensitivity)
{
    const char *fn = "fmi3GetDirectionalDerivative";
    ENTER(fn, S_RUNNING);
    if (bad_count(inst, fn, "nSeed", n_seed, nk) || bad_count(inst, fn, "nSensitivity", n_sensitivity, nu))
        return fmi3Error;
    RETURN(inst_directional(inst, fn, unknowns, nu, knowns, nk, seed, sensitivity));
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nu,
                                    const fmi3ValueReference knowns[], size_t nk, const fmi3Float64 seed[],
                                    size_t n_seed, fmi3Float64 sensitivity[], size_t n_sensitivity)
{
    ENTER("fmi3GetAdjointDerivative", S_RUNNING);
    (void)unknowns; (void)nu; (void)knowns; (void)nk; (void)seed; (void)n_seed; (void)sensitivity;
    (void)n_sensitivity;
    RETURN(inst_refuse(inst, "fmi3GetAdjointDerivative: not provided (providesAdjointDerivatives = false); "
                       "fmi3GetDirectionalDerivative gives the same Jacobian"));
}

/* ---- clocks: none */

#define NO_CLOCKS(fn, ...)                                                                    \
    ENTER(fn, S_ANY);                                                                         \
    (void)vr; (void)n; __VA_ARGS__;                                                           \
    RETURN(inst_refuse(inst, "%s: this FMU has no clocks", fn))

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
{
    NO_CLOCKS("fmi3GetIntervalDecimal", (void)intervals, (void)qualifiers);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
{
    NO_CLOCKS("fmi3GetIntervalFraction", (void)counters, (void)resolutions, (void)qualifiers);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Float64 shifts[])
{
    NO_CLOCKS("fmi3GetShiftDecimal", (void)shifts);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    NO_CLOCKS("fmi3GetShiftFraction", (void)counters, (void)resolutions);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                  const fmi3Float64 intervals[])
{
    NO_CLOCKS("fmi3SetIntervalDecimal", (void)intervals);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    NO_CLOCKS("fmi3SetIntervalFraction", (void)counters, (void)resolutions);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                               const fmi3Float64 shifts[])
{
    NO_CLOCKS("fmi3SetShiftDecimal", (void)shifts);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    NO_CLOCKS("fmi3SetShiftFraction", (void)counters, (void)resolutions);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clock, fmi3Float64 time)
{
    ENTER("fmi3ActivateModelPartition", S_ANY);
    (void)time;
    RETURN(inst_refuse(inst, "fmi3ActivateModelPartition(%u): this FMU has no clocks and no Scheduled "
                       "Execution", clock));
}

/* ---- events: Model Exchange, and Co-Simulation with eventModeUsed */

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    ENTER("fmi3EvaluateDiscreteStates", S_EVENT | S_CONTINUOUS);
    return fmi3OK;    /* no clocked partitions: nothing is evaluated outside Event Mode */
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *need_update, fmi3Boolean *terminate,
                                    fmi3Boolean *nominals_changed, fmi3Boolean *values_changed,
                                    fmi3Boolean *next_defined, fmi3Float64 *next)
{
    ENTER("fmi3UpdateDiscreteStates", S_EVENT);
    if (!need_update || !terminate || !nominals_changed || !values_changed || !next_defined || !next)
        RETURN(inst_refuse(inst, "fmi3UpdateDiscreteStates: the output pointers must not be NULL"));
    EventUpdate ev;
    int status = inst_update_discrete(inst, "fmi3UpdateDiscreteStates", &ev);
    if (status != ST_OK)
        RETURN(status);
    *need_update = fmi3False;
    *terminate = fmi3False;
    *nominals_changed = ev.nominals_changed;
    *values_changed = ev.values_changed;
    *next_defined = ev.next_defined;
    *next = ev.next;
    return fmi3OK;
}

/* ---- Model Exchange */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    ENTER_KIND("fmi3EnterContinuousTimeMode", S_EVENT, KIND_ME);
    inst->state = S_CONTINUOUS;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean no_set_prior, fmi3Boolean *enter_event,
                                       fmi3Boolean *terminate)
{
    ENTER("fmi3CompletedIntegratorStep", S_CONTINUOUS);
    (void)no_set_prior;
    if (!enter_event || !terminate)
        RETURN(inst_refuse(inst, "fmi3CompletedIntegratorStep: the output pointers must not be NULL"));
    int enter = 0;
    inst_completed_step(inst, "fmi3CompletedIntegratorStep", &enter);
    *enter_event = enter;
    *terminate = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    ENTER_KIND("fmi3SetTime", S_EVENT | S_CONTINUOUS, KIND_ME);
    RETURN(inst_set_time(inst, "fmi3SetTime", time));
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx)
{
    ENTER_KIND("fmi3SetContinuousStates", S_CONTINUOUS, KIND_ME);
    RETURN(inst_set_states(inst, "fmi3SetContinuousStates", x, nx));
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[], size_t nx)
{
    ENTER_KIND("fmi3GetContinuousStateDerivatives", S_RUNNING, KIND_ME);
    RETURN(inst_get_derivatives(inst, "fmi3GetContinuousStateDerivatives", dx, nx));
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 z[], size_t nz)
{
    ENTER_KIND("fmi3GetEventIndicators", S_RUNNING, KIND_ME);
    RETURN(inst_get_indicators(inst, "fmi3GetEventIndicators", z, nz));
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx)
{
    ENTER_KIND("fmi3GetContinuousStates", S_RUNNING, KIND_ME);
    RETURN(inst_get_states(inst, "fmi3GetContinuousStates", x, nx));
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx)
{
    ENTER_KIND("fmi3GetNominalsOfContinuousStates", S_ANY, KIND_ME);
    RETURN(inst_get_nominals(inst, "fmi3GetNominalsOfContinuousStates", x, nx));
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n)
{
    ENTER("fmi3GetNumberOfEventIndicators", S_ANY);
    if (!n)
        RETURN(inst_refuse(inst, "fmi3GetNumberOfEventIndicators: nEventIndicators must not be NULL"));
    *n = NUM_EVENT_INDICATORS;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n)
{
    ENTER("fmi3GetNumberOfContinuousStates", S_ANY);
    if (!n)
        RETURN(inst_refuse(inst, "fmi3GetNumberOfContinuousStates: nContinuousStates must not be NULL"));
    *n = NUM_STATES;
    return fmi3OK;
}

/* ---- Co-Simulation */

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    ENTER_KIND("fmi3EnterStepMode", S_EVENT, KIND_CS);
    inst->state = S_STEP;
    return fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t n_values)
{
    ENTER("fmi3GetOutputDerivatives", S_ANY);
    (void)vr; (void)n; (void)orders; (void)values; (void)n_values;
    RETURN(inst_refuse(inst, "fmi3GetOutputDerivatives: not provided (maxOutputDerivativeOrder = 0)"));
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean no_set_prior,
                      fmi3Boolean *event_needed, fmi3Boolean *terminate, fmi3Boolean *early,
                      fmi3Float64 *last_time)
{
    ENTER("fmi3DoStep", S_STEP);
    (void)no_set_prior;
    if (!event_needed || !terminate || !early || !last_time)
        RETURN(inst_refuse(inst, "fmi3DoStep: the output pointers must not be NULL"));
    StepResult res;
    int status = inst_do_step(inst, "fmi3DoStep", t, h, &res);
    *event_needed = res.event_needed;
    *terminate = fmi3False;
    *early = res.early;
    *last_time = res.reached;
    RETURN(status);
}
