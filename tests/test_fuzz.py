"""Property-based fuzzing of the FMI interface (hypothesis), in a child process.

Random call sequences with random values go to tests/fuzz_child.py (FMI 2.0) or
tests/fuzz_child3.py (FMI 3.0: CS, CS in Event Mode, ME), which check every status
against the state machine of their version (see fuzz_child.py's docstring).
CI: a fixed seed and >= 10,000 calls per version. By hand, more:
    MUSCLE_FMU_FUZZ_EXAMPLES=20000 .venv/bin/python -m pytest tests/test_fuzz.py -s
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from muscle_fmu.model.variables import STATE_NAMES, VALUE_REFERENCE, VARIABLES

CHILD = Path(__file__).resolve().parent / "fuzz_child.py"
CHILD3 = Path(__file__).resolve().parent / "fuzz_child3.py"
EXAMPLES = int(os.environ.get("MUSCLE_FMU_FUZZ_EXAMPLES", "400"))
TIMEOUT = 60.0   # seconds per sequence: longer means a hang

NASTY = [float("nan"), float("inf"), -float("inf"), 1e308, -1e308, 0.0, -1.0, 1e-300, -1e-300]
VRS = st.one_of(st.integers(0, len(VARIABLES) - 1), st.sampled_from([len(VARIABLES), 999, 2**31 - 1]))
VALUES = st.one_of(st.sampled_from(NASTY), st.floats(-1e3, 1e3), st.floats(allow_nan=True, allow_infinity=True))
STEPS = st.one_of(st.sampled_from([1e-5, 1e-3, 0.05, 1.0, 1e308, 0.0, -1e-3, float("nan"), float("inf")]),
                  st.floats(1e-6, 0.5))


def call(name, *args):
    return st.tuples(st.just(name), st.tuples(*args).map(list))


COMMON = [
    call("setupExperiment", VALUES), call("enterInit"), call("exitInit"), call("terminate"),
    call("reset"), call("setReal", VRS, VALUES), call("getReal", VRS), call("getInteger", VRS),
    call("setBoolean", VRS, st.integers(0, 1)),
    call("setDebugLogging", st.sampled_from(["logEvents", "logAll", "logNonsense", ""])),
    call("getState"), call("setState", st.integers(0, 9)), call("freeState", st.integers(0, 9)),
    call("serialize", st.integers(0, 9)),
]
CS_CALLS = COMMON + [call("doStep", st.booleans(), VALUES, STEPS)] * 4
ME_CALLS = COMMON + [
    call("newDiscreteStates"), call("enterEventMode"), call("enterCT"), call("completedStep"),
    call("setTime", VALUES), call("setStates", st.lists(VALUES, min_size=len(STATE_NAMES), max_size=len(STATE_NAMES))),
    call("getDerivatives"), call("getEventIndicators"),
]
CSE_CALLS = CS_CALLS + [call("newDiscreteStates"), call("enterEventMode"), call("enterStepMode")] * 2
START = [["setupExperiment", [0.0]], ["enterInit", []]]   # most sequences get past initialisation


# a third of the sequences run at an imposed length (mechanics = 1) with the force-length, the
# activation stage (two lags), the force depression and the capacity as a potentiation on; a third on the load spring with the
# activation (two lags), the SR store, the force depression and both calcium buffers on
IMPOSED = [["setReal", [VALUE_REFERENCE[n], v]] for n, v in
           (("mechanics", 1.0), ("k_s0", 1e3), ("fl_w", 3e-3), ("a_cl", 100.0), ("f_pe", 0.2), ("x_in", 1e-3),
            ("tau_act", 0.01), ("tau_act2", 0.004), ("k_fd", 500.0), ("k_fc", 0.01), ("g_fc", -0.5), ("dCa_fc", 0.05))]
EXTENDED = [["setReal", [VALUE_REFERENCE[n], v]] for n, v in (("tau_act", 0.005), ("tau_act2", 0.003), ("k_sr", 0.05),
                                                               ("k_fd", 200.0),
                                                               ("k_buf", 50.0), ("Ca_buf", 2.5), ("tau_buf", 0.3),
                                                               ("k_buf2", 20.0), ("Ca_buf2", 5.0), ("tau_buf2", 2.0))]
LENGTH_CALLS = [call("setReal", st.sampled_from([VALUE_REFERENCE["x_in"], VALUE_REFERENCE["v_in"]]), VALUES)] * 3


def sequences(calls):
    body = st.lists(st.one_of(calls + LENGTH_CALLS), min_size=20, max_size=80)
    return st.tuples(st.booleans(), st.integers(0, 2), body).map(
        lambda p: (START + {0: IMPOSED, 1: EXTENDED}.get(p[1], []) + [["exitInit", []]] if p[0] else []) + p[2])


class Child:
    def __init__(self, unzipped, script=CHILD):
        self.unzipped, self.script, self.proc, self.calls = unzipped, script, None, 0

    def run(self, kind, calls):
        if self.proc is None or self.proc.poll() is not None:
            self.proc = subprocess.Popen([sys.executable, str(self.script), self.unzipped], stdin=subprocess.PIPE,
                                         stdout=subprocess.PIPE, text=True)
        self.proc.stdin.write(json.dumps({"kind": kind, "calls": calls}) + "\n")
        self.proc.stdin.flush()
        line = _readline(self.proc, TIMEOUT)
        if line is None:
            code = self.proc.poll()
            self.proc.kill()
            self.proc = None
            raise AssertionError(f"child {'hung' if code is None else f'died ({code})'} on {kind} {calls}")
        answer = json.loads(line)
        self.calls += answer["calls"]
        assert not answer["problems"], answer["problems"]

    def close(self):
        if self.proc:
            self.proc.stdin.close()
            self.proc.wait(10)


def _readline(proc, timeout):
    import selectors
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    if not sel.select(timeout):
        return None
    return proc.stdout.readline() or None


def fuzz(unzipped, script, kind, calls, examples):
    child = Child(unzipped, script)

    @seed(20261212)
    @settings(max_examples=examples, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(sequences(calls))
    def one(sequence):
        child.run(kind, sequence)

    try:
        one()
    finally:
        child.close()
    print(f"{script.name} {kind}: {child.calls} FMI calls")
    return child.calls


@pytest.mark.parametrize("kind", ["CS", "ME"])
def test_fuzz_fmi_calls(unzipped, kind):
    calls = fuzz(unzipped, CHILD, kind, CS_CALLS if kind == "CS" else ME_CALLS, EXAMPLES)
    assert calls >= 5_000      # two kinds: >= 10,000 calls per run


@pytest.mark.parametrize("kind", ["CS", "CSE", "ME"])
def test_fuzz_fmi3_calls(unzipped3, kind):
    script_calls = {"CS": CS_CALLS, "CSE": CSE_CALLS, "ME": ME_CALLS}[kind]
    calls = fuzz(unzipped3, CHILD3, kind, script_calls, (EXAMPLES * 3) // 8)
    assert calls >= 3_400      # three kinds: >= 10,000 calls per run


# sequences the fuzzer found wrong once, replayed every run
DBL_MAX = 1.7976931348623157e308
REGRESSIONS = {
    # 10^6 calls by hand (issue 18): the FMU hung in fmi2GetDerivatives at t = DBL_MAX, where
    # t + slack rounded to inf and "no crossing" (tc = inf) passed for one, forever
    "me_derivatives_at_dbl_max": ("ME", START + [["exitInit", []], ["setTime", [DBL_MAX]], ["getDerivatives", []],
                                                 ["getEventIndicators", []], ["getReal", [0]]]),
    "cs_step_to_dbl_max": ("CS", START + [["exitInit", []], ["doStep", [True, 0.0, DBL_MAX]]]),
    # the same run, after the fix above: fmi2NewDiscreteStates at DBL_MAX fired an idle train's
    # onset at infinity forever (t + eps rounded to inf, so infinity was "due")
    "me_events_at_dbl_max": ("ME", START + [["exitInit", []], ["setTime", [DBL_MAX]], ["newDiscreteStates", []],
                                            ["getReal", [0]]]),
}


@pytest.mark.parametrize("name", sorted(REGRESSIONS))
def test_regression_sequences(unzipped, name):
    kind, calls = REGRESSIONS[name]
    child = Child(unzipped)
    try:
        child.run(kind, calls)          # a hang fails after TIMEOUT, a problem is asserted inside
    finally:
        child.close()
    assert child.calls == len(calls)
