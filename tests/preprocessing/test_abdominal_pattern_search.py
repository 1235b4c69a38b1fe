"""Generalised pattern search (MATLAB patternsearch default semantics) on functions with known optima."""
from __future__ import annotations

import numpy as np
import pytest

from preprocessing.mocap.pattern_search import PatternSearchOptions, pattern_search


def rosenbrock(x):
    return float(100.0 * (x[1] - x[0] ** 2) ** 2 + (1.0 - x[0]) ** 2)


def test_shifted_quadratic():
    c = np.array([1.5, -2.25, 0.75, 3.0])
    w = np.array([1.0, 4.0, 0.5, 2.0])
    r = pattern_search(lambda x: float(np.sum(w * (x - c) ** 2)), np.zeros(4))
    assert np.allclose(r.x, c, atol=1e-5)
    assert r.fun < 1e-9
    assert r.exit_reason in ("mesh_tolerance", "step_tolerance", "function_tolerance")


def test_first_poll_is_opportunistic_and_mesh_doubles():
    """From x0 = 0 with minimum at (3, 0): the first poll direction +e1 succeeds (1 evaluation beyond x0),
    the mesh then doubles (1 -> 2) as with MeshExpansionFactor = 2."""
    r = pattern_search(lambda x: float((x[0] - 3) ** 2 + x[1] ** 2), [0.0, 0.0])
    h = r.history
    assert h[0]["success"] and h[0]["n_evaluations"] == 2 and h[0]["mesh_size"] == 1.0
    assert h[1]["mesh_size"] == 2.0
    assert np.allclose(r.x, [3, 0], atol=1e-6)


def test_complete_poll_evaluates_all_2n():
    r = pattern_search(lambda x: float(np.sum((x - 0.3) ** 2)), np.zeros(3),
                       options=PatternSearchOptions(complete_poll=True, max_iterations=1))
    assert r.n_evaluations == 1 + 6


def test_contraction_after_failed_poll():
    r = pattern_search(lambda x: float(np.sum(x ** 2)), np.zeros(2), options=PatternSearchOptions(max_iterations=3))
    assert [e["mesh_size"] for e in r.history] == [1.0, 0.5, 0.25]
    assert not any(e["success"] for e in r.history)


def test_rosenbrock():
    opts = PatternSearchOptions(max_function_evaluations=200000, max_iterations=100000)
    r = pattern_search(rosenbrock, [-1.2, 1.0], options=opts)
    # GPS converges slowly in the curved valley but reaches the known optimum (1, 1)
    assert np.allclose(r.x, [1.0, 1.0], atol=2e-3)
    assert r.fun < 1e-5


def test_bounds_respected_and_active():
    r = pattern_search(lambda x: float(np.sum((x - 2.0) ** 2)), [0.0, 0.0], lb=[-1, -1], ub=[1.0, 1.5])
    assert np.allclose(r.x, [1.0, 1.5], atol=1e-6)


def test_scaling():
    """Badly scaled problem solved in u = x / scale."""
    c = np.array([0.01, 300.0])
    r = pattern_search(lambda x: float(((x[0] - c[0]) / 0.01) ** 2 + ((x[1] - c[1]) / 100.0) ** 2), [0.0, 0.0],
                       scale=[0.01, 100.0])
    assert np.allclose(r.x, c, rtol=1e-5)


def test_evaluation_budget():
    r = pattern_search(rosenbrock, [-1.2, 1.0], options=PatternSearchOptions(max_function_evaluations=50))
    assert r.n_evaluations <= 50 and r.exit_reason == "max_function_evaluations"


def test_bad_x0():
    with pytest.raises(ValueError):
        pattern_search(rosenbrock, [5.0, 0.0], lb=[0, 0], ub=[1, 1])
