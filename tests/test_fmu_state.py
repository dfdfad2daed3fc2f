"""FMU state (get/set/free, serialize into a fresh instance), reset, many instances, threads."""
import threading

import pytest
from fmpy.fmi1 import FMICallException

from fmu_util import get, open_fmu, run_cs, start, steps
from muscle_fmu.model.variables import VALUE_REFERENCE as VR, OUTPUT_NAMES

OUT = tuple(OUTPUT_NAMES)


def test_rollback_and_redo_is_bit_identical(unzipped):
    fmu = open_fmu(unzipped)
    start(fmu)
    run_cs(fmu, 0.05, 1e-3)
    states, expected = [], []
    plan = steps(0.07, 1e-3, t0=0.05)
    for t, h in plan:                          # hold 20 states at once
        states.append(fmu.getFMUstate())
        fmu.doStep(t, h)
        expected.append(get(fmu, *OUT))
    for k in reversed(range(len(plan))):       # roll back each and redo its step
        fmu.setFMUstate(states[k])
        fmu.doStep(*plan[k])
        assert get(fmu, *OUT) == expected[k]
    for s in states:
        fmu.freeFMUstate(s)


def test_serialized_state_continues_in_a_fresh_instance(unzipped):
    a = open_fmu(unzipped, name="a")
    start(a)
    run_cs(a, 0.1, 1e-3)
    blob = a.serializeFMUstate(a.getFMUstate())
    tail_a = run_cs(a, 0.3, 1e-3, OUT, t0=0.1)
    b = open_fmu(unzipped, name="b")
    start(b, {"amplitude": 1.0})                # different inputs: the state overrides them
    b.setFMUstate(b.deSerializeFMUstate(blob))
    assert run_cs(b, 0.3, 1e-3, OUT, t0=0.1) == tail_a


def corrupt(blob, where, value):
    data = bytearray(blob)
    data[where] ^= value
    return bytes(data)


@pytest.mark.parametrize("change,message", [
    (lambda b: b[:50], "too short for a state header"),
    (lambda b: b[:-1], "bytes; expected"),
    (lambda b: corrupt(b, 0, 0xFF), "bad magic"),
    (lambda b: corrupt(b, 8, 0x01), "state version"),
    (lambda b: corrupt(b, 30, 0x01), "state from another build"),
    (lambda b: corrupt(b, 5000, 0x10), "checksum mismatch"),
])
def test_bad_blob_is_refused_and_instance_untouched(unzipped, change, message):
    fmu = open_fmu(unzipped)
    start(fmu)
    run_cs(fmu, 0.05, 1e-3)
    blob = fmu.serializeFMUstate(fmu.getFMUstate())
    before = get(fmu, *OUT)
    with pytest.raises(FMICallException):
        fmu.deSerializeFMUstate(change(blob))
    assert message in fmu.log.text()
    assert get(fmu, *OUT) == before
    fmu.doStep(0.05, 1e-3)                      # still usable


def reference_run(unzipped, settings, name="solo"):
    fmu = open_fmu(unzipped, name=name)
    start(fmu, settings)
    return run_cs(fmu, 0.3, 1e-3, ("f", "x"))


@pytest.mark.parametrize("state", ["instantiated", "init", "running", "terminated", "error", "step failed"])
def test_reset_in_every_state_reruns_identically(unzipped, state):
    expected = reference_run(unzipped, {})
    fmu = open_fmu(unzipped)
    if state != "instantiated":
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
    if state in ("running", "terminated", "step failed"):
        fmu.exitInitializationMode()
        run_cs(fmu, 0.1, 1e-3)
    if state == "terminated":
        fmu.terminate()
    if state == "step failed":                 # a step too long for the budget: fmi2Discard
        fmu.setReal([VR["train_duration"]], [1e6])
        with pytest.raises(FMICallException, match="discard"):
            fmu.doStep(0.1, 1e6)
        with pytest.raises(FMICallException):
            fmu.doStep(0.1, 1e-3)
        assert "not allowed in state Step Failed" in fmu.log.text()
    if state == "error":                       # a failed initialisation puts it in Error
        fmu.setReal([0], [float("nan")])
        with pytest.raises(FMICallException):
            fmu.exitInitializationMode()
        with pytest.raises(FMICallException):
            fmu.doStep(0.0, 1e-3)
        assert "not allowed in state Error" in fmu.log.text()
    fmu.reset()
    start(fmu)
    assert run_cs(fmu, 0.3, 1e-3, ("f", "x")) == expected


def settings_for(k):
    return {"amplitude": 3.5 + 0.05 * k, "frequency": 10.0 + k, "k_l": 50.0 + 10 * k}


def test_64_instances_interleaved_equal_their_solo_runs(unzipped):
    solo = [reference_run(unzipped, settings_for(k)) for k in range(64)]
    fmus = [open_fmu(unzipped, name=f"m{k}") for k in range(64)]
    for k, fmu in enumerate(fmus):
        start(fmu, settings_for(k))
    rows = [[] for _ in fmus]
    for t, h in steps(0.3, 1e-3):
        for k, fmu in enumerate(fmus):
            fmu.doStep(t, h)
            rows[k].append(get(fmu, "f", "x"))
    assert rows == solo
    assert len({r[-1][0] for r in rows}) > 32        # they really differ


def test_instances_stepped_from_threads_equal_their_solo_runs(unzipped):
    solo = [reference_run(unzipped, settings_for(k)) for k in range(16)]
    results = [None] * 16

    def worker(k):
        results[k] = reference_run(unzipped, settings_for(k), name=f"t{k}")
    threads = [threading.Thread(target=worker, args=(k,)) for k in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results == solo
