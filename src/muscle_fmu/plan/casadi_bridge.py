"""A Python function with its Jacobian, and optionally the Jacobian's own derivative, as a
CasADi Function (casadi.Callback), so Ipopt can call the planner's model runs: the value
(m x 1), the Jacobian (m x n) and d(Jacobian)/dx ((m n) x n, column-major as CasADi
flattens), all dense. Ipopt's Lagrangian Hessian is built from the last."""
from __future__ import annotations

import casadi
import numpy as np


class _Second(casadi.Callback):
    """d(Jacobian)/d(x, value, Jacobian's nominal value): the first from `second`, the rest 0."""

    def __init__(self, name, second, n, m):
        casadi.Callback.__init__(self)
        self.second, self.n, self.m = second, n, m
        self.construct(name, {})

    def get_n_in(self):
        return 3

    def get_n_out(self):
        return 2

    def get_sparsity_in(self, i):
        return [casadi.Sparsity.dense(self.n, 1), casadi.Sparsity.dense(self.m, 1),
                casadi.Sparsity.dense(self.m, self.n)][i]

    def get_sparsity_out(self, i):
        return casadi.Sparsity.dense(self.m * self.n, self.n if i == 0 else self.m)

    def eval(self, arg):
        x = np.array(arg[0]).ravel()
        return [self.second(x), np.zeros((self.m * self.n, self.m))]


class _Jacobian(casadi.Callback):
    def __init__(self, name, jac, n, m, second=None):
        casadi.Callback.__init__(self)
        self.jac, self.n, self.m, self.second = jac, n, m, second
        self._second = None
        self.construct(name, {})

    def has_jacobian(self):
        return self.second is not None

    def get_jacobian(self, name, inames, onames, opts):
        self._second = _Second(name, self.second, self.n, self.m)
        return self._second

    def get_n_in(self):
        return 2                                  # x and the function's (unused) value

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return casadi.Sparsity.dense(self.n, 1) if i == 0 else casadi.Sparsity.dense(self.m, 1)

    def get_sparsity_out(self, i):
        return casadi.Sparsity.dense(self.m, self.n)

    def eval(self, arg):
        return [np.atleast_2d(self.jac(np.array(arg[0]).ravel()))]


class _Function(casadi.Callback):
    def __init__(self, name, fun, jac, n, m, second=None):
        casadi.Callback.__init__(self)
        self.fun, self.jac, self.n, self.m, self.second = fun, jac, n, m, second
        self._jacobian = None                    # CasADi keeps no reference: this object must
        self.construct(name, {})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return casadi.Sparsity.dense(self.n, 1)

    def get_sparsity_out(self, i):
        return casadi.Sparsity.dense(self.m, 1)

    def eval(self, arg):
        return [np.atleast_1d(self.fun(np.array(arg[0]).ravel())).reshape(self.m, 1)]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jacobian = _Jacobian(name, self.jac, self.n, self.m, self.second)
        return self._jacobian


def callback(name, fun, jac, n: int, m: int, second=None) -> casadi.Callback:
    """second(x): d(jac)/dx, (m n) x n; where given, Ipopt can use an exact Hessian."""
    return _Function(name, fun, jac, n, m, second)
