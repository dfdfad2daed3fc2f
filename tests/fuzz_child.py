"""Child process of the FMI fuzz test: runs call sequences on fresh FMU instances.

Reads one JSON list of calls per line on stdin, answers one JSON object per
line: {"calls": n, "problems": [...]}. A crash or hang of the FMU kills or
stalls this process, which the parent sees. Checks, per call:
- the status is one the standard allows (OK, Warning, Discard, Error; never Fatal);
- a call the standard does not allow in the current state does not return OK;
- an OK never comes with a NaN (or infinite) value;
- after any Error, fmi2Reset returns OK and a short run works again.
"""
from __future__ import annotations

import json
import math
import sys
from ctypes import byref, c_double, c_int, c_uint
from pathlib import Path

from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2EventInfo

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fmu_util import open_fmu  # noqa: E402

from muscle_fmu.fmu.model_description import EVENT_INDICATORS as NZ  # noqa: E402
from muscle_fmu.model.variables import STATE_NAMES, VALUE_REFERENCE  # noqa: E402

NX = len(STATE_NAMES)

OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
F = VALUE_REFERENCE["f"]

# state names: the FMI 2.0 state machine, as far as these calls go
ALLOWED = {
    "setupExperiment": {"instantiated"},
    "enterInit": {"instantiated"},
    "exitInit": {"init"},
    "terminate": {"event", "continuous", "stepComplete", "stepFailed"},
    "reset": None,      # None: every state
    "setReal": {"instantiated", "init", "event", "continuous", "stepComplete"},
    "getReal": {"init", "event", "continuous", "stepComplete", "stepFailed", "terminated", "error"},
    "getInteger": {"init", "event", "continuous", "stepComplete", "stepFailed", "terminated", "error"},
    "setBoolean": {"instantiated", "init", "event", "continuous", "stepComplete"},
    "setDebugLogging": None,
    "getState": None, "setState": None, "freeState": None, "serialize": None,
    "doStep": {"stepComplete"},
    "newDiscreteStates": {"event"},
    "enterEventMode": {"event", "continuous"},
    "enterCT": {"event"},
    "completedStep": {"continuous"},
    "setTime": {"event", "continuous"},
    "setStates": {"continuous"},
    "getDerivatives": {"init", "event", "continuous", "terminated", "error"},
    "getEventIndicators": {"init", "event", "continuous", "terminated", "error"},
}


class Runner:
    allowed = ALLOWED

    def __init__(self, unzipped, kind):
        self.fmu = open_fmu(unzipped, kind=kind, name=f"fuzz-{kind}")
        self.kind, self.state, self.time, self.states = kind, "instantiated", 0.0, []
        self.problems = []

    def status_of(self, fn, *args):
        try:
            fn(*args)
            return OK
        except FMICallException as e:
            return e.status

    # one call: returns (status, values that must not be NaN when OK)
    def call(self, name, args):
        f, c = self.fmu, self.fmu.component
        if name == "setupExperiment":
            return self.status_of(f.fmi2SetupExperiment, c, 0, 0.0, args[0], 0, 0.0), []
        if name == "enterInit":
            return self.status_of(f.fmi2EnterInitializationMode, c), []
        if name == "exitInit":
            return self.status_of(f.fmi2ExitInitializationMode, c), []
        if name == "terminate":
            return self.status_of(f.fmi2Terminate, c), []
        if name == "reset":
            return self.status_of(f.fmi2Reset, c), []
        if name == "setReal":
            vr, v = (c_uint * 1)(args[0]), (c_double * 1)(args[1])
            return self.status_of(f.fmi2SetReal, c, vr, 1, v), []
        if name == "getReal":
            vr, v = (c_uint * 1)(args[0]), (c_double * 1)()
            s = self.status_of(f.fmi2GetReal, c, vr, 1, v)
            return s, [v[0]]
        if name == "getInteger":
            vr, v = (c_uint * 1)(args[0]), (c_int * 1)()
            return self.status_of(f.fmi2GetInteger, c, vr, 1, v), []
        if name == "setBoolean":
            vr, v = (c_uint * 1)(args[0]), (c_int * 1)(args[1])
            return self.status_of(f.fmi2SetBoolean, c, vr, 1, v), []
        if name == "setDebugLogging":
            cats = (ctypes_str * 1)(args[0].encode())
            return self.status_of(f.fmi2SetDebugLogging, c, 1, 1, cats), []
        if name == "getState":
            try:
                self.states.append(f.getFMUstate())
                return OK, []
            except FMICallException as e:
                return e.status, []
        if name in ("setState", "freeState", "serialize"):
            if not self.states:
                return None, []
            st = self.states[args[0] % len(self.states)]
            if name == "setState":
                return self.status_of(f.fmi2SetFMUstate, c, st), []
            if name == "freeState":
                self.states.remove(st)
                return self.status_of(f.freeFMUstate, st), []
            try:
                self.states.append(f.deSerializeFMUstate(f.serializeFMUstate(st)))
                return OK, []
            except FMICallException as e:
                return e.status, []
        if name == "doStep":
            t = self.time if args[0] else args[1]
            return self.status_of(f.fmi2DoStep, c, t, args[2], 1), []
        if name == "newDiscreteStates":
            info = fmi2EventInfo()
            return self.status_of(f.fmi2NewDiscreteStates, c, byref(info)), []
        if name == "enterEventMode":
            return self.status_of(f.fmi2EnterEventMode, c), []
        if name == "enterCT":
            return self.status_of(f.fmi2EnterContinuousTimeMode, c), []
        if name == "completedStep":
            a, b = c_int(), c_int()
            return self.status_of(f.fmi2CompletedIntegratorStep, c, 1, byref(a), byref(b)), []
        if name == "setTime":
            return self.status_of(f.fmi2SetTime, c, args[0]), []
        if name == "setStates":
            x = (c_double * NX)(*args[0])
            return self.status_of(f.fmi2SetContinuousStates, c, x, NX), []
        if name in ("getDerivatives", "getEventIndicators"):
            n = NX if name == "getDerivatives" else NZ
            x = (c_double * n)()
            fn = f.fmi2GetDerivatives if name == "getDerivatives" else f.fmi2GetEventIndicators
            return self.status_of(fn, c, x, n), list(x)
        raise ValueError(name)

    def advance(self, name, args, status):
        """The standard's state transition after an accepted call."""
        if name == "setupExperiment":
            pass
        elif name == "enterInit":
            self.state = "init"
        elif name == "exitInit":
            self.state = "event" if self.kind == "ME" else "stepComplete"
            self.time = 0.0
        elif name == "terminate":
            self.state = "terminated"
        elif name == "reset":
            self.state, self.time = "instantiated", 0.0
        elif name == "doStep":
            if status == DISCARD:
                self.state = "stepFailed"
            else:
                self.time = (self.time if args[0] else args[1]) + args[2]
        elif name == "enterEventMode":
            self.state = "event"
        elif name == "enterCT":
            self.state = "continuous"
        elif name == "setState" and self.state == "stepFailed":
            self.state = "stepComplete"

    def check_recovery(self, where):
        f, c = self.fmu, self.fmu.component
        steps = [self.status_of(f.fmi2Reset, c), self.status_of(f.fmi2SetupExperiment, c, 0, 0.0, 0.0, 0, 0.0),
                 self.status_of(f.fmi2EnterInitializationMode, c),
                 self.status_of(f.fmi2ExitInitializationMode, c)]
        if self.kind == "CS":
            steps.append(self.status_of(f.fmi2DoStep, c, 0.0, 0.05, 1))
        v = (c_double * 1)()
        steps.append(self.status_of(f.fmi2GetReal, c, (c_uint * 1)(F), 1, v))
        if any(s != OK for s in steps) or not math.isfinite(v[0]):
            self.problems.append(f"after {where}: reset did not bring back a working instance {steps}")
        self.state = "event" if self.kind == "ME" else "stepComplete"
        self.time = 0.05 if self.kind == "CS" else 0.0

    def run(self, calls):
        n = 0
        for name, args in calls:
            allowed = self.allowed[name]
            status, values = self.call(name, args)
            if status is None:
                continue
            n += 1
            where = f"{name}{tuple(args)} in state {self.state}"
            if status not in (OK, WARNING, DISCARD, ERROR):
                self.problems.append(f"{where}: status {status}")
            if allowed is not None and self.state not in allowed and status == OK:
                self.problems.append(f"{where}: OK although not allowed")
            if status == OK and not all(math.isfinite(v) for v in values):
                self.problems.append(f"{where}: OK with a non-finite value {values}")
            if status == ERROR:
                self.check_recovery(where)
            elif status in (OK, DISCARD):
                self.advance(name, args, status)
        self.close()
        return n

    def close(self):
        for st in self.states:
            self.fmu.freeFMUstate(st)
        self.fmu.fmi2FreeInstance(self.fmu.component)


from ctypes import c_char_p as ctypes_str  # noqa: E402


def main(unzipped, runner_class=Runner):
    for line in sys.stdin:
        job = json.loads(line)
        runner = runner_class(unzipped, job["kind"])
        n = runner.run(job["calls"])
        print(json.dumps({"calls": n, "problems": runner.problems}), flush=True)


if __name__ == "__main__":
    main(sys.argv[1])
