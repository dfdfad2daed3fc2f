"""A faulty partner for the closed loop's tests, as a pythonfmu Co-Simulation FMU with the
controller's connectors: it sends 5 V, then from `fault_time` on a bad amplitude chosen
by `fault` (0: NaN, 1: +inf, 2: 1e300 V)."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

BAD = {0: float("nan"), 1: float("inf"), 2: 1e300}


class FaultyController(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.fault, self.fault_time = 0, 0.1
        self.f_measured, self.amplitude, self.target = 0.0, 5.0, 0.3
        for kind, name in ((Integer, "fault"), (Real, "fault_time")):
            self.register_variable(kind(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("f_measured", causality=Fmi2Causality.input))
        self.register_variable(Real("amplitude", causality=Fmi2Causality.output))
        self.register_variable(Real("target", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        end = current_time + step_size
        self.amplitude = BAD[int(self.fault)] if end > self.fault_time + 1e-12 else 5.0
        return True
