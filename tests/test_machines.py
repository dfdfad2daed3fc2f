"""The machines the stimulation drives (issue 26, item 4), as MuJoCo models coupled to the
muscle: physics, not numbers copied from a run. No stimulation, no motion; the flapper's
amplitude grows with the pulse amplitude to saturation and falls where the twitches fuse;
its energy is conserved without fluid and losses; the PI law holds a flapping amplitude; the
walker does not walk on equal feet, walks the other way with its feet swapped, and its speed
rises with the frequency until fused twitches stop the legs from cycling."""
import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from muscle_fmu import cli                                          # noqa: E402
from muscle_fmu.bodies.machines import command, common, flapper, walker   # noqa: E402


@pytest.fixture(scope="module")
def native(fmu_path):
    from muscle_fmu.fmu.native import NativeModel
    nm = NativeModel(fmu_path)
    yield nm
    nm.close()


def flap(native, duration=1.0, **stim):
    return flapper.run(stim, duration=duration, native=native).summary


def test_no_stimulation_no_motion(native):
    """Below the threshold the resting muscle's force is held by the pre-loaded springs."""
    f = flapper.run({"amplitude": 0.0}, duration=0.3, native=native)
    assert np.abs(f.columns["angle"]).max() <= 1e-12 and np.abs(f.columns["thrust"]).max() <= 1e-12
    w = walker.run({"amplitude": 0.0}, duration=0.3, native=native)
    assert np.abs(w.columns["centre_x"] - w.columns["centre_x"][0]).max() <= 1e-9


def test_the_flap_grows_with_the_pulse_amplitude_to_saturation(native):
    """0 below the 3.38 V threshold, rising above it, and the last 1.6 V add less than a
    quarter of what the first 0.4 V above threshold gave (recruitment saturates)."""
    amps = [flap(native, frequency=5.0, amplitude=v)["amplitude_rad"] for v in (3.3, 3.6, 4.0, 5.0, 6.6)]
    assert amps[0] == 0.0
    assert all(b > a for a, b in zip(amps, amps[1:]))
    assert amps[4] - amps[3] < 0.25 * (amps[2] - amps[0])
    assert amps[4] < flapper.THETA_MAX                  # a twitch stays below the isometric bend


def test_the_flap_follows_the_frequency_and_falls_where_twitches_fuse(native):
    slow, mid, fused = (flap(native, frequency=f) for f in (5.0, 10.0, 20.0))
    for s, f in ((slow, 5.0), (mid, 10.0), (fused, 20.0)):
        assert abs(s["frequency_hz"] - f) < 0.3
    assert fused["amplitude_rad"] < 0.2 * slow["amplitude_rad"]
    assert fused["mean_angle_rad"] < 2 * slow["mean_angle_rad"] < 0.0    # held bent instead
    assert mid["thrust_n"] > 0.0                                         # the flapping pushes along +x


def test_without_fluid_there_is_no_thrust(native):
    s = flapper.run({"frequency": 10.0}, duration=0.5, fluid=False, native=native)
    assert np.abs(s.columns["thrust"]).max() == 0.0 and s.summary["amplitude_rad"] > 0.1


def test_energy_is_conserved_without_fluid_and_losses(native):
    """The work the muscle's held force does on the tendon, f_k (L_k - L_k+1) summed over the
    physics steps, equals MuJoCo's kinetic and potential energy gain (RK4, no damping, no
    fluid) within 1e-3 relative (measured 1.4e-4)."""
    c = flapper.run({"frequency": 8.0}, duration=0.6, lossless=True, native=native).columns
    held = np.concatenate([[c["f"][0]], c["f"][:-1]])             # step k holds the force at its start
    work = np.cumsum(-held[1:] * np.diff(c["tendon_length"]))
    gain = c["energy"][1:] - c["energy"][0]
    assert np.abs(gain).max() > 1e-4
    assert np.abs(work - gain).max() <= 1e-3 * np.abs(gain).max()


def test_the_pi_law_holds_a_flapping_amplitude(native):
    """Target 0.08 rad at 10 Hz: the last half second's periods within 0.005 rad of it."""
    r = command.run_one("flapper", {"frequency": 10.0}, {}, 3.0, native=native, target=0.08)
    t, a = r.columns["time"], r.columns["angle"]
    held = [common.period_amplitude(t, a, 0.1, int(round(s / flapper.DT))) for s in np.arange(2.6, 3.0, 0.1)]
    assert np.abs(np.array(held) - 0.08).max() <= 0.005
    with pytest.raises(command.ModelError, match="only the flapper"):
        command.run_one("walker", {}, {}, 0.1, native=native, target=0.1)


def test_equal_feet_do_not_walk_and_swapped_feet_walk_back(native):
    """The skeleton is its own mirror image: with equal feet the midpoint stays (to rounding);
    swapping the gripping and the slipping foot reverses the walk exactly."""
    ahead = walker.run({"frequency": 4.0}, duration=1.5, native=native).summary
    back = walker.run({"frequency": 4.0}, duration=1.5, rear_friction=walker.SLIP, front_friction=walker.GRIP,
                      native=native).summary
    for mu in (walker.SLIP, walker.GRIP):
        equal = walker.run({"frequency": 4.0}, duration=1.5, rear_friction=mu, front_friction=mu, native=native)
        assert abs(equal.summary["distance_m"]) <= 1e-9 and equal.summary["stroke_m"] > 1e-4
    assert ahead["distance_m"] > 3e-4                               # towards the slipping foot
    assert abs(back["distance_m"] + ahead["distance_m"]) <= 1e-6 * ahead["distance_m"]


def test_the_walk_speeds_up_with_frequency_until_twitches_fuse(native):
    speeds = {f: walker.run({"frequency": f}, duration=2.0, native=native).summary for f in (2.0, 4.0, 6.0, 20.0)}
    s = [speeds[f]["speed_m_per_s"] for f in (2.0, 4.0, 6.0)]
    assert 0.0 < s[0] < s[1] < s[2]
    fused = speeds[20.0]
    assert fused["stroke_m"] < 0.01 * speeds[2.0]["stroke_m"]       # the legs no longer cycle
    assert abs(fused["speed_m_per_s"]) < 0.05 * s[2]


def test_the_walk_speed_spans_whole_cycles_however_short_the_run(native):
    """5 Hz: over 0.5 s (one cycle in the train, between its last two onsets) the speed is the
    2 s run's within 25 % (measured 0.98 against 0.88 mm/s; taken between the last half's
    ends it was -4.06); over 0.15 s there is no whole cycle, and the summary says so."""
    long = walker.run({"frequency": 5.0}, duration=2.0, native=native).summary
    short = walker.run({"frequency": 5.0}, duration=0.5, native=native).summary
    assert short["speed_cycles"] == 1.0 and long["speed_cycles"] == 4.0
    assert short["speed_m_per_s"] == pytest.approx(long["speed_m_per_s"], rel=0.25)
    assert walker.speed_marks(0.05, 0.55, 5.0).tolist() == pytest.approx([0.25, 0.45])
    none = walker.run({"frequency": 5.0}, duration=0.15, native=native).summary
    assert none["speed_cycles"] == 0.0 and none["speed_m_per_s"] == 0.0
    assert "no whole stimulation cycle" in command.describe(none)


def test_the_command_writes_the_motion_the_sweep_and_the_frames(fmu_path, tmp_path):
    out = tmp_path / "flap.csv"
    assert cli.main(["machine", "flapper", "--frequency", "8", "--duration", "0.3", "--out", str(out), "--plot",
                     str(tmp_path / "flap.png"), "--quiet", "--fmu", str(fmu_path)]) == 0
    head = out.read_text().splitlines()
    assert head[0].split(",")[:3] == ["time", "f", "angle"] and len(head) == 3001
    sweep = tmp_path / "sweep.csv"
    assert cli.main(["machine", "walker", "--sweep", "frequency=2,20", "--duration", "1.0", "--out", str(sweep),
                     "--workers", "1", "--quiet", "--fmu", str(fmu_path)]) == 0
    rows = sweep.read_text().splitlines()
    assert rows[0] == "frequency,distance_m,speed_cycles,speed_m_per_s,strength_n,stroke_m,error" and len(rows) == 3
    strip = tmp_path / "strip.png"
    assert cli.main(["machine", "walker", "--duration", "0.2", "--strip", str(strip), "--frames", "3",
                     "--out", str(tmp_path / "w.csv"), "--quiet", "--fmu", str(fmu_path)]) == 0
    assert strip.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(command.ModelError, match="--sweep mass: expected one of frequency, amplitude"):
        command.sweep("walker", "mass", [1.0], {}, {}, 0.1, fmu_path, workers=1, progress=False)
    with pytest.raises(command.ModelError, match=r"stimulation \['volts'\]"):
        flapper.run({"volts": 5.0}, duration=0.1)


def test_a_fit_drives_the_machines_by_its_force_not_its_f_max(native):
    """The rat fit takes eq. 8 to its linear limit (f_max 1.2e4 N, a_c2 ~ 1e-6): the machines
    scale to its isometric tetanus at its optimum length instead. With the rat's 5 ms pulses
    that is within a quarter of the rat's own measured isometric maximum (13.4 N; measured
    13.3 N), and the fin flaps (less than the paper's: the rat's twitch is a small part of its
    tetanus)."""
    import json

    from muscle_fmu.model.protocols import project_root
    fit = json.loads((project_root() / "docs" / "identification" / "rat_gm" / "GMe2_summary.json").read_text())
    params = fit["parameters"]
    assert params["f_max"] > 1e3
    r = flapper.run({"frequency": 5.0, "pulse_width": 5e-3}, params=params, duration=0.6, native=native)
    measured = fit["f_iso_max_measured"]
    assert abs(r.summary["strength_n"] - measured) < 0.25 * measured
    assert r.summary["amplitude_rad"] > 0.01
