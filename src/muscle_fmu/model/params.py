"""Complete, checked parameter sets: table defaults + overrides, every range enforced."""
from __future__ import annotations

import math

from muscle_fmu.model import equations as eq
from muscle_fmu.model.variables import BY_NAME, SETTABLE, defaults
from muscle_fmu.model.equations import ModelError

__all__ = ["ModelError", "resolve", "check", "check_values", "parse_number"]


def parse_number(text: str, where: str) -> float:
    """A finite number from text, or an error naming where it came from."""
    try:
        x = float(text)
    except ValueError:
        raise ModelError(f"{where}: '{text}' is not a number") from None
    if not math.isfinite(x):
        raise ModelError(f"{where}: {text} is not a finite number")
    return x


def resolve(overrides: dict | None = None) -> dict[str, float]:
    """Defaults of the table with `overrides` applied; raises ModelError on bad input."""
    p = defaults()
    for name, value in (overrides or {}).items():
        if name not in BY_NAME or name not in SETTABLE:
            raise ModelError(f"unknown parameter '{name}'; settable names: {', '.join(SETTABLE)}")
        try:
            p[name] = float(value)
        except (TypeError, ValueError):
            raise ModelError(f"parameter '{name}' = {value!r} is not a number") from None
    check(p)
    return p


def check_values(p: dict[str, float]) -> None:
    """Each value on its own: finite and within its variable's range."""
    for name, value in p.items():
        var = BY_NAME[name]
        if not math.isfinite(value):
            raise ModelError(f"{name} = {value} is not finite; expected a number in {var.range_text()} {var.unit}")
        if not var.in_range(value):
            raise ModelError(f"{name} = {value:g} {var.unit} is outside its range {var.range_text()}")


def check(p: dict[str, float]) -> None:
    check_values({name: p[name] for name in SETTABLE})
    if p["frequency"] > 0.0 and not p["pulse_width"] < 1.0 / p["frequency"]:
        raise ModelError(f"pulse_width = {p['pulse_width']:g} s must be shorter than the pulse "
                         f"period 1/frequency = {1.0 / p['frequency']:g} s")
    if p["mechanics"] not in (0.0, 1.0):
        raise ModelError(f"mechanics = {p['mechanics']:g}; expected 0 (the load spring) or 1 (the imposed length)")
    if p["a_cl"] != 0.0 and p["a_c2"] > p["s_Ca"]:
        raise ModelError(f"a_c2 = {p['a_c2']:g} L/mol with a_cl = {p['a_cl']:g} 1/m: the length-dependent "
                         f"threshold needs a_c2 <= s_Ca = {p['s_Ca']:g} L/mol, or eq. (8) overflows at short lengths")
    if (p["a_c2"] - p["s_Ca"]) * p["Ca_th"] > 700.0:
        raise ModelError(f"(a_c2 - s_Ca)*Ca_th = {(p['a_c2'] - p['s_Ca']) * p['Ca_th']:g} overflows "
                         "eq. (8) at rest; expected <= 700")
    fce0 = eq.f_ce(0.0, p)
    eq.k_s(fce0, p)
    if p["a_mc2"] > 0.0 and not eq.imposed(p):   # imposed, eq. (13) is explicit: c > 0 is enough
        eq.check_viscosity(p["a_mc1"] * p["f_max"], 0.0, eq.viscosity_floor(p["f_max"], p))
    eq.check_viscosity(p["a_mc1"] * fce0, 0.0, eq.viscosity_floor(fce0, p))
