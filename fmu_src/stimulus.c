/* Pulse generator and delay history (see stimulus.h). */
#include <math.h>

#include "stimulus.h"
#include "variables.h"

/* Events closer than this (relative) to the current time count as due: a host
 * may land one rounding step before a time event it was told about. */
#define TIME_EPS 1e-13
#define V_EXT_RESOLUTION 1e-12

static int due(double t_event, double t)
{
    /* an event at infinity is never due: near DBL_MAX, t + eps rounds to inf (a hang found
     * by the fuzz: an idle train's next onset "due" forever) */
    return isfinite(t_event) && t_event <= t + TIME_EPS * fmax(1.0, fabs(t));
}

static VoltageChange *from_end(Stimulus *s, int k)
{
    return &s->ring[(s->first + s->count - 1 - k) % HISTORY_CAPACITY];
}

/* When the ring is half full, v_ext changes closer than t_0/(capacity/2) to a bucket's
 * start are merged: the bucket's first entry holds the mean voltage up to the last
 * change (so the delayed charge keeps its integral) and its second entry that change. */
static int merge_into_bucket(Stimulus *s, double t, double v, double window)
{
    if (!s->bucket || s->count < 2 || !(t - from_end(s, 1)->t < window))
        return 0;
    VoltageChange *start = from_end(s, 1), *tail = from_end(s, 0);
    s->bucket_integral += tail->v * (t - tail->t);
    start->v = s->bucket_integral / (t - start->t);
    tail->t = t;
    tail->v = v;
    s->merged++;
    return 1;
}

static int push(Stimulus *s, const double *r, double t, double v, int mergeable)
{
    const double window = r[VR_t_0] / (HISTORY_CAPACITY / 2);
    while (s->count > 0 && from_end(s, 0)->t > t) {
        s->count--;    /* the host went back in time (a rejected solver step): forget the future */
        s->bucket = 0;
    }
    if (s->count > 0 && from_end(s, 0)->t == t) {
        from_end(s, 0)->v = v;          /* the same instant: the last value counts */
        return 0;
    }
    if (mergeable && merge_into_bucket(s, t, v, window))
        return 0;
    s->bucket = 0;
    if (mergeable && s->count >= HISTORY_CAPACITY / 2 && t - from_end(s, 0)->t < window) {
        s->bucket = 1;                  /* open a bucket at the last change */
        s->bucket_integral = from_end(s, 0)->v * (t - from_end(s, 0)->t);
    }
    if (s->count == HISTORY_CAPACITY)
        return -1;
    s->ring[(s->first + s->count) % HISTORY_CAPACITY] = (VoltageChange){t, v};
    s->count++;
    return 0;
}

static double pulse_level(const Stimulus *s)
{
    return s->pulse_end > -INFINITY ? s->pulse_amp : 0.0;
}

/* Electrode voltage changed (or may have): record it for the delayed side. */
static int update_voltage(Stimulus *s, const double *r, double t, int mergeable)
{
    double v = pulse_level(s) + s->v_ext;
    if (v == s->v)
        return 0;
    s->v = v;
    return push(s, r, t, v, mergeable);
}

static void fire_onset(Stimulus *s, const double *r)
{
    double t = s->next_onset, f = r[VR_frequency];
    if (f <= 0.0 || !(t < r[VR_train_start] + r[VR_train_duration])) {
        s->next_onset = INFINITY;   /* idle until frequency > 0 or the train moves */
        return;
    }
    s->pulse_amp = r[VR_amplitude];
    s->pulse_end = t + r[VR_pulse_width];
    if (f != s->anchor_f) {         /* frequency is read at each onset */
        s->anchor_t = t;
        s->anchor_f = f;
        s->n = 0.0;
    }
    s->n += 1.0;
    s->next_onset = s->anchor_t + s->n / s->anchor_f;
}

static void delayed_changes(Stimulus *s, const double *r, double t)
{
    while (s->count > 0 && due(s->ring[s->first].t + r[VR_t_0], t)) {
        s->v_d = s->ring[s->first].v;
        s->first = (s->first + 1) % HISTORY_CAPACITY;
        s->count--;
    }
}

void stim_start(Stimulus *s, const double *r, double t)
{
    s->first = s->count = 0;
    s->merged = s->bucket = 0;
    s->bucket_integral = 0.0;
    s->v = s->v_d = 0.0;             /* at rest before the start */
    s->pulse_amp = 0.0;
    s->pulse_end = -INFINITY;
    s->v_ext = r[VR_v_ext];
    s->anchor_f = r[VR_frequency];
    s->anchor_t = r[VR_train_start];
    s->n = 0.0;
    s->next_onset = INFINITY;
    if (s->anchor_f > 0.0) {
        if (t > s->anchor_t)         /* started inside the train: first onset at or after t */
            s->n = ceil((t - s->anchor_t) * s->anchor_f - TIME_EPS);
        s->next_onset = s->anchor_t + s->n / s->anchor_f;
    }
}

int stim_events(Stimulus *s, const double *r, double t)
{
    int status = 0;
    for (;;) {
        if (s->pulse_end > -INFINITY && due(s->pulse_end, t) && !(s->next_onset < s->pulse_end)) {
            s->pulse_end = -INFINITY;
            status |= update_voltage(s, r, t, 0);
        } else if (due(s->next_onset, t)) {
            fire_onset(s, r);
            status |= update_voltage(s, r, t, 0);
        } else {
            break;
        }
    }
    status |= update_voltage(s, r, t, 1);   /* v_ext set before the event */
    delayed_changes(s, r, t);
    return status;
}

double stim_next_event(const Stimulus *s, const double *r, double t)
{
    double next = fmin(s->next_onset, s->pulse_end > t ? s->pulse_end : INFINITY);
    if (s->count > 0)
        next = fmin(next, s->ring[s->first].t + r[VR_t_0]);
    return next;
}

int stim_set_v_ext(Stimulus *s, const double *r, double value, double t)
{
    /* a host interpolating a constant input wobbles by rounding errors; such a
     * change would only add a delayed event, so changes below 1e-12 relative are ignored */
    if (fabs(value - s->v_ext) <= V_EXT_RESOLUTION * fmax(1.0, fabs(value)))
        return 0;
    s->v_ext = value;
    return update_voltage(s, r, t, 1);   /* the delayed side takes it at the next event */
}

void stim_reschedule(Stimulus *s, const double *r, double t)
{
    double f = r[VR_frequency], start = r[VR_train_start];
    if (f <= 0.0)
        return;                      /* read at the next onset */
    if (start > t) {                 /* the train has not begun: it starts at train_start */
        s->anchor_t = start;
        s->anchor_f = f;
        s->n = 0.0;
        s->next_onset = start;
    } else if (s->next_onset == INFINITY && t < start + r[VR_train_duration]) {
        s->anchor_t = t;             /* was idle: resume now */
        s->anchor_f = f;
        s->n = 0.0;
        s->next_onset = t;
    }
}
