"""The main job: the paper's Fig. 7 protocols (tetanus, then incomplete tetanus)."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from . import protocols, reference  # noqa: E402
from .summary import format_summary, summarize  # noqa: E402

FIG7 = ("tetanus", "incomplete_tetanus")


def main(out: str) -> int:
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    for ax, name in zip(axes, FIG7):
        proto = protocols.get(name)
        trace = reference.simulate(proto.settings, proto.stop_time, v_ext_steps=proto.v_ext)
        print(f"{name}: {proto.description}")
        print(format_summary(summarize(trace, proto.params())))
        ax.plot(trace.time, trace["f"], lw=1.2)
        ax.set_title(f"{name} ({proto.description.split(': ')[-1]})", fontsize=9)
        ax.set_xlabel("time [s]")
    axes[0].set_ylabel("force f [N]")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    print(f"wrote {out}")
    return 0
