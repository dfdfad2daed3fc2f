/* The stimulator: plays a pulse schedule (a CSV in the FMU's resources/, or a path) as the
 * electrode voltage v_ext, over the small FMUs' glue (small_cs/). Co-Simulation: after a
 * step to t the output is the voltage just after t, so a muscle whose v_ext input is held
 * over the next step receives every pulse exactly when the communication points fall on
 * the pulse edges (0.2 ms steps for a 50 Hz, 0.4 ms grid). */
#include <ctype.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "schedule.h"
#include "small_cs.h"
#include "stimulator_guid.h"

enum { VR_SCHEDULE, VR_V_EXT, VR_V_MAX, VR_PULSES, N_VR };
#define DEFAULT_SCHEDULE "plan.csv"
#define DEFAULT_V_MAX 1000.0     /* V: the muscle's v_ext range */

typedef struct {
    SmallCS base;
    char schedule_name[1024];
    double v_ext, v_max;
    Schedule schedule;
    char *text;                  /* the file, while it is parsed */
} Stimulator;

const char *sc_guid(void) { return STIMULATOR_GUID; }
size_t sc_size(void) { return sizeof(Stimulator); }

void sc_defaults(SmallCS *s)
{
    Stimulator *m = (Stimulator *)s;
    snprintf(m->schedule_name, sizeof m->schedule_name, "%s", DEFAULT_SCHEDULE);
    m->v_ext = 0.0;
    m->v_max = DEFAULT_V_MAX;
    m->schedule.n = 0;
    m->schedule.onset = NULL;
    m->text = NULL;
}

void sc_release(SmallCS *s)
{
    Stimulator *m = (Stimulator *)s;
    if (m->schedule.onset)
        s->cb.freeMemory(m->schedule.onset);
    if (m->text)
        s->cb.freeMemory(m->text);
    m->schedule.onset = NULL;
    m->schedule.n = 0;
    m->text = NULL;
}

static int hex(int c) { return isdigit(c) ? c - '0' : tolower(c) - 'a' + 10; }

/* The schedule's path: as given if absolute, else in the resources folder (a file URI). */
static int schedule_path(const Stimulator *m, char *out, size_t size)
{
    const char *name = m->schedule_name;
    int absolute = name[0] == '/' || name[0] == '\\' || (isalpha((unsigned char)name[0]) && name[1] == ':');
    if (absolute)
        return snprintf(out, size, "%s", name) < (int)size ? 0 : -1;
    const char *r = m->base.resources;
    if (strncmp(r, "file://", 7) == 0)
        r += 7;
    if (r[0] == '/' && isalpha((unsigned char)r[1]) && r[2] == ':')
        r++;                                 /* file:///C:/... on Windows */
    size_t n = 0;
    for (; *r && n + 1 < size; r++) {        /* percent-decoding, e.g. %20 */
        if (r[0] == '%' && isxdigit((unsigned char)r[1]) && isxdigit((unsigned char)r[2])) {
            out[n++] = (char)(hex(r[1]) * 16 + hex(r[2]));
            r += 2;
        } else {
            out[n++] = *r;
        }
    }
    if (n && out[n - 1] != '/' && n + 1 < size)
        out[n++] = '/';
    out[n] = '\0';
    return n + strlen(name) + 1 <= size ? (strcat(out, name), 0) : -1;
}

static fmi2Status read_file(Stimulator *m, const char *path)
{
    SmallCS *s = &m->base;
    FILE *f = fopen(path, "rb");
    if (!f)
        return sc_say(s, fmi2Error, "stimulator: schedule %s: cannot open %s", m->schedule_name, path);
    long size = fseek(f, 0, SEEK_END) == 0 ? ftell(f) : -1;
    if (size < 0 || (unsigned long)size > SCHEDULE_MAX_BYTES || fseek(f, 0, SEEK_SET) != 0) {
        fclose(f);
        return sc_say(s, fmi2Error, "stimulator: schedule %s: expected a readable file of at most %u bytes",
                      m->schedule_name, SCHEDULE_MAX_BYTES);
    }
    m->text = s->cb.allocateMemory((size_t)size + 1, 1);
    size_t got = m->text ? fread(m->text, 1, (size_t)size, f) : 0;
    fclose(f);
    if (!m->text || got != (size_t)size)
        return sc_say(s, fmi2Error, "stimulator: schedule %s: could not read %s", m->schedule_name, path);
    m->text[size] = '\0';
    return fmi2OK;
}

fmi2Status sc_initialize(SmallCS *s)
{
    Stimulator *m = (Stimulator *)s;
    char path[4096];
    sc_release(s);
    if (!(m->v_max > 0.0 && m->v_max <= DEFAULT_V_MAX))
        return sc_say(s, fmi2Error, "stimulator: v_max = %g V; expected 0 < v_max <= %g V", m->v_max, DEFAULT_V_MAX);
    if (schedule_path(m, path, sizeof path))
        return sc_say(s, fmi2Error, "stimulator: schedule %s: the path is too long", m->schedule_name);
    if (read_file(m, path) != fmi2OK)
        return fmi2Error;
    int bad = schedule_parse(&m->schedule, m->text, m->schedule_name, m->v_max, s->cb.allocateMemory);
    s->cb.freeMemory(m->text);
    m->text = NULL;
    if (bad)
        return sc_say(s, fmi2Error, "stimulator: %s", m->schedule.message);
    m->v_ext = schedule_value(&m->schedule, 0.0);
    return fmi2OK;
}

fmi2Status sc_step(SmallCS *s, double t, double h)
{
    Stimulator *m = (Stimulator *)s;
    m->v_ext = schedule_value(&m->schedule, t + h);
    return fmi2OK;
}

fmi2Status sc_get_real(SmallCS *s, fmi2ValueReference vr, double *v)
{
    Stimulator *m = (Stimulator *)s;
    if (vr != VR_V_EXT && vr != VR_V_MAX)
        return sc_say(s, fmi2Error, "fmi2GetReal: value reference %u is not a Real of this FMU", vr);
    *v = vr == VR_V_EXT ? m->v_ext : m->v_max;
    return fmi2OK;
}

fmi2Status sc_set_real(SmallCS *s, fmi2ValueReference vr, double v, int write)
{
    if (vr != VR_V_MAX)
        return sc_say(s, fmi2Error, "fmi2SetReal: value reference %u is not a settable Real (v_max is %u)", vr,
                      VR_V_MAX);
    if (s->state == SC_STEP)
        return sc_say(s, fmi2Error, "fmi2SetReal: v_max (value reference %u) is a fixed parameter", vr);
    if (write)
        ((Stimulator *)s)->v_max = v;
    return fmi2OK;
}

fmi2Status sc_get_integer(SmallCS *s, fmi2ValueReference vr, int *v)
{
    if (vr != VR_PULSES)
        return sc_say(s, fmi2Error, "fmi2GetInteger: value reference %u is not an Integer", vr);
    *v = (int)((Stimulator *)s)->schedule.n;
    return fmi2OK;
}

fmi2Status sc_set_integer(SmallCS *s, fmi2ValueReference vr, int v, int write)
{
    (void)v; (void)write;
    return sc_say(s, fmi2Error, "fmi2SetInteger: value reference %u: this FMU has no settable Integer", vr);
}

fmi2Status sc_get_string(SmallCS *s, fmi2ValueReference vr, const char **v)
{
    if (vr != VR_SCHEDULE)
        return sc_say(s, fmi2Error, "fmi2GetString: value reference %u is not a String", vr);
    *v = ((Stimulator *)s)->schedule_name;
    return fmi2OK;
}

fmi2Status sc_set_string(SmallCS *s, fmi2ValueReference vr, const char *v, int write)
{
    Stimulator *m = (Stimulator *)s;
    if (vr != VR_SCHEDULE || !v || !v[0] || strlen(v) >= sizeof m->schedule_name)
        return sc_say(s, fmi2Error, "fmi2SetString: value reference %u: expected the schedule (value reference "
                      "%u), a file name of 1 to %u characters", vr, VR_SCHEDULE, (unsigned)sizeof m->schedule_name - 1);
    if (write)
        snprintf(m->schedule_name, sizeof m->schedule_name, "%s", v);
    return fmi2OK;
}
