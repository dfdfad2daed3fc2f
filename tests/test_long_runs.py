"""Long runs (marker `slow`: pytest -m slow): flat memory over an hour and a day, rest, plateau."""
import resource
import time

import numpy as np
import pytest

from fmu_util import get, open_fmu, start
from muscle_fmu.model import reference
from muscle_fmu.model.variables import VALUE_REFERENCE as VR

pytestmark = pytest.mark.slow


def rss_kib() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * resource.getpagesize() // 1024


def test_one_hour_at_1ms_steps(unzipped):
    """3.6e6 communication steps of a repeated tetanus (a 0.3 s train every 2 s via train_start)."""
    fmu = open_fmu(unzipped)
    start(fmu)
    h, minute = 1e-3, 60_000
    seconds, memory = [], []
    for m in range(60):
        t0 = time.perf_counter()
        for k in range(minute):
            n = m * minute + k
            if n % 2000 == 1000:                       # every 2 s, the next train starts in 1 s
                fmu.setReal([VR["train_start"]], [(n + 1000) * h])
            fmu.doStep(n * h, h)
        seconds.append(time.perf_counter() - t0)
        memory.append(rss_kib())
        assert np.isfinite(get(fmu, "f")[0])
    print(f"per simulated minute: {np.median(seconds):.2f} s; RSS {memory[0]} -> {memory[-1]} KiB")
    assert memory[-1] - memory[0] < 1024                # flat: < 1 MiB growth over the hour
    # the wall time per minute is printed, not asserted: a timed assertion fails on a loaded
    # machine (0.138 vs 0.100 s, with a CI run beside it), which says nothing of the FMU


def _tetanus_plateau(fmu, t_now: float, h: float) -> float:
    """From t_now (on the step grid): 1 s of rest, a 10 s tetanus, the force at its end."""
    fmu.setReal([VR["train_start"], VR["train_duration"]], [t_now + 1.0, 10.0])
    n0 = int(round(t_now / h))
    for k in range(int(round(11.0 / h))):
        fmu.doStep((n0 + k) * h, h)
    return get(fmu, "f")[0]


def test_24_hours_at_1ms_steps(unzipped):
    """The soak: 8.64e7 CS steps of a 0.3 s train every 2 s, then a 10 s tetanus. Memory is
    flat and the final plateau equals a fresh instance's: a day of history leaves nothing."""
    fmu = open_fmu(unzipped)
    start(fmu)
    h, minute, minutes = 1e-3, 60_000, 24 * 60
    memory, t0 = [], time.perf_counter()
    for m in range(minutes):
        for k in range(minute):
            n = m * minute + k
            if n % 2000 == 1000:
                fmu.setReal([VR["train_start"]], [(n + 1000) * h])
            fmu.doStep(n * h, h)
        if m in (0, minutes - 1):
            memory.append(rss_kib())
    seconds = time.perf_counter() - t0
    end = _tetanus_plateau(fmu, minutes * minute * h, h)
    fresh = open_fmu(unzipped, name="fresh")
    start(fresh)
    plateau = _tetanus_plateau(fresh, 0.0, h)
    print(f"24 h: {seconds:.0f} s wall, {seconds / minutes:.3f} s per simulated minute; RSS {memory[0]} -> "
          f"{memory[-1]} KiB; plateau after the day {end!r} N, fresh {plateau!r} N")
    assert memory[-1] - memory[0] < 1024
    # the pulse onsets sit at ~8.6e4 s, where a double resolves 1.5e-11 s: 1e-8 N is the
    # force's change over such a shift, with margin
    assert end == pytest.approx(plateau, abs=1e-8)


def test_unstimulated_muscle_stays_exactly_at_rest(unzipped):
    fmu = open_fmu(unzipped)
    start(fmu, {"amplitude": 0.0})
    rest = get(fmu, "f", "x", "Ca", "q_c")
    for k in range(600_000):                            # 10 minutes at 1 ms
        fmu.doStep(k * 1e-3, 1e-3)
    assert get(fmu, "f", "x", "Ca", "q_c") == rest


def test_sixty_second_tetanus_has_no_drift(unzipped):
    fmu = open_fmu(unzipped)
    start(fmu, {"train_duration": 60.0})
    plateau = {}
    for k in range(60_000):
        fmu.doStep(k * 1e-3, 1e-3)
        if (k + 1) % 10_000 == 0:
            plateau[(k + 1) // 1000] = get(fmu, "f")[0]
    values = np.array(list(plateau.values()))
    print("plateau at 10..60 s:", plateau)
    assert np.ptp(values[1:]) < 1e-9                   # the same force at 20, 30, ..., 60 s
    ref = reference.simulate({"train_duration": 60.0}, 10.0, dt_out=1e-3)   # converged solver at 10 s
    assert plateau[10] == pytest.approx(ref["f"][-1], abs=1e-7)
