/* The SR store of the fatigue extension on a release piece (docs/model.md, section 4).
 * Model core: no FMI types. */
#ifndef MUSCLE_STORE_H
#define MUSCLE_STORE_H

#include "stages.h"

/* Calcium and the store dt after the start of a piece on which the release is on, for
 * release coefficient a_c1. */
MUSCLE_INTERNAL void store_release(CaPiece *p, double a_c1, double dt, double *ca, double *sr);

#endif
