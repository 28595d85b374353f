"""The Mahalanobis gate on measurements, with its χ² threshold from the degrees of freedom and
a probability, shared by every estimator that gates (the factor graphs with 3 dof, the Kalman
filter with 2).

A measurement z with covariance R is tested against a prediction x̂ with covariance P by
d² = eᵀ(P + R)⁻¹e, e = z − x̂; it passes when d² is within the χ² quantile of `probability`.
The gate never gives way by itself: an estimator whose own estimate went wrong is re-localized
by a consensus of the fixes it refused (graph/relocalize.py), never by wearing the gate down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from vitagloc.geometry import cholesky3


def chi2_cdf(x: float, dof: int) -> float:
    """P(X ≤ x) for X ~ χ²(dof): the regularized lower incomplete gamma P(dof/2, x/2), by its
    power series (exact to rounding for the small dof and quantiles a gate uses)."""
    if x <= 0.0:
        return 0.0
    a, h = 0.5 * dof, 0.5 * x
    term = total = 1.0 / a
    n = 0
    while term > 1e-17 * total:
        n += 1
        term *= h / (a + n)
        total += term
    return min(1.0, math.exp(a * math.log(h) - h - math.lgamma(a)) * total)


def chi2_quantile(dof: int, probability: float) -> float:
    """The x with P(X ≤ x) = probability for X ~ χ²(dof), by bisection on `chi2_cdf`."""
    if dof < 1 or not 0.0 < probability < 1.0:
        raise ValueError("need dof ≥ 1 and 0 < probability < 1")
    lo, hi = 0.0, float(dof)
    while chi2_cdf(hi, dof) < probability:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if chi2_cdf(mid, dof) < probability:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-12 * hi:
            break
    return 0.5 * (lo + hi)


def _cholesky_distance2(e: list[float], c: list[float]) -> float | None:
    """eᵀ·C⁻¹·e for a 3×3 C (row-major, its lower triangle read) through its Cholesky factor, in
    floats: np.linalg.solve costs ten times more for a 3×3, and every fix is gated. None when
    C is not clearly positive definite (then numpy decides, its errors included)."""
    factor = cholesky3(c, 1e-12)
    if factor is None:
        return None
    l00, l10, l11, l20, l21, l22 = factor
    y0 = e[0] / l00
    y1 = (e[1] - l10 * y0) / l11
    y2 = (e[2] - l20 * y0 - l21 * y1) / l22
    d2 = y0 * y0 + y1 * y1 + y2 * y2
    return d2 if math.isfinite(d2) else None


class Verdict(Enum):
    """What the gate made of one measurement."""

    PASS = "pass"
    REJECT = "reject"


@dataclass
class MahalanobisGate:
    """χ² gate of `dof` degrees of freedom at `probability`; probability 0 turns it off."""

    dof: int
    probability: float
    threshold: float = field(init=False)

    def __post_init__(self) -> None:
        self.threshold = chi2_quantile(self.dof, self.probability) if self.enabled else math.inf

    @property
    def enabled(self) -> bool:
        """Whether the gate tests anything (probability > 0)."""
        return self.probability > 0.0

    @staticmethod
    def distance2(residual: np.ndarray, cov: np.ndarray) -> float:
        """The squared Mahalanobis distance eᵀ·cov⁻¹·e of a residual."""
        if residual.shape == (3,) and cov.shape == (3, 3):
            d2 = _cholesky_distance2(residual.tolist(), cov.ravel().tolist())
            if d2 is not None:
                return d2
        return float(residual @ np.linalg.solve(cov, residual))

    def judge(self, d2: float) -> Verdict:
        """Pass or reject."""
        return Verdict.PASS if d2 <= self.threshold else Verdict.REJECT
