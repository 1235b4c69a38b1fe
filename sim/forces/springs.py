"""Vectorised axial springs: two-point ligaments, multi-point strands, collagen fibres, follower load.

A *strand set* is ``ns`` polylines with the same number of points, given as indices into a point
array X (np, 3). Its length is l = Σ |X[p_{j+1}] − X[p_j]|, one scalar tension T(l) acts along every
segment, so a point P_j receives f_j = T (u_j − u_{j−1}) (u: unit segment vectors; LSSBase.java l. 509-807, 2537-2656). A
two-point spring is a strand of 2 points.

Energy, force and tangent are consistent: f = −∂E/∂X and K = −∂f/∂X = T'(l) g gᵀ + T Σ_seg
(I − u uᵀ)/ℓ ⊗ [[1, −1], [−1, 1]] with g = ∂l/∂X. The rate (damping) terms of the ArtiSynth
materials (d_s = 0.001 N, c_n = 0.003) are not part of the static laws; they are negligible.

Laws (all with exact derivatives, unlike the Java Jacobians, MyUWLigamentMaterial.java / LookUpTableMaterial.java):

* :class:`UWLaw` — ``MyUWLigamentMaterial`` with pre-tension (MyUWLigamentMaterial.java l. 69-110): l0 = L_geo (1 + eps_r),
  ε = (l − l0)/l0, T = k ε²/(2 eps_t) for 0 < ε < eps_t, T = k (ε − eps_t/2) beyond, 0 if ε ≤ 0;
  k is per spring/strand [N].
* :class:`TableLaw` — LookUpTableMaterial of the collagen fibres (LSSBase.java l. 509-807, 2537-2656): T = A σ(ε) for ε > 0,
  σ piecewise linear in the table (main / dorsal / lateral), l0 = initial length (no pre-strain).
* :class:`ConstantTension` — the follower-load muscles (SimpleAxialMuscle with zero stiffness and
  damping, LSSBase.java l. 1000-1068, 1285-1373): T = const (ramped), energy T·l, so the path force has a potential.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from sim.forces.elements import Context, ElementResult


# ----------------------------------------------------------------------------------------- laws
@dataclass(frozen=True)
class UWLaw:
    l0: np.ndarray       # (ns,) rest length [m]
    eps_t: np.ndarray    # (ns,) toe transition strain [-]
    k: np.ndarray        # (ns,) stiffness per unit strain [N]

    @classmethod
    def from_geometry(cls, L_geo, eps_r, eps_t, k):
        L_geo = np.asarray(L_geo, float)
        n = L_geo.size
        return cls(L_geo * (1.0 + np.broadcast_to(np.asarray(eps_r, float), n)),
                   np.broadcast_to(np.asarray(eps_t, float), n).copy(),
                   np.broadcast_to(np.asarray(k, float), n).copy())

    def evaluate(self, l: np.ndarray):
        """Return (energy (ns,), T (ns,), dT/dl (ns,))."""
        eps = (l - self.l0) / self.l0
        et, k = self.eps_t, self.k
        toe = (eps > 0) & (eps < et)
        lin = eps >= et
        T = np.where(toe, k * eps ** 2 / (2 * et), 0.0) + np.where(lin, k * (eps - et / 2), 0.0)
        dT = (np.where(toe, k * eps / et, 0.0) + np.where(lin, k, 0.0)) / self.l0
        W = np.where(toe, k * eps ** 3 / (6 * et), 0.0) \
            + np.where(lin, k * (et ** 2 / 6 + (eps ** 2 - et ** 2) / 2 - et * (eps - et) / 2), 0.0)
        return W * self.l0, T, dT

    def strain(self, l):
        return (l - self.l0) / self.l0


@dataclass(frozen=True)
class TableLaw:
    """Tension-only look-up-table law; ``region`` selects one of ``tables`` per strand."""

    l0: np.ndarray                 # (ns,) [m]
    area: np.ndarray               # (ns,) force gain A [m²]
    region: np.ndarray             # (ns,) int index into tables
    tables: tuple                  # ((strain (n,), stress_pa (n,)), ...)

    def evaluate(self, l: np.ndarray):
        eps = (l - self.l0) / self.l0
        T = np.zeros_like(eps)
        dT = np.zeros_like(eps)
        W = np.zeros_like(eps)
        for r, (xs, ys) in enumerate(self.tables):
            m = (self.region == r) & (eps > 0)
            if not m.any():
                continue
            e = eps[m]
            i = np.clip(np.searchsorted(xs, e, side="right") - 1, 0, len(xs) - 2)
            slope = (ys[i + 1] - ys[i]) / (xs[i + 1] - xs[i])
            s = ys[i] + slope * (e - xs[i])
            # energy density ∫_0^e σ dε: cumulative trapezoids from the key at 0
            seg = 0.5 * (ys[1:] + ys[:-1]) * np.diff(xs)
            cum = np.concatenate([[0.0], np.cumsum(seg)])
            i0 = int(np.searchsorted(xs, 0.0, side="right") - 1)
            w = cum[i] - cum[i0] + 0.5 * (ys[i] + s) * (e - xs[i])
            A = self.area[m]
            T[m] = A * s
            dT[m] = A * slope / self.l0[m]
            W[m] = A * w * self.l0[m]
        return W, T, dT

    def strain(self, l):
        return (l - self.l0) / self.l0


@dataclass(frozen=True)
class ConstantTension:
    tension: np.ndarray            # (ns,) [N] per unit gain (the element scales it)

    def evaluate(self, l: np.ndarray):
        T = np.broadcast_to(self.tension, l.shape).astype(float)
        return T * l, T, np.zeros_like(l)


# -------------------------------------------------------------------------------- strand sets
@dataclass(frozen=True)
class StrandSet:
    """``ns`` polylines through points ``index`` (ns, m) of a point array, with one law."""

    name: str
    index: np.ndarray
    law: object

    @property
    def n(self) -> int:
        return int(self.index.shape[0])


@dataclass
class StrandResult:
    energy: float
    length: np.ndarray     # (ns,)
    tension: np.ndarray    # (ns,)
    f: np.ndarray          # (np, 3) forces on the points
    K: sp.csr_matrix | None  # (3np, 3np) = −∂f/∂X


def lengths(X: np.ndarray, index: np.ndarray) -> np.ndarray:
    seg = X[index[:, 1:]] - X[index[:, :-1]]
    return np.linalg.norm(seg, axis=2).sum(axis=1)


def evaluate_strands(s: StrandSet, X: np.ndarray, tangent: bool = True, scale: float = 1.0) -> StrandResult:
    """Energy, point forces and tangent of one strand set on points X (np, 3); ``scale`` is a force
    gain on the law (energy, tension and its derivative are multiplied by it)."""
    idx = s.index
    ns, m = idx.shape
    npts = X.shape[0]
    seg = X[idx[:, 1:]] - X[idx[:, :-1]]                           # (ns, m-1, 3)
    ell = np.linalg.norm(seg, axis=2)
    ell_safe = np.where(ell > 0, ell, 1.0)
    u = seg / ell_safe[..., None]
    u[ell <= 0] = 0.0
    l = ell.sum(axis=1)
    W, T, dT = s.law.evaluate(l)
    if scale != 1.0:
        W, T, dT = scale * W, scale * T, scale * dT
    # g = ∂l/∂P_j = u_{j-1} − u_j
    g = np.zeros((ns, m, 3))
    g[:, 1:] += u
    g[:, :-1] -= u
    fp = -T[:, None, None] * g
    f = np.zeros((npts, 3))
    np.add.at(f, idx.reshape(-1), fp.reshape(-1, 3))
    K = None
    if tangent:
        active = (T != 0) | (dT != 0)
        if np.any(active):
            a = np.flatnonzero(active)
            ga = g[a].reshape(a.size, 3 * m)
            Kd = dT[a, None, None] * ga[:, :, None] * ga[:, None, :]          # (na, 3m, 3m)
            H = (np.eye(3)[None, None] - u[a, :, :, None] * u[a, :, None, :]) / ell_safe[a, :, None, None]
            H *= T[a, None, None, None]
            Kd = Kd.reshape(a.size, m, 3, m, 3)
            j = np.arange(m - 1)
            Kd[:, j, :, j, :] += H.transpose(1, 0, 2, 3)
            Kd[:, j + 1, :, j + 1, :] += H.transpose(1, 0, 2, 3)
            Kd[:, j, :, j + 1, :] -= H.transpose(1, 0, 2, 3)
            Kd[:, j + 1, :, j, :] -= H.transpose(1, 0, 2, 3)
            dof = (3 * idx[a][:, :, None] + np.arange(3)[None, None, :]).reshape(a.size, 3 * m)
            rows = np.repeat(dof[:, :, None], 3 * m, axis=2)
            cols = np.repeat(dof[:, None, :], 3 * m, axis=1)
            K = sp.csr_matrix((Kd.reshape(-1), (rows.reshape(-1), cols.reshape(-1))), shape=(3 * npts, 3 * npts))
        else:
            K = sp.csr_matrix((3 * npts, 3 * npts))
    return StrandResult(float(W.sum()), l, T, f, K)


# ------------------------------------------------------------------------- collagen fibres
RADIAL_FRACTIONS = {"R1I": 0.65, "R1A": 0.738, "R2A": 0.825, "R3A": 0.913, "R4A": 1.0}   # LSSBase.java l. 509-807, 2537-2656
FIBRE_VOLUME_FRACTION = 0.16                                                         # LSSBase.java l. 509-807, 2537-2656


def fibre_areas(volume_an_m3: float, fractions: np.ndarray, total_lengths_m: np.ndarray) -> tuple[float, np.ndarray]:
    """r_ref = sqrt(0.16 V_AN / (π Σ f_i² L_i)); A_i = π (f_i r_ref)² (LSSBase.java l. 509-807, 2537-2656). Returns (r_ref, A_i)."""
    f = np.asarray(fractions, float)
    L = np.asarray(total_lengths_m, float)
    r_ref = np.sqrt(FIBRE_VOLUME_FRACTION * volume_an_m3 / (np.pi * np.sum(f ** 2 * L)))
    return float(r_ref), np.pi * (f * r_ref) ** 2


def strand_energy(s: StrandSet, X: np.ndarray, scale: float = 1.0) -> float:
    return evaluate_strands(s, X, tangent=False, scale=scale).energy


# ------------------------------------------------------------------------------ force elements
@dataclass(frozen=True, eq=False)
class StrandElement:
    """Passive strands of a block (ligaments, annulus fibres): the law alone sets the tension."""

    strands: StrandSet

    @property
    def name(self) -> str:
        return self.strands.name

    def evaluate(self, ctx: Context, X: np.ndarray, tangent: bool = True) -> ElementResult:
        r = evaluate_strands(self.strands, X, tangent=tangent)
        return ElementResult(energy=r.energy, f=r.f, K=r.K, detail=r)


@dataclass(frozen=True, eq=False)
class FollowerPath:
    """Follower-load paths (constant-tension strands through body-fixed particles; Remus et al.
    2021, Sect. 2.4: two SimpleAxialMuscles without stiffness or damping). The gain is the load
    case's follower force F_FL, ramped by the load factor λ unless ``load.follower_ramped`` is
    False (then held at F_FL); d/dλ of the forces is reported as input "load_factor"."""

    strands: StrandSet

    @property
    def name(self) -> str:
        return self.strands.name

    def evaluate(self, ctx: Context, X: np.ndarray, tangent: bool = True) -> ElementResult:
        F = float(ctx.load.follower_N)
        ramped = bool(ctx.load.follower_ramped)
        lam = float(ctx.inputs.load_factor)
        r = evaluate_strands(self.strands, X, tangent=tangent, scale=(lam if ramped else 1.0) * F)
        unit = evaluate_strands(self.strands, X, tangent=False, scale=F).f if ramped else np.zeros_like(X)
        return ElementResult(energy=r.energy, f=r.f, K=r.K, d_inputs={"load_factor": (unit[..., None], None)},
                             detail=r)
