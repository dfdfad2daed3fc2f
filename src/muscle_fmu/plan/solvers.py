"""The solvers a plan can use, on one problem (plan.problem.Tracking): bounds on x and
inequalities g(x) >= 0 (the timing order, the threshold where amplitude and width both vary,
the charge ceiling).

- least-squares: scipy's trust-region reflective least_squares on the residuals with their
  Jacobian (Gauss-Newton steps); bounds only, so only where there is no inequality;
- trust-constr: scipy's, with the Gauss-Newton Hessian 2 J^T J of the cost;
- slsqp: scipy's SLSQP with the gradient 2 J^T r (its own quasi-Newton Hessian);
- ipopt: Ipopt through CasADi with the same Gauss-Newton Hessian (the constraints' curvature
  left out), where casadi is installed.
`benchmarks/bench_plan.py` measures them on the same targets. `auto` is least-squares where
there are bounds only (the 3 s ramp: 1.75 s against SLSQP's 20.5 s and Ipopt's 2.3 s, the
same cost), SLSQP otherwise (Ipopt needs casadi; trust-constr often ends at its iteration
limit or short of the others' cost).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import Bounds, LinearConstraint, NonlinearConstraint, least_squares, minimize

from muscle_fmu.model.equations import ModelError

SOLVERS = ("auto", "least-squares", "trust-constr", "slsqp", "ipopt")


@dataclass
class Inequality:
    """g(x) >= 0, a vector, with its Jacobian; `matrix` (A, b) where it is A x - b."""
    fun: object
    jac: object
    matrix: tuple | None = None


@dataclass
class Solution:
    x: np.ndarray
    iterations: int
    message: str
    solver: str


def choose(method: str, inequalities: list) -> str:
    if method == "auto":
        return "slsqp" if inequalities else "least-squares"
    if method == "least-squares" and inequalities:
        raise ModelError("--solver least-squares: takes bounds only; this plan has constraints between pulses "
                         "or a charge ceiling (use trust-constr, slsqp or ipopt)")
    return method


def solve(problem, x0, lb, ub, inequalities: list, method: str = "auto", iterations: int = 200) -> Solution:
    method = choose(method, inequalities)
    x0 = np.clip(x0, lb, ub)
    scale = 1.0 / max(problem.cost(x0), 1e-300)      # the cost relative to the start's: tolerances are relative
    cost, gradient = (lambda x: scale * problem.cost(x)), (lambda x: scale * problem.gradient(x))
    hessian = lambda x: scale * problem.gauss_newton_hessian(x)      # noqa: E731
    if method == "least-squares":
        sol = least_squares(problem.residuals, x0, jac=problem.residual_jacobian, bounds=(lb, ub), method="trf",
                            ftol=1e-10, xtol=1e-10, gtol=1e-10, max_nfev=iterations)
        return Solution(sol.x, int(sol.nfev), sol.message, method)
    if method == "trust-constr":
        cons = [LinearConstraint(g.matrix[0], g.matrix[1], np.inf) if g.matrix is not None else
                NonlinearConstraint(g.fun, 0.0, np.inf, jac=g.jac, hess=lambda x, v: np.zeros((len(x), len(x))))
                for g in inequalities]
        sol = minimize(cost, x0, jac=gradient, hess=hessian,
                       method="trust-constr", bounds=Bounds(lb, ub), constraints=cons,
                       options={"maxiter": iterations, "gtol": 1e-10, "xtol": 1e-10,
                                "initial_barrier_parameter": 1e-6, "initial_tr_radius": 0.1})
        return Solution(sol.x, int(sol.nit), sol.message, method)
    if method == "slsqp":
        cons = [{"type": "ineq", "fun": g.fun, "jac": g.jac} for g in inequalities]
        sol = minimize(cost, x0, jac=gradient, method="SLSQP", bounds=list(zip(lb, ub)),
                       constraints=cons, options={"maxiter": iterations, "ftol": 1e-12})
        return Solution(sol.x, int(sol.nit), sol.message, method)
    if method == "ipopt":
        return _ipopt((cost, gradient, hessian), x0, lb, ub, inequalities, iterations)
    raise ModelError(f"--solver {method}: expected one of {', '.join(SOLVERS)}")


def _ipopt(scaled, x0, lb, ub, inequalities, iterations) -> Solution:
    """Ipopt on the scaled (cost, gradient, Gauss-Newton Hessian)."""
    try:
        import casadi
    except ImportError:
        raise ModelError("--solver ipopt needs casadi: pip install casadi") from None
    from muscle_fmu.plan.casadi_bridge import callback
    n = len(x0)
    x = casadi.MX.sym("x", n)
    cost, gradient, hessian = scaled
    keep = [callback("cost", cost, lambda v: gradient(v)[None, :], n, 1, hessian)]
    nlp = {"x": x, "f": keep[0](x)}
    if inequalities:
        m = [len(np.atleast_1d(g.fun(x0))) for g in inequalities]
        keep += [callback(f"g{i}", g.fun, g.jac, n, k, lambda v, k=k: np.zeros((k * n, n)))   # curvature left out
                 for i, (g, k) in enumerate(zip(inequalities, m))]
        nlp["g"] = casadi.vertcat(*[c(x) for c in keep[1:]])
    opts = {"ipopt.hessian_approximation": "exact", "ipopt.max_iter": iterations, "ipopt.print_level": 0,
            "ipopt.tol": 1e-10, "ipopt.mu_init": 1e-6, "print_time": False}
    solver = casadi.nlpsol("plan", "ipopt", nlp, opts)
    sol = solver(x0=x0, lbx=lb, ubx=ub, **({"lbg": 0.0, "ubg": np.inf} if inequalities else {}))
    stats = solver.stats()
    return Solution(np.array(sol["x"]).ravel(), int(stats["iter_count"]), str(stats["return_status"]), "ipopt")
