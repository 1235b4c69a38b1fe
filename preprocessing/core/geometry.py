"""Small geometric helpers shared by the importers, the registration, the muscle model and the
simulation: elementary rotations, read-only arrays, a least-squares sphere, bilateral partner names.

Rotation matrices act on column vectors (``x_W = R_WB @ x_B``); angles in radians.
"""
from __future__ import annotations

import numpy as np


def rot_x(a) -> np.ndarray:
    """Rotation about x by ``a`` [rad]; vectorised: shape (...,) -> (..., 3, 3)."""
    a = np.asarray(a, float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def rot_y(a) -> np.ndarray:
    """Rotation about y by ``a`` [rad]; vectorised: shape (...,) -> (..., 3, 3)."""
    a = np.asarray(a, float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def rot_z(a) -> np.ndarray:
    """Rotation about z by ``a`` [rad]; vectorised: shape (...,) -> (..., 3, 3)."""
    a = np.asarray(a, float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


_ELEMENTARY = {"X": rot_x, "Y": rot_y, "Z": rot_z}


def elementary_rotation(axis: str, angle_rad) -> np.ndarray:
    """Rotation about the named axis ``"X"``, ``"Y"`` or ``"Z"`` (case-insensitive)."""
    try:
        return _ELEMENTARY[axis.upper()](angle_rad)
    except (KeyError, AttributeError):
        raise ValueError(f"bad rotation axis {axis!r} (expected X, Y or Z)") from None


def freeze(*arrays) -> None:
    """Make the given arrays (None skipped) read-only in place, without copying."""
    for a in arrays:
        if a is not None:
            a.setflags(write=False)


def read_only(a, dtype=float) -> np.ndarray:
    """A new array copy of ``a`` that cannot be written (for frozen dataclasses)."""
    out = np.array(a, dtype=dtype)
    freeze(out)
    return out


def fit_sphere(points) -> tuple[np.ndarray, float]:
    """Algebraic (linear least-squares) sphere through points (n, 3), n >= 4: centre [m], radius [m]."""
    P = np.asarray(points, float)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) < 4:
        raise ValueError(f"a sphere needs at least 4 points of 3 coordinates, got shape {P.shape}")
    A = np.c_[2 * P, np.ones(len(P))]
    b = np.sum(P * P, axis=1)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    c = sol[:3]
    return c, float(np.sqrt(max(sol[3] + c @ c, 0.0)))


def partner_name(name: str, suffixes: tuple[str, str] = ("_L", "_R")) -> str | None:
    """Name of the bilateral partner (``x_L`` <-> ``x_R`` for the default suffixes), None without a suffix."""
    left, right = suffixes
    if name.endswith(left):
        return name[: -len(left)] + right
    if name.endswith(right):
        return name[: -len(right)] + left
    return None
