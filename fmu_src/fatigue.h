/* The fatigue extensions' states on a release piece (docs/model.md, sections 4-5): the SR
 * store and the force capacity. Model core: no FMI types. */
#ifndef MUSCLE_FATIGUE_H
#define MUSCLE_FATIGUE_H

#include "stages.h"

/* Calcium, the store and the force capacity dt after the start of a piece on which the
 * release is on, for release coefficient a_c1. */
MUSCLE_INTERNAL void fatigue_release(CaPiece *p, double a_c1, double dt, double *ca, double *sr, double *fc);

#endif
