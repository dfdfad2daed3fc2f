/* Directional derivatives (instance.h): sensitivity = J seed, with J the exact partial
 * derivatives at this instant (model_partials, which are by x_ce at fixed x_in). At one instant
 * the outputs and derivatives depend on the states x_ce_rel, fd and the inputs as
 * fmu/structure.py lists: f, x and der(x_ce_rel) on x_ce_rel, f_load (the load spring) and
 * x_in, v_in (the imposed length), der(x_ce_rel), der(fd) and f_ce on fd too; v and i on
 * v_ext; every other unknown on none of them (charge, calcium and the stores
 * are functions of time between events; amplitude and frequency act at onsets). A derivative by
 * an input is the change a set of that input makes (instance.c, apply_change): at an imposed
 * length, in Continuous-Time Mode the host holds the state x_ce_rel = x_ce - x_in, so x_in moves
 * x_ce with it; everywhere else (a co-simulation communication point, Event Mode) x_ce holds
 * (the damper is continuous) and the state x_ce_rel moves by -dx_in. */
#include <math.h>

#include "instance.h"

static int is_known(unsigned vr)
{
    return vr == VR_x_ce_rel || vr == VR_fd || (vr >= FIRST_INPUT && vr < FIRST_INPUT + NUM_INPUTS);
}

/* d unknown / d known, from the partials by x_ce, f_load, x_in, v_in, fd (columns 0..4); `moves`:
 * whether a set of x_in moves x_ce with it (Continuous-Time Mode at an imposed length). */
static double by_known(const double d[NUM_KNOWNS], unsigned known, int moves)
{
    switch (known) {
    case VR_x_ce_rel: return d[0];
    case VR_f_load: return d[1];
    case VR_x_in: return d[2] + (moves ? d[0] : 0.0);
    case VR_v_in: return d[3];
    case VR_fd: return d[4];
    default: return 0.0;
    }
}

static double partial(const Model *m, const Partials *p, unsigned unknown, unsigned known, int continuous)
{
    int imposed = model_imposed(m), moves = imposed && continuous;
    const double one[NUM_KNOWNS] = {1.0, 0.0, 0.0, 0.0, 0.0};
    switch (unknown) {
    case VR_f: return by_known(p->f, known, moves);
    case VR_x: return by_known(p->x, known, moves);
    case VR_stretch: return !(m->r[VR_k_p0] > 0.0) ? 0.0 : by_known(p->x, known, moves);
    case VR_der_x_ce: return by_known(p->der, known, moves);
    case VR_der_x_ce_rel: return by_known(p->der, known, moves) - (imposed && known == VR_v_in ? 1.0 : 0.0);
    case VR_f_ce: return by_known(p->fce, known, moves);
    case VR_der_fd: return by_known(p->dfd, known, moves);
    case VR_fd: return known == VR_fd ? 1.0 : 0.0;
    case VR_x_ce: return by_known(one, known, moves);
    case VR_x_ce_rel:   /* the state: by x_in it moves only where x_ce holds */
        return known == VR_x_ce_rel ? 1.0 : (known == VR_x_in && imposed && !continuous ? -1.0 : 0.0);
    case VR_v: return known == VR_v_ext ? 1.0 : 0.0;
    case VR_i: return known == VR_v_ext ? 1.0 / m->r[VR_R_in] + 1.0 / m->r[VR_R_ex] : 0.0;
    default: return unknown == known ? 1.0 : 0.0;   /* a known by itself */
    }
}

int inst_directional(Instance *inst, const char *fn, const unsigned int unknowns[], size_t nu,
                     const unsigned int knowns[], size_t nk, const double seed[], double sensitivity[])
{
    if (inst->state == S_INIT)
        return inst_refuse(inst, "%s: in Initialization Mode; the derivatives given are those of the "
                           "continuous-time equations, after %s", fn, inst->host->exit_init);
    if ((nu > 0 && (!unknowns || !sensitivity)) || (nk > 0 && (!knowns || !seed)))
        return inst_refuse(inst, "%s: the value reference, seed and sensitivity arrays must not be NULL", fn);
    for (size_t k = 0; k < nu; k++)
        if (unknowns[k] >= NUM_VARS || var_info(unknowns[k])->causality == CAUS_PARAMETER)
            return inst_refuse(inst, "%s: unknown %u is not an output, state or derivative; expected one of "
                               "value references %d..%d", fn, unknowns[k], FIRST_INPUT, NUM_VARS - 1);
    for (size_t k = 0; k < nk; k++)
        if (knowns[k] >= NUM_VARS || !is_known(knowns[k]))
            return inst_refuse(inst, "%s: known %u is not a state (x_ce_rel %d, fd %d) or an input (%d..%d)", fn,
                               knowns[k], VR_x_ce_rel, VR_fd, FIRST_INPUT, FIRST_INPUT + NUM_INPUTS - 1);
    for (size_t k = 0; k < nk; k++)
        if (!isfinite(seed[k]))
            return inst_refuse(inst, "%s: seed[%u] = %g; expected a finite number", fn, (unsigned)k, seed[k]);
    Partials p;
    Model *m = &inst->m;
    if (model_partials(m, &p)) {
        if (inst->state == S_ERROR)
            return inst_refuse(inst, "%s: %s", fn, m->message);
        return inst_fail(inst, "%s at t = %.17g s: %s", fn, m->time, m->message);
    }
    for (size_t i = 0; i < nu; i++) {
        double sum = 0.0;
        for (size_t k = 0; k < nk; k++)
            sum += partial(m, &p, unknowns[i], knowns[k], inst->state == S_CONTINUOUS) * seed[k];
        sensitivity[i] = sum;
    }
    return ST_OK;
}
