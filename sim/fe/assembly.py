"""Total-Lagrangian hex8 / wedge6 solid kernel with mean-dilatation volumetric response.

``prepare`` builds a frozen :class:`SolidModel` once (all reference geometry, the CSR pattern of the
3n×3n stiffness and the sparse operator that sums element-matrix entries into the CSR data). ``evaluate`` returns
energy, internal force f = dW/dx and the consistent tangent K = df/dx for current coordinates x,
vectorised over elements (no per-element Python loop). Theory and index conventions: docs/fe.md.

Volumetric treatment (``volumetric=``):

* ``"mean_dilatation"`` (default, LSSBase.java l. 1501-1528; ArtiSynth soft incompressibility ELEMENT): for every
  element whose material has a bulk modulus K > 0 (Yeoh, Mooney–Rivlin) one pressure
  p_e = K (J̄_e - 1), J̄_e = V_e / V0_e, energy V0_e K/2 (J̄_e - 1)²; the isochoric part is evaluated
  at each Gauss point with the local J.
* ``"gauss"``: the bulk term K/2 (J-1)² at every Gauss point (full integration; locks for K ≫ μ).
  Only for verification / ablation.

Materials with K = 0 (Neo-Hookean) are always fully compressible at the Gauss points.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from preprocessing.core.errors import LSSInputError

from sim.fe.elements import REFERENCE_ELEMENTS, ReferenceElement
from sim.fe.materials import MooneyRivlin, NeoHookean, Yeoh

_VOLUMETRIC = ("mean_dilatation", "gauss")


@dataclass(frozen=True, eq=False)
class SolidModel:
    """Frozen FE model of one solid part (one cell type). Arrays are read-only. SI units."""

    X: np.ndarray                 # (n, 3) reference coordinates [m]
    conn: np.ndarray              # (ne, k) int64 node indices (0-based)
    cell_type: str                # "hex8" | "wedge6"
    material_index: np.ndarray    # (ne,) int64 index into ``materials``
    materials: tuple              # tuple of Yeoh | MooneyRivlin | NeoHookean
    element_ids: np.ndarray       # (ne,) ids used in messages (file ids if given, else 0..ne-1)
    volumetric: str               # "mean_dilatation" | "gauss"
    ref: ReferenceElement
    dNdX: np.ndarray              # (ne, ng, k, 3) dN_a/dX_J at the Gauss points [1/m]
    dNdX_t: np.ndarray            # (ne, ng*3, k) the same transposed ([e, 3g+J, a]), for batched matmul
    GG: np.ndarray | None         # (ne, ng, k*k) dN_a/dX · dN_b/dX (only if a Mooney–Rivlin material)
    wdetJ0: np.ndarray            # (ne, ng) Gauss weight × det(dX/dξ) [m^3]
    V0: np.ndarray                # (ne,) reference element volume [m^3]
    bulk: np.ndarray              # (ne,) bulk modulus of the element's volumetric term [Pa] (0 = none)
    edofs: np.ndarray             # (ne, 3k) global dof 3*node + i of element dof i*k + a
    csr_indptr: np.ndarray        # (3n + 1,) CSR row pointer of the stiffness pattern
    csr_indices: np.ndarray       # (nnz,) CSR column indices
    assembly_op: sp.csr_matrix    # (nnz, ne*(3k)^2): upper element entries [e, i*k+a, j*k+b] -> upper CSR slots
    upper_slots: np.ndarray       # CSR data slots on or above the diagonal
    lower_slots: np.ndarray       # CSR data slots below the diagonal ...
    lower_src: np.ndarray         # ... and the (upper) slots they are copied from
    node_valence: np.ndarray      # (n,) number of elements per node
    groups: tuple                 # ((material, element index array | slice), ...)
    n_basis: int                  # 2 (no C basis needed) or 3 (a Mooney–Rivlin material present)
    source: str | None = None     # file(s) the mesh came from, for messages
    parts: tuple = ()             # element blocks of BLOCK_ELEMENTS (element_parts), set by prepare

    @property
    def n_nodes(self) -> int:
        return int(self.X.shape[0])

    @property
    def n_elements(self) -> int:
        return int(self.conn.shape[0])

    @property
    def n_dofs(self) -> int:
        return 3 * self.n_nodes

    @property
    def nnz(self) -> int:
        return int(self.csr_indices.size)

    def dofs(self, nodes) -> np.ndarray:
        """Global dof numbers (3*node + c) of the given node indices, node-major."""
        nodes = np.asarray(nodes, dtype=np.int64).ravel()
        return (3 * nodes[:, None] + np.arange(3)).ravel()


@dataclass
class SolidResult:
    """Result of :func:`evaluate` (SI units)."""

    energy: float                 # stored strain energy [J]; +inf if any element is inverted
    f_int: np.ndarray             # (3n,) internal force dW/dx [N]; NaN if inverted
    K: sp.csr_matrix | None       # (3n, 3n) tangent df/dx [N/m]; None if not requested or inverted
    J_bar: np.ndarray             # (ne,) V_e / V0_e
    pressure: np.ndarray          # (ne,) element pressure [Pa], tension positive (see docs)
    min_detF: float               # smallest det F over all Gauss points
    inverted: np.ndarray          # (m,) element indices with det F <= 0 at any Gauss point
    detF: np.ndarray = field(repr=False, default=None)        # (ne, ng)
    sigma_m_gp: np.ndarray = field(repr=False, default=None)  # (ne, ng) tr(σ)/3 at Gauss points [Pa]

    @property
    def ok(self) -> bool:
        return self.inverted.size == 0


def _readonly(*arrays):
    for a in arrays:
        if a is not None:
            a.setflags(write=False)


def _err(source, problem, location=None, expected=None):
    return LSSInputError(source, problem, location=location, expected=expected)


def prepare(X, conn, cell_type: str, material_index, materials, *, element_ids=None,
            source: str | None = None, volumetric: str = "mean_dilatation") -> SolidModel:
    """Precompute everything that depends only on the reference configuration.

    ``X`` (n,3) m, ``conn`` (ne,k) 0-based node indices in the order of :mod:`sim.fe.elements`,
    ``material_index`` (ne,) into ``materials``. ``element_ids`` (optional, e.g. file ids) and
    ``source`` (file name) are used in error messages. Raises :class:`LSSInputError` naming the
    element for bad indices, repeated nodes, or det(dX/dξ) <= 0 at any Gauss point.
    """
    if cell_type not in REFERENCE_ELEMENTS:
        raise _err(source, f"unknown cell type {cell_type!r}", expected="'hex8' or 'wedge6'")
    if volumetric not in _VOLUMETRIC:
        raise _err(source, f"unknown volumetric formulation {volumetric!r}", expected=" or ".join(_VOLUMETRIC))
    ref = REFERENCE_ELEMENTS[cell_type]
    k, ng = ref.n_nodes, ref.n_gauss
    X = np.array(X, dtype=float)
    if X.ndim != 2 or X.shape[1] != 3 or not np.all(np.isfinite(X)):
        raise _err(source, f"node coordinates of shape {X.shape} (or non-finite)", expected="finite (n, 3) array in m")
    n = X.shape[0]
    conn_in = np.asarray(conn)
    if conn_in.ndim != 2 or conn_in.shape[1] != k or not np.issubdtype(conn_in.dtype, np.integer):
        raise _err(source, f"connectivity of shape {conn_in.shape}, dtype {conn_in.dtype}",
                   expected=f"integer (ne, {k}) array for {cell_type}")
    conn = conn_in.astype(np.int64)
    ne = conn.shape[0]
    eids = np.arange(ne) if element_ids is None else np.asarray(element_ids).ravel()
    if eids.shape != (ne,):
        raise _err(source, f"{eids.size} element ids for {ne} elements", expected="one id per element")
    bad = np.flatnonzero((conn < 0).any(1) | (conn >= n).any(1))
    if bad.size:
        raise _err(source, f"node index out of range 0..{n - 1}", location=f"element {eids[bad[0]]}",
                   expected="0-based indices into X")
    srt = np.sort(conn, axis=1)
    bad = np.flatnonzero((srt[:, 1:] == srt[:, :-1]).any(1))
    if bad.size:
        raise _err(source, f"degenerate element: repeated node (elements {_list(eids[bad])})",
                   location=f"element {eids[bad[0]]}", expected=f"{k} distinct nodes")
    materials = tuple(materials)
    for m in materials:
        if not isinstance(m, (Yeoh, MooneyRivlin, NeoHookean)):
            raise _err(source, f"unsupported material {m!r}", expected="Yeoh, MooneyRivlin or NeoHookean")
    mi = np.asarray(material_index).astype(np.int64).ravel()
    if mi.shape != (ne,):
        raise _err(source, f"{mi.size} material indices for {ne} elements", expected="one per element")
    bad = np.flatnonzero((mi < 0) | (mi >= len(materials)))
    if bad.size:
        raise _err(source, f"material index {mi[bad[0]]} out of range", location=f"element {eids[bad[0]]}",
                   expected=f"0..{len(materials) - 1}")

    # --- reference Jacobians -------------------------------------------------------------------
    Xe = X[conn]                                              # (ne, k, 3)
    jac = np.einsum("eai,gaj->egij", Xe, ref.dN)              # dX_i/dξ_j
    det = np.linalg.det(jac)
    h = np.ptp(Xe, axis=1).max(axis=1)                        # element size scale [m]
    tol = 1e-12 * (0.5 * h) ** 3
    bad_e, bad_g = np.nonzero(det <= tol[:, None])
    if bad_e.size:
        ue = np.unique(bad_e)
        raise _err(source, f"inverted or degenerate element(s) {_list(eids[ue])}: det(dX/dξ) = "
                   f"{det[bad_e[0], bad_g[0]]:.3e} m^3 at Gauss point {bad_g[0]}",
                   location=f"element {eids[ue[0]]}", expected=f"det > 0 at all Gauss points ({cell_type} node order)")
    inv = np.linalg.inv(jac)                                  # dξ_j/dX_i
    dNdX = np.einsum("gaj,egji->egai", ref.dN, inv)           # (ne, ng, k, 3)
    wdetJ0 = det * ref.gauss_weights[None, :]
    V0 = wdetJ0.sum(axis=1)
    dNdX_t = np.ascontiguousarray(dNdX.transpose(0, 1, 3, 2)).reshape(ne, ng * 3, k)
    has_mr = any(isinstance(m, MooneyRivlin) for m in materials)
    GG = None
    if has_mr:
        GG = np.matmul(dNdX, dNdX.transpose(0, 1, 3, 2)).reshape(ne, ng, k * k)
    bulk_m = np.array([m.bulk_modulus for m in materials], dtype=float)
    bulk = bulk_m[mi]

    # --- sparse pattern and assembly operator -------------------------------------------------
    # Only the upper triangle (m <= n) of every element matrix is assembled: entry [e, m, n] goes to
    # the upper CSR slot (min(r, c), max(r, c)) of its global dofs (r, c), by one sparse mat-vec
    # (``assembly_op``); the lower slots are then copied from the upper ones, so K is exactly
    # (bitwise) symmetric and half of every element matrix is never read.
    N = 3 * n
    m3 = 3 * k
    edofs = (3 * conn[:, None, :] + np.arange(3)[None, :, None]).reshape(ne, m3)   # element dof i*k + a
    iu0, iu1 = np.triu_indices(m3)
    r_, c_ = edofs[:, iu0], edofs[:, iu1]
    key_up = (np.minimum(r_, c_) * N + np.maximum(r_, c_)).ravel()
    del r_, c_
    uk, inv_up = np.unique(key_up, return_inverse=True)
    ur, uc = uk // N, uk % N
    off = np.flatnonzero(ur != uc)
    full_r = np.concatenate([ur, uc[off]])
    full_c = np.concatenate([uc, ur[off]])
    order = np.argsort(full_r * N + full_c, kind="stable")
    pos = np.empty_like(order)
    pos[order] = np.arange(order.size)                        # CSR slot of every pattern entry
    indices = full_c[order].astype(np.int32 if N < 2**31 else np.int64)
    indptr = np.zeros(N + 1, dtype=indices.dtype)
    np.cumsum(np.bincount(full_r, minlength=N), out=indptr[1:])
    upper_slots = pos[:uk.size].astype(np.intp)
    lower_slots = pos[uk.size:].astype(np.intp)
    lower_src = upper_slots[off]                              # CSR slot of the mirrored upper entry
    col = (np.arange(ne)[:, None] * (m3 * m3) + (iu0 * m3 + iu1)[None, :]).ravel()
    assembly_op = sp.csr_matrix((np.ones(col.size), (upper_slots[inv_up.ravel()], col)),
                                shape=(order.size, ne * m3 * m3))
    assembly_op.sort_indices()
    valence = np.bincount(conn.ravel(), minlength=n)

    groups = []
    for m_i, m in enumerate(materials):
        idx = np.flatnonzero(mi == m_i)
        if idx.size == ne:
            groups.append((m, slice(None)))
        elif idx.size:
            _readonly(idx)
            groups.append((m, idx))
    _readonly(X, conn, mi, eids, dNdX, dNdX_t, GG, wdetJ0, V0, bulk, edofs, indptr, indices, upper_slots,
              lower_slots, lower_src, valence)
    model = SolidModel(X=X, conn=conn, cell_type=cell_type, material_index=mi, materials=materials,
                      element_ids=eids, volumetric=volumetric, ref=ref, dNdX=dNdX, dNdX_t=dNdX_t, GG=GG,
                      wdetJ0=wdetJ0, V0=V0, bulk=bulk, edofs=edofs, csr_indptr=indptr, csr_indices=indices,
                      assembly_op=assembly_op, upper_slots=upper_slots, lower_slots=lower_slots,
                      lower_src=lower_src, node_valence=valence, groups=tuple(groups),
                      n_basis=3 if has_mr else 2, source=source)
    return dataclasses.replace(model, parts=element_parts(model))


def _list(ids, n=10) -> str:
    ids = list(np.asarray(ids).ravel())
    s = ", ".join(str(int(i)) for i in ids[:n])
    return s + (f", … ({len(ids)} in total)" if len(ids) > n else "")


# --------------------------------------------------------------------------------------------------
# kinematics
# --------------------------------------------------------------------------------------------------
def _mm33(A, B):
    """Batched 3×3 product A @ B over leading axes."""
    return np.matmul(A, B)


def _inv_sym33(A, det):
    """Inverse of symmetric 3×3 matrices A (..., 3, 3) with known determinant, by the adjugate."""
    a, b, c = A[..., 0, 0], A[..., 0, 1], A[..., 0, 2]
    d, e, f = A[..., 1, 1], A[..., 1, 2], A[..., 2, 2]
    out = np.empty_like(A)
    r = 1.0 / det
    out[..., 0, 0] = (d * f - e * e) * r
    out[..., 1, 1] = (a * f - c * c) * r
    out[..., 2, 2] = (a * d - b * b) * r
    out[..., 0, 1] = out[..., 1, 0] = (c * e - b * f) * r
    out[..., 0, 2] = out[..., 2, 0] = (b * e - c * d) * r
    out[..., 1, 2] = out[..., 2, 1] = (b * c - a * e) * r
    return out


def _kinematics(model: SolidModel, x):
    """F (ne, ng, 3, 3), cofactor det(F) F⁻ᵀ and det F at the Gauss points."""
    x = np.asarray(x, dtype=float)
    if x.shape != model.X.shape:
        raise ValueError(f"x has shape {x.shape}, expected {model.X.shape}")
    return _kinematics_part(model, x)


def _kinematics_part(model, x):
    ne, ng = model.wdetJ0.shape
    xe = x[model.conn]                                             # (ne, k, 3)
    FT = np.matmul(model.dNdX_t, xe).reshape(ne, ng, 3, 3)         # FT[e,g,J,i] = F_iJ
    F = np.ascontiguousarray(FT.transpose(0, 1, 3, 2))
    r0, r1, r2 = F[..., 0, :], F[..., 1, :], F[..., 2, :]          # rows of F
    cof = np.empty_like(F)                                          # rows of cof = crosses of rows of F
    for row, (u, v) in enumerate(((r1, r2), (r2, r0), (r0, r1))):
        cof[..., row, 0] = u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1]
        cof[..., row, 1] = u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2]
        cof[..., row, 2] = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    J = np.einsum("...i,...i->...", r0, cof[..., 0, :])
    return F, cof, J


def _coefficients(model: SolidModel, F, cof, J, tangent: bool):
    """Material coefficients (energy, β, M, s_I, s_c, J̄, p_e, V) incl. the volumetric term; needs J > 0."""
    ne, ng = J.shape
    C = _mm33(F.swapaxes(-1, -2), F)
    I1 = C[..., 0, 0] + C[..., 1, 1] + C[..., 2, 2]
    I2 = 0.5 * (I1 * I1 - np.einsum("egIJ,egIJ->eg", C, C))
    if len(model.groups) == 1 and isinstance(model.groups[0][1], slice):
        Wd, beta, M, s_I, s_c = model.groups[0][0].coefficients(J, I1, I2, tangent)
    else:
        Wd = np.empty((ne, ng))
        beta = np.empty((ne, ng, 3))
        M = s_I = s_c = None
        if tangent:
            M = np.empty((ne, ng, 3, 3))
            s_I = np.empty((ne, ng))
            s_c = np.empty((ne, ng))
        for mat, idx in model.groups:
            w, b, m, si, sc = mat.coefficients(J[idx], I1[idx], I2[idx], tangent)
            Wd[idx] = w
            beta[idx] = b
            if tangent:
                M[idx] = m
                s_I[idx] = si
                s_c[idx] = sc
    omega = model.wdetJ0
    energy = float(np.einsum("eg,eg->", omega, Wd))
    V = np.einsum("eg,eg->e", omega, J)
    J_bar = V / model.V0
    p_e = None
    if model.volumetric == "mean_dilatation":
        p_e = model.bulk * (J_bar - 1.0)
        energy += float(0.5 * np.sum(model.V0 * model.bulk * (J_bar - 1.0) ** 2))
        pJ = p_e[:, None] * J
        beta[..., 1] += pJ
        if tangent:
            M[..., 1, 1] += pJ
            s_c -= 2.0 * pJ
    else:
        Kb = model.bulk[:, None]
        pg = Kb * (J - 1.0)
        energy += float(0.5 * np.einsum("eg,eg->", omega, Kb * (J - 1.0) ** 2))
        pJ = pg * J
        beta[..., 1] += pJ
        if tangent:
            M[..., 1, 1] += (Kb * J + pg) * J
            s_c -= 2.0 * pJ
    return energy, beta, M, s_I, s_c, J_bar, p_e, V, C


def _basis(F, cof, J, n_basis):
    """Push-forward basis F·B_p = (F, F⁻ᵀ, b F)[:n_basis] -> (ne, ng, n_basis, 3, 3)."""
    Fp = np.empty(F.shape[:2] + (n_basis, 3, 3))
    Fp[:, :, 0] = F
    np.divide(cof, J[..., None, None], out=Fp[:, :, 1])
    b = None
    if n_basis > 2:
        b = _mm33(F, F.swapaxes(-1, -2))
        np.matmul(b, F, out=Fp[:, :, 2])
    return Fp, b


# --------------------------------------------------------------------------------------------------
# evaluate
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class _Part:
    """A contiguous block of elements of a model (views), processed as one vectorised unit."""

    conn: np.ndarray
    dNdX_t: np.ndarray
    GG: np.ndarray | None
    wdetJ0: np.ndarray
    V0: np.ndarray
    bulk: np.ndarray
    groups: tuple
    volumetric: str
    n_basis: int
    ref: ReferenceElement


#: elements per vectorised block: keeps the per-block temporaries (~12 kB per hex8) cache-friendly
BLOCK_ELEMENTS = 256


def element_parts(model: SolidModel, block: int = BLOCK_ELEMENTS) -> tuple:
    """The element blocks of ``model`` (slices with their material groups), derived from the frozen
    model; :func:`prepare` stores those of :data:`BLOCK_ELEMENTS` in ``SolidModel.parts``."""
    ne = model.n_elements
    if ne <= block:
        return ((slice(0, ne), model),)
    out = []
    for s in range(0, ne, block):
        e = min(ne, s + block)
        mi = model.material_index[s:e]
        groups = []
        for m_i, mat in enumerate(model.materials):
            idx = np.flatnonzero(mi == m_i)
            if idx.size == e - s:
                groups.append((mat, slice(None)))
            elif idx.size:
                groups.append((mat, idx))
        # a block without Mooney–Rivlin elements needs neither the C basis nor ∇N_a·∇N_b
        mr = any(isinstance(mat, MooneyRivlin) for mat, _ in groups)
        out.append((slice(s, e), _Part(conn=model.conn[s:e], dNdX_t=model.dNdX_t[s:e],
                                       GG=model.GG[s:e] if mr else None,
                                       wdetJ0=model.wdetJ0[s:e], V0=model.V0[s:e], bulk=model.bulk[s:e],
                                       groups=tuple(groups), volumetric=model.volumetric,
                                       n_basis=3 if mr else 2, ref=model.ref)))
    return tuple(out)


def _map(fn, items, executor):
    if executor is None or len(items) <= 1:
        return [fn(it) for it in items]
    return list(executor.map(fn, items))


def evaluate(model: SolidModel, x, tangent: bool = True, *, executor=None,
             block: int | None = None) -> SolidResult:
    """Energy, internal force f = dW/dx and (optionally) the tangent K = df/dx at coordinates ``x`` (n,3) m.

    If any Gauss point has det F <= 0 the state is not admissible: ``energy = inf``, ``f_int`` is NaN,
    ``K`` is None and ``inverted`` lists the element indices; J_bar is still reported.

    Elements are processed in blocks of ``block`` (default :data:`BLOCK_ELEMENTS`, precomputed in
    ``model.parts``), serially or on the threads of ``executor`` (a caller-owned
    ``concurrent.futures`` executor; numpy releases the GIL in the heavy kernels). Results do not
    depend on either setting beyond round-off order in the sums.
    """
    x = np.asarray(x, dtype=float)
    if x.shape != model.X.shape:
        raise ValueError(f"x has shape {x.shape}, expected {model.X.shape}")
    if not np.isfinite(x).all():
        raise ValueError("x contains non-finite coordinates")
    parts = model.parts if block is None or int(block) == BLOCK_ELEMENTS else element_parts(model, int(block))
    ne, ng = model.wdetJ0.shape
    nd = model.n_dofs
    m3 = 3 * model.ref.n_nodes
    kin = _map(lambda sp_: _kinematics_part(sp_[1], x), parts, executor)
    J = np.concatenate([k_[2] for k_ in kin]) if len(kin) > 1 else kin[0][2]
    min_detF = float(J.min())
    inverted = np.flatnonzero((J <= 0.0).any(axis=1))
    if inverted.size:
        V = np.einsum("eg,eg->e", model.wdetJ0, J)
        J_bar = V / model.V0
        return SolidResult(energy=np.inf, f_int=np.full(nd, np.nan), K=None, J_bar=J_bar,
                           pressure=np.where(model.bulk > 0, model.bulk * (J_bar - 1.0), np.nan),
                           min_detF=min_detF, inverted=inverted, detF=J,
                           sigma_m_gp=np.full((ne, ng), np.nan))
    Ke = np.empty((ne, m3, m3)) if tangent else None
    fe = np.empty((ne, m3))
    J_bar = np.empty(ne)
    pressure = np.empty(ne)
    sigma_m_gp = np.empty((ne, ng))

    def run(i):
        sl, part = parts[i]
        F, cof, Jp = kin[i]
        return _block(part, F, cof, Jp, None if Ke is None else Ke[sl], fe[sl], J_bar[sl], pressure[sl],
                      sigma_m_gp[sl])

    energy = float(sum(_map(run, range(len(parts)), executor)))
    Kmat = None
    if tangent:
        flat = model.assembly_op @ Ke.reshape(-1)                 # upper slots filled, lower ones 0
        flat[model.lower_slots] = flat[model.lower_src]
        Kmat = sp.csr_matrix((flat, model.csr_indices, model.csr_indptr), shape=(nd, nd))
    f_int = np.bincount(model.edofs.ravel(), weights=fe.ravel(), minlength=nd)
    return SolidResult(energy=energy, f_int=f_int, K=Kmat, J_bar=J_bar, pressure=pressure, min_detF=min_detF,
                       inverted=inverted, detF=J, sigma_m_gp=sigma_m_gp)


def _block(part, F, cof, J, Ke_out, fe_out, J_bar_out, pressure_out, sigma_out) -> float:
    """Evaluate one element block into the given output slices; returns its energy."""
    ne, ng = J.shape
    energy, beta, M, s_I, s_c, J_bar, p_e, V, C = _coefficients(part, F, cof, J, Ke_out is not None)
    omega = part.wdetJ0
    Fp, b = _basis(F, cof, J, part.n_basis)     # β_2 = 0 unless a Mooney–Rivlin material is present
    nb = Fp.shape[2]
    wbeta = beta[..., :nb] * omega[..., None]
    # ω P, first Piola–Kirchhoff stress times the Gauss weight; σ_m = tr(P Fᵀ) / (3J)
    wP = np.einsum("egp,egpiJ->egiJ", wbeta, Fp)
    wsig_m = np.einsum("egiJ,egiJ->eg", wP, F) / 3.0             # ω J σ_m
    np.divide(wsig_m, omega * J, out=sigma_out)
    np.divide(wsig_m.sum(axis=1), V, out=pressure_out)
    if p_e is not None:
        md = part.bulk > 0
        pressure_out[md] = p_e[md]
    J_bar_out[...] = J_bar
    if Ke_out is not None:
        _element_tangent(part, F, Fp, wbeta, M, s_I, s_c, J, p_e, C, b, Ke_out, fe_out)
    else:
        # f[e, i, a] = Σ_gJ ωP_iJ ∂N_a/∂X_J
        np.matmul(np.ascontiguousarray(wP.transpose(0, 2, 1, 3)).reshape(ne, 3, ng * 3), part.dNdX_t,
                  out=fe_out.reshape(ne, 3, -1))
    return energy


def _element_tangent(model, F, Fp, wbeta, M, s_I, s_c, J, p_e, C, b, Ke, fe):
    """Element tangents (ne, 3k, 3k) and forces (ne, 3k) in the element dof order m = i*k + a.

    Entry [e, i*k+a, j*k+b] = ∂f_ai/∂x_bj before symmetrisation (see docs/fe.md for the terms).
    """
    ne, ng = J.shape
    k = model.ref.n_nodes
    nb = Fp.shape[2]
    m3 = 3 * k
    omega = model.wdetJ0
    GT4 = model.dNdX_t.reshape(ne, ng, 3, k)
    # y_p[i, a] = (F B_p ∇N_a)_i at every Gauss point -> (ne, ng, nb, 3k); one spare row per element
    # holds ∂V (mean dilatation) so that the rank-one term rides along in the dyadic matmul.
    md = p_e is not None
    ny = ng * nb + (1 if md else 0)
    y_ext = np.empty((ne, ny, m3))
    z_ext = np.empty((ne, ny, m3))
    yf = y_ext[:, :ng * nb]
    y = yf.reshape(ne, ng, nb, m3)
    np.matmul(Fp.reshape(ne, ng, nb * 3, 3), GT4, out=yf.reshape(ne, ng, nb * 3, k))
    # internal force f_m = Σ_gp ω β_p y_p,m
    np.matmul(wbeta.reshape(ne, 1, ng * nb), yf, out=fe.reshape(ne, 1, m3))
    # dyadic part Σ_pq M_pq y_p ⊗ y_q (+ (K/V0) ∂V ∂Vᵀ, ∂V_m = Σ_g ω J y_c,m)
    np.matmul(M[:, :, :nb, :nb] * omega[..., None, None], y, out=z_ext[:, :ng * nb].reshape(ne, ng, nb, m3))
    if md:
        dV = y_ext[:, -1]
        np.einsum("eg,egm->em", omega * J, y[:, :, 1], out=dV)
        np.multiply((model.bulk / model.V0)[:, None], dV, out=z_ext[:, -1])
    np.matmul(y_ext.transpose(0, 2, 1), z_ext, out=Ke)                       # (ne, 3k, 3k)
    K5 = Ke.reshape(ne, 3, k, 3, k)
    # swap part ½ s_I F_iL F_jJ + ½ s_c F⁻ᵀ_iL F⁻ᵀ_jJ:  R[(j,a),(i,b)] = Σ s y[j,a] y[i,b]
    if nb > 2:
        ys = y[:, :, :2].reshape(ne, ng * 2, m3)
        ws = np.empty((ne, ng, 2))
        ws[..., 0] = 0.5 * s_I * omega
        ws[..., 1] = 0.5 * s_c * omega
        ws = ws.reshape(ne, ng * 2, 1)
    else:
        ys = y[:, :, 1]
        ws = (0.5 * s_c * omega)[..., None]
    R = np.matmul(ys.transpose(0, 2, 1), ys * ws)
    K5 += R.reshape(ne, 3, k, 3, k).transpose(0, 3, 2, 1, 4)
    # δ_ij (∇N_a · T ∇N_b) with ωT = ω(S + ½ s_c C⁻¹) = ω(β0 I + (β1 + ½ s_c) C⁻¹ + β2 C)
    T = _inv_sym33(C, J * J)                                                 # C⁻¹
    T *= (wbeta[..., 1] + 0.5 * s_c * omega)[..., None, None]
    for i in range(3):
        T[..., i, i] += wbeta[..., 0]
    if nb > 2:
        T += C * wbeta[..., 2, None, None]
    TG = np.matmul(T, GT4).reshape(ne, ng * 3, k)
    K1 = np.matmul(model.dNdX_t.transpose(0, 2, 1), TG)                     # (ne, k, k)
    for i in range(3):
        K5[:, i, :, i, :] += K1
    # ½ s_I b_ij (∇N_a · ∇N_b)   (Mooney–Rivlin only)
    if model.GG is not None:
        b9 = np.ascontiguousarray((b * (0.5 * s_I * omega)[..., None, None]).reshape(ne, ng, 9).transpose(0, 2, 1))
        K2 = np.matmul(b9, model.GG).reshape(ne, 3, 3, k, k)
        K5 += K2.transpose(0, 1, 3, 2, 4)


# --------------------------------------------------------------------------------------------------
# post-processing
# --------------------------------------------------------------------------------------------------
def cauchy_stress(model: SolidModel, x) -> np.ndarray:
    """Cauchy stress σ = P Fᵀ / J at every Gauss point, (ne, ng, 3, 3) [Pa].

    With mean dilatation, σ = σ_dev(local J) + p_e I. Raises ValueError if any det F <= 0.
    """
    F, cof, J = _kinematics(model, x)
    if (J <= 0).any():
        raise ValueError(f"inverted elements {_list(np.flatnonzero((J <= 0).any(1)))}: Cauchy stress undefined")
    beta = _coefficients(model, F, cof, J, tangent=False)[1]
    Fp, _ = _basis(F, cof, J, 3)
    P = np.einsum("egp,egpiJ->egiJ", beta, Fp)
    sig = np.einsum("egiJ,egkJ->egik", P, F) / J[..., None, None]
    return 0.5 * (sig + sig.transpose(0, 1, 3, 2))


def nodal_pressure(model: SolidModel, result: SolidResult, nodes=None, elements=None) -> np.ndarray:
    """Node-averaged hydrostatic pressure -σ_m [Pa], positive in compression (LSSBase.java at tag V1.1, IDP and facet-force probes).

    Gauss-point values of σ_m = tr σ / 3 are extrapolated to the element nodes with the inverse
    shape-function matrix (ArtiSynth nodal stress) and averaged over the elements sharing a node.
    With mean dilatation σ_m = p_e in each element, so this is the node average of -p_e.

    ``elements`` (boolean mask or indices) restricts the average to those elements. In ArtiSynth the
    NP is its own FEM model (tied to the AN by attachments), so its nodal stress averages NP elements
    only: IDP = ``nodal_pressure(model, res, nodes=disc.np_nodes, elements=disc.region == 0).mean()``.
    Returns (n,) or the values at ``nodes``; nodes without (selected) elements get NaN.
    """
    vals = result.sigma_m_gp @ model.ref.extrapolation.T                      # (ne, k)
    conn = model.conn
    if elements is not None:
        sel = np.asarray(elements)
        if sel.dtype == bool:
            if sel.shape != (model.n_elements,):
                raise ValueError(f"elements mask has shape {sel.shape}, expected ({model.n_elements},)")
            sel = np.flatnonzero(sel)
        vals, conn = vals[sel], conn[sel]
    s = np.bincount(conn.ravel(), weights=vals.ravel(), minlength=model.n_nodes)
    v = np.bincount(conn.ravel(), minlength=model.n_nodes)
    out = np.full(model.n_nodes, np.nan)
    np.divide(-s, v, out=out, where=v > 0)
    return out if nodes is None else out[np.asarray(nodes)]


def lumped_mass(model: SolidModel, density, scheme: str = "rowsum") -> np.ndarray:
    """Diagonal (lumped) nodal masses [kg], (n,) (ArtiSynth FemModel.java l. 300-304: ArtiSynth uses a lumped mass).

    ``density``: one value per material of ``model.materials`` [kg/m³] (LSSBase.java l. 2105-2111: NP 1000, AN 1200,
    facets 1e-8) or one per element. ``scheme``: ``"rowsum"`` (m_a = Σ_e ρ_e ∫ N_a dV0, the row sum of
    the consistent mass) or ``"equal"`` (ρ_e V0_e / k to each node). Which rule ArtiSynth applies is
    not checked here, so it is a parameter; both give the exact total mass.
    """
    rho = np.asarray(density, dtype=float).ravel()
    if rho.size == len(model.materials) and rho.size != model.n_elements:
        rho = rho[model.material_index]
    if rho.size != model.n_elements:
        raise ValueError(f"density: {rho.size} values, expected {len(model.materials)} (per material) "
                         f"or {model.n_elements} (per element)")
    if scheme == "rowsum":
        me = rho[:, None] * (model.wdetJ0 @ model.ref.N)                   # (ne, k)
    elif scheme == "equal":
        me = np.repeat((rho * model.V0 / model.ref.n_nodes)[:, None], model.ref.n_nodes, axis=1)
    else:
        raise ValueError(f"unknown lumping scheme {scheme!r} (expected 'rowsum' or 'equal')")
    return np.bincount(model.conn.ravel(), weights=me.ravel(), minlength=model.n_nodes)
