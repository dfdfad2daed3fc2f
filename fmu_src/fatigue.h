/* The fatigue extensions' states on a release piece (docs/model.md, sections 4-5): the SR
 * store and the force capacity; the activation's Ca_act (section 7) on the same panels:
 * its closed form there cancels where k_rec nears 1/tau; and the calcium buffer (section 10)
 * on every piece, with or without release. Model core: no FMI types. */
#ifndef MUSCLE_FATIGUE_H
#define MUSCLE_FATIGUE_H

#include "stages.h"

/* Calcium, the store, the force capacity, the activation and the buffer dt after the start of
 * a piece on which the release is on (or, with the buffer on, off), for release coefficient a_c1. */
MUSCLE_INTERNAL void fatigue_release(CaPiece *p, double a_c1, double dt, PieceValues *out);

#endif
