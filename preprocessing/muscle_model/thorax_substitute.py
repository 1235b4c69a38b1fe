"""Substitute target thorax: the REF ribcage + T1–T12 mapped onto the target.

The target (Visible Human) model has no thorax mesh (``Thorax.obj`` is not among the pinned files of ``data/reference_manifest.csv``). The
recipe of §4.2 is followed:

1. REF torso geometry in REF world, rotated into target axes (done by the caller with
   :mod:`preprocessing.muscles.reference_skeleton`).
2. Correspondences: the 13 recipe-A landmarks of REF L1 ↔ target L1 and the humeral-head centres
   HH_R/HH_L ↔ target HH_R/HH_L, the HH pairs weighted ×3, all taken from the registration stage's
   landmark tables (``landmarks_reference.csv``/``landmarks_target.csv``;
   :func:`correspondences_from_landmarks`), o = REF L1 VB_sup. Fallback without landmark tables
   (:func:`thorax_correspondences`): the REF L1 mesh vertices and their images under the
   registration's L1 transform (total weight 13) and sphere-fitted humeral heads.
3. An 8-DOF transform ``x' = Rot·S·(x − o) + o + t`` with ``S = diag(s_h, s_h, s_v)`` in target axes
   (antero-posterior scale tied to the lateral scale) is fitted by weighted least squares.
4. It is applied to the ribcage/thoracic meshes and to every ``torso`` muscle point.

Measured on the real data (docs/muscle_model.md): s_h ≈ 1.14, s_v ≈ 1.17, rotation of a few degrees.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from preprocessing.core.geometry import fit_sphere

#: Weight of each humeral-head pair relative to one L1 landmark (modelling choice, docs/muscle_model.md).
HH_WEIGHT = 3.0
#: Number of landmarks in L1 recipe A (:mod:`preprocessing.registration.landmarks`); total weight given to the L1 correspondences.
L1_RECIPE_A_COUNT = 13


@dataclass(frozen=True, eq=False)
class ThoraxTransform:
    """``x' = R·S·(x − o) + o + t``, S = diag(s_h, s_h, s_v); all in target axes, metres."""

    rotvec_rad: np.ndarray
    s_h: float
    s_v: float
    t_m: np.ndarray
    origin_m: np.ndarray
    rms_l1_m: float = float("nan")
    residual_hh_m: tuple[float, ...] = ()

    @property
    def rotation(self) -> np.ndarray:
        return Rotation.from_rotvec(self.rotvec_rad).as_matrix()

    @property
    def linear(self) -> np.ndarray:
        return self.rotation @ np.diag([self.s_h, self.s_h, self.s_v])

    @property
    def matrix(self) -> np.ndarray:
        """4×4 homogeneous form."""
        A = self.linear
        T = np.eye(4)
        T[:3, :3] = A
        T[:3, 3] = self.origin_m + self.t_m - A @ self.origin_m
        return T

    def apply(self, points: np.ndarray) -> np.ndarray:
        P = np.asarray(points, float)
        return (P - self.origin_m) @ self.linear.T + self.origin_m + self.t_m

    @property
    def rotation_deg(self) -> np.ndarray:
        return np.rad2deg(self.rotvec_rad)


def _params_to_transform(x: np.ndarray, origin: np.ndarray) -> ThoraxTransform:
    return ThoraxTransform(np.asarray(x[:3]), float(x[3]), float(x[4]), np.asarray(x[5:8]), origin)


def fit_thorax_transform(src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None,
                         origin: np.ndarray | None = None) -> ThoraxTransform:
    """Weighted least-squares fit of the 8-DOF transform mapping ``src`` (n,3) onto ``dst`` (n,3)."""
    src = np.asarray(src, float)
    dst = np.asarray(dst, float)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3 or len(src) < 3:
        raise ValueError(f"need matching (n>=3, 3) point arrays, got {src.shape} and {dst.shape}")
    w = np.ones(len(src)) if weights is None else np.asarray(weights, float)
    if w.shape != (len(src),) or np.any(w < 0) or w.sum() <= 0:
        raise ValueError("weights must be non-negative, one per point, not all zero")
    o = np.average(src, axis=0, weights=w) if origin is None else np.asarray(origin, float)
    sw = np.sqrt(w)[:, None]

    def resid(x):
        return ((_params_to_transform(x, o).apply(src) - dst) * sw).ravel()

    cs, cd = np.average(src, axis=0, weights=w), np.average(dst, axis=0, weights=w)
    spread = lambda P, c, ax: np.sqrt(np.average(np.sum((P - c)[:, ax] ** 2, axis=1), weights=w))  # noqa: E731
    sh0 = spread(dst, cd, [0, 1]) / max(spread(src, cs, [0, 1]), 1e-12)
    sv0 = spread(dst, cd, [2]) / max(spread(src, cs, [2]), 1e-12)
    x0 = np.r_[0.0, 0.0, 0.0, sh0, sv0, cd - cs]
    sol = least_squares(resid, x0, method="lm", xtol=1e-14, ftol=1e-14, gtol=1e-14, max_nfev=20000)
    return _params_to_transform(sol.x, o)


def humeral_head_centre(vertices: np.ndarray, window_m: float = 0.035, rounds: int = 5) -> tuple[np.ndarray, float]:
    """HH recipe of :mod:`preprocessing.registration.landmarks`: iterative sphere fit to the vertices within ``window_m`` of the top (max z)."""
    V = np.asarray(vertices, float)
    P = V[V[:, 2] > V[:, 2].max() - window_m]
    c, r = fit_sphere(P)
    for _ in range(rounds):
        d = np.abs(np.linalg.norm(P - c, axis=1) - r)
        keep = d < max(0.002, 2.0 * np.median(d))
        if keep.sum() < 10:
            break
        c, r = fit_sphere(P[keep])
    return c, r


def thorax_correspondences(ref_l1_vertices: np.ndarray, l1_affine: np.ndarray, ref_hh: dict[str, np.ndarray],
                           tgt_hh: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Build (src, dst, weights, n_l1) for :func:`fit_thorax_transform` (L1 recipe-A landmarks + humeral heads).

    ``ref_l1_vertices`` are REF L1 mesh vertices in target axes (REF world), ``l1_affine`` the 4×4
    REF→target L1 transform of the registration stage; ``ref_hh``/``tgt_hh`` map ``"R"``/``"L"`` to
    humeral-head centres.
    """
    V = np.unique(np.asarray(ref_l1_vertices, float), axis=0)
    A = np.asarray(l1_affine, float)
    if A.shape != (4, 4):
        raise ValueError(f"L1 transform must be 4x4, got {A.shape}")
    img = V @ A[:3, :3].T + A[:3, 3]
    sides = [s for s in ("R", "L") if s in ref_hh and s in tgt_hh]
    src = np.vstack([V] + [np.asarray(ref_hh[s], float)[None] for s in sides])
    dst = np.vstack([img] + [np.asarray(tgt_hh[s], float)[None] for s in sides])
    w = np.r_[np.full(len(V), L1_RECIPE_A_COUNT / len(V)), np.full(len(sides), HH_WEIGHT)]
    return src, dst, w, len(V)


#: L1 landmark codes of recipe A (preprocessing.registration.landmarks)
RECIPE_A_CODES = ("VB_c", "VB_sup", "VB_inf", "VB_ant", "VB_post", "LAM", "SP_tip", "TP_L", "TP_R", "SAP_L",
                  "SAP_R", "IAP_L", "IAP_R")


def correspondences_from_landmarks(ref_table, tgt_table) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, np.ndarray]:
    """(src, dst, weights, n_l1, origin) from the landmark tables (columns bone, code, x_m, y_m, z_m).

    Uses the L1 recipe-A codes present in both tables (weight 1) and the humeral-head centres ``HH``
    of ``humerus_r``/``humerus_l`` (weight 3); origin = REF L1 ``VB_sup``."""
    def pick(t, bone, code):
        r = t[(t["bone"] == bone) & (t["code"] == code)]
        return None if r.empty else r[["x_m", "y_m", "z_m"]].to_numpy(float)[0]

    src, dst = [], []
    for c in RECIPE_A_CODES:
        a, b = pick(ref_table, "L1", c), pick(tgt_table, "L1", c)
        if a is not None and b is not None:
            src.append(a)
            dst.append(b)
    n = len(src)
    if n < 8:
        raise ValueError(f"only {n} L1 recipe-A landmarks in both tables (need >= 8)")
    for bone in ("humerus_r", "humerus_l"):
        a, b = pick(ref_table, bone, "HH"), pick(tgt_table, bone, "HH")
        if a is None or b is None:
            raise ValueError(f"humeral-head centre HH of {bone} missing from a landmark table")
        src.append(a)
        dst.append(b)
    o = pick(ref_table, "L1", "VB_sup")
    w = np.r_[np.ones(n), np.full(2, HH_WEIGHT)]
    return np.array(src), np.array(dst), w, n, (np.mean(src[:n], axis=0) if o is None else o)


def fit_substitute_thorax_landmarks(ref_table, tgt_table) -> ThoraxTransform:
    """The substitute-thorax fit from the registration stage's landmark tables."""
    src, dst, w, n, o = correspondences_from_landmarks(ref_table, tgt_table)
    return _fit_and_score(src, dst, w, n, o)


def _fit_and_score(src, dst, w, n, origin=None) -> ThoraxTransform:
    T = fit_thorax_transform(src, dst, w, origin)
    r = np.linalg.norm(T.apply(src) - dst, axis=1)
    return ThoraxTransform(T.rotvec_rad, T.s_h, T.s_v, T.t_m, T.origin_m, float(np.sqrt(np.mean(r[:n] ** 2))),
                           tuple(float(x) for x in r[n:]))


def fit_substitute_thorax(ref_l1_vertices: np.ndarray, l1_affine: np.ndarray, ref_hh: dict[str, np.ndarray],
                          tgt_hh: dict[str, np.ndarray]) -> ThoraxTransform:
    """Fallback §4.2 fit (no landmark tables): L1 through its registration transform, sphere-fitted HH."""
    src, dst, w, n = thorax_correspondences(ref_l1_vertices, l1_affine, ref_hh, tgt_hh)
    return _fit_and_score(src, dst, w, n)


