/* The FMI 3.0 twin of cs_driver.c: a minimal Co-Simulation master that loads the FMU's
 * library at run time, runs fixed communication steps without Event Mode and prints
 * "time force" per step with 17 digits (linux64 against win64 under wine).
 * Usage: cs_driver3 LIBRARY TOKEN VR_OUT STEP STOP [VR=VALUE ...] */
#include <stdio.h>
#include <stdlib.h>

#include "fmi3Functions.h"
#include "loader.h"

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env; (void)status; (void)category;
    fprintf(stderr, "driver: %s\n", message);
}

int main(int argc, char **argv)
{
    if (argc < 6) {
        fprintf(stderr, "usage: cs_driver3 LIBRARY TOKEN VR_OUT STEP STOP [VR=VALUE ...]\n");
        return 2;
    }
    Library lib = open_library(argv[1]);
    if (!lib) {
        fprintf(stderr, "cs_driver3: cannot load %s\n", argv[1]);
        return 2;
    }
    fmi3InstantiateCoSimulationTYPE *instantiate =
        (fmi3InstantiateCoSimulationTYPE *)need(lib, "fmi3InstantiateCoSimulation");
    fmi3EnterInitializationModeTYPE *enter = (fmi3EnterInitializationModeTYPE *)need(lib, "fmi3EnterInitializationMode");
    fmi3ExitInitializationModeTYPE *leave = (fmi3ExitInitializationModeTYPE *)need(lib, "fmi3ExitInitializationMode");
    fmi3SetFloat64TYPE *set_real = (fmi3SetFloat64TYPE *)need(lib, "fmi3SetFloat64");
    fmi3GetFloat64TYPE *get_real = (fmi3GetFloat64TYPE *)need(lib, "fmi3GetFloat64");
    fmi3DoStepTYPE *do_step = (fmi3DoStepTYPE *)need(lib, "fmi3DoStep");
    fmi3FreeInstanceTYPE *free_instance = (fmi3FreeInstanceTYPE *)need(lib, "fmi3FreeInstance");

    fmi3Instance c = instantiate("driver", argv[2], "", fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, NULL,
                                 logger, NULL);
    if (!c)
        return 1;
    fmi3ValueReference vr_out = (fmi3ValueReference)atoi(argv[3]);
    double h = atof(argv[4]), stop = atof(argv[5]);
    if (enter(c, fmi3False, 0.0, 0.0, fmi3True, stop) > fmi3Warning)
        return 1;
    for (int k = 6; k < argc; k++) {
        unsigned vr;
        double value;
        if (sscanf(argv[k], "%u=%lf", &vr, &value) != 2 || set_real(c, &vr, 1, &value, 1) > fmi3Warning) {
            fprintf(stderr, "cs_driver3: cannot set '%s'\n", argv[k]);
            return 1;
        }
    }
    if (leave(c) > fmi3Warning)
        return 1;
    long n = (long)(stop / h + 0.5);
    for (long k = 0; k < n; k++) {
        double f, reached;
        fmi3Boolean event, terminate, early;
        if (do_step(c, k * h, (k + 1) * h - k * h, fmi3True, &event, &terminate, &early, &reached) > fmi3Warning
            || get_real(c, &vr_out, 1, &f, 1) > fmi3Warning)
            return 1;
        printf("%.17g %.17g\n", (k + 1) * h, f);
    }
    free_instance(c);
    return 0;
}
