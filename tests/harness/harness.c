/* Drives muscle.so through its whole FMI 2.0 life cycle, error paths included,
 * for memory checkers (valgrind, ASan/UBSan). Exit status 0: every call gave
 * the expected status and every allocation was freed.
 * Build: see tests/test_memory.py. Usage: harness [cycles] */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "guid.h"
#include "variables.h"

#include "expect.h"

static long live_blocks;   /* allocations not yet freed, through the callbacks */

static void *alloc(size_t n, size_t size)
{
    void *p = calloc(n, size);
    if (p)
        live_blocks++;
    return p;
}

static void release(void *p)
{
    if (p) {
        live_blocks--;
        free(p);
    }
}

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    char buf[1024];
    va_list ap;
    (void)env; (void)name; (void)status; (void)category;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message, ap);   /* format it, as a host would */
    va_end(ap);
}

static const fmi2CallbackFunctions CALLBACKS = {logger, alloc, release, NULL, NULL};

static fmi2Component make(const char *name, fmi2Type type)
{
    fmi2Component c = fmi2Instantiate(name, type, MODEL_GUID, "file:///tmp", &CALLBACKS, fmi2False, fmi2True);
    if (!c) {
        fprintf(stderr, "fmi2Instantiate(%s) failed\n", name);
        failures++;
    }
    return c;
}

/* k_sr > 0 switches the fatigue extension on (the SR store, fmu_src/fatigue.c), k_buf > 0 the
 * calcium buffer (of capacity ca_buf, tau_buf 0.3 s) */
static void initialise(fmi2Component c, double amplitude, double k_sr, double k_buf, double ca_buf)
{
    const fmi2ValueReference vr[6] = {VR_amplitude, VR_k_l, VR_k_sr, VR_k_buf, VR_Ca_buf, VR_tau_buf};
    const fmi2Real v[6] = {amplitude, 150.0, k_sr, k_buf, ca_buf, 0.3};
    EXPECT(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, 0.6), fmi2OK);
    EXPECT(fmi2EnterInitializationMode(c), fmi2OK);
    EXPECT(fmi2SetReal(c, vr, 6, v), fmi2OK);
    fmi2Real f;
    const fmi2ValueReference vr_f = VR_f;
    EXPECT(fmi2GetReal(c, &vr_f, 1, &f), fmi2OK);
    EXPECT(fmi2ExitInitializationMode(c), fmi2OK);
}

static void every_getter_and_setter(fmi2Component c)
{
    fmi2ValueReference all[NUM_VARS];
    fmi2Real values[NUM_VARS];
    for (unsigned k = 0; k < NUM_VARS; k++)
        all[k] = k;
    EXPECT(fmi2GetReal(c, all, NUM_VARS, values), fmi2OK);
    for (unsigned k = 0; k < NUM_VARS; k++)
        if (isnan(values[k])) {
            fprintf(stderr, "variable %u is NaN\n", k);
            failures++;
        }
    const fmi2ValueReference bad = 999, fixed = VR_f_max, input = VR_v_ext, out = VR_f;
    fmi2Real x = 1.0, nan_value = NAN;
    fmi2Integer i = 0;
    fmi2Boolean b = fmi2False;
    fmi2String s = "";
    EXPECT(fmi2GetReal(c, &bad, 1, &x), fmi2Error);
    EXPECT(fmi2SetReal(c, &bad, 1, &x), fmi2Error);
    EXPECT(fmi2SetReal(c, &fixed, 1, &x), fmi2Error);
    EXPECT(fmi2SetReal(c, &out, 1, &x), fmi2Error);
    EXPECT(fmi2SetReal(c, &input, 1, &nan_value), fmi2Error);
    EXPECT(fmi2GetInteger(c, &bad, 1, &i), fmi2Error);
    EXPECT(fmi2GetBoolean(c, &bad, 1, &b), fmi2Error);
    EXPECT(fmi2GetString(c, &bad, 1, &s), fmi2Error);
    EXPECT(fmi2SetInteger(c, &bad, 1, &i), fmi2Error);
    EXPECT(fmi2SetBoolean(c, &bad, 1, &b), fmi2Error);
    EXPECT(fmi2SetString(c, &bad, 1, &s), fmi2Error);
    EXPECT(fmi2GetInteger(c, NULL, 0, NULL), fmi2OK);
    EXPECT(fmi2GetDirectionalDerivative(c, &input, 1, &out, 1, &x, &x), fmi2Error);
}

static void state_functions(fmi2Component c)
{
    fmi2FMUstate s1 = NULL, s2 = NULL, s3 = NULL;
    EXPECT(fmi2GetFMUstate(c, &s1), fmi2OK);
    EXPECT(fmi2GetFMUstate(c, &s2), fmi2OK);
    EXPECT(fmi2GetFMUstate(c, &s2), fmi2OK);      /* overwrite in place */
    EXPECT(fmi2SetFMUstate(c, s1), fmi2OK);
    size_t size = 0;
    EXPECT(fmi2SerializedFMUstateSize(c, s1, &size), fmi2OK);
    fmi2Byte *blob = malloc(size);
    EXPECT(fmi2SerializeFMUstate(c, s1, blob, size), fmi2OK);
    EXPECT(fmi2SerializeFMUstate(c, s1, blob, size - 1), fmi2Error);
    EXPECT(fmi2DeSerializeFMUstate(c, blob, size, &s3), fmi2OK);
    EXPECT(fmi2DeSerializeFMUstate(c, blob, size - 7, &s3), fmi2Error);
    blob[size / 2] ^= 0x5a;
    EXPECT(fmi2DeSerializeFMUstate(c, blob, size, &s3), fmi2Error);
    blob[size / 2] ^= 0x5a;
    fmi2Component fresh = make("fresh", fmi2CoSimulation);
    if (fresh) {
        fmi2FMUstate s4 = NULL;
        EXPECT(fmi2DeSerializeFMUstate(fresh, blob, size, &s4), fmi2OK);
        EXPECT(fmi2SetFMUstate(fresh, s4), fmi2OK);
        EXPECT(fmi2FreeFMUstate(fresh, &s4), fmi2OK);
        fmi2FreeInstance(fresh);
    }
    free(blob);
    EXPECT(fmi2FreeFMUstate(c, &s1), fmi2OK);
    EXPECT(fmi2FreeFMUstate(c, &s2), fmi2OK);
    EXPECT(fmi2FreeFMUstate(c, &s3), fmi2OK);
    EXPECT(fmi2FreeFMUstate(c, &s3), fmi2OK);      /* NULL: nothing to free */
}

/* The imposed length (mechanics = 1) with the force-length on: a ramp of x_in and v_in set
 * before every step, then an x_in outside its range refused and the instance still usable. */
static void imposed_length(fmi2Component c)
{
    const fmi2ValueReference vr[7] = {VR_mechanics, VR_k_s0, VR_fl_w, VR_a_cl, VR_f_pe, VR_frequency, VR_x_in};
    const fmi2Real v[7] = {1.0, 1e3, 3e-3, 100.0, 0.2, 100.0, 1e-3};
    EXPECT(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
    EXPECT(fmi2EnterInitializationMode(c), fmi2OK);
    EXPECT(fmi2SetReal(c, vr, 7, v), fmi2OK);
    EXPECT(fmi2ExitInitializationMode(c), fmi2OK);
    const fmi2ValueReference ends[2] = {VR_x_in, VR_v_in};
    double t = 0.0;
    for (int k = 0; k < 40; k++, t += 0.01) {
        fmi2Real e[2] = {1e-3 - 5e-5 * k, -5e-3};
        EXPECT(fmi2SetReal(c, ends, 2, e), fmi2OK);
        EXPECT(fmi2DoStep(c, t, 0.01, fmi2True), fmi2OK);
    }
    fmi2Real far = 2.0, f;
    const fmi2ValueReference out = VR_f;
    EXPECT(fmi2SetReal(c, ends, 1, &far), fmi2Error);
    EXPECT(fmi2GetReal(c, &out, 1, &f), fmi2OK);
    EXPECT(fmi2DoStep(c, t, 0.01, fmi2True), fmi2OK);
    EXPECT(fmi2Reset(c), fmi2OK);
}

static void co_simulation(void)
{
    fmi2Component c = make("cs", fmi2CoSimulation);
    if (!c)
        return;
    const char *unknown[1] = {"logNonsense"}, *events[1] = {"logEvents"};
    EXPECT(fmi2SetDebugLogging(c, fmi2True, 1, unknown), fmi2Error);
    EXPECT(fmi2SetDebugLogging(c, fmi2True, 1, events), fmi2OK);
    EXPECT(fmi2DoStep(c, 0.0, 1e-3, fmi2True), fmi2Error);          /* before initialisation */
    initialise(c, 6.6, 0.0, 0.0, 2.5);
    EXPECT(fmi2ExitInitializationMode(c), fmi2Error);              /* twice */
    const fmi2ValueReference v_ext = VR_v_ext, k_l = VR_k_l;
    double t = 0.0;
    for (int k = 0; k < 60; k++, t += 0.01) {
        fmi2Real v = (k % 7 == 3) ? -1.5 : 0.0, kl = 100.0 + k;
        EXPECT(fmi2SetReal(c, &v_ext, 1, &v), fmi2OK);
        EXPECT(fmi2SetReal(c, &k_l, 1, &kl), fmi2OK);
        EXPECT(fmi2DoStep(c, t, 0.01, fmi2True), fmi2OK);
    }
    EXPECT(fmi2DoStep(c, t, 0.0, fmi2True), fmi2Error);
    EXPECT(fmi2DoStep(c, t + 1.0, 0.01, fmi2True), fmi2Error);
    every_getter_and_setter(c);
    state_functions(c);
    fmi2Real last;
    fmi2Status status;
    EXPECT(fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &last), fmi2OK);
    EXPECT(fmi2GetStatus(c, fmi2DoStepStatus, &status), fmi2Error);
    EXPECT(fmi2Terminate(c), fmi2OK);
    EXPECT(fmi2Reset(c), fmi2OK);
    initialise(c, 4.2, 0.3, 0.0, 2.5);
    EXPECT(fmi2DoStep(c, 0.0, 0.6, fmi2True), fmi2OK);             /* the whole protocol in one step */
    EXPECT(fmi2Reset(c), fmi2OK);
    initialise(c, 6.6, 1000.0, 0.0, 2.5);                          /* a store too fast to resolve */
    EXPECT(fmi2DoStep(c, 0.0, 0.6, fmi2True), fmi2Error);
    EXPECT(fmi2Reset(c), fmi2OK);
    initialise(c, 6.6, 0.0, 1e5, 0.01);                            /* a buffer too fast to resolve */
    EXPECT(fmi2DoStep(c, 0.0, 0.6, fmi2True), fmi2Error);
    EXPECT(fmi2Reset(c), fmi2OK);
    imposed_length(c);
    fmi2FreeInstance(c);
}

static void model_exchange(void)
{
    fmi2Component c = make("me", fmi2ModelExchange);
    if (!c)
        return;
    initialise(c, 6.6, 0.05, 50.0, 2.5);                           /* the store and the buffer on */
    EXPECT(fmi2DoStep(c, 0.0, 1e-3, fmi2True), fmi2Error);          /* not in ME */
    fmi2EventInfo info;
    double x[NUM_STATES], dx[NUM_STATES], nominal[NUM_STATES], z[1], t = 0.0, h = 2e-6;
    EXPECT(fmi2NewDiscreteStates(c, &info), fmi2OK);
    EXPECT(fmi2EnterContinuousTimeMode(c), fmi2OK);
    EXPECT(fmi2GetNominalsOfContinuousStates(c, nominal, NUM_STATES), fmi2OK);
    EXPECT(fmi2GetContinuousStates(c, x, NUM_STATES), fmi2OK);
    EXPECT(fmi2SetContinuousStates(c, x, NUM_STATES - 1), fmi2Error);
    while (t < 0.03) {                    /* explicit Euler with the FMU's time events */
        double t_next = t + h;
        int event = info.nextEventTimeDefined && info.nextEventTime <= t_next;
        if (event)
            t_next = info.nextEventTime;
        EXPECT(fmi2GetDerivatives(c, dx, NUM_STATES), fmi2OK);
        for (int k = 0; k < NUM_STATES; k++)
            x[k] += (t_next - t) * dx[k];
        t = t_next;
        EXPECT(fmi2SetTime(c, t), fmi2OK);
        EXPECT(fmi2SetContinuousStates(c, x, NUM_STATES), fmi2OK);
        EXPECT(fmi2GetEventIndicators(c, z, 1), fmi2OK);
        fmi2Boolean enter = fmi2False, stop = fmi2False;
        EXPECT(fmi2CompletedIntegratorStep(c, fmi2True, &enter, &stop), fmi2OK);
        if (event || enter) {
            EXPECT(fmi2EnterEventMode(c), fmi2OK);
            EXPECT(fmi2NewDiscreteStates(c, &info), fmi2OK);
            EXPECT(fmi2EnterContinuousTimeMode(c), fmi2OK);
        }
    }
    every_getter_and_setter(c);
    state_functions(c);
    EXPECT(fmi2Terminate(c), fmi2OK);
    EXPECT(fmi2Reset(c), fmi2OK);
    /* a bad parameter fails initialisation; reset recovers */
    const fmi2ValueReference r_in = VR_R_in;
    const fmi2Real negative = -1.0;
    EXPECT(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
    EXPECT(fmi2EnterInitializationMode(c), fmi2OK);
    EXPECT(fmi2SetReal(c, &r_in, 1, &negative), fmi2OK);
    EXPECT(fmi2ExitInitializationMode(c), fmi2Error);
    EXPECT(fmi2GetDerivatives(c, dx, NUM_STATES), fmi2OK);        /* Error state: last values */
    EXPECT(fmi2EnterContinuousTimeMode(c), fmi2Error);
    EXPECT(fmi2Reset(c), fmi2OK);
    initialise(c, 6.6, 0.0, 0.0, 2.5);
    fmi2FreeInstance(c);
}

static void refused_instantiations(void)
{
    fmi2CallbackFunctions no_memory = {logger, NULL, NULL, NULL, NULL};
    if (fmi2Instantiate("x", fmi2CoSimulation, "{wrong}", "", &CALLBACKS, fmi2False, fmi2False)
        || fmi2Instantiate("x", fmi2CoSimulation, MODEL_GUID, "", &no_memory, fmi2False, fmi2False)
        || fmi2Instantiate("", fmi2CoSimulation, MODEL_GUID, "", &CALLBACKS, fmi2False, fmi2False)
        || fmi2Instantiate("x", (fmi2Type)7, MODEL_GUID, "", &CALLBACKS, fmi2False, fmi2False)) {
        fprintf(stderr, "a bad fmi2Instantiate returned an instance\n");
        failures++;
    }
}

int main(int argc, char **argv)
{
    int cycles = argc > 1 ? atoi(argv[1]) : 100;
    for (int k = 0; k < cycles; k++) {
        refused_instantiations();
        co_simulation();
        model_exchange();
    }
    if (live_blocks != 0) {
        fprintf(stderr, "%ld blocks allocated through the callbacks were not freed\n", live_blocks);
        failures++;
    }
    printf("%d cycles, %d failures\n", cycles, failures);
    return failures != 0;
}
