"""Rigid vertebrae as a Pinocchio kinematic chain S1 → L5 → L4 → L3 → L2 → L1 (spec §1).

* S1 is the fixed ground (Pinocchio's universe). Every *dynamic* vertebra is attached to the next
  dynamic vertebra below it (or to the universe) by a ``JointModelFreeFlyer``; its configuration is
  therefore the **intervertebral** pose (translation + unit quaternion, nq = 7, nv = 6 per body).
  Bodies that are not dynamic (e.g. L5 for an isolated L4/5 segment, or L5 for an L1–L5 run,
  spec §5.2) are treated like S1: fixed in the world.
* Joint frame of vertebra Lk = its vertebral-body centre of mass (``LkBody_CoM`` of spec §1.3, the
  origin of the load frames of §5.2) with the world orientation at the reference configuration. So a
  body-frame coordinate is ``r = p_world_ref − c_k``.
* Mass properties: closed shrink-wrap mesh, bone density 1500 kg/m³ (spec §1.3).
* Gravity (0, 0, −9.8) m/s².

**Absolute increments.** The solver works with *absolute* body increments δ_b = (δo_b, δθ_b): the
world displacement of the joint origin o_b and a world-frame rotation vector (R_b ← exp(δθ_b) R_b),
i.e. a LOCAL_WORLD_ALIGNED twist of the joint frame. The Pinocchio joint Jacobians J (LWA, stacked
for all bodies, 6n × 6n, invertible because every body has a 6-DoF joint) map the chain tangent v to
these twists (v = J⁻¹ δ). An absolute increment is applied exactly on SE(3) (R ← exp(δθ) R,
o ← o + δo, chain coordinates recovered from the relative poses), see :func:`apply_increment`. Generalised forces in chain coordinates are τ = Jᵀ W with
W the stacked body wrenches (world force; moment about the joint origin, world axes).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

VERTEBRAE = ("L1", "L2", "L3", "L4", "L5", "S1")       # body index 0..5
BONE_DENSITY = 1500.0                                  # kg/m³, spec §1.3 [B:2105-2111]
GRAVITY = np.array([0.0, 0.0, -9.8])                   # m/s², spec §1.1 [B:137]


def skew(v: np.ndarray) -> np.ndarray:
    """[v]× for v (..., 3) -> (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


@dataclass(frozen=True)
class MassProperties:
    """Mass [kg], whole-vertebra COM [m] (world), inertia about the COM [kg m²] (world axes)."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray
    body_com: np.ndarray          # vertebral-body COM (LkBody_CoM) [m], the joint / load-frame origin


def mass_properties(whole_mesh, body_mesh, density: float = BONE_DENSITY) -> MassProperties:
    """Mass properties from closed triangle meshes (preprocessing.core.meshes.TriMesh) by the divergence theorem."""
    tm = whole_mesh.to_trimesh()
    tm.density = density
    bm = body_mesh.to_trimesh()
    bm.density = density
    return MassProperties(float(tm.mass), np.asarray(tm.center_mass, float).copy(),
                          np.asarray(tm.moment_inertia, float).copy(), np.asarray(bm.center_mass, float).copy())


@dataclass(frozen=True, eq=False)
class Multibody:
    """Frozen Pinocchio chain of the dynamic vertebrae. Body indices follow :data:`VERTEBRAE`."""

    model: pin.Model
    dynamic: tuple[str, ...]               # dynamic vertebrae, in body-index order (subset of L1..L5)
    dof_of_body: np.ndarray                # (6,) int: block index 0..nb-1 in the 6nb absolute vector, -1 fixed
    joint_of_body: np.ndarray              # (6,) int: Pinocchio joint id, -1 fixed
    origin_ref: np.ndarray                 # (6,3) joint-frame origin in the world at reference (fixed bodies too)
    props: dict = field(default_factory=dict)   # name -> MassProperties

    @property
    def n_bodies(self) -> int:
        return len(self.dynamic)

    @property
    def nv(self) -> int:
        return int(self.model.nv)

    def body_index(self, name: str) -> int:
        return VERTEBRAE.index(name)

    def local(self, body: np.ndarray, p_world_ref: np.ndarray) -> np.ndarray:
        """Body-frame coordinates of reference-configuration world points on bodies ``body``."""
        return np.asarray(p_world_ref, float) - self.origin_ref[np.asarray(body)]

    def neutral(self) -> np.ndarray:
        return pin.neutral(self.model)


def build_multibody(props: dict[str, MassProperties], dynamic: tuple[str, ...] = ("L1", "L2", "L3", "L4", "L5"),
                    gravity: np.ndarray = GRAVITY) -> Multibody:
    """Build the chain. ``props`` holds MassProperties for every vertebra in :data:`VERTEBRAE`."""
    dynamic = tuple(v for v in VERTEBRAE[:5] if v in dynamic)
    model = pin.Model()
    model.name = "lss_passive"
    model.gravity = pin.Motion(np.asarray(gravity, float), np.zeros(3))
    origin = np.array([props[v].body_com for v in VERTEBRAE])
    joint_of = -np.ones(6, dtype=np.int64)
    parent_joint, parent_origin = 0, np.zeros(3)
    for v in reversed(dynamic):                            # L5 first: chain from the sacrum upwards
        b = VERTEBRAE.index(v)
        placement = pin.SE3(np.eye(3), origin[b] - parent_origin)
        jid = model.addJoint(parent_joint, pin.JointModelFreeFlyer(), placement, f"{v}_joint")
        mp = props[v]
        model.appendBodyToJoint(jid, pin.Inertia(mp.mass, mp.com - origin[b], mp.inertia), pin.SE3.Identity())
        model.addBodyFrame(f"{v}_body", jid, pin.SE3.Identity(), 0)
        joint_of[b] = jid
        parent_joint, parent_origin = jid, origin[b]
    dof_of = -np.ones(6, dtype=np.int64)
    for i, v in enumerate(dynamic):
        dof_of[VERTEBRAE.index(v)] = i
    return Multibody(model, dynamic, dof_of, joint_of, origin, dict(props))


def add_point_frame(mb: Multibody, name: str, body: str, p_world_ref: np.ndarray) -> int:
    """Add an OP_FRAME at a body-fixed point (reference world coordinates) and return its id.

    Used for the load frames and follower-load particles; (modifies the Pinocchio model in place,
    call only while building)."""
    b = VERTEBRAE.index(body)
    jid = int(mb.joint_of_body[b])
    if jid < 0:
        raise ValueError(f"{body} is not dynamic: no frame can be attached")
    frame = pin.Frame(name, jid, pin.SE3(np.eye(3), np.asarray(p_world_ref, float) - mb.origin_ref[b]),
                      pin.FrameType.OP_FRAME)
    return int(mb.model.addFrame(frame, False))


@dataclass
class Kinematics:
    """Body poses and the absolute-twist Jacobian at one configuration (per-run cache)."""

    q: np.ndarray
    R: np.ndarray        # (6,3,3) world rotations of all vertebrae (fixed ones: identity)
    o: np.ndarray        # (6,3) joint-frame origins in the world
    J: np.ndarray        # (6nb, nv) stacked LWA joint Jacobians (rows in dof_of_body block order)


def kinematics(mb: Multibody, data: pin.Data, q: np.ndarray, jacobian: bool = True) -> Kinematics:
    pin.forwardKinematics(mb.model, data, q)
    R = np.repeat(np.eye(3)[None], 6, axis=0)
    o = mb.origin_ref.copy()
    nb = mb.n_bodies
    J = np.zeros((6 * nb, mb.nv))
    if jacobian:
        pin.computeJointJacobians(mb.model, data, q)
    for b in range(6):
        jid = mb.joint_of_body[b]
        if jid < 0:
            continue
        M = data.oMi[int(jid)]
        R[b] = M.rotation
        o[b] = M.translation
        if jacobian:
            i = mb.dof_of_body[b]
            J[6 * i:6 * i + 6] = pin.getJointJacobian(mb.model, data, int(jid), pin.LOCAL_WORLD_ALIGNED)
    return Kinematics(np.array(q, float), R, o, J)


def points_world(kin: Kinematics, body: np.ndarray, local: np.ndarray) -> np.ndarray:
    """World positions of body-fixed points: p = o_b + R_b r."""
    return kin.o[body] + np.einsum("nij,nj->ni", kin.R[body], local)


def apply_increment(mb: Multibody, kin: Kinematics, delta: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """New configuration after an absolute increment δ (6nb,) [δo; δθ per body], applied exactly:
    R_b ← exp(δθ_b) R_b, o_b ← o_b + δo_b (pin.exp3), then the chain coordinates are recovered as the
    relative joint transforms (SE3 → XYZQUAT). (Integrating J⁻¹δ in chain coordinates agrees only to
    first order: a finite parent rotation swings the children about the parent's origin.)"""
    d = scale * np.asarray(delta, float)
    poses = {}
    for b in range(6):
        i = mb.dof_of_body[b]
        if i < 0:
            continue
        dd = d[6 * i:6 * i + 6]
        poses[int(mb.joint_of_body[b])] = pin.SE3(pin.exp3(dd[3:]) @ kin.R[b], kin.o[b] + dd[:3])
    q = np.array(kin.q, float)
    model = mb.model
    for jid, M in poses.items():
        parent = int(model.parents[jid])
        oMp = pin.SE3.Identity() if parent == 0 else poses[parent]
        Mq = model.jointPlacements[jid].inverse() * (oMp.inverse() * M)
        iq = model.joints[jid].idx_q
        q[iq:iq + 7] = pin.SE3ToXYZQUAT(Mq)
    return q


def chain_increment(mb: Multibody, kin: Kinematics, delta: np.ndarray) -> np.ndarray:
    """First-order chain tangent v = J⁻¹ δ of an absolute increment (for pin.integrate-based updates)."""
    return np.linalg.solve(kin.J, np.asarray(delta, float))


def absolute_difference(kin0: Kinematics, kin1: Kinematics, mb: Multibody) -> np.ndarray:
    """Absolute increment from pose set 0 to pose set 1: (o1 − o0, log(R1 R0ᵀ)) per dynamic body."""
    out = np.zeros(6 * mb.n_bodies)
    for b in range(6):
        i = mb.dof_of_body[b]
        if i < 0:
            continue
        out[6 * i:6 * i + 3] = kin1.o[b] - kin0.o[b]
        out[6 * i + 3:6 * i + 6] = pin.log3(kin1.R[b] @ kin0.R[b].T)
    return out


def absolute_mass_matrix(mb: Multibody, data: pin.Data, kin: Kinematics) -> np.ndarray:
    """Rigid-body mass matrix in absolute LWA twist coordinates, M_abs = J⁻ᵀ crba(q) J⁻¹ (block diagonal)."""
    Mq = pin.crba(mb.model, data, kin.q)
    Mq = np.triu(Mq) + np.triu(Mq, 1).T
    Jinv = np.linalg.inv(kin.J)
    return Jinv.T @ Mq @ Jinv


def _gravity_terms(mb: Multibody, kin: Kinematics):
    """(dof index, lever arm r from the joint origin to the COM, weight f = m g) per dynamic body."""
    g = np.asarray(mb.model.gravity.linear, float)
    for b, name in enumerate(VERTEBRAE):
        i = mb.dof_of_body[b]
        if i < 0:
            continue
        mp = mb.props[name]
        yield i, kin.R[b] @ (mp.com - mb.origin_ref[b]), mp.mass * g


def gravity_wrenches(mb: Multibody, kin: Kinematics) -> np.ndarray:
    """Gravity as body wrenches (6nb,) at the joint origins: f = m g at the whole-vertebra COM."""
    W = np.zeros(6 * mb.n_bodies)
    for i, r, f in _gravity_terms(mb, kin):
        W[6 * i:6 * i + 3] += f
        W[6 * i + 3:6 * i + 6] += np.cross(r, f)
    return W


def gravity_tangent(mb: Multibody, kin: Kinematics) -> np.ndarray:
    """K = −∂W_grav/∂δ (only the rotational geometric part −[f]×[r]×)."""
    nb = mb.n_bodies
    K = np.zeros((6 * nb, 6 * nb))
    for i, r, f in _gravity_terms(mb, kin):
        K[6 * i + 3:6 * i + 6, 6 * i + 3:6 * i + 6] -= skew(f) @ skew(r)
    return K


def gravity_energy(mb: Multibody, kin: Kinematics) -> float:
    g = np.asarray(mb.model.gravity.linear, float)
    E = 0.0
    for b, name in enumerate(VERTEBRAE):
        if mb.dof_of_body[b] < 0:
            continue
        mp = mb.props[name]
        E -= mp.mass * g @ (kin.o[b] + kin.R[b] @ (mp.com - mb.origin_ref[b]))
    return float(E)
