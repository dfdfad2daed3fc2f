"""build/structure.fmu (issue 26, item 1): a mass on a spring and a damper, a small native C
Co-Simulation FMU. Checked against closed-form solutions of m x'' = f - k (x - x_rest) - d x',
for its energy balance, its refusals and its memory (the generic C master under valgrind)."""
import math
import os
import shutil
import subprocess
import zipfile

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from muscle_fmu.fmu import build
from muscle_fmu.model.protocols import project_root
from muscle_fmu.control import closed_loop as loop
from muscle_fmu.bodies.structure import variables
from fmu_util import Log

VR = {r[0]: r[1] for r in variables()}
OUT = ["x", "v", "e_kin", "e_spring", "e_diss", "w_in"]


@pytest.fixture(scope="module")
def structure(structure_fmu):
    return structure_fmu


def simulate(path, start, stop=0.5, h=1e-4, inputs=None):
    return fmpy.simulate_fmu(str(path), stop_time=stop, output_interval=h, step_size=h, start_values=start,
                             output=OUT, input=inputs)


def test_valid_and_exports_only_fmi2(structure, tmp_path):
    assert validate_fmu(str(structure)) == []
    with zipfile.ZipFile(structure) as z:
        z.extract("binaries/linux64/structure.so", tmp_path)
    syms = subprocess.run(["nm", "-D", "--defined-only", str(tmp_path / "binaries/linux64/structure.so")],
                          capture_output=True, text=True, check=True).stdout.split()
    exported = {s for s in syms if s.startswith(("fmi", "sc_", "expm"))}
    assert exported and all(s.startswith("fmi2") for s in exported)


@pytest.mark.parametrize("m, k, d", [(0.02, 100.0, 0.1), (0.02, 100.0, 4.0), (0.01, 50.0, 2 * math.sqrt(0.5))])
def test_free_vibration_is_the_closed_form(structure, m, k, d):
    """Under-, over- and critically damped: x(t) from the characteristic roots, within 1e-12 m."""
    r = simulate(structure, {"m": m, "k": k, "d": d, "x_rest": 0.002, "x_start": 0.012, "v_start": -0.3})
    t, x0, v0 = r["time"], 0.01, -0.3                 # about the rest position
    disc = (d / (2 * m)) ** 2 - k / m
    a = -d / (2 * m)
    if abs(disc) < 1e-9:
        x = np.exp(a * t) * (x0 + (v0 - a * x0) * t)
    elif disc > 0:
        r1, r2 = a + math.sqrt(disc), a - math.sqrt(disc)
        c2 = (v0 - r1 * x0) / (r2 - r1)
        x = (x0 - c2) * np.exp(r1 * t) + c2 * np.exp(r2 * t)
    else:
        w = math.sqrt(-disc)
        x = np.exp(a * t) * (x0 * np.cos(w * t) + (v0 - a * x0) / w * np.sin(w * t))
    assert np.abs(r["x"] - 0.002 - x).max() <= 1e-12


def test_a_free_mass_under_a_force_is_uniform_acceleration(structure):
    """k = 0, d = 0: x = x0 + v0 t + f t^2 / (2 m) exactly; the work done is the kinetic energy."""
    inputs = np.array([(0.0, 0.3)], dtype=[("time", float), ("f", float)])
    r = simulate(structure, {"m": 0.05, "k": 0.0, "d": 0.0, "v_start": 0.1}, stop=0.2, inputs=inputs)
    t = r["time"]
    assert np.abs(r["x"] - (0.1 * t + 0.3 * t * t / 0.1)).max() <= 1e-14
    assert np.abs(r["w_in"] - (r["e_kin"] - 0.5 * 0.05 * 0.01)).max() <= 1e-14


def test_energy_balances_under_a_varying_force(structure):
    """The work of the held force equals the kinetic and spring energy plus the damper's
    dissipation (integrated separately: Gauss-Legendre over the exact velocity) within 1e-12
    relative of the work; and the dissipation equals an independent trapezoid sum of d v^2."""
    t_in = np.arange(0, 0.5, 1e-3)
    inputs = np.array(list(zip(t_in, 0.5 * np.sin(2 * np.pi * 9 * t_in) ** 2)), dtype=[("time", float), ("f", float)])
    r = simulate(structure, {"m": 0.02, "k": 100.0, "d": 0.3}, h=1e-4, inputs=inputs)
    balance = r["w_in"] - (r["e_kin"] + r["e_spring"] + r["e_diss"])
    assert np.abs(balance).max() <= 1e-12 * np.abs(r["w_in"]).max()
    fine = simulate(structure, {"m": 0.02, "k": 100.0, "d": 0.3}, h=1e-6, inputs=inputs)
    trapezoid = np.concatenate([[0.0], np.cumsum(0.3 * 0.5 * (fine["v"][1:] ** 2 + fine["v"][:-1] ** 2) * 1e-6)])
    assert abs(np.interp(0.5, fine["time"], trapezoid) - r["e_diss"][-1]) <= 1e-6 * r["e_diss"][-1]


@pytest.mark.parametrize("values, message", [
    ({"m": 0.0}, "structure: m = 0 kg; expected 0 < m <= 1000 kg"),
    ({"k": -1.0}, "structure: k = -1; expected 0 <= k <= 1e9"),
    ({"d": float("inf")}, "fmi2SetReal: d = inf; expected a finite number"),
    ({"x_start": 2e3}, "structure: x_start = 2000; expected |x_start| <= 1000"),
    ({"f": 2e4}, "fmi2SetReal: f = 20000 N; expected |f| <= 10000 N"),
])
def test_bad_values_are_refused_naming_the_variable(structure, tmp_path, values, message):
    log = Log()
    slave = loop._Slave(structure, "structure", str(tmp_path), log.callbacks)
    with pytest.raises(FMICallException):
        slave.start(values)
    assert message in log.text()
    slave.close(terminate=False)


def test_a_parameter_cannot_change_while_stepping(structure, tmp_path):
    log = Log()
    slave = loop._Slave(structure, "structure", str(tmp_path), log.callbacks)
    slave.start({})
    slave.fmu.doStep(0.0, 1e-3)
    with pytest.raises(FMICallException):
        slave.set("k", 5.0)
    assert "fmi2SetReal: k (value reference 1) is a fixed parameter" in log.text()
    with pytest.raises(FMICallException):
        slave.fmu.getReal([99])
    assert "value reference 99 is not a Real of this FMU" in log.text()
    with pytest.raises(FMICallException):
        slave.fmu.doStep(1e-3, -1.0)
    slave.close()


def test_a_step_that_would_run_away_is_refused_and_nothing_moves(structure, tmp_path):
    log = Log()
    slave = loop._Slave(structure, "structure", str(tmp_path), log.callbacks)
    slave.start({"m": 1e-6, "k": 0.0, "d": 0.0})
    slave.set("f", 1e4)
    with pytest.raises(FMICallException):
        slave.fmu.doStep(0.0, 1.0)
    assert "the mass would reach" in log.text()
    assert slave.get("x", "v") == [0.0, 0.0]
    slave.close(terminate=False)


def test_the_library_is_clean_under_valgrind(structure, tmp_path):
    """The generic C master (tests/harness/cs_driver.c) through a whole life cycle."""
    if not shutil.which("valgrind"):
        if os.environ.get("MUSCLE_FMU_REQUIRE_VALGRIND"):
            pytest.fail("valgrind is required here (.ci/run installs it) but was not found")
        pytest.skip("valgrind not installed (CI installs it)")
    harness = project_root() / "tests" / "harness"
    exe = tmp_path / "cs_driver"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{build.fmi_headers()}", f"-I{harness}",
                    "-o", str(exe), str(harness / "cs_driver.c"), "-ldl"], check=True)
    with zipfile.ZipFile(structure) as z:
        z.extract("binaries/linux64/structure.so", tmp_path)
        guid = fmpy.read_model_description(str(structure)).guid
    done = subprocess.run(["valgrind", "--error-exitcode=9", "--leak-check=full", str(exe),
                           str(tmp_path / "binaries/linux64/structure.so"), guid, str(VR["x"]), "1e-3", "0.1",
                           f"{VR['x_start']}=0.01"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "ERROR SUMMARY: 0 errors" in done.stderr
    rows = np.array([list(map(float, line.split())) for line in done.stdout.splitlines()])
    a, w = -0.1 / (2 * 0.02), math.sqrt(100 / 0.02 - (0.1 / (2 * 0.02)) ** 2)    # the defaults' roots
    t = rows[:, 0]
    assert len(rows) == 100
    assert np.abs(rows[:, 1] - 0.01 * np.exp(a * t) * (np.cos(w * t) - a / w * np.sin(w * t))).max() <= 1e-12


NASTY = [float("nan"), float("inf"), -float("inf"), 1e308, -1e308, 0.0, -1.0, 1e-300, 5e3, 2e4]


def test_random_call_sequences(structure, tmp_path):
    """The structure FMU under random call sequences (hypothesis, fixed seed; its own short
    fuzz, in process: the C code is one file): every call returns OK or Error (fmpy raises on
    Error), never with a non-finite output after OK, a refused call changes nothing, and after
    any Error fmi2Reset gives a working instance again."""
    from hypothesis import HealthCheck, given, seed, settings
    from hypothesis import strategies as st
    log = Log()
    slave = loop._Slave(structure, "structure", str(tmp_path), log.callbacks)
    fmu, counted = slave.fmu, [0]
    vrs = st.one_of(st.integers(0, len(VR) - 1), st.sampled_from([len(VR), 999]))
    values = st.one_of(st.sampled_from(NASTY), st.floats(-1e3, 1e3))
    calls = st.lists(st.one_of(
        st.tuples(st.just("set"), vrs, values), st.tuples(st.just("get"), vrs, st.just(0.0)),
        st.tuples(st.just("step"), st.just(0), st.one_of(st.sampled_from([1e-4, 1.0, 1e308, 0.0, -1.0,
                                                                          float("nan")]), st.floats(1e-6, 0.1))),
        st.tuples(st.just("reset"), st.just(0), st.just(0.0))), min_size=20, max_size=60)

    def state_of():
        return fmu.getReal(list(range(VR["x"], VR["w_in"] + 1)))

    @seed(20261221)
    @settings(max_examples=150, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
    @given(st.booleans(), calls)
    def one(init, sequence):
        fmu.reset()
        fmu.setupExperiment(startTime=0.0)
        if init:
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
        t = 0.0
        for kind, vr, value in sequence:
            counted[0] += 1
            try:
                before = state_of()
                if kind == "set":
                    fmu.setReal([vr], [value])
                elif kind == "get":
                    assert all(np.isfinite(fmu.getReal([vr])))
                elif kind == "step":
                    fmu.doStep(t, value)
                    t += value
                    assert all(np.isfinite(state_of()))
                else:
                    fmu.reset()
                    fmu.setupExperiment(startTime=0.0)
                    t = 0.0
            except FMICallException:
                assert state_of() == before                  # refused: nothing moved
                fmu.reset()                                  # and the instance comes back
                fmu.setupExperiment(startTime=0.0)
                fmu.enterInitializationMode()
                fmu.exitInitializationMode()
                fmu.doStep(0.0, 1e-3)
                assert state_of()[0] == 0.0
                t = 1e-3
                log.clear()
    try:
        one()
    finally:
        slave.close(terminate=False)
    print(f"structure fuzz: {counted[0]} calls")
    assert counted[0] >= 3000        # 150 sequences of 20-60 calls
