"""The figure of docs/identification.md, "The baseline": a synthetic muscle that loses 40 % of
its twitch's rise (tests/population.py, with_loss, m03), its twitch + tetanus fitted with the
held baseline (top) and with --baseline auto (bottom), each baseline drawn. Run by hand:

    .venv/bin/python docs/make_baseline.py
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
import population  # noqa: E402

from muscle_fmu.fit import identify, trials  # noqa: E402
from muscle_fmu.fit import report as fit_report  # noqa: E402
from muscle_fmu.fmu.build import build  # noqa: E402
from muscle_fmu.fmu.native import NativeModel  # noqa: E402

OUT = ROOT / "docs" / "identification" / "baseline_fit.png"
MUSCLE = 3


def main() -> None:
    fmu = build()
    native = NativeModel(fmu)
    m = population.with_loss(population.make(native, MUSCLE + 1))[MUSCLE]
    panels = []
    with tempfile.TemporaryDirectory() as tmp:
        paths = population.write(native, m, Path(tmp))
        loaded = [trials.load(paths["twitch"]), trials.load(paths["tetanus_a"])]
        for form in ("rest", "auto"):
            res = identify.identify(loaded, fmu, identify.FitConfig(progress=False, baseline=form))
            print(form, res.verdict.status, [round(r, 4) for r in res.r2], res.baseline_forms,
                  [f"{b.step:+.4f} N tau {b.tau:.3f} s" for b in res.baselines])
            for tr, t, f, fit, r2, base in zip(loaded, res.times, res.measured, res.predicted, res.r2,
                                               fit_report.baseline_curves(res)):
                loss = 100 * m.loss["twitch" if "twitch" in tr.name else "tetanus_a"].fraction
                panels.append((f"{tr.name} (loses {loss:.0f} % of its rise), --baseline {form}", t, f, fit,
                               f"fitted (R2 {r2:.3f})", base))
    fit_report.plot_traces(panels, OUT, per_row=2)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
