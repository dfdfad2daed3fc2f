"""The figures of docs/bodies.md (issue 26), run by hand (about a minute on 2 cores):

    .venv/bin/python docs/make_bodies.py

docs/bodies/actuator.png   the SSP system in fmpy and libcosim against the monolithic reference
docs/bodies/flapper.png    the flapper's response: against frequency and pulse amplitude; PI control
docs/bodies/walker.png     the walker's speed and stroke against frequency; a walk
docs/bodies/flapper_strip.png, walker_strip.png, flapper.gif, walker.gif   rendered frames
and prints the figures quoted in docs/bodies.md.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "bodies"


def actuator_figure(fmu, plt) -> None:
    from muscle_fmu.bodies import actuator as A
    ref = A.reference()
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.4))
    a.plot(ref["time"], 1e3 * ref["x"], color="k", lw=1.5, label="monolithic reference")
    for h in A.STEPS:
        ssp = A.write_ssp(OUT / f"_actuator_{h:g}.ssp", fmu, fmu.parent / "structure.fmu", step=h)
        for master, style in ((A.run_fmpy, "-"), (A.run_libcosim, "--")):
            m = master(ssp, h)
            err = m["x"] - np.interp(m["time"], ref["time"], ref["x"])
            name = master.__name__[4:]
            print(f"actuator {name} h={h:g}: max |x - ref| {np.abs(err).max():.3g} m, "
                  f"max |f - ref| {np.abs(m['f'] - np.interp(m['time'], ref['time'], ref['f'])).max():.3g} N, "
                  f"work defect {np.abs(m.balance()).max():.3g} J of {np.abs(ref['w_muscle']).max():.3g} J")
            if h == 1e-3:
                a.plot(m["time"], 1e3 * m["x"], style, lw=1, label=f"{name}, h = 1 ms")
            b.semilogy(m["time"], np.abs(err) + 1e-12, style, lw=0.8, label=f"{name}, h = {h * 1e3:g} ms")
        ssp.unlink()
    print(f"reference energy balance: {np.abs(ref.balance()).max():.3g} J of {np.abs(ref['w_muscle']).max():.3g} J")
    a.set_xlabel("time [s]")
    a.set_ylabel("x [mm]")
    a.legend(fontsize=7)
    a.set_title("the muscle pulling 20 g on 100 N/m (paper's tetanus)", fontsize=9)
    b.set_xlabel("time [s]")
    b.set_ylabel("|x - reference| [m]")
    b.legend(fontsize=7)
    b.set_title("coupling error: first order in the step", fontsize=9)
    fig.tight_layout()
    fig.savefig(OUT / "actuator.png", dpi=110)
    plt.close(fig)


def flapper_figure(fmu, plt) -> None:
    from muscle_fmu.bodies.machines import command, common
    freqs = [2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 20.0, 25.0]
    by_f = command.sweep("flapper", "frequency", freqs, {}, {}, 1.0, fmu, progress=False)
    volts = [3.3, 3.45, 3.6, 3.8, 4.0, 4.5, 5.0, 6.0, 6.6]
    by_v = command.sweep("flapper", "amplitude", volts, {"frequency": 5.0}, {}, 1.0, fmu, progress=False)
    for f, r in zip(freqs, by_f):
        print(f"flapper {f:g} Hz: amplitude {r['amplitude_rad']:.4f} rad, thrust {r['thrust_n'] * 1e3:.3f} mN")
    for v, r in zip(volts, by_v):
        print(f"flapper {v:g} V at 5 Hz: amplitude {r['amplitude_rad']:.4f} rad")
    pi = command.run_one("flapper", {"frequency": 10.0}, {}, 3.0, target=0.08)
    t, angle = pi.columns["time"], pi.columns["angle"]
    held = [common.period_amplitude(t, angle, 0.1, int(round(s / 1e-4))) for s in np.arange(0.2, 3.01, 0.1)]
    print("PI, target 0.08 rad: amplitude per period " + " ".join(f"{h:.3f}" for h in held))
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.2))
    axes[0].plot(freqs, [r["amplitude_rad"] for r in by_f], "o-", label="amplitude [rad]")
    ax2 = axes[0].twinx()
    ax2.plot(freqs, [1e3 * r["thrust_n"] for r in by_f], "s--", color="C1", label="thrust [mN]")
    axes[0].set_xlabel("stimulation frequency [Hz]")
    axes[0].set_ylabel("flapping amplitude [rad]")
    ax2.set_ylabel("mean thrust [mN]", color="C1")
    axes[0].set_title("twitches fuse: the flap dies", fontsize=9)
    axes[1].plot(volts, [r["amplitude_rad"] for r in by_v], "o-")
    axes[1].set_xlabel("pulse amplitude [V] (5 Hz)")
    axes[1].set_ylabel("flapping amplitude [rad]")
    axes[1].set_title("recruitment saturates", fontsize=9)
    axes[2].plot(t, angle, lw=0.7)
    axes[2].plot(np.arange(0.2, 3.01, 0.1), held, "o", ms=3, label="amplitude per period")
    axes[2].axhline(0.08, color="k", lw=0.8, ls=":", label="target 0.08 rad")
    axes[2].set_xlabel("time [s]")
    axes[2].set_ylabel("fin angle [rad]")
    axes[2].legend(fontsize=7)
    axes[2].set_title("PI law on the pulse amplitude, 10 Hz", fontsize=9)
    fig.tight_layout()
    fig.savefig(OUT / "flapper.png", dpi=110)
    plt.close(fig)


def walker_figure(fmu, plt) -> None:
    from muscle_fmu.bodies.machines import command, walker
    freqs = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 20.0]
    res = command.sweep("walker", "frequency", freqs, {}, {}, 2.0, fmu, progress=False)
    for f, r in zip(freqs, res):
        print(f"walker {f:g} Hz: speed {r['speed_m_per_s'] * 1e3:.3f} mm/s, stroke {r['stroke_m'] * 1e3:.3f} mm")
    walk = walker.run({"frequency": 4.0}, duration=2.0)
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.2))
    a.plot(freqs, [1e3 * r["speed_m_per_s"] for r in res], "o-", label="speed [mm/s]")
    a.plot(freqs, [1e3 * r["stroke_m"] for r in res], "s--", label="stroke [mm]")
    a.set_xlabel("stimulation frequency [Hz]")
    a.legend(fontsize=7)
    a.set_title("speed against frequency", fontsize=9)
    c = walk.columns
    for key, label in (("rear_x", "rear foot (grips)"), ("front_x", "front foot (slips)"), ("centre_x", "midpoint")):
        b.plot(c["time"], 1e3 * (c[key] - c[key][0]), lw=1, label=label)
    b.set_xlabel("time [s]")
    b.set_ylabel("displacement [mm]")
    b.legend(fontsize=7)
    b.set_title("a walk at 4 Hz", fontsize=9)
    fig.tight_layout()
    fig.savefig(OUT / "walker.png", dpi=110)
    plt.close(fig)


def strips() -> None:
    from muscle_fmu.bodies.machines import command, flapper, walker
    f = flapper.run({"frequency": 5.0}, duration=0.45, frames=24)
    command.write_strip(f.summary["frames"][4:10], OUT / "flapper_strip.png", "flapper at 5 Hz (from above)")
    command.write_strip(f.summary["frames"], OUT / "flapper.gif", "")
    w = walker.run({"frequency": 4.0}, duration=0.6, frames=24)
    command.write_strip(w.summary["frames"][3:9], OUT / "walker_strip.png", "walker at 4 Hz (from the side)")
    command.write_strip(w.summary["frames"], OUT / "walker.gif", "")


def main() -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from muscle_fmu.fmu.build import build
    from muscle_fmu.bodies.actuator import build_actuator
    OUT.mkdir(parents=True, exist_ok=True)
    fmu = build()
    build_actuator(fmu.parent, fmu)
    actuator_figure(fmu, plt)
    flapper_figure(fmu, plt)
    walker_figure(fmu, plt)
    strips()


if __name__ == "__main__":
    main()
