"""The force controller of controller_fmu.py as an FMI 3.0 Co-Simulation FMU (pythonfmu3).

    pythonfmu3 build -f controller_fmu3.py pi_law.py   (muscle-fmu build: build/controller_fmi3.fmu)

The same law (pi_law.py, shipped beside this script in the FMU), the same variables,
starts, units and descriptions; Float64 and Int32 for 2.0's Real and Integer.
"""
from __future__ import annotations

from pythonfmu3 import Float64, Fmi3Causality, Fmi3Initial, Fmi3Slave, Fmi3Status, Fmi3Variability, Int32, String

try:                      # inside the FMU pi_law.py sits beside this script
    from pi_law import DEFAULTS, INPUT, OUTPUTS, TABLE, UNITS, insert_unit_definitions, LawSteps
except ImportError:       # in the package
    from muscle_fmu.control.pi_law import DEFAULTS, INPUT, OUTPUTS, TABLE, UNITS, insert_unit_definitions, LawSteps


class Controller3(LawSteps, Fmi3Slave):
    author = "muscle-fmu"
    description = "PI force controller for electrical muscle stimulation: f_measured [N] -> amplitude [V]"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous, description="simulation time"))
        for name, (start, unit, text) in DEFAULTS.items():
            setattr(self, name, start)
            kind = Int32 if name == "profile" else Float64
            extra = {} if kind is Int32 else {"unit": unit or None}
            self.register_variable(kind(name, causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed,
                                        description=text, start=start, **extra))
        self.table = ""
        self.register_variable(String("table", causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed,
                                      start="", description=TABLE))
        name, unit, text = INPUT
        setattr(self, name, 0.0)
        self.register_variable(Float64(name, causality=Fmi3Causality.input, variability=Fmi3Variability.continuous,
                                       unit=unit, start=0.0, description=text))
        for name, unit, text in OUTPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Float64(name, causality=Fmi3Causality.output,
                                           variability=Fmi3Variability.continuous, unit=unit,
                                           initial=Fmi3Initial.exact, start=0.0, description=text))
        self.law = None

    def to_xml(self, model_options=dict()):
        return insert_unit_definitions(super().to_xml(model_options), UNITS)

    def exit_initialization_mode(self):
        self.start_law(Fmi3Status.error, Fmi3Status.warning)
