"""Speed figures for fits and sweeps (run by hand: .venv/bin/python benchmarks/bench_speed.py).

1. one sampled tetanus run, 1200 samples, through the batch library (native.py)
2. one fmi2DoStep over the whole 0.6 s tetanus at the DefaultExperiment tolerance, and
   its force error against the reference
3. the paper's two-trial fit (synthetic tetanus + incomplete tetanus, 6 parameters, 4 starts)
4. a synthetic 3 s twitch and tetanus pair at 1 kHz with a 93-pulse train (gate
   stimulation, amplitude fitted per trial), 4 starts
5. the workloopR twitch and tetanus together
6. a 10,000-run sweep of the tetanus (amplitude and frequency at random) on every core
7. the fatigue extension's cost: each fatigue protocol with k_sr = 0 and as defined, and
   the workloopR twitch and tetanus fitted with --fatigue
and how a model run's time divides between integration and overhead.
"""
from __future__ import annotations

import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

import fmpy
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_fmu import timed  # noqa: E402
from fmu_util import open_fmu  # noqa: E402

from muscle_fmu import sweep  # noqa: E402
from muscle_fmu.fit import identify, trials  # noqa: E402
from muscle_fmu.fmu.build import build  # noqa: E402
from muscle_fmu.fmu.native import NativeModel  # noqa: E402
from muscle_fmu.model import protocols, reference, reference_files  # noqa: E402
from muscle_fmu.model.traces import Trace  # noqa: E402
from muscle_fmu.model.variables import VALUE_REFERENCE as VR  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "workloopR"
GATE = {"time": "time_s", "f": "force_N", "stim": "stim"}
TRUTH = {"f_max": 0.704 * 1.3, "c_0": 2.37 * 0.7, "a_c2": 13.6 * 1.3, "alpha": 4.41e-32 ** 0.7}


def sampled_run(fmu):
    nm = NativeModel(fmu)
    t = np.arange(1, 1201) * 5e-4
    best, med = timed(lambda: nm.run({}, t), 300)
    overhead, _ = timed(lambda: nm.run({}, [1e-6]), 300)     # a run of one sample: setup and the call
    print(f"1. sampled tetanus run, 1200 samples: best {best * 1e3:.3f} ms, median {med * 1e3:.3f} ms "
          f"(of which setup + Python/ctypes call {overhead * 1e3:.3f} ms)")
    nm.close()


def whole_step(fmu):
    with tempfile.TemporaryDirectory() as tmp:
        fmu_ = open_fmu(fmpy.extract(str(fmu), unzipdir=tmp))

        def once():
            fmu_.reset()
            fmu_.setupExperiment(tolerance=1e-6, startTime=0.0)
            fmu_.enterInitializationMode()
            fmu_.exitInitializationMode()
            fmu_.doStep(0.0, 0.6)
        best, med = timed(once, 200)
        f = fmu_.getReal([VR["f"]])[0]
    ref = Trace.read_csv(reference_files.path_for("tetanus"))
    print(f"2. one fmi2DoStep over the 0.6 s tetanus at tolerance 1e-6: best {best * 1e3:.3f} ms, "
          f"median {med * 1e3:.3f} ms; f(0.6) off the reference by {abs(f - ref['f'][-1]):.1e} N")


def write_trial(path: Path, t, f, extra_cols=None, sidecar=None):
    cols = {"time": t, "f": f, **(extra_cols or {})}
    lines = [",".join(cols)] + [",".join(f"{v:.9g}" for v in row) for row in zip(*cols.values())]
    path.write_text("\n".join(lines) + "\n")
    if sidecar:
        path.with_suffix(".json").write_text(json.dumps(sidecar))
    return trials.load(path)


def paper_pair(d: Path):
    rng = np.random.default_rng(1)
    out = []
    for name in ("tetanus", "incomplete_tetanus"):
        proto = protocols.get(name)
        tr = reference.simulate({**TRUTH, **proto.settings}, proto.stop_time, dt_out=5e-4)
        f = tr["f"] + rng.normal(0.0, 0.01 * np.abs(tr["f"]).max(), len(tr.time))
        out.append(write_trial(d / f"{name}.csv", tr.time, f, sidecar=proto.settings))
    return out


SAG = {"k_fc": 2e-4, "tau_fc": 20.0}    # a force capacity that takes about 10 % off the 2 s train


def long_pair(d: Path, extra: dict | None = None):
    """3 s at 1 kHz: a twitch at 0.5 s and a 100-pulse train at 50 Hz from 0.5 s, gate-stimulated
    (`extra`: more generating parameters, e.g. SAG)."""
    rng = np.random.default_rng(2)
    out = []
    t = np.arange(0, 3000) * 1e-3
    for name, pulses in (("long_twitch", 1), ("long_tetanus", 100)):
        onsets = 0.5 + np.arange(pulses) / 50.0
        steps = [(float(a), 6.6) for a in onsets] + [(float(a) + 1e-3, 0.0) for a in onsets]
        tr = reference.simulate({**TRUTH, **(extra or {}), "amplitude": 0.0, "train_duration": 0.0}, 3.0, dt_out=1e-3,
                                v_ext_steps=sorted(steps))
        f = tr["f"][:3000] + rng.normal(0.0, 0.01 * np.abs(tr["f"]).max(), 3000)
        stim = np.zeros(3000)
        stim[np.rint(onsets / 1e-3).astype(int)] = 1.0
        out.append(write_trial(d / f"{name}{'_sag' if extra else ''}.csv", t, f, {"stim": stim}))
    return out


def report_fit(label, res, trials_):
    print(f"{label}: {res.seconds:.2f} s, {res.model_runs} model runs "
          f"({res.seconds / res.model_runs * 1e3:.2f} ms per run incl. the optimiser), fit rtol {res.fit_rtol:.1g}, "
          f"R2 {[round(r, 4) for r in res.r2]}")


def main():
    fmu = build()
    sampled_run(fmu)
    whole_step(fmu)
    config = identify.FitConfig(progress=False)
    with tempfile.TemporaryDirectory() as tmp:
        pair = paper_pair(Path(tmp))
        report_fit("3. two-trial synthetic fit, 7 parameters, 256-point screen, 4 local searches, Ding baseline",
                   identify.identify(pair, fmu, config), pair)
        long = long_pair(Path(tmp))
        report_fit("4. synthetic 3 s twitch + 100-pulse tetanus pair at 1 kHz, the same search",
                   identify.identify(long, fmu, config), long)
        for fatigue in ("store", "capacity", "auto"):
            res = identify.identify(long, fmu, dataclasses.replace(config, fatigue=fatigue))
            report_fit(f"4b. the same pair with --fatigue {fatigue}"
                       + (f" (chose {res.fatigue.chosen})" if res.fatigue else ""), res, long)
        sag = long_pair(Path(tmp), SAG)
        for fatigue in (None, "auto"):
            res = identify.identify(sag, fmu, dataclasses.replace(config, fatigue=fatigue))
            report_fit(f"4c. the pair from a muscle that sags (k_fc {SAG['k_fc']:g} L/mol), --fatigue {fatigue}"
                       + (f" (chose {res.fatigue.chosen}, k_fc {res.parameters['k_fc']:.3g})" if res.fatigue else ""),
                       res, sag)
    if DATA.is_dir():
        real = [trials.load(DATA / f"{n}.csv", GATE) for n in ("twitch", "tetanus")]
        report_fit("5. workloopR twitch + tetanus", identify.identify(real, fmu, config), real)
    spec = sweep.make_spec(randoms=["amplitude=3:8", "frequency=5:100"], samples=10_000, seed=0)
    t0 = time.perf_counter()
    _, results = sweep.sweep(protocols.get("tetanus"), spec, fmu, progress=False)
    print(f"6. 10,000-run sweep of the tetanus on every core: {time.perf_counter() - t0:.2f} s, "
          f"{sum(isinstance(r, str) for r in results)} refused")
    fatigue_cost(fmu)


def fatigue_cost(fmu):
    nm = NativeModel(fmu)
    for name in ("tetanus", "fatigue_tetanus", "fatigue_high_frequency"):
        p = protocols.get(name)
        t = np.linspace(5e-4, p.stop_time, 1200)
        on = {**p.settings, "k_sr": p.settings.get("k_sr") or 0.05, "tau_sr": p.settings.get("tau_sr", 1.0)}
        off, _ = timed(lambda: nm.run({**on, "k_sr": 0.0}, t, p.v_ext), 100)
        with_, _ = timed(lambda: nm.run(on, t, p.v_ext), 100)
        cap, _ = timed(lambda: nm.run({**on, "k_sr": 0.0, "k_fc": 0.001}, t, p.v_ext), 100)
        print(f"7. {name} ({p.stop_time:g} s, 1200 samples): k_sr = 0 {off * 1e3:.3f} ms, "
              f"k_sr = {on['k_sr']:g} {with_ * 1e3:.3f} ms ({with_ / off:.2f}x), "
              f"k_fc = 0.001 {cap * 1e3:.3f} ms ({cap / off:.2f}x)")
    nm.close()
    if DATA.is_dir():
        real = [trials.load(DATA / f"{n}.csv", GATE) for n in ("twitch", "tetanus")]
        for fatigue in ("store", "auto"):
            report_fit(f"7. workloopR twitch + tetanus, --fatigue {fatigue}",
                       identify.identify(real, fmu, identify.FitConfig(progress=False, fatigue=fatigue)), real)


if __name__ == "__main__":
    main()
