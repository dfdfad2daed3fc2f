"""What a long fit owes its user: where it is, the best point so far, and a budget that holds.

- `Deadline`: the whole fit's time budget (--budget), as an absolute wall-clock time that a
  worker process can check too; Problem.residuals raises OutOfBudget once it has passed, the
  local searches then end at the best point they reached, and the fit is marked stopped.
- `Watch`: the fit under way in this process: its stage, model runs and best cost so far,
  reported as a line per stage on stderr off a terminal (tqdm draws the bars on one), and a
  line every HEARTBEAT seconds within a long stage, so a slow fit can be told from a stuck one.
  `CURRENT` is the fit the command's process is running: when the command is stopped by a
  signal, cli writes its best point so far from here (partial_json).
"""
from __future__ import annotations

import math
import os
import sys
import time

HEARTBEAT = 10.0      # s between progress lines within one stage, off a terminal


class OutOfBudget(Exception):
    """The fit's time budget ran out (raised by Problem.residuals, caught by the searches)."""


def deadline(budget: float | None) -> float:
    """The wall-clock time (time.time(), comparable across processes) a budget ends at."""
    return math.inf if budget is None else time.time() + budget


class Watch:
    def __init__(self, on: bool, budget: float | None = None):
        self.on, self.budget = on, budget
        self.tty = sys.stderr.isatty()
        self.t0 = self.last = time.perf_counter()
        self.stage = "start values"
        self.problem = None         # the Problem being fitted (its best point so far)
        self.stopped = ""           # why the fit ended early ("" if it did not)
        self.pid = os.getpid()      # a forked worker inherits CURRENT: its lines say so

    def enter(self, stage: str, problem=None) -> None:
        """A new stage (and the problem it fits); a line says so off a terminal."""
        self.stage = stage
        if problem is not None:
            self.problem = problem
        self.line(stage)

    def line(self, text: str, problem=None) -> None:
        """One progress line: elapsed time, the text, model runs and the best cost so far (of
        `problem`, else the fit's); a worker's lines (from its own copy) name the worker."""
        self.last = time.perf_counter()
        if not self.on or self.tty:
            return
        problem = problem if problem is not None else self.problem
        who = "fit" if os.getpid() == self.pid else f"fit, worker {os.getpid()}"
        best = problem.best[0] if problem is not None else math.inf
        tail = f", best SSE {best:.4g} N^2" if math.isfinite(best) else ""
        runs = f", {problem.runs} model runs" if problem is not None else ""
        print(f"{who} [{self.last - self.t0:7.1f} s] {text}{runs}{tail}", file=sys.stderr, flush=True)

    def beat(self, problem=None) -> None:
        """Within a stage: a line every HEARTBEAT seconds."""
        if time.perf_counter() - self.last >= HEARTBEAT:
            self.line(f"{self.stage}: under way", problem)

    def out_of_budget(self) -> None:
        if not self.stopped:
            budget = f"the budget of {self.budget:g} s" if self.budget is not None else "the time budget"
            self.stopped = f"{budget} ran out in the {self.stage}"
            self.line(f"stopped: {self.stopped}")


CURRENT: Watch | None = None


def start(on: bool, budget: float | None) -> Watch:
    global CURRENT
    CURRENT = Watch(on, budget)
    return CURRENT


def current() -> Watch:
    """The fit under way in this process (a quiet one where none was started)."""
    global CURRENT
    if CURRENT is None:
        CURRENT = Watch(False)
    return CURRENT


def partial_json(reason: str, seconds: float) -> dict | None:
    """The stopped fit's best point so far as a FIT.json document (every parameter, so it
    predicts and loads into the FMU), marked partial with the reason; None before any model
    run."""
    watch = CURRENT
    if watch is None or watch.problem is None or watch.problem.best[1] is None:
        return None
    from muscle_fmu.fit.entries import PARAMETER_NAMES
    problem = watch.problem
    cost, z = problem.best
    shared, per = problem.values(z)
    return {"status": "partial", "reason": f"{reason}, in the {watch.stage}, after {seconds:.1f} s: the best "
            "point so far, not an optimum", "parameters": {n: float(shared[n]) for n in PARAMETER_NAMES},
            "fitted": [e.label(problem.trials) for e in problem.entries], "cost": cost,
            "model_runs": problem.runs, "trials": [{"file": tr.file, "settings": {**tr.settings, **own}}
                                                   for tr, own in zip(problem.trials, per)]}
