/* See pi.h. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pi.h"

#define PI_CONST 3.14159265358979323846

void pi_defaults(PIForce *c)
{
    memset(c, 0, sizeof *c);
    c->profile = PI_STEP;
    c->target_level = 0.35;
    c->target_time = 0.1;
    c->ramp_duration = 0.5;
    c->sine_amplitude = 0.1;
    c->sine_frequency = 1.0;
    c->kp = 0.5;
    c->ki = 8.0;
    c->u_bias = 3.38;
    c->u_min = 3.3;
    c->u_max = 4.5;
    c->f_reach = 0.69;
}

int pi_set_table(PIForce *c, const char *text)
{
    int n = 0;
    const char *p = text ? text : "";
    while (*p) {
        char *end;
        while (*p == ' ' || *p == ',')
            p++;
        if (!*p)
            break;
        const char *item = p;
        double t = strtod(p, &end);
        if (end == p || *end != ':')
            goto bad;
        p = end + 1;
        double f = strtod(p, &end);
        if (end == p || (*end && *end != ',') || !isfinite(t) || !isfinite(f))
            goto bad;
        if (n == PI_TABLE_MAX) {
            snprintf(c->message, PI_MESSAGE_SIZE, "table: more than %d points", PI_TABLE_MAX);
            return -1;
        }
        if (n > 0 && !(t > c->table_t[n - 1])) {
            snprintf(c->message, PI_MESSAGE_SIZE, "table: times must increase ('%.40s')", item);
            return -1;
        }
        c->table_t[n] = t;
        c->table_f[n] = f;
        n++;
        p = end;
        continue;
    bad:
        snprintf(c->message, PI_MESSAGE_SIZE, "table: '%.40s' is not TIME:FORCE", item);
        return -1;
    }
    c->n_table = n;
    return 0;
}

int pi_check(PIForce *c)
{
    if (c->profile < PI_STEP || c->profile > PI_TABLE)
        snprintf(c->message, PI_MESSAGE_SIZE, "profile = %d; expected 0 (step), 1 (ramp), 2 (sine) or 3 (table)",
                 c->profile);
    else if (!(c->kp >= 0.0 && isfinite(c->kp)))
        snprintf(c->message, PI_MESSAGE_SIZE, "kp = %g; expected a finite gain >= 0", c->kp);
    else if (!(c->ki >= 0.0 && isfinite(c->ki)))
        snprintf(c->message, PI_MESSAGE_SIZE, "ki = %g; expected a finite gain >= 0", c->ki);
    else if (!(c->u_max > c->u_min))
        snprintf(c->message, PI_MESSAGE_SIZE, "u_max = %g V must exceed u_min = %g V", c->u_max, c->u_min);
    else if (!(c->u_min >= 0.0))
        snprintf(c->message, PI_MESSAGE_SIZE, "u_min = %g V; expected >= 0", c->u_min);
    else if (!(c->ramp_duration > 0.0))
        snprintf(c->message, PI_MESSAGE_SIZE, "ramp_duration = %g s; expected > 0", c->ramp_duration);
    else
        return 0;
    return -1;
}

double pi_target(const PIForce *c, double t)
{
    if (c->profile == PI_TABLE) {
        if (c->n_table == 0 || t < c->table_t[0])
            return 0.0;
        for (int k = 0; k + 1 < c->n_table; k++)
            if (t < c->table_t[k + 1])
                return c->table_f[k] + (c->table_f[k + 1] - c->table_f[k]) * (t - c->table_t[k])
                       / (c->table_t[k + 1] - c->table_t[k]);
        return c->table_f[c->n_table - 1];
    }
    if (t < c->target_time)
        return 0.0;
    if (c->profile == PI_STEP)
        return c->target_level;
    if (c->profile == PI_RAMP)
        return c->target_level * fmin(1.0, (t - c->target_time) / c->ramp_duration);
    return c->target_level + c->sine_amplitude * sin(2.0 * PI_CONST * c->sine_frequency * (t - c->target_time));
}

double pi_peak_target(const PIForce *c)
{
    if (c->profile == PI_TABLE) {
        double peak = 0.0;
        for (int k = 0; k < c->n_table; k++)
            peak = fmax(peak, c->table_f[k]);
        return peak;
    }
    return c->target_level + (c->profile == PI_SINE ? fabs(c->sine_amplitude) : 0.0);
}

double pi_step(PIForce *c, double t, double h, double f)
{
    double r = pi_target(c, t);
    if (r <= 0.0 && !c->started) {
        c->u = 0.0;
        return c->u;
    }
    c->started = 1;
    double e = r - f, u = c->u_bias + c->kp * e + c->integral;
    int saturated = (u >= c->u_max && e > 0.0) || (u <= c->u_min && e < 0.0);
    if (!saturated)
        c->integral += c->ki * e * h;
    c->u = fmin(fmax(c->u_bias + c->kp * e + c->integral, c->u_min), c->u_max);
    return c->u;
}
