"""The force-element interface summed by the solver's assembly (sim.solver.newton.assemble).

A **force element** contributes generalised forces to the unknowns. Two families share one result
type, :class:`ElementResult`:

* *point elements* act on the points of a block (FE solid, strands, facet contact, nodal gravity):
  ``evaluate(ctx, X, tangent)`` with X the block's current point positions (np, 3);
* *body elements* act on the dynamic bodies directly (body gravity, applied moments and point
  forces): ``evaluate(ctx, tangent)``, results in the global 6n absolute-twist layout.

Each returns the forces (point forces f, and/or body wrenches W: world force, moment about the
body frame origin), the tangent −∂(f, W)/∂(X, δ), for velocity-dependent body elements (muscle
force–velocity, damping) also −∂W/∂V (the solver adds it through ∂V/∂δ of the backward-Euler
step; the body twists V are in the :class:`Context`), the energy where the element has a potential
(else 0), and ``d_inputs``: the derivative of its forces with respect to named per-call inputs
("load_factor"; "excitations" for muscle-like elements), each with a trailing input axis.

Per-call inputs are a frozen :class:`StepInputs`; the load case and the body poses come in the
:class:`Context`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from sim import fe
from sim.fe.kernels import CompiledPlan, evaluate_compiled

#: values of the ``kernels`` option: numba-compiled element loops, or the numpy reference path
KERNELS = ("compiled", "numpy")


@dataclass(frozen=True)
class StepInputs:
    """Inputs of one residual evaluation / solver call."""

    load_factor: float = 0.0                   # ramp factor λ of the applied loads [-]
    time: float = 0.0                          # [s]
    h: float = 0.0                             # time step [s] (0: static)
    excitations: np.ndarray = field(default_factory=lambda: np.zeros(0))   # (m,) [-], empty for the passive model
    gravity_scale: float = 1.0                 # factor on gravity (the active model ramps it up from 0) [-]
    paths: object = None                       # frozen musculotendon path geometry of the step
                                               # (sim.muscles.paths.PathGeometry), None without muscles

    @property
    def n_excitations(self) -> int:
        return int(np.size(self.excitations))


@dataclass(frozen=True)
class Context:
    """Everything an element may read besides its own geometry (no mutable state)."""

    kin: object                                # sim.bodies.multibody.Kinematics
    mb: object                                 # sim.bodies.multibody.Multibody
    load: object                               # sim.forces.loads.LoadCase
    inputs: StepInputs
    fe_executor: object = None                 # optional concurrent.futures executor for sim.fe.evaluate
    V: np.ndarray | None = None                # (6n,) absolute twists of the dynamic bodies at this iterate
                                               # (backward Euler: pose difference / h), None in static solves


@dataclass
class ElementResult:
    energy: float = 0.0
    f: np.ndarray | None = None                # (np,3) point forces [N]
    K: sp.spmatrix | None = None               # (3np,3np) −∂f/∂X
    bodies: tuple = ()                         # point elements: table bodies of the direct terms below
    W: np.ndarray | None = None                # (6k,) direct body wrenches (body elements: (6n,) global)
    Kxb: np.ndarray | None = None              # (3np,6k) −∂f/∂δ_b
    Kbx: np.ndarray | None = None              # (6k,3np) −∂W/∂X
    Kbb: np.ndarray | None = None              # (6k,6k) −∂W/∂δ_b
    Cbb: np.ndarray | None = None              # body elements: (6n,6n) −∂W/∂V (velocity-dependent forces)
    d_inputs: dict = field(default_factory=dict)   # name -> (df (np,3,m) | None, dW (6k,m) | None)
    detail: object = None                      # element-specific result (for outputs)


class InvertedElementError(RuntimeError):
    def __init__(self, block: str, elements):
        self.block = block
        self.elements = np.asarray(elements)
        super().__init__(f"{block}: element(s) with det F <= 0: {self.elements[:10].tolist()}"
                         + (" ..." if self.elements.size > 10 else ""))


def pad_square(K: sp.csr_matrix, n: int) -> sp.csr_matrix:
    """Embed a square CSR matrix as the leading block of an n × n one."""
    if K.shape[0] == n:
        return K
    indptr = np.concatenate([K.indptr, np.full(n - K.shape[0], K.indptr[-1])])
    return sp.csr_matrix((K.data, K.indices, indptr), shape=(n, n))


def solid_forces(solid, x: np.ndarray, tangent: bool, plan: CompiledPlan | None, executor=None):
    """Internal forces (and tangent) of a solid at nodal positions x: the compiled kernels
    (sim.fe.kernels) with the block's plan, or the numpy reference path (sim.fe.evaluate) if
    ``plan`` is None. Both return the same :class:`sim.fe.assembly.SolidResult`."""
    if plan is not None:
        return evaluate_compiled(solid, x, tangent, plan=plan)
    return fe.evaluate(solid, x, tangent=tangent, executor=executor)


@dataclass(frozen=True, eq=False)
class SolidElement:
    """Hyperelastic FE continuum (sim.fe) on the first ``solid.n_nodes`` points of a block.
    ``plan``: the compiled-kernel plan built with the model (None: numpy reference path)."""

    name: str
    solid: object                              # sim.fe.SolidModel
    block: str                                 # block name, for messages
    plan: CompiledPlan | None = None

    def evaluate(self, ctx: Context, X: np.ndarray, tangent: bool = True) -> ElementResult:
        n_fe = self.solid.n_nodes
        res = solid_forces(self.solid, X[:n_fe], tangent, self.plan, ctx.fe_executor)
        if not res.ok:
            raise InvertedElementError(self.block, np.asarray(self.solid.element_ids)[res.inverted])
        f = np.zeros_like(X)
        f[:n_fe] -= res.f_int.reshape(-1, 3)
        K = pad_square(res.K, 3 * len(X)) if tangent else None
        return ElementResult(energy=res.energy, f=f, K=K, detail=res)


def _csr_rows(indptr: np.ndarray) -> np.ndarray:
    return np.repeat(np.arange(indptr.size - 1, dtype=np.int64), np.diff(indptr))


@dataclass(frozen=True, eq=False)
class TangentPattern:
    """Fixed sparsity pattern of a block's summed point tangent and the maps that split it.

    Built once with the model (a block field, read-only) from the largest pattern every point element
    can produce: the solid's CSR pattern, every strand of every strand set taut, every contact node in
    contact, and the diagonal of the free dofs. At run time the element tangents are scattered into
    one data array ``U`` on this pattern (the solid through a precomputed slot map, other elements
    by a binary search of their entries' keys), and the four parts the condensation needs are
    gathered from ``U`` by precomputed index arrays onto fixed CSR patterns:

    * ``ff`` free × free (K_ff: the same pattern at every state, so a symbolic factorisation is reused;
      entries of slack strands or open contacts are explicit zeros), ``ff_diag`` its diagonal slots;
    * ``fa``, ``af``, ``aa``: free × attached, attached × free, attached × attached (attached = the
      points on bodies with unknowns, ``att_dyn``), multiplied with the rigid map G by the solver.

    This replaces sparse matrix sums and fancy indexing (``K[fd][:, fd]``) in the hot loop; the values
    are the same sums in another order (round-off).
    """

    n: int                        # 3 × points of the block
    keys: np.ndarray              # (nnz,) row·n + col of every slot, ascending (CSR order)
    solid_slots: np.ndarray       # (nnz_solid,) slot of every entry of the (padded) solid CSR tangent
    parts: dict                   # name -> (indptr, indices, take, shape)
    ff_diag: np.ndarray           # (3nf,) data positions of the K_ff diagonal

    @property
    def nnz(self) -> int:
        return int(self.keys.size)

    @classmethod
    def build(cls, npts: int, solid, blocks: list, fd: np.ndarray, ad: np.ndarray) -> "TangentPattern":
        """``solid``: sim.fe.SolidModel on the first points (or None); ``blocks``: index arrays of
        point groups whose dofs are fully coupled (strands, contact nodes); fd / ad: free and
        attached dofs (ascending)."""
        n = 3 * npts
        keys = [fd * n + fd]
        if solid is not None:
            srows = _csr_rows(np.asarray(solid.csr_indptr))
            skeys = srows * n + np.asarray(solid.csr_indices, np.int64)
            keys.append(skeys)
        for idx in blocks:
            idx = np.asarray(idx, np.int64)
            dof = (3 * idx[..., None] + np.arange(3)).reshape(idx.shape[0], -1)
            keys.append((dof[:, :, None] * n + dof[:, None, :]).ravel())
        k = np.unique(np.concatenate(keys))
        solid_slots = np.searchsorted(k, skeys) if solid is not None else np.zeros(0, np.int64)
        rows, cols = k // n, k % n
        parts = {}
        for name, rsel, csel in (("ff", fd, fd), ("fa", fd, ad), ("af", ad, fd), ("aa", ad, ad)):
            rmap = -np.ones(n, np.int64)
            rmap[rsel] = np.arange(rsel.size)
            cmap = -np.ones(n, np.int64)
            cmap[csel] = np.arange(csel.size)
            take = np.flatnonzero((rmap[rows] >= 0) & (cmap[cols] >= 0))
            r, c = rmap[rows[take]], cmap[cols[take]]            # monotone maps: CSR order is kept
            indptr = np.zeros(rsel.size + 1, np.int64)
            np.cumsum(np.bincount(r, minlength=rsel.size), out=indptr[1:])
            parts[name] = (indptr, c.astype(np.int32 if csel.size < 2 ** 31 else np.int64), take, (rsel.size, csel.size))
        ip, ind, _, _ = parts["ff"]
        ff_rows = _csr_rows(ip)
        ff_diag = np.flatnonzero(ff_rows == ind)
        assert ff_diag.size == fd.size
        for a in (k, solid_slots, ff_diag, *(x for p in parts.values() for x in p[:3])):
            a.setflags(write=False)
        return cls(n, k, solid_slots, parts, ff_diag)

    def scatter(self, U: np.ndarray, K: sp.csr_matrix, solid: bool) -> bool:
        """U += K on this pattern; False (U unchanged) if K has an entry outside the pattern."""
        if solid and K.nnz == self.solid_slots.size:
            U[self.solid_slots] += K.data
            return True
        K = K.tocsr()
        kk = _csr_rows(K.indptr) * self.n + K.indices
        s = np.searchsorted(self.keys, kk)
        if s.size and not np.array_equal(self.keys[np.minimum(s, self.keys.size - 1)], kk):
            return False
        if K.has_canonical_format:
            U[s] += K.data
        else:
            np.add.at(U, s, K.data)
        return True

    def part(self, U: np.ndarray, name: str) -> sp.csr_matrix:
        indptr, indices, take, shape = self.parts[name]
        return sp.csr_matrix((U[take], indices, indptr), shape=shape)
