"""Shared geometric helpers: rotations, read-only arrays, sphere fit, partner names."""
import numpy as np
import pytest

from preprocessing.core.geometry import (elementary_rotation, fit_sphere, partner_name, read_only, rot_x, rot_y,
                                         rot_z)


@pytest.mark.parametrize("rot, axis", [(rot_x, 0), (rot_y, 1), (rot_z, 2)])
def test_rotations_are_proper_and_turn_right_handed(rot, axis):
    a = np.linspace(-3.0, 3.0, 7)
    R = rot(a)
    assert R.shape == (7, 3, 3)
    assert np.allclose(R @ np.swapaxes(R, -1, -2), np.eye(3), atol=1e-15)
    assert np.allclose(np.linalg.det(R), 1.0)
    e = np.eye(3)
    # +90 deg about the axis takes the next axis to the one after it (x->y about z, y->z about x, z->x about y)
    i, j = (axis + 1) % 3, (axis + 2) % 3
    assert np.allclose(rot(np.pi / 2) @ e[i], e[j], atol=1e-15)
    assert np.allclose(rot(a[3]) @ e[axis], e[axis])
    assert np.allclose(elementary_rotation("XYZ"[axis], 0.3), rot(0.3))
    assert np.allclose(elementary_rotation("xyz"[axis], 0.3), rot(0.3))


def test_elementary_rotation_rejects_a_bad_axis():
    with pytest.raises(ValueError, match="bad rotation axis 'W'"):
        elementary_rotation("W", 0.1)


def test_read_only_copies_and_freezes():
    src = [1.0, 2.0]
    a = read_only(src)
    with pytest.raises(ValueError):
        a[0] = 5.0
    assert a.dtype == float and a.tolist() == src


def test_sphere_fit_recovers_a_known_sphere():
    rng = np.random.default_rng(3)
    d = rng.normal(size=(50, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    c_true, r_true = np.array([0.01, -0.02, 0.3]), 0.025
    c, r = fit_sphere(c_true + r_true * d)
    assert np.allclose(c, c_true, atol=1e-12) and r == pytest.approx(r_true, rel=1e-10)
    with pytest.raises(ValueError, match="at least 4 points"):
        fit_sphere(d[:3])


def test_partner_names():
    assert partner_name("ASIS_L") == "ASIS_R" and partner_name("ASIS_R") == "ASIS_L"
    assert partner_name("promontory") is None
    assert partner_name("mf_r", ("_l", "_r")) == "mf_l"
