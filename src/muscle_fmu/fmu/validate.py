"""`muscle-fmu validate`: every protocol through both FMUs (fmpy) against validation/reference.

The FMI 2.0 and the FMI 3.0 FMU alike: Model Exchange with fmpy's CVode at three relative
tolerances (the FMU's DefaultExperiment 1e-6, Dymola's default 1e-4, Simulink's 1e-3) and
Co-Simulation at four communication steps; the FMI 3.0 CS also in Event Mode ("CS+E":
the host handles every pulse edge, delayed edge and threshold crossing, the FMU returning
early at each). The same limits for all. Prints one table, writes overlay plots to
validation/report/, and returns non-zero on any failure.
"""
from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import fmpy
import numpy as np
from fmpy.fmi1 import FMICallException

from muscle_fmu import files
from muscle_fmu import plots

from muscle_fmu.model import reference_files
from muscle_fmu.fmu.length_host import simulate_length
from muscle_fmu.fmu.run import simulate_fmu
from muscle_fmu.model.protocols import load_all, project_root
from muscle_fmu.model.traces import Trace

LIMIT_F = 1e-4   # N: CS at every step, ME at the DefaultExperiment tolerance
LIMIT_X = 1e-6   # m
LIMIT_SR = 1e-6  # the stages' sr, fc, buf [1] and Ca_act [mol/L] (where on): exact between events in ME as in CS
FATIGUE_STATES = ("sr", "fc", "Ca_act", "buf")
CS_STEPS = (1e-5, 1e-4, 1e-3, 1e-2)
# ME: relative tolerance -> limit on max |df| [N]; at loose tolerances what is left is the
# host's own integration error of the state (docs/hosts.md has the figures). At rtol 1e-4 the
# work-loop sine's 400 knots measure 1.12e-3 N: v_in steps at each, and so does the rate of
# the state x_ce - x_in (with x_ce as the state it was 0.92e-3 N, and the paper's tendon 2.0 N)
# With the force depression's state fd beside x_ce_rel (section 9 of docs/model.md) a host's
# RMS error norm averages over two states, and fd's error is 0 while it is off: the same rtol
# controls x_ce_rel's error about sqrt(2) more loosely. fmpy's CVode, over the 47 ME runs per
# tolerance: errors a median 1.39x, 1.34x, 1.24x those with one state at rtol 1e-6, 1e-4,
# 1e-3, at most 7.1x (stiff_load at 1e-6, 4.0e-6 -> 2.8e-5 N); fatigue_high_frequency at 1e-3
# 5.8e-3 -> 1.04e-2 N, past the 1e-2 limit one state had. CS is unchanged to the digit.
ME_TOLERANCES = {1e-6: LIMIT_F, 1e-4: 2e-3, 1e-3: 1.5e-2}
GRID = reference_files.DT_OUT


@dataclass
class Row:
    protocol: str
    mode: str           # ME, CS, or CS+E (FMI 3.0 CS in Event Mode)
    setting: float      # CS: communication step [s]; ME: relative tolerance
    df: float
    dx: float
    seconds: float
    limit_f: float = LIMIT_F
    dsr: float | None = None   # max |dsr|, |dfc|, |dCa_act| where the reference has them (extension on)
    fmi: str = "2.0"

    @property
    def ok(self) -> bool:
        store_ok = self.dsr is None or self.dsr <= LIMIT_SR
        return self.df <= self.limit_f and self.dx <= LIMIT_X * self.limit_f / LIMIT_F and store_ok

    def line(self) -> str:
        what = f"{'rtol' if self.mode == 'ME' else 'h'} {self.setting:g}"
        store = f"{self.dsr:10.2e}" if self.dsr is not None else f"{'-':>10s}"
        return (f"{self.fmi:4s} {self.protocol:24s} {self.mode:4s} {what:>11s} {self.df:11.3e} {self.dx:11.3e} {store} "
                f"{self.limit_f:9.0e} {self.seconds:7.2f}  {'pass' if self.ok else 'FAIL'}")


HEADER = (f"{'fmi':4s} {'protocol':24s} {'mode':4s} {'setting':>11s} {'max|df| N':>11s} {'max|dx| m':>11s} "
          f"{'max|dsr,fc,act|':>10s} {'limit N':>9s} {'time s':>7s}  result")


def compare(fmu: Trace, ref: Trace, expected: int) -> tuple[float, float, float | None]:
    """Max deviations of f, x and (where the reference has them) sr and fc at the FMU's output times
    on the reference grid (ME adds event instants between them); `expected` of them must be there."""
    k = np.rint(fmu.time / GRID).astype(int)
    on = (np.abs(fmu.time - k * GRID) < 1e-9) & (k < len(ref.time))
    if on.sum() < expected:
        raise ValueError(f"only {on.sum()} FMU output times on the reference grid; expected {expected}")
    k = k[on]
    fatigue = [float(np.abs(fmu[n][on] - ref[n][k]).max()) for n in FATIGUE_STATES if n in ref.data]
    dsr = max(fatigue) if fatigue else None
    return (float(np.abs(fmu["f"][on] - ref["f"][k]).max()),
            float(np.abs(fmu["x"][on] - ref["x"][k]).max()), dsr)


def runs(model_exchange: bool = True, steps=CS_STEPS, event_mode: bool = False):
    if model_exchange:
        for rtol, limit in ME_TOLERANCES.items():
            yield "ME", rtol, limit
    for mode in ("CS", "CS+E") if event_mode else ("CS",):
        for step in steps:
            yield mode, step, LIMIT_F


def lands_on_grid(proto, step: float) -> bool:
    """Do the protocol's input changes (v_ext steps, length knots) fall on communication
    points of `step`? A CS host sets inputs only there (docs/model.md: the CS contract)."""
    times = [t for t, _ in proto.v_ext] + (list(proto.length[0]) if proto.length else [])
    return all(abs(t / step - round(t / step)) < 1e-6 for t in times)


def validate(fmu: Path, names=None, report: Path | None = None, steps=CS_STEPS) -> list[Row]:
    """Every protocol (or `names`) in ME (if the FMU has it) and CS at `steps`; an FMI 3.0
    FMU with Event Mode also in CS+E at `steps`."""
    report = report or project_root() / "validation" / "report"
    report.mkdir(parents=True, exist_ok=True)
    rows = []
    md = fmpy.read_model_description(str(fmu))
    model_exchange, fmi = md.modelExchange is not None, md.fmiVersion
    event_mode = fmi.startswith("3") and bool(md.coSimulation and md.coSimulation.hasEventMode)
    with tempfile.TemporaryDirectory() as tmp:
        unzipped = fmpy.extract(str(fmu), unzipdir=tmp)
        for proto in load_all().values():
            if names and proto.name not in names:
                continue
            ref = Trace.read_csv(reference_files.path_for(proto.name))
            curves = {"reference": ref}
            for mode, setting, limit in runs(model_exchange, steps, event_mode):
                me = mode == "ME"
                if not me and not lands_on_grid(proto, setting):
                    continue
                t0 = time.perf_counter()
                try:
                    if me and proto.length:      # fmpy's ME holds inputs between its steps: length_host.py
                        tr = simulate_length(unzipped, proto.settings, proto.stop_time, setting, proto.length,
                                             proto.v_ext)
                    else:
                        tr = simulate_fmu(unzipped, proto.settings, proto.stop_time,
                                          "ModelExchange" if me else "CoSimulation", 1e-4 if me else setting,
                                          proto.v_ext, relative_tolerance=setting if me else None,
                                          event_mode=mode == "CS+E", length=proto.length)
                except FMICallException as e:      # a failing FMU is a failed row, not a crash
                    rows.append(Row(proto.name, mode, setting, math.inf, math.inf, time.perf_counter() - t0, limit,
                                    fmi=fmi))
                    print(rows[-1].line() + f"  ({e})", flush=True)
                    continue
                df, dx, dsr = compare(tr, ref, int(round(proto.stop_time / max(GRID if me else setting, GRID))) + 1)
                rows.append(Row(proto.name, mode, setting, df, dx, time.perf_counter() - t0, limit, dsr, fmi))
                print(rows[-1].line(), flush=True)
                if (me and setting == 1e-6) or (mode == "CS" and setting == 1e-3):
                    curves[f"FMU {mode} " + (f"rtol {setting:g}" if me else f"{setting:g} s")] = tr
            suffix = "" if fmi == "2.0" else "_fmi3"
            plots.plot_overlay(curves, report / f"{proto.name}{suffix}.png", "f",
                               f"{proto.name}: FMI {fmi} FMU vs reference")
    return rows


def main(fmu: str | None = None, names=None, steps=CS_STEPS) -> int:
    """Both FMUs (built now), or the one given."""
    if fmu is None:
        from muscle_fmu.fmu.build import build, fmi3_beside
        two = build()
        fmus = [two, fmi3_beside(two)]
    else:
        fmus = [Path(fmu)]
    print(HEADER, flush=True)
    rows = [row for f in fmus for row in validate(Path(f), names, steps=steps)]
    failed = [r for r in rows if not r.ok]
    text = "\n".join([HEADER] + [r.line() for r in rows]) + "\n"
    files.write_text(project_root() / "validation" / "report" / "validation.txt", text)
    print(f"{len(rows) - len(failed)}/{len(rows)} runs within their limits (|df| <= {LIMIT_F:g} N, "
          f"|dx| <= {LIMIT_X:g} m and the stages |dsr|, |dfc|, |dCa_act|, |dbuf| <= {LIMIT_SR:g}; ME at looser tolerances as listed)")
    return 1 if failed else 0
