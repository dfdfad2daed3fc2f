/* Batch entry: one call runs a whole trial through the model core and returns the
 * outputs at every sample time from the integrator's dense output, with no stop and
 * no host call per sample. For fits and sweeps; built into its own library
 * (muscle_batch), never into the FMU, whose library exports only fmi2 symbols. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "batch.h"
#include "cosim.h"
#include "model.h"

struct MuscleBatch {
    Model m;
    int begun;          /* muscle_batch_begin succeeded: muscle_batch_advance may run */
};

typedef struct {
    Sampler s;                       /* first: emit() casts back */
    const unsigned int *vr_out;
    size_t n_vr;
    double *out;
} Collect;

MuscleBatch *muscle_batch_new(void)
{
    return calloc(1, sizeof(MuscleBatch));
}

void muscle_batch_free(MuscleBatch *b)
{
    free(b);
}

static int collect(Sampler *s, Model *m, const StageValues *sv)
{
    Collect *c = (Collect *)s;
    if (sv ? model_outputs_from(m, sv) : model_outputs(m))
        return -1;
    double *row = c->out + s->next * c->n_vr;
    for (size_t j = 0; j < c->n_vr; j++) {
        row[j] = m->r[c->vr_out[j]];
        if (!isfinite(row[j])) {
            snprintf(m->message, MODEL_MESSAGE_SIZE, "%s = %g at t = %.17g s", var_info(c->vr_out[j])->name,
                     row[j], m->time);
            return -1;
        }
    }
    return 0;
}

/* Samples at or before the model's time that the integrator's steps did not reach (t = 0, or
 * a sample within rounding after the end of the last step). */
static int flush(Collect *c, Model *m)
{
    for (; c->s.next < c->s.n && c->s.t[c->s.next] <= m->time; c->s.next++)
        if (collect(&c->s, m, NULL))
            return -1;
    return 0;
}

static int fail(MuscleBatch *b, char *message, size_t size, const char *text)
{
    if (message && size)
        snprintf(message, size, "%s", text ? text : b->m.message);
    return -1;
}

static const char *check_arguments(const MuscleBatch *b, const unsigned int *vr, size_t n_set,
                                   const double *step_t, size_t n_steps, const double *len_t,
                                   const double *len_x, size_t n_len, const double *t_out, size_t n_out,
                                   const unsigned int *vr_out, size_t n_vr, double rtol)
{
    if (!b)
        return "no batch handle (muscle_batch_new failed?)";
    for (size_t k = 0; k < n_set; k++)
        if (vr[k] >= FIRST_OUTPUT)
            return "a setting's value reference is not a parameter or an input";
    for (size_t k = 0; k < n_vr; k++)
        if (vr_out[k] >= NUM_VARS)
            return "an output value reference is unknown";
    for (size_t k = 0; k < n_out; k++)
        if (!(t_out[k] >= 0.0 && isfinite(t_out[k])) || (k > 0 && !(t_out[k] > t_out[k - 1])))
            return "sample times must be finite, >= 0 and strictly increasing";
    for (size_t k = 0; k < n_steps; k++)
        if (!(step_t[k] >= 0.0 && isfinite(step_t[k])) || (k > 0 && !(step_t[k] > step_t[k - 1])))
            return "v_ext step times must be finite, >= 0 and strictly increasing";
    for (size_t k = 0; k < n_len; k++)
        if (!(len_t[k] >= 0.0 && isfinite(len_t[k]) && isfinite(len_x[k])) || (k > 0 && !(len_t[k] > len_t[k - 1])))
            return "length knots must be finite, at times >= 0 and strictly increasing";
    if (!(rtol >= 0.0 && rtol <= MODEL_MAX_RTOL))
        return "rtol must be 0 (the default) or in (0, 1e-2]";
    return NULL;
}

/* The table's defaults, the co-simulation ramp of x_in, the tolerance and the settings. */
static void prepare(Model *m, const unsigned int *vr, const double *values, size_t n_set, double rtol)
{
    model_defaults(m);
    m->ramp = 1;
    m->rtol = rtol > 0.0 ? fmax(rtol, MODEL_MIN_RTOL) : MODEL_DEFAULT_RTOL;
    for (size_t k = 0; k < n_set; k++)
        m->r[vr[k]] = values[k];
}

/* The imposed length from knot k on: x_in there, v_in the slope to the next knot (0 after the last). */
static void set_length(Model *m, const double *len_t, const double *len_x, size_t n_len, size_t k)
{
    m->r[VR_x_in] = len_x[k];
    m->r[VR_v_in] = k + 1 < n_len ? (len_x[k + 1] - len_x[k]) / (len_t[k + 1] - len_t[k]) : 0.0;
    m->t_in = m->time;
}

int muscle_batch_run(MuscleBatch *b, const unsigned int *vr, const double *values, size_t n_set,
                     const double *step_t, const double *step_v, size_t n_steps,
                     const double *len_t, const double *len_x, size_t n_len,
                     const double *t_out, size_t n_out, const unsigned int *vr_out, size_t n_vr,
                     double rtol, double *out, char *message, size_t message_size)
{
    const char *bad = check_arguments(b, vr, n_set, step_t, n_steps, len_t, len_x, n_len, t_out, n_out, vr_out,
                                      n_vr, rtol);
    if (bad)
        return fail(b, message, message_size, bad);
    Model *m = &b->m;
    prepare(m, vr, values, n_set, rtol);
    if (n_len > 0 && m->r[VR_mechanics] != 1.0)
        return fail(b, message, message_size, "an imposed length needs mechanics = 1 (the load spring is 0)");
    size_t kl = 0;     /* the next knot; before the first the length is held at its value */
    if (n_len > 0) {
        m->r[VR_x_in] = len_x[0];
        m->r[VR_v_in] = 0.0;
    }
    if (model_check(m) || model_start(m, 0.0) || model_events(m) < 0)
        return fail(b, message, message_size, NULL);
    int charge = 0;
    for (size_t j = 0; j < n_vr; j++)
        charge |= vr_out[j] == VR_q || vr_out[j] == VR_q_d || vr_out[j] == VR_q_c || vr_out[j] == VR_i;
    Collect c = {{t_out, n_out, 0, charge, collect}, vr_out, n_vr, out};
    if (flush(&c, m))                                   /* samples at t = 0 */
        return fail(b, message, message_size, NULL);
    size_t k = 0;
    double t_end = n_out ? t_out[n_out - 1] : 0.0;
    while (m->time < t_end) {
        while (k < n_steps && step_t[k] <= m->time)          /* v_ext from this time on */
            if (stim_set_v_ext(&m->stim, m->r, (m->r[VR_v_ext] = step_v[k++]), m->time))
                return fail(b, message, message_size, "delay history full");
        for (; kl < n_len && len_t[kl] <= m->time; kl++)
            set_length(m, len_t, len_x, n_len, kl);
        double t_next = k < n_steps ? fmin(step_t[k], t_end) : t_end;
        if (kl < n_len)
            t_next = fmin(t_next, len_t[kl]);
        int status = cosim_step(m, t_next, &c.s);
        if (status == COSIM_BUDGET)
            return fail(b, message, message_size, "more than 500,000 internal steps between two v_ext "
                        "steps (an extreme setting?)");
        if (status)
            return fail(b, message, message_size, NULL);
        m->time = t_next;        /* cosim_step may stop within rounding before it */
        if (flush(&c, m))
            return fail(b, message, message_size, NULL);
    }
    return 0;
}

int muscle_batch_begin(MuscleBatch *b, const unsigned int *vr, const double *values, size_t n_set, double rtol,
                       char *message, size_t message_size)
{
    const char *bad = check_arguments(b, vr, n_set, NULL, 0, NULL, NULL, 0, NULL, 0, NULL, 0, rtol);
    if (bad)
        return fail(b, message, message_size, bad);
    Model *m = &b->m;
    b->begun = 0;
    prepare(m, vr, values, n_set, rtol);
    if (model_check(m) || model_start(m, 0.0) || model_events(m) < 0 || model_outputs(m))
        return fail(b, message, message_size, NULL);
    b->begun = 1;
    return 0;
}

/* An input's value, checked against the table's range, applied as the FMU applies it. */
static int set_input(MuscleBatch *b, unsigned int vr, double value, char *message, size_t size)
{
    Model *m = &b->m;
    const VarInfo *v = vr < NUM_VARS ? var_info(vr) : NULL;
    if (!v || v->causality != CAUS_INPUT) {
        snprintf(message, size, "value reference %u is not an input", vr);
        return -1;
    }
    if (!isfinite(value) || !var_in_range(v, value)) {
        char range[64];
        var_range_text(v, range, sizeof range);
        snprintf(message, size, "%s = %g %s; expected %s in %s %s", v->name, value, v->unit, v->name, range, v->unit);
        return -1;
    }
    m->r[vr] = value;
    if (vr == VR_x_in)
        m->t_in = m->time;
    else if (vr == VR_v_ext && stim_set_v_ext(&m->stim, m->r, value, m->time)) {
        snprintf(message, size, "delay history full");
        return -1;
    } else if (vr == VR_frequency)
        stim_reschedule(&m->stim, m->r, m->time);
    return 0;
}

int muscle_batch_advance(MuscleBatch *b, const unsigned int *vr_in, const double *values, size_t n_in, double h,
                         const unsigned int *vr_out, size_t n_vr, double *out, char *message, size_t message_size)
{
    char why[256];
    if (!b || !b->begun)
        return fail(b, message, message_size, "muscle_batch_begin first (or it failed)");
    Model *m = &b->m;
    if (!(h > 0.0 && isfinite(h)))
        return fail(b, message, message_size, "the step h must be finite and > 0");
    for (size_t k = 0; k < n_vr; k++)
        if (vr_out[k] >= NUM_VARS)
            return fail(b, message, message_size, "an output value reference is unknown");
    for (size_t k = 0; k < n_in; k++)
        if (set_input(b, vr_in[k], values[k], why, sizeof why)) {
            b->begun = 0;
            return fail(b, message, message_size, why);
        }
    double t_end = m->time + h;
    int status = cosim_step(m, t_end, NULL);
    if (status == 0) {
        m->time = t_end;
        status = model_outputs(m);
    }
    for (size_t j = 0; status == 0 && j < n_vr; j++)
        out[j] = m->r[vr_out[j]];
    if (status) {
        b->begun = 0;              /* the instance stopped part-way: begin again */
        return fail(b, message, message_size, status == COSIM_BUDGET ? "more than 500,000 internal steps in one "
                    "step (an extreme setting?)" : NULL);
    }
    return 0;
}

double muscle_batch_time(const MuscleBatch *b)
{
    return b ? b->m.time : NAN;
}

int muscle_batch_outputs(const MuscleBatch *b, const unsigned int *vr_out, size_t n_vr, double *out)
{
    if (!b || !b->begun)
        return -1;
    for (size_t j = 0; j < n_vr; j++) {
        if (vr_out[j] >= NUM_VARS)
            return -1;
        out[j] = b->m.r[vr_out[j]];
    }
    return 0;
}
