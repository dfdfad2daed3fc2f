"""The planner's least-squares problem on the decisions x.

Residuals: the tracking error on the grid relative to the target's peak, over sqrt(n) (its
moving average over a pulse period beside a tenth of itself, or as it is), then
sqrt(charge_weight * Q / Q_full) (so the cost, their sum of squares, is the mean squared
relative error plus the weighted relative charge). The force and its Jacobian at the last x
are kept, since every solver asks for the value and then the derivatives at the same point.
"""
from __future__ import annotations

import numpy as np

from muscle_fmu.plan.jacobian import force_jacobian, force_run

RAW_WEIGHT = 0.1     # beside the period-averaged error: the raw error, at this weight


class Tracking:
    def __init__(self, pool, shared, decisions, target, rest, p, charge_weight=0.0, q_full=1.0,
                 reach=np.inf, compress=True, window: int = 1):
        self.pool, self.shared, self.decisions = pool, shared, decisions
        self.target, self.rest, self.p = target, rest, p
        self.peak = float(np.max(np.abs(target))) or 1.0
        self.charge_weight, self.q_full = charge_weight, q_full
        self.reach, self.compress = reach, compress
        self.window = max(int(window), 1)         # samples: the error is averaged over this many (a pulse period)
        self.runs = 0
        self._x = self._f = self._jx = self._j = None

    def force(self, x) -> np.ndarray:
        """Force above the resting tension at the plan's times."""
        if self._x is None or not np.array_equal(x, self._x):
            self._x, self._f = np.array(x), force_run(self.shared, self.decisions.schedule(x)) - self.rest
            self.runs += 1
        return self._f

    def force_jacobian(self, x) -> np.ndarray:
        if self._jx is None or not np.array_equal(x, self._jx):
            f = self.force(x) + self.rest
            self._j, n = force_jacobian(self.pool, self.shared, self.decisions, np.asarray(x), f, self.reach,
                                        self.compress)
            self._jx = np.array(x)
            self.runs += n
        return self._j

    def _tracked(self, a: np.ndarray) -> np.ndarray:
        """The error as tracked, along the first axis: as it is (window 1), or its moving average
        over `window` samples followed by RAW_WEIGHT times itself (which keeps the shape within
        a period, and the last samples, from being free)."""
        if self.window == 1:
            return a
        c = np.cumsum(np.concatenate([np.zeros((1,) + a.shape[1:]), a]), axis=0)
        return np.concatenate([(c[self.window:] - c[:-self.window]) / self.window, RAW_WEIGHT * a])

    # the charge Q(x) and dQ/dx
    def charge(self, x) -> float:
        return self.decisions.schedule(x).charge(self.p)

    def charge_gradient(self, x) -> np.ndarray:
        s, p, d = self.decisions.schedule(x), self.p, self.decisions
        tau = p["R_in"] * p["C"]
        per = {"amplitude": s.widths / p["R_ex"] + p["C"] * -np.expm1(-s.widths / tau),
               "width": s.amplitudes * (1.0 / p["R_ex"] + np.exp(-s.widths / tau) / p["R_in"]),
               "timing": np.zeros(d.n)}
        return np.concatenate([per[q] * d.scale[q][1] for q in d.vary])

    def residuals(self, x) -> np.ndarray:
        r = self._tracked(self.force(x) - self.target) / (self.peak * np.sqrt(len(self.target)))
        if self.charge_weight > 0.0:
            r = np.append(r, np.sqrt(self.charge_weight * self.charge(x) / self.q_full))
        return r

    def residual_jacobian(self, x) -> np.ndarray:
        jac = self._tracked(self.force_jacobian(x)) / (self.peak * np.sqrt(len(self.target)))
        if self.charge_weight > 0.0:
            s = max(float(np.sqrt(self.charge_weight * self.charge(x) / self.q_full)), 1e-12)
            jac = np.vstack([jac, self.charge_weight * self.charge_gradient(x) / (2.0 * s * self.q_full)])
        return jac

    def cost(self, x) -> float:
        r = self.residuals(x)
        return float(r @ r)

    def gradient(self, x) -> np.ndarray:
        return 2.0 * self.residual_jacobian(x).T @ self.residuals(x)

    def gauss_newton_hessian(self, x) -> np.ndarray:
        jac = self.residual_jacobian(x)
        return 2.0 * jac.T @ jac
