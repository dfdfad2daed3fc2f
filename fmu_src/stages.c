/* See stages.h; the equations are in docs/model.md, "Closed-form stages". */
#include <math.h>
#include <string.h>

#include "model.h"
#include "stages.h"
#include "fatigue.h"

#define P(name) (m->r[VR_##name])
#define PI 3.14159265358979323846

static double tau(const struct Model *m) { return P(R_in) * P(C); }
static double k_rec(const struct Model *m) { return -log(P(alpha)); }

double decay_convolution(double k, double a, double t)
{
    double x = a - k;
    if (x >= 0.0)
        return exp(-k * t) * (x == 0.0 ? t : -expm1(-x * t) / x);
    return exp(-a * t) * expm1(x * t) / x;
}

void ca_piece_start(const struct Model *m, CaPiece *p, double t, double q_d, double v_d, const PieceValues *c,
                    PieceMemory *mem)
{
    double q_inf = P(C) * v_d;
    double sign = q_d > 0.0 ? 1.0 : q_d < 0.0 ? -1.0 : (q_inf >= 0.0 ? 1.0 : -1.0);
    p->t_a = t;
    p->ca_a = c->ca;
    p->sr_a = c->sr;
    p->fc_a = c->fc;
    p->act_a = c->act;
    p->buf_a = c->buf;
    p->lag_a = c->lag;
    p->buf2_a = c->buf2;
    p->b = P(tau_act) > 0.0 ? 1.0 / P(tau_act) : 0.0;
    p->b2 = P(tau_act2) > 0.0 ? 1.0 / P(tau_act2) : 0.0;
    p->kq = P(k_buf) > 0.0 ? P(k_buf) / P(Ca_buf) : 0.0;
    p->ro = 1.0 / P(tau_buf);
    p->cap = P(Ca_buf);
    p->kq2 = P(k_buf2) > 0.0 ? P(k_buf2) / P(Ca_buf2) : 0.0;
    p->ro2 = 1.0 / P(tau_buf2);
    p->cap2 = P(Ca_buf2);
    p->mem = mem;
    if (mem) {
        mem->first = 0;
        mem->count = 0;
        mem->mark_count = 0;
        mem->mark_stride = 1;
        for (int k = 0; k < SERIES_KEPT; k++)
            mem->series[k].n = -1;
        mem->next_series = 0;
    }
    p->h_base = p->h_settled = 0.0;
    p->g = P(k_sr) * P(a_c1);
    p->r = 1.0 / P(tau_sr);
    p->gf = P(k_fc) * P(a_c1);
    p->rf = 1.0 / P(tau_fc);
    p->k = k_rec(m);
    p->a = 1.0 / tau(m);
    p->d_0 = sign * q_d - P(q_th);
    p->d_inf = sign * q_inf - P(q_th);
    /* at a threshold (within what the charge moves in 1e-9 tau): on if it is rising */
    if (fabs(p->d_0) <= 1e-9 * fabs(p->d_inf - p->d_0))
        p->on = p->d_inf > p->d_0;
    else
        p->on = p->d_0 > 0.0;
}

/* Release off: calcium decays; the store and the capacity refill towards 1 as
 * 1 - (1 - y_a) e^{-dt/tau} (y_a = 1 with their extension off); Ca_act follows calcium,
 * Ca_act_a e^{-b dt} + b Ca_a (e^{-b (dt - s)} * e^{-k s} integrated over the piece). */
static void off_piece(const CaPiece *p, double dt, PieceValues *out)
{
    out->ca = p->ca_a * exp(-p->k * dt);
    if (p->b > 0.0)
        out->act = p->act_a * exp(-p->b * dt) + p->b * p->ca_a * decay_convolution(p->b, p->k, dt);
    out->dca = -p->k * out->ca;
    out->sr = p->g > 0.0 ? p->sr_a - (1.0 - p->sr_a) * expm1(-p->r * dt) : p->sr_a;
    out->fc = p->gf > 0.0 ? p->fc_a - (1.0 - p->fc_a) * expm1(-p->rf * dt) : p->fc_a;
    out->dfc = p->gf > 0.0 ? p->rf * (1.0 - out->fc) : 0.0;
}

/* Release on, the fatigue extensions off: calcium in closed form. */
static void release_piece(const struct Model *m, const CaPiece *p, double dt, PieceValues *out)
{
    double a = p->a, k = p->k, b = p->d_0 - p->d_inf, x = a - k;
    double em_k = expm1(-k * dt), e_k = 1.0 + em_k;
    double conv, e_a;          /* the integral of e^{-k(dt - s)} e^{-a s}, and e^{-a dt} */
    if (x >= 0.0) {
        double em_x = expm1(-x * dt);
        conv = e_k * (x == 0.0 ? dt : -em_x / x);
        e_a = e_k * (1.0 + em_x);
    } else {
        conv = decay_convolution(k, a, dt);
        e_a = exp(-a * dt);
    }
    double c = p->ca_a * e_k + P(a_c1) * (p->d_inf * (-em_k / k) + b * conv);
    out->ca = c;
    out->dca = P(a_c1) * (p->d_inf + b * e_a) - k * c;
    out->sr = p->sr_a;   /* 1: the extensions are off */
    out->fc = p->fc_a;
    out->dfc = 0.0;
}

static void extended_release(const struct Model *m, CaPiece *p, double dt, PieceValues *out)
{
    fatigue_release(p, P(a_c1), dt, out);
    double d = p->d_inf + (p->d_0 - p->d_inf) * exp(-p->a * dt);
    out->dca = P(a_c1) * d * out->sr - p->k * out->ca;
    out->dfc = p->gf > 0.0 ? -p->gf * d * out->fc + p->rf * (1.0 - out->fc) : 0.0;
}

/* A buffer or the second lag on a piece without release: no closed form (a buffer binds
 * calcium as Ca (1 - buf); two lags of calcium's decay are a second divided difference of
 * three exponentials, which cancels where their rates near each other), so the store's Taylor
 * panels carry the piece with the release set to 0. */
static void buffered_off(const struct Model *m, CaPiece *p, double dt, PieceValues *out)
{
    fatigue_release(p, P(a_c1), dt, out);
    out->dca = -p->k * out->ca;
    out->dfc = p->gf > 0.0 ? p->rf * (1.0 - out->fc) : 0.0;
}

void ca_piece_eval(const struct Model *m, CaPiece *p, double t, PieceValues *out)
{
    double dt = t - p->t_a > 0.0 ? t - p->t_a : 0.0;   /* fmax is a library call: every RHS comes here */
    int panels = p->kq > 0.0 || p->b2 > 0.0 || p->kq2 > 0.0;   /* on every piece */
    if (!p->on && panels)
        buffered_off(m, p, dt, out);
    else if (!p->on)
        off_piece(p, dt, out);
    else if (!(p->g > 0.0 || p->gf > 0.0 || p->b > 0.0 || panels))
        release_piece(m, p, dt, out);
    else
        extended_release(m, p, dt, out);
    if (p->kq > 0.0) {   /* calcium loses what the buffer binds: dCa/dt -= Ca_buf dbuf/dt */
        out->dca -= p->cap * (p->kq * out->ca * (1.0 - out->buf) - p->ro * out->buf);
    } else {
        out->buf = 0.0;
    }
    if (p->kq2 > 0.0)    /* and what the slow buffer binds */
        out->dca -= p->cap2 * (p->kq2 * out->ca * (1.0 - out->buf2) - p->ro2 * out->buf2);
    else
        out->buf2 = 0.0;
    if (!(p->b2 > 0.0))   /* one lag (or none): Ca_act follows calcium itself */
        out->lag = out->ca;
    if (p->b > 0.0) {
        out->dact = p->b * (out->lag - out->act);
    } else {   /* off: eq. (8) reads calcium itself */
        out->act = out->ca;
        out->dact = out->dca;
    }
}

/* The sigmoid zeta_q of eq. (5) smooths the switch over |d| ~ 1/s_q. With d crossing 0 at
 * speed A/tau (A = |C v_d - q_th|, the distance to the asymptote), the integral of
 * a_c1 d (zeta_q - H(d)) dt is -a_c1 tau/A (pi^2/(6 s^2) + 7 pi^4/(60 s^4 A^2) + ...).
 * A is floored at 40/s_q: an asymptote inside the sigmoid's width is not a crossing
 * this expansion describes (docs/model.md). The result is the calcium the sigmoid releases
 * less than a sharp switch, applied as a jump at the crossing. */
static double crossing_correction(const struct Model *m, double v_d)
{
    double s = P(s_q), A = fmax(fabs(fabs(P(C) * v_d) - P(q_th)), 40.0 / s), sA = s * A;
    return -P(a_c1) * tau(m) * PI * PI / (6.0 * s * sA) * (1.0 + 0.7 * PI * PI / (sA * sA));
}

static const VoltageChange *change(const Stimulus *s, int k)
{
    return &s->ring[(s->first + k) % HISTORY_CAPACITY];
}

/* First pending change at or after time t (binary search: the ring is in time order). */
static int first_at_or_after(const Stimulus *s, double t)
{
    int lo = 0, hi = s->count;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (change(s, mid)->t < t) lo = mid + 1; else hi = mid;
    }
    return lo;
}

static double charge_at(const struct Model *m, double t)
{
    const Stimulus *s = &m->stim;
    double t_a = m->st.t_q, q = m->st.q, v = m->st.v_q;
    for (int k = first_at_or_after(s, t_a); k < s->count && change(s, k)->t < t; k++) {
        q = model_charge_after(m, q, v, change(s, k)->t - t_a);
        t_a = change(s, k)->t;
        v = change(s, k)->v;
    }
    return model_charge_after(m, q, v, t - t_a);
}

/* The piece that starts at the anchor, kept in the model while the anchor stays: a Model
 * Exchange host evaluates at many times between two events, and with the panels on (the
 * buffer's rest between trains) each evaluation continues from the panels the last one
 * reached instead of walking them again from the anchor. The same numbers either way: the
 * panels' grid follows from the piece's start alone. */
static CaPiece *anchor_piece(struct Model *m)
{
    if (!(m->piece_valid && memcmp(&m->piece_anchor, &m->st, sizeof m->st) == 0)) {
        PieceValues at = stages_anchor_values(m);
        ca_piece_start(m, &m->piece, m->st.t_d, m->st.q_d, m->st.v_d, &at, &m->piece_memory);
        m->piece_anchor = m->st;
        m->piece_valid = 1;
    }
    m->piece.mem = &m->piece_memory;   /* a state copied in (FMU state) points at its own copy's */
    return &m->piece;
}

/* Delayed charge and calcium from t_a to t_b under constant v_d, through every crossing; from
 * the anchor (`from_anchor`) the first piece is the model's kept one. */
static void advance(struct Model *m, double v_d, double t_b, double *t_a, StageValues *x, int from_anchor)
{
    double slack = 1e-13 * fmax(1.0, fabs(t_b));   /* a crossing at t_b within rounding is passed */
    for (;; from_anchor = 0) {
        CaPiece local, *p = &local;
        if (from_anchor)
            p = anchor_piece(m);
        else
            ca_piece_start(m, p, *t_a, x->q_d, v_d, &x->c, NULL);   /* evaluated once */
        double tc = model_threshold_time(m, x->q_d, v_d, INFINITY);
        /* tc finite: near DBL_MAX, t_b + slack rounds to inf, and "no crossing" must stay one */
        int cross = isfinite(tc) && *t_a + tc <= t_b + slack;
        double t_e = cross ? fmin(*t_a + tc, t_b) : t_b;
        ca_piece_eval(m, p, t_e, &x->c);
        x->q_d = model_charge_after(m, x->q_d, v_d, t_e - *t_a);
        *t_a = t_e;
        if (!cross)
            return;
        x->q_d = copysign(P(q_th), x->q_d);   /* exactly on the level: not found again */
        double dca = crossing_correction(m, v_d);
        x->c.ca += dca * x->c.sr;
        /* the store's depletion sees only the d > 0 half of the window: half the deficit;
         * the capacity's, driven by the same release, likewise */
        x->c.sr = fmin(1.0, x->c.sr * (1.0 - 0.5 * P(k_sr) * dca));
        if (P(k_fc) > 0.0)
            x->c.fc = fmin(1.0, x->c.fc * (1.0 - 0.5 * P(k_fc) * dca));
        x->crossings++;
    }
}

void stages_at(struct Model *m, double t, StageValues *out)
{
    const Stimulus *s = &m->stim;
    double t_a = m->st.t_d, v_d = m->st.v_d, t_0 = P(t_0);
    int k = 0;
    out->q_d = m->st.q_d;
    out->c = stages_anchor_values(m);
    out->crossings = 0;
    /* pending changes reach the delayed side in order; the anchor has applied all before t_d */
    for (; k < s->count && change(s, k)->t + t_0 < t; k++) {
        advance(m, v_d, change(s, k)->t + t_0, &t_a, out, k == 0);
        v_d = change(s, k)->v;
    }
    advance(m, v_d, t, &t_a, out, k == 0);
    out->q = charge_at(m, t);
}

int stages_anchor(struct Model *m, double t)
{
    StageValues x;
    stages_at(m, t, &x);
    m->st.t_q = m->st.t_d = t;
    m->st.q = x.q;
    m->st.q_d = x.q_d;
    m->st.ca = x.c.ca;
    m->st.sr = x.c.sr;
    m->st.fc = x.c.fc;
    m->st.act = x.c.act;
    m->st.buf = x.c.buf;
    m->st.lag = x.c.lag;
    m->st.buf2 = x.c.buf2;
    return x.crossings;
}

void stages_set_voltages(struct Model *m)
{
    m->st.v_q = m->stim.v;
    m->st.v_d = m->stim.v_d;
}

PieceValues stages_anchor_values(const struct Model *m)
{
    return (PieceValues){m->st.ca, 0.0, m->st.sr, m->st.fc, 0.0, m->st.act, 0.0, m->st.buf, m->st.lag, m->st.buf2};
}

double stages_next_crossing(const struct Model *m)
{
    return m->st.t_d + model_threshold_time(m, m->st.q_d, m->st.v_d, INFINITY);
}
