"""What `muscle-fmu identify` writes: FIT.json, FIT.ssv, a table and the measured-vs-fitted plot."""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from muscle_fmu.model.equations import ModelError  # noqa: E402
from muscle_fmu.fit.identify import FitResult  # noqa: E402
from muscle_fmu import files  # noqa: E402
from muscle_fmu.fit.baseline import STEPPED, describe  # noqa: E402
from muscle_fmu.fit.param_files import ssv_text  # noqa: E402
from muscle_fmu.fit.trials import Trial, pulse_onsets  # noqa: E402
from muscle_fmu.model.variables import BY_NAME  # noqa: E402


def as_json(res: FitResult, trials: list[Trial]) -> dict:
    v = res.verdict
    return {
        "status": v.status,
        "reason": v.reason,
        "warnings": v.warnings,
        "undetermined": v.undetermined,
        "held": res.held,
        "parameters": res.parameters,
        "settings": res.settings,
        "fitted": res.fitted,
        "standard_error": {k: (v if math.isfinite(v) else None) for k, v in res.stderr.items()},
        "at_bound": res.at_bound,
        "correlation": {"of": res.fitted,
                        "matrix": [[c if math.isfinite(c) else None for c in row] for row in res.correlation]},
        "t_0_from_lag": res.t0_from_lag,
        "baseline": res.baseline,
        "trials": [{"file": tr.file, "rmse": rmse, "r2": r2, "offset": b.offset, "offset_margin": margin,
                    **({"drift": b.drift} if b.form in ("drift", "step+drift") else {}),
                    "baseline": baseline_json(b, tail, costs), "pulses": len(pulse_onsets(tr, {**res.parameters,
                                                                                                **tr.settings})),
                    "settings": {**tr.settings, **own}}
                   for tr, rmse, r2, b, margin, own, tail, costs in
                   zip(trials, res.rmse, res.r2, res.baselines, res.margins, res.per_trial, res.tails,
                       res.baseline_costs or [None] * len(trials))],
        "model_runs": res.model_runs,
        "stopped": res.stopped or None,
        "search": dataclasses.asdict(res.search),
        "ding2003": res.ding.as_json() if res.ding else None,
        "fatigue": dataclasses.asdict(res.fatigue) if res.fatigue else None,
        "activation": dataclasses.asdict(res.activation) if res.activation else None,
        "buffer": dataclasses.asdict(res.buffer) if res.buffer else None,
        "slow_buffer": dataclasses.asdict(res.slow_buffer) if res.slow_buffer else None,
        "potentiation": dataclasses.asdict(res.potentiation) if res.potentiation else None,
        "warm_start": dataclasses.asdict(res.warm) if res.warm else None,
        "seconds": res.seconds,
        "fit_rtol": res.fit_rtol,
        "weighting": res.weighting,
        "weights": {tr.file: w for tr, w in zip(trials, res.weights)},
        "residuals_at": "the integrator's default accuracy (rtol 1e-9)",
    }


def baseline_json(b, tail: str, costs: dict | None) -> dict:
    """One trial's baseline: its form, offset [N], step [N], tau [s] and the step's start after
    the first stimulus [s] (a step form), drift [N/s], why it has no relaxed tail, and with
    --baseline auto each candidate's squared error."""
    stepped = b.form in STEPPED
    out = {"form": b.form, "offset": b.offset, "step": b.step if stepped else None,
           "tau": b.tau if stepped else None, "step_from": b.delay if stepped else None, "drift": b.drift,
           "no_relaxed_tail": tail or None}
    if costs:
        out["auto_sse"] = costs
    return out


def table(res: FitResult, trials: list[Trial]) -> str:
    lines = [f"FIT FAILED: {res.verdict.reason}"] if res.verdict.status == "failed" else []
    if res.t0_from_lag is not None:
        lines.append(f"t_0 from the measured onset lag: {res.t0_from_lag:.6g} s"
                     + ("" if "t_0" in res.fitted else " (held)"))
    lines.append(f"{'parameter':24s} {'value':>13s} {'std. error':>11s}  unit")
    for label in res.fitted:
        name = label.split("[")[0]
        value = res.parameters[name] if "[" not in label else \
            res.per_trial[[t.name for t in trials].index(label[len(name) + 1:-1])][name]
        flag = "  (at bound)" if label in res.at_bound else ""
        lines.append(f"{label:24s} {value:13.6g} {res.stderr[label]:11.3g}  {BY_NAME[name].unit}{flag}")
    lines.append("")
    ding_r2 = res.ding.r2 if res.ding else [None] * len(trials)
    lines += [f"{tr.name:24s} RMSE {rmse:.4g} N  R2 {r2:.4f}" + (f" (Ding 2003: {dr:.4f})" if dr is not None else "")
              + f"  offset {b.offset:.4g} N  baseline {describe(b)}"
              for tr, rmse, r2, b, dr in zip(trials, res.rmse, res.r2, res.baselines, ding_r2)]
    lines.append(f"baselines (--baseline {res.baseline}): " + "; ".join(
        f"{b.form}" + (f" held within {m:.2g} N of the resting tension" if b.form in ("rest", "drift") else
                       " from the resting tension to the relaxed tail")
        for b, m in zip(res.baselines, res.margins)))
    lines.append(f"{res.model_runs} model runs in {res.seconds:.1f} s (integrator rtol {res.fit_rtol:.2g} "
                 "during the fit; RMSE and R2 at the default 1e-9)")
    lines.append(res.search.text())
    if res.ding:
        lines.append("Ding 2003 baseline (the same trials, weights and baselines): "
                     + ", ".join(f"{k} {v:.4g}" for k, v in res.ding.parameters.items())
                     + f"; fitted in {res.ding.seconds:.1f} s")
    if res.fatigue:
        lines.append(res.fatigue.text())
    if res.activation:
        lines.append(res.activation.text())
    if res.buffer:
        lines.append(res.buffer.text())
    if res.slow_buffer:
        lines.append(res.slow_buffer.text())
    if res.potentiation:
        lines.append(res.potentiation.text())
    if res.warm:
        lines.append(res.warm.text())
    if res.held:
        lines.append("held by --fit auto (the data do not determine them): "
                     + ", ".join(f"{n} = {v:.6g} {BY_NAME[n].unit}" for n, v in res.held.items()))
    lines += [f"warning: {w}" for w in res.verdict.warnings]
    return "\n".join(lines)


SUMMARY_COLUMNS = ("group", "file", "status", "error", "r2", "rmse")


def summary_csv(groups: list[tuple[str, list[Trial]]], results: list) -> str:
    """One row per recording of `identify --each`: its group, the group's fitted parameters,
    its R2 and RMSE, or the error that stopped the group's fit (status "error"; "failed":
    fitted, but the fit failed)."""
    names = sorted({n for r in results if not isinstance(r, str) for n in r.fitted})
    lines = [",".join([*SUMMARY_COLUMNS, *names])]
    for (group, members), r in zip(groups, results):
        for k, tr in enumerate(members):
            if isinstance(r, str):
                lines.append(",".join([_csv_text(group), tr.file, "error", _csv_text(r), "", "", *([""] * len(names))]))
                continue
            values = [_fitted_value(r, members, n) for n in names]
            reason = _csv_text(r.verdict.reason) if r.verdict.reason else ""
            lines.append(",".join([_csv_text(group), tr.file, r.verdict.status, reason, f"{r.r2[k]:.6g}",
                                   f"{r.rmse[k]:.6g}", *values]))
    return "\n".join(lines) + "\n"


def _csv_text(s: str) -> str:
    return '"' + s.replace('"', "'").replace("\n", " ") + '"'


def _fitted_value(res, trials, label) -> str:
    if label not in res.fitted:
        return ""
    name = label.split("[")[0]
    if "[" not in label:
        return f"{res.parameters[name]:.9g}"
    owner = [tr.name for tr in trials].index(label[len(name) + 1:-1])
    return f"{res.per_trial[owner][name]:.9g}"


def plot(res: FitResult, trials: list[Trial], path: Path) -> None:
    plot_traces([(tr.name, t, f, m, f"fitted (R2 {r2:.3f})", c)
                 for tr, t, f, m, r2, c in zip(trials, res.times, res.measured, res.predicted, res.r2,
                                               baseline_curves(res))], path)


def baseline_curves(res: FitResult) -> list:
    """Per trial the fitted baseline as drawn (drawn_baseline)."""
    return [drawn_baseline(t, m, b, res.stims[k] if res.stims else float(t[0]))
            for k, (t, m, b) in enumerate(zip(res.times, res.predicted, res.baselines))]


def drawn_baseline(t: np.ndarray, fit: np.ndarray, b, stim: float) -> tuple[np.ndarray, str]:
    """A baseline at the data's level (the model's rest plus b(t); `fit` is the model with its
    baseline) and its legend: the form, change, time constant and drift."""
    curve = b.curve(t, stim)
    pre = t < stim
    rest = float(np.mean((fit - curve)[pre])) if pre.any() else float(fit[0] - curve[0])
    return rest + curve, f"baseline ({describe(b)})"


def plot_traces(panels, path: Path, per_row: int | None = None) -> None:
    """One panel per (title, time, measured, model, model label[, (baseline, its label)]),
    `per_row` to a row (default all in one), written whole or not at all."""
    cols = per_row or len(panels)
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.5 * cols, 3.2 * rows), squeeze=False)
    for ax, (title, t, f, m, label, *extra) in zip(axes.flat, panels):
        ax.plot(t, f, color="0.5", lw=2, label="measured")
        ax.plot(t, m, color="C3", lw=1, label=label)
        if extra and extra[0] is not None:
            ax.plot(t, extra[0][0], color="C0", lw=1, ls="--", label=extra[0][1])
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    for ax in axes[:, 0]:
        ax.set_ylabel("force [N]")
    fig.tight_layout()
    files.save_figure(fig, path)


def check_outputs(outs: list[str]) -> list[Path]:
    paths = [Path(o) for o in outs]
    for p in paths:
        if p.suffix not in (".json", ".ssv"):
            raise ModelError(f"--out {p}: expected a .json or .ssv file name")
    return paths


def write(res: FitResult, trials: list[Trial], outs: list[Path]) -> list[Path]:
    """The outputs at the end of a fit, each written whole or not at all; the paths written.
    A standard error of null (JSON) / inf (table) marks a parameter the data do not constrain.
    A failed fit writes its JSON (its "status" says so) but no SSV: an SSV is meant to be
    loaded into the FMU as it is."""
    written = []
    for p in outs:
        if p.suffix == ".ssv" and res.verdict.status == "failed":
            continue
        text = json.dumps(as_json(res, trials), indent=1) + "\n" if p.suffix == ".json" \
            else ssv_text({**res.parameters, **res.settings})   # with the inputs its runs were given
        files.write_text(p, text)
        written.append(p)
    return written
