"""The actuator as an FMI system (issue 26, items 2 and 3): the muscle at an imposed length
pulling the structure FMU, in build/actuator.ssp under fmpy's SSP master and libcosim,
against the monolithic reference (the reference muscle and the body in one Radau solve);
the energy balance; the same body as a MuJoCo slider against the SSP system; and the body as
a Model Exchange host's own states, beside the FMU's.

The masters couple by zero-order hold at the communication points (each FMU steps with the
other's value at the step's start), so their error is first order in the step: measured
(the paper's tetanus, 20 g on 100 N/m, docs/bodies.md) 4.5e-6 m of a 7.2e-3 m peak at
1e-4 s and 5.3e-5 m at 1e-3 s, and a work defect of 2.5e-6 and 2.3e-5 J of the muscle's largest
work, 2.5e-3 J; the limits below are those with a margin of 1.5 to 2."""
import numpy as np
import pytest

from muscle_fmu.model import reference as R
from muscle_fmu.bodies import actuator as A

PEAK = 7.19e-3            # m: the reference's largest displacement (checked below)
LIMITS = {1e-4: (7e-6, 3.5e-3, 2e-3), 1e-3: (8e-5, 0.045, 2e-2)}   # x [m], f [N], work defect (of max W)


@pytest.fixture(scope="module")
def ref():
    return A.reference()


@pytest.fixture(scope="module")
def systems(fmu_path, structure_fmu, tmp_path_factory):
    d = tmp_path_factory.mktemp("actuator")
    structure = structure_fmu
    return {h: A.write_ssp(d / f"actuator_{h:g}.ssp", fmu_path, structure, step=h) for h in A.STEPS}


def test_the_reference_balances_energy_within_1e_6_relative(ref):
    """The muscle's work (the integral of f v, a state of its own) equals the body's kinetic
    and spring energy plus the dissipation (the integral of d v^2): measured 2e-10 relative."""
    assert abs(ref["x"].max() - PEAK) < 0.01 * PEAK
    assert np.abs(ref.balance()).max() <= 1e-6 * np.abs(ref["w_muscle"]).max()
    assert ref["w_muscle"][-1] > 0.0 and ref["e_diss"][-1] > 0.0


def test_the_reference_converges_in_its_tolerance(ref):
    fine = A.reference(rtol=1e-12, t_stop=0.2)
    n = len(fine["time"])
    assert np.abs(fine["x"] - ref["x"][:n]).max() <= 1e-10
    assert np.abs(fine["f"] - ref["f"][:n]).max() <= 1e-8


def test_on_a_rigid_mount_the_reference_is_the_isometric_muscle():
    """A stiff body (1e7 N/m) holds the end within f/k: the muscle is then the reference
    model's own imposed-length muscle at a fixed length, to k_s f_max / k (7e-5 N)."""
    body = A.at_rest(None, {"m": 0.1, "k": 1e7, "d": 100.0})
    held = A.reference(body=body, t_stop=0.15)
    iso = R.simulate({**A.MUSCLE, "x_in": body["x_start"]}, t_stop=0.15, dt_out=1e-4)
    bound = A.MUSCLE["k_s0"] * np.abs(iso["f"]).max() / body["k"]
    assert 0.1 * bound < np.abs(held["f"] - iso["f"]).max() <= bound


def test_the_system_starts_at_rest(ref):
    """The spring's rest moves so that it balances the resting muscle (-1.9 % of f_max) at x = 0."""
    start = A.at_rest(None, None)
    assert start["x_start"] == 0.0
    assert abs(-start["x_rest"] * A.BODY["k"] - A.rest_force(R.resolve(A.MUSCLE), 0.0)) < 1e-15
    assert np.abs(ref["x"][:20]).max() < 1e-12                         # before the dead time


@pytest.mark.parametrize("master", ["fmpy", "libcosim"])
@pytest.mark.parametrize("h", A.STEPS)
def test_the_ssp_follows_the_reference(ref, systems, master, h):
    run = A.run_fmpy if master == "fmpy" else A.run_libcosim
    m = run(systems[h], h)
    assert abs(m["time"][-1] - A.STOP) < 1e-9
    lim_x, lim_f, lim_w = LIMITS[h]
    assert np.abs(m["x"] - np.interp(m["time"], ref["time"], ref["x"])).max() <= lim_x
    assert np.abs(m["f"] - np.interp(m["time"], ref["time"], ref["f"])).max() <= lim_f
    # the body's own books balance to rounding; the muscle's work (trapezoid of f v at the
    # communication points) differs from what the held force did by the coupling's defect
    body = m["e_kin"] + m["e_spring"] + m["e_diss"] - m["e_kin"][0] - m["e_spring"][0]
    w_ref = np.abs(ref["w_muscle"]).max()
    assert np.abs(m.balance()).max() <= lim_w * w_ref
    assert np.abs(body - np.interp(m["time"], ref["time"], ref["w_muscle"])).max() <= lim_w * w_ref


@pytest.mark.parametrize("x_start", [0.0, 0.05])
def test_both_masters_start_from_the_systems_initial_state(fmu_path, structure_fmu, tmp_path, x_start):
    """The SSP binds every input's start (the muscle's end where the body starts, the body's
    force the resting muscle's) and fmpy's master starts its connectors from the outputs after
    initialisation: fmpy and libcosim then agree to rounding (measured 3.3e-16 m, 7.9e-14 N at
    50 mm; fmpy's own simulate_ssp, which starts every connector at 0, 5.2e-7 m and 1.3e-4 N at
    0 and 0.4 mm and 48 N at 50 mm), and both follow the monolithic reference as at x_start 0."""
    h = 1e-4
    ssp = A.write_ssp(tmp_path / "a.ssp", fmu_path, structure_fmu, body={"x_start": x_start}, step=h)
    fm, lc = A.run_fmpy(ssp, h), A.run_libcosim(ssp, h)
    assert np.abs(np.interp(lc["time"], fm["time"], fm["x"]) - lc["x"]).max() <= 1e-12
    assert np.abs(np.interp(lc["time"], fm["time"], fm["f"]) - lc["f"]).max() <= 1e-9
    ref = A.reference(None, {"x_start": x_start})
    lim_x, lim_f, _ = LIMITS[h]
    assert np.abs(lc["x"] - np.interp(lc["time"], ref["time"], ref["x"])).max() <= lim_x
    assert np.abs(lc["f"] - np.interp(lc["time"], ref["time"], ref["f"])).max() <= lim_f


def test_the_coupling_error_is_first_order(ref, systems):
    err = {}
    for h in A.STEPS:
        m = A.run_libcosim(systems[h], h)
        err[h] = np.abs(m["x"] - np.interp(m["time"], ref["time"], ref["x"])).max()
    assert 5.0 < err[1e-3] / err[1e-4] < 20.0


@pytest.mark.parametrize("backend", ["batch", "fmu"])
def test_a_mujoco_slider_gives_the_ssp_motion(systems, fmu_path, backend):
    """The same body as a MuJoCo slider (RK4, the muscle's force held over a physics step as
    the masters hold it): within 1e-9 m and 1e-6 N of libcosim at 1e-4 s (measured 6e-11 m,
    1.9e-8 N: RK4 against the structure FMU's exact step)."""
    pytest.importorskip("mujoco")
    from muscle_fmu.bodies.mujoco_muscle import run_slider
    h = 1e-4
    lc = A.run_libcosim(systems[h], h)
    mj = run_slider(A.at_rest(None, None), A.MUSCLE, A.STOP, h, fmu_path, backend)
    assert np.abs(np.interp(lc["time"], mj["time"], mj["x"]) - lc["x"]).max() <= 1e-9
    assert np.abs(np.interp(lc["time"], mj["time"], mj["f"]) - lc["f"]).max() <= 1e-6


def test_bad_systems_are_refused(fmu_path, structure_fmu, tmp_path):
    with pytest.raises(A.eq.ModelError, match="body parameter 'mass': expected one of m, k, d"):
        A.write_ssp(tmp_path / "a.ssp", fmu_path, structure_fmu, body={"mass": 1.0})
    with pytest.raises(A.eq.ModelError, match="expected m > 0"):
        A.reference(body={"m": 0.0})
    with pytest.raises(A.eq.ModelError, match="needs mechanics = 1"):
        A.reference(muscle={"mechanics": 0.0})
    with pytest.raises(A.eq.ModelError, match="no such FMU"):
        A.write_ssp(tmp_path / "a.ssp", tmp_path / "none.fmu", fmu_path)
    assert not (tmp_path / "a.ssp").exists()


def model_exchange_actuator(unzipped, body, rtol=1e-6, t_stop=0.4):
    """A Model Exchange host of the actuator: the FMU's state x_ce - x_in and the body's x, v
    in one CVode (fmpy's wrapper) at rtol; the body's states drive x_in, v_in at every
    evaluation, the FMU's time events handled in Event Mode. The force on the reference's grid."""
    import math
    from ctypes import c_double
    from fmpy.sundials import CVodeSolver
    from fmu_util import open_fmu, start
    from muscle_fmu.model.variables import VALUE_REFERENCE as VR
    fmu = open_fmu(unzipped, "ME", name="me_actuator")
    start(fmu, {**A.MUSCLE, "x_in": body["x_start"], "v_in": body["v_start"]})
    mx = (c_double * 2)()          # the muscle's states: x_ce_rel, fd
    ends = [body["x_start"], body["v_start"]]

    def set_x(x, n):
        ends[:] = [x[2], x[3]]
        fmu.setReal([VR["x_in"], VR["v_in"]], ends)   # the end first: the state is counted from it
        mx[0], mx[1] = x[0], x[1]
        fmu.setContinuousStates(mx, 2)

    def get_x(x, n):
        fmu.getContinuousStates(mx, 2)
        x[0], x[1], x[2], x[3] = mx[0], mx[1], ends[0], ends[1]

    def get_dx(dx, n):
        fmu.getDerivatives(mx, 2)
        f = fmu.getReal([VR["f"]])[0]
        dx[0], dx[1], dx[2] = mx[0], mx[1], ends[1]
        dx[3] = (f - body["k"] * (ends[0] - body["x_rest"]) - body["d"] * ends[1]) / body["m"]

    def nominals(x, n):
        x[0], x[1], x[2], x[3] = 1e-4, 0.1, 1e-3, 1e-2

    def events():
        while True:
            r = fmu.newDiscreteStates()
            if not r[0]:
                return r[5] if r[4] else math.inf

    nxt = events()
    fmu.enterContinuousTimeMode()
    no_input = type("NoInput", (), {"apply": lambda self, t: None})()   # the host sets x_in, v_in itself
    solver = CVodeSolver(nx=4, nz=1, get_x=get_x, set_x=set_x, get_dx=get_dx, get_z=fmu.getEventIndicators,
                         get_nominals=nominals, set_time=fmu.setTime, input=no_input, startTime=0.0,
                         relativeTolerance=rtol, maxNumSteps=100000)
    t, k, f = 0.0, 1, [fmu.getReal([VR["f"]])[0]]
    while k * 1e-4 <= t_stop + 1e-12:
        t_out = k * 1e-4
        _, _, t = solver.step(t, min(t_out, nxt))
        fmu.setTime(t)
        if abs(t - nxt) <= 1e-13:
            fmu.enterEventMode()
            nxt = events()
            fmu.enterContinuousTimeMode()
            solver.reset(t)
        if abs(t - t_out) <= 1e-13:
            f.append(fmu.getReal([VR["f"]])[0])
            k += 1
    fmu.terminate()
    return np.array(f)


@pytest.mark.parametrize("x_start", [0.0, 0.05])
def test_a_body_in_a_model_exchange_host_follows_the_reference(unzipped, x_start):
    """The body's position and velocity are the host's states, so v_in is continuous and the
    FMU's state x_ce - x_in has no steps to cross: CVode at rtol 1e-6 within 1e-5 N of the
    monolithic reference on the paper's tetanus, whether the body sits at 0 or 50 mm
    (measured 4.9e-6 and 5.9e-6 N of a 0.70 N peak; with x_ce as the FMU's state, before,
    1.8e-5 and 1.65e-4 N)."""
    body = A.at_rest(None, {"x_start": x_start})
    ref = A.reference(body=body, t_stop=0.4, rest=False)
    got = model_exchange_actuator(unzipped, body)
    assert len(got) == len(ref["f"])
    assert np.abs(got - ref["f"]).max() <= 1e-5
    assert ref["f"].max() > 0.3
