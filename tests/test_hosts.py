"""Model Exchange as other hosts integrate it: an fmusim-like CVode host on every protocol,
the restart flags at each kind of event, and a right-hand side that stays exact for a host
that steps past an event before handling it."""
from ctypes import c_double

import numpy as np
import pytest

from cvode_host import simulate_me
from fmu_util import get, open_fmu, start
from muscle_fmu.fmu.validate import LIMIT_F
from muscle_fmu.model import reference_files
from muscle_fmu.model.protocols import load_spring
from muscle_fmu.model.traces import Trace
from muscle_fmu.model.variables import VALUE_REFERENCE as VR

PROTOCOLS = load_spring()   # this host sets no inputs: the imposed length is test_imposed.py's


def max_df(trace: Trace, ref: Trace) -> float:
    k = np.rint(trace.time / reference_files.DT_OUT).astype(int)
    return float(np.abs(trace["f"] - ref["f"][k]).max())


@pytest.mark.parametrize("name", list(PROTOCOLS))
def test_fmusim_like_host_matches_the_reference(unzipped, name):
    """CVode in normal mode to each output point, re-initialised only when the FMU asks:
    before the closed-form stages such a host gave a flat -16.5 mN for the tetanus."""
    p = PROTOCOLS[name]
    trace, counts = simulate_me(unzipped, p.settings, p.stop_time, 1e-6, "fmusim", v_ext_steps=p.v_ext)
    ref = Trace.read_csv(reference_files.path_for(name))
    assert max_df(trace, ref) <= LIMIT_F
    assert max_df(trace, ref) < 5e-5                     # measured 3.5e-5 at most (1.6e-5 with one state)
    assert counts["steps"] > 0


def test_restart_at_every_delayed_edge_and_crossing(unzipped):
    """Tetanus: 11 pulses (onsets k/35 s < 0.3 s), each with a delayed onset, a delayed end
    and two threshold crossings: 44 restarts, none at the pulse edges themselves. A host that
    restarts at every event sees 66: 10 onsets (the one at t = 0 is part of the
    initialisation), 11 ends, 22 delayed edges, 22 crossings and the would-be onset at
    11/35 s, where the generator finds the train over (train_duration is tunable)."""
    p = PROTOCOLS["tetanus"]
    _, counts = simulate_me(unzipped, p.settings, p.stop_time, 1e-6, "fmusim")
    assert counts["resets"] == 11 * 4
    _, every = simulate_me(unzipped, p.settings, p.stop_time, 1e-6, "fmpy")
    assert every["resets"] == 10 + 11 + 22 + 22 + 1


def _event(fmu):
    fmu.enterEventMode()
    info = fmu.newDiscreteStates()
    fmu.enterContinuousTimeMode()
    return info


def test_values_set_in_event_mode_restart_the_host(unzipped):
    fmu = open_fmu(unzipped, kind="ME")
    start(fmu, {"frequency": 0.0})
    fmu.newDiscreteStates()
    fmu.enterContinuousTimeMode()
    fmu.setTime(0.01)
    fmu.enterEventMode()
    fmu.setReal([VR["k_l"]], [400.0])
    (_, _, nominals, values, _, _) = fmu.newDiscreteStates()
    assert values and nominals
    nominal = (c_double * 2)()
    fmu.getNominalsOfContinuousStates(nominal, 2)
    assert nominal[0] == pytest.approx(0.1 / (400.0 * 6.15e6 / (400.0 + 6.15e6)), rel=1e-12)
    fmu.setReal([VR["amplitude"]], [5.0])           # read at the next onset: nothing to restart
    (_, _, nominals, values, _, _) = fmu.newDiscreteStates()
    assert not values and not nominals


def test_derivative_past_unhandled_events_is_exact(unzipped):
    """A host that steps from t = 0 to 21.8 ms without stopping at the pulse end (0.4 ms),
    the delayed onset (21.5 ms) or the crossing gets the same der(x_ce), Ca and q_d as one
    that handled every event on the way."""
    x_ce, t_probe = 1e-3, 0.0218
    lazy = open_fmu(unzipped, kind="ME", name="lazy")
    start(lazy)
    lazy.newDiscreteStates()
    lazy.enterContinuousTimeMode()
    careful = open_fmu(unzipped, kind="ME", name="careful")
    start(careful)
    info = careful.newDiscreteStates()
    careful.enterContinuousTimeMode()
    while info[4] and info[5] <= t_probe:
        careful.setTime(info[5])
        info = _event(careful)
    for fmu in (lazy, careful):
        fmu.setTime(t_probe)
        fmu.setContinuousStates((c_double * 2)(x_ce, 0.0), 2)
    der = [(c_double * 2)(), (c_double * 2)()]
    lazy.getDerivatives(der[0], 2)
    careful.getDerivatives(der[1], 2)
    assert der[0][0] == pytest.approx(der[1][0], rel=1e-12)
    a, b = get(lazy, "Ca", "q_d"), get(careful, "Ca", "q_d")
    assert a[0] > 0.1 and a == pytest.approx(b, rel=1e-12)


# ---- the host check: a time set and set back before anything was evaluated at it

STALE = "OMSimulator 2.1.3 does this in Model Exchange"


def _rhs_calls(fmu, n, stale: bool):
    """n right-hand-side evaluations as a CVode host makes them; `stale`: as OMSimulator
    2.1.3 does, setting the last communication point (0) again before asking."""
    x, dx = (c_double * 2)(), (c_double * 2)()
    fmu.getContinuousStates(x, 2)
    for k in range(1, n + 1):
        fmu.setTime(k * 1e-4)
        fmu.setContinuousStates(x, 2)
        if stale:
            fmu.setTime(0.0)
        fmu.getDerivatives(dx, 2)


def test_a_host_that_sets_a_stale_time_is_warned_once(unzipped):
    fmu = open_fmu(unzipped, "ME")
    start(fmu)
    fmu.enterContinuousTimeMode()
    _rhs_calls(fmu, 2, stale=True)
    assert STALE not in fmu.log.text()          # two set-backs: no verdict yet
    _rhs_calls(fmu, 10, stale=True)
    warnings = [r for r in fmu.log.records if STALE in r[2]]
    assert len(warnings) == 1 and warnings[0][:2] == (1, "logStatusWarning")   # 1: fmi2Warning
    assert "then t = 0 s" in warnings[0][2] and "use Co-Simulation" in warnings[0][2]


def test_a_correct_host_is_not_warned(unzipped):
    fmu = open_fmu(unzipped, "ME")
    start(fmu)
    fmu.enterContinuousTimeMode()
    _rhs_calls(fmu, 50, stale=False)
    fmu.setTime(2e-3)                           # set back once, then evaluated: a rejected step
    fmu.getDerivatives((c_double * 2)(), 2)
    assert STALE not in fmu.log.text()


@pytest.mark.parametrize("rtol", [1e-6, 1e-3])
@pytest.mark.parametrize("policy", ["fmusim", "fmpy"])
def test_no_false_alarm_in_the_cvode_hosts(unzipped, rtol, policy):
    """Every protocol, both event policies: CVode's own call sequences never trigger it."""
    for p in PROTOCOLS.values():
        _, counts = simulate_me(unzipped, p.settings, p.stop_time, rtol, policy, v_ext_steps=p.v_ext)
        assert STALE not in counts["log"], p.name


@pytest.mark.parametrize("name", ["tetanus", "twitch", "near_threshold"])
def test_no_false_alarm_in_fmpy(unzipped, name):
    import fmpy
    from muscle_fmu.fmu.run import settings_for_fmu
    p, messages = PROTOCOLS[name], []
    fmpy.simulate_fmu(unzipped, fmi_type="ModelExchange", stop_time=p.stop_time, relative_tolerance=1e-4,
                      start_values=settings_for_fmu(p.settings), debug_logging=True,
                      logger=lambda c, n, status, cat, msg: messages.append((msg or b"").decode()))
    assert messages and not any(STALE in m for m in messages)   # the log reached us: events are in it
