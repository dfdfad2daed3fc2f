/* See fatigue.h. On a release piece, with s the time since its start,
 *     d(s) = d_inf + b e^{-a s},   b = d_0 - d_inf,
 *     sr'  = -(g d + r) sr + r,    Ca' = a_c1 d sr - k Ca - cap buf',    fc' = -(gf d + rf) fc + rf,
 *     Ca_act' = b_act (Ca_lag - Ca_act),   Ca_lag' = b_2 (Ca - Ca_lag),   buf' = kq Ca (1 - buf) - ro buf,
 *     buf2' = kq2 Ca (1 - buf2) - ro2 buf2 (and Ca' loses cap2 buf2' too)
 * (g = k_sr a_c1, r = 1/tau_sr, k = k_rec; gf = k_fc a_c1, rf = 1/tau_fc; b_act = 1/tau_act;
 * b_2 = 1/tau_act2, and Ca_lag is Ca with the second lag off;
 * kq = k_buf/Ca_buf, ro = 1/tau_buf, cap = Ca_buf; the slow buffer's kq2, ro2 and cap2 likewise from
 * k_buf2, Ca_buf2 and tau_buf2). With a buffer on, a piece without
 * release (d = 0) comes here too: its Ca (1 - buf) has no closed form either; with the second
 * lag on as well (its closed form would be a divided difference of three exponentials).
 * The store and the capacity decay as the exponential of an exponential, so there is no
 * closed form: the piece is cut into panels on each of which sr, Ca, fc and Ca_act are
 * Taylor series, summed until the next term is below double rounding. Once b e^{-a s} is
 * negligible the coefficients are constant, and the rest is in closed form (with both the
 * store and the activation on, the panels go on: Ca_act's form would need a third rate; with
 * the buffer or the second lag on they go on too). */
#include <math.h>

#include "fatigue.h"
#include "model.h"

#define PANEL 0.25        /* every rate x panel length <= 1/4: about 13 terms reach 2^-60 */
/* PANEL_TERMS (stages.h) terms at most; (1/4)^24/24! = 4.6e-39 */
#define EPS_TERM 8.673617379884035e-19   /* 2^-60 */
#define TAIL 1e-17        /* |b e^{-a s}| below this times |d_inf|: d is constant */

/* The n-th Taylor coefficient of d * y from those of d (D) and of y (Y). */
static double product(const double *D, const double *Y, int n)
{
    double s = 0.0;
    for (int j = 0; j <= n; j++)
        s += D[j] * Y[n - j];
    return s;
}

static int negligible(double term, double sum)
{
    return fabs(term) <= EPS_TERM * fabs(sum);
}

/* The Taylor series of y = (ca, sr, fc, act, buf, lag) on the panel that starts at s0 with the
 * values y, where b e^{-a s0} = B (d_inf and B are 0 on a piece without release): the
 * coefficients, up to the order at which two successive terms of all five are below 2^-60 of
 * their sums over the whole panel of length h; and those sums, the values at its end, in *end.
 * The series is kept in *ps (one of the piece memory's series): an evaluation inside the same
 * panel sums it again at its offset instead of building it anew. */
static void panel(CaPiece *p, PanelSeries *ps, double a_c1, long n_panel, double s0, double B, double h,
                  const PieceValues *y, PieceValues *end)
{
    double D[PANEL_TERMS], *C = ps->c[0], *S = ps->c[1], *F = ps->c[2], *Q = ps->c[3], *U = ps->c[4];
    double *L = ps->c[5];   /* Ca_lag: calcium itself with the second lag off */
    double *W = ps->c[6];   /* buf2, the slow buffer */
    double term = B;    /* D[n] = B (-a)^n / n! beside d_inf, made as the series needs it */
    D[0] = (p->on ? p->d_inf : 0.0) + B;
    S[0] = y->sr;
    C[0] = y->ca;
    F[0] = y->fc;
    Q[0] = y->act;
    U[0] = y->buf;
    L[0] = p->b2 > 0.0 ? y->lag : y->ca;
    W[0] = y->buf2;
    double sum_s = S[0], sum_c = C[0], sum_f = F[0], sum_q = Q[0], sum_u = U[0], sum_l = L[0], sum_w = W[0];
    double hn = 1.0;
    int small = 0, n = 0;
    for (; n < PANEL_TERMS && small < 2; n++) {
        if (n > 0) {
            term *= -p->a / n;
            D[n] = term;
        }
        /* store off (g = 0): sr stays at 1, only S[0] is non-zero and the product is one term */
        double ds = p->g > 0.0 ? product(D, S, n) : D[n] * S[0];
        S[n + 1] = (-p->g * ds - p->r * S[n] + (n == 0 ? p->r : 0.0)) / (n + 1);
        /* the buffer's binding, the series of kq Ca (1 - buf), less its unbinding */
        double du = p->kq > 0.0 ? p->kq * (C[n] - product(C, U, n)) - p->ro * U[n] : 0.0;
        U[n + 1] = du / (n + 1);
        double dw = p->kq2 > 0.0 ? p->kq2 * (C[n] - product(C, W, n)) - p->ro2 * W[n] : 0.0;
        W[n + 1] = dw / (n + 1);
        C[n + 1] = (a_c1 * ds - p->k * C[n] - p->cap * du - p->cap2 * dw) / (n + 1);
        F[n + 1] = p->gf > 0.0 ? (-p->gf * product(D, F, n) - p->rf * F[n] + (n == 0 ? p->rf : 0.0)) / (n + 1)
                               : 0.0;
        L[n + 1] = p->b2 > 0.0 ? p->b2 * (C[n] - L[n]) / (n + 1) : C[n + 1];
        Q[n + 1] = p->b > 0.0 ? p->b * (L[n] - Q[n]) / (n + 1) : 0.0;
        hn *= h;
        double ts = S[n + 1] * hn, tc = C[n + 1] * hn, tf = F[n + 1] * hn, tq = Q[n + 1] * hn, tu = U[n + 1] * hn;
        double tl = L[n + 1] * hn, tw = W[n + 1] * hn;
        sum_s += ts;
        sum_c += tc;
        sum_f += tf;
        sum_q += tq;
        sum_u += tu;
        sum_l += tl;
        sum_w += tw;
        small = negligible(ts, sum_s) && negligible(tc, sum_c) && negligible(tf, sum_f) && negligible(tq, sum_q)
                    && negligible(tu, sum_u) && negligible(tl, sum_l) && negligible(tw, sum_w) ? small + 1 : 0;
    }
    ps->n = n_panel;
    ps->s0 = s0;
    ps->h = h;
    ps->terms = n;
    *end = *y;
    end->sr = sum_s;
    end->ca = sum_c;
    end->fc = sum_f;
    end->act = sum_q;
    end->buf = sum_u;
    end->lag = sum_l;
    end->buf2 = sum_w;
}

/* The kept series at offset u (0 <= u <= its panel's length) into y: the series of the states
 * that move (calcium, then those whose extension is on; the others stay at their value). */
static void series_at(const CaPiece *p, const PanelSeries *ps, double u, PieceValues *y)
{
    int moves[7] = {1, p->g > 0.0, p->gf > 0.0, p->b > 0.0, p->kq > 0.0, p->b2 > 0.0, p->kq2 > 0.0};
    double sum[7];
    for (int v = 0; v < 7; v++) {
        sum[v] = ps->c[v][0];
        if (!moves[v])
            continue;
        double un = 1.0;
        for (int n = 1; n <= ps->terms; n++) {
            un *= u;
            sum[v] += ps->c[v][n] * un;
        }
    }
    y->ca = sum[0];
    y->sr = sum[1];
    y->fc = sum[2];
    y->act = sum[3];
    y->buf = sum[4];
    y->lag = p->b2 > 0.0 ? sum[5] : sum[0];
    y->buf2 = sum[6];
}

/* y' = -(g d_inf + r) y + r for a time u: y relaxes to r/lambda at rate lambda. */
static double relax(double g, double r, double d_inf, double u, double y)
{
    double lambda = g * d_inf + r, y_inf = r / lambda;
    return y_inf + (y - y_inf) * exp(-lambda * u);
}

/* Constant d = d_inf > 0 for a time u: closed forms. With the store off (sr = 1), calcium is
 * Ca_inf + (Ca - Ca_inf) e^{-k u}, Ca_inf = a_c1 d_inf / k, and Ca_act follows it through
 * one convolution (the caller keeps the panels when both the store and the activation are on). */
static void constant_tail(CaPiece *p, double a_c1, double u, PieceValues *y)
{
    double lambda = p->g * p->d_inf + p->r, s_inf = p->r / lambda, s0 = y->sr, ca0 = y->ca;
    y->ca = ca0 * exp(-p->k * u) + a_c1 * p->d_inf * (s_inf * -expm1(-p->k * u) / p->k
                                                      + (s0 - s_inf) * decay_convolution(p->k, lambda, u));
    y->sr = relax(p->g, p->r, p->d_inf, u, s0);
    if (p->gf > 0.0)
        y->fc = relax(p->gf, p->rf, p->d_inf, u, y->fc);
    if (p->b > 0.0) {
        double ca_inf = a_c1 * p->d_inf / p->k;
        y->act = y->act * exp(-p->b * u) - ca_inf * expm1(-p->b * u)
                 + p->b * (ca0 - ca_inf) * decay_convolution(p->b, p->k, u);
    }
}

/* The fastest rate of the piece's equations without the buffer, which sets the panels'
 * length: the release transient 1/tau (while `transient`), calcium's recovery, the store's and
 * the capacity's drain and the activation. Capped for a host that evaluates past an event it has not handled
 * yet: model_events refuses a faster store, capacity or buffer when it handles it
 * (STORE_MAX_RATE_TAU). */
static double base_rate(const CaPiece *p, int transient)
{
    double d_max = p->on ? fmax(fabs(p->d_0), fabs(p->d_inf)) : 0.0;
    double drain = fmax(p->g * d_max + p->r, p->gf > 0.0 ? p->gf * d_max + p->rf : 0.0);
    double lags = fmax(p->b, p->b2);
    return fmin(fmax(fmax(fmax(transient ? p->a : 0.0, p->k), drain), lags), 2.0 * STORE_MAX_RATE_TAU * p->a);
}

/* With a buffer on, a panel's length from the state at its start: the sum of the buffers'
 * rates bounds their eigenvalues, k + k_buf (1 - buf) + k_buf2 (1 - buf2) for calcium and
 * kq Ca + ro for buf (kq2 Ca + ro2 for buf2), and Ca is bounded by the total calcium
 * Ca + Ca_buf buf + Ca_buf2 buf2, which only the release raises (by at most a_c1 d over the
 * panel). The grid is still fixed: it follows from the piece's start alone. */
static double buffered_length(const CaPiece *p, double a_c1, double h_base, const PieceValues *y)
{
    double grow = p->on ? a_c1 * fmax(fmax(p->d_0, p->d_inf), 0.0) * h_base : 0.0;
    double total = fabs(y->ca) + p->cap * fabs(y->buf) + p->cap2 * fabs(y->buf2) + grow;
    double rate = p->k + p->kq * p->cap + p->kq * total + p->ro;
    if (p->kq2 > 0.0)
        rate += p->kq2 * p->cap2 + p->kq2 * total + p->ro2;
    return PANEL / fmin(fmax(rate, PANEL / h_base), 2.0 * STORE_MAX_RATE_TAU * p->a);
}

static void keep_end(PanelEnd *e, double s, const PieceValues *y)
{
    *e = (PanelEnd){s, y->ca, y->sr, y->fc, y->act, y->buf, y->lag, y->buf2};
}

static double take_end(const PanelEnd *e, PieceValues *y)
{
    y->ca = e->ca;
    y->sr = e->sr;
    y->fc = e->fc;
    y->act = e->act;
    y->buf = e->buf;
    y->lag = e->lag;
    y->buf2 = e->buf2;
    return e->t;
}

/* The number of the first `count` entries of ends[] (entry k at (first + k) % size) whose time is at
 * or before dt: the times increase along the entries. */
static int ends_before(const PanelEnd *ends, long first, int count, int size, double dt)
{
    int lo = 0, hi = count;
    while (lo < hi) {
        int mid = (lo + hi + 1) / 2;
        if (ends[(first + mid - 1) % size].t <= dt) lo = mid; else hi = mid - 1;
    }
    return lo;
}

/* Resume at the latest panel end at or before dt that the piece remembers (its window of the
 * last STORE_CACHE panel ends reached, else its marks over the whole piece): the index of the
 * panel that starts there, with its time in *s0; 0 and 0 when dt is before both (then the walk
 * starts from the piece's start). Every resumed value is the one the walk made: the same numbers. */
static long resume(const CaPiece *p, double dt, PieceValues *y, double *s0)
{
    const PieceMemory *w = p->mem;
    *s0 = 0.0;
    if (!w)
        return 0;
    int lo = ends_before(w->ends, w->first, w->count, STORE_CACHE, dt);
    if (lo > 0) {
        long n = w->first + lo;    /* panels 0 .. n-1 are behind: resume at panel n */
        *s0 = take_end(&w->ends[(n - 1) % STORE_CACHE], y);
        return n;
    }
    int k = ends_before(w->marks, 0, w->mark_count, PIECE_MARKS, dt);
    if (k == 0)
        return 0;
    *s0 = take_end(&w->marks[k - 1], y);
    return w->mark_next[k - 1];
}

/* Panel n has ended at time s with the values y, the furthest the piece has reached: a mark
 * where n + 1 is a multiple of the stride; once the marks are full, every other one goes and
 * the stride doubles (the marks then cover the piece at twice the spacing). */
static void mark(PieceMemory *w, long n, double s, const PieceValues *y)
{
    if ((n + 1) % w->mark_stride != 0)
        return;
    if (w->mark_count == PIECE_MARKS) {
        int kept = 0;
        for (int k = 0; k < PIECE_MARKS; k++)
            if (w->mark_next[k] % (2 * w->mark_stride) == 0) {
                w->mark_next[kept] = w->mark_next[k];
                w->marks[kept++] = w->marks[k];
            }
        w->mark_count = kept;
        w->mark_stride *= 2;
        if ((n + 1) % w->mark_stride != 0)
            return;
    }
    w->mark_next[w->mark_count] = n + 1;
    keep_end(&w->marks[w->mark_count++], s, y);
}

/* Panel n has ended at time s (since the piece's start) with the values y: the window grows,
 * or slides forwards once full, when n is the panel just after it (then the piece has not been
 * this far before, and the marks may take it too). */
static void remember(PieceMemory *w, long n, double s, const PieceValues *y)
{
    if (!w || n != w->first + w->count)
        return;
    keep_end(&w->ends[n % STORE_CACHE], s, y);
    if (w->count < STORE_CACHE)
        w->count++;
    else
        w->first++;
    mark(w, n, s, y);
}

/* The kept series of panel n, or NULL. */
static PanelSeries *kept(PieceMemory *w, long n)
{
    if (!w)
        return NULL;
    for (int k = 0; k < SERIES_KEPT; k++)
        if (w->series[k].n == n)
            return &w->series[k];
    return NULL;
}

/* Where panel n's series is built: the memory's oldest kept one, or *own without a memory. */
static PanelSeries *to_build(PieceMemory *w, PanelSeries *own)
{
    if (!w)
        return own;
    PanelSeries *ps = &w->series[w->next_series];
    w->next_series = (w->next_series + 1) % SERIES_KEPT;
    return ps;
}

void fatigue_release(CaPiece *p, double a_c1, double dt, PieceValues *out)
{
    if (!(p->h_base > 0.0)) {     /* the piece's constants: once */
        p->h_base = PANEL / base_rate(p, p->on);
        p->h_settled = p->kq > 0.0 || p->b2 > 0.0 || p->kq2 > 0.0 ? PANEL / base_rate(p, 0) : p->h_base;
    }
    double b = p->on ? p->d_0 - p->d_inf : 0.0, h_base = p->h_base, h_settled = p->h_settled, s0;
    PieceValues y = {p->ca_a, 0.0, p->sr_a, p->fc_a, 0.0, p->act_a, 0.0, p->buf_a, p->b2 > 0.0 ? p->lag_a : p->ca_a,
                     p->buf2_a};
    int stretched = p->kq > 0.0 || p->b2 > 0.0 || p->kq2 > 0.0;   /* panels that lengthen once the transient is gone */
    int tail_closed = p->on && !(p->b > 0.0 && p->g > 0.0) && !stretched;
    long n = resume(p, dt, &y, &s0);
    PanelSeries own;   /* a panel's series when the piece remembers nothing */
    for (;; n++) {
        if (s0 >= dt)
            break;
        double B = b * exp(-p->a * s0);
        int settled = fabs(B) <= TAIL * fabs(p->d_inf);
        if (tail_closed && settled) {
            constant_tail(p, a_c1, dt - s0, &y);
            break;
        }
        double h = h_base;
        if (stretched) {   /* the buffer's or the second lag's panels: once the transient is negligible,
                            * d is d_inf and the panels need not resolve 1/tau (a held voltage's release) */
            if (settled)
                B = 0.0;
            h = settled ? h_settled : h_base;
            if (p->kq > 0.0 || p->kq2 > 0.0)
                h = buffered_length(p, a_c1, h, &y);
        }
        PieceValues end;
        PanelSeries *ps = kept(p->mem, n);
        int built = ps == NULL;
        if (built) {
            ps = to_build(p->mem, &own);
            panel(p, ps, a_c1, n, s0, B, h, &y, &end);
        }
        if (dt - s0 < ps->h) {            /* dt is inside this panel */
            series_at(p, ps, dt - s0, &y);
            break;
        }
        if (!built)
            series_at(p, ps, ps->h, &end);
        y = end;
        /* without the buffer or the second lag the grid is n h_base exactly, as every evaluation
         * computes it; with them it still follows from the piece's start alone */
        s0 = stretched ? s0 + h : (n + 1) * h_base;
        remember(p->mem, n, s0, &y);
    }
    out->ca = y.ca;
    out->sr = fmin(fmax(y.sr, 0.0), 1.0);
    out->fc = fmin(fmax(y.fc, 0.0), 1.0);
    out->act = y.act;
    out->buf = fmin(fmax(y.buf, 0.0), 1.0);
    out->lag = y.lag;
    out->buf2 = fmin(fmax(y.buf2, 0.0), 1.0);
}
