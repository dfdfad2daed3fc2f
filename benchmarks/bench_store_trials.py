"""Which trial determines the SR store's refill (issue 35: fatigue for a user without cycles).
A synthetic muscle whose store drains and refills (k_sr, tau_sr known; bench_speed's 3 s pair
muscle, gate-stimulated at 50 Hz, 1 kHz, 1 % noise) is fitted with --fatigue store on
(a) a twitch and one 2 s train, (b) the same and one trial of two 1 s trains 2 s apart.
Prints each fit's k_sr and tau_sr with their standard errors beside the truth.

    .venv/bin/python benchmarks/bench_store_trials.py [K_SR TAU_SR]      (default 0.05 3.0)
"""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_speed  # noqa: E402

from muscle_fmu.fit import identify  # noqa: E402
from muscle_fmu.fmu.build import build  # noqa: E402
from muscle_fmu.model import reference  # noqa: E402

RATE = 50.0     # Hz


def record(d: Path, name: str, truth: dict, trains: list[tuple[float, int]], stop: float, rng):
    """A gate-stimulated trial: trains of (onset, pulses) at RATE, 1 % noise, sampled at 1 kHz."""
    t = np.arange(int(round(stop * 1000))) * 1e-3
    onsets = np.concatenate([a + np.arange(n) / RATE for a, n in trains])
    steps = sorted([(float(a), 6.6) for a in onsets] + [(float(a) + 1e-3, 0.0) for a in onsets])
    f = reference.simulate({**truth, "amplitude": 0.0, "train_duration": 0.0}, stop, dt_out=1e-3,
                           v_ext_steps=steps)["f"][:len(t)]
    f = f + rng.normal(0.0, 0.01 * np.abs(f).max(), len(t))
    stim = np.zeros(len(t))
    stim[np.rint(onsets / 1e-3).astype(int)] = 1.0
    return bench_speed.write_trial(d / f"{name}.csv", t, f, {"stim": stim})


def main() -> None:
    k_sr, tau_sr = (float(a) for a in sys.argv[1:3]) if len(sys.argv) > 2 else (0.05, 3.0)
    truth = {**bench_speed.TRUTH, "k_sr": k_sr, "tau_sr": tau_sr}
    fmu, rng = build(), np.random.default_rng(5)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        twitch = record(d, "twitch", truth, [(0.5, 1)], 2.0, rng)
        train = record(d, "train", truth, [(0.5, 100)], 4.0, rng)
        repeat = record(d, "two_trains", truth, [(0.5, 50), (3.5, 50)], 6.0, rng)
        for label, set_ in (("twitch + one 2 s train", [twitch, train]),
                            ("+ two 1 s trains 2 s apart", [twitch, train, repeat])):
            t0 = time.perf_counter()
            res = identify.identify(set_, fmu, identify.FitConfig(progress=False, fatigue="store"))
            p, se = res.parameters, res.stderr
            undetermined = [n for n in ("k_sr", "tau_sr") if n in res.verdict.undetermined]
            print(f"{label}: {time.perf_counter() - t0:.1f} s; k_sr {p['k_sr']:.4g} +- {se['k_sr']:.2g} "
                  f"(true {k_sr:g}); tau_sr {p['tau_sr']:.4g} +- {se['tau_sr']:.2g} (true {tau_sr:g}); "
                  f"undetermined: {undetermined or 'none'}; R2 {[round(r, 4) for r in res.r2]}")


if __name__ == "__main__":
    main()
