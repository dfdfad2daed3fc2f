/* A pulse schedule read from a CSV (plan.csv of `muscle-fmu plan`): a header naming the
 * columns onset_s, width_s and amplitude_V (others are ignored), then one row per pulse.
 * No FMI types. */
#ifndef STIMULATOR_SCHEDULE_H
#define STIMULATOR_SCHEDULE_H

#include <stddef.h>

#define SCHEDULE_MESSAGE_SIZE 512
#define SCHEDULE_MAX_BYTES (64u << 20)    /* a larger file is refused */
#define SCHEDULE_EDGE_TOL 1e-9            /* s: a time this close to an edge is past it */

typedef struct {
    size_t n;
    double *onset, *width, *amplitude;    /* n each, in one block */
    char message[SCHEDULE_MESSAGE_SIZE];
} Schedule;

typedef void *(*ScheduleAlloc)(size_t n, size_t size);

/* Parse `text` (NUL-terminated) into s; rows must be in time order, not overlap, with
 * widths > 0 and |amplitude| <= v_max. 0, or -1 with s->message naming the row and value. */
int schedule_parse(Schedule *s, const char *text, const char *name, double v_max, ScheduleAlloc alloc);
/* The electrode voltage at t: the amplitude of the pulse under way (its onset reached, its
 * end not), else 0; within SCHEDULE_EDGE_TOL of an edge counts as past it. */
double schedule_value(const Schedule *s, double t);

#endif
