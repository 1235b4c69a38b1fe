"""Kinematically driven lumbar wrapping body (Remus et al. 2023, Sect. 2.2, "The lumbar wrapping body was connected ...").

Paper text (paraphrased): hinge + slider from the sacrum, both joint centres in the L5 superior articular
process (x = -0.02 m, z = 0.0345 m).  Coordinates: (1) rotation about the joint y-axis, (2) translation
along the slider, which rotates with the hinge.  In extension they follow L1 and L2: (1) the wrapping
body is rotated so that the *sum of the angles of the vectors S1-L1 and S1-wrapping body to the
perpendicular on S1 stays constant*; (2) anterior translation with a ratio of 0.54 to 1 when the
z-distance between L2 and S1 is reduced.  In flexion only the positional change of L4 is used, for the
translation alone (anteriorly along (2)) with a ratio of 1.3 to 1.

Our reading (documented in docs/abdominal.md):

* all quantities in the sacrum (S1) body frame (x anterior, z cranial); "S1" is the S1 frame origin,
  "L1", "L2", "L4" the origins of those vertebral frames, "the perpendicular on S1" is the S1 frame
  z-axis (parameter ``s1_normal``), angles are measured in the sagittal x-z plane from that normal,
  positive anteriorly: ``beta(v) = atan2(v_x, v_z)``;
* the case is decided by the sagittal rotation of L1 relative to its reference pose: extension if it
  is negative (rotation about +y, flexion positive as for the thorax);
* extension: slider ``s = 0.54 * max(0, dz_ref - dz)`` with ``dz = z_L2 - z_S1`` (the translation is
  only driven by a *reduction*), hinge angle ``psi`` solves
  ``beta(W(psi, s) - S1) = beta_W,ref - (beta_L1 - beta_L1,ref)``, where
  ``W(psi, s) = J + Ry(psi) (W_ref - J + s e_x)`` is the wrapping-body centre (line-circle intersection
  in the sagittal plane, the root nearer to psi = 0);
* flexion: ``psi = 0``, ``s = 1.3 * (x_L4 - x_L4,ref)`` (anterior displacement of the L4 origin);
* wrapping-body rest pose from Table 1 row 2: cylinder (length 0.3 m, radius 0.085 m), centre
  (-0.13935, 0, 0.1057) m (the extracted table lists only two translation values; y = 0 by the model's
  symmetry), rotation (90, 0, 0) deg.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from preprocessing.mocap.chain import DEG, rot_x, rot_y


@dataclass(frozen=True)
class LumbarWrapGeometry:
    joint_centre: np.ndarray = field(default_factory=lambda: np.array([-0.02, 0.0, 0.0345]))
    body_centre: np.ndarray = field(default_factory=lambda: np.array([-0.13935, 0.0, 0.1057]))
    body_rotation: np.ndarray = field(default_factory=lambda: rot_x(90.0 * DEG))
    radius_m: float = 0.085
    length_m: float = 0.3
    extension_ratio: float = 0.54
    flexion_ratio: float = 1.3
    s1_normal: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))


@dataclass(frozen=True)
class LumbarWrapState:
    case: str                 # "flexion", "extension" or "neutral"
    hinge_rad: float
    slider_m: float
    centre: np.ndarray        # (3,) in the S1 frame
    pose: np.ndarray          # (4, 4) wrapping-body pose in the S1 frame


def _in_s1(T_s1: np.ndarray, T: np.ndarray) -> np.ndarray:
    return np.linalg.solve(T_s1, T)


def _beta(v: np.ndarray, normal: np.ndarray) -> float:
    """Signed sagittal angle of v to the normal (positive anterior), both in the S1 frame."""
    nb = np.arctan2(normal[0], normal[2])
    return float(np.arctan2(v[0], v[2]) - nb)


def _sagittal_rotation(R: np.ndarray) -> float:
    return float(np.arctan2(R[0, 2], R[2, 2]))


def wrap_state(poses: Mapping[str, np.ndarray], reference: Mapping[str, np.ndarray],
               geom: LumbarWrapGeometry = LumbarWrapGeometry()) -> LumbarWrapState:
    """Hinge angle, slider translation and pose of the lumbar wrapping body for vertebral poses.

    ``poses``/``reference``: 4x4 world poses of "S1", "L1", "L2", "L4" (current / upright reference).
    """
    for k in ("S1", "L1", "L2", "L4"):
        if k not in poses or k not in reference:
            raise KeyError(f"pose of {k} missing")
    cur = {k: _in_s1(poses["S1"], poses[k]) for k in ("L1", "L2", "L4")}
    ref = {k: _in_s1(reference["S1"], reference[k]) for k in ("L1", "L2", "L4")}
    J = geom.joint_centre
    W0 = geom.body_centre
    rot_l1 = _sagittal_rotation(ref["L1"][:3, :3].T @ cur["L1"][:3, :3])
    psi, s = 0.0, 0.0
    if rot_l1 < -1e-12:
        case = "extension"
        dz_ref = ref["L2"][2, 3]
        dz = cur["L2"][2, 3]
        s = geom.extension_ratio * max(0.0, dz_ref - dz)
        target = _beta(W0, geom.s1_normal) - (_beta(cur["L1"][:3, 3], geom.s1_normal)
                                              - _beta(ref["L1"][:3, 3], geom.s1_normal))
        psi = _solve_hinge(J, W0 + s * np.array([1.0, 0.0, 0.0]), target, geom.s1_normal)
    elif rot_l1 > 1e-12:
        case = "flexion"
        s = geom.flexion_ratio * (cur["L4"][0, 3] - ref["L4"][0, 3])
    else:
        case = "neutral"
    R = rot_y(psi)
    centre = J + R @ (W0 - J + s * np.array([1.0, 0.0, 0.0]))
    T = np.eye(4)
    T[:3, :3] = R @ geom.body_rotation
    T[:3, 3] = centre
    return LumbarWrapState(case, float(psi), float(s), centre, T)


def _solve_hinge(J: np.ndarray, P0: np.ndarray, target: float, normal: np.ndarray) -> float:
    """psi such that Ry(psi) (P0 - J) + J lies on the ray from the S1 origin at sagittal angle ``target``."""
    nb = np.arctan2(normal[0], normal[2])
    g = target + nb
    u = np.array([np.sin(g), np.cos(g)])                 # ray direction in (x, z)
    j = J[[0, 2]]
    r0 = P0[[0, 2]] - j
    r = float(np.hypot(*r0))
    # |t u - j| = r  ->  t^2 - 2 t (u.j) + |j|^2 - r^2 = 0
    b = float(u @ j)
    disc = b * b - float(j @ j) + r * r
    if disc < 0:
        raise ValueError("no hinge angle satisfies the constant-angle-sum condition (ray misses the circle)")
    best = None
    for t in (b + np.sqrt(disc), b - np.sqrt(disc)):
        if t <= 0:
            continue
        q = t * u - j
        # rotation about +y maps (x, z) -> (x cos + z sin, -x sin + z cos): angle from r0 to q
        ang = np.arctan2(r0[1], r0[0]) - np.arctan2(q[1], q[0])
        ang = float((ang + np.pi) % (2 * np.pi) - np.pi)
        if best is None or abs(ang) < abs(best):
            best = ang
    if best is None:
        raise ValueError("no hinge angle on the anterior side of S1")
    return best
