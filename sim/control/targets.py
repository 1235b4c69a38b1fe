"""Motion targets of the tracking controller: target frames, their poses at a time, and the lumbar target set.

**Target frame** (ArtiSynth ``TargetFrame``, created by ``MotionTargetTerm.addFrameTarget(src, w)``): a
source frame fixed on a table body (origin at the body-fixed point ``point_ref``, axes those of the body),
a weight w and six sub-weights, one per row in the ArtiSynth twist order (vx, vy, vz, ωx, ωy, ωz), world
axes. A sub-weight 0 drops the component from the cost (ArtiSynth ``subWeights``); ``components`` names
the kept ones.

**Target pose** (:class:`TargetPose`): the pose X_WT = (R_WT, p_WT) the source frame should have and the
target twist V_T (ArtiSynth ``velocity`` property: 0 unless set; probes set only the pose). The
controller reads the poses at t1 (ArtiSynth ``RootModel.advance``: input probes are applied at t1 before
the controllers run).

**Lumbar target set** (Remus et al. 2023, Sect. 2.6, Figure 7B): five target frames, on the thorax and on
the vertebral bodies L2–L5. The thorax frame tracks its three rotations and, to constrain sagittal
displacement without prescribing spinal compression, the x translation of its origin, which sits at the
centre of rotation x = −0.015 m, z = 0.1 m; the thorax rotation is applied about that centre. The vertebral
frames track rotations only, the thorax rotation distributed over the levels by a fixed segmental rhythm
(Sect. 2.8, Figure 8A): vertebra Lk turns by the summed shares of the levels between Lk and S1. The thorax
frame is weighted 15 times higher than the vertebral frames.

Rotations are rotation vectors θ = (lateral x, flexion y, axial z) [rad] in world axes applied on the
reference orientation, R_WT = exp(θ) R_W,ref (for single-plane motions the same as Euler angles).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from sim.bodies.multibody import Kinematics, Multibody

#: rows of a target frame, ArtiSynth TargetFrame / Twist order (linear velocity of the origin, angular velocity)
COMPONENTS = ("vx", "vy", "vz", "wx", "wy", "wz")
#: Remus et al. 2023, Sect. 2.6: the vertebral target frames
VERTEBRAL_TARGETS = ("L2", "L3", "L4", "L5")
#: intervertebral levels from cranial to caudal and the vertebra above each (rhythm shares)
RHYTHM_LEVELS = ("L12", "L23", "L34", "L45", "L51")
_LEVEL_BELOW = {"L1": "L12", "L2": "L23", "L3": "L34", "L4": "L45", "L5": "L51"}


@dataclass(frozen=True, eq=False)
class TargetFrame:
    """A source frame on table body ``body`` with origin at the reference world point ``point_ref`` [m],
    weight and sub-weights (rows :data:`COMPONENTS`)."""

    name: str
    body: str
    point_ref: np.ndarray                    # (3,) origin of the source frame at the reference [m]
    weight: float = 1.0                      # ArtiSynth TargetFrame weight (default 1.0)
    sub_weights: tuple = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0)

    def __post_init__(self):
        object.__setattr__(self, "point_ref", np.asarray(self.point_ref, float).reshape(3))
        sw = tuple(float(x) for x in self.sub_weights)
        if len(sw) != 6 or min(sw) < 0 or self.weight < 0:
            raise ValueError(f"target {self.name}: weight >= 0 and six sub-weights >= 0 expected, "
                             f"got {self.weight}, {self.sub_weights}")
        object.__setattr__(self, "sub_weights", sw)

    @property
    def components(self) -> tuple[str, ...]:
        return tuple(c for c, w in zip(COMPONENTS, self.sub_weights) if w > 0)

    @property
    def row_weights(self) -> np.ndarray:
        """Per-row weights w·subw (ArtiSynth MotionTargetTerm.collectAllWeights)."""
        return self.weight * np.asarray(self.sub_weights)


def sub_weights_for(components) -> tuple:
    """Sub-weights 1 on the named components (subset of :data:`COMPONENTS`), 0 elsewhere."""
    bad = set(components) - set(COMPONENTS)
    if bad:
        raise ValueError(f"unknown target components {sorted(bad)}, expected some of {COMPONENTS}")
    return tuple(1.0 if c in components else 0.0 for c in COMPONENTS)


@dataclass(frozen=True, eq=False)
class TargetPose:
    """Target pose X_WT of a source frame and the target twist (v of the origin, ω; world) [m, rad, m/s, rad/s]."""

    R_WT: np.ndarray
    p_WT: np.ndarray
    V_T: np.ndarray = field(default_factory=lambda: np.zeros(6))


def source_pose(mb: Multibody, kin: Kinematics, target: TargetFrame) -> tuple[np.ndarray, np.ndarray]:
    """World pose (R, p) of a target's source frame at the configuration ``kin``."""
    b = mb.body_index(target.body)
    R = kin.R_WB[b]
    return R, kin.p_WB[b] + R @ (target.point_ref - mb.origin_ref[b])


def rotated_pose(R0: np.ndarray, p0: np.ndarray, theta: np.ndarray, centre: np.ndarray | None = None,
                 V_T: np.ndarray | None = None) -> TargetPose:
    """The pose (R0, p0) turned by the world rotation vector θ about ``centre`` (None: about p0)."""
    Rt = pin.exp3(np.asarray(theta, float))
    c = np.asarray(p0, float) if centre is None else np.asarray(centre, float)
    return TargetPose(Rt @ R0, c + Rt @ (np.asarray(p0, float) - c), np.zeros(6) if V_T is None else np.asarray(V_T))


@dataclass(frozen=True)
class SegmentalRhythm:
    """Shares of the intervertebral levels L1/2 … L5/S1 in the total lumbar rotation [-] (sum 1).
    Default: rhythm R5 of Remus et al. 2023, Sect. 2.8 / Figure 8A (23.4/29.3/25.9/16.0/5.4 %)."""

    shares: tuple = (0.234, 0.293, 0.259, 0.160, 0.054)
    name: str = "R5"

    def __post_init__(self):
        s = np.asarray(self.shares, float)
        if s.shape != (5,) or np.any(s < 0) or abs(s.sum() - 1.0) > 1e-6:
            raise ValueError(f"segmental rhythm {self.name}: five shares >= 0 summing to 1 expected "
                             f"(levels {RHYTHM_LEVELS}), got {self.shares}")

    def fraction(self, vertebra: str) -> float:
        """Rotation of ``vertebra`` relative to S1 as a fraction of the thorax (L1) rotation: the sum of the
        shares of the levels from it down to L5/S1."""
        if vertebra not in _LEVEL_BELOW:
            raise ValueError(f"segmental rhythm: no level below {vertebra!r}, expected one of {tuple(_LEVEL_BELOW)}")
        k = RHYTHM_LEVELS.index(_LEVEL_BELOW[vertebra])
        return float(np.sum(self.shares[k:]))


@dataclass(frozen=True)
class LumbarTargets:
    """The target set of Remus et al. 2023, Sect. 2.6 (SI). Weights: the thorax frame 15 times the vertebral
    frames; the regularisation and damping weights of the controller are quoted relative to the thorax
    target, whose weight is therefore 1."""

    thorax_body: str = "thorax"
    centre: tuple = (-0.015, 0.0, 0.1)           # centre of rotation of the thorax target [m] (world)
    thorax_weight: float = 1.0
    vertebra_weight: float = 1.0 / 15.0
    vertebrae: tuple = VERTEBRAL_TARGETS
    rhythm: SegmentalRhythm = SegmentalRhythm()

    def frames(self, mb: Multibody) -> tuple[TargetFrame, ...]:
        """The five target frames: thorax (ωx, ωy, ωz and vx, origin at the centre of rotation), then the
        vertebrae (ωx, ωy, ωz at their body-frame origins)."""
        out = [TargetFrame(self.thorax_body, self.thorax_body, np.asarray(self.centre, float), self.thorax_weight,
                           sub_weights_for(("vx", "wx", "wy", "wz")))]
        for v in self.vertebrae:
            p = mb.origin_ref[mb.body_index(v)]
            out.append(TargetFrame(v, v, p, self.vertebra_weight, sub_weights_for(("wx", "wy", "wz"))))
        return tuple(out)

    def poses(self, frames, reference: Mapping, theta: np.ndarray) -> dict:
        """Target poses for the thorax rotation vector θ (3,) [rad]: the thorax reference pose turned about
        the centre, each vertebra's reference pose turned by rhythm fraction × θ about its own origin.
        ``reference``: target name -> (R, p) of the source frame at the reference state
        (:func:`reference_poses`)."""
        theta = np.asarray(theta, float).reshape(3)
        out = {}
        for f in frames:
            R0, p0 = reference[f.name]
            if f.name == self.thorax_body:
                out[f.name] = rotated_pose(R0, p0, theta, np.asarray(self.centre, float))
            else:
                out[f.name] = rotated_pose(R0, p0, self.rhythm.fraction(f.body) * theta)
        return out


def reference_poses(mb: Multibody, kin: Kinematics, frames) -> dict:
    """Target name -> source pose (R, p) at the configuration ``kin`` (the reference state)."""
    return {f.name: tuple(np.array(x) for x in source_pose(mb, kin, f)) for f in frames}


@dataclass(frozen=True, eq=False)
class AngleTrajectory:
    """Thorax rotation vector θ(t) [rad], piecewise linear through samples (times_s (k,), theta_rad (k,3));
    constant beyond the ends."""

    times_s: np.ndarray
    theta_rad: np.ndarray

    def __post_init__(self):
        t = np.asarray(self.times_s, float).reshape(-1)
        th = np.asarray(self.theta_rad, float).reshape(len(t), 3)
        if len(t) == 0 or np.any(np.diff(t) <= 0):
            raise ValueError("angle trajectory: strictly increasing sample times expected")
        object.__setattr__(self, "times_s", t)
        object.__setattr__(self, "theta_rad", th)

    def __call__(self, t: float) -> np.ndarray:
        return np.array([np.interp(t, self.times_s, self.theta_rad[:, k]) for k in range(3)])
