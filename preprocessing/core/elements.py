"""Reference elements: node ordering, shape functions, Gauss rules and Gauss-to-node extrapolation.

Node ordering (both follow the ANSYS ``.elem`` order ``I J K L M N O P`` used by the disc files):

* ``hex8``: bottom face 0-1-2-3 counter-clockwise seen from the top face, top face 4-5-6-7 above
  0-1-2-3 in the same order. Natural coordinates (ξ, η, ζ) ∈ [-1, 1]³, node a at
  (ξ_a, η_a, ζ_a) = (∓1, ∓1, ∓1) as listed in :data:`HEX8_NODES`. 2×2×2 Gauss–Legendre rule
  (points ±1/√3, weights 1), exact for the trilinear volume.
* ``wedge6``: bottom triangle 0-1-2 (ζ = -1) at (ξ, η) = (0,0), (1,0), (0,1); top triangle 3-4-5
  (ζ = +1) above it in the same order; (1-0)×(2-0) points towards the top. 6-point rule = 3-point
  triangle rule (points (1/6,1/6), (2/3,1/6), (1/6,2/3), weights 1/6) × 2-point Gauss line rule.

The extrapolation matrix ``E`` (k nodes × ng Gauss points) is the inverse of ``N_a(ξ_g)``; it maps
Gauss-point values to the element's nodes exactly for fields in the span of the shape functions
(so a constant field is reproduced exactly: rows of E sum to 1).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from preprocessing.core.geometry import freeze

HEX8_NODES = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                       [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], dtype=float)


@dataclass(frozen=True, eq=False)
class ReferenceElement:
    """Shape-function data of one element type at its Gauss points (dimensionless)."""

    name: str
    n_nodes: int
    gauss_points: np.ndarray     # (ng, 3) natural coordinates
    gauss_weights: np.ndarray    # (ng,)   sum = reference volume (8 hex, 1 wedge)
    N: np.ndarray                # (ng, k) shape functions at the Gauss points
    dN: np.ndarray               # (ng, k, 3) natural derivatives dN_a/dξ_j at the Gauss points
    extrapolation: np.ndarray    # (k, ng) Gauss-point values -> nodal values

    @property
    def n_gauss(self) -> int:
        return int(self.gauss_weights.size)


def hex8_shape(xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Trilinear shape functions and natural derivatives at points ``xi`` (m, 3) -> (m, 8), (m, 8, 3)."""
    xi = np.atleast_2d(np.asarray(xi, dtype=float))
    s = 1.0 + xi[:, None, :] * HEX8_NODES[None, :, :]          # (m, 8, 3) factors (1 + ξ ξ_a)
    N = 0.125 * s.prod(axis=2)
    dN = np.empty(s.shape)
    dN[..., 0] = 0.125 * HEX8_NODES[:, 0] * s[..., 1] * s[..., 2]
    dN[..., 1] = 0.125 * HEX8_NODES[:, 1] * s[..., 0] * s[..., 2]
    dN[..., 2] = 0.125 * HEX8_NODES[:, 2] * s[..., 0] * s[..., 1]
    return N, dN


def wedge6_shape(xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linear-triangle × linear-line shape functions at points ``xi`` (m, 3) -> (m, 6), (m, 6, 3)."""
    xi = np.atleast_2d(np.asarray(xi, dtype=float))
    r, s, z = xi[:, 0], xi[:, 1], xi[:, 2]
    tri = np.stack([1.0 - r - s, r, s], axis=1)                  # (m, 3)
    dtri = np.array([[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]])      # (3, 2)
    lo, hi = 0.5 * (1.0 - z), 0.5 * (1.0 + z)
    N = np.concatenate([tri * lo[:, None], tri * hi[:, None]], axis=1)
    dN = np.empty((xi.shape[0], 6, 3))
    dN[:, :3, :2] = dtri[None] * lo[:, None, None]
    dN[:, 3:, :2] = dtri[None] * hi[:, None, None]
    dN[:, :3, 2] = -0.5 * tri
    dN[:, 3:, 2] = 0.5 * tri
    return N, dN


def _make(name: str, k: int, pts: np.ndarray, w: np.ndarray, shape) -> ReferenceElement:
    N, dN = shape(pts)
    E = np.linalg.inv(N)          # (k, ng): N is square (ng == k) and invertible for both rules
    freeze(pts, w, N, dN, E)
    return ReferenceElement(name, k, pts, w, N, dN, E)


def _hex8() -> ReferenceElement:
    g = 1.0 / np.sqrt(3.0)
    pts = HEX8_NODES * g          # Gauss point g sits next to node g -> E is well conditioned
    return _make("hex8", 8, pts, np.ones(8), hex8_shape)


def _wedge6() -> ReferenceElement:
    tri = np.array([[1 / 6, 1 / 6], [2 / 3, 1 / 6], [1 / 6, 2 / 3]])
    g = 1.0 / np.sqrt(3.0)
    pts = np.array([[t[0], t[1], z] for z in (-g, g) for t in tri])
    return _make("wedge6", 6, pts, np.full(6, 1.0 / 6.0), wedge6_shape)


HEX8 = _hex8()
WEDGE6 = _wedge6()
REFERENCE_ELEMENTS = {"hex8": HEX8, "wedge6": WEDGE6}
#: natural coordinates of the element nodes, and the shape-function evaluators, by element name
WEDGE6_NODES = np.array([[0, 0, -1], [1, 0, -1], [0, 1, -1], [0, 0, 1], [1, 0, 1], [0, 1, 1]], dtype=float)
REFERENCE_NODES = {"hex8": HEX8_NODES, "wedge6": WEDGE6_NODES}
REFERENCE_SHAPES = {"hex8": hex8_shape, "wedge6": wedge6_shape}
freeze(HEX8_NODES, WEDGE6_NODES)
