"""closed-loop --controller mpc (issue 15, item 4): receding-horizon plans on the model, the
plant the muscle FMU in fmpy, when the plant differs from the controller's model; compared
with the PI loop on the same plant."""
import numpy as np

from muscle_fmu import cli, parallel
from muscle_fmu.plan import mpc, planner, targets
from muscle_fmu.control import closed_loop as loop
from muscle_fmu.control.systems import build_system

LEVEL = 0.35
STEP = f"step:{LEVEL}@0.1"


def test_mpc_tracks_a_plant_with_a_weaker_muscle(fmu_path):
    """The plant's f_max is 20 % below the model's: the offset correction makes the pulse-period
    means settle on the level (measured 0.02 mN mean, 0.23 mN worst from 0.5 s), with
    amplitudes above those of the open-loop plan on the model (which the weaker plant would
    follow short of the level)."""
    library = parallel.library_bytes(fmu_path)
    trace, given, plans = mpc.run(fmu_path, library, STEP, 1.0, {}, {"f_max": 0.8 * 0.704})
    e = mpc.errors(trace, 0.5)
    assert e["worst_period_error_N"] <= 0.01 * LEVEL
    assert plans == len(given.onsets) == 50
    t = np.arange(1, 1001) * 1e-3
    open_loop = planner.plan(targets.sampled(STEP, t), t, {}, library, planner.PlanConfig(workers=1))
    late = (given.onsets >= 0.6) & (given.onsets < 0.8)
    planned = open_loop.schedule.amplitudes[(open_loop.schedule.onsets >= 0.6) & (open_loop.schedule.onsets < 0.8)]
    assert given.amplitudes[late].mean() > planned.mean() + 0.01


def test_mpc_holds_a_tiring_plant_better_than_pi(fmu_path):
    """The plant's SR store is on (k_sr 0.05 L/mol, tau_sr 1 s), the controller's model has
    none: MPC stays within 3 % of the level from 0.5 s to 1.2 s (measured worst 4.3 mN, 1.2 %,
    over 1.5 s), and its mean pulse-period error is below the PI loop's on the same plant."""
    plant = {"k_sr": 0.05, "tau_sr": 1.0}
    trace, _, _ = mpc.run(fmu_path, parallel.library_bytes(fmu_path), STEP, 1.2, {}, plant)
    e = mpc.errors(trace, 0.5)
    controller, _ = build_system(fmu_path.parent, fmu_path)
    pi = loop.run_plain(fmu_path, controller, 1.2, 1e-3, plant, loop.parse_target(STEP))
    e_pi = mpc.errors(pi, 0.5)
    print(f"store on: MPC {1e3 * e['period_mean_error_N']:.2f} / {1e3 * e['worst_period_error_N']:.2f} mN, "
          f"PI {1e3 * e_pi['period_mean_error_N']:.2f} / {1e3 * e_pi['worst_period_error_N']:.2f} mN")
    assert e["worst_period_error_N"] <= 0.03 * LEVEL
    assert e["period_mean_error_N"] < e_pi["period_mean_error_N"]


def test_the_pulses_a_pi_loop_gave_are_read_from_its_trace():
    """pi_pulses: the controller output of the step that ends at each onset (the muscle reads
    it when the next step starts, at the onset); none before the first step."""
    t = np.arange(1, 101) * 1e-3
    tr = loop.LoopTrace(t, np.zeros(100), t * 10.0, np.zeros(100), np.zeros(100), 0.0)
    s = mpc.pi_pulses(tr, 0.1)
    assert np.allclose(s.onsets, [0.0, 0.02, 0.04, 0.06, 0.08])
    assert np.allclose(s.amplitudes, [0.0, 0.2, 0.4, 0.6, 0.8])     # the rows that end at each onset


def test_closed_loop_mpc_from_the_command_line(capsys):
    assert cli.main(["closed-loop", "--controller", "mpc", "--stop-time", "0.3", "--plant-set",
                     "f_max=0.56"]) == 0
    out = capsys.readouterr().out
    assert "master python (mpc)" in out and "charge" in out and "plans" in out
