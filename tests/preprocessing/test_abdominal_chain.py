"""AP kinematic chain (Table 3, Eq. 2): rest pose, hand-computed marker positions, Pinocchio vs numpy."""
from __future__ import annotations

import numpy as np
import pytest

from preprocessing.mocap import chain as ac

D = np.pi / 180


def rodrigues(axis, ang):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(ang) * K + (1 - np.cos(ang)) * K @ K


def Ry(a):
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


G = ac.APChainGeometry()
M0 = np.array([0.1345, 0.0, 0.0488]) + Ry(7 * D) @ np.array(ac.AP_MARKERS_LOCAL["LAL41"])


def test_marker_on_ellipsoid_surface():
    a, b, c = G.ap_semi_axes
    assert sorted(ac.AP_MARKERS_LOCAL) == ["LAL41", "LAL42", "LAL43"]
    for m in ac.AP_MARKERS_LOCAL.values():
        assert (m[0] / a) ** 2 + (m[1] / b) ** 2 + (m[2] / c) ** 2 == pytest.approx(1.0)
        assert m[0] > 0                                    # anterior surface


def test_zero_angles_rest_pose():
    q = ac.joint_coordinates(np.zeros(3), ac.TABLE3)
    assert np.all(q == 0)
    R, p = ac.chain_poses(q, G)["ap"]
    assert np.allclose(p, [0.1345, 0.0, 0.0488], atol=1e-15)
    assert np.allclose(R, Ry(7 * D), atol=1e-15)
    assert np.allclose(ac.marker_positions(q, G)[0], M0, atol=1e-15)


def test_eq2_table3_values():
    q = ac.joint_coordinates(np.array([0, 30, 0]) * D, ac.TABLE3)
    assert q[0] / D == pytest.approx(0.442 * 30 + 0.0116 * 900)
    assert q[2] / D == pytest.approx(0.2509 * 30)
    assert q[3] == pytest.approx(-0.1663 * 30 * 1e-3)      # Z in m from mm
    q = ac.joint_coordinates(np.array([0, -20, 0]) * D, ac.TABLE3)
    assert q[0] / D == pytest.approx(0.2437 * -20 + 0.0144 * 400)
    assert q[2] / D == pytest.approx(0.4236 * -20)
    assert q[3] == pytest.approx(-0.4236 * -20 * 1e-3)
    q = ac.joint_coordinates(np.array([15, 0, 10]) * D, ac.TABLE3)
    assert q[1] / D == pytest.approx(0.4406 * 25)
    assert q[4] / D == pytest.approx(0.815 * 15)


@pytest.mark.parametrize("sense", [1, -1])
def test_single_joint_motions_hand_computed(sense):
    g = ac.APChainGeometry(sagittal_sense=sense)
    th = 10 * D
    uj, hj, cj = np.array([0.008, 0, 0.02314]), np.array([0.1347, 0, 0.0492]), np.array([0.0539, 0, -0.0308])
    # theta1: about the UJ axis, +y for the thorax sense, -y (Table 3 z'' read literally) otherwise
    m = ac.marker_positions(np.array([th, 0, 0, 0, 0]), g)[0]
    assert np.allclose(m, uj + Ry(sense * th) @ (M0 - uj), atol=1e-14)
    # theta2: about the HJ axis (same sense convention)
    m = ac.marker_positions(np.array([0, 0, th, 0, 0]), g)[0]
    assert np.allclose(m, hj + Ry(sense * th) @ (M0 - hj), atol=1e-14)
    # phi: about UJ y'' = (-sin 10, 0, cos 10)
    m = ac.marker_positions(np.array([0, th, 0, 0, 0]), g)[0]
    assert np.allclose(m, uj + rodrigues([-np.sin(10 * D), 0, np.cos(10 * D)], th) @ (M0 - uj), atol=1e-14)
    # Z: translation along CJ z''' = (cos 10, 0, sin 10)
    m = ac.marker_positions(np.array([0, 0, 0, 0.01, 0]), g)[0]
    assert np.allclose(m, M0 + 0.01 * np.array([np.cos(10 * D), 0, np.sin(10 * D)]), atol=1e-14)
    # theta3: about the CJ z''' axis through the CJ centre
    m = ac.marker_positions(np.array([0, 0, 0, 0, th]), g)[0]
    assert np.allclose(m, cj + rodrigues([np.cos(10 * D), 0, np.sin(10 * D)], th) @ (M0 - cj), atol=1e-14)


@pytest.mark.parametrize("sense", [1, -1])
def test_pinocchio_matches_vectorised(sense):
    g = ac.APChainGeometry(sagittal_sense=sense)
    model = ac.build_pinocchio_model(g)
    assert model.nq == 5
    q = np.random.default_rng(2).normal(scale=0.4, size=(20, 5))
    names = ("LAL41", "LAL42", "LAL43")
    assert np.allclose(ac.pinocchio_marker_positions(model, q, g, names), ac.marker_positions(q, g, names),
                       atol=1e-14)


def test_trunk_angles_roundtrip():
    a = np.random.default_rng(1).uniform(-0.6, 0.6, size=(50, 3))
    assert np.allclose(ac.trunk_angles(ac.trunk_rotation(a)), a, atol=1e-12)
    # positive alpha_y = flexion: the head end (+z) moves anteriorly (+x)
    assert (ac.trunk_rotation(np.array([0, 0.3, 0])) @ [0, 0, 1])[0] > 0


def test_plausible_plate_motion_with_table3():
    """Unit/sense reading (docs/abdominal.md): with Table 3 (deg in/out, Z in mm) the plate follows the rib
    cage: 30 deg flexion moves it ~5 cm caudally and tilts its normal down by ~30 deg; -20 deg extension
    moves it ~8 mm anteriorly."""
    R, p = ac.chain_poses(ac.joint_coordinates(np.array([0, 30, 0]) * D, ac.TABLE3), G)["ap"]
    dp = (p - [0.1345, 0, 0.0488]) * 1e3
    assert -60 < dp[2] < -40 and abs(dp[0]) < 10
    pitch = np.degrees(np.arctan2(-R[2, 0], R[0, 0]))       # 7 deg at rest
    assert 30 < pitch < 45
    R, p = ac.chain_poses(ac.joint_coordinates(np.array([0, -20, 0]) * D, ac.TABLE3), G)["ap"]
    assert 5 < (p[0] - 0.1345) * 1e3 < 12


def test_coefficients_array_roundtrip():
    p = ac.TABLE3
    assert ac.APCoefficients.from_array(p.as_array()) == p
    with pytest.raises(ValueError):
        ac.APCoefficients.from_array(np.zeros(9))
