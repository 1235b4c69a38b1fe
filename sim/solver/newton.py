"""One residual/tangent routine for the coupled rigid–FE spine, a static Newton solver and an
implicit backward-Euler step, both with static condensation per block.

**Unknowns.** Absolute rigid increments δ_r (6 per dynamic vertebra: δo, δθ in world axes, see
sim.bodies.multibody) and the positions of the free FE nodes of every block. Residual R = sum of all forces
(internal + external [+ inertial/damping]); tangent K = −∂R/∂(δ_r, δu). The rigid increment is
applied as ``q ← pin.integrate(q, J⁻¹ δ_r)``, which moves every body by exactly δ_r to first order,
so K is the exact derivative of R along the update (checked by finite differences in the tests).

**Condensation.** A block (disc, facet) couples its n_f free nodes only to the ≤ 2 vertebrae it
touches: per block, K_ff is factorised once (scipy ``splu``), Z = K_ff⁻¹ K_fr (n_f × 12) and
y = K_ff⁻¹ R_f give the Schur complement S = K_rr − K_rf Z and r = R_r − K_rf y on the 12 rigid
coordinates. The 6n_b × 6n_b rigid system Σ S + K_ext is solved densely, then δ_f = y − Z δ_r.

**Reuse.** The factors (splu per block, Z, K_rf, and the LU of the rigid system) are kept in the
workspace. A Newton iteration refactorises only if the previous iteration reduced the residual by
less than the factor ``refactor_ratio`` (modified Newton), after a load-step cut-back, or when the
first iteration of a load step / time step starts; otherwise it reuses them and only assembles the
residual. Time steps reuse the factors of the previous step in the same way.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from sim import fe
from sim.forces.contact import evaluate_contact
from sim.forces.loads import LoadCase, external_wrenches, load_scales
from sim.bodies.multibody import (Kinematics, absolute_difference, absolute_mass_matrix, apply_increment, gravity_energy,
                        gravity_tangent, gravity_wrenches, kinematics, points_world, skew)
from sim.model.spine import RB_DAMPING, SpineModel
from sim.forces.springs import evaluate_strands

log = logging.getLogger(__name__)
L_REF = 0.01            # m: moments are compared with forces as M / L_REF in the residual norm


class InvertedElementError(RuntimeError):
    def __init__(self, block: str, elements):
        self.block = block
        self.elements = np.asarray(elements)
        super().__init__(f"{block}: element(s) with det F <= 0: {self.elements[:10].tolist()}"
                         + (" ..." if self.elements.size > 10 else ""))


class ConvergenceError(RuntimeError):
    pass


@dataclass
class SolverOptions:
    tol_force_N: float = 1e-3
    max_iterations: int = 25
    # 7.5 N m flexion + 500 N FL from the reference: 3 steps need 22 factorisations, 4: 27, 2: 54 (cut-backs)
    load_steps: int = 3
    min_step: float = 1.0 / 256
    refactor_ratio: float = 0.2
    line_search: int = 6
    max_rotation_rad: float = 0.1
    max_translation_m: float = 1.0e-2
    predictor: bool = False
    overshoot: float = 0.5      # line search tolerance on G(α)/G(0), see _line_search
    alpha_rayleigh: float = 2.0          # mass damping on FE nodes [1/s], spec §3.7


@dataclass
class SpineState:
    """Per-run workspace: Pinocchio data, configuration, free-node positions, velocities, caches."""

    model: SpineModel
    data: pin.Data
    q: np.ndarray
    u: list
    V: np.ndarray
    udot: list
    lam: float = 0.0
    factors: object = None
    prev: tuple | None = None          # (load name, λ, q, u) of the previous converged load step (predictor)
    stats: dict = field(default_factory=lambda: {"factorisations": 0, "assemblies": 0, "solves": 0})

    def copy_config(self):
        return self.q.copy(), [x.copy() for x in self.u]

    def set_config(self, q, u):
        self.q = q
        self.u = u


def new_state(model: SpineModel) -> SpineState:
    mb = model.mb
    return SpineState(model, mb.model.createData(), mb.neutral(), [b.X0[b.free].copy() for b in model.blocks],
                      np.zeros(model.n_rigid), [np.zeros((b.n_free, 3)) for b in model.blocks])


@dataclass
class DynContext:
    h: float
    kin_n: Kinematics
    u_n: list
    V_n: np.ndarray
    udot_n: list
    M: np.ndarray
    C: np.ndarray
    alpha: float


@dataclass
class BlockEval:
    energy: float
    X: np.ndarray
    f: np.ndarray
    R_f: np.ndarray
    R_r: np.ndarray
    Kff: sp.csr_matrix | None = None
    Kfr: np.ndarray | None = None
    Krf: np.ndarray | None = None
    Krr: np.ndarray | None = None
    solid: object = None
    strands: dict = field(default_factory=dict)
    contact: object = None


def _pad(K: sp.csr_matrix, n: int) -> sp.csr_matrix:
    if K.shape[0] == n:
        return K
    indptr = np.concatenate([K.indptr, np.full(n - K.shape[0], K.indptr[-1])])
    return sp.csr_matrix((K.data, K.indices, indptr), shape=(n, n))


def _dofs(idx):
    return (3 * np.asarray(idx)[:, None] + np.arange(3)).ravel()


def block_positions(model: SpineModel, blk, kin: Kinematics, u: np.ndarray) -> np.ndarray:
    X = blk.X0.copy()
    att = blk.body >= 0
    X[att] = points_world(kin, blk.body[att], blk.local[att])
    if blk.n_free:
        X[blk.free] = u
    return X


def evaluate_block(model: SpineModel, blk, kin: Kinematics, u: np.ndarray, scales: dict, tangent: bool = True,
                   dyn: DynContext | None = None, index: int = 0) -> BlockEval:
    mb = model.mb
    X = block_positions(model, blk, kin, u)
    npts = len(X)
    f = np.zeros((npts, 3))
    Kp = sp.csr_matrix((3 * npts, 3 * npts)) if tangent else None
    energy = 0.0
    sres = None
    Ksolid = None
    if blk.solid is not None:
        sres = fe.evaluate(blk.solid, X[:blk.n_fe], tangent=tangent)
        if not sres.ok:
            raise InvertedElementError(blk.name, np.asarray(blk.solid.element_ids)[sres.inverted])
        f[:blk.n_fe] -= sres.f_int.reshape(-1, 3)
        energy += sres.energy
        if tangent:
            Ksolid = _pad(sres.K, 3 * npts)
            Kp = Ksolid
    strands = {}
    for s in blk.strands:
        r = evaluate_strands(s, X, tangent=tangent, scale=scales.get(s.name, 1.0))
        strands[s.name] = r
        f += r.f
        energy += r.energy
        if tangent:
            Kp = Kp + r.K
    if model.options.gravity and np.any(blk.mass > 0):
        g = np.asarray(mb.model.gravity.linear, float)
        f += blk.mass[:, None] * g
        energy -= float(np.sum(blk.mass * (X @ g)))
    free, att = blk.free, blk.att_dyn
    nbr = blk.n_rigid
    R_f = f[free].ravel().copy()
    # rigid mapping G (3na × nbr): dx_att = G δ
    r_att = X[att] - kin.o[blk.body[att]]
    fa = f[att]
    R_r = np.zeros(nbr)
    for s in range(len(blk.bodies)):
        m = blk.att_slot == s
        R_r[6 * s:6 * s + 3] = fa[m].sum(0)
        R_r[6 * s + 3:6 * s + 6] = np.cross(r_att[m], fa[m]).sum(0)
    ev = BlockEval(energy, X, f, R_f, R_r, solid=sres, strands=strands)
    if tangent:
        na = att.size
        rows = np.repeat(np.arange(3 * na), 4)
        Sr = skew(r_att)                                                 # (na,3,3)
        cols_t = 6 * blk.att_slot[:, None] + np.arange(3)[None, :]        # (na,3)
        cols_r = cols_t + 3
        # each row (point i, comp a): 1 at col t_a, and -[r]x[a, :] at rot cols
        data = np.concatenate([np.ones((na, 3, 1)), -Sr], axis=2)          # (na,3,4)
        cols = np.concatenate([cols_t[:, :, None], np.repeat(cols_r[:, None, :], 3, axis=1)], axis=2)
        G = sp.csr_matrix((data.ravel(), (rows, cols.ravel())), shape=(3 * na, nbr))
        fd, ad = _dofs(free), _dofs(att)
        Kr = Kp[fd] if free.size else None
        Ka = Kp[ad]
        Kff = Kr[:, fd].tocsr() if free.size else sp.csr_matrix((0, 0))
        Kfr = np.asarray((Kr[:, ad] @ G).todense()) if free.size else np.zeros((0, nbr))
        Krf = np.asarray((G.T @ Ka[:, fd]).todense()) if free.size else np.zeros((nbr, 0))
        Krr = np.asarray((G.T @ (Ka[:, ad] @ G)).todense())
        for s in range(len(blk.bodies)):
            m = blk.att_slot == s
            Krr[6 * s + 3:6 * s + 6, 6 * s + 3:6 * s + 6] -= np.einsum("nij,njk->ik", skew(fa[m]), Sr[m])
        ev.Kff, ev.Kfr, ev.Krf, ev.Krr = Kff, Kfr, Krf, Krr
    if blk.contact is not None:
        cs = blk.contact
        pos = np.searchsorted(free, cs.nodes)           # contact nodes are free nodes
        ce = evaluate_contact(cs.grid, cs.k_node, X[cs.nodes], kin.R[cs.body], kin.o[cs.body])
        ev.contact = ce
        ev.energy += ce.energy
        R_f3 = ev.R_f.reshape(-1, 3)
        R_f3[pos] += ce.f
        ev.f[cs.nodes] += ce.f
        slot = blk.bodies.index(cs.body) if cs.body in blk.bodies else -1
        if slot >= 0:
            ev.R_r[6 * slot:6 * slot + 6] += ce.W
        if tangent:
            act = np.flatnonzero(np.isfinite(ce.d) & (ce.d < 0))
            if act.size:
                dd = _dofs(pos[act])
                rr = np.repeat(dd.reshape(-1, 3), 3, axis=1).ravel()
                cc = np.tile(dd.reshape(-1, 3), (1, 3)).ravel()
                ev.Kff = (ev.Kff + sp.csr_matrix((ce.Kxx[act].ravel(), (rr, cc)), shape=ev.Kff.shape)).tocsr()
                if slot >= 0:
                    ev.Kfr[dd, 6 * slot:6 * slot + 6] += ce.Kxb[act].reshape(-1, 6)
                    ev.Krf[6 * slot:6 * slot + 6, dd] += ce.Kbx[act].transpose(1, 0, 2).reshape(6, -1)
                    ev.Krr[6 * slot:6 * slot + 6, 6 * slot:6 * slot + 6] += ce.Kbb
    if dyn is not None and blk.n_free:
        h = dyn.h
        m = blk.mass[free]
        c = dyn.alpha * m + blk.point_damping[free]
        v = (u - dyn.u_n[index]) / h
        a = (v - dyn.udot_n[index]) / h
        R_f3 = ev.R_f.reshape(-1, 3)
        R_f3 -= m[:, None] * a + c[:, None] * v
        if blk.stiffness_damping > 0 and sres is not None:
            # Rayleigh stiffness damping −β K v ≈ −β (f_int(x) − f_int(x with free nodes at t_n)) / h:
            # the same residual with or without the tangent; its free-free tangent is β/h K_ff
            Xn = X.copy()
            Xn[free] = dyn.u_n[index]
            rn = fe.evaluate(blk.solid, Xn[:blk.n_fe], tangent=False)
            if rn.ok:
                df = (sres.f_int - rn.f_int).reshape(-1, 3)
                R_f3[...] -= blk.stiffness_damping / h * df[free]
                if tangent:
                    fd = _dofs(free)
                    ev.Kff = ev.Kff + (blk.stiffness_damping / h) * Ksolid[fd][:, fd]
        if tangent:
            ev.Kff = (ev.Kff + sp.diags(np.repeat(m / h ** 2 + c / h, 3))).tocsr()
    return ev


@dataclass
class Assembly:
    kin: Kinematics
    blocks: list
    R_r: np.ndarray            # (6nb,) rigid residual (all contributions)
    K_ext: np.ndarray | None   # (6nb,6nb) rigid-only tangent (gravity, point loads, inertia)
    energy: float

    def norm(self) -> float:
        vals = [0.0]
        if self.R_r.size:
            Rr = self.R_r.reshape(-1, 6)
            vals += [np.abs(Rr[:, :3]).max(), np.abs(Rr[:, 3:]).max() / L_REF]
        for b in self.blocks:
            if b.R_f.size:
                vals.append(np.abs(b.R_f).max())
        return float(max(vals))


def assemble(model: SpineModel, state: SpineState, load: LoadCase, lam: float, tangent: bool = True,
             dyn: DynContext | None = None) -> Assembly:
    mb = model.mb
    kin = kinematics(mb, state.data, state.q)
    scales = load_scales(load, lam)
    evs = [evaluate_block(model, blk, kin, state.u[i], scales, tangent, dyn, i) for i, blk in enumerate(model.blocks)]
    n = model.n_rigid
    R = np.zeros(n)
    energy = sum(e.energy for e in evs)
    for blk, ev in zip(model.blocks, evs):
        for s, b in enumerate(blk.bodies):
            i = mb.dof_of_body[b]
            R[6 * i:6 * i + 6] += ev.R_r[6 * s:6 * s + 6]
    K = np.zeros((n, n)) if tangent else None
    if model.options.gravity:
        R += gravity_wrenches(mb, kin)
        energy += gravity_energy(mb, kin)
        if tangent:
            K += gravity_tangent(mb, kin)
    W, Kw = external_wrenches(model, kin, load, lam)
    R += W
    if tangent:
        K += Kw
    if dyn is not None:
        Vv = absolute_difference(dyn.kin_n, kin, mb) / dyn.h
        R -= dyn.M @ (Vv - dyn.V_n) / dyn.h + dyn.C @ Vv
        if tangent:
            K += dyn.M / dyn.h ** 2 + dyn.C / dyn.h
    state.stats["assemblies"] += 1
    return Assembly(kin, evs, R, K, float(energy))


@dataclass
class Factors:
    lus: list
    Z: list
    Krf: list
    rigid_lu: tuple


def factorise_block(K: sp.spmatrix):
    """Sparse LU of one block's free-free tangent. K_ff is structurally symmetric (and symmetric
    except for the follower-load part): SuperLU in symmetric mode with a minimum-degree ordering on
    the pattern of Kᵀ+K and a diagonal-preferring pivot threshold keeps about half the fill of the
    default COLAMD ordering and factorises ~4× faster (measured in sim.benchmarks.passive); off-diagonal pivots
    are still taken when a diagonal entry is below 0.1 of its column maximum."""
    return spla.splu(K.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1,
                     options={"SymmetricMode": True})


def _condense_block(ev: BlockEval):
    lu = factorise_block(ev.Kff)
    Z = lu.solve(ev.Kfr) if ev.Kfr.shape[1] else np.zeros((ev.Kff.shape[0], 0))
    return lu, Z, ev.Krr - ev.Krf @ Z


def factorise(model: SpineModel, asm: Assembly, state: SpineState) -> Factors:
    """Per-block factors, Schur complements and the LU of the condensed rigid system.

    Serial on purpose: SuperLU releases the GIL, and factorising the five discs in two threads took
    0.41 s instead of 0.67 s, but scipy 1.17's ``splu`` called from worker threads never returns the
    factor memory (+120 MB per call, measured; 14 GB after six static solves). Parallelism comes
    from independent load cases in processes (sim.studies.rom ``workers``)."""
    mb = model.mb
    n = model.n_rigid
    A = asm.K_ext.copy()
    lus, Zs, Krfs = [], [], []
    for blk, ev in zip(model.blocks, asm.blocks):
        idx = np.concatenate([np.arange(6 * mb.dof_of_body[b], 6 * mb.dof_of_body[b] + 6) for b in blk.bodies]) \
            if blk.bodies else np.zeros(0, np.int64)
        lu, Z, S = _condense_block(ev) if blk.n_free else (None, None, ev.Krr)
        lus.append(lu)
        Zs.append(Z)
        Krfs.append(ev.Krf)
        if idx.size:
            A[np.ix_(idx, idx)] += S
    state.stats["factorisations"] += 1
    return Factors(lus, Zs, Krfs, sla.lu_factor(A) if n else None)


def solve_condensed(model: SpineModel, asm: Assembly, fac: Factors, state: SpineState):
    mb = model.mb
    r = asm.R_r.copy()
    ys = []
    for k, (blk, ev) in enumerate(zip(model.blocks, asm.blocks)):
        if blk.n_free:
            y = fac.lus[k].solve(ev.R_f)
            ys.append(y)
            if blk.bodies:
                idx = np.concatenate([np.arange(6 * mb.dof_of_body[b], 6 * mb.dof_of_body[b] + 6) for b in blk.bodies])
                r[idx] -= fac.Krf[k] @ y
        else:
            ys.append(None)
    dr = sla.lu_solve(fac.rigid_lu, r) if r.size else r
    du = []
    for k, blk in enumerate(model.blocks):
        if blk.n_free:
            d = ys[k]
            if blk.bodies:
                idx = np.concatenate([np.arange(6 * mb.dof_of_body[b], 6 * mb.dof_of_body[b] + 6) for b in blk.bodies])
                d = d - fac.Z[k] @ dr[idx]
            du.append(d.reshape(-1, 3))
        else:
            du.append(np.zeros((0, 3)))
    state.stats["solves"] += 1
    return dr, du


def apply(model: SpineModel, state: SpineState, kin: Kinematics, dr, du, alpha=1.0):
    """Apply an increment. Rigid bodies: exactly on SE(3). Free nodes of a block: the block's *carrier*
    motion (mean of the increments of the vertebrae the block is attached to, as a twist about the
    block centroid) is applied as a finite rotation, the rest linearly. Same first-order increment,
    but a rigid motion of the block is reproduced exactly, so large rotations do not create spurious
    strains between the attached (rotated) and the free (translated) nodes."""
    mb = model.mb
    q = apply_increment(mb, kin, dr, alpha) if dr.size else state.q.copy()
    u = []
    for blk, x, d in zip(model.blocks, state.u, du):
        if not blk.n_free:
            u.append(x.copy())
            continue
        att_bodies = np.unique(blk.body[blk.body >= 0])
        c = x.mean(0)
        do, dth = np.zeros(3), np.zeros(3)
        for b in att_bodies:
            i = mb.dof_of_body[b]
            if i >= 0:
                db = alpha * dr[6 * i:6 * i + 6]
                do += db[:3] + np.cross(db[3:], c - kin.o[b])
                dth += db[3:]
        do /= len(att_bodies)
        dth /= len(att_bodies)
        r = x - c
        lin = do + np.cross(dth, r)
        u.append(c + do + r @ pin.exp3(dth).T + (alpha * d - lin))
    return q, u


@dataclass
class NewtonInfo:
    converged: bool
    iterations: int
    history: list
    refactorisations: int
    message: str = ""


def _work(asm: Assembly, dr, du) -> float:
    """Virtual work δᵀR of an increment against a residual (N·m)."""
    return float(dr @ asm.R_r + sum(np.sum(d * e.R_f.reshape(-1, 3)) for d, e in zip(du, asm.blocks) if d.size))


def _limit(dr, du, opts) -> float:
    """Step-length factor so that no body rotates more than max_rotation_rad and nothing moves more than
    max_translation_m in one iteration (a trust region against wild first steps)."""
    s = 1.0
    if dr.size:
        d = dr.reshape(-1, 6)
        s = min(s, opts.max_rotation_rad / max(np.abs(d[:, 3:]).max(), 1e-300),
                opts.max_translation_m / max(np.abs(d[:, :3]).max(), 1e-300))
    um = max((np.abs(d).max() for d in du if d.size), default=0.0)
    return min(s, opts.max_translation_m / max(um, 1e-300))


def _line_search(model, state: SpineState, asm: Assembly, dr, du, load, lam, opts: SolverOptions, dyn):
    """Step length along a Newton direction by a safeguarded root search of the virtual work
    G(α) = δᵀR(x + αδ), which for the conservative part is −dE/dα (E the total potential).

    The first trial is the (trust-region limited) full step; it is taken unless it overshoots,
    G(α) < −overshoot·G(0) — what happens when the linearisation has not seen a constraint that the
    step activates (a facet contact, a slack fibre or ligament becoming taut). Then the root of G is
    bracketed in [0, α] and located by the Illinois variant of regula falsi until
    |G| ≤ overshoot·G(0); trial states with inverted elements or non-finite forces shrink the bracket
    from above. If the budget runs out, the largest α known not to overshoot is taken (else the
    smallest tried). Returns (assembly at the accepted state, α, message); the state is left at the
    accepted configuration, or restored if nothing was accepted."""
    old = state.copy_config()
    G0 = _work(asm, dr, du)
    a = _limit(dr, du, opts)
    lo, Glo, cfg_lo = 0.0, G0, None
    hi, Ghi = None, None
    side = 0
    msg = ""
    tried = None
    for k in range(max(opts.line_search, 1)):
        q, u = apply(model, state, asm.kin, dr, du, a)
        state.set_config(q, u)
        try:
            trial = assemble(model, state, load, lam, tangent=False, dyn=dyn)
            G = _work(trial, dr, du)
            bad = not (np.isfinite(G) and np.isfinite(trial.norm()))
        except InvertedElementError as exc:
            msg, bad, trial = str(exc), True, None
        log.debug("  line search α=%.4g: %s", a, "inverted/non-finite" if bad else
                  f"G/G0 = {G / G0 if G0 else float('nan'):.3g}, |R| {trial.norm():.3e}")
        if bad:
            hi, Ghi, side = a, None, 0
        else:
            if tried is None or a < tried[0]:
                tried = (a, trial, state.copy_config())
            if G0 <= 0 or (k == 0 and G >= -opts.overshoot * G0) or abs(G) <= opts.overshoot * G0:
                return trial, a, ""
            if G > 0:                                   # short of the root
                lo, Glo, cfg_lo = a, G, (trial, state.copy_config())
                if side == +1 and Ghi is not None:
                    Ghi *= 0.5
                side = +1
            else:                                       # beyond it
                hi, Ghi = a, G
                if side == -1:
                    Glo *= 0.5
                side = -1
        state.set_config(*old)
        if Ghi is None:
            a = 0.5 * (lo + hi)
        else:
            a = lo + (hi - lo) * Glo / (Glo - Ghi)
            a = float(np.clip(a, lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo)))
    if cfg_lo is not None:
        trial, cfg = cfg_lo
        state.set_config(*cfg)
        return trial, lo, ""
    if tried is not None:
        state.set_config(*tried[2])
        return tried[1], tried[0], ""
    state.set_config(*old)
    return None, 0.0, msg


def newton(model, state: SpineState, load: LoadCase, lam: float, opts: SolverOptions, dyn=None,
           reuse: bool = False) -> NewtonInfo:
    """(Modified) Newton iterations with a step limiter and a root-bracketing line search on the
    virtual work G(α) = δᵀR(x + αδ) (see :func:`_line_search`)."""
    hist, nref = [], 0
    fac = state.factors if reuse else None
    try:
        asm = assemble(model, state, load, lam, tangent=fac is None, dyn=dyn)
    except InvertedElementError as exc:
        return NewtonInfo(False, 0, hist, 0, str(exc))
    norm = asm.norm()
    hist.append(norm)
    ratio = 0.0 if fac is not None else 1.0
    for it in range(1, opts.max_iterations + 1):
        if norm < opts.tol_force_N:
            if fac is not None:
                state.factors = fac
            return NewtonInfo(True, it - 1, hist, nref)
        if fac is None or ratio > opts.refactor_ratio:
            if asm.K_ext is None:                      # residual-only assembly: add the tangent
                asm = assemble(model, state, load, lam, tangent=True, dyn=dyn)
            fac = factorise(model, asm, state)
            nref += 1
        dr, du = solve_condensed(model, asm, fac, state)
        accepted, alpha, msg = _line_search(model, state, asm, dr, du, load, lam, opts, dyn)
        if accepted is None:
            state.factors = None
            return NewtonInfo(False, it, hist, nref, msg or "line search failed")
        asm = accepted
        new = asm.norm()
        if not np.isfinite(new):
            return NewtonInfo(False, it, hist, nref, "non-finite residual")
        ratio = new / max(norm, 1e-300)
        log.debug("λ=%.4f it %d: |R| %.3e -> %.3e (α=%.3f, refactorisations %d)", lam, it, norm, new, alpha, nref)
        norm = new
        hist.append(norm)
    state.factors = fac
    return NewtonInfo(norm < opts.tol_force_N, opts.max_iterations, hist, nref, "max iterations")


@dataclass
class StaticResult:
    converged: bool
    lam: float
    steps: int
    iterations: int
    history: list
    seconds: float
    message: str = ""


def solve_static(model: SpineModel, state: SpineState, load: LoadCase, opts: SolverOptions = SolverOptions(),
                 lam_start: float | None = None, lam_end: float = 1.0, raise_on_failure: bool = True,
                 progress=None) -> StaticResult:
    """Load stepping λ: lam_start → lam_end with automatic cut-back; updates ``state`` in place."""
    t0 = time.perf_counter()
    lam = state.lam if lam_start is None else lam_start
    dl = (lam_end - lam) / max(opts.load_steps, 1) if lam_end != lam else 1.0
    iters, steps, hist = 0, 0, []
    last_msg = ""
    first = True
    while True:
        if first and abs(lam_end - lam) < 1e-15:
            target = lam_end
        else:
            target = min(lam + dl, lam_end) if dl > 0 else max(lam + dl, lam_end)
        first = False
        saved = state.copy_config()
        predicted = _predict(model, state, load, target) if opts.predictor else False
        # the factors left by the previous converged step belong to (nearly) this configuration: the
        # first iteration of the next step reuses them (modified Newton refactorises if it is slow)
        info = newton(model, state, load, target, opts, reuse=state.factors is not None)
        if not info.converged and predicted:
            state.set_config(*saved)
            state.factors = None
            info2 = newton(model, state, load, target, opts, reuse=False)
            info2.iterations += info.iterations
            info = info2
        iters += info.iterations
        hist.append({"lam": target, "history": info.history, "converged": info.converged})
        if info.converged:
            state.prev = (load.name, lam, saved[0], saved[1])
            lam = target
            state.lam = lam
            steps += 1
            log.info("load step λ=%.4f converged in %d iterations (|R| %s)", lam, info.iterations,
                     ", ".join(f"{x:.1e}" for x in info.history))
            if progress is not None:
                progress(lam)
            if abs(lam - lam_end) < 1e-12:
                break
            if info.iterations <= 4:
                dl *= 1.5
        else:
            state.set_config(*saved)
            state.factors = None                       # they belong to the abandoned iterate
            last_msg = info.message
            dl *= 0.5
            log.info("load step to λ=%.4f failed (%s); cutting back to Δλ=%.4g", target, info.message, dl)
            if abs(dl) < opts.min_step:
                msg = f"static solve failed at λ={lam:.4f}: {last_msg}; residual history {info.history[-5:]}"
                if raise_on_failure:
                    raise ConvergenceError(msg)
                return StaticResult(False, lam, steps, iters, hist, time.perf_counter() - t0, msg)
    return StaticResult(True, lam, steps, iters, hist, time.perf_counter() - t0)


def _predict(model: SpineModel, state: SpineState, load: LoadCase, target: float) -> bool:
    """Secant predictor: extrapolate the last converged increment (same load case) to λ = target."""
    if state.prev is None or state.prev[0] != load.name:
        return False
    _, lam0, q0, u0 = state.prev
    lam1 = state.lam
    if abs(lam1 - lam0) < 1e-12 or (target - lam1) * (lam1 - lam0) <= 0:
        return False
    ratio = (target - lam1) / (lam1 - lam0)
    mb = model.mb
    kin1 = kinematics(mb, state.data, state.q)
    kin0 = kinematics(mb, state.data, q0, jacobian=False)
    d = absolute_difference(kin0, kin1, mb)
    q = apply_increment(mb, kin1, d, ratio)
    u = [a + ratio * (a - b) for a, b in zip(state.u, u0)]
    saved = state.copy_config()
    state.set_config(q, u)
    try:
        assemble(model, state, load, target, tangent=False)
    except InvertedElementError:
        state.set_config(*saved)
        return False
    return True


def rigid_damping(model: SpineModel) -> np.ndarray:
    """Diagonal rigid-body damping in absolute coordinates (spec §4.4): d_t on δo, d_r on δθ."""
    mb = model.mb
    C = np.zeros((model.n_rigid, model.n_rigid))
    for name in mb.dynamic:
        i = model.body_slot(name)
        dt, dr = RB_DAMPING[name]
        C[6 * i:6 * i + 3, 6 * i:6 * i + 3] = dt * np.eye(3)
        C[6 * i + 3:6 * i + 6, 6 * i + 3:6 * i + 6] = dr * np.eye(3)
    return C


@dataclass
class StepInfo:
    converged: bool
    iterations: int
    history: list
    refactorisations: int
    seconds: float


def implicit_step(model: SpineModel, state: SpineState, load: LoadCase, lam: float, h: float,
                  opts: SolverOptions = SolverOptions(), max_iterations: int = 4) -> StepInfo:
    """One backward-Euler step of the coupled system (lumped FE masses with Rayleigh α, rigid masses from
    Pinocchio crba, rigid damping §4.4), solved by (modified) Newton reusing the previous factors."""
    t0 = time.perf_counter()
    mb = model.mb
    kin_n = kinematics(mb, state.data, state.q)
    dyn = DynContext(h, kin_n, [x.copy() for x in state.u], state.V.copy(), [x.copy() for x in state.udot],
                     absolute_mass_matrix(mb, state.data, kin_n), rigid_damping(model), opts.alpha_rayleigh)
    o = SolverOptions(**{**opts.__dict__, "max_iterations": max_iterations})
    info = newton(model, state, load, lam, o, dyn=dyn, reuse=state.factors is not None)
    kin = kinematics(mb, state.data, state.q, jacobian=False)
    state.V = absolute_difference(kin_n, kin, mb) / h
    state.udot = [(u - un) / h for u, un in zip(state.u, dyn.u_n)]
    state.lam = lam
    return StepInfo(info.converged, info.iterations, info.history, info.refactorisations, time.perf_counter() - t0)


def tangent_product(model: SpineModel, asm: Assembly, dr: np.ndarray, du: list):
    """K·(δ_r, δu) from an assembled tangent (for verification): returns (rigid part, [free parts])."""
    mb = model.mb
    out_r = asm.K_ext @ dr
    out_f = []
    for blk, ev, d in zip(model.blocks, asm.blocks, du):
        idx = np.concatenate([np.arange(6 * mb.dof_of_body[b], 6 * mb.dof_of_body[b] + 6) for b in blk.bodies]) \
            if blk.bodies else np.zeros(0, np.int64)
        dri = dr[idx]
        if blk.n_free:
            out_f.append(ev.Kff @ d.ravel() + ev.Kfr @ dri)
            out_r[idx] += ev.Krf @ d.ravel()
        else:
            out_f.append(np.zeros(0))
        out_r[idx] += ev.Krr @ dri
    return out_r, out_f


def clone_state(state: SpineState) -> SpineState:
    """Independent copy of a workspace (configuration and velocities; caches are not shared)."""
    mb = state.model.mb
    return SpineState(state.model, mb.model.createData(), state.q.copy(), [x.copy() for x in state.u],
                      state.V.copy(), [x.copy() for x in state.udot], state.lam)


def reference_state(model: SpineModel, opts: SolverOptions = SolverOptions()) -> tuple[SpineState, StaticResult]:
    """The reference (settled) state: equilibrium under gravity and ligament pre-tension, zero external load,
    starting from the stress-free file geometry."""
    st = new_state(model)
    res = solve_static(model, st, LoadCase(), opts, lam_start=0.0, lam_end=0.0)
    return st, res
