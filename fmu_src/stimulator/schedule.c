/* See schedule.h. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "schedule.h"

enum { COL_ONSET, COL_WIDTH, COL_AMPLITUDE, N_COLS };
static const char *const COLUMN[N_COLS] = {"onset_s", "width_s", "amplitude_V"};


static int fail(Schedule *s, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(s->message, sizeof s->message, fmt, ap);
    va_end(ap);
    return -1;
}

/* Which column each header field is; 0, or -1 if a needed column is missing. */
static int header(Schedule *s, const char *line, size_t len, int where[N_COLS], const char *name)
{
    int field = 0;
    for (int c = 0; c < N_COLS; c++)
        where[c] = -1;
    for (size_t k = 0; k <= len; field++) {
        size_t end = k;
        while (end < len && line[end] != ',')
            end++;
        size_t a = k, b = end;
        while (a < b && (line[a] == ' ' || line[a] == '"'))
            a++;
        while (b > a && (line[b - 1] == ' ' || line[b - 1] == '"' || line[b - 1] == '\r'))
            b--;
        for (int c = 0; c < N_COLS; c++)
            if (b - a == strlen(COLUMN[c]) && strncmp(line + a, COLUMN[c], b - a) == 0)
                where[c] = field;
        k = end + 1;
    }
    for (int c = 0; c < N_COLS; c++)
        if (where[c] < 0)
            return fail(s, "schedule %s: no column %s in the header; expected onset_s, width_s, amplitude_V",
                        name, COLUMN[c]);
    return 0;
}

static size_t count_rows(const char *text)
{
    size_t n = 0;
    for (const char *p = text; *p; p++)
        if (*p == '\n')
            n++;
    return n + 1;
}

/* The fields of one data row; 0, or -1 where a needed field is not a number. */
static int row_values(const char *line, size_t len, const int where[N_COLS], double out[N_COLS])
{
    int field = 0, found = 0;
    for (size_t k = 0; k <= len; field++) {
        size_t end = k;
        while (end < len && line[end] != ',')
            end++;
        for (int c = 0; c < N_COLS; c++)
            if (where[c] == field) {
                char buf[64];
                size_t m = end - k < sizeof buf - 1 ? end - k : sizeof buf - 1;
                memcpy(buf, line + k, m);
                buf[m] = '\0';
                char *stop;
                out[c] = strtod(buf, &stop);
                while (*stop == ' ' || *stop == '\r')
                    stop++;
                if (stop == buf || *stop != '\0')
                    return -1;
                found++;
            }
        k = end + 1;
    }
    return found == N_COLS ? 0 : -1;
}

static int check_row(Schedule *s, const char *name, size_t row, const double v[N_COLS], double v_max)
{
    unsigned long r = (unsigned long)row;
    if (!(isfinite(v[COL_ONSET]) && v[COL_ONSET] >= 0.0))
        return fail(s, "schedule %s row %lu: onset %g s; expected a finite onset >= 0", name, r, v[COL_ONSET]);
    if (!(isfinite(v[COL_WIDTH]) && v[COL_WIDTH] > 0.0))
        return fail(s, "schedule %s row %lu: width %g s; expected a finite width > 0", name, r, v[COL_WIDTH]);
    if (!(fabs(v[COL_AMPLITUDE]) <= v_max))
        return fail(s, "schedule %s row %lu: amplitude %g V; expected |amplitude| <= %g V (v_max)", name, r,
                    v[COL_AMPLITUDE], v_max);
    if (s->n && !(v[COL_ONSET] >= s->onset[s->n - 1] + s->width[s->n - 1]))
        return fail(s, "schedule %s row %lu: onset %g s before the previous pulse ends (%g s)", name, r,
                    v[COL_ONSET], s->onset[s->n - 1] + s->width[s->n - 1]);
    return 0;
}

int schedule_parse(Schedule *s, const char *text, const char *name, double v_max, ScheduleAlloc alloc)
{
    int where[N_COLS];
    s->n = 0;
    s->onset = s->width = s->amplitude = NULL;
    const char *line = text, *nl = strchr(line, '\n');
    size_t len = nl ? (size_t)(nl - line) : strlen(line);
    if (header(s, line, len, where, name))
        return -1;
    size_t cap = count_rows(text);
    double *block = alloc(3 * cap, sizeof(double));
    if (!block)
        return fail(s, "schedule %s: out of memory for %lu rows", name, (unsigned long)cap);
    s->onset = block;
    s->width = block + cap;
    s->amplitude = block + 2 * cap;
    for (size_t row = 1; nl; row++) {
        line = nl + 1;
        nl = strchr(line, '\n');
        len = nl ? (size_t)(nl - line) : strlen(line);
        size_t blank = 0;
        while (blank < len && (line[blank] == ' ' || line[blank] == '\r'))
            blank++;
        if (blank == len)
            continue;                          /* an empty line (the last one, usually) */
        double v[N_COLS];
        if (row_values(line, len, where, v))
            return fail(s, "schedule %s row %lu: expected numbers in onset_s, width_s, amplitude_V", name,
                        (unsigned long)row);
        if (check_row(s, name, row, v, v_max))
            return -1;
        s->onset[s->n] = v[COL_ONSET];
        s->width[s->n] = v[COL_WIDTH];
        s->amplitude[s->n] = v[COL_AMPLITUDE];
        s->n++;
    }
    return 0;
}

double schedule_value(const Schedule *s, double t)
{
    size_t lo = 0, hi = s->n;                  /* the first pulse whose onset is after t: lo */
    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        if (s->onset[mid] <= t + SCHEDULE_EDGE_TOL)
            lo = mid + 1;
        else
            hi = mid;
    }
    if (lo == 0)
        return 0.0;
    size_t k = lo - 1;
    return t + SCHEDULE_EDGE_TOL < s->onset[k] + s->width[k] ? s->amplitude[k] : 0.0;
}
