"""The force-element interface summed by the solver's assembly (sim.solver.newton.assemble).

A **force element** contributes generalised forces to the unknowns. Two families share one result
type, :class:`ElementResult`:

* *point elements* act on the points of a block (FE solid, strands, facet contact, nodal gravity):
  ``evaluate(ctx, X, tangent)`` with X the block's current point positions (np, 3);
* *body elements* act on the dynamic bodies directly (body gravity, applied moments and point
  forces): ``evaluate(ctx, tangent)``, results in the global 6n absolute-twist layout.

Each returns the forces (point forces f, and/or body wrenches W: world force, moment about the
body frame origin), the tangent −∂(f, W)/∂(X, δ), the energy where the element has a potential
(else 0), and ``d_inputs``: the derivative of its forces with respect to named per-call inputs
("load_factor"; "excitations" for muscle-like elements), each with a trailing input axis.

Per-call inputs are a frozen :class:`StepInputs`; the load case and the body poses come in the
:class:`Context`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from sim import fe


@dataclass(frozen=True)
class StepInputs:
    """Inputs of one residual evaluation / solver call."""

    load_factor: float = 0.0                   # ramp factor λ of the applied loads [-]
    time: float = 0.0                          # [s]
    h: float = 0.0                             # time step [s] (0: static)
    excitations: np.ndarray = field(default_factory=lambda: np.zeros(0))   # (m,) [-], empty for the passive model

    @property
    def n_excitations(self) -> int:
        return int(np.size(self.excitations))


@dataclass(frozen=True)
class Context:
    """Everything an element may read besides its own geometry (no mutable state)."""

    kin: object                                # sim.bodies.multibody.Kinematics
    mb: object                                 # sim.bodies.multibody.Multibody
    load: object                               # sim.forces.loads.LoadCase
    inputs: StepInputs
    fe_executor: object = None                 # optional concurrent.futures executor for sim.fe.evaluate


@dataclass
class ElementResult:
    energy: float = 0.0
    f: np.ndarray | None = None                # (np,3) point forces [N]
    K: sp.spmatrix | None = None               # (3np,3np) −∂f/∂X
    bodies: tuple = ()                         # point elements: table bodies of the direct terms below
    W: np.ndarray | None = None                # (6k,) direct body wrenches (body elements: (6n,) global)
    Kxb: np.ndarray | None = None              # (3np,6k) −∂f/∂δ_b
    Kbx: np.ndarray | None = None              # (6k,3np) −∂W/∂X
    Kbb: np.ndarray | None = None              # (6k,6k) −∂W/∂δ_b
    d_inputs: dict = field(default_factory=dict)   # name -> (df (np,3,m) | None, dW (6k,m) | None)
    detail: object = None                      # element-specific result (for outputs)


class InvertedElementError(RuntimeError):
    def __init__(self, block: str, elements):
        self.block = block
        self.elements = np.asarray(elements)
        super().__init__(f"{block}: element(s) with det F <= 0: {self.elements[:10].tolist()}"
                         + (" ..." if self.elements.size > 10 else ""))


def pad_square(K: sp.csr_matrix, n: int) -> sp.csr_matrix:
    """Embed a square CSR matrix as the leading block of an n × n one."""
    if K.shape[0] == n:
        return K
    indptr = np.concatenate([K.indptr, np.full(n - K.shape[0], K.indptr[-1])])
    return sp.csr_matrix((K.data, K.indices, indptr), shape=(n, n))


@dataclass(frozen=True, eq=False)
class SolidElement:
    """Hyperelastic FE continuum (sim.fe) on the first ``solid.n_nodes`` points of a block."""

    name: str
    solid: object                              # sim.fe.SolidModel
    block: str                                 # block name, for messages

    def evaluate(self, ctx: Context, X: np.ndarray, tangent: bool = True) -> ElementResult:
        n_fe = self.solid.n_nodes
        res = fe.evaluate(self.solid, X[:n_fe], tangent=tangent, executor=ctx.fe_executor)
        if not res.ok:
            raise InvertedElementError(self.block, np.asarray(self.solid.element_ids)[res.inverted])
        f = np.zeros_like(X)
        f[:n_fe] -= res.f_int.reshape(-1, 3)
        K = pad_square(res.K, 3 * len(X)) if tangent else None
        return ElementResult(energy=res.energy, f=f, K=K, detail=res)
