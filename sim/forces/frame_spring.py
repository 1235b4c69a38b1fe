"""Six-dimensional spring between two body-fixed frames (ArtiSynth ``FrameSpring``), as a body element.

Used between the kinematically controlled abdominal plate AP and the quasi-massless dynamic plate
AP_IAP that carries the EO, IO and TA attachments (Remus et al. 2023, Sect. 2.5, Fig. 6B): the
spring force along the plate normal, F_AP, drives the intra-abdominal pressure element
(sim.forces.iap).

**Frames and displacement** (ArtiSynth ``FrameSpring.java``, ``computeRelativeDisplacements`` /
``setFrames``; default ``useTransformDC`` convention). Frame C is fixed to body A (pose X_CA in A's
frame), frame D to body B (X_DB). The displacement is X_DC = X_CW⁻¹ X_DW, the pose of D in C
coordinates: e = R_Cᵀ (p_D − p_C), R_DC = R_Cᵀ R_D. :meth:`FrameSpring.at_world_pose` places C and
D at one world pose (``setFrames(A, B, T_DW)``), so the displacement is zero there.

**Material** (ArtiSynth ``RotAxisFrameMaterial.java``, the default material of ``new FrameSpring()``,
all parameters 0 by default): wrench on A in C coordinates, about C's origin,

    f = K_t ⊙ e + D_t ⊙ v,        m = k_r θ u + d_r ω,

with per-axis translational stiffness K_t and damping D_t (C axes), scalar rotary stiffness k_r
and damping d_r, and θ u = log(R_DC) the axis-angle of R_DC. It has the potential
E = ½ Σ K_t,i e_i² + ½ k_r θ². (``LinearFrameMaterial.java`` uses the small-angle entries
(R21, −R20, R10) of R_DC instead of θ u: equal to first order; not implemented here.) The abdominal
plate material (:func:`abdominal_plate_material`): 90 kN/m along F_AP, 1 MN/m in the two in-plane
directions, 500 N m/rad (Remus et al. 2023, Sect. 2.5); the paper gives no damping, so the damping
is ArtiSynth's default 0.

**Where the forces act** (``placement``):

* ``"artisynth"`` (``FrameSpring.applyForces``): (f, m) on A about C's origin, −(f, m) on B about
  D's origin (re-expressed in D axes by R_DCᵀ, so the world vectors are the same). The pair misses
  the couple (p_D − p_C) × f: these forces are not the gradient of E and their total moment is
  −(p_D − p_C) × f.
* ``"exact"`` (default): on B as ArtiSynth; on A the moment m + (p_D − p_C) × f about C's origin.
  This is exactly −∂E/∂(pose of C) (E is invariant under a common rigid motion, so the pair is
  momentum balanced), the element has a potential and its tangent is the (symmetric) Hessian of E
  up to the rotation terms of the absolute increments (see below). It differs from ArtiSynth only
  in the moment on A: for the AP–AP_IAP spring (A = AP, kinematic: its forces are reacted, not
  transmitted) both placements give identical generalised forces on the dynamic bodies.

**Generalised forces and tangent.** W (6n,) are the wrenches on the dynamic bodies (world force;
moment about the body frame origin, world axes) and Kbb = −∂W/∂δ for the absolute increments δ
(R ← exp(δθ) R, p ← p + δp) of sim.bodies.multibody. Welded bodies act on their carrier; forces on
fixed and prescribed bodies are reacted (dropped), as ArtiSynth does for non-dynamic bodies. For a
conservative element K − Kᵀ = blockdiag([W_m,b]×) (W_m,b the moment on dynamic body b): the
exponential update does not commute, K = Hess E + ½ blockdiag([W_m,b]×); K is symmetric at
equilibrium (W = 0), e.g. at zero displacement.

**Prescribed bodies** (``prescribed_coupling``). A prescribed body's pose is a callback of the
other bodies' poses (sim.bodies.multibody.Body.pose). Its forces are dropped, but the force on the
other frame depends on its pose, hence on the unknowns the callback reads (for the abdominal
plate: the thorax pose through the abdominal kinematic chain, Remus et al. 2023, Eq. 2). With
``prescribed_coupling=True`` (default) the tangent includes this dependence, so Kbb is the exact
derivative of W (not symmetric: the reaction is not transmitted back). The callback has no
derivative of its own, so its twist Jacobian is taken by central differences of the callback with
step ``fd_step`` (1e-6 m for translations, 1e-6 rad for rotations: truncation O(h²) ≈ 1e-12,
round-off ≈ 1e-10 relative); at a kink of the callback (flexion/extension switch of Eq. 2) it is
the mean of the one-sided slopes. Only the columns of the dof blocks the callback depends on are
differenced (the carriers of the bodies the callback reads, recorded per call,
:func:`prescribed_dependencies`: for the abdominal plate the block of L1, the thorax's carrier; the
pelvis is fixed): 12 callback evaluations instead of 12 n,
the same numbers (``coupling_columns="all"`` is the reference path). ``False`` treats the prescribed pose as given during the solve
(as ArtiSynth does: a controller sets the kinematic body before each step).

**Damping** is linear in the velocities and is returned by :meth:`FrameSpring.damping_matrix`
(C (6n,6n), damping wrench −C V for the absolute twists V of the dynamic bodies), with ArtiSynth's
relative velocity, the simple difference R_Cᵀ(v_D − v_C), R_Cᵀ(ω_D − ω_C) at the frame origins.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from sim.bodies.multibody import Kinematics, Multibody, skew
from sim.forces.elements import Context, ElementResult

#: values of ``FrameSpring.placement``
PLACEMENTS = ("exact", "artisynth")
#: values of ``FrameSpring.coupling_columns``: difference the callback only in the dof blocks it depends
#: on, or in every column (reference path; same numbers)
COUPLING_COLUMNS = ("dependent", "all")

#: Remus et al. 2023, Sect. 2.5: linear stiffness along F_AP [N/m] ("to limit the relative AP
#: displacement to 1.5 cm at maximum tension of all abdominal muscles"), in the other two
#: directions [N/m], rotational [N m/rad]
AP_NORMAL_STIFFNESS_N_M = 90e3
AP_INPLANE_STIFFNESS_N_M = 1e6
AP_ROTARY_STIFFNESS_NM_RAD = 500.0


@dataclass(frozen=True)
class RotAxisFrameMaterial:
    """ArtiSynth ``RotAxisFrameMaterial``: per-axis translational stiffness/damping along the C axes,
    scalar rotary stiffness/damping about the rotation axis of R_DC (defaults 0, as in ArtiSynth)."""

    stiffness: tuple = (0.0, 0.0, 0.0)         # K_t along C's x, y, z [N/m]
    rotary_stiffness: float = 0.0              # k_r [N m/rad]
    damping: tuple = (0.0, 0.0, 0.0)           # D_t [N s/m]
    rotary_damping: float = 0.0                # d_r [N m s/rad]

    def __post_init__(self):
        if len(self.stiffness) != 3 or len(self.damping) != 3:
            raise ValueError("RotAxisFrameMaterial: stiffness and damping need 3 components (C axes)")
        if min(self.stiffness) < 0 or self.rotary_stiffness < 0 or min(self.damping) < 0 or self.rotary_damping < 0:
            raise ValueError("RotAxisFrameMaterial: stiffness and damping must be >= 0")


def abdominal_plate_material(damping: tuple = (0.0, 0.0, 0.0), rotary_damping: float = 0.0) -> RotAxisFrameMaterial:
    """AP–AP_IAP spring material with C's x axis along F_AP (Remus et al. 2023, Sect. 2.5). The paper
    gives no damping: default 0 (ArtiSynth RotAxisFrameMaterial default)."""
    return RotAxisFrameMaterial((AP_NORMAL_STIFFNESS_N_M, AP_INPLANE_STIFFNESS_N_M, AP_INPLANE_STIFFNESS_N_M),
                                AP_ROTARY_STIFFNESS_NM_RAD, tuple(float(x) for x in damping), float(rotary_damping))


def frame_with_x_axis(n_W) -> np.ndarray:
    """A rotation whose x axis is the unit vector of ``n_W`` (y, z completed by Gram-Schmidt from the
    world axis least parallel to it)."""
    x = np.asarray(n_W, float)
    nrm = np.linalg.norm(x)
    if not np.isfinite(nrm) or nrm == 0:
        raise ValueError(f"frame_with_x_axis: direction {n_W} is not a non-zero vector")
    x = x / nrm
    a = np.eye(3)[int(np.argmin(np.abs(x)))]
    y = a - (a @ x) * x
    y /= np.linalg.norm(y)
    return np.column_stack([x, y, np.cross(x, y)])


# ------------------------------------------------------------------------------ frame Jacobians
def carrier_map(mb: Multibody, kin: Kinematics, body: int, x_W: np.ndarray) -> np.ndarray:
    """(6, 6n) rigid map of the carrier's increment to the twist (δx, δθ) of a point x_W of ``body``:
    [I, −[r]×; 0, I] on the carrier's block, r = x − p_carrier; zero for fixed and prescribed bodies.
    Its transpose maps a wrench at x (world force, moment) to the carrier's generalised force."""
    G = np.zeros((6, 6 * mb.n_bodies))
    i = int(mb.dof_of_body[body])
    if i < 0:
        return G
    r = x_W - kin.p_WB[mb.carrier[body]]
    G[:, 6 * i:6 * i + 6] = np.eye(6)
    G[:3, 6 * i + 3:6 * i + 6] = -skew(r)
    return G


def _moved_poses(mb: Multibody, kin: Kinematics, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    R = kin.R_WB.copy()
    p = kin.p_WB.copy()
    for b in range(mb.n_table):
        i = int(mb.dof_of_body[b])
        if i < 0:
            continue
        d = delta[6 * i:6 * i + 6]
        if not np.any(d):
            continue
        c = mb.carrier[b]
        E = pin.exp3(d[3:])
        R[b] = E @ kin.R_WB[b]
        p[b] = kin.p_WB[c] + d[:3] + E @ (kin.p_WB[b] - kin.p_WB[c])
    return R, p


def _evaluate_prescribed(mb: Multibody, R: np.ndarray, p: np.ndarray, upto: int) -> None:
    """Prescribed bodies reset to identity/origin_ref, then re-evaluated in table order up to table index
    ``upto`` (in place)."""
    pres = [b for b, body in enumerate(mb.bodies) if body.kind == "prescribed"]
    for b in pres:
        R[b] = np.eye(3)
        p[b] = mb.origin_ref[b]
    for b in pres:
        if b > upto:
            break
        Rb, pb = mb.bodies[b].pose(R, p)
        R[b], p[b] = np.asarray(Rb, float), np.asarray(pb, float)


def table_poses(mb: Multibody, kin: Kinematics, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Poses (R (nt,3,3), p (nt,3)) of all table bodies after the absolute increment δ, as
    sim.bodies.multibody.kinematics builds them: carried bodies move rigidly with their carrier
    (R ← exp(δθ) R, p ← p_c + δp + exp(δθ)(p − p_c)), fixed bodies stay, and the prescribed bodies
    are re-evaluated in table order from identity/origin_ref."""
    R, p = _moved_poses(mb, kin, delta)
    _evaluate_prescribed(mb, R, p, mb.n_table - 1)
    return R, p


def prescribed_pose(mb: Multibody, kin: Kinematics, body: int, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pose (R, p) of the prescribed ``body`` after the absolute increment δ, bitwise equal to
    ``table_poses(mb, kin, delta)`` at ``body``: the prescribed bodies after it in table order are not
    evaluated (its callback sees them at identity/origin_ref, as in :func:`table_poses`)."""
    R, p = _moved_poses(mb, kin, delta)
    _evaluate_prescribed(mb, R, p, body)
    return R[body], p[body]


class _ReadRecorder:
    """Read-only view of a pose array (R_WB or p_WB) that records the table rows a pose callback reads
    by indexing; any other use (array conversion, attributes, arithmetic) sets ``everything``."""

    __slots__ = ("_a", "rows", "everything")

    def __init__(self, a: np.ndarray):
        self._a, self.rows, self.everything = a, set(), False

    def __getitem__(self, key):
        k0 = key[0] if isinstance(key, tuple) else key
        self.rows.update(np.arange(len(self._a))[k0].ravel().tolist())
        return np.array(self._a[key])

    def __len__(self):
        return len(self._a)

    def __array__(self, dtype=None, copy=None):
        self.everything = True
        return np.array(self._a, dtype=dtype)

    def __getattr__(self, name):
        self.everything = True
        return getattr(self._a, name)


def prescribed_dependencies(mb: Multibody, kin: Kinematics, body: int) -> np.ndarray:
    """Dof blocks (dynamic-body indices) the pose callback of the prescribed ``body`` depends on: the
    carriers of the table rows it reads at the poses ``kin`` (recorded by indexing; a prescribed row
    before it in table order contributes its own dependencies, one after it is a constant
    identity/origin_ref, as in :func:`table_poses`). Exact for the difference columns: a callback gets
    its inputs only through the recorded reads, so moving a dof block none of whose bodies it reads
    leaves every read value, hence its output, unchanged (column block identically zero). A callback
    that uses the arrays otherwise (or fails) depends on every dof block."""
    R_rec, p_rec = _ReadRecorder(kin.R_WB), _ReadRecorder(kin.p_WB)
    try:
        mb.bodies[body].pose(R_rec, p_rec)
        failed = False
    except Exception:                       # noqa: BLE001 - unknown use of the inputs: depend on everything
        failed = True
    if failed or R_rec.everything or p_rec.everything:
        return np.arange(mb.n_bodies, dtype=np.int64)
    dep = set()
    for r in sorted(R_rec.rows | p_rec.rows):
        if mb.bodies[r].kind == "prescribed":
            if r < body:
                dep.update(prescribed_dependencies(mb, kin, r).tolist())
        elif mb.dof_of_body[r] >= 0:
            dep.add(int(mb.dof_of_body[r]))
    return np.array(sorted(dep), dtype=np.int64)


def prescribed_twist_jacobian(mb: Multibody, kin: Kinematics, body: int, step: float,
                              all_columns: bool = False) -> np.ndarray:
    """(6, 6n) twist (δp_origin, δθ) of a prescribed body per absolute increment δ, by central
    differences of its pose callback with step ``step``. Only the columns of the dof blocks the callback
    depends on (:func:`prescribed_dependencies`) are differenced, with :func:`prescribed_pose` (the
    others are exactly zero); ``all_columns=True`` is the reference path: every column, all prescribed
    bodies re-evaluated (:func:`table_poses`). Both give the same numbers (bitwise)."""
    n6 = 6 * mb.n_bodies
    J = np.zeros((6, n6))
    R0 = kin.R_WB[body]

    def pose(d):
        if all_columns:
            R, p = table_poses(mb, kin, d)
            return R[body], p[body]
        return prescribed_pose(mb, kin, body, d)

    cols = range(n6) if all_columns else [6 * i + k for i in prescribed_dependencies(mb, kin, body) for k in range(6)]
    for j in cols:
        d = np.zeros(n6)
        d[j] = step
        Rp, pp = pose(d)
        Rm, pm = pose(-d)
        J[:3, j] = (pp - pm) / (2 * step)
        J[3:, j] = (pin.log3(Rp @ R0.T) - pin.log3(Rm @ R0.T)) / (2 * step)
    return J


def point_twist_jacobian(mb: Multibody, kin: Kinematics, body: int, x_W: np.ndarray, coupling: bool,
                         step: float, all_columns: bool = False) -> np.ndarray:
    """(6, 6n) twist of a point x_W of ``body`` per δ: the carrier map; for a prescribed body (if
    ``coupling``) the callback's twist Jacobian (:func:`prescribed_twist_jacobian`) moved from the body
    origin to x_W; else zero."""
    if mb.bodies[body].kind == "prescribed":
        if not coupling:
            return np.zeros((6, 6 * mb.n_bodies))
        J = prescribed_twist_jacobian(mb, kin, body, step, all_columns)
        J[:3] -= skew(x_W - kin.p_WB[body]) @ J[3:]
        return J
    return carrier_map(mb, kin, body, x_W)


def add_wrench(W: np.ndarray, K: np.ndarray | None, mb: Multibody, kin: Kinematics, body: int, x_W: np.ndarray,
               wrench: np.ndarray, dwrench: np.ndarray | None) -> None:
    """Add a wrench (world force, moment about x_W) acting at a point x_W of ``body`` to W and its
    tangent to K = −∂W/∂δ, given ``dwrench`` = ∂wrench/∂δ (6, 6n). Dropped for fixed and prescribed
    bodies; welded bodies act on their carrier. The carrier-origin shift r × f adds the rotation
    term −[f]×[r]× (r turns with the carrier)."""
    i = int(mb.dof_of_body[body])
    if i < 0:
        return
    G = carrier_map(mb, kin, body, x_W)
    W += G.T @ wrench
    if K is not None:
        K -= G.T @ dwrench
        r = x_W - kin.p_WB[mb.carrier[body]]
        K[6 * i + 3:6 * i + 6, 6 * i + 3:6 * i + 6] -= skew(wrench[:3]) @ skew(r)


# ------------------------------------------------------------------------------ the element
@dataclass(frozen=True)
class FrameSpringState:
    """Displacement and spring wrench in C coordinates (wrench on A about C's origin, without the
    exact variant's couple)."""

    e_C: np.ndarray               # (3,) position of D in C [m]
    phi_C: np.ndarray             # (3,) rotation vector θ u of R_DC [rad]
    f_C: np.ndarray               # (3,) spring force on A [N]
    m_C: np.ndarray               # (3,) spring moment on A [N m]
    F_AP: float                   # force along normal_C (positive: D displaced along +normal_C) [N]
    energy: float                 # [J]


@dataclass(frozen=True, eq=False)
class FrameSpring:
    """ArtiSynth FrameSpring (useTransformDC, RotAxisFrameMaterial) between frame C on ``body_A`` and
    frame D on ``body_B`` (poses in the body frames); see the module docstring for the conventions.
    ``normal_C``: unit vector in C coordinates of the axis whose force :meth:`axial_force` returns."""

    name: str
    body_A: str
    body_B: str
    R_CA: np.ndarray
    p_CA: np.ndarray
    R_DB: np.ndarray
    p_DB: np.ndarray
    material: RotAxisFrameMaterial
    normal_C: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    placement: str = "exact"
    prescribed_coupling: bool = True
    fd_step: float = 1e-6
    coupling_columns: str = "dependent"

    def __post_init__(self):
        if self.coupling_columns not in COUPLING_COLUMNS:
            raise ValueError(f"FrameSpring {self.name}: coupling_columns {self.coupling_columns!r}, "
                             f"expected one of {COUPLING_COLUMNS}")
        if self.placement not in PLACEMENTS:
            raise ValueError(f"FrameSpring {self.name}: placement {self.placement!r}, expected one of {PLACEMENTS}")
        n = np.asarray(self.normal_C, float)
        if n.shape != (3,) or abs(np.linalg.norm(n) - 1) > 1e-12:
            raise ValueError(f"FrameSpring {self.name}: normal_C must be a unit 3-vector, got {self.normal_C}")
        for a in ("R_CA", "R_DB"):
            Rm = np.asarray(getattr(self, a), float)
            if Rm.shape != (3, 3) or not np.allclose(Rm.T @ Rm, np.eye(3), atol=1e-12) or np.linalg.det(Rm) <= 0:
                raise ValueError(f"FrameSpring {self.name}: {a} is not a rotation matrix")

    @classmethod
    def at_world_pose(cls, name: str, mb: Multibody, kin: Kinematics, body_A: str, body_B: str,
                      R_W: np.ndarray, p_W: np.ndarray, material: RotAxisFrameMaterial, **kw) -> "FrameSpring":
        """C and D both at the world pose (R_W, p_W) at the configuration ``kin`` (ArtiSynth
        ``setFrames(A, B, T_DW)``): zero displacement there."""
        a, b = mb.body_index(body_A), mb.body_index(body_B)
        R_W, p_W = np.asarray(R_W, float), np.asarray(p_W, float)
        RA, RB = kin.R_WB[a], kin.R_WB[b]
        return cls(name, body_A, body_B, RA.T @ R_W, RA.T @ (p_W - kin.p_WB[a]), RB.T @ R_W,
                   RB.T @ (p_W - kin.p_WB[b]), material, **kw)

    # ---------------------------------------------------------------- kinematics of the frames
    def frames(self, kin: Kinematics, mb: Multibody):
        """World poses (R_C, p_C, R_D, p_D) of the two frames."""
        a, b = mb.body_index(self.body_A), mb.body_index(self.body_B)
        R_C = kin.R_WB[a] @ self.R_CA
        p_C = kin.p_WB[a] + kin.R_WB[a] @ self.p_CA
        R_D = kin.R_WB[b] @ self.R_DB
        p_D = kin.p_WB[b] + kin.R_WB[b] @ self.p_DB
        return R_C, p_C, R_D, p_D

    def state(self, ctx: Context) -> FrameSpringState:
        R_C, p_C, R_D, p_D = self.frames(ctx.kin, ctx.mb)
        mat = self.material
        K = np.asarray(mat.stiffness, float)
        e = R_C.T @ (p_D - p_C)
        phi = pin.log3(R_C.T @ R_D)
        f = K * e
        m = mat.rotary_stiffness * phi
        E = 0.5 * float(e @ (K * e)) + 0.5 * mat.rotary_stiffness * float(phi @ phi)
        return FrameSpringState(e, phi, f, m, float(np.asarray(self.normal_C, float) @ f), E)

    def _twist_jacobians(self, ctx: Context, p_C: np.ndarray, p_D: np.ndarray):
        mb, kin = ctx.mb, ctx.kin
        a, b = mb.body_index(self.body_A), mb.body_index(self.body_B)
        cc = self.coupling_columns == "all"
        return (point_twist_jacobian(mb, kin, a, p_C, self.prescribed_coupling, self.fd_step, cc),
                point_twist_jacobian(mb, kin, b, p_D, self.prescribed_coupling, self.fd_step, cc))

    # ---------------------------------------------------------------- element interface
    def evaluate(self, ctx: Context, tangent: bool = True) -> ElementResult:
        mb, kin = ctx.mb, ctx.kin
        a, b = mb.body_index(self.body_A), mb.body_index(self.body_B)
        n6 = 6 * mb.n_bodies
        R_C, p_C, R_D, p_D = self.frames(kin, mb)
        st = self.state(ctx)
        d = p_D - p_C
        f_w = R_C @ st.f_C
        m_w = R_C @ st.m_C
        exact = self.placement == "exact"
        W_C = np.concatenate([f_w, m_w + (np.cross(d, f_w) if exact else 0.0)])
        W_D = -np.concatenate([f_w, m_w])
        W = np.zeros(n6)
        K = np.zeros((n6, n6)) if tangent else None
        dW_C = dW_D = None
        if tangent:
            dC, dD = self._frame_derivatives(R_C, R_D, d, f_w, m_w, exact)
            G_C, G_D = self._twist_jacobians(ctx, p_C, p_D)
            G = np.vstack([G_C, G_D])                      # (12, 6n): frame twists per δ
            dW_C, dW_D = dC @ G, dD @ G
        add_wrench(W, K, mb, kin, a, p_C, W_C, dW_C)
        add_wrench(W, K, mb, kin, b, p_D, W_D, dW_D)
        return ElementResult(energy=st.energy, W=W, Kbb=K, detail=st)

    def _frame_derivatives(self, R_C, R_D, d, f_w, m_w, exact: bool):
        """∂W_C/∂t and ∂W_D/∂t (6, 12) for the frame twists t = (a_C, ω_C, a_D, ω_D) (world axes,
        at the frame origins; R ← exp(ω) R, p ← p + a):
        δe = R_Cᵀ(a_D − a_C + [d]× ω_C);  δf_w = −[f_w]× ω_C + K_w (a_D − a_C + [d]× ω_C);
        δm_w = −[m_w]× ω_C + k_r R_C J_l⁻¹(φ) R_Cᵀ (ω_D − ω_C);  δ(d × f_w) = −[f_w]× (a_D − a_C) + [d]× δf_w."""
        mat = self.material
        K_w = R_C @ np.diag(np.asarray(mat.stiffness, float)) @ R_C.T
        R_DC = R_C.T @ R_D
        Jl_inv = pin.Jlog3(R_DC) @ R_DC.T                 # left-Jacobian inverse of log at R_DC
        Kr_w = mat.rotary_stiffness * (R_C @ Jl_inv @ R_C.T)
        df = np.hstack([-K_w, -skew(f_w) + K_w @ skew(d), K_w, np.zeros((3, 3))])
        dm = np.hstack([np.zeros((3, 3)), -skew(m_w) - Kr_w, np.zeros((3, 3)), Kr_w])
        dW_D = -np.vstack([df, dm])
        if exact:
            dcouple = skew(d) @ df + np.hstack([skew(f_w), np.zeros((3, 3)), -skew(f_w), np.zeros((3, 3))])
            dm = dm + dcouple
        dW_C = np.vstack([df, dm])
        return dW_C, dW_D

    def axial_force(self, ctx: Context, gradient: bool = True) -> tuple[float, np.ndarray | None]:
        """F_AP = normal_C · f_C [N] (force on A along the normal, in C coordinates; positive when D
        is displaced along +normal_C relative to C) and ∂F_AP/∂δ (6n,) (incl. the prescribed
        coupling if enabled): δF_AP = n_Cᵀ K_t R_Cᵀ (a_D − a_C + [d]× ω_C)."""
        R_C, p_C, R_D, p_D = self.frames(ctx.kin, ctx.mb)
        st = self.state(ctx)
        if not gradient:
            return st.F_AP, None
        g = R_C @ (np.asarray(self.material.stiffness, float) * np.asarray(self.normal_C, float))
        G_C, G_D = self._twist_jacobians(ctx, p_C, p_D)
        d = p_D - p_C
        dF = g @ (G_D[:3] - G_C[:3]) + (g @ skew(d)) @ G_C[3:]
        return st.F_AP, dF

    def damping_matrix(self, ctx: Context) -> np.ndarray:
        """C (6n, 6n): the damping wrench is −C V for the absolute twists V of the dynamic bodies
        (ArtiSynth relative velocity v = R_Cᵀ(v_D − v_C), ω = R_Cᵀ(ω_D − ω_C), material damping
        D_t, d_r; placed like the stiffness wrench). Zero for the default (ArtiSynth) damping 0."""
        mb, kin = ctx.mb, ctx.kin
        n6 = 6 * mb.n_bodies
        C = np.zeros((n6, n6))
        mat = self.material
        if not (np.any(np.asarray(mat.damping, float)) or mat.rotary_damping):
            return C
        a, b = mb.body_index(self.body_A), mb.body_index(self.body_B)
        R_C, p_C, R_D, p_D = self.frames(kin, mb)
        G_C, G_D = self._twist_jacobians(ctx, p_C, p_D)
        D_w = R_C @ np.diag(np.asarray(mat.damping, float)) @ R_C.T
        df = D_w @ (G_D[:3] - G_C[:3])                    # ∂f_w/∂V
        dm = mat.rotary_damping * (G_D[3:] - G_C[3:])      # ∂m_w/∂V (R_C R_Cᵀ = I)
        d = p_D - p_C
        dmC = dm + (skew(d) @ df if self.placement == "exact" else 0.0)
        for body, x, dw in ((a, p_C, np.vstack([df, dmC])), (b, p_D, -np.vstack([df, dm]))):
            if mb.dof_of_body[body] >= 0:           # W_d = Σ Gᵀ (∂wrench/∂V) V = −C V
                C -= carrier_map(mb, kin, body, x).T @ dw
        return C
