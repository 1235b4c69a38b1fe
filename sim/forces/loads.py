"""External loads with a ramp factor λ ∈ [0, 1] (spec §5.2).

* ``moment_Nm`` — a pure moment (world-fixed, as ArtiSynth frame wrenches are, spec §8.11) on a
  vertebra (default L1). For a pure moment the reference point is irrelevant; it is nominally
  applied in the vertebral-body-COM load frame of that vertebra, whose axes are given by
  :func:`moment_in_load_frame`. Sign convention (spec §5.2): +M_y flexion, −M_y extension,
  +M_x right lateral bending, +M_z axial rotation to the left.
* ``follower_N`` — total follower load F_FL; tension F_FL/2 per side through the 6 body-fixed
  particles (a path force with potential T·l, see sim.forces.springs).
* ``point_forces`` — world-fixed forces at body-fixed points.
* Gravity and ligament pre-tension are *not* ramped: they define the reference (settled) state.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.bodies.multibody import VERTEBRAE, Kinematics, skew


@dataclass(frozen=True)
class PointForce:
    body: str
    point_ref: tuple          # world point at the reference configuration [m]
    force: tuple              # world force [N]


@dataclass(frozen=True)
class LoadCase:
    name: str = "unloaded"
    moment_Nm: tuple = (0.0, 0.0, 0.0)        # world moment [N m]
    moment_body: str = "L1"
    follower_N: float = 0.0
    point_forces: tuple = field(default_factory=tuple)
    follower_ramped: bool = True              # False: the follower load is held at full value (phase 2)


def moment_in_load_frame(model, magnitude_Nm: float, direction: str, body: str = "L1") -> tuple:
    """World moment vector for a moment about an axis of the body's load frame at the reference.

    ``direction``: flexion (+y), extension (−y), right_lateral_bending (+x), left_lateral_bending (−x),
    left_axial_rotation (+z), right_axial_rotation (−z) — spec §5.2 sign table.
    """
    axes = {"flexion": (1, 1.0), "extension": (1, -1.0), "right_lateral_bending": (0, 1.0),
            "left_lateral_bending": (0, -1.0), "left_axial_rotation": (2, 1.0), "right_axial_rotation": (2, -1.0)}
    if direction not in axes:
        raise ValueError(f"unknown moment direction {direction!r}, expected one of {sorted(axes)}")
    k, s = axes[direction]
    R0 = model.frames[body][1]
    return tuple(float(x) for x in s * magnitude_Nm * R0[:, k])


def external_wrenches(model, kin: Kinematics, load: LoadCase, lam: float):
    """Stacked body wrenches (6nb,) of the ramped moment and point forces and their tangent −∂W/∂δ."""
    mb = model.mb
    nb = mb.n_bodies
    W = np.zeros(6 * nb)
    K = np.zeros((6 * nb, 6 * nb))
    i = mb.dof_of_body[VERTEBRAE.index(load.moment_body)]
    if i >= 0:
        W[6 * i + 3:6 * i + 6] += lam * np.asarray(load.moment_Nm, float)
    for pf in load.point_forces:
        b = VERTEBRAE.index(pf.body)
        i = mb.dof_of_body[b]
        if i < 0:
            continue
        r = kin.R[b] @ (np.asarray(pf.point_ref, float) - mb.origin_ref[b])
        f = lam * np.asarray(pf.force, float)
        W[6 * i:6 * i + 3] += f
        W[6 * i + 3:6 * i + 6] += np.cross(r, f)
        K[6 * i + 3:6 * i + 6, 6 * i + 3:6 * i + 6] -= skew(f) @ skew(r)
    return W, K


def load_scales(load: LoadCase, lam: float) -> dict:
    """Tension scale of the load-driven strand sets (the follower load: T = λ F_FL / 2 per side)."""
    return {"FL": (lam if load.follower_ramped else 1.0) * float(load.follower_N)}
