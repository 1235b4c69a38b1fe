"""Musculotendon paths: hand-computed lengths, J_l and Σ F ∂²l/∂δ² against finite differences under the
exact increment rule, length rates, and bad muscle-table rows."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from _paths_helpers import neutral, rows
from preprocessing.core.errors import LSSInputError
from sim.bodies.multibody import Body, apply_increment, build_multibody, kinematics
from sim.muscles.paths import (Obstacle, PathGeometry, build_path_set, evaluate_paths, length_rates, path_hessian,
                               straight_geometry)


def _small():
    """ground (fixed), A and B (dynamic), C welded to A, P prescribed (reacted)."""
    I = np.diag([0.01, 0.02, 0.03])

    def follow_A(R, p):            # a kinematically driven pose (its reference pose here, so FD sees it fixed)
        return np.eye(3), np.array([0.1, 0.0, 0.2])

    bodies = [Body("ground", "fixed", np.zeros(3)),
              Body("A", "dynamic", np.array([0.1, 0.0, 0.0]), mass=1.0, inertia=I),
              Body("B", "dynamic", np.array([0.0, 0.1, 0.05]), mass=1.0, inertia=I),
              Body("C", "welded", np.array([0.05, 0.05, 0.0]), parent="A"),
              Body("P", "prescribed", np.array([0.1, 0.0, 0.2]), pose=follow_A)]
    return build_multibody(bodies)


def _table():
    r = []
    r += rows("g_A", [("ground", [0.0, -0.05, 0.0], False), ("A", [0.15, 0.02, 0.03], False)])
    r += rows("A_C_B", [("A", [0.12, -0.01, 0.0], False), ("C", [0.06, 0.08, 0.02], True), ("B", [0.01, 0.14, 0.09], False)])
    r += rows("B_g", [("B", [-0.03, 0.1, 0.06], False), ("ground", [-0.1, 0.0, -0.05], False)])
    r += rows("P_B", [("P", [0.1, 0.02, 0.25], False), ("B", [0.02, 0.09, 0.04], False)])
    r += rows("A_B", [("A", [0.11, 0.01, -0.02], False), ("B", [-0.02, 0.12, 0.05], False)])
    return pd.DataFrame(r)


def _posed(mb):
    kin0 = neutral(mb)
    rng = np.random.default_rng(3)
    q = apply_increment(mb, kin0, np.r_[rng.normal(0, 0.01, 3), rng.normal(0, 0.2, 3), rng.normal(0, 0.01, 3),
                                        rng.normal(0, 0.2, 3)])
    return kinematics(mb, mb.model.createData(), q)


def test_straight_and_via_lengths_hand_computed():
    mb = _small()
    df = _table()
    ps = build_path_set(df, mb)
    ev = evaluate_paths(straight_geometry(ps), mb, neutral(mb))
    for name, g in df.groupby("fascicle", sort=False):
        P = g[["x_m", "y_m", "z_m"]].to_numpy()
        expected = sum(np.linalg.norm(P[i + 1] - P[i]) for i in range(len(P) - 1))
        assert ev.lengths[ps.index(name)] == pytest.approx(expected, rel=1e-14)
    # via point: 3 points, 2 pieces
    assert np.count_nonzero(ps.seg_muscle == ps.index("A_C_B")) == 2
    assert ps.point_is_via[ps.point_offset[ps.index("A_C_B")] + 1]
    # posed: a length between two points of one rigid set is invariant, g_A changes
    kin = _posed(mb)
    ev2 = evaluate_paths(straight_geometry(ps), mb, kin)
    assert abs(ev2.lengths[ps.index("g_A")] - ev.lengths[ps.index("g_A")]) > 1e-3


def _geometry_with_obstacle_points(ps):
    """The straight geometry plus two pieces ending on body-fixed 'tangent points' and an extra length."""
    g = straight_geometry(ps)
    ex = np.zeros(ps.n_muscles)
    ex[1] = 0.0123
    return PathGeometry(ps.n_muscles, np.r_[g.piece_muscle, 1, 1], np.r_[g.piece_body0, 1, 3],
                        np.vstack([g.piece_r0, [[0.02, 0.01, 0.03]], [[0.0, 0.02, -0.01]]]), np.r_[g.piece_body1, 3, 2],
                        np.vstack([g.piece_r1, [[0.01, 0.03, 0.0]], [[0.01, -0.02, 0.02]]]), ex)


def test_length_jacobian_and_second_derivative_vs_finite_differences():
    mb = _small()
    ps = build_path_set(_table(), mb)
    geom = _geometry_with_obstacle_points(ps)
    kin = _posed(mb)
    data = mb.model.createData()
    F = np.array([3.0, 1.5, 2.0, 4.0, 0.7])
    ev = evaluate_paths(geom, mb, kin, tangent=True, weights=F)
    nd = 6 * mb.n_bodies

    def lengths(delta):
        return evaluate_paths(geom, mb, kinematics(mb, data, apply_increment(mb, kin, delta))).lengths

    h = 1e-6
    J = np.column_stack([(lengths(h * e) - lengths(-h * e)) / (2 * h) for e in np.eye(nd)])
    np.testing.assert_allclose(ev.J_l, J, atol=1e-8)
    # P_B: its point on the prescribed body P does not move with δ (only B's end does)
    assert np.allclose(ev.J_l[ps.index("P_B"), :6], 0.0)
    # weighted second derivative of φ(δ) = Σ F_i l_i(apply_increment(δ))
    phi = lambda d: F @ lengths(d)  # noqa: E731
    h = 1e-4
    E = np.eye(nd) * h
    Hfd = np.array([[(phi(E[a] + E[b]) - phi(E[a] - E[b]) - phi(-E[a] + E[b]) + phi(-E[a] - E[b])) / (4 * h * h)
                     for b in range(nd)] for a in range(nd)])
    np.testing.assert_allclose(ev.H, Hfd, atol=2e-5 * np.abs(Hfd).max())
    np.testing.assert_allclose(ev.H, ev.H.T, atol=1e-12)
    assert evaluate_paths(geom, mb, kin, tangent=False, weights=F).H is None
    # the second derivative from an existing evaluation (the muscle element's path: no second evaluation)
    pe = evaluate_paths(geom, mb, kin)
    assert pe.H is None
    np.testing.assert_array_equal(path_hessian(geom, mb, kin, pe, F), ev.H)


def test_length_rates_are_J_times_twist():
    mb = _small()
    ps = build_path_set(_table(), mb)
    geom = _geometry_with_obstacle_points(ps)
    kin = _posed(mb)
    data = mb.model.createData()
    V = np.random.default_rng(0).normal(size=12)
    dt = 1e-6
    lp = evaluate_paths(geom, mb, kinematics(mb, data, apply_increment(mb, kin, V, dt))).lengths
    lm = evaluate_paths(geom, mb, kinematics(mb, data, apply_increment(mb, kin, V, -dt))).lengths
    np.testing.assert_allclose(length_rates(geom, mb, kin, V), (lp - lm) / (2 * dt), atol=1e-7)


def test_bad_rows_name_fascicle_and_column():
    mb = _small()
    ob = Obstacle("cyl", "cylinder", "ground", np.eye(3), np.zeros(3), radius_m=0.02)
    df = _table()
    bad = df.copy()
    bad.loc[2, "body"] = "femur"
    with pytest.raises(LSSInputError, match=r"column body.*A_C_B.*femur"):
        build_path_set(bad, mb, [ob])
    bad = df.copy()
    bad["wrap_surfaces"] = ""
    bad.loc[bad.fascicle == "A_B", "wrap_surfaces"] = "chest:-1:-1"
    with pytest.raises(LSSInputError, match=r"column wrap_surfaces.*A_B.*chest"):
        build_path_set(bad, mb, [ob])
    bad = df.copy()
    bad.loc[3, "point_index"] = 0
    with pytest.raises(LSSInputError, match=r"column point_index.*A_C_B.*duplicate"):
        build_path_set(bad, mb, [ob])
    with pytest.raises(LSSInputError, match="obstacle body"):
        build_path_set(df, mb, [Obstacle("x", "cylinder", "nowhere", np.eye(3), np.zeros(3), radius_m=0.02)])
