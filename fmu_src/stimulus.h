/* Electrode voltage: the internal pulse generator, the external v_ext, and the
 * bounded history that delays the voltage by the dead time t_0.
 * Model core: no FMI types. */
#ifndef MUSCLE_STIMULUS_H
#define MUSCLE_STIMULUS_H

#include "variables.h"

/* Pending delayed voltage changes at most; v_ext changes are merged, keeping the
 * voltage's integral, when more than half of it is used (docs/model.md, "Delay history"). */
#define HISTORY_CAPACITY 16384

typedef struct {
    double t;   /* time of the change */
    double v;   /* electrode voltage from t on */
} VoltageChange;

typedef struct {
    /* pulse generator: the next onset is anchor_t + n / anchor_f */
    double anchor_t, anchor_f, n;
    double next_onset;     /* INFINITY: none scheduled */
    double pulse_end;      /* end of the pulse now on; -INFINITY: none */
    double pulse_amp;      /* amplitude of the pulse now on */
    double v_ext;          /* external voltage now */
    double v;              /* electrode voltage now: pulse + v_ext */
    double v_d;            /* electrode voltage t_0 ago */
    int merged;            /* number of v_ext changes merged so far */
    int bucket;            /* 1: the last two entries are an open merge bucket */
    double bucket_integral; /* integral of v from the bucket's start to its last change */
    /* ring of changes of v still to reach the delayed side (t + t_0 > now) */
    int first, count;
    VoltageChange ring[HISTORY_CAPACITY];
} Stimulus;

/* Parameters the stimulus reads (value references into r[]). */
MUSCLE_INTERNAL void stim_start(Stimulus *s, const double *r, double t);
/* Apply every pulse edge and delayed change due at time t; 0 or -1 (history full). */
MUSCLE_INTERNAL int stim_events(Stimulus *s, const double *r, double t);
/* Earliest pulse edge or delayed change strictly after t. */
MUSCLE_INTERNAL double stim_next_event(const Stimulus *s, const double *r, double t);
/* The host set v_ext at time t; 0 or -1 (history full). */
MUSCLE_INTERNAL int stim_set_v_ext(Stimulus *s, const double *r, double value, double t);
/* A tunable parameter or frequency changed at time t: reschedule onsets. */
MUSCLE_INTERNAL void stim_reschedule(Stimulus *s, const double *r, double t);

#endif
