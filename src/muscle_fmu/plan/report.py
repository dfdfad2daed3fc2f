"""What `muscle-fmu plan` writes: plan.csv (a row per pulse), plan.json and the figure."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from muscle_fmu import files
from muscle_fmu.plan.planner import Plan, PlanConfig


def summary(plan: Plan, config: PlanConfig) -> dict:
    s = plan.schedule
    span = float(np.ptp(plan.target)) or 1.0
    return {"pulses": len(s.onsets), "vary": list(config.vary), "frequency_Hz": config.frequency,
            "width_s": config.width, "width_range_s": list(config.width_range), "level_V": config.level,
            "max_frequency_Hz": config.max_frequency, "min_interval_s": config.min_interval,
            "amplitude_range_V": list(config.amplitude), "charge_weight": config.charge_weight,
            "max_charge_C": config.max_charge, "cost": plan.cost, "tracking_rmse_N": plan.rmse,
            "tracking_rmse_of_range": plan.rmse / span, "charge_C": plan.charge, "margins": plan.margins,
            "iterations": plan.iterations, "model_runs": plan.model_runs, "seconds": plan.seconds,
            "solver": f"{plan.solver}: {plan.message}"}


def table(plan: Plan, config: PlanConfig) -> str:
    s = summary(plan, config)
    sc = plan.schedule
    gaps = np.diff(sc.onsets) if len(sc.onsets) > 1 else np.array([np.nan])
    return "\n".join([
        f"{s['pulses']} pulses (varied: {', '.join(config.vary)}): amplitudes {sc.amplitudes.min():.4g}-"
        f"{sc.amplitudes.max():.4g} V (range {config.amplitude[0]:g}-{config.amplitude[1]:g} V), widths "
        f"{sc.widths.min() * 1e3:.4g}-{sc.widths.max() * 1e3:.4g} ms, onsets {gaps.min() * 1e3:.4g}-"
        f"{gaps.max() * 1e3:.4g} ms apart",
        f"tracking RMSE {plan.rmse:.4g} N ({100 * s['tracking_rmse_of_range']:.2f} % of the target's range); "
        f"charge {plan.charge:.4g} C",
        f"{plan.iterations} iterations, {plan.model_runs} model runs in {plan.seconds:.2f} s ({s['solver']})"])


def write(plan: Plan, config: PlanConfig, p: dict, csv: Path | None, js: Path | None) -> list[Path]:
    out = []
    if csv:
        plan.schedule.write_csv(csv, p)
        out.append(csv)
    if js:
        files.write_text(js, json.dumps(summary(plan, config), indent=1) + "\n")
        out.append(js)
    return out


def plot(plan: Plan, path: Path, title: str = "") -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = 3 if plan.fatigue else 2
    fig, axes = plt.subplots(rows, 1, figsize=(8, 3 * rows), sharex=True)
    ax, bx = axes[0], axes[1]
    ax.plot(plan.times, plan.target, "k--", lw=1.2, label="target")
    ax.plot(plan.times, plan.force, "C0", lw=1, label="planned force")
    ax.set_ylabel("f [N]")
    ax.legend()
    ax.set_title(title or "stimulation plan")
    s = plan.schedule
    bx.vlines(s.onsets, 0.0, s.amplitudes, color="C3", lw=1)
    bx.set_ylabel("pulse amplitude [V]")
    for name, values in plan.fatigue.items():
        axes[2].plot(plan.times, values, label={"sr": "SR store sr", "fc": "force capacity fc"}[name])
    if plan.fatigue:
        axes[2].set_ylabel("fatigue state [1]")
        axes[2].legend()
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    files.save_figure(fig, path)
