"""Helpers of the musculotendon path tests: small body tables and a body table for the real muscle table."""
from __future__ import annotations

import numpy as np
import pandas as pd

from sim.bodies.multibody import Body, build_multibody, kinematics

TABLE_BODIES = ("L1", "L2", "L3", "L4", "L5", "thorax", "humerus_r", "humerus_l", "sacrum", "pelvis", "abdominal_plate")


def table_multibody(table: pd.DataFrame):
    """Body table of the muscle table's bodies: L1-L5 dynamic, thorax welded to L1, humeri welded to the
    thorax, sacrum and pelvis fixed, abdominal plate welded to the sacrum. Origins: the mean of each body's
    path points (any origin gives the same paths; r = p_ref - origin_ref)."""
    org = {b: g[["x_m", "y_m", "z_m"]].to_numpy(float).mean(0) for b, g in table.groupby("body")}
    I = np.eye(3) * 0.01
    bodies = [Body(f"L{i}", "dynamic", org[f"L{i}"], mass=1.0, inertia=I) for i in range(1, 6)]
    bodies += [Body("thorax", "welded", org["thorax"], parent="L1"),
               Body("humerus_r", "welded", org["humerus_r"], parent="thorax"),
               Body("humerus_l", "welded", org["humerus_l"], parent="thorax"),
               Body("sacrum", "fixed", org["sacrum"]), Body("pelvis", "fixed", org["pelvis"]),
               Body("abdominal_plate", "welded", org["abdominal_plate"], parent="sacrum")]
    return build_multibody(bodies)


def neutral(mb):
    return kinematics(mb, mb.model.createData(), mb.neutral())


def rows(name, points, wrap=""):
    """Muscle-table rows of one fascicle from [(body, xyz, is_via), ...]."""
    return [dict(fascicle=name, point_index=i, n_points=len(points), body=b, is_via=v, x_m=p[0], y_m=p[1], z_m=p[2],
                 wrap_surfaces=wrap) for i, (b, p, v) in enumerate(points)]
