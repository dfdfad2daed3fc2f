"""`muscle-fmu predict`: a fit run on recordings it was not fitted to (cross-validation).

The parameters come from FIT.json (or .ssv); each trial brings its stimulation and
settings exactly as for `identify` (columns, gate, sidecar). Per trial the baseline is
solved as `identify` solves it (baseline.py): its own resting tension and relaxed tail
measured, the step's time constant held at the fit's (that of the fitted trial whose pulse
count is nearest), and with --baseline auto the form the trial supports; nothing else is
fitted. Every run is at the integrator's default accuracy.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from muscle_fmu import parallel
from muscle_fmu.fit import baseline as baselines, ding, repeats, responses, trust
from muscle_fmu.fit.problem import Problem, score
from muscle_fmu.fit.trials import Trial, pulse_onsets, stimulation
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.params import resolve


@dataclass
class Prediction:
    trial: Trial
    time: np.ndarray
    measured: np.ndarray
    predicted: np.ndarray      # offset included
    offset: float
    rmse: float
    r2: float
    drift: float = 0.0
    ding_r2: float | None = None      # the Ding 2003 baseline's, where the fit carries it
    repeat: str | None = None         # the recording with the same stimulation used as the ceiling
    repeat_r2: float | None = None    # its R2 as a "prediction" (repeats.py)
    baseline: baselines.Baseline | None = None
    tau_from: str = ""                # where the step's time constant came from
    stim: float = 0.0                 # s, the first stimulus
    unanswered: list[str] = field(default_factory=list)   # bursts the muscle did not answer (responses.py)

    @property
    def peak_error(self) -> float:
        """N: the predicted peak less the measured one."""
        return float(self.predicted.max() - self.measured.max())

    @property
    def time_to_peak_error(self) -> float:
        """s: when the prediction peaks less when the recording does."""
        return float(self.time[np.argmax(self.predicted)] - self.time[np.argmax(self.measured)])

    def as_json(self) -> dict:
        return {"file": self.trial.file, "rmse": self.rmse, "r2": self.r2, "offset": self.offset,
                "drift": self.drift, "peak_error": self.peak_error, "time_to_peak_error": self.time_to_peak_error,
                "ding2003_r2": self.ding_r2, "repeat": self.repeat, "repeat_r2": self.repeat_r2,
                "baseline": _baseline_json(self.baseline), "tau_from": self.tau_from,
                "unanswered": self.unanswered}


def _baseline_json(b: baselines.Baseline | None) -> dict | None:
    if b is None:
        return None
    return {"form": b.form, "offset": b.offset, "step": b.step, "tau": b.tau or None,
            "step_from": b.delay if b.step else None, "drift": b.drift}


def held_taus(trials: list[Trial], settings: list[dict], fitted: list[tuple[int, float]] | None
              ) -> tuple[list[float | None], list[str]]:
    """Per trial the step's time constant from the fit: that of the fitted trial with the
    nearest pulse count (log scale), and a note of which; None (scanned) if the fit has none."""
    taus, notes = [], []
    for tr, s in zip(trials, settings):
        if not fitted:
            taus.append(None)
            notes.append("scanned: the fit has no step baseline")
            continue
        n = max(len(pulse_onsets(tr, s)), 1)
        pulses, tau = min(fitted, key=lambda pt: abs(np.log(max(pt[0], 1) / n)))
        taus.append(tau)
        notes.append(f"held at the fit's {tau:.3g} s (its trial of {pulses} pulse{'s' if pulses != 1 else ''})")
    return taus, notes


def predict(parameters: dict, trials: list[Trial], fmu, base: dict | None = None, dt: float = 5e-4,
            baseline: str = "auto", offset_margin: float | None = None, ding_parameters: dict | None = None,
            step_taus: list[tuple[int, float]] | None = None) -> list[Prediction]:
    """Each trial predicted by the parameters; `step_taus` (pulses, tau) of the fit's
    trials with a step baseline (param_files.step_taus)."""
    shared = {**parameters, **(base or {})}
    for tr in trials:
        settings = {**shared, **tr.settings}
        if "stim" in tr.data and not tr.amplitude_known and "amplitude" not in settings:
            raise ModelError(f"{tr.file}: a stim gate gives the pulse times, not their amplitude: put "
                             "\"amplitude\" in its sidecar JSON or give --set amplitude=VOLTS")
        resolve(stimulation(tr, settings)[0])   # as the run sees it (an imposed length: mechanics = 1)
    taus, tau_notes = held_taus(trials, [{**shared, **tr.settings} for tr in trials], step_taus)
    problem = Problem(trials, shared, [], parallel.library_bytes(fmu), dt, baseline, offset_margin, taus)
    models = problem.predict([])
    if problem.auto:
        problem.forms = [baselines.choose(spec, f - m, m, tau)[0]
                         for (_, f), m, spec, tau in zip(problem.data, models, problem.specs, problem.taus)]
    out = []
    fits, fitted = problem.fitted(None, models)
    for tr, (t, f), fit, b, note, stim in zip(trials, problem.data, fits, fitted, tau_notes, problem.stims):
        out.append(Prediction(tr, t, f, fit, b.offset, *score(f, fit), b.drift, baseline=b,
                              tau_from=note if b.form in baselines.STEPPED else "", stim=stim,
                              unanswered=responses.of_trial(tr, {**shared, **tr.settings}, t, f, fit)))
    if ding_parameters:
        for p, r2 in zip(out, ding.predict(problem, ding_parameters).r2):
            p.ding_r2 = r2
    signatures = [repeats.signature(tr, {**shared, **tr.settings}) for tr in trials]
    for p, found in zip(out, repeats.best_repeats(signatures, problem)):
        if found is not None:
            p.repeat, p.repeat_r2 = trials[found[0]].name, found[1]
    return out


SUMMARY_COLUMNS = ("file", "r2", "rmse", "peak_error", "time_to_peak_error", "ding2003_r2", "repeat", "repeat_r2")


def summary_csv(preds: list[Prediction]) -> str:
    """One row per trial: the prediction's R2 [1], RMSE [N], peak error [N], time-to-peak error
    [s], the Ding 2003 baseline's R2 and the repeat's (empty where there is none)."""
    def cell(v):
        return "" if v is None else (v if isinstance(v, str) else f"{v:.6g}")
    rows = [",".join(SUMMARY_COLUMNS)]
    rows += [",".join(cell(v) for v in (p.trial.file, p.r2, p.rmse, p.peak_error, p.time_to_peak_error,
                                        p.ding_r2, p.repeat, p.repeat_r2)) for p in preds]
    return "\n".join(rows) + "\n"


def table(preds: list[Prediction]) -> str:
    lines = [f"{p.trial.name:24s} RMSE {p.rmse:.4g} N  R2 {p.r2:.4f}"
             + (f" (Ding 2003: {p.ding_r2:.4f})" if p.ding_r2 is not None else "")
             + (f" (repeat {p.repeat}: {p.repeat_r2:.4f})" if p.repeat is not None else "")
             + f"  peak {p.peak_error:+.3g} N at {p.time_to_peak_error * 1e3:+.3g} ms  offset {p.offset:.4g} N"
             + (f"  baseline {baselines.describe(p.baseline)} (tau {p.tau_from})" if p.tau_from else
                f"  baseline {baselines.describe(p.baseline)}" if p.baseline else "")
             for p in preds]
    if len(preds) > 1:
        r2 = np.array([p.r2 for p in preds])
        rmse = np.array([p.rmse for p in preds])
        lines.append(f"{len(preds)} trials: R2 median {np.median(r2):.4f}, worst {r2.min():.4f}; "
                     f"RMSE mean {rmse.mean():.4g} N")
        answered = [p for p in preds if not p.unanswered]
        if answered and len(answered) < len(preds):
            r2a, rmsea = np.array([p.r2 for p in answered]), np.array([p.rmse for p in answered])
            lines.append(f"without the {len(preds) - len(answered)} trial(s) with a burst the muscle did not answer: "
                         f"{len(answered)} trials: R2 median {np.median(r2a):.4f}, worst {r2a.min():.4f}; "
                         f"RMSE mean {rmsea.mean():.4g} N")
    lines += [f"warning: {w}" for p in preds for w in p.unanswered]
    with_ding = [p for p in preds if p.ding_r2 is not None]
    lines += [f"warning: {w}" for w in trust.against_baseline([p.trial.name for p in with_ding],
                                                              [p.r2 for p in with_ding],
                                                              [p.ding_r2 for p in with_ding], "predicts")]
    return "\n".join(lines)


def plot(preds: list[Prediction], path) -> list:
    """`path` a .png: every trial in one figure; otherwise a folder: one figure per trial and
    summary.png, the R2 of every trial (the model's, Ding 2003's, the repeat's) and their
    distribution. The paths written."""
    from pathlib import Path

    from muscle_fmu.fit import report
    path = Path(path)
    panels = [(p.trial.name, p.time, p.measured, p.predicted, f"predicted (R2 {p.r2:.3f})", _drawn(p)) for p in preds]
    if path.suffix == ".png":
        report.plot_traces(panels, path)
        return [path]
    path.mkdir(parents=True, exist_ok=True)
    written = []
    for p, panel in zip(preds, panels):
        written.append(path / f"{p.trial.name}.png")
        report.plot_traces([panel], written[-1])
    written.append(path / "summary.png")
    _plot_summary(preds, written[-1])
    return written


def _drawn(p: Prediction):
    """The prediction's baseline at the data's level (the model's rest plus b(t))."""
    from muscle_fmu.fit import report
    return None if p.baseline is None else report.drawn_baseline(p.time, p.predicted, p.baseline, p.stim)


def _plot_summary(preds: list[Prediction], path) -> None:
    import matplotlib.pyplot as plt

    from muscle_fmu import files
    order = np.argsort([p.r2 for p in preds])
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 3.8), gridspec_kw={"width_ratios": [3, 1]})
    x = np.arange(len(preds))
    series = [("this model", [preds[k].r2 for k in order], "o", "C3"),
              ("Ding 2003", [preds[k].ding_r2 for k in order], "s", "C0"),
              ("repeat (ceiling)", [preds[k].repeat_r2 for k in order], "^", "0.4")]
    for label, values, marker, color in series:
        v = np.array([np.nan if y is None else y for y in values], dtype=float)
        if np.isfinite(v).any():
            a.plot(x, v, marker, color=color, label=label, ms=5)
    a.set_xticks(x, [preds[k].trial.name for k in order], rotation=70, fontsize=7)
    a.set_ylabel("R2 of the prediction")
    a.legend(fontsize=8)
    r2 = np.array([p.r2 for p in preds])
    b.hist(r2, bins=min(20, max(5, len(r2))), color="C3", orientation="horizontal")
    b.set_xlabel("trials")
    b.set_title(f"median {np.median(r2):.4f}, worst {r2.min():.4f}", fontsize=9)
    fig.tight_layout()
    files.save_figure(fig, path)
