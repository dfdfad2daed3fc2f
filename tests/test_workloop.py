"""Work loops (muscle_fmu/workloop.py, `muscle-fmu workloop`): the net work per cycle
against an independent integration of the reference model, a passive loop against the
Maxwell element's analytic dissipation, the work-phase relation's sign, and the command."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from muscle_fmu import workloop
from muscle_fmu.model import equations as eq
from muscle_fmu.model import reference
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.params import resolve
from muscle_fmu.model.stimulus import Charge, voltage_steps

MUSCLE = {"k_s0": 1e3, "a_mc2": 0.0}


def reference_work(loop: workloop.Loop, params: dict) -> np.ndarray:
    """Net work per cycle from the reference's equations with the work as a third state,
    dW/dt = f v_in (f = k_s (x_ce - x_in)), integrated by Radau at rtol 1e-12 over pieces
    ending at every knot and every breakpoint of the stimulus."""
    p = resolve({**params, "mechanics": 1.0, "amplitude": 0.0})
    charge = Charge.build(p, voltage_steps(p, loop.v_ext_steps()))
    length = reference.Length(*loop.knots())
    rhs = reference.rhs_factory(p, charge, length)

    def with_work(t, y):
        x, v = length.at(t)
        ks = eq.k_s(eq.active(y[0], y[1], 1.0, p)[0], p)
        return [*rhs(t, y[:2]), eq.end_tension(y[1], ks, x) * v]

    stops = [loop.cycle_start(k) for k in range(loop.cycles + 1)]
    pts = sorted(set(reference.breakpoints(p, charge, loop.stop_time)) | set(length.breaks(loop.stop_time, False))
                 | set(stops))
    y = np.array([0.0, eq.rest_x_ce(p, 0.0, length.at(0.0)[0]), 0.0])
    at = {}
    for a, b in zip(pts[:-1], pts[1:]):
        sol = solve_ivp(with_work, (a, b), y, method="Radau", rtol=1e-12, atol=[1e-13, 1e-15, 1e-18])
        y = sol.y[:, -1]
        at[b] = y[2]
    at[stops[0]] = at.get(stops[0], 0.0)
    return np.diff([at[s] for s in stops])


@pytest.mark.parametrize("shape,phase", [pytest.param("sine", -0.1, marks=pytest.mark.slow), ("triangle", 0.3)])
def test_net_work_equals_an_independent_integration_of_the_reference(native, shape, phase):
    """(The sine, 400 knots of pieces for the reference: 39 s, runs with -m slow; measured
    equal within 1e-6 relative too.)"""
    loop = workloop.Loop(shape=shape, phase=phase, cycles=2, frequency=8.0, lead=0.05)
    got = workloop.run(loop, MUSCLE, native).work
    want = reference_work(loop, MUSCLE)
    assert np.abs(got - want).max() <= 1e-6 * np.abs(want).max(), (got, want)
    assert np.abs(want).min() > 1e-5          # a loop with work in it


def test_a_passive_loop_dissipates_what_a_maxwell_element_does(native):
    """No pulses, no force-length: the series spring k_s and the damper c = c_0 + a_mc1 f_ce(0)
    in series (a Maxwell element) under x = A cos(w t) dissipate pi A^2 k_s w tau / (1 + (w tau)^2)
    per cycle, tau = c / k_s, once the start's transient (tau = 2.3 ms) is gone. The sine is a
    200-knot polyline: within 2e-3 of the true sine's work."""
    loop = workloop.Loop(pulses=0, cycles=3, frequency=20.0, amplitude=2e-3)
    p = resolve({**MUSCLE, "mechanics": 1.0, "a_ms": 0.0})
    r = workloop.run(loop, {**MUSCLE, "a_ms": 0.0}, native)
    ks, c = p["k_s0"], p["c_0"] + p["a_mc1"] * eq.f_ce(0.0, p)
    w, tau = 2 * math.pi * loop.frequency, c / p["k_s0"]
    dissipated = math.pi * loop.amplitude ** 2 * ks * w * tau / (1 + (w * tau) ** 2)
    assert r.work[-1] == pytest.approx(-dissipated, rel=2e-3)


def test_work_is_positive_when_the_burst_leads_shortening_and_negative_in_lengthening(native):
    """Josephson's work-phase relation: a burst just before shortening does positive work, one
    in the lengthening half negative work; and the steady cycles repeat (the last two within
    1e-4 relative)."""
    early = workloop.run(workloop.Loop(phase=-0.1, cycles=3), MUSCLE, native)
    late = workloop.run(workloop.Loop(phase=0.4, cycles=3), MUSCLE, native)
    assert early.work[-1] > 0.0 > late.work[-1]
    assert early.work[-1] == pytest.approx(early.work[-2], rel=1e-4)
    assert np.allclose(early.power, early.work * 5.0)


def test_loop_settings_are_checked():
    for kw, text in (({"shape": "square"}, "shape 'square'"), ({"frequency": 0.0}, "frequency = 0.0"),
                     ({"width": 0.02}, "width = 0.02 s must be shorter"),
                     ({"pulses": 30}, "a burst of 30 pulses"), ({"phase": -1.0}, "phase = -1")):
        with pytest.raises(ModelError, match=text):
            workloop.Loop(**kw).check()


def test_workloop_command_writes_the_trace_the_loops_and_the_sweep(fmu_path, tmp_path, capsys):
    from muscle_fmu.cli import main
    out, png = tmp_path / "wl.csv", tmp_path / "wl.png"
    assert main(["workloop", "--fmu", str(fmu_path), "--set", "k_s0=1000", "--phase", "-0.1", "--out", str(out),
                 "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert "net work [J]" in text and png.stat().st_size > 10_000
    table = np.genfromtxt(out, delimiter=",", names=True)
    assert set(table["cycle"]) == {0, 1, 2, 3} and table["f"].max() > 0.5
    sweep = tmp_path / "sweep.csv"
    assert main(["workloop", "--fmu", str(fmu_path), "--set", "k_s0=1000", "--sweep", "phase=-0.2:0.4:4",
                 "--out", str(sweep), "--workers", "1", "--quiet"]) == 0
    rows = np.genfromtxt(sweep, delimiter=",", names=True)
    assert len(rows) == 4 and rows["mean_net_work_J"][0] > 0 > rows["mean_net_work_J"][-1]
    assert main(["workloop", "--fmu", str(fmu_path), "--sweep", "colour=1,2", "--out", str(sweep)]) == 2
    assert "--sweep colour: expected one of phase" in capsys.readouterr().err
