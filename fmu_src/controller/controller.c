/* The native controller over the small FMUs' glue (small_cs/): the same variables and value
 * references as the pythonfmu controller (src/muscle_fmu/control/controller_fmu.py). The law
 * is in pi.c. */
#include <stdio.h>
#include <string.h>

#include "controller_guid.h"
#include "pi.h"
#include "small_cs.h"

enum { VR_PROFILE, VR_LEVEL, VR_TIME, VR_RAMP, VR_SINE_AMP, VR_SINE_FREQ, VR_KP, VR_KI, VR_BIAS, VR_UMIN,
       VR_UMAX, VR_REACH, VR_TABLE, VR_F, VR_AMPLITUDE, VR_TARGET, N_VR };

typedef struct {
    SmallCS base;
    PIForce pi;
    double f_measured, amplitude, target;
    char table[4096];
} Controller;

const char *sc_guid(void) { return CONTROLLER_GUID; }
size_t sc_size(void) { return sizeof(Controller); }

void sc_defaults(SmallCS *s)
{
    Controller *c = (Controller *)s;
    pi_defaults(&c->pi);
    c->f_measured = c->amplitude = c->target = 0.0;
    c->table[0] = '\0';
}

void sc_release(SmallCS *s) { (void)s; }

fmi2Status sc_initialize(SmallCS *s)
{
    Controller *c = (Controller *)s;
    if (pi_set_table(&c->pi, c->table) || pi_check(&c->pi))
        return sc_say(s, fmi2Error, "controller: %s", c->pi.message);
    double peak = pi_peak_target(&c->pi);
    if (peak > c->pi.f_reach)
        sc_say(s, fmi2Warning, "controller: the target reaches %g N, above f_reach = %g N: out of reach, the "
               "amplitude will sit at u_max", peak, c->pi.f_reach);
    return fmi2OK;
}

fmi2Status sc_step(SmallCS *s, double t, double h)
{
    Controller *c = (Controller *)s;
    c->amplitude = pi_step(&c->pi, t, h, c->f_measured);
    c->target = pi_target(&c->pi, t + h);
    return fmi2OK;
}

static double *real_slot(Controller *c, fmi2ValueReference vr)
{
    PIForce *p = &c->pi;
    double *slots[N_VR] = {NULL, &p->target_level, &p->target_time, &p->ramp_duration, &p->sine_amplitude,
                           &p->sine_frequency, &p->kp, &p->ki, &p->u_bias, &p->u_min, &p->u_max, &p->f_reach,
                           NULL, &c->f_measured, &c->amplitude, &c->target};
    return vr < N_VR ? slots[vr] : NULL;
}

fmi2Status sc_get_real(SmallCS *s, fmi2ValueReference vr, double *v)
{
    double *slot = real_slot((Controller *)s, vr);
    if (!slot)
        return sc_say(s, fmi2Error, "fmi2GetReal: value reference %u is not a Real of this FMU", vr);
    *v = *slot;
    return fmi2OK;
}

fmi2Status sc_set_real(SmallCS *s, fmi2ValueReference vr, double v, int write)
{
    double *slot = real_slot((Controller *)s, vr);
    if (!slot || vr == VR_AMPLITUDE || vr == VR_TARGET)
        return sc_say(s, fmi2Error, "fmi2SetReal: value reference %u is not a settable Real", vr);
    if (s->state == SC_STEP && vr != VR_F)
        return sc_say(s, fmi2Error, "fmi2SetReal: value reference %u is a fixed parameter", vr);
    if (write)
        *slot = v;
    return fmi2OK;
}

fmi2Status sc_get_integer(SmallCS *s, fmi2ValueReference vr, int *v)
{
    if (vr != VR_PROFILE)
        return sc_say(s, fmi2Error, "fmi2GetInteger: value reference %u is not an Integer", vr);
    *v = ((Controller *)s)->pi.profile;
    return fmi2OK;
}

fmi2Status sc_set_integer(SmallCS *s, fmi2ValueReference vr, int v, int write)
{
    if (vr != VR_PROFILE)
        return sc_say(s, fmi2Error, "fmi2SetInteger: value reference %u is not an Integer", vr);
    if (write)
        ((Controller *)s)->pi.profile = v;
    return fmi2OK;
}

fmi2Status sc_get_string(SmallCS *s, fmi2ValueReference vr, const char **v)
{
    if (vr != VR_TABLE)
        return sc_say(s, fmi2Error, "fmi2GetString: value reference %u is not a String", vr);
    *v = ((Controller *)s)->table;
    return fmi2OK;
}

fmi2Status sc_set_string(SmallCS *s, fmi2ValueReference vr, const char *v, int write)
{
    Controller *c = (Controller *)s;
    if (vr != VR_TABLE || !v || strlen(v) >= sizeof c->table)
        return sc_say(s, fmi2Error, "fmi2SetString: value reference %u: expected the table, < %u characters",
                      vr, (unsigned)sizeof c->table);
    if (write)
        snprintf(c->table, sizeof c->table, "%s", v);
    return fmi2OK;
}
