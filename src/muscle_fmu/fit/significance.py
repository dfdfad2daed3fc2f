"""The one test the fit's optional parts pass to be kept (a baseline form's extra terms,
a fatigue mechanism, the activation stage): the cost must fall by more than chance would
with the extra parameters, in residual variances above the chi-square 0.999 quantile of
their count."""
from __future__ import annotations

CHI2 = {1: 10.83, 2: 13.82, 3: 16.27}   # chi-square 0.999 quantiles by degrees of freedom


def residual_variance(res) -> float:
    """A fit's residual variance: its cost over the residuals less the fitted count."""
    n = sum(len(t) for t in res.times)
    return res.cost / max(n - len(res.fitted), 1)
