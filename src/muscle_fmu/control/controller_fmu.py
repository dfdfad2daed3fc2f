"""A force controller for electrical stimulation, as a Co-Simulation FMU (pythonfmu).

    pythonfmu build -f controller_fmu.py      (muscle-fmu build does it: build/controller.fmu)

PI control of the measured force to a target profile, output as the pulse amplitude
(the muscle reads it at each pulse onset). The output is held in [u_min, u_max]; the
integrator stops while the output is saturated and the error would drive it further
(conditional integration: no windup). Until the target first rises above 0 the
output is 0 (no pulses). Everything here is the controller; this file is also the
FMU's Python source; the law itself is pi_law.py, shipped beside it in the FMU.
"""
from __future__ import annotations

from xml.etree.ElementTree import Element

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

try:                      # inside the FMU pi_law.py sits beside this script
    from pi_law import (DEFAULTS, INPUT, OUTPUTS, PROFILES, TABLE, UNITS, PIForce, check,
                        insert_unit_definitions, LawSteps, parse_table)
except ImportError:       # in the package
    from muscle_fmu.control.pi_law import (DEFAULTS, INPUT, OUTPUTS, PROFILES, TABLE, UNITS, PIForce, check,
                                          insert_unit_definitions, LawSteps, parse_table)

__all__ = ["DEFAULTS", "PROFILES", "UNITS", "PIForce", "check", "parse_table", "insert_unit_definitions",
           "Controller"]


class RealWithUnit(Real):
    """pythonfmu's Real with the unit attribute it does not write itself."""

    def __init__(self, name, unit: str = "", **kwargs):
        super().__init__(name, **kwargs)
        self.unit = unit

    def to_xml(self) -> Element:
        node = super().to_xml()
        if self.unit:
            node.find("Real").set("unit", self.unit)
        return node


class Controller(LawSteps, Fmi2Slave):
    author = "muscle-fmu"
    description = "PI force controller for electrical muscle stimulation: f_measured [N] -> amplitude [V]"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.f_measured = 0.0
        self.amplitude = 0.0
        self.target = 0.0
        self.table = ""
        for name, (start, unit, text) in DEFAULTS.items():
            setattr(self, name, start)
            kind = Integer if name == "profile" else RealWithUnit
            extra = {} if kind is Integer else {"unit": unit}
            self.register_variable(kind(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed, description=text, start=start,
                                        **extra))
        self.register_variable(String("table", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.fixed, start="", description=TABLE))
        name, unit, text = INPUT
        self.register_variable(RealWithUnit(name, causality=Fmi2Causality.input, unit=unit, start=0.0,
                                            description=text))
        for name, unit, text in OUTPUTS:
            self.register_variable(RealWithUnit(name, causality=Fmi2Causality.output, unit=unit, start=0.0,
                                                initial=Fmi2Initial.exact, description=text))
        self.law = None

    def to_xml(self, model_options=dict()) -> Element:
        return insert_unit_definitions(super().to_xml(model_options), UNITS)

    def exit_initialization_mode(self):
        self.start_law(Fmi2Status.error, Fmi2Status.warning)
