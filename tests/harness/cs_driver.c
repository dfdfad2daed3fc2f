/* A minimal Co-Simulation master, as a C host would write it: loads the FMU's
 * library at run time (dlopen, or LoadLibrary on Windows), runs fixed
 * communication steps and prints "time force" per step with 17 digits.
 * It serves to compare binaries (linux64 against win64 under wine).
 * Usage: cs_driver LIBRARY GUID VR_OUT STEP STOP [VR=VALUE ...]
 * (VR_OUT: value reference of the output to print; VR=VALUE: start values). */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#include "loader.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    va_list ap;
    (void)env; (void)status; (void)category;
    va_start(ap, message);
    fprintf(stderr, "%s: ", name);
    vfprintf(stderr, message, ap);
    fprintf(stderr, "\n");
    va_end(ap);
}

int main(int argc, char **argv)
{
    if (argc < 6) {
        fprintf(stderr, "usage: cs_driver LIBRARY GUID VR_OUT STEP STOP [VR=VALUE ...]\n");
        return 2;
    }
    Library lib = open_library(argv[1]);
    if (!lib) {
        fprintf(stderr, "cs_driver: cannot load %s\n", argv[1]);
        return 2;
    }
    fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)need(lib, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)need(lib, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter = (fmi2EnterInitializationModeTYPE *)need(lib, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *leave = (fmi2ExitInitializationModeTYPE *)need(lib, "fmi2ExitInitializationMode");
    fmi2SetRealTYPE *set_real = (fmi2SetRealTYPE *)need(lib, "fmi2SetReal");
    fmi2GetRealTYPE *get_real = (fmi2GetRealTYPE *)need(lib, "fmi2GetReal");
    fmi2DoStepTYPE *do_step = (fmi2DoStepTYPE *)need(lib, "fmi2DoStep");
    fmi2FreeInstanceTYPE *free_instance = (fmi2FreeInstanceTYPE *)need(lib, "fmi2FreeInstance");

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("driver", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
    if (!c)
        return 1;
    fmi2ValueReference vr_out = (fmi2ValueReference)atoi(argv[3]);
    double h = atof(argv[4]), stop = atof(argv[5]);
    if (setup(c, fmi2False, 0.0, 0.0, fmi2True, stop) > fmi2Warning || enter(c) > fmi2Warning)
        return 1;
    for (int k = 6; k < argc; k++) {
        unsigned vr;
        double value;
        if (sscanf(argv[k], "%u=%lf", &vr, &value) != 2 || set_real(c, &vr, 1, &value) > fmi2Warning) {
            fprintf(stderr, "cs_driver: cannot set '%s'\n", argv[k]);
            return 1;
        }
    }
    if (leave(c) > fmi2Warning)
        return 1;
    long n = (long)(stop / h + 0.5);
    for (long k = 0; k < n; k++) {
        double f;
        if (do_step(c, k * h, (k + 1) * h - k * h, fmi2True) > fmi2Warning || get_real(c, &vr_out, 1, &f) > fmi2Warning)
            return 1;
        printf("%.17g %.17g\n", (k + 1) * h, f);
    }
    free_instance(c);
    return 0;
}
