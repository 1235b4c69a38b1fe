"""Muscle moment arms about the intervertebral disc centres (Remus et al. 2023, Sect. 2.2 and 2.3).

**Posing.** A pose of level ``L45`` (``L51``) about axis e by angle θ rotates every dynamic body *above* the
level - L1-L4 (L1-L5) and the bodies listed in ``carried`` (default the dynamic abdominal plate AP_IAP,
which sits on the universe) - as one rigid block about the disc mid-plane centre c
(:attr:`sim.model.spine.SpineModel.disc_centre`): R_WB ← R(θe) R_WB, p_WB ← c + R(θe)(p_WB − c), the exact
rigid motion, applied as the absolute increment δ = (c + R(θe)(p − c) − p, θe) of
:func:`sim.bodies.multibody.apply_increment` (which recovers the chain coordinates exactly). Welded
bodies (thorax, humeri, thoracic wrap ellipsoids) move with their carriers, prescribed bodies (the
kinematic abdominal plate AP, the lumbar wrapping cylinder) follow their pose functions through
:func:`sim.bodies.multibody.kinematics`. Axes: ``flexion`` about world y (positive = flexion),
``lateral_bending`` about x (positive = right-handed about +x: the block tilts to the right, −y),
``axial_rotation`` about z (positive = the anterior side turns to the left, +y).

**Moment arm** r = −dl/dθ [m] per fascicle (Sherman, Seth and Delp 2013, "What is a moment arm?"; the
OpenSim ``MomentArmSolver`` definition), methods:

* ``central`` - central difference (l(θ + h) − l(θ − h)) / 2h of the path length with the wrapping
  re-solved at θ ± h (knot strand, warm-started from the converged solve at θ), prescribed bodies moving;
  ``forward`` / ``backward`` are the one-sided quotients from the same solves (they differ from each other
  where the path has a kink, e.g. at the neutral flexion pose, where the lumbar wrapping body switches
  from its extension law to its flexion law, :mod:`sim.bodies.lumbar_wrap`);
* ``central_fixed_prescribed`` - the same with the prescribed bodies held at their poses at θ: the moment
  arm of the force the path transmits to the block;
* ``frozen`` - −J_l · V with the frozen step geometry of the solve at θ (:func:`sim.muscles.paths.evaluate_paths`)
  and V the block's rigid twist (v_b = e × (p_b − c), ω_b = e for every block body): the generalised
  force the muscle element applies. By the envelope argument (the wrapped arc is a length minimiser, its
  re-solve adds no first-order length change) it equals ``central_fixed_prescribed`` up to O(h²) and the
  wrap-solve tolerance; it differs from ``central`` by the motion of the prescribed bodies (reacted, so it
  transmits no force to the block).

Cost on the full model (2 x 129 fascicles, 70 wrapped segments, 8184 knots): 5 wrap solves per pose (the
pose, θ ± h moving and θ ± h held), ≈ 0.4-0.7 s each; the default table (2 levels x 3 axes x 5 poses,
150 solves) took 109 s on a shared 2-core machine.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import pandas as pd
import pinocchio as pin

from sim.bodies.multibody import Kinematics, Multibody, apply_increment, kinematics
from sim.muscles.paths import PathSet, evaluate_paths
from sim.muscles.wrapping import WrapState, obstacle_poses, path_geometry, solve_wrapping, surface_query

#: rotation axis (world) of each motion
AXES: dict[str, np.ndarray] = {"flexion": np.array([0.0, 1.0, 0.0]),
                               "lateral_bending": np.array([1.0, 0.0, 0.0]),
                               "axial_rotation": np.array([0.0, 0.0, 1.0])}
#: vertebrae above each level (the rigid block)
LEVEL_BLOCK: dict[str, tuple[str, ...]] = {"L12": ("L1",), "L23": ("L1", "L2"), "L34": ("L1", "L2", "L3"),
                                           "L45": ("L1", "L2", "L3", "L4"), "L51": ("L1", "L2", "L3", "L4", "L5")}
METHODS = ("central", "forward", "backward", "central_fixed_prescribed", "frozen")
COLUMNS = ("fascicle", "group", "side", "level", "axis", "pose_deg", "length_m", "moment_arm_m", "method",
           "wrapped", "converged", "point_inside")


@dataclass(frozen=True)
class MomentArmOptions:
    """Poses [deg], difference step [deg], wrap iterations per solve, carried dynamic bodies."""

    levels: tuple[str, ...] = ("L45", "L51")
    axes: tuple[str, ...] = ("flexion", "lateral_bending", "axial_rotation")
    poses_deg: tuple[float, ...] = (-10.0, -5.0, 0.0, 5.0, 10.0)
    step_deg: float = 0.5
    wrap_iterations: int = 100
    carried: tuple[str, ...] = ("AP_IAP",)

    def __post_init__(self):
        for lv in self.levels:
            if lv not in LEVEL_BLOCK:
                raise ValueError(f"moment arms: unknown level {lv!r}, expected one of {sorted(LEVEL_BLOCK)}")
        for ax in self.axes:
            if ax not in AXES:
                raise ValueError(f"moment arms: unknown axis {ax!r}, expected one of {sorted(AXES)}")
        if not self.step_deg > 0:
            raise ValueError("moment arms: step_deg must be positive")


def block_bodies(mb: Multibody, level: str, carried: Sequence[str] = ("AP_IAP",)) -> tuple[str, ...]:
    """Dynamic bodies moved rigidly for a pose of ``level`` (vertebrae above it + ``carried`` if present)."""
    names = [v for v in LEVEL_BLOCK[level] if v in mb.index] + [c for c in carried if c in mb.index]
    for n in names:
        if mb.body(n).kind != "dynamic":
            raise ValueError(f"moment arms: block body {n} is not dynamic")
    return tuple(names)


def block_increment(mb: Multibody, kin: Kinematics, block: Sequence[str], centre: np.ndarray,
                    rotvec: np.ndarray) -> np.ndarray:
    """Absolute increment (6n,) of the exact rigid rotation ``rotvec`` [rad] of ``block`` about ``centre``."""
    c = np.asarray(centre, float)
    w = np.asarray(rotvec, float)
    Rr = pin.exp3(w)
    d = np.zeros(6 * mb.n_bodies)
    for n in block:
        b = mb.index[n]
        i = mb.dof_of_body[b]
        p = kin.p_WB[b]
        d[6 * i:6 * i + 3] = c + Rr @ (p - c) - p
        d[6 * i + 3:6 * i + 6] = w
    return d


def block_twist(mb: Multibody, kin: Kinematics, block: Sequence[str], centre: np.ndarray,
                axis: np.ndarray) -> np.ndarray:
    """Absolute twist (6n,) of a unit-rate rotation of ``block`` about ``axis`` through ``centre``."""
    e = np.asarray(axis, float)
    V = np.zeros(6 * mb.n_bodies)
    for n in block:
        b = mb.index[n]
        i = mb.dof_of_body[b]
        V[6 * i:6 * i + 3] = np.cross(e, kin.p_WB[b] - np.asarray(centre, float))
        V[6 * i + 3:6 * i + 6] = e
    return V


def posed_kinematics(mb: Multibody, data, kin_ref: Kinematics, block: Sequence[str], centre: np.ndarray,
                     axis: np.ndarray, angle_rad: float) -> Kinematics:
    """Kinematics after rotating ``block`` by ``angle_rad`` about ``axis`` through ``centre`` from ``kin_ref``."""
    q = apply_increment(mb, kin_ref, block_increment(mb, kin_ref, block, centre, angle_rad * np.asarray(axis, float)))
    return kinematics(mb, data, q, jacobian=False)


def hold_prescribed(mb: Multibody, kin: Kinematics, held: Kinematics) -> Kinematics:
    """``kin`` with the prescribed bodies' poses replaced by those of ``held`` (new arrays)."""
    R, p = kin.R_WB.copy(), kin.p_WB.copy()
    for b, body in enumerate(mb.bodies):
        if body.kind == "prescribed":
            R[b], p[b] = held.R_WB[b], held.p_WB[b]
    return Kinematics(kin.q.copy(), R, p, kin.J)


def _lengths(paths: PathSet, mb: Multibody, kin: Kinematics, ws: WrapState) -> np.ndarray:
    return evaluate_paths(path_geometry(paths, ws), mb, kin).lengths


@dataclass(frozen=True, eq=False)
class PoseSample:
    """Lengths and moment arms of all fascicles at one pose (SI units; ``arms`` by method name)."""

    level: str
    axis: str
    pose_deg: float
    kin: Kinematics
    wrap: WrapState
    lengths: np.ndarray
    arms: Mapping[str, np.ndarray]
    converged: np.ndarray          # (m,) every wrapped segment of the fascicle converged in all solves
    point_inside: np.ndarray       # (m,) an end point of a wrappable segment lies inside one of its obstacles


def sample_pose(paths: PathSet, mb: Multibody, data, kin_ref: Kinematics, block: Sequence[str], centre: np.ndarray,
                axis_name: str, pose_deg: float, warm: WrapState, options: MomentArmOptions, level: str = "") -> PoseSample:
    """Lengths and moment arms (module doc) at one pose, the wrapping warm-started from ``warm``."""
    e = AXES[axis_name]
    th, h = np.deg2rad(pose_deg), np.deg2rad(options.step_deg)
    it = options.wrap_iterations
    kin = posed_kinematics(mb, data, kin_ref, block, centre, e, th)
    kinJ = kinematics(mb, data, kin.q, jacobian=True)
    ws = solve_wrapping(paths, kinJ, warm, it)
    geom = path_geometry(paths, ws)
    ev = evaluate_paths(geom, mb, kinJ)
    l0 = ev.lengths
    ok = [ws.converged]
    lp, lm, lpf, lmf = [], [], [], []
    for s, out, outf in ((1.0, lp, lpf), (-1.0, lm, lmf)):
        k = posed_kinematics(mb, data, kinJ, block, centre, e, s * h)
        w = solve_wrapping(paths, k, ws, it)
        out.append(_lengths(paths, mb, k, w))
        kf = hold_prescribed(mb, k, kinJ)
        wf = solve_wrapping(paths, kf, ws, it)
        outf.append(_lengths(paths, mb, kf, wf))
        ok += [w.converged, wf.converged]
    lp, lm, lpf, lmf = lp[0], lm[0], lpf[0], lmf[0]
    arms = {"central": -(lp - lm) / (2 * h), "forward": -(lp - l0) / h, "backward": -(l0 - lm) / h,
            "central_fixed_prescribed": -(lpf - lmf) / (2 * h),
            "frozen": -ev.J_l @ block_twist(mb, kinJ, block, centre, e)}
    conv = np.ones(paths.n_muscles, bool)
    bad = ~np.logical_and.reduce(ok)
    if np.any(bad):
        conv[paths.seg_muscle[paths.wseg_segment[bad]]] = False
    return PoseSample(level, axis_name, float(pose_deg), kinJ, ws, l0, arms, conv, points_inside(paths, kinJ))


def points_inside(paths: PathSet, kin: Kinematics) -> np.ndarray:
    """(m,) True where an end point of a wrappable segment lies inside one of the segment's obstacles
    (cylinders infinite): there the knot strand pushes the path out around the obstacle, while OpenSim's
    wrap objects skip the segment - the two wrapping methods are not comparable."""
    out = np.zeros(paths.n_muscles, bool)
    if paths.n_wrapped_segments == 0:
        return out
    R, p = obstacle_poses(paths, kin)
    kind = np.array([0 if o.kind == "cylinder" else 1 for o in paths.obstacles], np.int64)
    axes = np.array([o.semi_axes_m for o in paths.obstacles]).reshape(-1, 3)
    seg = paths.wseg_segment[paths.pair_wseg]
    o = paths.pair_obs
    for ends in (paths.seg_p0[seg], paths.seg_p1[seg]):
        b = paths.point_body[ends]
        x = kin.p_WB[b] + np.einsum("nij,nj->ni", kin.R_WB[b], paths.point_local[ends])
        xl = np.einsum("nji,nj->ni", R[o], x - p[o])
        d, _, _ = surface_query(kind[o], axes[o], xl, normal_derivative=False)
        inside = d < 0
        out[paths.seg_muscle[seg[inside]]] = True
    return out


def pose_sweep(paths: PathSet, mb: Multibody, kin_ref: Kinematics, wrap_ref: WrapState, centre: np.ndarray,
               level: str, axis_name: str, options: MomentArmOptions = MomentArmOptions()) -> list[PoseSample]:
    """:func:`sample_pose` at every pose of ``options``; the wrap solve at each pose is warm-started from
    the neighbouring pose nearer to neutral (starting from ``wrap_ref``, the solve at ``kin_ref``)."""
    data = mb.model.createData()
    block = block_bodies(mb, level, options.carried)
    poses = sorted(set(float(p) for p in options.poses_deg))
    out = {}
    for branch in ([p for p in poses if p >= 0], sorted([p for p in poses if p < 0], reverse=True)):
        warm = wrap_ref
        for p in branch:
            s = sample_pose(paths, mb, data, kin_ref, block, centre, axis_name, p, warm, options, level)
            out[p] = s
            warm = s.wrap
    return [out[p] for p in poses]


def moment_arm_table(paths: PathSet, mb: Multibody, kin_ref: Kinematics, wrap_ref: WrapState,
                     centres: Mapping[str, np.ndarray], groups: Sequence[str], sides: Sequence[str],
                     options: MomentArmOptions = MomentArmOptions()) -> pd.DataFrame:
    """Tidy table (:data:`COLUMNS`): one row per fascicle, level, axis, pose and method (:data:`METHODS`).

    ``centres``: disc mid-plane centres by level (``SpineModel.disc_centre``); ``groups``/``sides``: per
    fascicle in ``paths.names`` order; ``kin_ref``/``wrap_ref``: the reference pose and its wrap solve."""
    wrapped = np.zeros(paths.n_muscles, bool)
    wrapped[paths.seg_muscle[paths.wseg_segment]] = True
    frames = []
    m = paths.n_muscles
    for level in options.levels:
        if level not in centres:
            raise ValueError(f"moment arms: no disc centre for level {level}")
        for ax in options.axes:
            for s in pose_sweep(paths, mb, kin_ref, wrap_ref, centres[level], level, ax, options):
                for meth in METHODS:
                    frames.append(pd.DataFrame({
                        "fascicle": list(paths.names), "group": list(groups), "side": list(sides),
                        "level": level, "axis": ax, "pose_deg": s.pose_deg, "length_m": s.lengths,
                        "moment_arm_m": s.arms[meth], "method": meth, "wrapped": wrapped,
                        "converged": s.converged, "point_inside": s.point_inside}))
    if not frames:
        return pd.DataFrame(columns=list(COLUMNS))
    return pd.concat(frames, ignore_index=True)[list(COLUMNS)]


def straight_moment_arm(p_fixed: np.ndarray, p_moving: np.ndarray, centre: np.ndarray, axis: np.ndarray) -> float:
    """Moment arm of a straight two-point path (p_moving on the rotating body) about ``axis`` through
    ``centre``: r = −dl/dθ = −u · (e × (p_moving − c)) = e · (u × (p_moving − c)), u = unit(p_moving − p_fixed)."""
    u = np.asarray(p_moving, float) - np.asarray(p_fixed, float)
    u /= np.linalg.norm(u)
    return float(np.dot(np.asarray(axis, float), np.cross(u, np.asarray(p_moving, float) - np.asarray(centre, float))))
