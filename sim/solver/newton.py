"""One residual/tangent routine for the coupled rigid–FE spine, a static Newton solver, an implicit
backward-Euler step and the excitation response of a step, all with static condensation per block.

Pinocchio style: a frozen model (sim.model.spine.SpineModel), a per-run :class:`Workspace`
(Pinocchio ``Data``, factorisations, counters) and an immutable :class:`State`; every function is
``f(model, workspace, state, ...)`` and returns new states.

**Unknowns.** Absolute rigid increments δ_r (6 per dynamic body: δp, δθ in world axes, see
sim.bodies.multibody) and the positions of the free FE nodes of every block. Residual R = sum of
the generalised forces of all force elements (sim.forces.elements) [+ inertial/damping terms];
tangent K = −∂R/∂(δ_r, δu). The rigid increment is applied exactly on SE(3), so K is the exact
derivative of R along the update (checked by finite differences in the tests).

**Condensation.** A block (disc, facet) couples its n_f free nodes only to the ≤ 2 bodies it
touches: per block, K_ff is factorised once (SciPy SuperLU, or CHOLMOD with the symbolic
analysis kept in the workspace: option ``factorisation``), Z = K_ff⁻¹ K_fr (n_f × 12) and
y = K_ff⁻¹ R_f give the Schur complement S = K_rr − K_rf Z and r = R_r − K_rf y on the 12 rigid
coordinates. The 6n × 6n rigid system A = Σ S + K_ext is solved densely, then δ_f = y − Z δ_r.
:func:`solve_condensed` accepts matrix right-hand sides; :func:`solve_rigid` is the exact solve
for rigid-only right-hand sides (R_f = 0), A⁻¹ B for many columns at once.

**Reuse.** The factors (splu per block, Z, K_rf, and the LU of the rigid system) are kept in the
workspace. A Newton iteration refactorises (modified Newton, :func:`_refactorise`) only if the
previous iteration contracted the residual too slowly (rule ``refactor_rule``: by less than
``refactor_ratio``, or, "projected", by less than one half or at a rate that does not reach the
tolerance within the iteration budget and the cost of a refactorisation), after a load-step
cut-back, or when the first iteration of a load step / time step starts without factors; otherwise
it reuses them and only assembles the residual. Implicit steps start from the constant-velocity
predictor x_n + h v_n (``step_predictor``), which leaves a residual ~10x smaller than x_n on a
load ramp (measured on L1–S1: 0.06–0.24 N instead of 1.2–1.8 N).
"""
from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from sim.bodies.multibody import (Kinematics, absolute_difference, absolute_mass_matrix, apply_increment,
                                  difference_jacobian, kinematics, points_world, rigid_damping, skew)
from sim.forces.elements import (Context, ElementResult, InvertedElementError, SolidElement, StepInputs, pad_square,
                                 solid_forces)
from sim.forces.loads import LoadCase, applied_load_elements
from sim.model.spine import SpineModel
from sim.solver.sparse import SymmetricSolver, availability

log = logging.getLogger(__name__)
L_REF = 0.01            # m: moments are compared with forces as M / L_REF in the residual norm
ALPHA_RAYLEIGH = 2.0    # mass damping on FE nodes [1/s], ArtiSynth FemModel3d default of the disc parts (ArtiSynth FemModel.java l. 300-304)

__all__ = ["ConvergenceError", "StepFailed", "InvertedElementError", "SolverOptions", "State", "Workspace",
           "StepInputs", "initial_state", "new_workspace", "assemble", "factorise", "solve_condensed", "solve_rigid",
           "solve_static", "implicit_step", "excitation_response", "reference_state", "tangent_product"]


class ConvergenceError(RuntimeError):
    pass


class StepFailed(ConvergenceError):
    """An implicit step did not converge, also after cutting the time step back; the state was not advanced."""

    def __init__(self, message: str, history=()):
        self.history = list(history)
        super().__init__(message)


#: options of SolverOptions that are keys of the ``passive:`` config section (schema defaults)
CONFIG_KEYS = ("tol_force_N", "max_iterations", "load_steps", "min_step", "refactor_ratio", "refactor_rule",
               "refactor_cost", "factorisation")

#: values of SolverOptions.factorisation: CHOLMOD supernodal Cholesky with the symbolic analysis kept
#: per block in the workspace (sim.solver.sparse), or SciPy's SuperLU (stateless, the reference path)
FACTORISATIONS = ("cholmod", "superlu")

#: values of SolverOptions.refactor_rule (modified Newton), see :func:`_refactorise`
REFACTOR_RULES = ("projected", "ratio")


@dataclass(frozen=True)
class SolverOptions:
    """Newton / load-stepping options. The defaults of :data:`CONFIG_KEYS` equal those of
    workflow/schemas/passive.schema.yaml (asserted by a test)."""

    tol_force_N: float = 1e-3
    max_iterations: int = 25
    load_steps: int = 2
    min_step: float = 1.0 / 256
    refactor_ratio: float = 0.2
    refactor_rule: str = "projected"     # one of REFACTOR_RULES, see _refactorise
    refactor_cost: float = 6.0           # a refactorisation costs about this many residual-only iterations
    step_predictor: bool = True          # implicit steps start from x_n + h v_n (constant velocity)
    line_search: int = 6
    max_rotation_rad: float = 0.1
    max_translation_m: float = 1.0e-2
    predictor: bool = False
    overshoot: float = 0.5               # line search tolerance on G(α)/G(0), see _line_search
    alpha_rayleigh: float = ALPHA_RAYLEIGH
    factorisation: str = "cholmod"       # block K_ff back end, one of FACTORISATIONS

    @classmethod
    def from_mapping(cls, cfg: Mapping) -> "SolverOptions":
        """From a schema-validated ``passive:`` section (every key of :data:`CONFIG_KEYS` present)."""
        types = {f.name: f.type for f in dataclasses.fields(cls)}
        conv = {"float": float, "int": int, "str": str}
        return cls(**{k: conv[types[k]](cfg[k]) for k in CONFIG_KEYS})


@dataclass(frozen=True, eq=False)
class State:
    """Immutable solver state: Pinocchio configuration q, free-node positions u (one (n_f,3) array
    per block), rigid velocities V (absolute twists, 6n), free-node velocities udot, activations
    (empty for the passive model), load factor λ and time t."""

    q: np.ndarray
    u: tuple
    V: np.ndarray
    udot: tuple
    activations: np.ndarray = field(default_factory=lambda: np.zeros(0))
    load_factor: float = 0.0
    time: float = 0.0

    def replace(self, **kw) -> "State":
        return dataclasses.replace(self, **kw)


@dataclass(eq=False)
class Workspace:
    """Per-run mutable caches: Pinocchio Data, the factors of the last tangent, the last converged
    load step (secant predictor), counters, an optional executor for FE evaluation, and the
    stateful sparse solvers (one :class:`sim.solver.sparse.SymmetricSolver` per free block, created
    by the first CHOLMOD factorisation of this workspace; never shared: every run creates its own
    workspace with :func:`new_workspace`)."""

    data: pin.Data
    factors: object = None
    prev: tuple | None = None            # (load name, λ, q, u) of the previous converged load step
    fe_executor: object = None
    stats: dict = field(default_factory=lambda: {"factorisations": 0, "assemblies": 0, "solves": 0,
                                                 "residual_s": 0.0, "tangent_s": 0.0, "factorisation_s": 0.0,
                                                 "solve_s": 0.0})
    solvers: dict = field(default_factory=dict)     # block index -> SymmetricSolver (CHOLMOD)
    backend: tuple | None = None         # (requested, used) factorisation back end, resolved once

    def close(self):
        """Release the back-end factors (CHOLMOD memory) of this workspace."""
        for S in self.solvers.values():
            S.close()
        self.solvers.clear()
        self.factors = None


def new_workspace(model: SpineModel, fe_executor=None) -> Workspace:
    return Workspace(model.mb.model.createData(), fe_executor=fe_executor)


def initial_state(model: SpineModel) -> State:
    """The stress-free file geometry at rest."""
    mb = model.mb
    return State(mb.neutral(), tuple(b.X0[b.free].copy() for b in model.blocks), np.zeros(model.n_rigid),
                 tuple(np.zeros((b.n_free, 3)) for b in model.blocks))


@dataclass(frozen=True)
class DynContext:
    """Backward-Euler terms of one step from t_n."""

    h: float
    kin_n: Kinematics
    u_n: tuple
    V_n: np.ndarray
    udot_n: tuple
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
    details: dict = field(default_factory=dict)     # element name -> element detail
    dR: dict = field(default_factory=dict)          # input name -> (dR_f (3nf,m), dR_r (6k,m))

    @property
    def solid(self):
        return self.details.get("solid")

    @property
    def contact(self):
        return self.details.get("contact")

    @property
    def strands(self) -> dict:
        return {k: v for k, v in self.details.items() if k not in ("solid", "contact", "gravity")}


def _dofs(idx):
    return (3 * np.asarray(idx)[:, None] + np.arange(3)).ravel()


def block_positions(model: SpineModel, blk, kin: Kinematics, u: np.ndarray) -> np.ndarray:
    X = blk.X0.copy()
    att = blk.body >= 0
    X[att] = points_world(kin, blk.body[att], blk.local[att])
    if blk.n_free:
        X[blk.free] = u
    return X


def evaluate_block(model: SpineModel, ctx: Context, blk, u: np.ndarray, tangent: bool = True,
                   dyn: DynContext | None = None, index: int = 0, derivatives: tuple = ()) -> BlockEval:
    kin = ctx.kin
    X = block_positions(model, blk, kin, u)
    npts = len(X)
    f = np.zeros((npts, 3))
    Kp = None
    energy = 0.0
    results = [el.evaluate(ctx, X, tangent) for el in blk.elements]
    details = {el.name: r.detail for el, r in zip(blk.elements, results)}
    solid_K = [isinstance(el, SolidElement) for el in blk.elements]
    if dyn is not None and blk.stiffness_damping > 0 and details.get("solid") is not None:
        results.append(_stiffness_damping(model, blk, ctx, X, details["solid"], dyn, index, tangent))
        solid_K.append(True)
    for r in results:
        energy += r.energy
        if r.f is not None:
            f += r.f
    tp = blk.tangent_pattern if tangent else None
    U = None
    if tp is not None:                         # fixed pattern: scatter into one data array
        U = np.zeros(tp.nnz)
        for r, is_solid in zip(results, solid_K):
            if r.K is not None and not tp.scatter(U, r.K, is_solid):
                log.debug("%s: a tangent entry outside the fixed pattern; sparse assembly", blk.name)
                U = None
                break
    if tangent and U is None:
        for r in results:
            if r.K is not None:
                Kp = r.K if Kp is None else Kp + r.K
        if Kp is None:
            Kp = sp.csr_matrix((3 * npts, 3 * npts))
    free, att = blk.free, blk.att_dyn
    nbr = blk.n_rigid
    R_f = f[free].ravel().copy()
    # rigid mapping G (3na × nbr): dx_att = G δ, about the carriers' frame origins
    carrier = model.mb.carrier[blk.body[att]]
    r_att = X[att] - kin.p_WB[carrier]
    fa = f[att]
    R_r = np.zeros(nbr)
    for s in range(len(blk.bodies)):
        m = blk.att_slot == s
        R_r[6 * s:6 * s + 3] = fa[m].sum(0)
        R_r[6 * s + 3:6 * s + 6] = np.cross(r_att[m], fa[m]).sum(0)
    ev = BlockEval(energy, X, f, R_f, R_r, details=details)
    fd, ad = _dofs(free), _dofs(att)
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
        if U is not None:                      # gathers onto the fixed part patterns
            Gd = G.toarray()
            Kff = tp.part(U, "ff")
            Kfr = np.asarray(tp.part(U, "fa") @ Gd)
            Krf = np.ascontiguousarray((tp.part(U, "af").T @ Gd).T)
            Krr = Gd.T @ np.asarray(tp.part(U, "aa") @ Gd)
        else:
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
    # direct body terms of the elements (contact: the reaction on the articular-process body)
    for r in results:
        if not r.bodies:
            continue
        for j, b in enumerate(r.bodies):
            s = blk.bodies.index(b)
            sl, el = slice(6 * s, 6 * s + 6), slice(6 * j, 6 * j + 6)
            ev.R_r[sl] += r.W[el]
            if tangent:
                if r.Kxb is not None and free.size:
                    ev.Kfr[:, sl] += r.Kxb[fd][:, el]
                    ev.Krf[sl, :] += r.Kbx[el][:, fd]
                if r.Kxb is not None and att.size:
                    ev.Krr[:, sl] += G.T @ r.Kxb[ad][:, el]
                    ev.Krr[sl, :] += r.Kbx[el][:, ad] @ G
                if r.Kbb is not None:
                    for j2, b2 in enumerate(r.bodies):
                        s2 = blk.bodies.index(b2)
                        ev.Krr[sl, 6 * s2:6 * s2 + 6] += r.Kbb[el, 6 * j2:6 * j2 + 6]
    for name in derivatives:
        dRf, dRr = None, None
        for r in results:
            if name not in r.d_inputs:
                continue
            df, dW = r.d_inputs[name]
            if df is not None:
                m = df.shape[-1]
                a = df[free].reshape(-1, m)
                b = np.zeros((nbr, m))
                for s in range(len(blk.bodies)):
                    msk = blk.att_slot == s
                    b[6 * s:6 * s + 3] = df[att][msk].sum(0)
                    b[6 * s + 3:6 * s + 6] = np.einsum("ijk,nj,nkm->im", _LEVI, r_att[msk], df[att][msk])
                dRf = a if dRf is None else dRf + a
                dRr = b if dRr is None else dRr + b
            if dW is not None and r.bodies:
                m = dW.shape[-1]
                b = np.zeros((nbr, m))
                for j, bb in enumerate(r.bodies):
                    s = blk.bodies.index(bb)
                    b[6 * s:6 * s + 6] += dW[6 * j:6 * j + 6]
                dRr = b if dRr is None else dRr + b
        if dRf is not None or dRr is not None:
            ev.dR[name] = (dRf, dRr)
    if dyn is not None and blk.n_free:
        h = dyn.h
        m = blk.mass[free]
        c = dyn.alpha * m + blk.point_damping[free]
        v = (u - dyn.u_n[index]) / h
        a = (v - dyn.udot_n[index]) / h
        R_f3 = ev.R_f.reshape(-1, 3)
        R_f3 -= m[:, None] * a + c[:, None] * v
        if tangent and U is not None:          # in place: the pattern stays fixed
            ev.Kff.data[tp.ff_diag] += np.repeat(m / h ** 2 + c / h, 3)
        elif tangent:
            ev.Kff = (ev.Kff + sp.diags(np.repeat(m / h ** 2 + c / h, 3))).tocsr()
    return ev


def _stiffness_damping(model: SpineModel, blk, ctx: Context, X: np.ndarray, sres, dyn: DynContext, index: int,
                       tangent: bool):
    """Rayleigh stiffness damping of a block's solid (the facets, β = 0.1 s), as a force element.

    f_d = −β/h (f_int(x) − Q f_int(x_n)) on all FE nodes, with x_n the block's point positions at
    t_n and Q = R_WC R_WC,nᵀ the rotation of the carrier C of its attached points over the step:
    Q f_int(x_n) = f_int(x_n*) with x_n* the t_n configuration moved rigidly with the carrier, so
    f_d ≈ −β K v measured relative to the carrier and a rigid motion of the block gives exactly 0
    (objective). Tangent: β/h K_int on the points, and β/h [Q f_n]× on the carrier's rotation."""
    mb = model.mb
    carriers = np.unique(mb.carrier[blk.body[blk.body >= 0]])
    carriers = carriers[carriers >= 0]
    if carriers.size > 1:
        raise ValueError(f"{blk.name}: stiffness damping needs one carrier body, got {carriers.tolist()}")
    beta_h = blk.stiffness_damping / dyn.h
    Xn = block_positions(model, blk, dyn.kin_n, dyn.u_n[index])
    rn = solid_forces(blk.solid, Xn[:blk.n_fe], False, blk.fe_plan, ctx.fe_executor)
    if not rn.ok:
        raise InvertedElementError(blk.name, np.asarray(blk.solid.element_ids)[rn.inverted])
    npts = len(X)
    fn = np.zeros((npts, 3))
    fn[:blk.n_fe] = rn.f_int.reshape(-1, 3)
    body = int(carriers[0]) if carriers.size else -1
    if body >= 0:
        fn = fn @ (ctx.kin.R_WB[body] @ dyn.kin_n.R_WB[body].T).T
    f = np.zeros((npts, 3))
    f[:blk.n_fe] = -beta_h * sres.f_int.reshape(-1, 3)
    f += beta_h * fn
    out = ElementResult(f=f, detail=None)
    if tangent:
        out.K = beta_h * pad_square(sres.K, 3 * npts)
    if body >= 0:
        out.bodies = (body,)
        out.W = np.zeros(6)
        if tangent:
            out.Kxb = np.zeros((3 * npts, 6))
            out.Kxb[:, 3:] = (beta_h * skew(fn)).reshape(3 * npts, 3)
            out.Kbx = np.zeros((6, 3 * npts))
            out.Kbb = np.zeros((6, 6))
    return out


_LEVI = np.zeros((3, 3, 3))
_LEVI[0, 1, 2] = _LEVI[1, 2, 0] = _LEVI[2, 0, 1] = 1.0
_LEVI[0, 2, 1] = _LEVI[2, 1, 0] = _LEVI[1, 0, 2] = -1.0


@dataclass
class Assembly:
    kin: Kinematics
    blocks: list
    R_r: np.ndarray            # (6n,) rigid residual (all contributions)
    K_ext: np.ndarray | None   # (6n,6n) rigid-only tangent (body elements, inertia)
    energy: float
    dR: dict = field(default_factory=dict)   # input name -> (dR_r (6n,m), [dR_f per block (3nf,m) | None])

    def norm(self) -> float:
        vals = [0.0]
        if self.R_r.size:
            Rr = self.R_r.reshape(-1, 6)
            vals += [np.abs(Rr[:, :3]).max(), np.abs(Rr[:, 3:]).max() / L_REF]
        for b in self.blocks:
            if b.R_f.size:
                vals.append(np.abs(b.R_f).max())
        v = np.asarray(vals, float)
        return float(v.max()) if np.all(np.isfinite(v)) else float("inf")     # a NaN residual never converges


def _inputs(state: State, inputs: StepInputs | None) -> StepInputs:
    return StepInputs(load_factor=state.load_factor, time=state.time) if inputs is None else inputs


def assemble(model: SpineModel, ws: Workspace, state: State, load: LoadCase, inputs: StepInputs | None = None,
             tangent: bool = True, dyn: DynContext | None = None, derivatives: tuple = ()) -> Assembly:
    """Residual (and tangent) of all force elements at ``state`` (configuration q, u) for the load
    case and inputs (default: the state's load factor); ``derivatives``: input names whose ∂R/∂input
    is collected in ``Assembly.dR``."""
    t0 = time.perf_counter()
    mb = model.mb
    inputs = _inputs(state, inputs)
    kin = kinematics(mb, ws.data, state.q)
    Vv = absolute_difference(dyn.kin_n, kin, mb) / dyn.h if dyn is not None else None
    ctx = Context(kin, mb, load, inputs, ws.fe_executor, Vv)
    D = difference_jacobian(dyn.kin_n, kin, mb) if (dyn is not None and tangent) else None
    evs = [evaluate_block(model, ctx, blk, state.u[i], tangent, dyn, i, derivatives)
           for i, blk in enumerate(model.blocks)]
    n = model.n_rigid
    R = np.zeros(n)
    energy = sum(e.energy for e in evs)
    dR = {}
    for blk, ev in zip(model.blocks, evs):
        idx = _rigid_index(model, blk)
        R[idx] += ev.R_r
    K = np.zeros((n, n)) if tangent else None
    for el in model.body_elements + applied_load_elements(mb, load):
        r = el.evaluate(ctx, tangent)
        R += r.W
        energy += r.energy
        if tangent and r.Kbb is not None:
            K += r.Kbb
        if tangent and r.Cbb is not None and D is not None:
            K += r.Cbb @ D / dyn.h                     # V = Δ(pose)/h: ∂V/∂δ = D/h
        for name in derivatives:
            if name in r.d_inputs and r.d_inputs[name][1] is not None:
                dW = r.d_inputs[name][1]
                dR.setdefault(name, [np.zeros((n, dW.shape[-1])), None])[0] += dW
    for name in derivatives:
        cols = [ev.dR[name] for ev in evs if name in ev.dR]
        if not cols and name not in dR:
            continue
        m = (cols[0][0] if cols[0][0] is not None else cols[0][1]).shape[-1] if cols else dR[name][0].shape[-1]
        entry = dR.setdefault(name, [np.zeros((n, m)), None])
        per_block = []
        for blk, ev in zip(model.blocks, evs):
            dRf, dRr = ev.dR.get(name, (None, None))
            if dRr is not None:
                entry[0][_rigid_index(model, blk)] += dRr
            per_block.append(np.zeros((3 * blk.n_free, m)) if dRf is None else dRf)
        entry[1] = per_block
    for name, entry in dR.items():
        if entry[1] is None:
            entry[1] = [np.zeros((3 * blk.n_free, entry[0].shape[-1])) for blk in model.blocks]
        dR[name] = tuple(entry)
    if dyn is not None:
        R -= dyn.M @ (Vv - dyn.V_n) / dyn.h + dyn.C @ Vv
        if tangent:
            # exact: ∂V/∂δ = D/h with D the derivative of the SE(3) log of the step's rotation
            K += (dyn.M / dyn.h ** 2 + dyn.C / dyn.h) @ D
    ws.stats["assemblies"] += 1
    ws.stats["tangent_s" if tangent else "residual_s"] += time.perf_counter() - t0
    return Assembly(kin, evs, R, K, float(energy), dR)


def _rigid_index(model: SpineModel, blk) -> np.ndarray:
    mb = model.mb
    if not blk.bodies:
        return np.zeros(0, np.int64)
    return np.concatenate([np.arange(6 * mb.dof_of_body[b], 6 * mb.dof_of_body[b] + 6) for b in blk.bodies])


@dataclass
class Factors:
    lus: list                  # per block: SuperLU object, or the workspace's SymmetricSolver (CHOLMOD), or None
    Z: list
    Krf: list
    rigid_lu: tuple
    tokens: list = field(default_factory=list)   # per block: the solver's factorisation count when made (CHOLMOD)

    def check(self, k: int):
        """A workspace solver is refactorised in place: these factors are stale once that happened."""
        if self.tokens and self.tokens[k] is not None and self.lus[k].stats["factorisations"] != self.tokens[k]:
            raise RuntimeError(f"factors of block {k} were replaced by a later factorisation of the same workspace")


def factorise_block(K: sp.spmatrix):
    """Sparse LU of one block's free-free tangent. K_ff is structurally symmetric (and symmetric
    except for the follower-load part): SuperLU in symmetric mode with a minimum-degree ordering on
    the pattern of Kᵀ+K and a diagonal-preferring pivot threshold keeps about half the fill of the
    default COLAMD ordering and factorises ~4× faster (measured in sim.benchmarks.passive); off-diagonal pivots
    are still taken when a diagonal entry is below 0.1 of its column maximum."""
    return spla.splu(K.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1,
                     options={"SymmetricMode": True})


def _condense_block(ev: BlockEval, solver: SymmetricSolver | None = None):
    """Factorise K_ff (SuperLU if ``solver`` is None, else refactorise the workspace solver in place)
    and form Z = K_ff⁻¹ K_fr and the Schur complement S = K_rr − K_rf Z."""
    lu = factorise_block(ev.Kff) if solver is None else solver.factorise(ev.Kff)
    Z = lu.solve(ev.Kfr) if ev.Kfr.shape[1] else np.zeros((ev.Kff.shape[0], 0))
    return lu, Z, ev.Krr - ev.Krf @ Z


def resolve_backend(ws: Workspace, requested: str) -> str:
    """The back end a workspace uses for ``requested`` (decided once per workspace and request):
    CHOLMOD falls back to SuperLU, with a warning, when cvxopt (which bundles it) is not installed."""
    if ws.backend is not None and ws.backend[0] == requested:
        return ws.backend[1]
    if requested not in FACTORISATIONS:
        raise ValueError(f"factorisation must be one of {FACTORISATIONS}, got {requested!r}")
    used = requested
    if requested == "cholmod" and availability()["cholmod"]:
        log.warning("factorisation 'cholmod' unavailable (%s): using SuperLU", availability()["cholmod"])
        used = "superlu"
    ws.backend = (requested, used)
    return used


def factorise(model: SpineModel, ws: Workspace, asm: Assembly, backend: str = SolverOptions.factorisation) -> Factors:
    """Per-block factors, Schur complements and the LU of the condensed rigid system.

    ``backend`` "superlu": a new SciPy SuperLU factor per block (no state); "cholmod": the block's
    :class:`~sim.solver.sparse.SymmetricSolver` in ``ws.solvers`` is refactorised in place (symbolic
    analysis once per pattern), so earlier :class:`Factors` of this workspace become stale (checked
    by :meth:`Factors.check` in the solves).

    Serial on purpose: SuperLU releases the GIL, and factorising the five discs in two threads took
    0.41 s instead of 0.67 s, but scipy 1.17's ``splu`` called from worker threads never returns the
    factor memory (+120 MB per call, measured; 14 GB after six static solves). Parallelism comes
    from independent load cases in processes (sim.studies.rom ``workers``)."""
    t0 = time.perf_counter()
    used = resolve_backend(ws, backend)
    n = model.n_rigid
    A = asm.K_ext.copy()
    lus, Zs, Krfs, tokens = [], [], [], []
    for k, (blk, ev) in enumerate(zip(model.blocks, asm.blocks)):
        idx = _rigid_index(model, blk)
        S_k = None
        if blk.n_free and used == "cholmod":
            S_k = ws.solvers.get(k)
            if S_k is None:
                S_k = ws.solvers[k] = SymmetricSolver(ev.Kff, "cholmod")
        lu, Z, S = _condense_block(ev, S_k) if blk.n_free else (None, None, ev.Krr)
        lus.append(lu)
        Zs.append(Z)
        Krfs.append(ev.Krf)
        tokens.append(S_k.stats["factorisations"] if S_k is not None else None)
        if idx.size:
            A[np.ix_(idx, idx)] += S
    ws.stats["factorisations"] += 1
    ws.stats["factorisation_s"] += time.perf_counter() - t0
    return Factors(lus, Zs, Krfs, sla.lu_factor(A) if n else None, tokens)


def solve_condensed(model: SpineModel, ws: Workspace, fac: Factors, R_r: np.ndarray, R_f: list):
    """Solve K (δ_r, δu) = (R_r, R_f) by condensation; R_r (6n,) or (6n, m), R_f one (3n_f,) or
    (3n_f, m) array per block. Returns (δ_r, [δu per block, shaped (n_f, 3) or (3n_f, m)])."""
    t0 = time.perf_counter()
    r = np.array(R_r, float, copy=True)
    matrix = r.ndim == 2
    ys = []
    for k, blk in enumerate(model.blocks):
        if blk.n_free:
            fac.check(k)
            y = fac.lus[k].solve(np.asarray(R_f[k], float))
            ys.append(y)
            if blk.bodies:
                r[_rigid_index(model, blk)] -= fac.Krf[k] @ y
        else:
            ys.append(None)
    dr = sla.lu_solve(fac.rigid_lu, r) if r.size else r
    du = []
    for k, blk in enumerate(model.blocks):
        if blk.n_free:
            d = ys[k]
            if blk.bodies:
                d = d - fac.Z[k] @ dr[_rigid_index(model, blk)]
            du.append(d if matrix else d.reshape(-1, 3))
        else:
            du.append(np.zeros((0,) + ((r.shape[1],) if matrix else (3,))))
    ws.stats["solves"] += 1
    ws.stats["solve_s"] += time.perf_counter() - t0
    return dr, du


def solve_rigid(fac: Factors, B: np.ndarray) -> np.ndarray:
    """A⁻¹ B with A the condensed rigid system (Schur complement of all blocks + rigid-only terms):
    the exact rigid part of the solution for right-hand sides with zero free-node rows; B (6n,) or
    (6n, m). The free-node part is then −Z_k δ_r per block (:func:`free_response`)."""
    return sla.lu_solve(fac.rigid_lu, np.asarray(B, float))


def free_response(model: SpineModel, fac: Factors, dr: np.ndarray) -> list:
    """Free-node solution −Z_k δ_r of a rigid-only right-hand side, per block."""
    return [(-fac.Z[k] @ dr[_rigid_index(model, blk)]) if blk.n_free and blk.bodies else
            np.zeros((3 * blk.n_free,) + dr.shape[1:]) for k, blk in enumerate(model.blocks)]


def apply(model: SpineModel, state: State, kin: Kinematics, dr, du, alpha=1.0) -> State:
    """Apply an increment; returns the new state. Rigid bodies: exactly on SE(3). Free nodes of a
    block: the block's *carrier* motion (mean of the increments of the bodies the block is attached
    to, as a twist about the block centroid) is applied as a finite rotation, the rest linearly.
    Same first-order increment, but a rigid motion of the block is reproduced exactly, so large
    rotations do not create spurious strains between the attached (rotated) and the free
    (translated) nodes."""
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
                do += db[:3] + np.cross(db[3:], c - kin.p_WB[mb.carrier[b]])
                dth += db[3:]
        do /= len(att_bodies)
        dth /= len(att_bodies)
        r = x - c
        lin = do + np.cross(dth, r)
        u.append(c + do + r @ pin.exp3(dth).T + (alpha * d - lin))
    return state.replace(q=q, u=tuple(u))


@dataclass
class NewtonInfo:
    converged: bool
    iterations: int
    history: list
    refactorisations: int
    message: str = ""
    assembly: "Assembly | None" = None     # the assembly of the returned state (converged or not)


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


def _line_search(model, ws: Workspace, state: State, asm: Assembly, dr, du, load, inputs, opts: SolverOptions, dyn):
    """Step length along a Newton direction by a safeguarded root search of the virtual work
    G(α) = δᵀR(x + αδ), which for the conservative part is −dE/dα (E the total potential).

    The first trial is the (trust-region limited) full step; it is taken unless it overshoots,
    G(α) < −overshoot·G(0) — what happens when the linearisation has not seen a constraint that the
    step activates (a facet contact, a slack fibre or ligament becoming taut). Then the root of G is
    bracketed in [0, α] and located by the Illinois variant of regula falsi until
    |G| ≤ overshoot·G(0); trial states with inverted elements or non-finite forces shrink the bracket
    from above. If the budget runs out, the largest α known not to overshoot is taken (else the
    smallest tried). Returns (assembly at the accepted state, α, message, accepted state); the
    accepted state is ``state`` itself if nothing was accepted (assembly None)."""
    G0 = _work(asm, dr, du)
    a = _limit(dr, du, opts)
    lo, Glo, cfg_lo = 0.0, G0, None
    hi, Ghi = None, None
    side = 0
    msg = ""
    tried = None
    for k in range(max(opts.line_search, 1)):
        trial_state = apply(model, state, asm.kin, dr, du, a)
        try:
            trial = assemble(model, ws, trial_state, load, inputs, tangent=False, dyn=dyn)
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
                tried = (a, trial, trial_state)
            if G0 <= 0 or (k == 0 and G >= -opts.overshoot * G0) or abs(G) <= opts.overshoot * G0:
                return trial, a, "", trial_state
            if G > 0:                                   # short of the root
                lo, Glo, cfg_lo = a, G, (trial, trial_state)
                if side == +1 and Ghi is not None:
                    Ghi *= 0.5
                side = +1
            else:                                       # beyond it
                hi, Ghi = a, G
                if side == -1:
                    Glo *= 0.5
                side = -1
        if Ghi is None:
            a = 0.5 * (lo + hi)
        else:
            a = lo + (hi - lo) * Glo / (Glo - Ghi)
            a = float(np.clip(a, lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo)))
    if cfg_lo is not None:
        return cfg_lo[0], lo, "", cfg_lo[1]
    if tried is not None:
        return tried[1], tried[0], "", tried[2]
    return None, 0.0, msg, state


def _refactorise(opts: SolverOptions, ratio: float, norm: float, budget: int) -> bool:
    """The modified-Newton rule: refactorise (fresh tangent) before the next iteration, given the
    contraction ``ratio`` = |R_k|/|R_{k-1}| of the last iteration with the current factors, the
    residual ``norm`` and the iterations left (``budget``, this one included).

    * ``"ratio"``: whenever the residual fell by less than ``refactor_ratio``.
    * ``"projected"``: as ``"ratio"``, but a ratio between ``refactor_ratio`` and 0.5 (the residual at
      least halves) keeps the factors too if the linear rate projects convergence,
      n = log(tol/|R|)/log(ratio) more iterations, within the budget and within ``refactor_cost``
      iterations (what a tangent assembly + factorisation costs, in residual-only iterations).
      ``refactor_ratio`` = 0 is full Newton under both rules.

    The tolerance is unchanged: only which iterations use a fresh tangent differs.
    """
    if opts.refactor_rule not in REFACTOR_RULES:
        raise ValueError(f"refactor_rule must be one of {REFACTOR_RULES}, got {opts.refactor_rule!r}")
    if ratio <= opts.refactor_ratio:
        return False
    if opts.refactor_rule == "ratio" or opts.refactor_ratio <= 0:
        return True
    if ratio > 0.5:
        return True
    n = np.log(opts.tol_force_N / norm) / np.log(ratio)
    return bool(n > min(budget, opts.refactor_cost))


def newton(model, ws: Workspace, state: State, load: LoadCase, inputs: StepInputs, opts: SolverOptions,
           dyn=None, reuse: bool = False) -> tuple[State, NewtonInfo]:
    """(Modified) Newton iterations with a step limiter and a root-bracketing line search on the
    virtual work G(α) = δᵀR(x + αδ) (see :func:`_line_search`). Returns the last iterate (converged
    or not) with the load factor and time of ``inputs``, and the iteration record."""
    hist, nref = [], 0
    state = state.replace(load_factor=float(inputs.load_factor), time=float(inputs.time))
    fac = ws.factors if reuse else None
    try:
        asm = assemble(model, ws, state, load, inputs, tangent=fac is None, dyn=dyn)
    except InvertedElementError as exc:
        return state, NewtonInfo(False, 0, hist, 0, str(exc))
    norm = asm.norm()
    hist.append(norm)
    if not np.isfinite(norm):
        return state, NewtonInfo(False, 0, hist, 0, "non-finite residual")
    ratio = 0.0 if fac is not None else 1.0
    for it in range(1, opts.max_iterations + 1):
        if norm < opts.tol_force_N:
            if fac is not None:
                ws.factors = fac
            return state, NewtonInfo(True, it - 1, hist, nref, assembly=asm)
        if fac is None or _refactorise(opts, ratio, norm, opts.max_iterations - it + 1):
            if asm.K_ext is None:                      # residual-only assembly: add the tangent
                asm = assemble(model, ws, state, load, inputs, tangent=True, dyn=dyn)
            fac = factorise(model, ws, asm, opts.factorisation)
            nref += 1
        dr, du = solve_condensed(model, ws, fac, asm.R_r, [ev.R_f for ev in asm.blocks])
        accepted, alpha, msg, new_state = _line_search(model, ws, state, asm, dr, du, load, inputs, opts, dyn)
        if accepted is None:
            ws.factors = None
            return state, NewtonInfo(False, it, hist, nref, msg or "line search failed")
        asm, state = accepted, new_state
        new = asm.norm()
        if not np.isfinite(new):
            return state, NewtonInfo(False, it, hist, nref, "non-finite residual")
        ratio = new / max(norm, 1e-300)
        log.debug("λ=%.4f it %d: |R| %.3e -> %.3e (α=%.3f, refactorisations %d)", inputs.load_factor, it, norm,
                  new, alpha, nref)
        norm = new
        hist.append(norm)
    ws.factors = fac
    return state, NewtonInfo(norm < opts.tol_force_N, opts.max_iterations, hist, nref, "max iterations", asm)


@dataclass
class StaticResult:
    converged: bool
    lam: float
    steps: int
    iterations: int
    history: list
    seconds: float
    message: str = ""


def solve_static(model: SpineModel, ws: Workspace, state: State, load: LoadCase,
                 opts: SolverOptions = SolverOptions(), lam_start: float | None = None, lam_end: float = 1.0,
                 raise_on_failure: bool = True, progress=None,
                 inputs: StepInputs | None = None) -> tuple[State, StaticResult]:
    """Load stepping λ: lam_start → lam_end with automatic cut-back; returns the last converged
    state (at λ = lam_end when converged) and the record. ``inputs``: the other per-call inputs
    held during the solve (excitations, path geometry; default none)."""
    base = inputs if inputs is not None else StepInputs()
    t0 = time.perf_counter()
    lam = state.load_factor if lam_start is None else lam_start
    state = state.replace(load_factor=float(lam))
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
        saved = state
        start = _predict(model, ws, state, load, target, base) if opts.predictor else None
        inputs = dataclasses.replace(base, load_factor=target, time=state.time, h=0.0)
        # the factors left by the previous converged step belong to (nearly) this configuration: the
        # first iteration of the next step reuses them (modified Newton refactorises if it is slow)
        new, info = newton(model, ws, start or state, load, inputs, opts, reuse=ws.factors is not None)
        if not info.converged and start is not None:
            ws.factors = None
            new, info2 = newton(model, ws, saved, load, inputs, opts, reuse=False)
            info2.iterations += info.iterations
            info = info2
        iters += info.iterations
        hist.append({"lam": target, "history": info.history, "converged": info.converged})
        if info.converged:
            ws.prev = (load.name, lam, saved.q, saved.u)
            lam = target
            state = new.replace(load_factor=float(lam))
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
            state = saved
            ws.factors = None                          # they belong to the abandoned iterate
            last_msg = info.message
            dl *= 0.5
            log.info("load step to λ=%.4f failed (%s); cutting back to Δλ=%.4g", target, info.message, dl)
            if abs(dl) < opts.min_step:
                msg = f"static solve failed at λ={lam:.4f}: {last_msg}; residual history {info.history[-5:]}"
                if raise_on_failure:
                    raise ConvergenceError(msg)
                return state, StaticResult(False, lam, steps, iters, hist, time.perf_counter() - t0, msg)
    return state, StaticResult(True, lam, steps, iters, hist, time.perf_counter() - t0)


def _predict(model: SpineModel, ws: Workspace, state: State, load: LoadCase, target: float,
             base: StepInputs = StepInputs()) -> State | None:
    """Secant predictor: extrapolate the last converged increment (same load case) to λ = target."""
    if ws.prev is None or ws.prev[0] != load.name:
        return None
    _, lam0, q0, u0 = ws.prev
    lam1 = state.load_factor
    if abs(lam1 - lam0) < 1e-12 or (target - lam1) * (lam1 - lam0) <= 0:
        return None
    ratio = (target - lam1) / (lam1 - lam0)
    mb = model.mb
    kin1 = kinematics(mb, ws.data, state.q)
    kin0 = kinematics(mb, ws.data, q0, jacobian=False)
    d = absolute_difference(kin0, kin1, mb)
    pred = state.replace(q=apply_increment(mb, kin1, d, ratio),
                         u=tuple(a + ratio * (a - b) for a, b in zip(state.u, u0)))
    try:
        assemble(model, ws, pred, load, dataclasses.replace(base, load_factor=target, h=0.0), tangent=False)
    except InvertedElementError:
        return None
    return pred


@dataclass
class StepInfo:
    converged: bool
    iterations: int
    history: list
    refactorisations: int
    seconds: float
    substeps: int = 1
    assembly: "Assembly | None" = None     # residual (and tangent) of the end state, with the step's dynamics


def _dyn_context(model: SpineModel, ws: Workspace, state: State, h: float, opts: SolverOptions) -> DynContext:
    mb = model.mb
    kin_n = kinematics(mb, ws.data, state.q)
    return DynContext(h, kin_n, state.u, state.V, state.udot, absolute_mass_matrix(mb, ws.data, kin_n),
                      rigid_damping(mb), opts.alpha_rayleigh)


def _advance(model: SpineModel, ws: Workspace, state: State, new: State, dyn: DynContext) -> State:
    kin = kinematics(model.mb, ws.data, new.q, jacobian=False)
    return new.replace(V=absolute_difference(dyn.kin_n, kin, model.mb) / dyn.h,
                       udot=tuple((u - un) / dyn.h for u, un in zip(new.u, dyn.u_n)))


def implicit_step(model: SpineModel, ws: Workspace, state: State, load: LoadCase, inputs: StepInputs,
                  opts: SolverOptions = SolverOptions(), max_iterations: int = 4,
                  max_cutbacks: int = 3, start: State | None = None) -> tuple[State, StepInfo]:
    """One backward-Euler step of length ``inputs.h`` to the load factor ``inputs.load_factor``
    (lumped FE masses with Rayleigh α, rigid masses from Pinocchio crba, body-table damping), solved
    by (modified) Newton reusing the previous factors. Returns a NEW state at t + h. If Newton does
    not converge within ``max_iterations``, the step is cut back (two half steps, λ interpolated
    linearly, recursively up to ``max_cutbacks`` times); if that fails too, :class:`StepFailed` is
    raised and nothing is advanced (``state`` is immutable; the workspace factors are dropped).
    ``start``: the Newton start of the (first) step in place of the constant-velocity predictor (e.g.
    :func:`response_start`); the plain start x_n is still tried if it fails."""
    t0 = time.perf_counter()
    h = float(inputs.h)
    if not h > 0:
        raise ValueError(f"implicit_step needs a time step h > 0, got {h}")
    new, info = _step(model, ws, state, load, inputs, opts, max_iterations, max_cutbacks, start)
    info.seconds = time.perf_counter() - t0
    return new, info


def _step_predictor(model: SpineModel, ws: Workspace, state: State, load: LoadCase, inputs: StepInputs,
                    dyn: DynContext) -> State | None:
    """Constant-velocity predictor of a backward-Euler step: x_n + h v_n (rigid bodies exactly on
    SE(3), the inverse of the velocity definition V = log-difference / h; free nodes u_n + h u̇_n).
    None at rest (the predictor is x_n itself)."""
    if not (np.any(state.V) or any(np.any(v) for v in state.udot)):
        return None
    h = dyn.h
    q = apply_increment(model.mb, dyn.kin_n, state.V, h) if state.V.size else state.q.copy()
    return state.replace(q=q, u=tuple(u + h * v for u, v in zip(state.u, state.udot)),
                         load_factor=float(inputs.load_factor), time=float(inputs.time))


def _step(model, ws, state, load, inputs, opts, max_iterations, cutbacks, start=None):
    h = float(inputs.h)
    dyn = _dyn_context(model, ws, state, h, opts)
    o = dataclasses.replace(opts, max_iterations=max_iterations)
    end = dataclasses.replace(inputs, time=state.time + h, h=h)
    if start is None and opts.step_predictor:
        start = _step_predictor(model, ws, state, load, end, dyn)
    new, info = newton(model, ws, start or state, load, end, o, dyn=dyn, reuse=ws.factors is not None)
    if not info.converged and start is not None:       # the plain start x_n, as without the predictor
        new, info2 = newton(model, ws, state, load, end, o, dyn=dyn, reuse=ws.factors is not None)
        info2.iterations += info.iterations
        info2.refactorisations += info.refactorisations
        info2.history = info.history + info2.history
        info = info2
    if info.converged:
        return _advance(model, ws, state, new, dyn), StepInfo(True, info.iterations, info.history,
                                                                info.refactorisations, 0.0, assembly=info.assembly)
    ws.factors = None
    if cutbacks <= 0:
        raise StepFailed(f"implicit step t={state.time:.6g} s, h={h:.3g} s did not converge: {info.message}; "
                         f"residual history {info.history[-5:]}", info.history)
    log.info("implicit step t=%.6g s, h=%.3g s did not converge (%s); two half steps", state.time, h, info.message)
    mid = 0.5 * (state.load_factor + inputs.load_factor)
    half = dataclasses.replace(inputs, h=0.5 * h, load_factor=mid)
    s1, i1 = _step(model, ws, state, load, half, opts, max_iterations, cutbacks - 1)
    s2, i2 = _step(model, ws, s1, load, dataclasses.replace(half, load_factor=inputs.load_factor), opts,
                   max_iterations, cutbacks - 1)
    return s2, StepInfo(True, info.iterations + i1.iterations + i2.iterations, info.history + i1.history + i2.history,
                        info.refactorisations + i1.refactorisations + i2.refactorisations, 0.0,
                        i1.substeps + i2.substeps, i2.assembly)


RESPONSE_FACTORS = ("fresh", "reuse")
RESPONSE_SOLVES = ("converged", "linear")


@dataclass
class ExcitationResponse:
    state: State              # the state after the implicit step with the given excitations
    v0: np.ndarray            # (6n,) rigid velocities V_{n+1} [m/s, rad/s]
    H: np.ndarray             # (6n, m) ∂V_{n+1}/∂e
    info: StepInfo
    dx_r: np.ndarray | None = None   # (6n, m) ∂δ_r/∂e: rigid increments (world axes, at the body origins) per excitation
    excitations: np.ndarray | None = None   # the excitations of ``state`` (the linearisation point)
    fresh_factors: bool = True       # False: H from the factors the step's Newton iterations left (modified Newton)


def _excitation_increments(model: SpineModel, ws: Workspace, fac: Factors, asm: Assembly, m: int) -> np.ndarray:
    """∂δ_r/∂e (6n, m): K⁻¹ ∂R/∂e through the condensed system with the factors ``fac`` (rigid rows only when
    the excitations act on bodies alone, e.g. muscles: the condensed rigid system is then exact)."""
    if "excitations" not in asm.dR:
        return np.zeros((model.n_rigid, m))
    dRr, dRf = asm.dR["excitations"]
    if any(np.any(x) for x in dRf):
        return solve_condensed(model, ws, fac, dRr, dRf)[0]
    return solve_rigid(fac, dRr)


def excitation_response(model: SpineModel, ws: Workspace, state: State, load: LoadCase, inputs: StepInputs,
                        opts: SolverOptions = SolverOptions(), max_iterations: int = 8,
                        factors: str = "fresh", solve: str = "converged") -> ExcitationResponse:
    """Velocities after the next implicit step and their sensitivity to the excitations.

    Solves the step at ``inputs.excitations`` (no cut-back: the linearisation must belong to one
    step of length h), then linearises its residual at the converged point: K dx = ∂R/∂e de, solved
    with the matrix right-hand side ∂R/∂e through the condensed system (rigid and free rows), and
    dV = D dx_r / h with D the derivative of the absolute pose difference (exact SE(3) log).

    ``factors``: "fresh" factorises the tangent at the converged point (exact H); "reuse" solves with the
    factors the step's (modified) Newton iterations used, when there are any — the tangent of an earlier
    iterate of the same step size, as ArtiSynth's TrackingController takes H from the integrator's current
    solve matrix; H is then approximate and one factorisation per step is saved.

    ``solve``: "converged" solves the step at ``inputs.excitations`` to the tolerance; "linear" takes one
    Newton iteration from the step predictor instead (:func:`linear_response`): v0 and H are then those of
    the linearised step, as in ArtiSynth, whose integrator solves one linear system per step."""
    if factors not in RESPONSE_FACTORS:
        raise ValueError(f"excitation_response: factors = {factors!r}, expected one of {RESPONSE_FACTORS}")
    if solve not in RESPONSE_SOLVES:
        raise ValueError(f"excitation_response: solve = {solve!r}, expected one of {RESPONSE_SOLVES}")
    if solve == "linear":
        return linear_response(model, ws, state, load, inputs, opts, factors)
    t0 = time.perf_counter()
    h = float(inputs.h)
    new, info = _step(model, ws, state, load, inputs, opts, max_iterations, 0)
    dyn = _dyn_context(model, ws, state, h, opts)
    end = dataclasses.replace(inputs, time=state.time + h, h=h)
    fresh = factors == "fresh" or ws.factors is None
    asm = assemble(model, ws, new, load, end, tangent=fresh, dyn=dyn, derivatives=("excitations",))
    if fresh:
        ws.factors = factorise(model, ws, asm, opts.factorisation)
    fac = ws.factors
    dxr = _excitation_increments(model, ws, fac, asm, inputs.n_excitations)
    kin1 = kinematics(model.mb, ws.data, new.q, jacobian=False)
    D = difference_jacobian(dyn.kin_n, kin1, model.mb)
    info.seconds = time.perf_counter() - t0
    return ExcitationResponse(new, new.V.copy(), D @ dxr / h, info, dxr,
                              np.asarray(inputs.excitations, float).copy(), fresh)


def linear_response(model: SpineModel, ws: Workspace, state: State, load: LoadCase, inputs: StepInputs,
                    opts: SolverOptions = SolverOptions(), factors: str = "reuse") -> ExcitationResponse:
    """The excitation response of the linearised backward-Euler step: one Newton iteration (full step, no line
    search) from the step predictor x_p (x_n + h v_n, or x_n at rest) at ``inputs.excitations``:
    x_lin = x_p + K⁻¹ R(x_p), and ∂x/∂e = K⁻¹ ∂R/∂e evaluated at x_p; v0 and H are the velocities of x_lin and
    their sensitivity. K: the workspace factors (``factors`` "reuse", when there are any) or the tangent at x_p.
    The returned state is the linear point, not a converged step (``info.converged`` is False)."""
    if factors not in RESPONSE_FACTORS:
        raise ValueError(f"linear_response: factors = {factors!r}, expected one of {RESPONSE_FACTORS}")
    t0 = time.perf_counter()
    h = float(inputs.h)
    dyn = _dyn_context(model, ws, state, h, opts)
    end = dataclasses.replace(inputs, time=state.time + h, h=h)
    start = (_step_predictor(model, ws, state, load, end, dyn) if opts.step_predictor else None) or state
    start = start.replace(load_factor=float(end.load_factor), time=float(end.time))
    fresh = factors == "fresh" or ws.factors is None
    try:
        asm = assemble(model, ws, start, load, end, tangent=fresh, dyn=dyn, derivatives=("excitations",))
    except InvertedElementError as exc:      # the predictor turned an element inside out: a failed step, as in newton
        raise StepFailed(f"linear excitation response t={state.time:.6g} s: {exc} at the predictor", []) from None
    if not np.isfinite(asm.norm()):
        raise StepFailed(f"linear excitation response t={state.time:.6g} s: non-finite residual at the predictor",
                         [asm.norm()])
    if fresh:
        ws.factors = factorise(model, ws, asm, opts.factorisation)
    fac = ws.factors
    dr, du = solve_condensed(model, ws, fac, asm.R_r, [ev.R_f for ev in asm.blocks])
    lin = apply(model, start, asm.kin, dr, du)
    dxr = _excitation_increments(model, ws, fac, asm, inputs.n_excitations)
    kin1 = kinematics(model.mb, ws.data, lin.q, jacobian=False)
    lin = lin.replace(V=absolute_difference(dyn.kin_n, kin1, model.mb) / h)
    D = difference_jacobian(dyn.kin_n, kin1, model.mb)
    info = StepInfo(False, 1, [asm.norm()], int(fresh), time.perf_counter() - t0)
    return ExcitationResponse(lin, lin.V.copy(), D @ dxr / h, info, dxr, np.asarray(inputs.excitations, float).copy(),
                              fresh)


def response_start(model: SpineModel, ws: Workspace, resp: ExcitationResponse, excitations: np.ndarray) -> State:
    """First-order prediction of the step's end state at other excitations: the response state moved by
    ∂x/∂e (e − e_ref) (rigid part exactly on SE(3), free nodes by −Z δ_r when the factors are at hand, else
    carried rigidly with their block). A Newton start, not a solution."""
    de = np.asarray(excitations, float) - resp.excitations
    if resp.dx_r is None or not np.any(de):
        return resp.state
    dr = resp.dx_r @ de
    kin = kinematics(model.mb, ws.data, resp.state.q, jacobian=False)
    du = ([d.reshape(-1, 3) for d in free_response(model, ws.factors, dr)] if ws.factors is not None else
          [np.zeros((blk.n_free, 3)) for blk in model.blocks])
    return apply(model, resp.state, kin, dr, du)


def tangent_product(model: SpineModel, asm: Assembly, dr: np.ndarray, du: list):
    """K·(δ_r, δu) from an assembled tangent (for verification): returns (rigid part, [free parts])."""
    out_r = asm.K_ext @ dr
    out_f = []
    for blk, ev, d in zip(model.blocks, asm.blocks, du):
        idx = _rigid_index(model, blk)
        dri = dr[idx]
        if blk.n_free:
            out_f.append(ev.Kff @ np.ravel(d) + ev.Kfr @ dri)
            out_r[idx] += ev.Krf @ np.ravel(d)
        else:
            out_f.append(np.zeros(0))
        out_r[idx] += ev.Krr @ dri
    return out_r, out_f


def reference_state(model: SpineModel, ws: Workspace, opts: SolverOptions = SolverOptions()
                    ) -> tuple[State, StaticResult]:
    """The reference (settled) state: equilibrium under gravity and ligament pre-tension, zero external load,
    starting from the stress-free file geometry."""
    return solve_static(model, ws, initial_state(model), LoadCase(), opts, lam_start=0.0, lam_end=0.0)
