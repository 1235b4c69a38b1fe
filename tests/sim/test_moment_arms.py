"""Moment arms about a disc centre: analytic straight paths, frozen vs re-solved wrapping, left/right symmetry."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from _paths_helpers import neutral, rows, table_multibody
from sim.bodies.multibody import Body, build_multibody, kinematics
from sim.muscles.moment_arms import (AXES, METHODS, MomentArmOptions, block_bodies, moment_arm_table,
                                     posed_kinematics, pose_sweep, straight_moment_arm)
from preprocessing.muscle_model.auxiliary_bodies import load_auxiliary_bodies
from sim.muscles.paths import Obstacle, build_path_set, obstacles_from_table
from sim.muscles.wrapping import solve_wrapping

sys.path.insert(0, str(Path(__file__).parents[1] / "preprocessing"))
from test_muscle_outputs import model  # noqa: E402,F401  (the exported model, built once per module)

I3 = np.eye(3) * 1e-3


def _two_body(extra=()):
    """S1 fixed at the origin, L4 and L5 dynamic (L4 on L5) - the block above L4/5 is L1..L4 -> L4 here."""
    bodies = [Body("L5", "dynamic", np.array([0.0, 0.0, 0.03]), mass=1.0, inertia=I3),
              Body("L4", "dynamic", np.array([0.01, 0.0, 0.07]), mass=1.0, inertia=I3, parent="L5"),
              Body("S1", "fixed", np.zeros(3))] + list(extra)
    return build_multibody(bodies)


def test_straight_two_point_muscle_matches_analytic_moment_arm():
    mb = _two_body()
    p0, p1 = np.array([-0.04, 0.02, 0.01]), np.array([-0.05, 0.03, 0.10])      # on L5 (below) and L4 (block)
    table = pd.DataFrame(rows("m", [("L5", p0, False), ("L4", p1, False)]))
    paths = build_path_set(table, mb)
    kin = neutral(mb)
    centre = np.array([0.005, 0.001, 0.05])
    opts = MomentArmOptions(levels=("L45",), poses_deg=(-10.0, 0.0, 10.0), step_deg=0.25, carried=())
    for ax, e in AXES.items():
        for s in pose_sweep(paths, mb, kin, solve_wrapping(paths, kin), centre, "L45", ax, opts):
            R = kinematics(mb, mb.model.createData(), s.kin.q)
            a = R.p_WB[mb.index["L4"]] + R.R_WB[mb.index["L4"]] @ (p1 - mb.origin_ref[mb.index["L4"]])
            exact = straight_moment_arm(p0, a, centre, e)
            assert abs(s.arms["frozen"][0] - exact) < 1e-12
            for meth in ("central", "central_fixed_prescribed"):
                assert abs(s.arms[meth][0] - exact) < 1e-6          # central difference, O(h^2)
            assert abs(s.lengths[0] - np.linalg.norm(a - p0)) < 1e-14
    # the pose is the exact rigid rotation of the block about the centre (angle and fixed centre)
    k = posed_kinematics(mb, mb.model.createData(), kin, ("L4",), centre, AXES["flexion"], np.deg2rad(10.0))
    i = mb.index["L4"]
    assert np.allclose(k.R_WB[i], np.array([[np.cos(0.1745329), 0, np.sin(0.1745329)], [0, 1, 0],
                                            [-np.sin(0.1745329), 0, np.cos(0.1745329)]]), atol=1e-6)
    assert np.allclose(k.p_WB[i] - centre, k.R_WB[i] @ (kin.p_WB[i] - centre), atol=1e-15)
    assert np.allclose(k.p_WB[mb.index["L5"]], kin.p_WB[mb.index["L5"]], atol=1e-15)


def test_frozen_equals_resolved_around_a_cylinder():
    """A path from the fixed sacrum around a cylinder on it to the block: the frozen J_l twist equals the
    re-solved central difference (envelope argument), and both equal the analytic moment arm of the
    wrapped path, whose last straight piece is tangent to the cylinder."""
    mb = _two_body()
    cyl = Obstacle("cyl", "cylinder", "S1", np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]),   # axis = world y
                   np.array([-0.055, 0.0, 0.05]), radius_m=0.02)
    p0, p1 = np.array([-0.06, 0.0, -0.02]), np.array([-0.06, 0.0, 0.12])     # 5 mm posterior of the axis
    table = pd.DataFrame(rows("w", [("S1", p0, False), ("L4", p1, False)], wrap="cyl:-1:-1"))
    paths = build_path_set(table, mb, [cyl])
    kin = neutral(mb)
    ws = solve_wrapping(paths, kin, None)
    assert (ws.knot_contact >= 0).sum() > 5
    centre = np.array([0.0, 0.0, 0.05])
    opts = MomentArmOptions(levels=("L45",), axes=("flexion",), poses_deg=(-5.0, 0.0, 5.0), step_deg=0.5,
                            carried=())
    for s in pose_sweep(paths, mb, kin, ws, centre, "L45", "flexion", opts):
        fr, cd = s.arms["frozen"][0], s.arms["central"][0]
        assert abs(fr - cd) < 1e-4, (s.pose_deg, fr, cd)       # 0.1 mm: wrap-solve tolerance
        assert abs(s.arms["central_fixed_prescribed"][0] - cd) < 1e-12
        # analytic: the path leaves the cylinder along the tangent from the insertion; r = e . (u x (p1 - c))
        i = mb.index["L4"]
        a = s.kin.p_WB[i] + s.kin.R_WB[i] @ (p1 - mb.origin_ref[i])
        o = cyl.p_BO
        d = a - o
        dxz = np.array([d[0], d[2]])
        rho = np.linalg.norm(dxz)
        beta = np.arccos(0.02 / rho)
        # tangent point on the posterior-facing side the path wraps around (x < centre), both candidates
        best = None
        for sg in (1.0, -1.0):
            ang = np.arctan2(dxz[1], dxz[0]) + sg * beta
            t = o + 0.02 * np.array([np.cos(ang), 0.0, np.sin(ang)])
            if best is None or t[0] < best[0]:
                best = t
        u = (a - best) / np.linalg.norm(a - best)
        exact = straight_moment_arm(a - u, a, centre, AXES["flexion"])
        assert abs(cd - exact) < 5e-4, (s.pose_deg, cd, exact)


@pytest.fixture(scope="module")
def real(model, data_dir):
    full, params, d = model
    table = pd.read_csv(d / "muscle_table.csv", keep_default_na=False, na_values=[""])
    mb = table_multibody(table)
    paths = build_path_set(table, mb, obstacles_from_table(load_auxiliary_bodies(data_dir / "auxiliary_bodies.csv"), mb))
    first = table.groupby("fascicle", sort=False).first()
    return paths, mb, [first.loc[n, "group"] for n in paths.names], [first.loc[n, "side"] for n in paths.names]


def test_left_right_symmetry_on_the_real_model(real):
    paths, mb, groups, sides = real
    kin = neutral(mb)
    ws = solve_wrapping(paths, kin, None)
    c = 0.5 * (mb.origin_ref[mb.index["L4"]] + mb.origin_ref[mb.index["L5"]]) * np.array([1.0, 0.0, 1.0])
    opts = MomentArmOptions(levels=("L45",), poses_deg=(0.0,), carried=())
    tab = moment_arm_table(paths, mb, kin, ws, {"L45": c}, groups, sides, opts)
    assert set(tab["method"]) == set(METHODS)
    assert len(tab) == paths.n_muscles * 3 * len(METHODS)
    assert block_bodies(mb, "L45") == ("L1", "L2", "L3", "L4")
    piv = tab.pivot_table(index=["fascicle", "axis", "method"], values="moment_arm_m")["moment_arm_m"]
    names = [n for n in paths.names if n.endswith("_r")]
    sign = {"flexion": 1.0, "lateral_bending": -1.0, "axial_rotation": -1.0}
    worst = 0.0
    for n in names:
        mirror = n[:-2] + "_l"
        for ax, sg in sign.items():
            for meth in ("central", "frozen"):
                a, b = piv[(n, ax, meth)], piv[(mirror, ax, meth)]
                worst = max(worst, abs(a - sg * b))
    assert worst < 2e-4, worst
    # unwrapped fascicles: frozen = re-solved to the difference error O(h^2)
    t = tab[~tab["wrapped"]].pivot_table(index=["fascicle", "axis"], columns="method", values="moment_arm_m")
    assert (t["frozen"] - t["central"]).abs().max() < 1e-5
