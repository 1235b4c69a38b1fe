"""Helpers of the sim tests: the L4/5 segment options, facets pushed into contact with their articular process,
a linear spring on a body origin (a body force element with a potential)."""
from dataclasses import dataclass

import numpy as np

from sim.bodies.multibody import kinematics
from sim.forces.elements import Context, ElementResult
from sim.model.spine import SpineOptions
from sim.solver import newton as solver


def segment_options(cache, **kw) -> SpineOptions:
    """L4/5 segment, L4 dynamic, no follower path, 0.5 mm SDF grid (fast to build)."""
    base = dict(levels=("L45",), dynamic=("L4",), follower=False, sdf_spacing_m=0.5e-3, sdf_cache_dir=cache)
    base.update(kw)
    return SpineOptions(**base)


def push_facets_into_contact(model, st, depth):
    """The state with every contact node of every facet moved ``depth`` [m] beyond the SDF zero level."""
    kin = kinematics(model.mb, model.mb.model.createData(), st.q)
    u = [x.copy() for x in st.u]
    for i, blk in enumerate(model.blocks):
        if blk.contact is None:
            continue
        X = solver.block_positions(model, blk, kin, u[i])
        R, o = kin.R_WB[blk.contact.body], kin.p_WB[blk.contact.body]
        d, g, _ = blk.contact.grid.evaluate((X[blk.contact.nodes] - o) @ R)
        pos = np.searchsorted(blk.free, blk.contact.nodes)
        u[i][pos] -= (d + depth)[:, None] * (g @ R.T)
    assert any(blk.contact is not None for blk in model.blocks), "model without facet contact"
    return st.replace(u=tuple(u))


@dataclass(frozen=True, eq=False)
class OriginSpring:
    """W = −k (p − p0) on a body's frame origin."""

    body: int
    k: float
    p0: np.ndarray
    name: str = "spring"

    def evaluate(self, ctx: Context, tangent: bool = True) -> ElementResult:
        n = ctx.mb.n_bodies
        i = ctx.mb.dof_of_body[self.body]
        d = ctx.kin.p_WB[self.body] - self.p0
        W = np.zeros(6 * n)
        W[6 * i:6 * i + 3] = -self.k * d
        K = np.zeros((6 * n, 6 * n))
        K[6 * i:6 * i + 3, 6 * i:6 * i + 3] = self.k * np.eye(3)
        return ElementResult(energy=0.5 * self.k * float(d @ d), W=W, Kbb=K if tangent else None)
