"""Compiled strand kernel (sim.forces.strand_kernels) against the numpy path (sim.forces.springs):
energy, lengths, tensions, point forces and the CSR tangent equal to 1e-12 relative, for two-point
ligaments, multi-point fibres (taut and slack) and the constant-tension follower path."""
from __future__ import annotations

import numpy as np
import pytest

from sim.forces.springs import ConstantTension, StrandSet, TableLaw, UWLaw, evaluate_strands, lengths
from sim.forces.strand_kernels import evaluate_strands_compiled

TABLES = ((np.array([-0.1, 0.0, 0.02, 0.05, 0.2]), np.array([0.0, 0.0, 2e6, 1.2e7, 8e7])),
          (np.array([0.0, 0.03, 0.3]), np.array([0.0, 5e6, 9e7])))


def _points(n=40, seed=0):
    return np.random.default_rng(seed).uniform(-0.02, 0.02, (n, 3))


def _sets(X):
    rng = np.random.default_rng(1)
    two = rng.permutation(len(X))[:20].reshape(10, 2)
    L = lengths(X, two)
    lig = StrandSet("LIG", two, UWLaw.from_geometry(L, rng.uniform(-0.1, 0.1, 10), 0.05, rng.uniform(50, 500, 10)))
    multi = np.stack([rng.permutation(len(X))[:7] for _ in range(12)])
    Lm = lengths(X, multi)
    fib = StrandSet("CF", multi, TableLaw(Lm * rng.uniform(0.9, 1.05, 12), np.full(12, 1e-7),
                                          rng.integers(0, 2, 12), TABLES))
    path = StrandSet("FL", np.stack([np.arange(6), np.arange(6, 12)]), ConstantTension(np.array([250.0, 250.0])))
    return lig, fib, path


def _rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.abs(a - b).max() / max(np.abs(a).max(), 1e-300))


@pytest.mark.parametrize("which", [0, 1, 2])
def test_compiled_strands_match_numpy_path(which):
    X = _points()
    s = _sets(X)[which]
    x = X + np.random.default_rng(7).normal(scale=1e-3, size=X.shape)
    x[s.index[0, 1]] = x[s.index[0, 0]]                       # one zero-length segment
    for tangent in (False, True):
        rn = evaluate_strands(s, x, tangent=tangent, scale=0.7)
        rc = evaluate_strands_compiled(s, x, tangent=tangent, scale=0.7)
        assert rc.energy == pytest.approx(rn.energy, rel=1e-12, abs=1e-300)
        assert _rel(rn.length, rc.length) < 1e-12 and _rel(rn.tension + 1e-300, rc.tension + 1e-300) < 1e-12
        assert _rel(rn.f, rc.f) < 1e-12
        if tangent:
            assert rn.K.shape == rc.K.shape
            assert (abs(rn.K - rc.K)).max() <= 1e-12 * max(abs(rn.K).max(), 1e-300)
        else:
            assert rc.K is None


def test_slack_set_has_empty_tangent():
    X = _points()
    lig = _sets(X)[0]
    x = X.mean(axis=0) + 0.5 * (X - X.mean(axis=0))           # everything shortened: all slack
    rc, rn = evaluate_strands_compiled(lig, x), evaluate_strands(lig, x)
    assert np.all(rc.tension == 0) and rc.K.nnz == 0 and rn.K.nnz == 0 and rc.energy == 0.0
