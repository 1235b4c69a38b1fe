"""Kinematically driven abdominal-plate (AP) chain of Remus et al. (2023), section 2.4, Table 3, Eq. 2.

Open chain ``sacrum - UJ - aux1 - HJ - aux2 - CJ - AP`` with five controlled coordinates:

======  ======================================  ==========================================
coord   joint / axis (Table 3)                  driven by (Eq. 2, ``CC = p1 a + p2 a^2``)
======  ======================================  ==========================================
theta1  UJ, rotation about joint z''            alpha_y, flexion/extension case split, p1+p2
phi     UJ, rotation about the rotated y''      alpha_x + alpha_z, p1 only
theta2  HJ, rotation about joint z'             alpha_y, case split, p1 only
Z       CJ, translation along joint z'''        alpha_y, case split, p1 only
theta3  CJ, rotation about the rotated z'''     alpha_x, p1 only
======  ======================================  ==========================================

That is ten coefficients (:class:`APCoefficients`).

Unit reading of Table 3 (not stated in the paper, our choice): Eq. 2 takes the thorax-vs-pelvis angles
in **degrees** and returns angles in **degrees** and Z in **millimetres**.  With the Table 3 values this
gives at 30 deg flexion theta1 = 23.7 deg, theta2 = 7.5 deg, Z = -5.0 mm, at -20 deg extension
theta1 = 0.9 deg, theta2 = -8.5 deg, Z = +8.5 mm: rotations of the plate of the order of the thorax
rotation and a plate translation of a few millimetres.  (Radians in would make the quadratic terms
vanish; metres out for Z would give a 5 m plate displacement.)  Internally everything is SI (rad, m);
:func:`joint_coordinates` does the conversion at the edge.

Sense of theta1/theta2 (our choice, see ``docs/abdominal.md``): read literally, ``Rx = 90 deg`` makes the
UJ/HJ z-axes point to -y (right), so positive theta1, theta2 would turn the plate's anterior face
*upwards* in flexion, i.e. opposite to the thorax.  Anatomically the plate (which redirects rectus
abdominis from pubis to rib cage) must follow the rib cage forwards-downwards.  The default
``sagittal_sense=+1`` therefore measures theta1 and theta2 positive about +y (the thorax flexion
sense); ``sagittal_sense=-1`` gives the literal reading.  phi, theta3 and Z are used literally (they give
plausible motion: phi swings the plate towards the side the thorax rotates to, theta3 tilts it with the
thorax in lateral bending, Z moves it antero-posteriorly along CJ z''' = (cos 10, 0, sin 10)).

Geometry: global frame of the model (x anterior, y left, z cranial, metres), joint centres and frame
rotations from Table 3, AP pose and ellipsoid semi-axes from Table 1 (rotation (0, 7, 0) deg).
Two implementations are provided and tested against each other: a Pinocchio model
(:func:`build_pinocchio_model`) and a vectorised numpy forward kinematics (:func:`marker_positions`),
the latter used in the hot loop of the coefficient fit.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Sequence

import numpy as np

from preprocessing.core.geometry import rot_x, rot_y, rot_z

DEG = np.pi / 180.0


def trunk_rotation(alpha: np.ndarray) -> np.ndarray:
    """Thorax-vs-pelvis rotation from (alpha_x, alpha_y, alpha_z) [rad], shape (..., 3) -> (..., 3, 3).

    Cardan sequence used throughout the stage: R = Ry(alpha_y) Rx(alpha_x) Rz(alpha_z) (intrinsic:
    flexion first, then lateral bending about the flexed x', then axial rotation about z'').
    Positive alpha_y is flexion (anterior-inferior tilt of the thorax), alpha_x lateral bending to the
    right, alpha_z axial rotation to the left.
    """
    a = np.asarray(alpha, float)
    return rot_y(a[..., 1]) @ rot_x(a[..., 0]) @ rot_z(a[..., 2])


def trunk_angles(R: np.ndarray) -> np.ndarray:
    """Inverse of :func:`trunk_rotation`: (..., 3, 3) -> (alpha_x, alpha_y, alpha_z) [rad]."""
    R = np.asarray(R, float)
    # R = Ry(b) Rx(a) Rz(g):  R[1,2] = -sin a ; R[0,2] = sin b cos a ; R[2,2] = cos b cos a
    #                         R[1,0] = cos a sin g ; R[1,1] = cos a cos g
    ax = np.arcsin(np.clip(-R[..., 1, 2], -1.0, 1.0))
    ay = np.arctan2(R[..., 0, 2], R[..., 2, 2])
    az = np.arctan2(R[..., 1, 0], R[..., 1, 1])
    return np.stack([ax, ay, az], -1)


# --------------------------------------------------------------------------------------------- coefficients
@dataclass(frozen=True)
class APCoefficients:
    """The ten Eq. 2 coefficients p_i (degrees in, degrees / millimetres out, see module docstring)."""

    theta1_flex_p1: float
    theta1_flex_p2: float
    theta1_ext_p1: float
    theta1_ext_p2: float
    phi_p1: float
    theta2_flex_p1: float
    theta2_ext_p1: float
    z_flex_p1: float
    z_ext_p1: float
    theta3_p1: float

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    def as_array(self) -> np.ndarray:
        return np.array([getattr(self, n) for n in self.names()], float)

    @classmethod
    def from_array(cls, x: Sequence[float]) -> "APCoefficients":
        x = np.asarray(x, float).ravel()
        if x.size != 10:
            raise ValueError(f"need 10 coefficients, got {x.size}")
        return cls(*[float(v) for v in x])

    def as_dict(self) -> dict[str, float]:
        return {n: float(getattr(self, n)) for n in self.names()}


#: Table 3 of Remus et al. (2023); used as the synthetic cohort's "true" coefficient set.
TABLE3 = APCoefficients(theta1_flex_p1=0.442, theta1_flex_p2=0.0116, theta1_ext_p1=0.2437,
                        theta1_ext_p2=0.0144, phi_p1=0.4406, theta2_flex_p1=0.2509,
                        theta2_ext_p1=0.4236, z_flex_p1=-0.1663, z_ext_p1=-0.4236, theta3_p1=0.815)

#: Which Eq. 2 coefficients act in which movement direction (the trunk angle driving them is non-zero).
DIRECTION_COEFFICIENTS: dict[str, tuple[str, ...]] = {
    "flexion": ("theta1_flex_p1", "theta1_flex_p2", "theta2_flex_p1", "z_flex_p1"),
    "extension": ("theta1_ext_p1", "theta1_ext_p2", "theta2_ext_p1", "z_ext_p1"),
    "lateral_bending": ("phi_p1", "theta3_p1"),
    "axial_rotation": ("phi_p1",),
}


def joint_coordinates(alpha: np.ndarray, p: APCoefficients | np.ndarray) -> np.ndarray:
    """Eq. 2: thorax-vs-pelvis angles (..., 3) [rad] -> (theta1, phi, theta2, Z, theta3) in (rad, rad, rad, m, rad).

    ``p`` may be an :class:`APCoefficients` or a (10,) array in :meth:`APCoefficients.names` order.
    The flexion/extension split uses the sign of alpha_y (alpha_y = 0 gives 0 in both cases).
    """
    c = p.as_array() if isinstance(p, APCoefficients) else np.asarray(p, float)
    a = np.asarray(alpha, float)
    ax, ay, az = a[..., 0] / DEG, a[..., 1] / DEG, a[..., 2] / DEG     # degrees (Table 3 reading)
    flex = ay > 0.0
    th1 = np.where(flex, c[0] * ay + c[1] * ay ** 2, c[2] * ay + c[3] * ay ** 2)
    phi = c[4] * (ax + az)
    th2 = np.where(flex, c[5] * ay, c[6] * ay)
    zmm = np.where(flex, c[7] * ay, c[8] * ay)
    th3 = c[9] * ax
    return np.stack([th1 * DEG, phi * DEG, th2 * DEG, zmm * 1e-3, th3 * DEG], -1)


# --------------------------------------------------------------------------------------------- geometry
def _frame(R: np.ndarray, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t, float)
    return T


@dataclass(frozen=True)
class APChainGeometry:
    """Joint frames (global, rest pose), AP pose and virtual markers of the AP chain, in metres.

    ``scale`` multiplies all positions about the UJ centre (per-subject anthropometric scaling of the
    synthetic cohort; 1.0 for the model).  Marker positions are in the AP body frame.
    """

    uj: np.ndarray = field(default_factory=lambda: _frame(rot_x(90 * DEG) @ rot_z(10 * DEG), [0.0080, 0.0, 0.02314]))
    hj: np.ndarray = field(default_factory=lambda: _frame(rot_x(90 * DEG), [0.1347, 0.0, 0.0492]))
    cj: np.ndarray = field(default_factory=lambda: _frame(rot_x(90 * DEG) @ rot_z(10 * DEG) @ rot_y(90 * DEG),
                                                          [0.0539, 0.0, -0.0308]))
    ap: np.ndarray = field(default_factory=lambda: _frame(rot_y(7 * DEG), [0.1345, 0.0, 0.0488]))
    ap_semi_axes: tuple[float, float, float] = (0.008, 0.05, 0.08)
    markers: dict[str, tuple[float, float, float]] = field(default_factory=lambda: dict(AP_MARKERS_LOCAL))
    sagittal_sense: int = 1
    scale: float = 1.0

    def __post_init__(self):
        if self.sagittal_sense not in (1, -1):
            raise ValueError("sagittal_sense must be +1 (thorax sense) or -1 (literal Table 3 axes)")

    def scaled(self, s: float) -> "APChainGeometry":
        """Copy with all positions scaled by ``s`` about the UJ centre (and the AP/marker geometry)."""
        o = self.uj[:3, 3]

        def sc(T):
            T2 = T.copy()
            T2[:3, 3] = o + s * (T[:3, 3] - o)
            return T2
        return APChainGeometry(uj=self.uj.copy(), hj=sc(self.hj), cj=sc(self.cj), ap=sc(self.ap),
                               ap_semi_axes=tuple(s * a for a in self.ap_semi_axes),
                               markers={k: tuple(s * np.asarray(v)) for k, v in self.markers.items()},
                               sagittal_sense=self.sagittal_sense, scale=self.scale * s)

    def marker_array(self, names: Sequence[str]) -> np.ndarray:
        return np.array([self.markers[n] for n in names], float)


def ellipsoid_surface_point(semi_axes, y: float, z: float) -> tuple[float, float, float]:
    """Anterior (x > 0) surface point of the AP ellipsoid at body-frame (y, z)."""
    a, b, c = semi_axes
    r = 1.0 - (y / b) ** 2 - (z / c) ** 2
    if r < 0:
        raise ValueError("point outside the ellipsoid outline")
    return (a * float(np.sqrt(r)), float(y), float(z))


#: Virtual markers on the AP, body frame [m].  Table 1 gives the AP as an ellipsoid with dimensions
#: (0.008, 0.05, 0.08) m, read as semi-axes.  LAL41 (our placement): on the anterior surface, 30 mm to the
#: left (+y) and 20 mm cranial of the AP centre, i.e. the lateral abdominal wall at about the L4 level
#: (Figure 5A: line 1 through the L4 spinous process).  LAL42/LAL43 complete the 60 mm triangle on the
#: surface (LAL42 60 mm caudal of LAL41, LAL43 medial), only used by the synthetic generator.
AP_MARKERS_LOCAL: dict[str, tuple[float, float, float]] = {
    "LAL41": ellipsoid_surface_point((0.008, 0.05, 0.08), 0.030, 0.020),
    "LAL42": ellipsoid_surface_point((0.008, 0.05, 0.08), 0.030, -0.040),
    "LAL43": ellipsoid_surface_point((0.008, 0.05, 0.08), -0.022, -0.010),
}


# --------------------------------------------------------------------------------------------- kinematics
def _relative(Ta: np.ndarray, Tb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) of frame b expressed in frame a."""
    Ra, ta = Ta[:3, :3], Ta[:3, 3]
    return Ra.T @ Tb[:3, :3], Ra.T @ (Tb[:3, 3] - ta)


def chain_poses(q: np.ndarray, geom: APChainGeometry) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Vectorised forward kinematics. ``q`` (..., 5) = (theta1, phi, theta2, Z, theta3) [rad, m].

    Returns global (R (..., 3, 3), p (..., 3)) of the joint frames after motion and of the AP body.
    """
    q = np.asarray(q, float)
    s = -geom.sagittal_sense          # +1 (thorax sense) = rotation about -z'' = +y global
    R_uj0, p_uj = geom.uj[:3, :3], geom.uj[:3, 3]
    R_uh, p_uh = _relative(geom.uj, geom.hj)
    R_hc, p_hc = _relative(geom.hj, geom.cj)
    R_ca, p_ca = _relative(geom.cj, geom.ap)
    R_uj = R_uj0 @ rot_z(s * q[..., 0]) @ rot_y(q[..., 1])
    R_hj = R_uj @ R_uh @ rot_z(s * q[..., 2])
    p_hj = p_uj + np.einsum("...ij,j->...i", R_uj, p_uh)
    R_cj = R_hj @ R_hc
    p_cj = p_hj + np.einsum("...ij,j->...i", R_hj, p_hc) + R_cj[..., :, 2] * q[..., 3:4]
    R_cj = R_cj @ rot_z(q[..., 4])
    R_ap = R_cj @ R_ca
    p_ap = p_cj + np.einsum("...ij,j->...i", R_cj, p_ca)
    return {"uj": (R_uj, np.broadcast_to(p_uj, p_hj.shape)), "hj": (R_hj, p_hj), "cj": (R_cj, p_cj),
            "ap": (R_ap, p_ap)}


def marker_positions(q: np.ndarray, geom: APChainGeometry, names: Sequence[str] = ("LAL41",)) -> np.ndarray:
    """Global positions (..., n_markers, 3) [m] of AP virtual markers for joint coordinates q (..., 5)."""
    R_ap, p_ap = chain_poses(q, geom)["ap"]
    m = geom.marker_array(names)
    return p_ap[..., None, :] + np.einsum("...ij,mj->...mi", R_ap, m)


def marker_from_trunk_angles(alpha: np.ndarray, p: APCoefficients | np.ndarray, geom: APChainGeometry,
                             names: Sequence[str] = ("LAL41",)) -> np.ndarray:
    """Eq. 2 + forward kinematics: thorax-vs-pelvis angles (..., 3) [rad] -> marker positions (..., n, 3) [m]."""
    return marker_positions(joint_coordinates(alpha, p), geom, names)


# --------------------------------------------------------------------------------------------- pinocchio
def build_pinocchio_model(geom: APChainGeometry | None = None):
    """Pinocchio model of the chain; the sacrum is the universe (fixed). Configuration order
    q = (theta1, phi, theta2, Z, theta3) (rad, m) as for :func:`chain_poses` (theta1/theta2 multiplied
    by ``-geom.sagittal_sense`` internally: the Pinocchio joints use the literal Table 3 axes).  Frames ``AP`` and one ``marker_<name>`` per virtual marker.

    The auxiliary bodies are massless, so no inertias are attached (kinematics only).
    """
    import pinocchio as pin

    geom = geom or APChainGeometry()
    model = pin.Model()
    model.name = "abdominal_plate_chain"

    def se3(R, t):
        return pin.SE3(np.asarray(R, float), np.asarray(t, float))
    R_uh, p_uh = _relative(geom.uj, geom.hj)
    R_hc, p_hc = _relative(geom.hj, geom.cj)
    R_ca, p_ca = _relative(geom.cj, geom.ap)
    j1 = model.addJoint(0, pin.JointModelRZ(), se3(geom.uj[:3, :3], geom.uj[:3, 3]), "UJ_theta1")
    j2 = model.addJoint(j1, pin.JointModelRY(), pin.SE3.Identity(), "UJ_phi")
    j3 = model.addJoint(j2, pin.JointModelRZ(), se3(R_uh, p_uh), "HJ_theta2")
    j4 = model.addJoint(j3, pin.JointModelPZ(), se3(R_hc, p_hc), "CJ_Z")
    j5 = model.addJoint(j4, pin.JointModelRZ(), pin.SE3.Identity(), "CJ_theta3")
    ap = se3(R_ca, p_ca)
    model.addFrame(pin.Frame("AP", j5, ap, pin.FrameType.OP_FRAME))
    for name, m in geom.markers.items():
        model.addFrame(pin.Frame(f"marker_{name}", j5, ap * se3(np.eye(3), m), pin.FrameType.OP_FRAME))
    return model


def pinocchio_marker_positions(model, q: np.ndarray, geom: APChainGeometry,
                               names: Sequence[str] = ("LAL41",)) -> np.ndarray:
    """Marker positions (n_samples, n_markers, 3) from the Pinocchio model (reference implementation)."""
    import pinocchio as pin

    data = model.createData()
    q = np.atleast_2d(np.asarray(q, float))
    sign = np.array([-geom.sagittal_sense, 1.0, -geom.sagittal_sense, 1.0, 1.0])
    ids = [model.getFrameId(f"marker_{n}") for n in names]
    out = np.empty((q.shape[0], len(names), 3))
    for k, qk in enumerate(q):
        pin.framesForwardKinematics(model, data, qk * sign)
        for i, fid in enumerate(ids):
            out[k, i] = data.oMf[fid].translation
    return out
