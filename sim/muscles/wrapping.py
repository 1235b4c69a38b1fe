"""Muscle wrapping around cylinders and ellipsoids: the ArtiSynth knot-strand method, solved once per step.

**Method** (the paper's model: ArtiSynth ``MultiPointSpring`` imported through the OpenSim parser,
Remus et al. 2023, Sect. 2.2). Every wrappable segment carries m knots (``round(length / 2 mm)``,
``ForceSpringBase.getNumWrapPoints``), massless points between its two end points. The knot strand is
the minimiser of the artificial energy

    E = Σ ½ K_w |x_{k+1} − x_k|²  +  Σ_contacting ½ K_c d_k²

(``MultiPointSpring.WrapSegment.computeEnergy``; d_k signed distance of knot k to the deepest-penetrated
obstacle, outward normal n_k), found by a damped Newton method (``WrapSegment.updateWrapStrand``): the
block-tridiagonal system ``(B + D/m² I) Δx = f`` with diagonal blocks ``2K_w I + K_c (n nᵀ + d ∂n/∂x)`` and
off-diagonal blocks ``−K_w I`` (``updateStiffness``, ``solveForKnotDisplacements``) is solved in O(m) -
here for all wrapped segments of all fascicles at once as one banded system (bandwidth 3) with
:func:`scipy.linalg.solve_banded`; the step is limited to ``maxWrapDisplacement``, turned into a descent
direction when cos(f, Δx) < 0.01, and followed by ArtiSynth's line search on E (extend by +1 up to s = 3
while E falls and dE/ds ≤ 0 and the contacts did not change, else bisect up to three times;
``MultiPointSpring.lineSearch``). Convergence: unchanged contacts and |f| < K_w L tol sqrt(1/m)
(``WrapSegment.getForceTol``). Defaults K_w = 1, D = 10 K_w, K_c = 10, tol = 1e-5, 10 iterations per step
and 100 at the first solve (``MultiPointSpring`` defaults, ``preadvance``).

ArtiSynth's line search is implemented but **off by default** (``WrapSettings.line_search``): measured on
a cylinder wrap of 185 knots it stalled the contact-set changes (not converged after 100 iterations), while
the plain damped Newton iteration with the step limit converged in 17 iterations to 7 µm of the helical
geodesic. Free knots within ``WrapSettings.stiffness_margin_m`` (10 µm) of a surface keep the normal
contact stiffness K_c n nᵀ in the Newton matrix (they get no force): this changes only the iteration, not
its fixed point, and stops the lift-off / fall-through oscillation of whole contact runs after a warm start
that ArtiSynth's separation control addresses. Not reproduced: ArtiSynth's separation control (``applySeparationControl``, a look-ahead that rescales a
step that would break a whole contact group) and its oscillation bookkeeping; the line search and the step
limit are applied per wrapped segment.

**Paths** (``solve_wrapping(kernels=...)``): the numpy reference iterates all segments together (one
banded system); the default compiled path (:mod:`sim.muscles.wrap_kernels`) iterates each segment on its
own (the segments are independent: a converged segment costs nothing more) with a block Thomas solve -
the same knots to round-off - and skips a converged segment whose end points and obstacles did not move.

**Obstacles** (``RigidCylinder``, ``RigidEllipsoid``, ``maspack.geometry.QuadraticUtils``): the cylinder is
infinite along its local z, d = ρ − r, radial normal, ∂n/∂x = (I − n nᵀ − e_z e_zᵀ)/ρ; the ellipsoid
distance is the Euclidean distance to the nearest surface point, found as the root of Eberly's
one-dimensional function (``QuadraticUtils.nearestPointEllipsoid``; safeguarded Newton here), with the
normal ∝ (x/a², y/b², z/c²) at that point and ∂n/∂x = W (I + d W)⁻¹, W the Weingarten map there (the form
``u0u0ᵀ/(r0 + d) + u1u1ᵀ/(r1 + d)`` of ``RigidEllipsoid.computeDnrm``). Points beyond 1.5 r (cylinder) or
with x²/a² + y²/b² + z²/c² ≥ 2 (ellipsoid) are "outside" without a distance query, as in ArtiSynth.

**Warm start** (``updateContactingKnotPositions``): knots that touched an obstacle are moved rigidly with
it (saved obstacle-body coordinates); free knots get displacements interpolated linearly in the knot index
from their anchored neighbours (contacting knots and the moved segment end points).

**A/B points** (``WrapSegment.updateSubSegments``): each run of consecutive knots touching one obstacle is a
contact; its entry point A is the surface tangent point from the previous sub-segment start pb (segment
start or the previous B) in the plane through pb that contains the first contacting knot pa and the normal
n(pa); its exit point B likewise from the following point (the next contact's first knot or the segment
end). The tangent point is computed exactly for the plane section of the quadric (ArtiSynth projects the
ellipsoid onto the nearest coordinate plane and treats the cylinder in its cross-section, interpolating z);
if no tangent exists (pb inside), A is the surface projection of pa. A and B are fixed on the obstacle's
body for the following step.

**Frozen step geometry** (:func:`path_geometry`, ``MultiPointSpring.computeLength``): straight pieces
start → A₁, B₁ → A₂, …, B_k → end between body-fixed points plus, per fascicle, the frozen extra length
(knot-polyline length minus the pieces' lengths at the solve), so that at the solve the length equals
ArtiSynth's polyline length and J_l = Σ u_pᵀ(J_end − J_start) (the arc on the surface adds no rate term).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgError, solve_banded, solveh_banded

from sim.bodies.multibody import Kinematics
from sim.muscles import wrap_kernels
from sim.muscles.paths import PathGeometry, PathSet, straight_geometry

OUTSIDE = 1e10          # distance returned for points far from an obstacle [m]


# --------------------------------------------------------------------------------------------------
# obstacle geometry (local coordinates)
# --------------------------------------------------------------------------------------------------
def obstacle_poses(paths: PathSet, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
    """World poses (R_WO (no,3,3), p_WO (no,3)) of the obstacles."""
    if not paths.obstacles:
        return np.zeros((0, 3, 3)), np.zeros((0, 3))
    R_BO = np.array([o.R_BO for o in paths.obstacles])
    p_BO = np.array([o.p_BO for o in paths.obstacles])
    Rb = kin.R_WB[paths.obs_body]
    return Rb @ R_BO, kin.p_WB[paths.obs_body] + np.einsum("nij,nj->ni", Rb, p_BO)


def _nearest_ellipsoid(y: np.ndarray, e: np.ndarray, iterations: int = 60) -> np.ndarray:
    """Nearest surface points of ellipsoids (semi-axes e (N,3)) to points y (N,3), local coordinates.

    Root t > −e_min² of F(t) = Σ (e_i z_i / (t + e_i²))² − 1, z = |y| (Eberly, "Distance from a point to an
    ellipse, an ellipsoid, or a hyperellipsoid"; ArtiSynth ``QuadraticUtils.nearestPointEllipsoid``), by
    Newton steps safeguarded with bisection on the bracket [t_lo, t_hi]; x_i = e_i² y_i / (t + e_i²)."""
    z = np.maximum(np.abs(y), 1e-15)
    k = np.argmin(e, axis=1)
    r = np.arange(len(y))
    ek, zk = e[r, k], z[r, k]
    ez = e * z
    lo = -ek ** 2 + ek * zk                               # F(lo) >= 0
    hi = -ek ** 2 + np.linalg.norm(ez, axis=1)            # F(hi) <= 0
    t = lo.copy()
    e2 = e ** 2
    for _ in range(iterations):
        q = ez / (t[:, None] + e2)
        F = np.sum(q ** 2, axis=1) - 1.0
        dF = -2.0 * np.sum(q ** 2 / (t[:, None] + e2), axis=1)
        lo = np.where(F > 0, t, lo)
        hi = np.where(F <= 0, t, hi)
        tn = t - F / np.where(dF < 0, dF, -1.0)
        bad = ~((tn > lo) & (tn < hi))
        tn = np.where(bad, 0.5 * (lo + hi), tn)
        done = np.abs(tn - t) <= 1e-15 * np.maximum(1.0, np.abs(t)) + 1e-18
        t = tn
        if np.all(done):
            break
    return e2 * y / (t[:, None] + e2)


def surface_query(kind: np.ndarray, axes: np.ndarray, x: np.ndarray, normal_derivative: bool = True,
                  margin: float | None = None):
    """Signed distance d (N,), outward normal n (N,3) and ∂n/∂x (N,3,3) of local points x (N,3).

    ``kind``: 0 cylinder (axis z, radius axes[:,0]), 1 ellipsoid (semi-axes ``axes``). ``margin``: the
    distance is computed only for points inside or within ``margin`` of the surface; the others are
    reported as OUTSIDE (default: ArtiSynth's 1.5 r and x²/a²+y²/b²+z²/c² < 2)."""
    N = len(x)
    d = np.full(N, OUTSIDE)
    n = np.zeros((N, 3))
    n[:, 0] = 1.0
    dn = np.zeros((N, 3, 3))
    cyl = kind == 0
    if np.any(cyl):
        ic = np.nonzero(cyl)[0]
        r = axes[ic, 0]
        rho = np.hypot(x[ic, 0], x[ic, 1])
        near = rho < (1.5 * r if margin is None else r + margin)
        ic, r, rho = ic[near], r[near], rho[near]
        nc = np.zeros((len(ic), 3))
        nc[:, 0] = 1.0
        ok = rho > 0
        nc[ok, :2] = x[ic[ok], :2] / rho[ok, None]
        d[ic], n[ic] = rho - r, nc
        if normal_derivative:
            Pz = np.diag([1.0, 1.0, 0.0])
            dnc = (Pz[None] - nc[:, :, None] * nc[:, None, :]) / np.where(ok, rho, 1.0)[:, None, None]
            dnc[~ok] = 0.0
            dn[ic] = dnc
    ell = kind == 1
    if np.any(ell):
        ie = np.nonzero(ell)[0]
        phi = np.sum((x[ie] / axes[ie]) ** 2, axis=1)
        lim = 2.0 if margin is None else (1.0 + margin / axes[ie].min(axis=1)) ** 2
        near = phi < lim
        ie, phi = ie[near], phi[near]
        if len(ie):
            y = x[ie]
            en = axes[ie]
            xs = _nearest_ellipsoid(y, en)
            g = xs / en ** 2
            gn = np.linalg.norm(g, axis=1)
            nn = g / gn[:, None]
            dist = np.linalg.norm(y - xs, axis=1)
            dd = np.where(phi < 1.0, -dist, dist)
            d[ie], n[ie] = dd, nn
            if normal_derivative:
                P = np.eye(3)[None] - nn[:, :, None] * nn[:, None, :]
                Wm = np.einsum("nij,nj,njk->nik", P, 1.0 / en ** 2, P) / gn[:, None, None]
                dn[ie] = Wm @ np.linalg.inv(np.eye(3)[None] + dd[:, None, None] * Wm)
    return d, n, dn


def _obstacle_arrays(paths: PathSet):
    kind = np.array([0 if o.kind == "cylinder" else 1 for o in paths.obstacles], dtype=np.int64)
    axes = np.array([o.semi_axes_m for o in paths.obstacles]).reshape(-1, 3)
    return kind, axes


# --------------------------------------------------------------------------------------------------
# state
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class WrapState:
    """Per-step wrapping state (SI units, world coordinates unless stated).

    Knots (K = paths.n_knots): ``knots_W``, ``knot_contact`` (obstacle index or −1), ``knot_local``
    (contacting knots in the obstacle-body frame, the carrying table body's frame). Wrapped segments (W):
    ``seg_start_W``/``seg_end_W`` (end points at the solve), ``polyline_length_m``, ``iterations``,
    ``converged``, ``force_norm``. Contacts (C, ordered by segment, then along it): ``run_wseg``,
    ``run_obs``, ``run_first``/``run_last`` (knot indices), A/B points ``A_local``/``B_local`` in the
    obstacle-body frame and ``A_W``/``B_W`` in the world. Obstacles: world poses ``obstacle_R_W``/
    ``obstacle_p_W`` at the solve."""

    knots_W: np.ndarray
    knot_contact: np.ndarray
    knot_local: np.ndarray
    knot_distance: np.ndarray
    seg_start_W: np.ndarray
    seg_end_W: np.ndarray
    polyline_length_m: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    force_norm: np.ndarray
    run_wseg: np.ndarray
    run_obs: np.ndarray
    run_first: np.ndarray
    run_last: np.ndarray
    A_local: np.ndarray
    B_local: np.ndarray
    A_W: np.ndarray
    B_W: np.ndarray
    obstacle_R_W: np.ndarray
    obstacle_p_W: np.ndarray

    def __post_init__(self):
        for v in self.__dict__.values():
            if isinstance(v, np.ndarray):
                v.setflags(write=False)


class _Strand:
    """Work arrays of one solve (local to :func:`solve_wrapping`; nothing is kept between calls)."""

    def __init__(self, paths: PathSet, R_WO, p_WO):
        W = paths.n_wrapped_segments
        K = paths.n_knots
        self.paths = paths
        self.K, self.W = K, W
        self.kseg = np.repeat(np.arange(W), paths.wseg_knots)
        first = paths.knot_offset[:-1]
        last = paths.knot_offset[1:] - 1
        self.is_first = np.zeros(K, bool)
        self.is_first[first] = True
        self.is_last = np.zeros(K, bool)
        self.is_last[last] = True
        k = np.arange(K)
        # neighbours in the extended array [knots (K); starts (W); ends (W)]
        self.prev = np.where(self.is_first, K + self.kseg, k - 1)
        self.next = np.where(self.is_last, K + W + self.kseg, k + 1)
        # knot-obstacle candidate pairs
        counts = paths.wseg_knots[paths.pair_wseg]
        self.q_knot = np.concatenate([np.arange(paths.knot_offset[w], paths.knot_offset[w + 1])
                                      for w in paths.pair_wseg]) if len(counts) else np.zeros(0, np.int64)
        self.q_obs = np.repeat(paths.pair_obs, counts)
        self.kind, self.axes = _obstacle_arrays(paths)
        self.R_WO, self.p_WO = R_WO, p_WO
        s = paths.settings
        self.Kw, self.Kc = s.wrap_stiffness, s.contact_stiffness
        self.damp = s.damping / paths.wseg_knots.astype(float) ** 2      # D / m²
        self.maxd = paths.max_wrap_displacement_m
        self.margin = s.stiffness_margin_m

    def contacts(self, x: np.ndarray):
        """Deepest obstacle per knot within the stiffness margin: (obstacle or −1, d, n (world), ∂n/∂x
        (world)); a knot is in contact (gets a force) if c >= 0 and d < 0."""
        K = self.K
        c = -np.ones(K, np.int64)
        d = np.zeros(K)
        n = np.zeros((K, 3))
        dn = np.zeros((K, 3, 3))
        if len(self.q_knot) == 0:
            return c, d, n, dn
        o = self.q_obs
        R = self.R_WO[o]
        xl = np.einsum("nji,nj->ni", R, x[self.q_knot] - self.p_WO[o])
        dq = np.full(len(o), OUTSIDE)
        near = np.ones(len(o), bool)
        dd, nl, dnl = surface_query(self.kind[o][near], self.axes[o][near], xl[near], margin=self.margin)
        dq[near] = dd
        pen = dq < self.margin
        if not np.any(pen):
            return c, d, n, dn
        qi = np.nonzero(pen)[0]
        order = qi[np.lexsort((dq[qi], self.q_knot[qi]))]     # by knot, deepest first
        kk = self.q_knot[order]
        firstq = order[np.r_[True, kk[1:] != kk[:-1]]]
        kn = self.q_knot[firstq]
        c[kn] = o[firstq]
        d[kn] = dq[firstq]
        Rq = R[firstq]
        n[kn] = np.einsum("nij,nj->ni", Rq, nl[firstq])
        dn[kn] = Rq @ dnl[firstq] @ np.swapaxes(Rq, 1, 2)
        return c, d, n, dn

    def ext(self, x, xs, xe):
        return np.concatenate([x, xs, xe], axis=0)

    def forces(self, x, xs, xe, c, d, n):
        X = self.ext(x, xs, xe)
        f = self.Kw * (X[self.next] - 2.0 * x + X[self.prev])
        inc = (c >= 0) & (d < 0)
        f[inc] -= self.Kc * d[inc, None] * n[inc]
        return f

    def energy(self, x, xs, xe, c, d):
        X = self.ext(x, xs, xe)
        e = 0.5 * self.Kw * np.sum((X[self.next] - x) ** 2, axis=1)
        E = np.bincount(self.kseg, e, minlength=self.W)
        # first link start -> knot 0
        E += 0.5 * self.Kw * np.sum((x[self.paths.knot_offset[:-1]] - xs) ** 2, axis=1)
        inc = (c >= 0) & (d < 0)
        E += np.bincount(self.kseg[inc], 0.5 * self.Kc * d[inc] ** 2, minlength=self.W)
        return E

    def length(self, x, xs, xe):
        X = self.ext(x, xs, xe)
        L = np.bincount(self.kseg, np.linalg.norm(X[self.next] - x, axis=1), minlength=self.W)
        return L + np.linalg.norm(x[self.paths.knot_offset[:-1]] - xs, axis=1)

    def newton_step(self, c, d, n, dn, f):
        K = self.K
        I = np.eye(3)[None]
        B = (2.0 * self.Kw + self.damp[self.kseg])[:, None, None] * I
        inc = c >= 0
        B[inc] += self.Kc * (n[inc, :, None] * n[inc, None, :] + np.minimum(d[inc], 0.0)[:, None, None] * dn[inc])
        ab = np.zeros((7, 3 * K))
        for a in range(3):
            for b in range(3):
                ab[3 + a - b, 3 * np.arange(K) + b] = B[:, a, b]
        up = ~self.is_last                              # coupling k -> k+1 inside a segment
        for a in range(3):
            cols_up = 3 * (np.nonzero(up)[0] + 1) + a
            ab[0, cols_up] = -self.Kw
            cols_lo = 3 * np.nonzero(up)[0] + a
            ab[6, cols_lo] = -self.Kw
        try:                                            # symmetric positive definite: banded Cholesky
            return solveh_banded(ab[:4], f.reshape(-1), check_finite=False).reshape(K, 3)
        except LinAlgError:
            return solve_banded((3, 3), ab, f.reshape(-1), check_finite=False).reshape(K, 3)


def _segment_ends(paths: PathSet, kin: Kinematics):
    seg = paths.wseg_segment
    i0, i1 = paths.seg_p0[seg], paths.seg_p1[seg]
    b0, b1 = paths.point_body[i0], paths.point_body[i1]
    xs = kin.p_WB[b0] + np.einsum("nij,nj->ni", kin.R_WB[b0], paths.point_local[i0])
    xe = kin.p_WB[b1] + np.einsum("nij,nj->ni", kin.R_WB[b1], paths.point_local[i1])
    return xs, xe


def _initial_knots(st: _Strand, xs, xe) -> np.ndarray:
    """Knots evenly spaced by arc length on start → (initial point) → end; the initial point is the deepest
    penetrating sample of the straight line pushed out along its normal to the surface (ArtiSynth
    ``ForceSpringBase.computeInitialPointsOld``)."""
    paths = st.paths
    m = paths.wseg_knots
    t = (np.arange(st.K) - paths.knot_offset[st.kseg] + 1.0) / (m[st.kseg] + 1.0)
    x = xs[st.kseg] + t[:, None] * (xe - xs)[st.kseg]
    c, d, n, _ = st.contacts(x)
    for w in range(st.W):
        a, b = paths.knot_offset[w], paths.knot_offset[w + 1]
        if not np.any((c[a:b] >= 0) & (d[a:b] < 0)):
            continue
        k = a + int(np.argmin(np.where((c[a:b] >= 0) & (d[a:b] < 0), d[a:b], np.inf)))
        px = x[k] - d[k] * n[k]
        P = np.array([xs[w], px, xe[w]])
        seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        tk = (np.arange(1, m[w] + 1) / (m[w] + 1.0)) * s[-1]
        x[a:b] = np.column_stack([np.interp(tk, s, P[:, j]) for j in range(3)])
    return x


def _warm_start(st: _Strand, prev: WrapState, kin: Kinematics, xs, xe) -> np.ndarray:
    """Contacting knots moved rigidly with their obstacle's body; free knots interpolated (module doc)."""
    paths = st.paths
    x = np.array(prev.knots_W, float)
    disp = np.zeros_like(x)
    inc = prev.knot_contact >= 0
    if np.any(inc):
        b = paths.obs_body[prev.knot_contact[inc]]
        new = kin.p_WB[b] + np.einsum("nij,nj->ni", kin.R_WB[b], prev.knot_local[inc])
        disp[inc] = new - x[inc]
    ds, de = xs - prev.seg_start_W, xe - prev.seg_end_W
    for w in range(st.W):
        a, b = paths.knot_offset[w], paths.knot_offset[w + 1]
        idx = np.arange(-1, b - a + 1)
        anchor = np.concatenate([[True], inc[a:b], [True]])
        D = np.concatenate([ds[w][None], disp[a:b], de[w][None]])
        ia = idx[anchor]
        free = ~inc[a:b]
        if np.any(free):
            kf = np.arange(b - a)[free]
            disp[a:b][free] = np.column_stack([np.interp(kf, ia, D[anchor][:, j]) for j in range(3)])
    return x + disp


#: values of the ``kernels`` argument of :func:`solve_wrapping`
KERNELS = ("compiled", "numpy")


def solve_wrapping(paths: PathSet, kin: Kinematics, previous: WrapState | None = None,
                   max_iterations: int = 10, kernels: str = "compiled", skip_unmoved: bool = True) -> WrapState:
    """Knot-strand solve of all wrapped segments at the poses ``kin`` (module doc).

    ``previous`` None: knots initialised on the (deflected) straight line and solved with
    ``paths.settings.initial_iterations`` iterations; otherwise warm-started from ``previous`` with
    ``max_iterations``. ``kernels``: "compiled" (per-segment numba iteration of
    :mod:`sim.muscles.wrap_kernels`; with the line search enabled the numpy path is used) or "numpy" (the
    reference path: all segments iterated together with numpy). Both give the same knots to round-off
    (up to a contact decision that round-off flips). ``skip_unmoved`` (compiled path): a segment that
    converged in ``previous`` and whose end points and candidate obstacles have exactly the same world
    poses keeps its knots without an iteration (the reference path takes one more Newton step, of the
    order of the convergence tolerance)."""
    if kernels not in KERNELS:
        raise ValueError(f"solve_wrapping: kernels must be one of {KERNELS}, got {kernels!r}")
    R_WO, p_WO = obstacle_poses(paths, kin)
    st = _Strand(paths, R_WO, p_WO)
    xs, xe = _segment_ends(paths, kin)
    if kernels == "numpy" or paths.settings.line_search:
        return _solve_reference(paths, kin, previous, max_iterations, st, xs, xe)
    W = st.W
    iters = np.full(W, max_iterations if previous is not None else paths.settings.initial_iterations, np.int64)
    skip = np.zeros(W, bool)
    if previous is None:
        x = _initial_knots(st, xs, xe)
    else:
        x = np.array(previous.knots_W, float)
        disp = np.zeros_like(x)
        inc = previous.knot_contact >= 0
        if np.any(inc):
            b = paths.obs_body[previous.knot_contact[inc]]
            disp[inc] = kin.p_WB[b] + np.einsum("nij,nj->ni", kin.R_WB[b], previous.knot_local[inc]) - x[inc]
        if skip_unmoved:
            moved_obs = (np.any(R_WO != previous.obstacle_R_W, axis=(1, 2))
                         | np.any(p_WO != previous.obstacle_p_W, axis=1))
            moved = np.any(xs != previous.seg_start_W, axis=1) | np.any(xe != previous.seg_end_W, axis=1)
            moved |= np.bincount(paths.pair_wseg, moved_obs[paths.pair_obs], minlength=W) > 0
            skip = ~moved & previous.converged
            iters[skip] = 0
        contact = np.where(skip[st.kseg], -1, previous.knot_contact)
        disp[skip[st.kseg]] = 0.0
        wrap_kernels.warm_start(x, contact, disp, xs, xe, np.asarray(previous.seg_start_W),
                                np.asarray(previous.seg_end_W), paths.knot_offset, ~skip)
    pair_offset = np.searchsorted(paths.pair_wseg, np.arange(W + 1)).astype(np.int64)
    m = paths.wseg_knots.astype(float)
    tol_fac = st.Kw * paths.settings.convergence_tol * np.sqrt(1.0 / m)
    c, d, n, iterations, converged, fnorm, L = wrap_kernels.solve_segments(
        x, xs, xe, paths.knot_offset, pair_offset, paths.pair_obs, R_WO, p_WO, st.kind, st.axes, float(st.Kw),
        float(st.Kc), st.damp, float(st.maxd), float(st.margin), tol_fac, iters)
    converged |= skip
    return _finish(st, paths, kin, x, c, d, n, xs, xe, L, iterations, converged, fnorm)


def _solve_reference(paths: PathSet, kin: Kinematics, previous: WrapState | None, max_iterations: int,
                     st: _Strand, xs: np.ndarray, xe: np.ndarray) -> WrapState:
    """The numpy reference path of :func:`solve_wrapping` (all segments iterated together)."""
    W, K = st.W, st.K
    if previous is None:
        x = _initial_knots(st, xs, xe)
        iters = paths.settings.initial_iterations
    else:
        x = _warm_start(st, previous, kin, xs, xe)
        iters = max_iterations
    iterations = np.zeros(W, np.int64)
    converged = np.zeros(W, bool)
    c, d, n, dn = st.contacts(x)
    f = st.forces(x, xs, xe, c, d, n)
    m = paths.wseg_knots.astype(float)
    tol_fac = st.Kw * paths.settings.convergence_tol * np.sqrt(1.0 / m)
    ks = st.kseg
    for _ in range(iters):
        active = ~converged
        if not np.any(active):
            break
        iterations[active] += 1
        dx = st.newton_step(c, d, n, dn, f)
        dx[~active[ks]] = 0.0
        # step limit per segment
        mx = np.zeros(W)
        np.maximum.at(mx, ks, np.abs(dx).max(axis=1))
        sc = np.where(mx > st.maxd, st.maxd / np.where(mx > 0, mx, 1.0), 1.0)
        dx *= sc[ks, None]
        # descent direction (cos(f, dx) >= 0.01)
        fd = np.bincount(ks, np.sum(f * dx, axis=1), minlength=W)
        fn2 = np.bincount(ks, np.sum(f * f, axis=1), minlength=W)
        dn2 = np.bincount(ks, np.sum(dx * dx, axis=1), minlength=W)
        denom = np.sqrt(fn2 * dn2)
        cos = np.where(denom > 0, fd / np.where(denom > 0, denom, 1.0), 1.0)
        lam = np.where((cos < 0.01) & (fn2 > 0), denom * (0.01 - cos) / np.where(fn2 > 0, fn2, 1.0), 0.0)
        dx += lam[ks, None] * f
        E0 = st.energy(x, xs, xe, c, d)
        dE0 = -np.bincount(ks, np.sum(f * dx, axis=1), minlength=W)
        x0, c0, d0 = x, c, d

        def trial(s):
            xt = x0 + s[ks, None] * dx
            ct, dt, nt, dnt = st.contacts(xt)
            ft = st.forces(xt, xs, xe, ct, dt, nt)
            return xt, ct, dt, nt, dnt, ft, st.energy(xt, xs, xe, ct, dt), -np.bincount(ks, np.sum(ft * dx, axis=1), minlength=W)

        s = np.ones(W)
        xt, ct, dt, nt, dnt, ft, E1, dE1 = trial(s)
        changed = np.bincount(ks, (np.where(dt < 0, ct, -1) != np.where(d0 < 0, c0, -1)).astype(float), minlength=W) > 0
        Lseg = st.length(xt, xs, xe)
        fnorm = np.sqrt(np.bincount(ks, np.sum(ft * ft, axis=1), minlength=W))
        conv_now = active & ~changed & (fnorm < tol_fac * Lseg)
        if paths.settings.line_search:
            search = active & ~conv_now & (dE0 < 0)
            extend = search & (E1 < E0) & (dE1 <= 0) & ~changed
            bisect = search & ~((E1 < E0) & (dE1 <= 0))
            s_lo, f_lo = np.zeros(W), E0.copy()
            s_lo[extend], f_lo[extend] = 1.0, E1[extend]
            s_hi = np.ones(W)
            s_new = np.ones(W)
            ext_on, bis_on = extend.copy(), bisect.copy()
            for _ls in range(3):
                if not (np.any(ext_on) or np.any(bis_on)):
                    break
                s_try = np.where(ext_on, s_lo + 1.0, np.where(bis_on, 0.5 * (s_lo + s_hi), s_new))
                ext_on &= s_try <= 3.0
                s_try = np.where(ext_on | bis_on, s_try, s_new)
                _, _, _, _, _, _, Et, dEt = trial(s_try)
                ok_e = ext_on & (Et < f_lo) & (dEt <= 0)
                s_lo = np.where(ok_e, s_try, s_lo)
                f_lo = np.where(ok_e, Et, f_lo)
                ext_on = ok_e
                ok_b = bis_on & ((Et < E0) | (dEt <= 0))
                s_new = np.where(bis_on, s_try, s_new)      # last tried s is kept (ArtiSynth returns it)
                bis_on &= ~ok_b
                s_hi = np.where(bis_on, s_try, s_hi)
            s_new = np.where(extend, s_lo, s_new)
            s = np.where(search, s_new, 1.0)
            if np.any(s != 1.0):
                xt, ct, dt, nt, dnt, ft, E1, dE1 = trial(s)
        x, c, d, n, dn, f = xt, ct, dt, nt, dnt, ft
        converged |= conv_now
    fnorm = np.sqrt(np.bincount(ks, np.sum(f * f, axis=1), minlength=W))
    L = st.length(x, xs, xe)
    return _finish(st, paths, kin, x, c, d, n, xs, xe, L, iterations, converged, fnorm)


def _finish(st: _Strand, paths: PathSet, kin: Kinematics, x, c, d, n, xs, xe, L, iterations, converged,
            fnorm) -> WrapState:
    """The state from the solved knots: contacts (d < 0), their obstacle-body coordinates, A/B points."""
    knot_local = np.zeros((st.K, 3))
    c = np.where(d < 0, c, -1)
    inc = c >= 0
    if np.any(inc):
        b = paths.obs_body[c[inc]]
        knot_local[inc] = np.einsum("nji,nj->ni", kin.R_WB[b], x[inc] - kin.p_WB[b])
    runs = _ab_points(st, paths, kin, x, c, n, xs, xe)
    return WrapState(knots_W=x, knot_contact=c, knot_local=knot_local, knot_distance=d, seg_start_W=xs, seg_end_W=xe,
                     polyline_length_m=L, iterations=iterations, converged=converged, force_norm=fnorm,
                     obstacle_R_W=st.R_WO, obstacle_p_W=st.p_WO, **runs)


def _tangent_points(st: _Strand, obs, pb, pa, na):
    """Tangent points from pb (R,3) on obstacle ``obs`` in the plane through pb containing pa and n(pa)
    (world); exact for the plane section of the quadric xᵀHx = 1. Falls back to pa's surface projection."""
    R = st.R_WO[obs]
    p0 = st.p_WO[obs]
    Hd = np.array([o.hessian_diag for o in st.paths.obstacles])[obs] if len(obs) else np.zeros((0, 3))
    Hd = np.where(np.isfinite(Hd), Hd, 0.0)
    lb = np.einsum("nji,nj->ni", R, pb - p0)
    la = np.einsum("nji,nj->ni", R, pa - p0)
    ln = np.einsum("nji,nj->ni", R, na)
    e1 = la - lb
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    e2 = ln - np.sum(ln * e1, axis=1)[:, None] * e1
    e2n = np.linalg.norm(e2, axis=1)
    ok = e2n > 1e-12
    e2 /= np.where(ok, e2n, 1.0)[:, None]
    E = np.stack([e1, e2], axis=2)                                   # (R,3,2)
    Q = np.einsum("nki,nk,nkj->nij", E, Hd, E)
    g = np.einsum("nki,nk->ni", E, Hd * lb)
    c = np.sum(Hd * lb * lb, axis=1) - 1.0
    gg = np.sum(g * g, axis=1)
    ok &= (c > 0) & (gg > 0)
    ggs = np.where(gg > 0, gg, 1.0)
    y0 = -(c / ggs)[:, None] * g
    w = np.stack([-g[:, 1], g[:, 0]], axis=1) / np.sqrt(ggs)[:, None]
    A = np.einsum("ni,nij,nj->n", w, Q, w)
    B = np.einsum("ni,nij,nj->n", w, Q, y0)
    C = np.einsum("ni,nij,nj->n", y0, Q, y0) - c
    disc = B * B - A * C
    ok &= (disc >= 0) & (np.abs(A) > 1e-14)
    As = np.where(np.abs(A) > 1e-14, A, 1.0)
    sq = np.sqrt(np.maximum(disc, 0.0))
    out = np.zeros_like(pa)
    best = np.full(len(pa), np.inf)
    for sgn in (1.0, -1.0):
        tau = (-B + sgn * sq) / As
        y = y0 + tau[:, None] * w
        xl = lb + np.einsum("nij,nj->ni", E, y)
        xw = p0 + np.einsum("nij,nj->ni", R, xl)
        dist = np.linalg.norm(xw - pa, axis=1)
        better = dist < best
        out[better], best[better] = xw[better], dist[better]
    if np.any(~ok):
        bad = ~ok
        d, nn, _ = surface_query(st.kind[obs[bad]], st.axes[obs[bad]], la[bad], normal_derivative=False)
        xl = la[bad] - d[:, None] * nn
        out[bad] = p0[bad] + np.einsum("nij,nj->ni", R[bad], xl)
    return out


def _ab_points(st: _Strand, paths: PathSet, kin: Kinematics, x, c, n, xs, xe) -> dict:
    """Contacts (runs of knots on one obstacle) and their A/B points (module doc)."""
    ks = st.kseg
    K = st.K
    prev_c = np.where(st.is_first, -2, np.r_[-2, c[:-1]])
    next_c = np.where(st.is_last, -2, np.r_[c[1:], -2])
    start = (c >= 0) & (prev_c != c)
    end = (c >= 0) & (next_c != c)
    first = np.nonzero(start)[0]
    last = np.nonzero(end)[0]
    wseg = ks[first]
    obs = c[first]
    Rn = len(first)
    # B from the following point (next contact's first knot or the segment end), then A from the previous
    # sub-segment start (the previous contact's B or the segment start)
    same_prev = np.r_[False, wseg[1:] == wseg[:-1]] if Rn else np.zeros(0, bool)
    same_next = np.r_[wseg[:-1] == wseg[1:], False] if Rn else np.zeros(0, bool)
    pf = xe[wseg].copy() if Rn else np.zeros((0, 3))
    if Rn:
        pf[same_next] = x[first[np.nonzero(same_next)[0] + 1]]
    B_W = _tangent_points(st, obs, pf, x[last], n[last]) if Rn else np.zeros((0, 3))
    pb = xs[wseg].copy() if Rn else np.zeros((0, 3))
    if Rn:
        pb[same_prev] = B_W[np.nonzero(same_prev)[0] - 1]
    A_W = _tangent_points(st, obs, pb, x[first], n[first]) if Rn else np.zeros((0, 3))
    b = paths.obs_body[obs]
    A_local = np.einsum("nji,nj->ni", kin.R_WB[b], A_W - kin.p_WB[b]) if Rn else np.zeros((0, 3))
    B_local = np.einsum("nji,nj->ni", kin.R_WB[b], B_W - kin.p_WB[b]) if Rn else np.zeros((0, 3))
    return dict(run_wseg=wseg, run_obs=obs, run_first=first, run_last=last, A_local=A_local, B_local=B_local,
                A_W=A_W, B_W=B_W)


def path_geometry(paths: PathSet, wrap: WrapState | None) -> PathGeometry:
    """The frozen pieces of one step (module doc); ``wrap`` None gives the unwrapped straight path."""
    base = straight_geometry(paths)
    if wrap is None or len(wrap.run_wseg) == 0:
        return base
    keep = np.ones(len(paths.seg_muscle), bool)
    pm, b0, r0, b1, r1 = [base.piece_muscle], [base.piece_body0], [base.piece_r0], [base.piece_body1], [base.piece_r1]
    extra = np.zeros(paths.n_muscles)
    for w in np.unique(wrap.run_wseg):
        s = paths.wseg_segment[w]
        keep[s] = False
        runs = np.nonzero(wrap.run_wseg == w)[0]
        fi = paths.seg_muscle[s]
        i0, i1 = paths.seg_p0[s], paths.seg_p1[s]
        ob = paths.obs_body[wrap.run_obs[runs]]
        starts_b = np.r_[paths.point_body[i0], ob]
        starts_r = np.vstack([paths.point_local[i0][None], wrap.B_local[runs]])
        ends_b = np.r_[ob, paths.point_body[i1]]
        ends_r = np.vstack([wrap.A_local[runs], paths.point_local[i1][None]])
        pw0 = np.vstack([wrap.seg_start_W[w][None], wrap.B_W[runs]])
        pw1 = np.vstack([wrap.A_W[runs], wrap.seg_end_W[w][None]])
        extra[fi] += wrap.polyline_length_m[w] - np.linalg.norm(pw1 - pw0, axis=1).sum()
        pm.append(np.full(len(runs) + 1, fi))
        b0.append(starts_b)
        r0.append(starts_r)
        b1.append(ends_b)
        r1.append(ends_r)
    sel = [keep] + [np.ones(len(a), bool) for a in pm[1:]]
    cat = lambda lst: np.concatenate([a[k] for a, k in zip(lst, sel)], axis=0)   # noqa: E731
    return PathGeometry(paths.n_muscles, cat(pm), cat(b0), cat(r0), cat(b1), cat(r1), extra)
