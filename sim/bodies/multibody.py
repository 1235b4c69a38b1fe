"""Rigid bodies as a table by name on a Pinocchio kinematic tree (Remus et al. 2021, Sect. 2.1).

**Body table.** Every rigid body is one :class:`Body` row with a kind:

* ``fixed`` — fixed in the world (sacrum S1; vertebrae left out of a segment run); no unknowns.
* ``dynamic`` — a ``JointModelFreeFlyer`` on its ``parent`` (another dynamic body, or the universe);
  its configuration is the pose relative to the parent (translation + unit quaternion, nq = 7,
  nv = 6). L1–L5 today.
* ``welded`` — rigidly fixed to ``parent`` (any non-prescribed body); no unknowns of its own. Its
  mass properties are appended to the parent's joint (Pinocchio ``appendBodyToJoint``), so the
  mass matrix and gravity are lumped exactly; forces on it act on the carrier's unknowns.
* ``prescribed`` — pose X_WB = ``pose(R_WB, p_WB)`` a function of the poses of the other bodies;
  no unknowns, and its forces are reacted (like a fixed body's), not transmitted.

Every body frame is world-aligned at the reference configuration, with its origin at
``origin_ref`` (for the vertebrae the vertebral-body centre of mass ``LkBody_CoM`` of the
ArtiSynth model, the origin of its load frames). A body-frame coordinate is therefore
``r = p_W,ref − origin_ref``. Mass properties: closed shrink-wrap mesh, bone density 1500 kg/m³;
gravity (0, 0, −9.8) m/s² (ArtiSynth model defaults, Remus et al. 2021, Sect. 2.1).

All Pinocchio frames (body frames and point frames) are declared in :func:`build_multibody`;
the model is frozen afterwards.

**Absolute increments.** The solver works with *absolute* increments δ_b = (δp_b, δθ_b) of the
dynamic bodies: the world displacement of the frame origin and a world rotation vector
(R_WB ← exp(δθ) R_WB), a LOCAL_WORLD_ALIGNED twist. The stacked LWA joint Jacobians J (6n × 6n,
invertible: one 6-DoF joint per dynamic body) map the chain tangent v to these twists (v = J⁻¹ δ).
Generalised forces in chain coordinates are τ = Jᵀ W with W the stacked body wrenches (world force,
moment about the frame origin, world axes).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import pinocchio as pin

from preprocessing.core.meshes import mass_properties as mesh_mass_properties
from preprocessing.passive.passive_model import BONE_DENSITY_KG_M3

GRAVITY = np.array([0.0, 0.0, -9.8])                   # m/s², ArtiSynth MechModel default gravity
KINDS = ("fixed", "dynamic", "welded", "prescribed")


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
    """Mass [kg], whole-body COM [m] (world, reference), inertia about the COM [kg m²] (world axes)."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray
    body_com: np.ndarray          # vertebral-body COM (LkBody_CoM) [m], the frame origin of a vertebra


def mass_properties(whole_mesh, body_mesh, density: float = BONE_DENSITY_KG_M3) -> MassProperties:
    """Mass properties from closed triangle meshes (preprocessing.core.meshes.TriMesh) by the divergence theorem."""
    mass, com, inertia = mesh_mass_properties(whole_mesh, density)
    return MassProperties(mass, com, inertia, mesh_mass_properties(body_mesh, density)[1])


@dataclass(frozen=True, eq=False)
class Body:
    """One row of the body table (SI units; world coordinates at the reference configuration)."""

    name: str
    kind: str                                   # fixed | dynamic | welded | prescribed
    origin_ref: np.ndarray                      # (3,) frame origin [m]
    mass: float = 0.0                           # [kg]
    com_ref: np.ndarray | None = None           # (3,) centre of mass [m] (None: at the origin)
    inertia: np.ndarray | None = None           # (3,3) about the COM, world axes [kg m²]
    damping: tuple[float, float] = (0.0, 0.0)   # (translational N s/m, rotational N m s/rad) at the origin
    parent: str | None = None                   # dynamic: joint parent (None = universe); welded: carrier
    pose: Callable | None = None                # prescribed: (R_WB (nb,3,3), p_WB (nb,3)) -> (R (3,3), p (3,))

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"body {self.name}: unknown kind {self.kind!r}, expected one of {KINDS}")
        if self.kind == "welded" and self.parent is None:
            raise ValueError(f"welded body {self.name} needs a parent")
        if self.kind == "prescribed" and self.pose is None:
            raise ValueError(f"prescribed body {self.name} needs a pose function")


@dataclass(frozen=True)
class PointFrame:
    """A Pinocchio OP_FRAME at a body-fixed point, declared before the model is built."""

    name: str
    body: str
    p_ref: tuple                                # world position at the reference [m]


@dataclass(frozen=True, eq=False)
class Multibody:
    """Frozen Pinocchio tree of the body table. Body indices follow the table order."""

    model: pin.Model
    bodies: tuple[Body, ...]
    index: dict                            # name -> body index
    dynamic: tuple[str, ...]               # dynamic bodies in unknown (dof block) order
    dof_of_body: np.ndarray                # (nb,) dof block 0..n-1 of the body's carrier, -1 none
    carrier: np.ndarray                    # (nb,) body index whose unknowns move the body, -1 none
    joint_of_body: np.ndarray              # (nb,) Pinocchio joint id moving the body, -1 none
    origin_ref: np.ndarray                 # (nb,3) frame origins at the reference
    frame_ids: dict                        # frame name -> Pinocchio frame id

    @property
    def n_bodies(self) -> int:
        """Number of dynamic bodies (6 unknowns each)."""
        return len(self.dynamic)

    @property
    def n_table(self) -> int:
        return len(self.bodies)

    @property
    def nv(self) -> int:
        return int(self.model.nv)

    def body_index(self, name: str) -> int:
        return int(self.index[name])

    def body(self, name: str) -> Body:
        return self.bodies[self.index[name]]

    def local(self, body: np.ndarray, p_world_ref: np.ndarray) -> np.ndarray:
        """Body-frame coordinates of reference-configuration world points on bodies ``body``."""
        return np.asarray(p_world_ref, float) - self.origin_ref[np.asarray(body)]

    def neutral(self) -> np.ndarray:
        return pin.neutral(self.model)


def _inertia(b: Body) -> pin.Inertia:
    com = np.zeros(3) if b.com_ref is None else np.asarray(b.com_ref, float) - b.origin_ref
    I = np.zeros((3, 3)) if b.inertia is None else np.asarray(b.inertia, float)
    return pin.Inertia(float(b.mass), com, I)


def build_multibody(bodies, frames=(), gravity: np.ndarray = GRAVITY) -> Multibody:
    """Build and freeze the Pinocchio tree of a body table (``bodies``: sequence of :class:`Body`).

    Dynamic bodies get a free-flyer on their parent (parents are added first), welded bodies their
    inertia appended to the carrier's joint. ``frames``: :class:`PointFrame` rows added as OP_FRAMEs."""
    bodies = tuple(bodies)
    index = {b.name: i for i, b in enumerate(bodies)}
    if len(index) != len(bodies):
        raise ValueError("duplicate body names in the body table")
    nb = len(bodies)
    origin = np.array([np.asarray(b.origin_ref, float) for b in bodies]).reshape(nb, 3)
    model = pin.Model()
    model.name = "lss_spine"
    model.gravity = pin.Motion(np.asarray(gravity, float), np.zeros(3))
    joint_of = -np.ones(nb, dtype=np.int64)
    dyn = [i for i, b in enumerate(bodies) if b.kind == "dynamic"]
    for i in dyn:
        p = bodies[i].parent
        if p is not None and p in index and bodies[index[p]].kind != "dynamic":
            raise ValueError(f"dynamic body {bodies[i].name}: parent {p} is not dynamic")
    children = {i: [j for j in dyn if bodies[j].parent == bodies[i].name] for i in dyn}
    # depth-first (parents before children, every subtree contiguous in the joint order, as
    # Pinocchio's recursive algorithms (crba, nvSubtree) assume); roots and children in table order
    order, stack = [], [i for i in reversed(dyn) if bodies[i].parent is None]
    while stack:
        i = stack.pop()
        p = bodies[i].parent
        pj = 0 if p is None else int(joint_of[index[p]])
        po = np.zeros(3) if p is None else origin[index[p]]
        jid = model.addJoint(pj, pin.JointModelFreeFlyer(), pin.SE3(np.eye(3), origin[i] - po),
                             f"{bodies[i].name}_joint")
        model.appendBodyToJoint(jid, _inertia(bodies[i]), pin.SE3.Identity())
        model.addBodyFrame(bodies[i].name, jid, pin.SE3.Identity(), 0)
        joint_of[i] = jid
        order.append(i)
        stack.extend(reversed(children[i]))
    if len(order) != len(dyn):
        raise ValueError("dynamic bodies with unknown or cyclic parents: "
                         f"{[bodies[i].name for i in dyn if i not in order]}")
    carrier = -np.ones(nb, dtype=np.int64)
    for i, b in enumerate(bodies):
        if b.kind == "dynamic":
            carrier[i] = i
    # welded bodies: follow the parent chain to a dynamic (or fixed) carrier
    for i, b in enumerate(bodies):
        if b.kind != "welded":
            continue
        seen, j = {i}, index.get(b.parent, -1)
        while j >= 0 and bodies[j].kind == "welded":
            if j in seen:
                raise ValueError(f"welded body {b.name}: cyclic parents")
            seen.add(j)
            j = index.get(bodies[j].parent, -1)
        if j < 0 or bodies[j].kind == "prescribed":
            raise ValueError(f"welded body {b.name}: parent chain must end on a dynamic or fixed body")
        if bodies[j].kind == "dynamic":
            carrier[i] = j
            jid = int(joint_of[j])
            joint_of[i] = jid
            X_JB = pin.SE3(np.eye(3), origin[i] - origin[j])
            model.appendBodyToJoint(jid, _inertia(b), X_JB)
            model.addBodyFrame(b.name, jid, X_JB, 0)
    dynamic = tuple(b.name for b in bodies if b.kind == "dynamic")
    dof_of = -np.ones(nb, dtype=np.int64)
    for i in range(nb):
        if carrier[i] >= 0:
            dof_of[i] = dynamic.index(bodies[carrier[i]].name)
    frame_ids = {}
    for fr in frames:
        i = index[fr.body]
        jid = int(joint_of[i])
        if jid < 0:
            raise ValueError(f"frame {fr.name}: body {fr.body} has no unknowns, no frame can be attached")
        fid = model.addFrame(pin.Frame(fr.name, jid, pin.SE3(np.eye(3), np.asarray(fr.p_ref, float)
                                                              - origin[carrier[i]]), pin.FrameType.OP_FRAME), False)
        frame_ids[fr.name] = int(fid)
    return Multibody(model, bodies, index, dynamic, dof_of, carrier, joint_of, origin, frame_ids)


@dataclass
class Kinematics:
    """Body poses X_WB = (R_WB, p_WB) of all table bodies and the absolute-twist Jacobian at q."""

    q: np.ndarray
    R_WB: np.ndarray     # (nb,3,3) world rotations (fixed bodies: identity)
    p_WB: np.ndarray     # (nb,3) frame origins in the world
    J: np.ndarray        # (6n, nv) stacked LWA joint Jacobians (rows in dof-block order)


def kinematics(mb: Multibody, data: pin.Data, q: np.ndarray, jacobian: bool = True) -> Kinematics:
    pin.forwardKinematics(mb.model, data, q)
    nt = mb.n_table
    R = np.repeat(np.eye(3)[None], nt, axis=0)
    o = mb.origin_ref.copy()
    J = np.zeros((6 * mb.n_bodies, mb.nv))
    if jacobian:
        pin.computeJointJacobians(mb.model, data, q)
    for b, body in enumerate(mb.bodies):
        c = mb.carrier[b]
        if c < 0:
            continue
        X = data.oMi[int(mb.joint_of_body[b])]
        R[b] = X.rotation
        o[b] = X.translation + X.rotation @ (mb.origin_ref[b] - mb.origin_ref[c])
        if jacobian and c == b:
            i = mb.dof_of_body[b]
            J[6 * i:6 * i + 6] = pin.getJointJacobian(mb.model, data, int(mb.joint_of_body[b]), pin.LOCAL_WORLD_ALIGNED)
    for b, body in enumerate(mb.bodies):
        if body.kind == "prescribed":
            Rb, pb = body.pose(R, o)
            R[b], o[b] = np.asarray(Rb, float), np.asarray(pb, float)
    return Kinematics(np.array(q, float), R, o, J)


def points_world(kin: Kinematics, body: np.ndarray, local: np.ndarray) -> np.ndarray:
    """World positions of body-fixed points: p = p_WB + R_WB r."""
    return kin.p_WB[body] + np.einsum("nij,nj->ni", kin.R_WB[body], local)


def apply_increment(mb: Multibody, kin: Kinematics, delta: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """New configuration after an absolute increment δ (6n,) [δp; δθ per dynamic body], applied
    exactly: R_WB ← exp(δθ) R_WB, p_WB ← p_WB + δp (pin.exp3), then the chain coordinates are
    recovered as the relative joint transforms (SE3 → XYZQUAT). (Integrating J⁻¹δ in chain
    coordinates agrees only to first order: a finite parent rotation swings the children.)"""
    d = scale * np.asarray(delta, float)
    poses = {}
    for name in mb.dynamic:
        b = mb.index[name]
        i = mb.dof_of_body[b]
        dd = d[6 * i:6 * i + 6]
        poses[int(mb.joint_of_body[b])] = pin.SE3(pin.exp3(dd[3:]) @ kin.R_WB[b], kin.p_WB[b] + dd[:3])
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
    """Absolute increment from pose set 0 to pose set 1: (p1 − p0, log(R1 R0ᵀ)) per dynamic body."""
    out = np.zeros(6 * mb.n_bodies)
    for i, name in enumerate(mb.dynamic):
        b = mb.index[name]
        out[6 * i:6 * i + 3] = kin1.p_WB[b] - kin0.p_WB[b]
        out[6 * i + 3:6 * i + 6] = pin.log3(kin1.R_WB[b] @ kin0.R_WB[b].T)
    return out


def difference_jacobian(kin0: Kinematics, kin1: Kinematics, mb: Multibody) -> np.ndarray:
    """∂ absolute_difference(kin0, kin1) / ∂δ₁ for an absolute increment δ₁ applied to pose set 1
    (block diagonal: I on δp, Jlog3(R) Rᵀ on δθ with R = R1 R0ᵀ, since exp(δθ) R = R exp(Rᵀ δθ))."""
    D = np.eye(6 * mb.n_bodies)
    for i, name in enumerate(mb.dynamic):
        b = mb.index[name]
        Rr = kin1.R_WB[b] @ kin0.R_WB[b].T
        D[6 * i + 3:6 * i + 6, 6 * i + 3:6 * i + 6] = pin.Jlog3(Rr) @ Rr.T
    return D


def absolute_mass_matrix(mb: Multibody, data: pin.Data, kin: Kinematics) -> np.ndarray:
    """Rigid-body mass matrix in absolute LWA twist coordinates, M_abs = J⁻ᵀ crba(q) J⁻¹ (block
    diagonal; welded bodies' inertias are part of their carrier's joint)."""
    Mq = pin.crba(mb.model, data, kin.q)
    Mq = np.triu(Mq) + np.triu(Mq, 1).T
    Jinv = np.linalg.inv(kin.J)
    return Jinv.T @ Mq @ Jinv


def rigid_damping(mb: Multibody, kin: Kinematics | None = None) -> np.ndarray:
    """Body-table damping in absolute coordinates: d_t on δp, d_r on δθ at each body's origin; a
    welded body's damping is lumped on its carrier through the rigid map [I, −[r]×; 0, I]."""
    n = mb.n_bodies
    C = np.zeros((6 * n, 6 * n))
    for b, body in enumerate(mb.bodies):
        i = mb.dof_of_body[b]
        if i < 0 or body.damping == (0.0, 0.0):
            continue
        dt, dr = body.damping
        D = np.diag([dt] * 3 + [dr] * 3)
        c = mb.carrier[b]
        if c != b:
            r = (mb.origin_ref[b] - mb.origin_ref[c]) if kin is None else kin.p_WB[b] - kin.p_WB[c]
            G = np.eye(6)
            G[:3, 3:] = -skew(r)
            D = G.T @ D @ G
        C[6 * i:6 * i + 6, 6 * i:6 * i + 6] += D
    return C
