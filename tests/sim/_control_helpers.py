"""Helpers of the controller tests: a one-body rotational plant driven by two antagonistic torque exciters.

Body B (dynamic, frame origin at 0) is held in translation by a stiff origin spring and in rotation by a
linear rotational spring W_ω = −k_r log(R_WB); two exciters apply world moments linear in e, +M0 e0 and
−M1 e1 about y. The plant's one-step response is linear in e, so the controller's linearisation is exact.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from sim.bodies import multibody as mbm
from sim.forces.elements import Context, ElementResult
from sim.model.spine import SpineModel, SpineOptions

from _helpers import OriginSpring  # noqa: F401  (tests/sim helper module; re-exported for the controller tests)


@dataclass(frozen=True, eq=False)
class RotationSpring:
    """W_ω = −k log(R_WB) (rest orientation: identity); K = k Jlog3(R) Rᵀ (exact for R ← exp(δθ) R)."""

    body: int
    k: float
    name: str = "rotation spring"

    def evaluate(self, ctx: Context, tangent: bool = True) -> ElementResult:
        n = ctx.mb.n_bodies
        i = ctx.mb.dof_of_body[self.body]
        R = ctx.kin.R_WB[self.body]
        w = pin.log3(R)
        W = np.zeros(6 * n)
        W[6 * i + 3:6 * i + 6] = -self.k * w
        K = np.zeros((6 * n, 6 * n))
        K[6 * i + 3:6 * i + 6, 6 * i + 3:6 * i + 6] = self.k * pin.Jlog3(R) @ R.T
        return ElementResult(energy=0.5 * self.k * float(w @ w), W=W, Kbb=K if tangent else None)


@dataclass(frozen=True, eq=False)
class ExcitedMoment:
    """World moments B e on a body (B (3, m) [N m per unit excitation]); d/de reported as "excitations"."""

    body: int
    B: np.ndarray
    name: str = "excited moment"

    def evaluate(self, ctx: Context, tangent: bool = True) -> ElementResult:
        n, m = ctx.mb.n_bodies, self.B.shape[1]
        i = ctx.mb.dof_of_body[self.body]
        e = np.asarray(ctx.inputs.excitations, float)
        W = np.zeros(6 * n)
        W[6 * i + 3:6 * i + 6] = self.B @ (e if e.size else np.zeros(m))
        dW = np.zeros((6 * n, m))
        dW[6 * i + 3:6 * i + 6] = self.B
        return ElementResult(W=W, Kbb=np.zeros((6 * n, 6 * n)) if tangent else None,
                             d_inputs={"excitations": (None, dW)})


@dataclass(frozen=True)
class Plant:
    inertia_y: float = 0.02          # kg m²
    k_rot: float = 50.0              # N m/rad
    k_trans: float = 1.0e4           # N/m
    M0: float = 20.0                 # agonist moment at e = 1 [N m] (+y)
    M1: float = 10.0                 # antagonist moment at e = 1 [N m] (−y)
    damping_rot: float = 0.0         # body-table rotational damping [N m s/rad]


def rotational_plant(p: Plant = Plant()) -> SpineModel:
    body = mbm.Body("B", "dynamic", np.zeros(3), mass=2.0, com_ref=np.zeros(3),
                    inertia=np.diag([0.01, p.inertia_y, 0.03]), damping=(0.0, p.damping_rot))
    ground = mbm.Body("G", "fixed", np.array([0.0, 0.0, -0.1]))
    mb = mbm.build_multibody([body, ground], gravity=np.zeros(3))
    B = np.array([[0.0, 0.0], [p.M0, -p.M1], [0.0, 0.0]])
    elements = (OriginSpring(0, p.k_trans, np.zeros(3)), RotationSpring(0, p.k_rot), ExcitedMoment(0, B))
    return SpineModel(mb, (), elements, SpineOptions(gravity=False), {}, {}, {}, {})
