"""A start the model can run: where the scales read from the data contradict each other, the
start is repaired and a note says how, instead of refusing the trials.

The one contradiction the scales can make is the viscosity's (eq. 13): scales.py sets c_0 from
the twitch's time constant, a_mc1 from c_0 and f_max, and a_c2 from the twitch/tetanus ratio,
each on its own, and a large a_c2 makes the resting f_ce(0) so negative that
c = a_mc1 f_ce(0) + c_0 is no longer positive (GMe1's QR + ISOM: c_0 = 6150 N.s/m against
|a_mc1 f_ce(0)| = 50248). The load spring's monotonicity bound with a_mc2 > 0
(c_0 > a_mc1 f_max e^-2) is the other; at an imposed length eq. (13) is explicit and that
bound does not apply (params.check). A value the user gave (--set) is never moved: where only
such values remain, the error names them, since only the user can change them.
"""
from __future__ import annotations

import math

from muscle_fmu.model import equations as eq
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.params import resolve
from muscle_fmu.model.variables import defaults

MARGIN = 0.5      # a repaired start keeps |a_mc1 f_ce| at half of c_0: well inside, not on the edge


def viscosity_need(p: dict) -> float:
    """The largest |a_mc1 f_ce| the viscosity's bounds allow per unit a_mc1 (N): |f_ce(0)|
    (c > 0 at rest), and on the load spring with a_mc2 > 0 also f_max e^-2 (monotonic)."""
    need = max(-eq.f_ce(0.0, p), 0.0)
    if p["a_mc2"] > 0.0 and not eq.imposed(p):
        need = max(need, p["f_max"] * math.exp(-2.0))
    return need


def consistent(params: dict, movable: set[str], notes: list[str]) -> dict:
    """`params` resolved; where only the viscosity's bounds refuse them, a_mc1 (or else c_0)
    moved inside them when it is free to move, with a note. Other errors pass unchanged."""
    try:
        return resolve(params)
    except ModelError as e:
        if "viscosity" not in str(e):
            raise
        refused = e
    p = dict(params)
    loose = resolve_loose(p)
    need = viscosity_need(loose)
    if need <= 0.0:
        raise refused
    if "a_mc1" in movable:
        new = MARGIN * p["c_0"] / need
        notes.append(f"start repaired: a_mc1 {p['a_mc1']:.4g} -> {new:.4g} s/m, so that the viscosity "
                     f"c = a_mc1*f_ce + c_0 stays positive at rest (c_0 = {p['c_0']:.4g} N.s/m, "
                     f"f_ce(0) = {eq.f_ce(0.0, loose):.4g} N from the data's a_c2 and f_max)")
        p["a_mc1"] = new
    elif "c_0" in movable:
        new = p["a_mc1"] * need / MARGIN
        notes.append(f"start repaired: c_0 {p['c_0']:.4g} -> {new:.4g} N.s/m, so that the viscosity "
                     f"c = a_mc1*f_ce + c_0 stays positive at rest (a_mc1 = {p['a_mc1']:.4g} s/m held)")
        p["c_0"] = new
    else:
        raise ModelError(f"the held a_mc1 = {p['a_mc1']:g} and c_0 = {p['c_0']:g} (--set) make the viscosity "
                         f"non-positive for this muscle's start ({refused}); fit one of them "
                         "(--fit ...,a_mc1) or give values with c_0 > |a_mc1 f_ce(0)|") from None
    return resolve(p)


def resolve_loose(p: dict) -> dict:
    """The table's defaults under `p`, unchecked (to evaluate f_ce of a refused set)."""
    return {**defaults(), **{k: float(v) for k, v in p.items()}}
