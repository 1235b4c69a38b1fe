"""Small synthetic body tables for the frame-spring and intra-abdominal-pressure tests: a fixed pelvis,
a dynamic L1 carrying a welded thorax, a prescribed abdominal plate AP following the thorax by a
nonlinear callback, a dynamic plate AP_IAP at AP, and a variant with AP dynamic."""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from sim.bodies.multibody import Body, apply_increment, build_multibody, kinematics
from sim.forces.elements import Context, StepInputs

O_PELVIS = np.array([0.0, 0.0, 0.0])
O_L1 = np.array([-0.01, 0.0, 0.25])
O_THORAX = np.array([0.0, 0.0, 0.36])
O_AP = np.array([0.12, 0.0, 0.14])
S_AP = np.array([0.02, 0.01, 0.06])          # lever of the plate's rotation in the callback [m]


def ap_pose(index: dict):
    """AP pose callback: half the thorax rotation, 0.4 of its displacement, plus a rotation lever
    (identity pose at the reference)."""
    th = index["thorax"]

    def pose(R, p):
        Rh = pin.exp3(0.5 * pin.log3(R[th]))
        return Rh, O_AP + 0.4 * (p[th] - O_THORAX) + Rh @ S_AP - S_AP
    return pose


def table(ap_kind: str = "prescribed"):
    names = ["pelvis", "L1", "thorax", "AP", "AP_IAP"]
    index = {n: i for i, n in enumerate(names)}
    I = np.diag([0.1, 0.12, 0.05])
    bodies = [Body("pelvis", "fixed", O_PELVIS),
              Body("L1", "dynamic", O_L1, mass=2.0, inertia=0.01 * I),
              Body("thorax", "welded", O_THORAX, mass=20.0, inertia=I, parent="L1"),
              Body("AP", ap_kind, O_AP, mass=0.1 if ap_kind == "dynamic" else 0.0,
                   inertia=1e-4 * I if ap_kind == "dynamic" else None,
                   pose=ap_pose(index) if ap_kind == "prescribed" else None),
              Body("AP_IAP", "dynamic", O_AP, mass=1e-3, inertia=1e-6 * I)]
    return build_multibody(bodies)


def context(mb, q) -> Context:
    return Context(kinematics(mb, mb.model.createData(), q), mb, None, StepInputs())


def reference(mb) -> Context:
    return context(mb, mb.neutral())


def moved(mb, ctx: Context, delta) -> Context:
    return context(mb, apply_increment(mb, ctx.kin, np.asarray(delta, float)))


def random_delta(mb, rng, trans=0.01, rot=0.08):
    d = np.zeros(6 * mb.n_bodies)
    for i in range(mb.n_bodies):
        d[6 * i:6 * i + 3] = rng.uniform(-trans, trans, 3)
        d[6 * i + 3:6 * i + 6] = rng.uniform(-rot, rot, 3)
    return d


def fd_tangent(element, mb, ctx: Context, eps=1e-6, fn=None):
    """−∂W/∂δ by central differences of W (or of ``fn(ctx)``) under exact absolute increments."""
    fn = fn or (lambda c: element.evaluate(c, tangent=False).W)
    n6 = 6 * mb.n_bodies
    cols = []
    for j in range(n6):
        e = np.zeros(n6)
        e[j] = eps
        cols.append(-(fn(moved(mb, ctx, e)) - fn(moved(mb, ctx, -e))) / (2 * eps))
    return np.stack(cols, axis=-1)


def fd_gradient(fn, mb, ctx: Context, eps=1e-6):
    """∂fn/∂δ (scalar fn) by central differences."""
    return -fd_tangent(None, mb, ctx, eps, fn=lambda c: np.atleast_1d(fn(c)))[0]
