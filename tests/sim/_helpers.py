"""Helpers of the sim tests: the L4/5 segment options, and facets pushed into contact with their articular process."""
import numpy as np

from sim.bodies.multibody import kinematics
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
