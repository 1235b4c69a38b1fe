"""Structured test meshes (boxes of hex8 or wedge6) in the node order of :mod:`preprocessing.core.elements`."""
from __future__ import annotations

import numpy as np


def box_hex8(shape=(1, 1, 1), size=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Regular grid of ``nx×ny×nz`` hex8 over a box ``size`` [m]; returns X (n,3), conn (ne,8)."""
    nx, ny, nz = (int(s) for s in shape)
    axes = [np.linspace(o, o + L, n + 1) for o, L, n in zip(origin, size, (nx, ny, nz))]
    X = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    idx = np.arange(X.shape[0]).reshape(nx + 1, ny + 1, nz + 1)
    i, j, k = (a.ravel() for a in np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"))
    corners = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
    conn = np.stack([idx[i + a, j + b, k + c] for a, b, c in corners], axis=1)
    return X, conn.astype(np.int64)


def hex8_to_wedge6(conn: np.ndarray) -> np.ndarray:
    """Split every hex8 into two wedge6 along its 0-2 / 4-6 diagonal (same orientation)."""
    conn = np.asarray(conn)
    return np.concatenate([conn[:, [0, 1, 2, 4, 5, 6]], conn[:, [0, 2, 3, 4, 6, 7]]])
