"""Knot-strand wrapping: lengths against exact geodesics (helical on a cylinder, great circle on a sphere),
no knot inside an obstacle, wrapping only lengthens, the frozen-piece J_l against re-solved lengths,
warm-start continuity, and the real muscle table (counts, solve, cost)."""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from _paths_helpers import neutral, rows, table_multibody
from sim.bodies.multibody import Body, apply_increment, build_multibody, kinematics
from preprocessing.muscle_model.auxiliary_bodies import load_auxiliary_bodies
from sim.muscles.paths import Obstacle, build_path_set, evaluate_paths, obstacles_from_table
from sim.muscles.wrapping import path_geometry, solve_wrapping, surface_query

sys.path.insert(0, str(Path(__file__).parents[1] / "preprocessing"))
from test_muscle_outputs import model  # noqa: E402,F401  (the exported model, built once per module)

R_CYL = 0.085          # Remus et al. 2023 Table 1: lumbar wrapping cylinder radius


def _mb():
    return build_multibody([Body("ground", "fixed", np.zeros(3)),
                            Body("A", "dynamic", np.zeros(3), mass=1.0, inertia=np.eye(3) * 0.01)])


def _one(mb, p0, p1, obstacle):
    df = pd.DataFrame(rows("m", [("ground", p0, False), ("A", p1, False)], wrap=f"{obstacle.name}:-1:-1"))
    return build_path_set(df, mb, [obstacle])


def helical_geodesic(p0, p1, r):
    """Shortest path around an infinite cylinder (axis z): tangent lines + helix, straight when developed."""
    rho0, rho1 = np.hypot(*p0[:2]), np.hypot(*p1[:2])
    gamma = np.arccos(np.clip(p0[:2] @ p1[:2] / (rho0 * rho1), -1, 1))
    theta = gamma - np.arccos(r / rho0) - np.arccos(r / rho1)
    Lp = np.sqrt(rho0 ** 2 - r ** 2) + np.sqrt(rho1 ** 2 - r ** 2) + r * theta
    return float(np.hypot(Lp, p1[2] - p0[2])), theta


def great_circle_geodesic(p0, p1, R):
    gamma = np.arccos(np.clip(p0 @ p1 / (np.linalg.norm(p0) * np.linalg.norm(p1)), -1, 1))
    a0, a1 = np.linalg.norm(p0), np.linalg.norm(p1)
    theta = gamma - np.arccos(R / a0) - np.arccos(R / a1)
    return float(np.sqrt(a0 ** 2 - R ** 2) + np.sqrt(a1 ** 2 - R ** 2) + R * theta), theta


CYL_CASES = [([0.2, 0.03, -0.03], [-0.15, -0.02, 0.08]), ([0.15, -0.1, 0.05], [-0.12, 0.11, -0.06]),
             ([0.0, 0.25, 0.0], [0.02, -0.2, 0.1])]


@pytest.mark.parametrize("p0,p1", CYL_CASES)
def test_cylinder_wrap_matches_helical_geodesic(p0, p1):
    mb = _mb()
    p0, p1 = np.array(p0), np.array(p1)
    ob = Obstacle("cyl", "cylinder", "ground", np.eye(3), np.zeros(3), radius_m=R_CYL)
    ps = _one(mb, p0, p1, ob)
    kin = neutral(mb)
    ws = solve_wrapping(ps, kin, None)
    L_geo, theta = helical_geodesic(p0, p1, R_CYL)
    assert theta > 0.3                                   # a real wrap
    assert ws.converged.all()
    ev = evaluate_paths(path_geometry(ps, ws), mb, kin)
    print(f"\ncylinder: {ps.wseg_knots[0]} knots, {ws.iterations[0]} iterations, "
          f"knot length - geodesic {(ev.lengths[0] - L_geo) * 1e3:+.4f} mm")
    assert abs(ev.lengths[0] - L_geo) <= 1e-4
    assert ev.lengths[0] > np.linalg.norm(p1 - p0)
    # no knot inside beyond the penalty depth K_w h² / (K_c r) (a few µm)
    h = ws.polyline_length_m[0] / (ps.wseg_knots[0] + 1)
    assert ws.knot_distance.min() > -3 * h * h / (10.0 * R_CYL)
    # A/B tangent points on the surface, pieces tangent to it
    assert len(ws.run_wseg) == 1
    for P, Q in ((ws.A_W[0], p0), (ws.B_W[0], p1)):
        assert np.hypot(*P[:2]) == pytest.approx(R_CYL, abs=1e-9)
        assert abs((Q - P)[:2] @ P[:2]) < 1e-3 * np.linalg.norm(Q - P)


def test_sphere_wrap_matches_great_circle():
    mb = _mb()
    R = 0.1
    ob = Obstacle("ball", "ellipsoid", "ground", np.eye(3), np.zeros(3), semi_axes_m=[R, R, R])
    p0, p1 = np.array([0.18, 0.05, 0.02]), np.array([-0.16, -0.02, 0.07])
    ps = _one(mb, p0, p1, ob)
    kin = neutral(mb)
    ws = solve_wrapping(ps, kin, None)
    L_geo, theta = great_circle_geodesic(p0, p1, R)
    assert theta > 0.3 and ws.converged.all()
    L = evaluate_paths(path_geometry(ps, ws), mb, kin).lengths[0]
    print(f"\nsphere: {ps.wseg_knots[0]} knots, {ws.iterations[0]} iterations, length - great circle "
          f"{(L - L_geo) * 1e3:+.4f} mm")
    assert abs(L - L_geo) <= 1e-4


def test_ellipsoid_distance_and_normal():
    """Eberly nearest point: distance of points on the normal line of a surface point is the offset."""
    e = np.array([0.1, 0.14, 0.21])
    rng = np.random.default_rng(1)
    u = rng.normal(size=(50, 3))
    xs = u / np.sqrt(np.sum((u / e) ** 2, axis=1))[:, None]          # surface points
    nrm = xs / e ** 2
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    off = rng.uniform(-0.02, 0.02, 50)      # |offset| below the smallest curvature radius, inside x²/a²+.. < 2
    d, n, _ = surface_query(np.ones(50, int), np.tile(e, (50, 1)), xs + off[:, None] * nrm)
    np.testing.assert_allclose(d, off, atol=1e-10)
    np.testing.assert_allclose(n, nrm, atol=1e-8)


def test_frozen_jacobian_matches_resolved_wrapped_length_and_warm_start():
    """J_l of the frozen pieces is the derivative of the re-solved wrapped length (frictionless envelope);
    a warm-started 10-iteration solve after a small motion continues the path."""
    mb = _mb()
    ob = Obstacle("cyl", "cylinder", "ground", np.eye(3), np.zeros(3), radius_m=R_CYL)
    p0, p1 = np.array(CYL_CASES[1][0]), np.array(CYL_CASES[1][1])     # clearly on one side of the axis
    ps = _one(mb, p0, p1, ob)
    kin = neutral(mb)
    data = mb.model.createData()
    ws = solve_wrapping(ps, kin, None)
    ev = evaluate_paths(path_geometry(ps, ws), mb, kin)
    delta = np.array([0.004, -0.003, 0.002, 0.01, -0.02, 0.015])
    for s in (1.0, -1.0):
        kin1 = kinematics(mb, data, apply_increment(mb, kin, s * delta))
        warm = solve_wrapping(ps, kin1, ws, max_iterations=10)
        cold = solve_wrapping(ps, kin1, None)
        lw = evaluate_paths(path_geometry(ps, warm), mb, kin1).lengths[0]
        lc = evaluate_paths(path_geometry(ps, cold), mb, kin1).lengths[0]
        frozen = evaluate_paths(path_geometry(ps, ws), mb, kin1).lengths[0]
        assert abs(lw - lc) < 2e-5                                    # warm start continues the solution
        assert abs(lc - (ev.lengths[0] + s * ev.J_l[0] @ delta)) < 2e-4   # first order (|δ| ~ 5 mm)
        assert abs(frozen - lc) < 2e-4                                # frozen geometry tracks within a step
    h = 1e-4
    lp = [evaluate_paths(path_geometry(ps, solve_wrapping(ps, k, ws, 10)), mb, k).lengths[0]
          for k in (kinematics(mb, data, apply_increment(mb, kin, h * e)) for e in (delta, -delta))]
    assert (lp[0] - lp[1]) / (2 * h) == pytest.approx(ev.J_l[0] @ delta, rel=2e-3)


@pytest.fixture(scope="module")
def real(model, data_dir):
    full, params, d = model
    table = pd.read_csv(d / "muscle_table.csv", keep_default_na=False, na_values=[""])
    mb = table_multibody(table)
    obs = obstacles_from_table(load_auxiliary_bodies(data_dir / "auxiliary_bodies.csv"), mb)
    return table, mb, build_path_set(table, mb, obs)


def test_real_table_counts(real):
    table, mb, ps = real
    assert ps.n_muscles == 258 and table.fascicle.nunique() == 258
    assert sum(n.startswith("TA_") for n in ps.names) == 20
    rows_per_obs = table.wrap_surfaces.dropna().str.split(":").str[0].value_counts().to_dict()
    assert rows_per_obs == {"lumbar_wrap": 60, "thoracic_wrap_r": 41, "thoracic_wrap_l": 41}
    fas = table.drop_duplicates("fascicle")
    per = fas.dropna(subset=["wrap_surfaces"]).assign(o=lambda f: f.wrap_surfaces.str.split(":").str[0])
    right = per[per.side == "R"].groupby(["group", "o"]).size().to_dict()
    # Christophy et al. (2012) wrap assignments; Remus et al. 2023 Table 2 lists more lumbar wraps
    # (MF 1, IT 7, LT 2, LD 3) than the reference model carries (IT 2, LT 1, LD 0, MF 0)
    assert right == {("IL", "lumbar_wrap"): 4, ("IT", "lumbar_wrap"): 2, ("LL", "lumbar_wrap"): 1,
                     ("LT", "lumbar_wrap"): 1, ("LT", "thoracic_wrap_r"): 5, ("LD", "thoracic_wrap_r"): 14}
    # wrappable segments: only between points on different bodies (ArtiSynth OpenSim importer)
    assert ps.n_wrapped_segments == 70
    s = ps.wseg_segment
    assert np.all(ps.point_body[ps.seg_p0[s]] != ps.point_body[ps.seg_p1[s]])


def test_real_table_solve(real):
    table, mb, ps = real
    kin = neutral(mb)
    t = time.perf_counter()
    ws = solve_wrapping(ps, kin, None)
    t_init = time.perf_counter() - t
    assert ws.converged.all()
    geom = path_geometry(ps, ws)
    straight = evaluate_paths(path_geometry(ps, None), mb, kin).lengths
    ev = evaluate_paths(geom, mb, kin)
    assert np.all(ev.lengths >= straight - 1e-12)                   # wrapping only lengthens
    i = np.array([ps.index(n) for n in ps.names if n.endswith("_r")])
    j = np.array([ps.index(n[:-2] + "_l") for n in ps.names if n.endswith("_r")])
    np.testing.assert_allclose(ev.lengths[i], ev.lengths[j], atol=1e-6)    # left = mirror of right
    # knots outside (up to the penalty depth) except where a segment end point lies inside the obstacle
    inside_end = np.zeros(ps.n_wrapped_segments, bool)
    for w in range(ps.n_wrapped_segments):
        for x in (ws.seg_start_W[w], ws.seg_end_W[w]):
            for o in ps.pair_obs[ps.pair_wseg == w]:
                ob = ps.obstacles[o]
                xl = ob.R_BO.T @ (x - kin.p_WB[ps.obs_body[o]] - ob.p_BO)
                inside_end[w] |= surface_query(np.array([0 if ob.kind == "cylinder" else 1]), ob.semi_axes_m[None],
                                               xl[None])[0][0] < 0
    kseg = np.repeat(np.arange(ps.n_wrapped_segments), ps.wseg_knots)
    assert ws.knot_distance[~inside_end[kseg]].min() > -2e-5
    end_inside = sorted({ps.names[ps.seg_muscle[ps.wseg_segment[w]]] for w in np.nonzero(inside_end)[0]})
    print(f"\nsegments with an end point inside their obstacle: {end_inside}")
    # a small motion: warm start, continuity; cost of one step
    data = mb.model.createData()
    delta = np.zeros(6 * mb.n_bodies)
    delta[6 * 0 + 4] = np.deg2rad(1.0)                                # L1 (thorax, humeri) flexes 1°
    kin1 = kinematics(mb, data, apply_increment(mb, kin, delta))
    t = time.perf_counter()
    ws1 = solve_wrapping(ps, kin1, ws, max_iterations=10)
    t_step = time.perf_counter() - t
    l1 = evaluate_paths(path_geometry(ps, ws1), mb, kin1).lengths
    lin = ev.lengths + ev.J_l @ delta
    assert np.abs(l1 - lin).max() < 5e-4
    F = np.full(ps.n_muscles, 100.0)
    t = time.perf_counter()
    for _ in range(20):
        evaluate_paths(geom, mb, kin1, tangent=True, weights=F)
    t_eval = (time.perf_counter() - t) / 20
    t = time.perf_counter()
    for _ in range(5):
        path_geometry(ps, ws1)
    t_geom = (time.perf_counter() - t) / 5
    print(f"\n258 fascicles, {ps.n_wrapped_segments} wrapped segments, {ps.n_knots} knots: initial solve "
          f"{t_init * 1e3:.0f} ms ({ws.iterations.max()} iterations max), warm step {t_step * 1e3:.0f} ms "
          f"({ws1.iterations.max()} max), path_geometry {t_geom * 1e3:.1f} ms, evaluate_paths with tangent "
          f"{t_eval * 1e3:.2f} ms; wrapped length gain max {(ev.lengths - straight).max() * 1e3:.2f} mm")


def _same_state(a, b, atol=1e-10):
    """Two wrap states agree to round-off: knots, contacts, A/B points, per-segment bookkeeping."""
    np.testing.assert_allclose(a.knots_W, b.knots_W, rtol=0, atol=atol)
    np.testing.assert_array_equal(a.knot_contact, b.knot_contact)
    np.testing.assert_array_equal(a.iterations, b.iterations)
    np.testing.assert_array_equal(a.converged, b.converged)
    np.testing.assert_array_equal(a.run_first, b.run_first)
    np.testing.assert_array_equal(a.run_last, b.run_last)
    np.testing.assert_allclose(a.A_W, b.A_W, rtol=0, atol=atol)
    np.testing.assert_allclose(a.B_W, b.B_W, rtol=0, atol=atol)
    np.testing.assert_allclose(a.polyline_length_m, b.polyline_length_m, rtol=0, atol=atol)
    np.testing.assert_allclose(a.force_norm, b.force_norm, rtol=1e-6, atol=1e-12)


@pytest.mark.parametrize("case", range(len(CYL_CASES)))
def test_compiled_equals_numpy_synthetic(case):
    """Per-segment compiled iteration = the numpy reference (cylinder and ellipsoid, cold and warm)."""
    mb = _mb()
    p0, p1 = np.array(CYL_CASES[case][0]), np.array(CYL_CASES[case][1])
    kin = neutral(mb)
    data = mb.model.createData()
    kin1 = kinematics(mb, data, apply_increment(mb, kin, np.array([0.004, -0.003, 0.002, 0.01, -0.02, 0.015])))
    for ob in (Obstacle("cyl", "cylinder", "ground", np.eye(3), np.zeros(3), radius_m=R_CYL),
               Obstacle("ell", "ellipsoid", "ground", np.eye(3), np.zeros(3), semi_axes_m=[0.09, 0.07, 0.12])):
        ps = _one(mb, p0, p1, ob)
        ws_c, ws_n = solve_wrapping(ps, kin, None), solve_wrapping(ps, kin, None, kernels="numpy")
        _same_state(ws_c, ws_n)
        assert len(ws_c.run_wseg) >= 1
        _same_state(solve_wrapping(ps, kin1, ws_n, 10), solve_wrapping(ps, kin1, ws_n, 10, kernels="numpy"))
    with pytest.raises(ValueError, match="kernels"):
        solve_wrapping(ps, kin, None, kernels="fortran")


def test_compiled_equals_numpy_real_table(real):
    """The real muscle table (70 wrapped segments, cylinder and ellipsoids): cold solve and a warm
    start after a 1° flexion of L1, compiled = numpy reference to round-off; an unmoved, converged
    segment is skipped (0 iterations) and keeps its knots."""
    table, mb, ps = real
    kin = neutral(mb)
    ws_c = solve_wrapping(ps, kin, None)
    ws_n = solve_wrapping(ps, kin, None, kernels="numpy")
    _same_state(ws_c, ws_n)
    delta = np.zeros(6 * mb.n_bodies)
    delta[6 * 0 + 4] = np.deg2rad(1.0)
    kin1 = kinematics(mb, mb.model.createData(), apply_increment(mb, kin, delta))
    w_c = solve_wrapping(ps, kin1, ws_n, 10, skip_unmoved=False)
    w_n = solve_wrapping(ps, kin1, ws_n, 10, kernels="numpy")
    _same_state(w_c, w_n)
    assert w_n.iterations.max() > 1
    # skipping: segments whose ends and obstacles did not move keep their knots without an iteration
    w_s = solve_wrapping(ps, kin1, ws_n, 10)
    moved = np.any(w_n.seg_start_W != ws_n.seg_start_W, axis=1) | np.any(w_n.seg_end_W != ws_n.seg_end_W, axis=1)
    for w in range(ps.n_wrapped_segments):
        if np.any(ws_n.obstacle_R_W[ps.pair_obs[ps.pair_wseg == w]] != w_n.obstacle_R_W[ps.pair_obs[ps.pair_wseg == w]]):
            moved[w] = True
    still = ~moved & ws_n.converged
    assert still.any() and (~still).any()
    kseg = np.repeat(np.arange(ps.n_wrapped_segments), ps.wseg_knots)
    assert np.all(w_s.iterations[still] == 0) and np.all(w_s.converged[still])
    np.testing.assert_array_equal(w_s.knots_W[still[kseg]], ws_n.knots_W[still[kseg]])
    np.testing.assert_allclose(w_s.knots_W[~still[kseg]], w_n.knots_W[~still[kseg]], rtol=0, atol=1e-10)
    # the skipped segments differ from the reference's one extra Newton step at the tolerance level
    ls = evaluate_paths(path_geometry(ps, w_s), mb, kin1).lengths
    ln = evaluate_paths(path_geometry(ps, w_n), mb, kin1).lengths
    assert np.abs(ls - ln).max() < 1e-7
