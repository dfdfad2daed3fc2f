"""Child process of the FMI 3.0 fuzz test: fuzz_child.py's checks on the FMI 3.0 FMU, for
Co-Simulation ("CS"), Co-Simulation in Event Mode with early return ("CSE") and Model
Exchange ("ME"). The abstract calls of test_fuzz.py map onto their FMI 3.0 counterparts
(setupExperiment has none: the tolerance goes with fmi3EnterInitializationMode)."""
from __future__ import annotations

import sys
from ctypes import byref, c_bool, c_char_p, c_double, c_int32, c_uint32
from pathlib import Path

from fmpy.fmi1 import FMICallException

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fmu_util import open_fmu3  # noqa: E402
from fuzz_child import DISCARD, F, NX, NZ, OK, Runner, main  # noqa: E402

SETTABLE = {"instantiated", "init", "event", "continuous", "step"}
READABLE = {"init", "event", "continuous", "step", "stepFailed", "terminated", "error"}
# state names: the FMI 3.0 state machine, as far as these calls go
ALLOWED3 = {
    "setupExperiment": None, "enterInit": {"instantiated"}, "exitInit": {"init"},
    "terminate": {"event", "continuous", "step", "stepFailed"}, "reset": None,
    "setReal": SETTABLE, "getReal": READABLE, "getInteger": READABLE, "setBoolean": SETTABLE,
    "setDebugLogging": None, "getState": None, "setState": None, "freeState": None, "serialize": None,
    "doStep": {"step"}, "newDiscreteStates": {"event"}, "enterEventMode": {"continuous", "step"},
    "enterCT": {"event"}, "enterStepMode": {"event"}, "completedStep": {"continuous"},
    "setTime": {"event", "continuous"}, "setStates": {"continuous"},
    "getDerivatives": {"init", "event", "continuous", "terminated", "error"},
    "getEventIndicators": {"init", "event", "continuous", "terminated", "error"},
}


def _flags(n):
    return [c_bool() for _ in range(n)]


class Runner3(Runner):
    allowed = ALLOWED3

    def __init__(self, unzipped, kind):
        events = kind == "CSE"
        self.fmu = open_fmu3(unzipped, "ME" if kind == "ME" else "CS", name=f"fuzz3-{kind}", event_mode=events,
                             early_return=events)
        self.kind, self.state, self.time, self.states = kind, "instantiated", 0.0, []
        self.problems, self.tolerance = [], None

    def call(self, name, args):
        f, c = self.fmu, self.fmu.component
        vr = (c_uint32 * 1)(args[0]) if args and isinstance(args[0], int) and name != "doStep" else None
        simple = {"exitInit": f.fmi3ExitInitializationMode, "terminate": f.fmi3Terminate, "reset": f.fmi3Reset,
                  "enterEventMode": f.fmi3EnterEventMode, "enterCT": f.fmi3EnterContinuousTimeMode,
                  "enterStepMode": f.fmi3EnterStepMode}
        if name in simple:
            return self.status_of(simple[name], c), []
        if name == "setupExperiment":
            self.tolerance = args[0]
            return None, []
        if name == "enterInit":
            tol = self.tolerance if self.tolerance is not None else 0.0
            return self.status_of(f.fmi3EnterInitializationMode, c, self.tolerance is not None, tol, 0.0, False,
                                  0.0), []
        if name == "setReal":
            return self.status_of(f.fmi3SetFloat64, c, vr, 1, (c_double * 1)(args[1]), 1), []
        if name == "getReal":
            v = (c_double * 1)()
            return self.status_of(f.fmi3GetFloat64, c, vr, 1, v, 1), [v[0]]
        if name == "getInteger":
            return self.status_of(f.fmi3GetInt32, c, vr, 1, (c_int32 * 1)(), 1), []
        if name == "setBoolean":
            return self.status_of(f.fmi3SetBoolean, c, vr, 1, (c_bool * 1)(bool(args[1])), 1), []
        if name == "setDebugLogging":
            return self.status_of(f.fmi3SetDebugLogging, c, True, 1, (c_char_p * 1)(args[0].encode())), []
        if name in ("getState", "setState", "freeState", "serialize"):
            return self._state_call(name, args)
        if name == "doStep":
            t = self.time if args[0] else args[1]
            flags, reached = _flags(3), c_double(t)
            status = self.status_of(f.fmi3DoStep, c, t, args[2], True, *map(byref, flags), byref(reached))
            self.reached = reached.value
            return status, [reached.value] if status == OK else []
        if name == "newDiscreteStates":
            flags, nxt = _flags(5), c_double()
            return self.status_of(f.fmi3UpdateDiscreteStates, c, *map(byref, flags), byref(nxt)), []
        if name == "completedStep":
            flags = _flags(2)
            return self.status_of(f.fmi3CompletedIntegratorStep, c, True, *map(byref, flags)), []
        if name == "setTime":
            return self.status_of(f.fmi3SetTime, c, args[0]), []
        if name == "setStates":
            return self.status_of(f.fmi3SetContinuousStates, c, (c_double * NX)(*args[0]), NX), []
        if name in ("getDerivatives", "getEventIndicators"):
            n = NX if name == "getDerivatives" else NZ
            x = (c_double * n)()
            fn = f.fmi3GetContinuousStateDerivatives if name == "getDerivatives" else f.fmi3GetEventIndicators
            return self.status_of(fn, c, x, n), list(x)
        raise ValueError(name)

    def _state_call(self, name, args):
        f = self.fmu
        try:
            if name == "getState":
                self.states.append(f.getFMUState())
                return OK, []
            if not self.states:
                return None, []
            st = self.states[args[0] % len(self.states)]
            if name == "setState":
                f.setFMUState(st)
            elif name == "freeState":
                self.states.remove(st)
                f.freeFMUState(st)
            else:
                self.states.append(f.deserializeFMUState(f.serializeFMUState(st)))
            return OK, []
        except FMICallException as e:
            return e.status, []

    def advance(self, name, args, status):
        if name == "exitInit":
            self.state = "step" if self.kind == "CS" else "event"
            self.time = 0.0
        elif name == "doStep":
            self.state = "stepFailed" if status == DISCARD else self.state
            self.time = self.reached
        elif name == "enterStepMode":
            self.state = "step"
        elif name == "setState" and self.state == "stepFailed":
            self.state = "step"
        elif name not in ("enterInit", "terminate", "reset", "enterEventMode", "enterCT"):
            return
        else:
            super().advance(name, args, status)

    def check_recovery(self, where):
        f, c = self.fmu, self.fmu.component
        steps = [self.status_of(f.fmi3Reset, c),
                 self.status_of(f.fmi3EnterInitializationMode, c, False, 0.0, 0.0, False, 0.0),
                 self.status_of(f.fmi3ExitInitializationMode, c)]
        if self.kind == "CSE":
            flags, nxt = _flags(5), c_double()
            steps.append(self.status_of(f.fmi3UpdateDiscreteStates, c, *map(byref, flags), byref(nxt)))
            steps.append(self.status_of(f.fmi3EnterStepMode, c))
        if self.kind != "ME":
            flags, reached = _flags(3), c_double()
            steps.append(self.status_of(f.fmi3DoStep, c, 0.0, 0.05, True, *map(byref, flags), byref(reached)))
        v = (c_double * 1)()
        steps.append(self.status_of(f.fmi3GetFloat64, c, (c_uint32 * 1)(F), 1, v, 1))
        if any(s != OK for s in steps) or not v[0] == v[0] or abs(v[0]) == float("inf"):
            self.problems.append(f"after {where}: reset did not bring back a working instance {steps}")
        self.state = "event" if self.kind == "ME" else "step"
        self.time = reached.value if self.kind != "ME" else 0.0

    def close(self):
        for st in self.states:
            self.fmu.freeFMUState(st)
        self.fmu.fmi3FreeInstance(self.fmu.component)


if __name__ == "__main__":
    main(sys.argv[1], Runner3)
