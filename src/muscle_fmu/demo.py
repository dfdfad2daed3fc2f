"""The main job: build the FMU and run the paper's Fig. 7 protocols through it.

Tetanus (6.6 V, 35 Hz) then incomplete tetanus (4.2 V, 20 Hz), each in
Co-Simulation (1e-4 s steps) and Model Exchange (CVode) via fmpy, drawn over
the converged reference, as in the paper's Fig. 7.
"""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from muscle_fmu import files  # noqa: E402
from muscle_fmu.model import protocols, reference_files  # noqa: E402
from muscle_fmu.fmu.build import build  # noqa: E402
from muscle_fmu.fmu.run import simulate_fmu  # noqa: E402
from muscle_fmu.model.summary import format_summary, summarize  # noqa: E402
from muscle_fmu.model.traces import Trace  # noqa: E402

FIG7 = ("tetanus", "incomplete_tetanus")


def main(out: str) -> int:
    fmu = build()
    print(f"built {fmu}")
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
    for ax, name in zip(axes, FIG7):
        proto = protocols.get(name)
        ref = Trace.read_csv(reference_files.path_for(name))
        cs = simulate_fmu(fmu, proto.settings, proto.stop_time, "CoSimulation", 1e-4)
        me = simulate_fmu(fmu, proto.settings, proto.stop_time, "ModelExchange")
        print(f"{name} (FMU, Co-Simulation 1e-4 s): {proto.description}")
        print(format_summary(summarize(cs, proto.params())))
        ax.plot(ref.time, ref["f"], color="0.6", lw=3, label="reference model")
        ax.plot(cs.time, cs["f"], color="C0", lw=1, label="FMU, Co-Simulation")
        ax.plot(me.time, me["f"], color="C3", lw=1, ls="--", label="FMU, Model Exchange")
        ax.set_title(f"{name}: {proto.description.split(': ')[-1]}", fontsize=9)
        ax.set_xlabel("time [s]")
    axes[0].set_ylabel("force f [N]")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    files.save_figure(fig, out)
    print(f"wrote {out}")
    return 0
