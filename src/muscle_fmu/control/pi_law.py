"""The PI force law of the controller FMUs, in plain Python: no FMI, no muscle_fmu import,
so it ships inside an FMU beside the script that wraps it (controller_fmu.py for FMI 2.0
with pythonfmu, controller_fmu3.py for FMI 3.0 with pythonfmu3), and every variable's
name, start, unit and description is defined here once (DEFAULTS)."""
from __future__ import annotations

import math
from xml.etree.ElementTree import Element, SubElement

PROFILES = {0: "step", 1: "ramp", 2: "sine", 3: "table"}


def parse_table(text: str) -> list[tuple[float, float]]:
    """'t1:f1,t2:f2,...' with increasing times -> [(t, f)]; '' -> []."""
    points = []
    for item in filter(None, (s.strip() for s in text.split(","))):
        t, sep, f = item.partition(":")
        try:
            points.append((float(t), float(f)))
        except ValueError:
            raise ValueError(f"table: '{item}' is not TIME:FORCE") from None
        if not sep or not all(math.isfinite(v) for v in points[-1]):
            raise ValueError(f"table: '{item}' is not TIME:FORCE")
        if len(points) > 1 and not points[-1][0] > points[-2][0]:
            raise ValueError(f"table: times must increase ('{item}')")
    return points


class PIForce:
    """The control law, one step at a time (used by the FMU below and by tests)."""

    def __init__(self, p: dict):
        self.p = p
        self.table = parse_table(p.get("table", ""))
        self.integral = 0.0
        self.u = 0.0
        self.started = False

    def target(self, t: float) -> float:
        p = self.p
        kind = PROFILES[int(p["profile"])]
        t0, level = p["target_time"], p["target_level"]
        if kind == "table":
            if not self.table or t < self.table[0][0]:
                return 0.0
            for (ta, fa), (tb, fb) in zip(self.table, self.table[1:]):
                if t < tb:
                    return fa + (fb - fa) * (t - ta) / (tb - ta)
            return self.table[-1][1]
        if t < t0:
            return 0.0
        if kind == "step":
            return level
        if kind == "ramp":
            return level * min(1.0, (t - t0) / p["ramp_duration"])
        return level + p["sine_amplitude"] * math.sin(2.0 * math.pi * p["sine_frequency"] * (t - t0))

    def peak_target(self) -> float:
        p, kind = self.p, PROFILES[int(self.p["profile"])]
        if kind == "table":
            return max((f for _, f in self.table), default=0.0)
        return p["target_level"] + (abs(p["sine_amplitude"]) if kind == "sine" else 0.0)

    def step(self, t: float, h: float, f: float) -> float:
        """The amplitude to hold over [t, t + h], from the force measured at t."""
        p, r = self.p, self.target(t)
        if r <= 0.0 and not self.started:
            self.u = 0.0
            return self.u
        self.started = True
        e = r - f
        u = p["u_bias"] + p["kp"] * e + self.integral
        saturated = (u >= p["u_max"] and e > 0.0) or (u <= p["u_min"] and e < 0.0)
        if not saturated:
            self.integral += p["ki"] * e * h
        self.u = min(max(p["u_bias"] + p["kp"] * e + self.integral, p["u_min"]), p["u_max"])
        return self.u


DEFAULTS = {   # name: (start, unit, description)
    "profile": (0, "", "target: 0 step, 1 ramp, 2 sine, 3 table"),
    "target_level": (0.35, "N", "step level; ramp end level; sine mean"),
    "target_time": (0.1, "s", "step time; ramp and sine start"),
    "ramp_duration": (0.5, "s", "ramp from 0 to target_level"),
    "sine_amplitude": (0.1, "N", "sine amplitude about target_level"),
    "sine_frequency": (1.0, "Hz", "sine frequency"),
    "kp": (0.5, "V/N", "proportional gain"),
    "ki": (8.0, "V/(N.s)", "integral gain"),
    "u_bias": (3.38, "V", "output at zero error and zero integral: the threshold voltage of 0.4 ms pulses"),
    "u_min": (3.3, "V", "lower output limit (just below the threshold of 0.4 ms pulses, 3.38 V)"),
    "u_max": (4.5, "V", "upper output limit (at 50 Hz the default muscle gives 0.69 N there, 98 % of f_max)"),
    "f_reach": (0.69, "N", "the force the muscle gives at u_max: a higher target is warned of as out of reach"),
}


TABLE = "profile 3: TIME:FORCE,TIME:FORCE,... (s:N), linear between"   # the string parameter
INPUT = ("f_measured", "N", "measured muscle force")
OUTPUTS = (("amplitude", "V", "pulse amplitude for the muscle (read at each onset)"),
           ("target", "N", "the target force now"))

# SI base-unit exponents of the units used here (modelDescription's UnitDefinitions)
UNITS = {"N": {"kg": 1, "m": 1, "s": -2}, "V": {"kg": 1, "m": 2, "s": -3, "A": -1}, "s": {"s": 1},
         "Hz": {"s": -1}, "V/N": {"m": 1, "s": -1, "A": -1}, "V/(N.s)": {"m": 1, "s": -2, "A": -1}}



def check(p: dict) -> list[str]:
    """What is wrong with a parameter set, each naming the parameter and what was expected."""
    out = []
    if int(p["profile"]) not in PROFILES:
        out.append(f"profile = {p['profile']}; expected 0 (step), 1 (ramp), 2 (sine) or 3 (table)")
    for name in ("kp", "ki"):
        if not (p[name] >= 0.0 and math.isfinite(p[name])):
            out.append(f"{name} = {p[name]}; expected a finite gain >= 0")
    if not p["u_max"] > p["u_min"]:
        out.append(f"u_max = {p['u_max']} V must exceed u_min = {p['u_min']} V")
    if not p["u_min"] >= 0.0:
        out.append(f"u_min = {p['u_min']} V; expected >= 0")
    if not p["ramp_duration"] > 0.0:
        out.append(f"ramp_duration = {p['ramp_duration']} s; expected > 0")
    try:
        parse_table(p.get("table", ""))
    except ValueError as e:
        out.append(str(e))
    return out


def insert_unit_definitions(root: Element, units: dict) -> Element:
    """modelDescription's UnitDefinitions (after CoSimulation) for {name: SI exponents (and "factor")};
    pythonfmu and pythonfmu3 write none."""
    node = Element("UnitDefinitions")
    for name, exponents in units.items():
        exponents = dict(exponents)
        factor = exponents.pop("factor", None)
        attrs = {k: str(v) for k, v in exponents.items()}
        if factor is not None:
            attrs["factor"] = repr(factor)
        SubElement(SubElement(node, "Unit", name=name), "BaseUnit", attrs)
    root.insert(list(root).index(root.find("CoSimulation")) + 1, node)
    return root


def law_for(p: dict) -> tuple[PIForce, str | None]:
    """The law for a parameter set (DEFAULTS' names and "table") and a warning when its
    target is out of reach; ValueError naming every problem (the controllers' initialisation)."""
    problems = check(p)
    if problems:
        raise ValueError("controller: " + "; ".join(problems))
    law = PIForce(p)
    peak = law.peak_target()
    warning = None
    if peak > p["f_reach"]:
        warning = (f"controller: the target reaches {peak:g} N, above f_reach = {p['f_reach']:g} N: out of reach, "
                   "the amplitude will sit at u_max")
    return law, warning


class LawSteps:
    """What both controller FMUs do at initialisation and at each step: mixed into the
    pythonfmu (2.0) and pythonfmu3 (3.0) slaves, which pass their error and warning statuses."""

    def start_law(self, error, warning):
        p = {name: getattr(self, name) for name in DEFAULTS}
        p["table"] = self.table
        try:
            self.law, message = law_for(p)
        except ValueError as e:
            self.log(str(e), error)
            raise
        if message:
            self.log(message, warning)

    def do_step(self, current_time, step_size):
        self.amplitude = self.law.step(current_time, step_size, self.f_measured)
        self.target = self.law.target(current_time + step_size)
        return True
