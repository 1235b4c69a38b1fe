"""Optimised follower-load path: guide particles through which the follower load alone barely rotates the segments.

In vitro a follower load is applied by a cable through guides fixed to each vertebra; the guides
are placed so that the preload alone produces minimal segmental rotation, i.e. the path passes
close to the segments' centres of rotation (Patwardhan et al. 1999, Spine 24:1003-1009; the
"optimised" path, changes of posture < 1 deg up to 1200 N). The LSSBase.java particles
(``sim.model.spine.FOLLOWER_POINTS_MM``) were not placed that way: 500 N alone extends L1-S1 of the
model by about 3.4 deg.

**Method.** Unknowns: the sagittal (world x) shift Δx_v [mm] of the guide particle of each vertebra
L1...S1 (both sides alike; y and z kept). Objective, deterministic:

    J(Δx) = Σ_F Σ_levels θ_F,level(Δx)² [deg²] + w Σ_v Δx_v² [mm²],   |Δx_v| ≤ bound

θ_F,level = intersegmental flexion (+) / extension (−) (Cardan y-x'-z'' of sim.model.outputs) from
the reference state under the follower load F alone (``forces_N``, default 500 N and 1200 N). (Adding
the L1-S1 posture change as a further residual was tried: the sums at 500 N and 1200 N can only be
balanced by large alternating shifts, the Gauss-Newton step ran to the ±10 mm bounds and reduced J by
6 % only; the segmental objective is the one of the in vitro method.) The
small Tikhonov term w (default 1e-4 deg²/mm²) only picks the smallest shifts among near-equal
optima. Bounded Gauss-Newton: at the equilibrium of each F the exact sensitivity of the rigid
unknowns is dq/dΔx = K⁻¹ ∂R/∂Δx (implicit function theorem; K the condensed tangent of
sim.solver.newton, ∂R/∂Δx by central differences of the residual of the follower block), so
dθ/dΔx ≈ y_level · (dθ_upper − dθ_lower) (y_level: the sagittal axis of the level frame; L1-S1: the
L1 frame on S1); the step
solves the linearised bounded least-squares problem (scipy lsq_linear), is halved while J does not
decrease (up to 4 times), and the iteration stops when the step is below ``tol_step_mm``, when no
halved step decreases J (the facet contact makes J non-smooth at the scale of the SDF grid), or
after ``max_iterations``. Every objective value comes from a converged nonlinear solve (warm-started from
the previous equilibrium; the final shifts are evaluated again on a freshly built model, ramped from
the reference state). Material parameters are untouched.

Tables (``path_table``, ``rotation_table``): guide particles before / after per vertebra; rotation per
level and L1-S1 under each force for the LSSBase.java and the optimised path.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.optimize import lsq_linear

from preprocessing.core.errors import LSSInputError
from sim.bodies.multibody import kinematics
from sim.forces.elements import StepInputs
from sim.forces.loads import LoadCase
from sim.model.outputs import relative_rotations, segment_frames
from sim.model.spine import (FOLLOWER_POINTS_MM, LEVEL_BODIES, LEVELS, SPINE_CONFIG_KEYS, VERTEBRAE, SpineOptions,
                             build_spine_model, follower_points_mm, with_follower_shift)
from sim.solver.newton import CONFIG_KEYS as SOLVER_CONFIG_KEYS
from sim.solver.newton import (SolverOptions, State, assemble, factorise, new_workspace, reference_state,
                               solve_rigid, solve_static)

log = logging.getLogger(__name__)

#: the ``passive:`` keys the optimisation depends on (rule passive_follower_path passes and reruns on these only):
#: the model, the static solver and the path settings, not the ROM cases or moments
FOLLOWER_CONFIG_KEYS = SPINE_CONFIG_KEYS + SOLVER_CONFIG_KEYS + (
    "follower_path_forces_N", "follower_path_bound_mm", "follower_path_regularisation_deg2_per_mm2")

PATH_COLUMNS = ("vertebra", "x_lssbase_mm", "y_mm", "z_mm", "shift_mm", "x_optimised_mm")
ROTATION_COLUMNS = ("path", "follower_N", "level", "flexion_deg", "lateral_bending_deg", "axial_rotation_deg",
                    "converged")


@dataclass(frozen=True)
class PathOptimisation:
    """Settings of the optimisation (units in the names)."""

    forces_N: tuple = (500.0, 1200.0)          # follower loads alone whose segmental rotations are minimised
    bound_mm: float = 10.0                     # |Δx| of every guide particle
    regularisation_deg2_per_mm2: float = 1.0e-4
    fd_step_mm: float = 0.5                    # central difference of the follower residual
    max_iterations: int = 8
    tol_step_mm: float = 0.02
    vertebrae: tuple = VERTEBRAE               # guide particles that move (L1 ... S1)
    levels: tuple = LEVELS                     # the model (L1-S1; a shorter range for tests)


@dataclass(frozen=True)
class PathResult:
    shift_mm: tuple                            # ((vertebra, Δx [mm]), ...)
    objective_before: float                    # J at Δx = 0 [deg²]
    objective_after: float
    rotations: dict                            # (path, F) -> {level: (flexion, lb, ar) [deg]} incl. L1-S1
    converged: dict                            # (path, F) -> bool
    history: tuple                             # per iteration: shifts, objective, step, halvings
    seconds: float


# ------------------------------------------------------------------------------------- helpers
def _solve(model, ref: State, force_N: float, opts: SolverOptions, warm: State | None):
    """Equilibrium under the follower load alone: Newton from ``warm`` (λ = 1) if given and it
    converges, else the ramp 0 → F from the reference state. Returns (state, workspace, converged)."""
    load = LoadCase("FL", follower_N=force_N)
    if warm is not None:
        ws = new_workspace(model)
        st, r = solve_static(model, ws, warm.replace(load_factor=1.0), load, opts, lam_start=1.0, lam_end=1.0,
                             raise_on_failure=False)
        if r.converged:
            return st, ws, True
    ws = new_workspace(model)
    st, r = solve_static(model, ws, ref, load, opts, lam_start=0.0, lam_end=1.0, raise_on_failure=False)
    return st, ws, bool(r.converged)


def _rotations(model, ws, st: State, kin_ref) -> dict:
    return relative_rotations(model, kinematics(model.mb, ws.data, st.q, jacobian=False), kin_ref)


def _theta(rot: dict, levels) -> np.ndarray:
    return np.array([rot[lv][0] for lv in levels])


def rotation_jacobian(model, ws, st: State, force_N: float, shift: dict, params, levels, fd_step_mm: float,
                      backend: str) -> np.ndarray:
    """dθ_level/dΔx_v [deg/mm] at the equilibrium ``st`` (implicit function theorem, see module doc)."""
    load = LoadCase("FL", follower_N=force_N)
    inputs = StepInputs(load_factor=1.0)
    asm = assemble(model, ws, st, load, inputs, tangent=True)
    fac = factorise(model, ws, asm, backend)
    B = np.zeros((model.n_rigid, len(params)))
    for k, v in enumerate(params):
        R = []
        for h in (+fd_step_mm, -fd_step_mm):
            s = dict(shift)
            s[v] = s.get(v, 0.0) + h
            m = with_follower_shift(model, tuple(sorted(s.items(), key=lambda kv: VERTEBRAE.index(kv[0]))))
            R.append(assemble(m, ws, st, load, inputs, tangent=False).R_r)
        B[:, k] = (R[0] - R[1]) / (2.0 * fd_step_mm)
    dq = solve_rigid(fac, B)                                   # (6n, p): rigid increments per mm
    kin = asm.kin
    frames = segment_frames(model)
    J = np.zeros((len(levels), len(params)))
    for i, lv in enumerate(levels):
        up, lo, R0 = frames[lv]
        iu, il = model.mb.body_index(up), model.mb.body_index(lo)
        axis = (kin.R_WB[il] @ R0)[:, 1]

        def dtheta(b):
            d = model.mb.dof_of_body[b]
            return dq[6 * d + 3:6 * d + 6] if d >= 0 else np.zeros((3, len(params)))
        J[i] = np.degrees(axis @ (dtheta(iu) - dtheta(il)))
    return J


def _ordered(shift: dict) -> tuple:
    return tuple((v, float(shift[v])) for v in VERTEBRAE if v in shift)


# ------------------------------------------------------------------------------------ optimise
def optimise_follower_path(data, options: SpineOptions, opts: SolverOptions,
                           settings: PathOptimisation = PathOptimisation()) -> PathResult:
    """Optimise the sagittal guide positions of the model of ``settings.levels`` (L1-S1: ``options`` as
    configured, every vertebra but the lowest dynamic, follower on; ``options.follower_x_shift_mm`` is
    ignored: the start is LSSBase.java)."""
    t0 = time.perf_counter()
    verts = [v for v in VERTEBRAE if any(v in LEVEL_BODIES[lv] for lv in settings.levels)]
    base = dataclasses.replace(options, levels=tuple(settings.levels), dynamic=tuple(v for v in verts[:-1] if v != "S1"),
                               follower=True, follower_x_shift_mm=())
    model0 = build_spine_model(data, base)
    ws0 = new_workspace(model0)
    ref, rr = reference_state(model0, ws0, opts)
    if not rr.converged:
        raise RuntimeError(f"reference state did not converge: {rr.message}")
    kin_ref = kinematics(model0.mb, ws0.data, ref.q, jacobian=False)
    params = tuple(v for v in verts if v in settings.vertebrae)
    levels = tuple(settings.levels)             # residuals: the intersegmental rotations
    w = float(settings.regularisation_deg2_per_mm2)
    forces = tuple(float(f) for f in settings.forces_N)

    def evaluate(shift: dict, warm: dict):
        model = with_follower_shift(model0, _ordered(shift))
        out, ok = {}, True
        for F in forces:
            st, ws, conv = _solve(model, ref, F, opts, warm.get(F))
            ok &= conv
            out[F] = (st, ws, _rotations(model, ws, st, kin_ref))
        x = np.array([shift.get(v, 0.0) for v in params])
        J = sum(float(np.sum(_theta(o[2], levels) ** 2)) for o in out.values()) + w * float(x @ x)
        return model, out, J, ok

    shift = {v: 0.0 for v in params}
    model, cur, J0, ok = evaluate(shift, {})
    first = cur
    if not ok:
        raise RuntimeError("the follower load alone did not converge on the LSSBase.java path")
    Jcur = J0
    history = [{"iteration": 0, "shift_mm": dict(shift), "objective_deg2": J0, "step_mm": 0.0, "halvings": 0}]
    lo_b = np.full(len(params), -settings.bound_mm)
    hi_b = np.full(len(params), settings.bound_mm)
    for it in range(1, settings.max_iterations + 1):
        x = np.array([shift[v] for v in params])
        rows, rhs = [], []
        for F in forces:
            st, ws, rot = cur[F]
            rows.append(rotation_jacobian(model, ws, st, F, shift, params, levels, settings.fd_step_mm,
                                          opts.factorisation))
            rhs.append(-_theta(rot, levels))
        rows.append(math.sqrt(w) * np.eye(len(params)))
        rhs.append(-math.sqrt(w) * x)
        A, b = np.vstack(rows), np.concatenate(rhs)
        step = lsq_linear(A, b, bounds=(lo_b - x, hi_b - x), method="bvls").x
        accepted = False
        for halving in range(5):
            trial = {v: float(np.clip(shift[v] + s, -settings.bound_mm, settings.bound_mm))
                     for v, s in zip(params, step)}
            m_t, c_t, J_t, ok_t = evaluate(trial, {F: cur[F][0] for F in forces})
            if ok_t and J_t < Jcur:
                accepted = True
                break
            step = 0.5 * step
        history.append({"iteration": it, "shift_mm": dict(trial if accepted else shift),
                        "objective_deg2": J_t if accepted else Jcur, "step_mm": float(np.abs(step).max()),
                        "halvings": halving, "accepted": accepted})
        log.info("follower path iteration %d: J %.4g -> %s deg², step %.3f mm, shifts %s", it, Jcur,
                 f"{J_t:.4g}" if accepted else "rejected", float(np.abs(step).max()),
                 {v: round(s, 3) for v, s in (trial if accepted else shift).items()})
        if not accepted:
            break
        shift, model, cur, Jcur = trial, m_t, c_t, J_t
        if float(np.abs(step).max()) < settings.tol_step_mm:
            break
    # the LSSBase.java path: iteration 0 (ramped from the reference state of a freshly built model); the
    # optimised path evaluated again on a freshly built model, each force ramped from its reference state
    rotations = {("lssbase", F): first[F][2] for F in forces}
    converged = {("lssbase", F): True for F in forces}
    for path, sh in (("optimised", _ordered(shift)),):
        m = build_spine_model(data, dataclasses.replace(base, follower_x_shift_mm=sh))
        ws = new_workspace(m)
        r0, _ = reference_state(m, ws, opts)
        kr = kinematics(m.mb, ws.data, r0.q, jacobian=False)
        for F in forces:
            st, ws_f, conv = _solve(m, r0, F, opts, None)
            rotations[(path, F)] = _rotations(m, ws_f, st, kr)
            converged[(path, F)] = conv
    x = np.array([shift[v] for v in params])
    J_after = sum(float(np.sum(_theta(rotations[("optimised", F)], levels) ** 2)) for F in forces) + w * float(x @ x)
    J_before = sum(float(np.sum(_theta(rotations[("lssbase", F)], levels) ** 2)) for F in forces)
    return PathResult(_ordered(shift), J_before, J_after, rotations, converged, tuple(history),
                      time.perf_counter() - t0)


# -------------------------------------------------------------------------------------- tables
def path_table(shift_mm) -> pd.DataFrame:
    """Guide particles per vertebra: LSSBase.java position, shift, optimised x [mm]."""
    new = follower_points_mm(shift_mm)
    sh = dict(shift_mm)
    return pd.DataFrame([{"vertebra": v, "x_lssbase_mm": x, "y_mm": y, "z_mm": z, "shift_mm": float(sh.get(v, 0.0)),
                          "x_optimised_mm": new[v][0]} for v, (x, y, z) in FOLLOWER_POINTS_MM.items()],
                        columns=list(PATH_COLUMNS))


def rotation_table(result: PathResult) -> pd.DataFrame:
    rows = []
    for (path, F), rot in result.rotations.items():
        for lv, (a, b, c) in rot.items():
            rows.append({"path": path, "follower_N": F, "level": lv, "flexion_deg": a, "lateral_bending_deg": b,
                         "axial_rotation_deg": c, "converged": result.converged[(path, F)]})
    return pd.DataFrame(rows, columns=list(ROTATION_COLUMNS))


def read_follower_shift(path) -> tuple:
    """The shifts ((vertebra, Δx [mm]), ...) of a path table written by :func:`path_table`; a malformed
    table raises LSSInputError naming the file, the line and the expectation."""
    try:
        df = pd.read_csv(path)
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise LSSInputError(path, f"cannot read the follower-path table: {exc}") from exc
    missing = [c for c in ("vertebra", "shift_mm") if c not in df.columns]
    if missing:
        raise LSSInputError(path, f"missing columns {missing}", line=1, expected=",".join(PATH_COLUMNS))
    out = []
    for i, r in enumerate(df.itertuples(), start=2):
        if r.vertebra not in FOLLOWER_POINTS_MM:
            raise LSSInputError(path, f"unknown vertebra {r.vertebra!r}", line=i, expected=", ".join(VERTEBRAE))
        s = float(r.shift_mm)
        if not math.isfinite(s):
            raise LSSInputError(path, f"shift_mm of {r.vertebra} is not a finite number", line=i,
                                expected="a finite shift in mm")
        out.append((str(r.vertebra), s))
    if len({v for v, _ in out}) != len(out):
        raise LSSInputError(path, "a vertebra appears twice", expected="one row per vertebra")
    return tuple(sorted(out, key=lambda vs: VERTEBRAE.index(vs[0])))


__all__ = ["PathOptimisation", "PathResult", "optimise_follower_path", "rotation_jacobian", "path_table",
           "rotation_table", "read_follower_shift"]
