"""Compiled (numba) strand geometry, forces and tangent blocks for :mod:`sim.forces.springs`.

:func:`evaluate_strands_compiled` returns the :class:`~sim.forces.springs.StrandResult` of
:func:`sim.forces.springs.evaluate_strands` (same energy, lengths, tensions, point forces and the same
CSR tangent, to round-off). The segment geometry (lengths, unit vectors, ∂l/∂X), the point-force
scatter and the dense per-strand tangent blocks T'(l) g gᵀ + T Σ_seg (I − u uᵀ)/ℓ ⊗ [[1, −1], [−1, 1]]
run in one compiled loop; the tension laws are the laws' own ``evaluate`` (numpy, unchanged), and the
sparse tangent is built from the same triplets the numpy path builds. Kernels are ``@njit(cache=True, nogil=True)``
(on-disk cache next to this file, keyed by source and argument types; no other state).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numba import njit

from sim.forces.springs import StrandResult, StrandSet


@njit(cache=True, nogil=True)
def _geometry(X, idx):
    """Segment lengths ℓ (ns, m−1), unit vectors u (ns, m−1, 3) (0 for ℓ = 0) and strand lengths l (ns,)."""
    ns, m = idx.shape
    ell = np.empty((ns, m - 1))
    u = np.zeros((ns, m - 1, 3))
    l = np.zeros(ns)
    for s in range(ns):
        for j in range(m - 1):
            p, q = idx[s, j], idx[s, j + 1]
            d0 = X[q, 0] - X[p, 0]
            d1 = X[q, 1] - X[p, 1]
            d2 = X[q, 2] - X[p, 2]
            L = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            ell[s, j] = L
            l[s] += L
            if L > 0.0:
                u[s, j, 0] = d0 / L
                u[s, j, 1] = d1 / L
                u[s, j, 2] = d2 / L
    return ell, u, l


@njit(cache=True, nogil=True)
def _forces(idx, u, T, npts):
    """Point forces f (npts, 3): f_j = −T ∂l/∂P_j = T (u_j − u_{j−1})."""
    ns, m = idx.shape
    f = np.zeros((npts, 3))
    for s in range(ns):
        for j in range(m):
            for c in range(3):
                g = (u[s, j - 1, c] if j > 0 else 0.0) - (u[s, j, c] if j < m - 1 else 0.0)
                f[idx[s, j], c] += -T[s] * g
    return f


@njit(cache=True, nogil=True)
def _tangent(idx, u, ell, T, dT, active):
    """Dense tangent blocks (na, 3m, 3m) of the active strands and their global dof triplets."""
    ns, m = idx.shape
    m3 = 3 * m
    na = active.size
    Kd = np.zeros((na, m3, m3))
    rows = np.empty((na, m3, m3), np.int64)
    cols = np.empty((na, m3, m3), np.int64)
    g = np.empty(m3)
    dof = np.empty(m3, np.int64)
    for t in range(na):
        s = active[t]
        for j in range(m):
            for c in range(3):
                g[3 * j + c] = (u[s, j - 1, c] if j > 0 else 0.0) - (u[s, j, c] if j < m - 1 else 0.0)
                dof[3 * j + c] = 3 * idx[s, j] + c
        for p in range(m3):
            for q in range(m3):
                Kd[t, p, q] = dT[s] * g[p] * g[q]
                rows[t, p, q] = dof[p]
                cols[t, p, q] = dof[q]
        for j in range(m - 1):
            L = ell[s, j] if ell[s, j] > 0.0 else 1.0
            for a in range(3):
                for b in range(3):
                    h = T[s] * ((1.0 if a == b else 0.0) - u[s, j, a] * u[s, j, b]) / L
                    Kd[t, 3 * j + a, 3 * j + b] += h
                    Kd[t, 3 * (j + 1) + a, 3 * (j + 1) + b] += h
                    Kd[t, 3 * j + a, 3 * (j + 1) + b] -= h
                    Kd[t, 3 * (j + 1) + a, 3 * j + b] -= h
    return Kd, rows, cols


def evaluate_strands_compiled(s: StrandSet, X: np.ndarray, tangent: bool = True, scale: float = 1.0) -> StrandResult:
    """Compiled equivalent of :func:`sim.forces.springs.evaluate_strands` (same result)."""
    X = np.ascontiguousarray(X, dtype=float)
    idx = np.ascontiguousarray(s.index, dtype=np.int64)
    npts = X.shape[0]
    ell, u, l = _geometry(X, idx)
    W, T, dT = s.law.evaluate(l)
    if scale != 1.0:                          # the gain on the law, as in the numpy path
        W, T, dT = scale * W, scale * T, scale * dT
    T = np.ascontiguousarray(T, dtype=float)
    f = _forces(idx, u, T, npts)
    K = None
    if tangent:
        active = np.flatnonzero((T != 0) | (dT != 0))
        if active.size:
            Kd, rows, cols = _tangent(idx, u, ell, T, np.ascontiguousarray(dT, dtype=float), active)
            K = sp.csr_matrix((Kd.reshape(-1), (rows.reshape(-1), cols.reshape(-1))), shape=(3 * npts, 3 * npts))
        else:
            K = sp.csr_matrix((3 * npts, 3 * npts))
    return StrandResult(float(W.sum()), l, T, f, K)
