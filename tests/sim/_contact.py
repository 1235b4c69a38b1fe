"""Test helper of the sim tests: push the free facet nodes into contact with their articular process."""
import numpy as np

from sim.bodies.multibody import kinematics
from sim.solver import newton as solver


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
