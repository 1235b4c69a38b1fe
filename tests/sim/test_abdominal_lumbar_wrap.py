"""Lumbar wrapping body chain (Remus et al. 2023, Sect. 2.2) on hand-computed vertebral poses."""
from __future__ import annotations

import numpy as np
import pytest

from sim.bodies import lumbar_wrap as lw

D = np.pi / 180


def Ry(a):
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def T(R=np.eye(3), p=(0, 0, 0)):
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = p
    return M


REF = {"S1": T(), "L1": T(p=(0.0, 0, 0.20)), "L2": T(p=(0.005, 0, 0.165)), "L4": T(p=(0.01, 0, 0.09))}


def test_reference_pose_is_neutral():
    s = lw.wrap_state(REF, REF)
    assert s.case == "neutral" and s.hinge_rad == 0 and s.slider_m == 0
    assert np.allclose(s.centre, [-0.13935, 0, 0.1057])


def test_flexion_translation_only():
    cur = dict(REF, L1=T(Ry(10 * D), (0.035, 0, 0.197)), L4=T(Ry(4 * D), (0.02, 0, 0.0895)))
    s = lw.wrap_state(cur, REF)
    assert s.case == "flexion" and s.hinge_rad == 0.0
    assert s.slider_m == pytest.approx(1.3 * 0.01)
    assert np.allclose(s.centre, [-0.13935 + 0.013, 0, 0.1057])


def test_extension_hand_computed_simple_geometry():
    """Joint at the S1 origin, body centre 0.1 m above it: rotating the body by psi changes its angle to the
    normal by psi, so the constant angle sum gives psi = delta - atan(s / 0.1) for an L1 rotation of -delta."""
    geom = lw.LumbarWrapGeometry(joint_centre=np.zeros(3), body_centre=np.array([0.0, 0, 0.1]))
    delta = 5 * D
    cur = dict(REF, L1=T(Ry(-delta), Ry(-delta) @ [0, 0, 0.2]), L2=T(p=(0.005, 0, 0.161)))
    s = lw.wrap_state(cur, REF, geom)
    assert s.case == "extension"
    assert s.slider_m == pytest.approx(0.54 * 0.004)
    assert s.hinge_rad == pytest.approx(delta - np.arctan2(0.54 * 0.004, 0.1), abs=1e-12)


def test_extension_real_geometry_keeps_angle_sum():
    def beta(v):
        return np.arctan2(v[0], v[2])
    for delta in (2 * D, 6 * D, 10 * D):
        cur = dict(REF, L1=T(Ry(-delta), Ry(-delta) @ [0, 0, 0.2]), L2=T(p=(0.0, 0, 0.160)))
        s = lw.wrap_state(cur, REF)
        total = beta(cur["L1"][:3, 3]) + beta(s.centre)
        assert total == pytest.approx(beta(REF["L1"][:3, 3]) + beta(np.array([-0.13935, 0, 0.1057])), abs=1e-12)
        # the body stays at its distance from the hinge (slider extended by s)
        r0 = np.hypot(-0.13935 + 0.02 + s.slider_m, 0.1057 - 0.0345)
        assert np.linalg.norm(s.centre - [-0.02, 0, 0.0345]) == pytest.approx(r0)


def test_frame_invariance():
    """Moving the whole spine rigidly (S1 included) changes nothing in the S1 frame."""
    M = T(Ry(0.3), (0.1, -0.2, 0.5))
    cur = dict(REF, L1=T(Ry(-4 * D), Ry(-4 * D) @ [0, 0, 0.2]), L2=T(p=(0.0, 0, 0.162)))
    a = lw.wrap_state(cur, REF)
    b = lw.wrap_state({k: M @ v for k, v in cur.items()}, REF)
    assert a.hinge_rad == pytest.approx(b.hinge_rad) and a.slider_m == pytest.approx(b.slider_m)


def test_missing_pose():
    with pytest.raises(KeyError):
        lw.wrap_state({"S1": T()}, REF)
