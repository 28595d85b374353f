"""The one Mahalanobis gate: its χ² threshold from the degrees of freedom and a probability;
it never gives way by itself (re-localization is the consensus's, tests/test_relocalize.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vitagloc.graph.gate import MahalanobisGate, Verdict, chi2_cdf, chi2_quantile


@pytest.mark.parametrize(
    ("dof", "p", "table"),
    # χ² quantiles from statistical tables (e.g. NIST/SEMATECH e-Handbook, table 1.3.6.7.4)
    [(1, 0.95, 3.841), (2, 0.999, 13.816), (3, 0.999, 16.266), (3, 0.95, 7.815), (6, 0.99, 16.812)],
)
def test_threshold_is_the_chi2_quantile(dof: int, p: float, table: float) -> None:
    assert chi2_quantile(dof, p) == pytest.approx(table, abs=1e-3)
    assert chi2_cdf(chi2_quantile(dof, p), dof) == pytest.approx(p, abs=1e-12)


def test_the_threshold_passes_the_stated_share_of_gaussian_residuals() -> None:
    rng = np.random.default_rng(1)
    cov = np.array([[0.04, 0.01, 0.0], [0.01, 0.09, 0.0], [0.0, 0.0, 0.01]])
    gate = MahalanobisGate(3, 0.99)
    e = rng.multivariate_normal(np.zeros(3), cov, 20000)
    passed = np.mean([gate.judge(gate.distance2(x, cov)) is Verdict.PASS for x in e])
    assert passed == pytest.approx(0.99, abs=0.003)


def test_no_run_of_rejections_wears_it_down() -> None:
    gate = MahalanobisGate(2, 0.999)
    assert [gate.judge(1e6) for _ in range(1000)] == [Verdict.REJECT] * 1000
    assert gate.judge(0.0) is Verdict.PASS


def test_probability_zero_turns_it_off() -> None:
    gate = MahalanobisGate(3, 0.0)
    assert not gate.enabled and gate.judge(1e12) is Verdict.PASS
    with pytest.raises(ValueError):
        chi2_quantile(3, 1.0)


def test_distance2_is_what_numpy_solves() -> None:
    rng = np.random.default_rng(5)
    for k in range(500):
        a = rng.normal(size=(3, 3)) * 10.0 ** rng.integers(-4, 3)
        cov = a @ a.T + 1e-9 * np.eye(3)
        e = rng.normal(size=3)
        want = float(e @ np.linalg.solve(cov, e))
        assert math.isclose(MahalanobisGate.distance2(e, cov), want, rel_tol=1e-6), k
    # not positive definite: numpy decides, its answer or its error
    indefinite = np.diag([1.0, -2.0, 3.0])
    e = np.array([1.0, 1.0, 1.0])
    assert MahalanobisGate.distance2(e, indefinite) == float(e @ np.linalg.solve(indefinite, e))
    with pytest.raises(np.linalg.LinAlgError):
        MahalanobisGate.distance2(e, np.zeros((3, 3)))
