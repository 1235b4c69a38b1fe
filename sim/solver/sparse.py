"""Factorisation back ends for one block's symmetric free-free tangent K_ff with many right-hand sides.

A :class:`SymmetricSolver` is the per-block *workspace* of repeated factorisations of matrices with one
sparsity pattern (the pattern of a disc or facet K_ff is fixed by the mesh, the strands and the contact
nodes): the symbolic analysis (fill-reducing ordering, elimination tree) is done once in the
constructor and reused by every :meth:`SymmetricSolver.factorise` where the back end supports it.

Back ends (``backend=``):

* ``"cholmod"`` — CHOLMOD (SuiteSparse) supernodal Cholesky LLᵀ through ``cvxopt.cholmod``; the cvxopt
  wheel on PyPI ships its own SuiteSparse, so ``pip install`` is enough (no system library). Symbolic
  analysis (AMD ordering, supernodes) once, numeric factorisation per call. Needs K_ff positive
  definite: if the numeric factorisation reports a non-positive pivot, this call falls back to SuperLU
  (counted in ``stats["fallbacks"]``).
* ``"pardiso"`` — Intel MKL PARDISO (``pypardiso`` provides the MKL runtime ``mkl_rt``; the solver is
  called here directly through ctypes), real symmetric indefinite (``mtype=-2``: Bunch–Kaufman with
  pivot perturbation 1e-8 and iterative refinement), METIS nested dissection once (phase 11), numeric
  factorisation (phase 22) per call, solve (phase 33). ``threads`` sets MKL's thread count (process-wide
  in MKL; 1 by default).
* ``"superlu"`` — scipy's SuperLU as today (``sim.solver.newton.factorise_block``: symmetric mode,
  minimum degree on Kᵀ+K, diagonal pivot threshold 0.1). No symbolic reuse in scipy's interface.

Only the upper triangle of K is passed to CHOLMOD and PARDISO; K must be symmetric (the disc and
facet K_ff are: ‖K − Kᵀ‖/‖K‖ ≤ 3e-20 measured on the real blocks, round-off of the strand terms; they
were positive definite at every state measured, smallest eigenvalue of the L4/5 block 220 N/m).

Measured on the real L1–S1 blocks (``python -m sim.benchmarks.kernels``, shared 2-core machine, load
≈ 4–5): factorisation + Z of all 15 blocks CHOLMOD 0.18–0.19 s CPU, PARDISO 0.19–0.21 s, SuperLU
0.97–1.05 s; fill of the five disc factors 5.8 M (L), 5.7 M (L), 11.7 M (L+U); one right-hand side
on all blocks 5 / 17 / 28–40 ms; RSS growth over 20 repeated factorisations 0 MB for all three
(in the main thread). PARDISO's METIS analysis takes 7.4–8.1 s for the 15 blocks and MKL adds
≈ 0.7 GB of libraries; with two MKL threads it was 4× slower on the loaded machine. scikit-sparse
(the other CHOLMOD wrapper) is source-only on PyPI and 0.5.0 does not build against Debian 12's
SuiteSparse 5.12 (it needs the SuiteSparse 7 API), so cvxopt's bundled CHOLMOD is the one that a
fresh machine gets from ``pip`` alone.
"""
from __future__ import annotations

import ctypes
import importlib.util
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

BACKENDS = ("cholmod", "pardiso", "superlu")


def availability() -> dict:
    """``{backend: None if usable else the reason}`` (checks that the Python package is importable)."""
    out = {"superlu": None}
    out["cholmod"] = None if importlib.util.find_spec("cvxopt") else "package cvxopt (bundles CHOLMOD) not installed"
    out["pardiso"] = None if importlib.util.find_spec("pypardiso") else "package pypardiso (MKL runtime) not installed"
    return out


@dataclass(frozen=True, eq=False)
class UpperPattern:
    """Upper-triangle CSR structure of a symmetric pattern and where its entries sit in a full CSR."""

    n: int
    indptr: np.ndarray        # (n+1,) int64, CSR of the upper triangle (col >= row), sorted columns
    indices: np.ndarray       # (nnz_u,) int64
    full_indptr: np.ndarray   # structure of the full matrix this was derived from
    full_indices: np.ndarray
    take: np.ndarray          # (nnz_u,) positions of the upper entries in the full matrix's data

    @classmethod
    def of(cls, K: sp.spmatrix) -> "UpperPattern":
        K = sp.csr_matrix(K)
        K.sort_indices()
        n = K.shape[0]
        rows = np.repeat(np.arange(n), np.diff(K.indptr))
        up = np.flatnonzero(K.indices >= rows)
        indptr = np.zeros(n + 1, np.int64)
        np.cumsum(np.bincount(rows[up], minlength=n), out=indptr[1:])
        return cls(n, indptr, K.indices[up].astype(np.int64), K.indptr.copy(), K.indices.copy(), up)

    def upper_data(self, K: sp.csr_matrix) -> np.ndarray | None:
        """Values of K on this upper pattern, or None if K has another structure."""
        if (K.shape[0] == self.n and K.indptr.size == self.full_indptr.size and K.indices.size == self.full_indices.size
                and np.array_equal(K.indptr, self.full_indptr) and np.array_equal(K.indices, self.full_indices)):
            return K.data[self.take]
        return None


def _csr(K) -> sp.csr_matrix:
    """K as a float CSR matrix with sorted column indices (no copy if it already is one)."""
    if not (sp.issparse(K) and K.format == "csr" and K.dtype == float):
        K = sp.csr_matrix(K, dtype=float)
    if not K.has_sorted_indices:
        K = K.sorted_indices()
    return K


def _upper_csr(K) -> tuple[sp.csr_matrix, UpperPattern]:
    K = _csr(K)
    return K, UpperPattern.of(K)


# ------------------------------------------------------------------------------------------ SuperLU
class _SuperLU:
    name = "superlu"

    def __init__(self, K: sp.csr_matrix, pattern: UpperPattern, threads: int):
        self.lu = None

    def factorise(self, K: sp.csr_matrix, upper: np.ndarray | None):
        self.lu = spla.splu(K.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1,
                            options={"SymmetricMode": True})

    def solve(self, B: np.ndarray) -> np.ndarray:
        return self.lu.solve(B)

    @property
    def nnz_factor(self) -> int:
        return int(self.lu.L.nnz + self.lu.U.nnz) if self.lu is not None else 0

    def close(self):
        self.lu = None


# ------------------------------------------------------------------------------------------ CHOLMOD
class _Cholmod:
    """CHOLMOD via cvxopt: lower CSC = the upper CSR arrays reinterpreted (K symmetric)."""

    name = "cholmod"

    def __init__(self, K: sp.csr_matrix, pattern: UpperPattern, threads: int):
        import cvxopt
        import cvxopt.cholmod
        self._cvx = cvxopt
        self._chol = cvxopt.cholmod
        n = pattern.n
        cols = np.repeat(np.arange(n, dtype=np.int64), np.diff(pattern.indptr))   # CSC column = CSR row
        self.A = cvxopt.spmatrix(cvxopt.matrix(np.ones(pattern.indices.size)), cvxopt.matrix(pattern.indices),
                                 cvxopt.matrix(cols), (n, n))
        self.F = self._chol.symbolic(self.A, uplo="L")
        self.n = n

    def factorise(self, K: sp.csr_matrix, upper: np.ndarray | None):
        self.A.V = self._cvx.matrix(upper)
        self._chol.numeric(self.A, self.F)          # ArithmeticError if not positive definite

    def solve(self, B: np.ndarray) -> np.ndarray:
        X = self._cvx.matrix(np.asfortranarray(B, dtype=float).reshape(self.n, -1))
        self._chol.solve(self.F, X)
        out = np.array(X)
        return out.reshape(B.shape)

    @property
    def nnz_factor(self) -> int:
        return int(self._chol.getfactor(self.F).V.size[0])     # copies L out (reporting only)

    def close(self):
        self.F = None


# ------------------------------------------------------------------------------------------ PARDISO
class _Pardiso:
    """MKL PARDISO, real symmetric indefinite, zero-based upper CSR, analysis once."""

    name = "pardiso"
    MTYPE = -2

    def __init__(self, K: sp.csr_matrix, pattern: UpperPattern, threads: int):
        from pypardiso import PyPardisoSolver
        self._lib = PyPardisoSolver().libmkl        # only to locate and load mkl_rt
        self._f = self._lib.pardiso
        self._f.restype = None
        self._set_threads = getattr(self._lib, "MKL_Set_Num_Threads")
        self._set_threads.argtypes = [ctypes.c_int]
        self.threads = int(threads)
        self.pt = np.zeros(64, np.int64)
        self.iparm = np.zeros(64, np.int32)
        ip = self.iparm
        ip[0] = 1        # iparm given
        ip[1] = 2        # METIS nested dissection
        ip[7] = 2        # max. iterative refinement steps
        ip[9] = 8        # pivot perturbation 1e-8
        ip[10] = 0       # no scaling (symmetric indefinite default)
        ip[12] = 0       # no weighted matching
        ip[17] = -1      # report nnz(L)
        ip[34] = 1       # zero-based indexing
        self.n = pattern.n
        self.ia = pattern.indptr.astype(np.int32)
        self.ja = pattern.indices.astype(np.int32)
        self.a = np.ones(self.ja.size)
        self.perm = np.zeros(self.n, np.int32)
        self._call(11, self.a, np.zeros((self.n, 1)))

    def _call(self, phase: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        self._set_threads(self.threads)
        b = np.asfortranarray(b, dtype=float)
        x = np.zeros_like(b)
        err = ctypes.c_int32(0)
        i32 = ctypes.POINTER(ctypes.c_int32)
        self._f(self.pt.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)), ctypes.byref(ctypes.c_int32(1)),
                ctypes.byref(ctypes.c_int32(1)), ctypes.byref(ctypes.c_int32(self.MTYPE)),
                ctypes.byref(ctypes.c_int32(phase)), ctypes.byref(ctypes.c_int32(self.n)),
                a.ctypes.data_as(ctypes.c_void_p), self.ia.ctypes.data_as(i32), self.ja.ctypes.data_as(i32),
                self.perm.ctypes.data_as(i32), ctypes.byref(ctypes.c_int32(b.shape[1])),
                self.iparm.ctypes.data_as(i32), ctypes.byref(ctypes.c_int32(0)),
                b.ctypes.data_as(ctypes.c_void_p), x.ctypes.data_as(ctypes.c_void_p), ctypes.byref(err))
        if err.value != 0:
            raise ArithmeticError(f"PARDISO phase {phase} failed with error {err.value}")
        return x

    def factorise(self, K: sp.csr_matrix, upper: np.ndarray | None):
        self.a = np.ascontiguousarray(upper, dtype=float)
        self._call(22, self.a, np.zeros((self.n, 1)))

    def solve(self, B: np.ndarray) -> np.ndarray:
        B2 = np.asarray(B, dtype=float).reshape(self.n, -1)
        return self._call(33, self.a, B2).reshape(np.shape(B))

    @property
    def nnz_factor(self) -> int:
        return int(self.iparm[17])

    def close(self):
        if self.pt.any():
            self._call(-1, self.a, np.zeros((self.n, 1)))


_IMPL = {"superlu": _SuperLU, "cholmod": _Cholmod, "pardiso": _Pardiso}


class SymmetricSolver:
    """Workspace: repeated factorisations of symmetric sparse matrices with the pattern of ``K0``.

    ``factorise(K)`` (K: same CSR structure as ``K0``; another structure triggers a new symbolic
    analysis, counted in ``stats["reanalyses"]``), then ``solve(B)`` for (n,) or (n, m) right-hand
    sides. ``stats``: factorisations, reanalyses, fallbacks (CHOLMOD → SuperLU on a non-positive pivot).
    Call :meth:`close` (or use as a context manager) to release back-end memory (PARDISO).
    """

    def __init__(self, K0: sp.spmatrix, backend: str = "superlu", *, threads: int = 1):
        if backend not in _IMPL:
            raise ValueError(f"unknown backend {backend!r}; expected one of {BACKENDS}")
        reason = availability()[backend]
        if reason:
            raise ImportError(f"backend {backend!r} unavailable: {reason}")
        self.backend = backend
        self.threads = int(threads)
        K0, self.pattern = _upper_csr(K0)
        self.stats = {"factorisations": 0, "reanalyses": 0, "fallbacks": 0}
        self._impl = _IMPL[backend](K0, self.pattern, self.threads)
        self._active = self._impl

    def factorise(self, K: sp.spmatrix) -> "SymmetricSolver":
        K = _csr(K)
        upper = self.pattern.upper_data(K)
        if upper is None:                           # another pattern: analyse again
            self._impl.close()
            K, self.pattern = _upper_csr(K)
            self._impl = _IMPL[self.backend](K, self.pattern, self.threads)
            self.stats["reanalyses"] += 1
            upper = self.pattern.upper_data(K)
        self._active = self._impl
        try:
            self._impl.factorise(K, upper)
        except ArithmeticError:
            if self.backend == "superlu":
                raise
            fb = _SuperLU(K, self.pattern, 1)
            fb.factorise(K, upper)
            self._active = fb
            self.stats["fallbacks"] += 1
        self.stats["factorisations"] += 1
        return self

    def solve(self, B) -> np.ndarray:
        return self._active.solve(np.asarray(B, dtype=float))

    @property
    def nnz_factor(self) -> int:
        """Non-zeros of the factor(s): L (Cholesky / LDLᵀ) or L + U (SuperLU)."""
        return self._active.nnz_factor

    def close(self):
        self._impl.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
