/* The electrical and calcium stages in closed form between events (docs/model.md,
 * "Closed-form stages"): the charge, the delayed charge and calcium at any time,
 * from an anchor and the pending voltage changes of the delay history, so a host
 * integrates only the mechanics. Model core: no FMI types. */
#ifndef MUSCLE_STAGES_H
#define MUSCLE_STAGES_H

#include "variables.h"

/* Values at the last event; everything later follows from them in closed form. */
typedef struct {
    double t_q, q, v_q;         /* input side: charge at t_q, electrode voltage from t_q on */
    double t_d, q_d, v_d, ca;   /* delayed side: delayed charge and calcium at t_d,
                                   delayed voltage from t_d on */
    double sr;                  /* the SR store at t_d (fatigue extension; 1 when it is off) */
    double fc;                  /* the force capacity at t_d (1 when it is off) */
    double act;                 /* calcium at the contractile sites at t_d (activation; Ca when off) */
    double buf;                 /* the calcium buffer's bound fraction at t_d (0 when it is off) */
    double lag;                 /* the activation's second lag at t_d (Ca when tau_act2 is off) */
    double buf2;                /* the slow buffer's bound fraction at t_d (0 when it is off) */
} Stages;

#define STORE_CACHE 512  /* the latest panel ends of a piece remembered (fatigue.c) */
#define PIECE_MARKS 256  /* panel ends kept over a whole piece, at a stride that doubles (fatigue.c) */

/* The stages' values at one time of a piece. */
typedef struct {
    double ca, dca;             /* calcium and dCa/dt */
    double sr;                  /* the SR store */
    double fc, dfc;             /* the force capacity and dfc/dt */
    double act, dact;           /* the calcium eq. (8) reads and its rate: Ca_act, or Ca when off */
    double buf;                 /* the calcium buffer's bound fraction (0 when it is off) */
    double lag;                 /* Ca_lag, which Ca_act follows: tau_act2's lag of Ca, or Ca when off */
    double buf2;                /* the slow buffer's bound fraction (0 when it is off) */
} PieceValues;

/* A panel's end on a piece: its time since the piece's start and the stages' values there. */
typedef struct {
    double t, ca, sr, fc, act, buf, lag, buf2;
} PanelEnd;

#define PANEL_TERMS 24   /* the Taylor series' highest order on a panel (fatigue.c) */
#define SERIES_KEPT 4    /* panels whose series a piece keeps */

/* One panel's Taylor coefficients of Ca, sr, fc, Ca_act, buf, Ca_lag and buf2 (in that order), kept so that
 * evaluations inside the same panel (a host's integrator makes several) only sum them. */
typedef struct {
    long n;            /* the panel's index on its piece (-1: none kept) */
    double s0, h;      /* its start since the piece's start, and its length */
    int terms;         /* the coefficients 0 .. terms are set */
    double c[7][PANEL_TERMS + 1];
} PanelSeries;

/* What a piece remembers of its walk over the panels (fatigue.c). */
typedef struct PieceMemory {
    /* fatigue or activation on a release piece, or a buffer or the second lag on any piece: the
     * end time since t_a and Ca, sr, fc, Ca_act, buf, Ca_lag and buf2 at the ends of the panels first .. first + count - 1
     * (entry n % STORE_CACHE), so an evaluation continues from the last one before it (the same
     * numbers as recomputing). The window slides forwards with the evaluations, which a host's
     * integrator makes in nearly increasing time. */
    long first;
    int count;
    PanelEnd ends[STORE_CACHE];
    /* Marks: the ends of every mark_stride-th panel since the piece's start (panel mark_next[k] - 1
     * ends at marks[k]), so an evaluation before the window (a rejected step, a host's Jacobian, the
     * samples after a long step) walks at most mark_stride panels, not the piece from its start. Once
     * PIECE_MARKS are kept, every other one is dropped and the stride doubles. */
    long mark_next[PIECE_MARKS];
    PanelEnd marks[PIECE_MARKS];
    long mark_stride;
    int mark_count;
    PanelSeries series[SERIES_KEPT];   /* the last panels built (a sample or a retried step */
    int next_series;                   /* goes back into an earlier one); the next to replace */
} PieceMemory;

/* Calcium, the SR store, the force capacity, the activation (one or two lags) and the calcium buffer on one
 * piece of constant delayed voltage, with the release on or off throughout.
 * d = |q_d| - q_th = d_inf + (d_0 - d_inf) exp(-(t - t_a)/tau) while on. */
typedef struct {
    double t_a, ca_a, sr_a, fc_a, act_a, buf_a, lag_a, buf2_a, d_inf, d_0;
    double k, a;         /* k_rec = -ln(alpha) and 1/tau, computed once per piece */
    double g, r;         /* the store: k_sr a_c1 (0: off) and 1/tau_sr */
    double gf, rf;       /* the force capacity: k_fc a_c1 (0: off) and 1/tau_fc */
    double b;            /* the activation: 1/tau_act (0: off) */
    double b2;           /* its second lag: 1/tau_act2 (0: off; then Ca_lag is Ca) */
    double kq, ro, cap;  /* the buffer: k_buf/Ca_buf (0: off), 1/tau_buf and Ca_buf */
    double kq2, ro2, cap2;   /* the slow buffer: k_buf2/Ca_buf2 (0: off), 1/tau_buf2 and Ca_buf2 */
    double h_base, h_settled;   /* the panels' length without the buffer, and once the release's
                                 * transient is negligible (0 until the first evaluation) */
    int on;
    /* What the walk over the panels remembers (fatigue.c), or NULL: a piece evaluated once (one
     * after a crossing inside a call) remembers nothing, with the same numbers. Not on the
     * piece itself, so that a piece is small on the stack: the memory of the pieces a host
     * returns to is the model's (a host's thread may have a small stack). */
    struct PieceMemory *mem;
} CaPiece;


typedef struct {
    double q, q_d;
    PieceValues c;
    int crossings;              /* threshold crossings passed since the anchor */
} StageValues;

struct Model;

/* A piece from time t, delayed charge q_d and delayed voltage v_d, with the values c at t; it
 * remembers its walk in mem (emptied here), or nothing with mem NULL. */
MUSCLE_INTERNAL void ca_piece_start(const struct Model *m, CaPiece *p, double t, double q_d, double v_d,
                                    const PieceValues *c, PieceMemory *mem);
/* The values at time t of the piece; may extend the piece's panel cache. */
MUSCLE_INTERNAL void ca_piece_eval(const struct Model *m, CaPiece *p, double t, PieceValues *out);
/* The integral of e^{-k (t - s)} e^{-a s} over s in [0, t], without overflow or cancellation. */
MUSCLE_INTERNAL double decay_convolution(double k, double a, double t);

/* Values at time t (>= the anchor): walks the pending voltage changes and crossings; the
 * piece from the anchor is kept in the model (its panels, for the next evaluation). */
MUSCLE_INTERNAL void stages_at(struct Model *m, double t, StageValues *out);
/* Move the anchor to time t; returns the number of crossings passed. The voltages are
 * set afterwards, by stages_set_voltages, once the stimulus has applied its events at t. */
MUSCLE_INTERNAL int stages_anchor(struct Model *m, double t);
MUSCLE_INTERNAL void stages_set_voltages(struct Model *m);
/* The anchor's calcium, store, capacity, activation and buffer, as a piece starts from them (rates 0). */
MUSCLE_INTERNAL PieceValues stages_anchor_values(const struct Model *m);
/* Next threshold crossing after the anchor under the anchor's delayed voltage, or INFINITY. */
MUSCLE_INTERNAL double stages_next_crossing(const struct Model *m);

#endif
