/* Drives the FMI 3.0 muscle.so through its whole life cycle, error paths included, for
 * memory checkers (valgrind, ASan/UBSan): Co-Simulation without and with Event Mode (early
 * return at events), Model Exchange with its time events, every getter and setter type,
 * FMU state and serialization, directional derivatives, the functions this FMU refuses.
 * Exit status 0: every call gave the expected status (leaks are the checker's to report).
 * Build: see tests/test_memory.py. Usage: harness3 [cycles] */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "guid.h"
#include "variables.h"

#include "expect.h"

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    char buf[1024];
    (void)env; (void)status; (void)category;
    snprintf(buf, sizeof buf, "%s", message);   /* read it, as a host would */
}

static fmi3Instance cs(const char *name, int event_mode, int early)
{
    fmi3Instance c = fmi3InstantiateCoSimulation(name, MODEL_GUID, NULL, fmi3False, fmi3True, event_mode, early,
                                                 NULL, 0, NULL, logger, NULL);
    if (!c) {
        fprintf(stderr, "fmi3InstantiateCoSimulation(%s) failed\n", name);
        failures++;
    }
    return c;
}

/* k_sr > 0 switches the SR store on, k_buf > 0 the calcium buffer (of capacity ca_buf, tau_buf 0.3 s) */
static void initialise(fmi3Instance c, double amplitude, double k_sr, double k_buf, double ca_buf)
{
    const fmi3ValueReference vr[6] = {VR_amplitude, VR_k_l, VR_k_sr, VR_k_buf, VR_Ca_buf, VR_tau_buf};
    const fmi3Float64 v[6] = {amplitude, 150.0, k_sr, k_buf, ca_buf, 0.3};
    EXPECT(fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3True, 0.6), fmi3OK);
    EXPECT(fmi3SetFloat64(c, vr, 6, v, 6), fmi3OK);
    EXPECT(fmi3SetFloat64(c, vr, 6, v, 5), fmi3Error);               /* nValues */
    fmi3Float64 f;
    const fmi3ValueReference vr_f = VR_f;
    EXPECT(fmi3GetFloat64(c, &vr_f, 1, &f, 1), fmi3OK);
    EXPECT(fmi3ExitInitializationMode(c), fmi3OK);
}

static void every_getter_and_setter(fmi3Instance c)
{
    fmi3ValueReference all[NUM_VARS];
    fmi3Float64 values[NUM_VARS];
    for (unsigned k = 0; k < NUM_VARS; k++)
        all[k] = k;
    EXPECT(fmi3GetFloat64(c, all, NUM_VARS, values, NUM_VARS), fmi3OK);
    for (unsigned k = 0; k < NUM_VARS; k++)
        if (isnan(values[k])) {
            fprintf(stderr, "variable %u is NaN\n", k);
            failures++;
        }
    const fmi3ValueReference bad = 999, fixed = VR_f_max, input = VR_v_ext, out = VR_f, x_ce = VR_x_ce_rel;
    fmi3Float64 x = 1.0, nan_value = NAN, dd[2];
    fmi3Float32 f32 = 0.0f;
    fmi3Int8 i8 = 0;
    fmi3UInt8 u8 = 0;
    fmi3Int16 i16 = 0;
    fmi3UInt16 u16 = 0;
    fmi3Int32 i32 = 0;
    fmi3UInt32 u32 = 0;
    fmi3Int64 i64 = 0;
    fmi3UInt64 u64 = 0;
    fmi3Boolean b = fmi3False;
    fmi3String s = "";
    fmi3Binary bin = NULL;
    size_t size = 0;
    fmi3Clock clock = fmi3False;
    EXPECT(fmi3GetFloat64(c, &bad, 1, &x, 1), fmi3Error);
    EXPECT(fmi3SetFloat64(c, &bad, 1, &x, 1), fmi3Error);
    EXPECT(fmi3SetFloat64(c, &fixed, 1, &x, 1), fmi3Error);
    EXPECT(fmi3SetFloat64(c, &out, 1, &x, 1), fmi3Error);
    EXPECT(fmi3SetFloat64(c, &input, 1, &nan_value, 1), fmi3Error);
    EXPECT(fmi3GetFloat32(c, &out, 1, &f32, 1), fmi3Error);
    EXPECT(fmi3SetFloat32(c, &out, 1, &f32, 1), fmi3Error);
    EXPECT(fmi3GetInt8(c, &out, 1, &i8, 1), fmi3Error);
    EXPECT(fmi3SetInt8(c, &out, 1, &i8, 1), fmi3Error);
    EXPECT(fmi3GetUInt8(c, &out, 1, &u8, 1), fmi3Error);
    EXPECT(fmi3SetUInt8(c, &out, 1, &u8, 1), fmi3Error);
    EXPECT(fmi3GetInt16(c, &out, 1, &i16, 1), fmi3Error);
    EXPECT(fmi3SetInt16(c, &out, 1, &i16, 1), fmi3Error);
    EXPECT(fmi3GetUInt16(c, &out, 1, &u16, 1), fmi3Error);
    EXPECT(fmi3SetUInt16(c, &out, 1, &u16, 1), fmi3Error);
    EXPECT(fmi3GetInt32(c, &out, 1, &i32, 1), fmi3Error);
    EXPECT(fmi3SetInt32(c, &out, 1, &i32, 1), fmi3Error);
    EXPECT(fmi3GetUInt32(c, &out, 1, &u32, 1), fmi3Error);
    EXPECT(fmi3SetUInt32(c, &out, 1, &u32, 1), fmi3Error);
    EXPECT(fmi3GetInt64(c, &out, 1, &i64, 1), fmi3Error);
    EXPECT(fmi3SetInt64(c, &out, 1, &i64, 1), fmi3Error);
    EXPECT(fmi3GetUInt64(c, &out, 1, &u64, 1), fmi3Error);
    EXPECT(fmi3SetUInt64(c, &out, 1, &u64, 1), fmi3Error);
    EXPECT(fmi3GetBoolean(c, &out, 1, &b, 1), fmi3Error);
    EXPECT(fmi3SetBoolean(c, &out, 1, &b, 1), fmi3Error);
    EXPECT(fmi3GetString(c, &out, 1, &s, 1), fmi3Error);
    EXPECT(fmi3SetString(c, &out, 1, &s, 1), fmi3Error);
    EXPECT(fmi3GetBinary(c, &out, 1, &size, &bin, 1), fmi3Error);
    EXPECT(fmi3SetBinary(c, &out, 1, &size, &bin, 1), fmi3Error);
    EXPECT(fmi3GetClock(c, &out, 1, &clock), fmi3Error);
    EXPECT(fmi3SetClock(c, &out, 1, &clock), fmi3Error);
    EXPECT(fmi3GetInt32(c, NULL, 0, NULL, 0), fmi3OK);
    const fmi3ValueReference unknowns[2] = {VR_der_x_ce_rel, VR_f};
    EXPECT(fmi3GetDirectionalDerivative(c, unknowns, 2, &x_ce, 1, &x, 1, dd, 2), fmi3OK);
    EXPECT(fmi3GetDirectionalDerivative(c, unknowns, 2, &x_ce, 1, &x, 1, dd, 1), fmi3Error);   /* nSensitivity */
    EXPECT(fmi3GetDirectionalDerivative(c, &input, 1, &out, 1, &x, 1, dd, 1), fmi3Error);      /* f is no known */
    EXPECT(fmi3GetAdjointDerivative(c, unknowns, 2, &x_ce, 1, dd, 2, &x, 1), fmi3Error);
    size_t n = 0;
    EXPECT(fmi3GetNumberOfVariableDependencies(c, VR_f, &n), fmi3Error);
    EXPECT(fmi3EnterConfigurationMode(c), fmi3Error);
    fmi3Float64 interval;
    fmi3IntervalQualifier qualifier;
    EXPECT(fmi3GetIntervalDecimal(c, &out, 1, &interval, &qualifier), fmi3Error);
}

static void state_functions(fmi3Instance c)
{
    fmi3FMUState s1 = NULL, s2 = NULL, s3 = NULL;
    EXPECT(fmi3GetFMUState(c, &s1), fmi3OK);
    EXPECT(fmi3GetFMUState(c, &s2), fmi3OK);
    EXPECT(fmi3GetFMUState(c, &s2), fmi3OK);      /* overwrite in place */
    EXPECT(fmi3SetFMUState(c, s1), fmi3OK);
    size_t size = 0;
    EXPECT(fmi3SerializedFMUStateSize(c, s1, &size), fmi3OK);
    fmi3Byte *blob = malloc(size);
    EXPECT(fmi3SerializeFMUState(c, s1, blob, size), fmi3OK);
    EXPECT(fmi3SerializeFMUState(c, s1, blob, size - 1), fmi3Error);
    EXPECT(fmi3DeserializeFMUState(c, blob, size, &s3), fmi3OK);
    EXPECT(fmi3DeserializeFMUState(c, blob, size - 7, &s3), fmi3Error);
    blob[size / 2] ^= 0x5a;
    EXPECT(fmi3DeserializeFMUState(c, blob, size, &s3), fmi3Error);
    blob[size / 2] ^= 0x5a;
    fmi3Instance fresh = cs("fresh", 0, 0);
    if (fresh) {
        fmi3FMUState s4 = NULL;
        EXPECT(fmi3DeserializeFMUState(fresh, blob, size, &s4), fmi3OK);
        EXPECT(fmi3SetFMUState(fresh, s4), fmi3OK);
        EXPECT(fmi3FreeFMUState(fresh, &s4), fmi3OK);
        fmi3FreeInstance(fresh);
    }
    free(blob);
    EXPECT(fmi3FreeFMUState(c, &s1), fmi3OK);
    EXPECT(fmi3FreeFMUState(c, &s2), fmi3OK);
    EXPECT(fmi3FreeFMUState(c, &s3), fmi3OK);
    EXPECT(fmi3FreeFMUState(c, &s3), fmi3OK);      /* NULL: nothing to free */
}

/* The imposed length (mechanics = 1) with the force-length on: a ramp of x_in and v_in set
 * before every step, then an x_in outside its range refused and the instance still usable. */
static void imposed_length(fmi3Instance c)
{
    const fmi3ValueReference vr[7] = {VR_mechanics, VR_k_s0, VR_fl_w, VR_a_cl, VR_f_pe, VR_frequency, VR_x_in};
    const fmi3Float64 v[7] = {1.0, 1e3, 3e-3, 100.0, 0.2, 100.0, 1e-3};
    fmi3Boolean need, stop, early;
    fmi3Float64 reached;
    EXPECT(fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), fmi3OK);
    EXPECT(fmi3SetFloat64(c, vr, 7, v, 7), fmi3OK);
    EXPECT(fmi3ExitInitializationMode(c), fmi3OK);
    const fmi3ValueReference ends[2] = {VR_x_in, VR_v_in};
    double t = 0.0;
    for (int k = 0; k < 40; k++, t += 0.01) {
        fmi3Float64 e[2] = {1e-3 - 5e-5 * k, -5e-3};
        EXPECT(fmi3SetFloat64(c, ends, 2, e, 2), fmi3OK);
        EXPECT(fmi3DoStep(c, t, 0.01, fmi3True, &need, &stop, &early, &reached), fmi3OK);
    }
    fmi3Float64 far = 2.0, f;
    const fmi3ValueReference out = VR_f;
    EXPECT(fmi3SetFloat64(c, ends, 1, &far, 1), fmi3Error);
    EXPECT(fmi3GetFloat64(c, &out, 1, &f, 1), fmi3OK);
    EXPECT(fmi3DoStep(c, t, 0.01, fmi3True, &need, &stop, &early, &reached), fmi3OK);
    EXPECT(fmi3Reset(c), fmi3OK);
}

static void co_simulation(void)
{
    fmi3Instance c = cs("cs", 0, 0);
    if (!c)
        return;
    const char *unknown[1] = {"logNonsense"}, *events[1] = {"logEvents"};
    EXPECT(fmi3SetDebugLogging(c, fmi3True, 1, unknown), fmi3Error);
    EXPECT(fmi3SetDebugLogging(c, fmi3True, 1, events), fmi3OK);
    fmi3Boolean need, stop, early;
    fmi3Float64 reached;
    EXPECT(fmi3DoStep(c, 0.0, 1e-3, fmi3True, &need, &stop, &early, &reached), fmi3Error);   /* before init */
    initialise(c, 6.6, 0.0, 0.0, 2.5);
    EXPECT(fmi3ExitInitializationMode(c), fmi3Error);              /* twice */
    EXPECT(fmi3EnterEventMode(c), fmi3Error);                      /* eventModeUsed = false */
    const fmi3ValueReference v_ext = VR_v_ext, k_l = VR_k_l;
    double t = 0.0;
    for (int k = 0; k < 60; k++, t += 0.01) {
        fmi3Float64 v = (k % 7 == 3) ? -1.5 : 0.0, kl = 100.0 + k;
        EXPECT(fmi3SetFloat64(c, &v_ext, 1, &v, 1), fmi3OK);
        EXPECT(fmi3SetFloat64(c, &k_l, 1, &kl, 1), fmi3OK);
        EXPECT(fmi3DoStep(c, t, 0.01, fmi3True, &need, &stop, &early, &reached), fmi3OK);
    }
    EXPECT(fmi3DoStep(c, t, 0.0, fmi3True, &need, &stop, &early, &reached), fmi3Error);
    EXPECT(fmi3DoStep(c, t, 0.01, fmi3True, NULL, &stop, &early, &reached), fmi3Error);
    every_getter_and_setter(c);
    state_functions(c);
    EXPECT(fmi3Terminate(c), fmi3OK);
    EXPECT(fmi3Reset(c), fmi3OK);
    initialise(c, 4.2, 0.3, 0.0, 2.5);
    EXPECT(fmi3DoStep(c, 0.0, 0.6, fmi3True, &need, &stop, &early, &reached), fmi3OK);   /* one step */
    EXPECT(fmi3Reset(c), fmi3OK);
    initialise(c, 6.6, 1000.0, 0.0, 2.5);                          /* a store too fast to resolve */
    EXPECT(fmi3DoStep(c, 0.0, 0.6, fmi3True, &need, &stop, &early, &reached), fmi3Error);
    EXPECT(fmi3Reset(c), fmi3OK);
    initialise(c, 6.6, 0.0, 1e5, 0.01);                            /* a buffer too fast to resolve */
    EXPECT(fmi3DoStep(c, 0.0, 0.6, fmi3True, &need, &stop, &early, &reached), fmi3Error);
    EXPECT(fmi3Reset(c), fmi3OK);
    imposed_length(c);
    fmi3FreeInstance(c);
}

static void event_mode(void)
{
    fmi3Instance c = cs("events", 1, 1);
    if (!c)
        return;
    initialise(c, 6.6, 0.05, 50.0, 2.5);
    fmi3Boolean need, stop, early, nominals, values, defined;
    fmi3Float64 next, reached, t = 0.0;
    EXPECT(fmi3UpdateDiscreteStates(c, &need, &stop, &nominals, &values, &defined, &next), fmi3OK);
    EXPECT(fmi3EnterStepMode(c), fmi3OK);
    int k = 0;
    while (t < 0.1 && k < 1000) {
        double target = 1e-3 * (floor(t / 1e-3 + 1e-9) + 1);
        EXPECT(fmi3DoStep(c, t, target - t, fmi3True, &need, &stop, &early, &reached), fmi3OK);
        t = reached;
        if (need) {
            EXPECT(fmi3EnterEventMode(c), fmi3OK);
            EXPECT(fmi3UpdateDiscreteStates(c, &need, &stop, &nominals, &values, &defined, &next), fmi3OK);
            EXPECT(fmi3EnterStepMode(c), fmi3OK);
        }
        k++;
    }
    EXPECT(fmi3SetTime(c, t), fmi3Error);                          /* ME only */
    EXPECT(fmi3Terminate(c), fmi3OK);
    fmi3FreeInstance(c);
}

static void model_exchange(void)
{
    fmi3Instance c = fmi3InstantiateModelExchange("me", MODEL_GUID, NULL, fmi3False, fmi3True, NULL, logger);
    if (!c) {
        failures++;
        return;
    }
    initialise(c, 6.6, 0.05, 50.0, 2.5);                           /* the store and the buffer on */
    fmi3Boolean need, stop, nominals, values, defined, enter;
    fmi3Float64 next;
    double x[NUM_STATES], dx[NUM_STATES], nominal[NUM_STATES], z[1], t = 0.0, h = 2e-6;
    size_t nx = 0, nz = 0;
    EXPECT(fmi3GetNumberOfContinuousStates(c, &nx), fmi3OK);
    EXPECT(fmi3GetNumberOfEventIndicators(c, &nz), fmi3OK);
    if (nx != NUM_STATES || nz != 1)
        failures++;
    EXPECT(fmi3UpdateDiscreteStates(c, &need, &stop, &nominals, &values, &defined, &next), fmi3OK);
    EXPECT(fmi3EnterStepMode(c), fmi3Error);                       /* CS only */
    EXPECT(fmi3EnterContinuousTimeMode(c), fmi3OK);
    EXPECT(fmi3GetNominalsOfContinuousStates(c, nominal, NUM_STATES), fmi3OK);
    EXPECT(fmi3GetContinuousStates(c, x, NUM_STATES), fmi3OK);
    EXPECT(fmi3SetContinuousStates(c, x, NUM_STATES - 1), fmi3Error);
    while (t < 0.03) {                    /* explicit Euler with the FMU's time events */
        double t_next = t + h;
        int event = defined && next <= t_next;
        if (event)
            t_next = next;
        EXPECT(fmi3GetContinuousStateDerivatives(c, dx, NUM_STATES), fmi3OK);
        for (int k = 0; k < NUM_STATES; k++)
            x[k] += (t_next - t) * dx[k];
        t = t_next;
        EXPECT(fmi3SetTime(c, t), fmi3OK);
        EXPECT(fmi3SetContinuousStates(c, x, NUM_STATES), fmi3OK);
        EXPECT(fmi3GetEventIndicators(c, z, 1), fmi3OK);
        EXPECT(fmi3CompletedIntegratorStep(c, fmi3True, &enter, &stop), fmi3OK);
        if (event || enter) {
            EXPECT(fmi3EnterEventMode(c), fmi3OK);
            EXPECT(fmi3UpdateDiscreteStates(c, &need, &stop, &nominals, &values, &defined, &next), fmi3OK);
            EXPECT(fmi3EnterContinuousTimeMode(c), fmi3OK);
        }
    }
    EXPECT(fmi3EvaluateDiscreteStates(c), fmi3OK);
    every_getter_and_setter(c);
    state_functions(c);
    EXPECT(fmi3Terminate(c), fmi3OK);
    EXPECT(fmi3Reset(c), fmi3OK);
    const fmi3ValueReference r_in = VR_R_in;                       /* a bad parameter; reset recovers */
    const fmi3Float64 negative = -1.0;
    EXPECT(fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), fmi3OK);
    EXPECT(fmi3SetFloat64(c, &r_in, 1, &negative, 1), fmi3OK);
    EXPECT(fmi3ExitInitializationMode(c), fmi3Error);
    EXPECT(fmi3GetContinuousStateDerivatives(c, dx, NUM_STATES), fmi3OK);   /* Error state: last values */
    EXPECT(fmi3EnterContinuousTimeMode(c), fmi3Error);
    EXPECT(fmi3Reset(c), fmi3OK);
    initialise(c, 6.6, 0.0, 0.0, 2.5);
    fmi3FreeInstance(c);
}

static void refused_instantiations(void)
{
    const fmi3ValueReference f = VR_f;
    if (fmi3InstantiateCoSimulation("x", "{wrong}", NULL, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, NULL,
                                    logger, NULL)
        || fmi3InstantiateCoSimulation("", MODEL_GUID, NULL, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0,
                                       NULL, logger, NULL)
        || fmi3InstantiateCoSimulation("x", MODEL_GUID, NULL, fmi3False, fmi3False, fmi3True, fmi3True, &f, 1, NULL,
                                       NULL, NULL)
        || fmi3InstantiateModelExchange("x", NULL, NULL, fmi3False, fmi3False, NULL, logger)
        || fmi3InstantiateScheduledExecution("x", MODEL_GUID, NULL, fmi3False, fmi3False, NULL, logger, NULL, NULL,
                                             NULL)) {
        fprintf(stderr, "a bad fmi3Instantiate... returned an instance\n");
        failures++;
    }
    fmi3FreeInstance(NULL);
}

int main(int argc, char **argv)
{
    int cycles = argc > 1 ? atoi(argv[1]) : 100;
    if (strcmp(fmi3GetVersion(), "3.0") != 0)
        failures++;
    for (int k = 0; k < cycles; k++) {
        refused_instantiations();
        co_simulation();
        event_mode();
        model_exchange();
    }
    printf("%d cycles, %d failures\n", cycles, failures);
    return failures != 0;
}
