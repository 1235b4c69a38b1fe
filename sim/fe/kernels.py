"""Compiled (numba) element kernels of the hex8 / wedge6 solid: the same quantities as the numpy path.

:func:`evaluate_compiled` returns exactly the :class:`sim.fe.assembly.SolidResult` of
:func:`sim.fe.assembly.evaluate` (same fields, same CSR pattern and data slots of ``K``; values equal to
round-off, ~1e-15 relative), but computes every element in one compiled loop and scatters the upper
triangle of each element matrix straight into the CSR data slots through a precomputed slot map.
The formulation (invariant basis, push-forward vectors y_p, mean dilatation) is the one of docs/fe.md
§2; nothing here changes the physics.

* :func:`compile_plan` (once per :class:`~sim.fe.assembly.SolidModel`, frozen :class:`CompiledPlan`):
  material codes and parameters, and ``slots`` (ne, m(m+1)/2): the CSR data slot of every upper
  element entry [m, n], m <= n in the element dof order i*k + a, found by binary search in the
  model's CSR pattern (row min(r, c), column max(r, c): the upper slot the numpy assembly operator
  fills). The lower slots are copied from the upper ones (``model.lower_slots``/``lower_src``), so K
  is bitwise symmetric as in the numpy path.
* :func:`evaluate_compiled(model, x, tangent=True, *, plan=None)`; without ``plan`` it is built for
  this call (≈ 25 ms per disc: pass a kept plan in hot loops). Serial: a ``prange`` variant (elements
  into per-element buffers, serial scatter) was measured 3–10× *slower* on this shared 2-core
  machine (load ≈ 4) and multiplied the compile time, so it is not kept.

Compilation: every kernel is ``@njit(cache=True, nogil=True, error_model="numpy")``. numba writes the
machine code next to this file (``sim/fe/__pycache__/kernels.*.nbi/.nbc``; ``NUMBA_CACHE_DIR`` moves
it), keyed by the source file (path, modification time) and the argument types, so only the first call
in a fresh checkout compiles: 13–22 s on this shared 2-core machine, 0.3 s to load from the cache
(measured by ``sim.benchmarks.kernels``). No other state: no module-level caches, no environment
variables read here. ``nogil``: blocks may be evaluated from several threads (measured: no gain on this
loaded 2-core machine). ``error_model="numpy"``: no ZeroDivisionError checks inside the loops (every
division is by J > 0, V0 > 0 or a Gauss weight; inverted elements are caught before the material law).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numba import njit

from sim.fe.assembly import SolidModel, SolidResult
from sim.fe.materials import MooneyRivlin, NeoHookean, Yeoh

#: material codes of :attr:`CompiledPlan.mat_code`
YEOH, MOONEY_RIVLIN, NEO_HOOKEAN = 0, 1, 2


@dataclass(frozen=True, eq=False)
class CompiledPlan:
    """Per-model data of the compiled kernels (read-only arrays; derived from one SolidModel)."""

    mat_code: np.ndarray     # (n_materials,) int64: YEOH | MOONEY_RIVLIN | NEO_HOOKEAN
    mat_par: np.ndarray      # (n_materials, 4) float: (C1, C2, C3, K) | (C10, C01, 0, K) | (mu, lam, 0, 0) [Pa]
    slots: np.ndarray        # (ne, m(m+1)/2) int64 CSR data slot of element entry [m, n], m <= n (row-major triu)
    mean_dilatation: bool    # model.volumetric == "mean_dilatation"
    n_elements: int
    nnz: int


def _materials(materials) -> tuple[np.ndarray, np.ndarray]:
    code = np.empty(len(materials), np.int64)
    par = np.zeros((len(materials), 4))
    for i, m in enumerate(materials):
        if isinstance(m, Yeoh):
            code[i], par[i] = YEOH, (m.C1, m.C2, m.C3, m.K)
        elif isinstance(m, MooneyRivlin):
            code[i], par[i] = MOONEY_RIVLIN, (m.C10, m.C01, 0.0, m.K)
        elif isinstance(m, NeoHookean):
            code[i], par[i] = NEO_HOOKEAN, (m.mu, m.lam, 0.0, 0.0)
        else:                                      # prepare() admits only these three
            raise TypeError(f"no compiled kernel for material {m!r}")
    return code, par


@njit(cache=True, nogil=True, error_model="numpy")
def _slot_map(conn, indptr, indices):
    """CSR data slot of the upper element entries [m, n] (m <= n, dof m = i*k + a -> 3*conn[a] + i)."""
    ne, k = conn.shape
    m3 = 3 * k
    nup = m3 * (m3 + 1) // 2
    out = np.empty((ne, nup), np.int64)
    dof = np.empty(m3, np.int64)
    for e in range(ne):
        for i in range(3):
            for a in range(k):
                dof[i * k + a] = 3 * conn[e, a] + i
        t = 0
        for m in range(m3):
            for n in range(m, m3):
                r, c = dof[m], dof[n]
                if r > c:
                    r, c = c, r
                lo, hi = indptr[r], indptr[r + 1] - 1
                while lo < hi:
                    mid = (lo + hi) // 2
                    if indices[mid] < c:
                        lo = mid + 1
                    else:
                        hi = mid
                if indices[lo] != c:
                    out[0, 0] = -1           # pattern does not contain the entry: reported by the caller
                    return out
                out[e, t] = lo
                t += 1
    return out


def compile_plan(model: SolidModel) -> CompiledPlan:
    """Build the compiled-kernel data of ``model`` (once per model; ≈ 25 ms per disc)."""
    code, par = _materials(model.materials)
    slots = _slot_map(model.conn, model.csr_indptr.astype(np.int64), model.csr_indices.astype(np.int64))
    if slots.size and slots[0, 0] < 0:
        raise ValueError("element entry missing from the CSR pattern of the model")
    for a in (code, par, slots):
        a.setflags(write=False)
    return CompiledPlan(mat_code=code, mat_par=par, slots=slots,
                        mean_dilatation=model.volumetric == "mean_dilatation",
                        n_elements=model.n_elements, nnz=model.nnz)


# ------------------------------------------------------------------------------------------------
# one element
# ------------------------------------------------------------------------------------------------
@njit(cache=True, nogil=True, error_model="numpy")
def _material(code, par, J, I1, I2, out):
    """Energy density and coefficients β (3), M (3×3), s_I, s_c (docs/fe.md §2) into ``out`` (16,):
    out[0] = W, out[1:4] = β, out[4:13] = M row-major, out[13] = s_I, out[14] = s_c."""
    for q in range(16):
        out[q] = 0.0
    if code == 2:                                                   # Neo-Hookean
        mu, lam = par[0], par[1]
        lnJ = np.log(J)
        out[0] = 0.5 * mu * (I1 - 3.0) - mu * lnJ + 0.5 * lam * lnJ * lnJ
        out[1] = mu
        out[2] = lam * lnJ - mu
        out[4 + 4] = lam
        out[14] = 2.0 * (mu - lam * lnJ)
        return
    c = np.cbrt(J)
    Jm23 = 1.0 / (c * c)
    Jm43 = Jm23 * Jm23
    I1b = Jm23 * I1
    I2b = Jm43 * I2
    p2 = 0.0
    if code == 0:                                                   # Yeoh
        t = I1b - 3.0
        out[0] = t * (par[0] + t * (par[1] + t * par[2]))
        p1 = par[0] + t * (2.0 * par[1] + 3.0 * par[2] * t)
        p11 = 2.0 * par[1] + 6.0 * par[2] * t
    else:                                                           # Mooney–Rivlin
        out[0] = par[0] * (I1b - 3.0) + par[1] * (I2b - 3.0)
        p1 = par[0]
        p2 = par[1]
        p11 = 0.0
    a10, a11 = Jm23, -I1b / 3.0
    a20, a21, a22 = Jm43 * I1, -2.0 / 3.0 * I2b, -Jm43
    out[1] = 2.0 * (p1 * a10 + p2 * a20)
    out[2] = 2.0 * (p1 * a11 + p2 * a21)
    out[3] = 2.0 * p2 * a22
    # M = 4 [ψ11 a1 a1 + ψ1 D1 + ψ2 D2] (ψ12 = ψ22 = 0 for both energies)
    q = p2 * Jm43
    r = 2.0 / 3.0 * p2 * Jm23 * I1b
    M00 = p11 * a10 * a10 + q
    M01 = p11 * a10 * a11 - p1 * Jm23 / 3.0 - r
    M11 = p11 * a11 * a11 + p1 * I1b / 9.0 + 4.0 / 9.0 * p2 * I2b
    M12 = 2.0 / 3.0 * q
    out[4] = 4.0 * M00
    out[5] = out[7] = 4.0 * M01
    out[8] = 4.0 * M11
    out[9] = out[11] = 4.0 * M12
    out[13] = -4.0 * q
    out[14] = 4.0 / 3.0 * p1 * I1b + 8.0 / 3.0 * p2 * I2b


@njit(cache=True, nogil=True, error_model="numpy")
def _element(e, x, conn, dNdX, wdetJ0, V0, bulk, code, par, md, tangent,
             F, cof, Jg, bF, yg, fe, Y1, Z1, Ys, Zs, KT, BG, coef, J_out, sig_out):
    """Element e: energy, internal force ``fe`` (3k, dof order i*k + a) and, with ``tangent``, the
    factors of its stiffness: Ke = Y1ᵀ Z1 (dyadic part + mean-dilatation rank one; one row of Y1/Z1 per
    Gauss point and basis tensor) + swap part [i*k+a, j*k+b] ← Ys[:, j*k+a]·Zs[:, i*k+b] + δ_ij KT[a, b]
    + BG[ij, a, b] (Mooney–Rivlin); KT and BG are filled for b >= a only (symmetric).
    Returns (energy, J̄, pressure, inverted, n_rows_Y1, n_rows_Ys)."""
    ng = wdetJ0.shape[1]
    k = conn.shape[1]
    m3 = 3 * k
    inv = False
    V = 0.0
    for a in range(k):                        # element coordinates, held in fe (zeroed before use below)
        for i in range(3):
            fe[i * k + a] = x[conn[e, a], i]
    for g in range(ng):
        for i in range(3):
            for jj in range(3):
                s = 0.0
                for a in range(k):
                    s += fe[i * k + a] * dNdX[e, g, a, jj]
                F[g, i, jj] = s
        for row in range(3):
            u = (row + 1) % 3
            v = (row + 2) % 3
            cof[g, row, 0] = F[g, u, 1] * F[g, v, 2] - F[g, u, 2] * F[g, v, 1]
            cof[g, row, 1] = F[g, u, 2] * F[g, v, 0] - F[g, u, 0] * F[g, v, 2]
            cof[g, row, 2] = F[g, u, 0] * F[g, v, 1] - F[g, u, 1] * F[g, v, 0]
        Jv = F[g, 0, 0] * cof[g, 0, 0] + F[g, 0, 1] * cof[g, 0, 1] + F[g, 0, 2] * cof[g, 0, 2]
        Jg[g] = Jv
        J_out[e, g] = Jv
        V += wdetJ0[e, g] * Jv
        if Jv <= 0.0:
            inv = True
    J_bar = V / V0[e]
    if inv:
        return np.inf, J_bar, 0.0, True, 0, 0
    Kb = bulk[e]
    energy = 0.0
    p_e = 0.0
    if md:
        p_e = Kb * (J_bar - 1.0)
        energy += 0.5 * V0[e] * Kb * (J_bar - 1.0) ** 2
    mr = code == 1
    nb = 3 if mr else 2
    ns = 2 if mr else 1
    n1 = ng * nb + (1 if md else 0)
    for q in range(m3):
        fe[q] = 0.0
    if tangent:
        for a in range(k):
            for b in range(k):
                KT[a, b] = 0.0
        if mr:
            for q in range(6):
                for a in range(k):
                    for b in range(k):
                        BG[q, a, b] = 0.0
        if md:
            for q in range(m3):
                Y1[n1 - 1, q] = 0.0
    wsig_sum = 0.0
    for g in range(ng):
        Jv = Jg[g]
        w = wdetJ0[e, g]
        C00 = F[g, 0, 0] ** 2 + F[g, 1, 0] ** 2 + F[g, 2, 0] ** 2
        C11 = F[g, 0, 1] ** 2 + F[g, 1, 1] ** 2 + F[g, 2, 1] ** 2
        C22 = F[g, 0, 2] ** 2 + F[g, 1, 2] ** 2 + F[g, 2, 2] ** 2
        C01 = F[g, 0, 0] * F[g, 0, 1] + F[g, 1, 0] * F[g, 1, 1] + F[g, 2, 0] * F[g, 2, 1]
        C02 = F[g, 0, 0] * F[g, 0, 2] + F[g, 1, 0] * F[g, 1, 2] + F[g, 2, 0] * F[g, 2, 2]
        C12 = F[g, 0, 1] * F[g, 0, 2] + F[g, 1, 1] * F[g, 1, 2] + F[g, 2, 1] * F[g, 2, 2]
        I1 = C00 + C11 + C22
        I2 = 0.5 * (I1 * I1 - (C00 * C00 + C11 * C11 + C22 * C22 + 2.0 * (C01 * C01 + C02 * C02 + C12 * C12)))
        _material(code, par, Jv, I1, I2, coef)
        energy += w * coef[0]
        b1 = coef[2]
        sI, sc = coef[13], coef[14]
        M11 = coef[8]
        if md:
            pJ = p_e * Jv
            b1 += pJ
            M11 += pJ
            sc -= 2.0 * pJ
        else:
            pg = Kb * (Jv - 1.0)
            energy += 0.5 * w * Kb * (Jv - 1.0) ** 2
            pJ = pg * Jv
            b1 += pJ
            M11 += (Kb * Jv + pg) * Jv
            sc -= 2.0 * pJ
        wb0, wb1, wb2 = w * coef[1], w * b1, w * coef[3]
        rJ = 1.0 / Jv
        # ω P = Σ_p ωβ_p F B_p (F B_p = F, F⁻ᵀ = cof/J, bF); ω J σ_m = ω P : F / 3
        wsig = 0.0
        for i in range(3):
            for jj in range(3):
                P = wb0 * F[g, i, jj] + wb1 * cof[g, i, jj] * rJ
                if mr:
                    t = 0.0
                    for l in range(3):
                        bb = F[g, i, 0] * F[g, l, 0] + F[g, i, 1] * F[g, l, 1] + F[g, i, 2] * F[g, l, 2]
                        t += bb * F[g, l, jj]
                    bF[i, jj] = t
                    P += wb2 * t
                wsig += P * F[g, i, jj]
        wsig /= 3.0
        sig_out[e, g] = wsig / (w * Jv)
        wsig_sum += wsig
        if not tangent:
            # f[i*k+a] += Σ_J ωP_iJ ∂N_a/∂X_J
            for i in range(3):
                P0 = wb0 * F[g, i, 0] + wb1 * cof[g, i, 0] * rJ + (wb2 * bF[i, 0] if mr else 0.0)
                P1 = wb0 * F[g, i, 1] + wb1 * cof[g, i, 1] * rJ + (wb2 * bF[i, 1] if mr else 0.0)
                P2 = wb0 * F[g, i, 2] + wb1 * cof[g, i, 2] * rJ + (wb2 * bF[i, 2] if mr else 0.0)
                for a in range(k):
                    fe[i * k + a] += P0 * dNdX[e, g, a, 0] + P1 * dNdX[e, g, a, 1] + P2 * dNdX[e, g, a, 2]
            continue
        # push-forward vectors y_p[i*k+a] = (F B_p ∇N_a)_i
        for i in range(3):
            for a in range(k):
                g0 = dNdX[e, g, a, 0]
                g1 = dNdX[e, g, a, 1]
                g2 = dNdX[e, g, a, 2]
                m = i * k + a
                yg[0, m] = F[g, i, 0] * g0 + F[g, i, 1] * g1 + F[g, i, 2] * g2
                yg[1, m] = (cof[g, i, 0] * g0 + cof[g, i, 1] * g1 + cof[g, i, 2] * g2) * rJ
                yg[2, m] = (bF[i, 0] * g0 + bF[i, 1] * g1 + bF[i, 2] * g2) if mr else 0.0
        for m in range(m3):
            fe[m] += wb0 * yg[0, m] + wb1 * yg[1, m] + wb2 * yg[2, m]
        # rows of the dyadic factors: Y1[g*nb+p, :] = y_p, Z1[g*nb+p, :] = ω Σ_q M_pq y_q
        M00, M01, M12 = w * coef[4], w * coef[5], w * coef[9]
        M11w = w * M11
        r0 = g * nb
        for m in range(m3):
            u0, u1, u2 = yg[0, m], yg[1, m], yg[2, m]
            Y1[r0, m] = u0
            Y1[r0 + 1, m] = u1
            Z1[r0, m] = M00 * u0 + M01 * u1
            Z1[r0 + 1, m] = M01 * u0 + M11w * u1 + M12 * u2
            if mr:
                Y1[r0 + 2, m] = u2
                Z1[r0 + 2, m] = M12 * u1
            if md:
                Y1[n1 - 1, m] += w * Jv * u1                        # ∂V/∂x
        # swap part ½ s_I (F) and ½ s_c (F⁻ᵀ) pairs
        hsI = 0.5 * w * sI
        hsc = 0.5 * w * sc
        rs = g * ns
        for m in range(m3):
            Ys[rs, m] = yg[1, m]
            Zs[rs, m] = hsc * yg[1, m]
            if mr:
                Ys[rs + 1, m] = yg[0, m]
                Zs[rs + 1, m] = hsI * yg[0, m]
        # δ_ij ∇N_a·(ωT)∇N_b with ωT = ω(β0 I + (β1 + ½ s_c) C⁻¹ + β2 C)
        rJ2 = rJ * rJ
        ci00 = (C11 * C22 - C12 * C12) * rJ2
        ci11 = (C00 * C22 - C02 * C02) * rJ2
        ci22 = (C00 * C11 - C01 * C01) * rJ2
        ci01 = (C02 * C12 - C01 * C22) * rJ2
        ci02 = (C01 * C12 - C02 * C11) * rJ2
        ci12 = (C01 * C02 - C00 * C12) * rJ2
        tc = wb1 + hsc
        T00 = wb0 + tc * ci00 + wb2 * C00
        T11 = wb0 + tc * ci11 + wb2 * C11
        T22 = wb0 + tc * ci22 + wb2 * C22
        T01 = tc * ci01 + wb2 * C01
        T02 = tc * ci02 + wb2 * C02
        T12 = tc * ci12 + wb2 * C12
        for a in range(k):
            g0 = dNdX[e, g, a, 0]
            g1 = dNdX[e, g, a, 1]
            g2 = dNdX[e, g, a, 2]
            t0 = T00 * g0 + T01 * g1 + T02 * g2
            t1 = T01 * g0 + T11 * g1 + T12 * g2
            t2 = T02 * g0 + T12 * g1 + T22 * g2
            for b in range(a, k):                                   # symmetric: b >= a only
                KT[a, b] += t0 * dNdX[e, g, b, 0] + t1 * dNdX[e, g, b, 1] + t2 * dNdX[e, g, b, 2]
        # ½ s_I b_ij ∇N_a·∇N_b (Mooney–Rivlin), BG[q] for (i, j) = (0,0) (0,1) (0,2) (1,1) (1,2) (2,2)
        if mr and hsI != 0.0:
            q = 0
            for i in range(3):
                for jj in range(i, 3):
                    coef[q] = hsI * (F[g, i, 0] * F[g, jj, 0] + F[g, i, 1] * F[g, jj, 1] + F[g, i, 2] * F[g, jj, 2])
                    q += 1
            for a in range(k):
                for b in range(a, k):                               # symmetric in (a, b): b >= a only
                    gg = dNdX[e, g, a, 0] * dNdX[e, g, b, 0] + dNdX[e, g, a, 1] * dNdX[e, g, b, 1] \
                        + dNdX[e, g, a, 2] * dNdX[e, g, b, 2]
                    for q in range(6):
                        BG[q, a, b] += coef[q] * gg
    if md and tangent:
        s = Kb / V0[e]
        for m in range(m3):
            Z1[n1 - 1, m] = s * Y1[n1 - 1, m]
    pressure = p_e if (md and Kb > 0.0) else wsig_sum / V
    return energy, J_bar, pressure, False, n1, ng * ns


@njit(cache=True, nogil=True, error_model="numpy")
def _element_matrix(k, mr, n1, n2, Y1, Z1, Ys, Zs, KT, BG, out):
    """Upper triangle (row-major, m <= n) of the element stiffness from the factors of :func:`_element`
    into ``out`` (3k(3k+1)/2,). The two dense products go to BLAS (numba's ``@``)."""
    D = Y1[:n1].T @ Z1[:n1]                    # Σ_pq M_pq y_p ⊗ y_q (+ (K/V0) ∂V ⊗ ∂V)
    W = Ys[:n2].T @ Zs[:n2]                    # swap part: entry [i*k+a, j*k+b] is W[j*k+a, i*k+b]
    t = 0
    for i in range(3):
        for a in range(k):
            m = i * k + a
            for j in range(i, 3):
                q = 2 * i - (i * (i - 1)) // 2 + j            # (i, j), i <= j -> 0..5 in BG
                b0 = a if j == i else 0
                for b in range(b0, k):
                    v = D[m, j * k + b] + W[j * k + a, i * k + b]
                    if j == i:
                        v += KT[a, b]
                    if mr:
                        v += BG[q, a, b] if b >= a else BG[q, b, a]
                    out[t] = v
                    t += 1


@njit(cache=True, nogil=True, error_model="numpy")
def _scratch(ng, k):
    m3 = 3 * k
    return (np.empty((ng, 3, 3)), np.empty((ng, 3, 3)), np.empty(ng), np.zeros((3, 3)), np.zeros((3, m3)),
            np.empty(m3), np.zeros((ng * 3 + 1, m3)), np.zeros((ng * 3 + 1, m3)), np.zeros((ng * 2, m3)),
            np.zeros((ng * 2, m3)), np.empty((k, k)), np.empty((6, k, k)), np.empty(16), np.empty(m3 * (m3 + 1) // 2))


@njit(cache=True, nogil=True, error_model="numpy")
def _evaluate(x, conn, dNdX, wdetJ0, V0, bulk, material_index, code, par, md, tangent, slots,
                     n_dofs, nnz, lower_slots, lower_src):
    ne, ng = wdetJ0.shape
    k = conn.shape[1]
    m3 = 3 * k
    f = np.zeros(n_dofs)
    data = np.zeros(nnz if tangent else 0)
    J_out = np.empty((ne, ng))
    sig = np.empty((ne, ng))
    J_bar = np.empty(ne)
    pres = np.empty(ne)
    inverted = np.zeros(ne, np.bool_)
    F, cof, Jg, bF, yg, fe, Y1, Z1, Ys, Zs, KT, BG, coef, Ke = _scratch(ng, k)
    energy = 0.0
    any_inv = False
    for e in range(ne):
        mi = material_index[e]
        en, jb, pr, inv, n1, n2 = _element(e, x, conn, dNdX, wdetJ0, V0, bulk, code[mi], par[mi], md,
                                           tangent and not any_inv, F, cof, Jg, bF, yg, fe, Y1, Z1, Ys, Zs,
                                           KT, BG, coef, J_out, sig)
        J_bar[e] = jb
        pres[e] = pr
        if inv:
            inverted[e] = True
            any_inv = True
            continue
        if any_inv:
            continue
        energy += en
        for i in range(3):
            for a in range(k):
                f[3 * conn[e, a] + i] += fe[i * k + a]
        if tangent:
            _element_matrix(k, code[mi] == 1, n1, n2, Y1, Z1, Ys, Zs, KT, BG, Ke)
            for t in range(Ke.size):
                data[slots[e, t]] += Ke[t]
    if tangent and not any_inv:
        for q in range(lower_slots.size):
            data[lower_slots[q]] = data[lower_src[q]]
    return energy, f, data, J_out, J_bar, pres, sig, inverted


def evaluate_compiled(model: SolidModel, x, tangent: bool = True, *, plan: CompiledPlan | None = None) -> SolidResult:
    """Compiled equivalent of :func:`sim.fe.assembly.evaluate` (same :class:`SolidResult`, same K pattern).

    ``plan``: :func:`compile_plan(model)` kept by the caller (built here if None).
    """
    x = np.asarray(x, dtype=float)
    if x.shape != model.X.shape:
        raise ValueError(f"x has shape {x.shape}, expected {model.X.shape}")
    if not np.isfinite(x).all():
        raise ValueError("x contains non-finite coordinates")
    if plan is None:
        plan = compile_plan(model)
    elif plan.n_elements != model.n_elements or plan.nnz != model.nnz:
        raise ValueError("plan was built for another model")
    energy, f, data, J, J_bar, pres, sig, inv = _evaluate(
        np.ascontiguousarray(x), model.conn, model.dNdX, model.wdetJ0, model.V0, model.bulk, model.material_index,
        plan.mat_code, plan.mat_par, plan.mean_dilatation, bool(tangent), plan.slots, model.n_dofs, model.nnz,
        model.lower_slots, model.lower_src)
    min_detF = float(J.min())
    inverted = np.flatnonzero(inv)
    nd = model.n_dofs
    if inverted.size:
        return SolidResult(energy=np.inf, f_int=np.full(nd, np.nan), K=None, J_bar=J_bar,
                           pressure=np.where(model.bulk > 0, model.bulk * (J_bar - 1.0), np.nan),
                           min_detF=min_detF, inverted=inverted, detF=J,
                           sigma_m_gp=np.full(J.shape, np.nan))
    K = sp.csr_matrix((data, model.csr_indices, model.csr_indptr), shape=(nd, nd)) if tangent else None
    return SolidResult(energy=float(energy), f_int=f, K=K, J_bar=J_bar, pressure=pres, min_detF=min_detF,
                       inverted=inverted, detF=J, sigma_m_gp=sig)
