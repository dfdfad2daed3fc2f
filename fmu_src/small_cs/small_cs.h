/* The small native Co-Simulation FMUs (the controller's twin, the stimulator) share one
 * FMI 2.0 glue (small_cs/fmi2.c): the call-state checks, logging, the getters and setters,
 * and the functions they do not provide. Each FMU defines the sc_* hooks below over its own
 * struct, whose first member is SmallCS. A hook that refuses says why (sc_say: the message
 * names the variable and what was expected) and returns fmi2Error. */
#ifndef SMALL_CS_H
#define SMALL_CS_H

#include <stddef.h>

#include "fmi2Functions.h"

enum { SC_INSTANTIATED = 1, SC_INIT = 2, SC_STEP = 4, SC_TERMINATED = 8, SC_ERROR = 16 };
#define SC_ANY (SC_INSTANTIATED | SC_INIT | SC_STEP | SC_TERMINATED | SC_ERROR)
#define SC_RESOURCES_SIZE 2048

typedef struct {
    fmi2CallbackFunctions cb;
    int state;
    char name[64];
    char resources[SC_RESOURCES_SIZE];    /* fmuResourceLocation as the host gave it ("" if none) */
} SmallCS;

fmi2Status sc_say(SmallCS *s, fmi2Status status, const char *fmt, ...);

/* The hooks. `write` 0: only check that the value reference is settable now (the glue
 * checks a whole array before it writes any of it); `running`: after initialisation. */
const char *sc_guid(void);
size_t sc_size(void);
void sc_defaults(SmallCS *s);
fmi2Status sc_initialize(SmallCS *s);               /* at fmi2ExitInitializationMode */
void sc_release(SmallCS *s);                        /* what sc_initialize allocated */
fmi2Status sc_step(SmallCS *s, double t, double h);
fmi2Status sc_get_real(SmallCS *s, fmi2ValueReference vr, double *v);
fmi2Status sc_set_real(SmallCS *s, fmi2ValueReference vr, double v, int write);
fmi2Status sc_get_integer(SmallCS *s, fmi2ValueReference vr, int *v);
fmi2Status sc_set_integer(SmallCS *s, fmi2ValueReference vr, int v, int write);
fmi2Status sc_get_string(SmallCS *s, fmi2ValueReference vr, const char **v);
fmi2Status sc_set_string(SmallCS *s, fmi2ValueReference vr, const char *v, int write);

#endif
