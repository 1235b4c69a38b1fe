"""Facet joints: FE inferior facets in frictionless unilateral contact with the rigid articular process.

**FE facet geometry (variant ``v2_extruded``, LSSBase.java l. 1723-1877, the default).** For each of the 10
inferior-facet OBJ surfaces of the upper vertebra:

1. translate the surface by 0.5 mm along the normalised sum of the file ``vn`` normals;
2. extrude one layer of wedge6 along the per-vertex *winding* normals (normalised sum of the unit
   face normals of the incident faces), thickness +1.5 mm for left and −1.5 mm for right facets;
3. the base (front) layer is free and makes contact, the extruded back layer is attached to the
   upper vertebra.

Variant ``v1_legacy`` uses the V1.x wedge6 meshes from ``.node/.elem`` with their ``_RB.txt``
attached back layer (LSSBase.java at tag V1.1, l. 1720-1790); the free nodes are the contact nodes.

**Contact.** Penalty on the signed distance d of each free facet node to the closed articular-process
(PD) mesh of the lower vertebra (d > 0 outside): E = ½ k_i min(d, 0)², k_i = k_A · A_i with A_i the
node's tributary surface area (one third of the adjacent triangle areas; front layer of the facet).
The force is smoothed at onset, F = k_i g²/(2δ) for a penetration g < δ = 20 µm and k_i (g − δ/2)
beyond, so the contact stiffness does not jump from 0 to k_i. d is precomputed once per PD mesh on a
regular grid in the lower vertebra's body frame (unsigned distance by
``trimesh.proximity.closest_point``, sign by the generalised winding number of the closed mesh) and
interpolated with a uniform quadratic B-spline (C¹: continuous normals) with analytic gradient and
Hessian; beyond the grid box it is continued linearly (C¹), so a node sliding out of the box keeps
its contact (the box is the free nodes' bounding box plus ``sdf_margin_m``, 5 mm). With
k_A = 1e11 Pa/m a contact pressure of 1 MPa gives 10 µm penetration (cartilage layer:
E/t = 3.5 MPa/1.5 mm = 2.3e9 Pa/m, i.e. the penalty is ~40× stiffer than the layer it compresses).
"""
from __future__ import annotations

import hashlib
import logging
import os
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import trimesh.proximity

from sim.bodies.multibody import skew
from sim.forces.elements import Context, ElementResult

log = logging.getLogger(__name__)

GAP_M = 0.5e-3          # initial translation [m], LSSBase.java l. 1764
THICKNESS_M = 1.5e-3    # extrusion thickness [m], LSSBase.java l. 1779-1805
SMOOTHING_M = 20e-6     # penalty onset smoothing δ [m] (quadratic force up to 20 µm penetration)


# ---------------------------------------------------------------------------------- geometry
@dataclass(frozen=True)
class FacetMesh:
    """One FE inferior facet: wedge6 nodes in world reference coordinates."""

    level: str
    side: str
    coords: np.ndarray          # (n, 3) [m]
    conn: np.ndarray            # (ne, 6)
    free: np.ndarray            # indices of free (contact) nodes
    attached: np.ndarray        # indices attached to the upper vertebra
    contact_area: np.ndarray    # (len(free),) tributary area of the contact nodes [m²]
    variant: str


def _face_normals(V, F):
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    a = np.linalg.norm(n, axis=1)
    return n / a[:, None], 0.5 * a


def _tributary(V, F, n_nodes):
    _, area = _face_normals(V, F)
    A = np.zeros(n_nodes)
    np.add.at(A, F.reshape(-1), np.repeat(area / 3.0, 3))
    return A


def _wedge_volumes(X, conn):
    """Volume of linear wedges by splitting into 3 tets (sign tells orientation)."""
    def tet(a, b, c, d):
        return np.einsum("ij,ij->i", X[b] - X[a], np.cross(X[c] - X[a], X[d] - X[a])) / 6.0
    c = conn.T
    return tet(c[0], c[1], c[2], c[3]) + tet(c[1], c[2], c[3], c[4]) + tet(c[2], c[3], c[4], c[5])


def extruded_facet(surface, level: str, side: str) -> FacetMesh:
    """v2.0 extruded facet from an inferior-facet TriMesh with file normals (LSSBase.java l. 1723-1877)."""
    V = np.asarray(surface.vertices, float)
    F = np.asarray(surface.faces, np.int64)
    if surface.face_normals_file is None:
        raise ValueError(f"{surface.source}: facet surface without vn normals (needed for the 0.5 mm translation)")
    t = surface.face_normals_file.sum(axis=0)
    t = t / np.linalg.norm(t)
    V0 = V + GAP_M * t
    fn, _ = _face_normals(V0, F)
    vn = np.zeros_like(V0)
    np.add.at(vn, F.reshape(-1), np.repeat(fn, 3, axis=0))
    vn /= np.linalg.norm(vn, axis=1)[:, None]
    d = THICKNESS_M if side == "l" else -THICKNESS_M
    n = len(V0)
    X = np.vstack([V0, V0 + d * vn])
    conn = np.hstack([F, F + n])
    vol = _wedge_volumes(X, conn)
    flip = vol < 0
    conn[flip] = conn[flip][:, [0, 2, 1, 3, 5, 4]]
    return FacetMesh(level, side, X, conn, np.arange(n), np.arange(n, 2 * n), _tributary(V0, F, n), "v2_extruded")


def legacy_facet(joint) -> FacetMesh:
    """V1.x wedge6 facet (FEPart + indices of the attached back layer), LSSBase.java at tag V1.1, l. 1720-1790."""
    part = joint.legacy_fe
    if part is None:
        raise ValueError(f"facet {joint.level}{joint.side}: no legacy FE mesh in the data")
    X = np.asarray(part.coords, float)
    conn = np.asarray(part.conn, np.int64).copy()
    vol = _wedge_volumes(X, conn)
    conn[vol < 0] = conn[vol < 0][:, [2, 1, 0, 5, 4, 3]]
    att = np.asarray(joint.legacy_attached, np.int64)
    free = np.setdiff1d(np.arange(len(X)), att)
    # contact faces: the wedge triangle (bottom or top) whose nodes are all free
    tri = np.vstack([conn[:, :3], conn[:, 3:]])
    isfree = np.zeros(len(X), bool)
    isfree[free] = True
    tri = tri[isfree[tri].all(axis=1)]
    A = _tributary(X, tri, len(X))[free]
    return FacetMesh(joint.level, joint.side, X, conn, free, att, A, "v1_legacy")


# --------------------------------------------------------------------- signed-distance grid
@dataclass(frozen=True)
class SDFGrid:
    """Signed distance [m] on a regular grid in a body frame (d > 0 outside the mesh)."""

    origin: np.ndarray      # (3,) body-frame coordinates of value[0,0,0]
    spacing: float
    values: np.ndarray      # (nx, ny, nz)

    def evaluate(self, y: np.ndarray, extrapolate: bool = True):
        """Quadratic B-spline (C¹) d, ∇d (n,3), ∇²d (n,3,3) at body-frame points y (n,3).

        A uniform quadratic B-spline of the grid values: reproduces linear fields exactly (a planar
        distance function), smooths by O(h²·curvature), and — unlike trilinear interpolation — has a
        continuous gradient, so contact normals do not jump at cell faces (Newton converges).

        Outside the interpolation box [origin + h, origin + (shape − 2) h] the field is continued
        linearly from the closest box point c: d(y) = d(c) + ∇d(c)·(y − c), which keeps d and ∇d
        continuous across the box faces (a node that slides out of the box while in contact keeps
        its force; with "no contact outside" the force would jump and Newton stall). Its gradient is
        ∇d(c) + P H(c)(y − c) and its Hessian H P + P H − P H P, with P selecting the axes along which
        y is inside (the spline's third derivatives are left out: exact for fields up to quadratic).
        ``extrapolate=False``: d = +inf outside (used while building the grid).
        """
        y = np.atleast_2d(y)
        s = (y - self.origin) / self.spacing
        shape = np.array(self.values.shape)
        sc = np.clip(s, 1.0, shape - 2.0)
        ex = s - sc                                                    # (n,3) grid units, 0 inside
        outside = np.any(ex != 0.0, axis=1)
        i = np.clip(np.rint(sc).astype(np.int64), 1, shape - 2)
        t = sc - i                                                     # in [-0.5, 0.5]
        w = np.stack([(0.5 - t) ** 2 / 2, 0.75 - t ** 2, (0.5 + t) ** 2 / 2], axis=2)     # (n,3 axes,3)
        dw = np.stack([-(0.5 - t), -2 * t, 0.5 + t], axis=2)
        ddw = np.broadcast_to(np.array([1.0, -2.0, 1.0]), w.shape)
        off = np.arange(-1, 2)
        c = self.values[(i[:, 0, None, None, None] + off[None, :, None, None]),
                        (i[:, 1, None, None, None] + off[None, None, :, None]),
                        (i[:, 2, None, None, None] + off[None, None, None, :])]      # (n,3,3,3)
        wx, wy, wz = w[:, 0], w[:, 1], w[:, 2]
        dx, dy, dz = dw[:, 0], dw[:, 1], dw[:, 2]
        hx, hy, hz = ddw[:, 0], ddw[:, 1], ddw[:, 2]
        e = lambda a, b, cc: np.einsum("nabc,na,nb,nc->n", c, a, b, cc)
        d = e(wx, wy, wz)
        g = np.stack([e(dx, wy, wz), e(wx, dy, wz), e(wx, wy, dz)], axis=1) / self.spacing
        H = np.empty((len(y), 3, 3))
        H[:, 0, 0] = e(hx, wy, wz)
        H[:, 1, 1] = e(wx, hy, wz)
        H[:, 2, 2] = e(wx, wy, hz)
        H[:, 0, 1] = H[:, 1, 0] = e(dx, dy, wz)
        H[:, 0, 2] = H[:, 2, 0] = e(dx, wy, dz)
        H[:, 1, 2] = H[:, 2, 1] = e(wx, dy, dz)
        H /= self.spacing ** 2
        if np.any(outside):
            o = np.flatnonzero(outside)
            if not extrapolate:
                d[o] = np.inf
                g[o] = 0.0
                H[o] = 0.0
            else:
                r = ex[o] * self.spacing                               # y − c [m]
                Hc = H[o]
                Pm = (ex[o] == 0.0).astype(float)                      # 1 on the axes inside the box
                d[o] += np.einsum("ni,ni->n", g[o], r)
                g[o] += Pm * np.einsum("nij,nj->ni", Hc, r)
                HP = Hc * Pm[:, None, :]
                H[o] = HP + np.swapaxes(HP, 1, 2) - Pm[:, :, None] * HP
        bad = ~np.isfinite(d)
        if np.any(bad):
            d[bad] = np.inf
            g[bad] = 0.0
            H[bad] = 0.0
        return d, g, H


def build_sdf(mesh, lo: np.ndarray, hi: np.ndarray, spacing: float, offset: np.ndarray,
              cache_dir: str | Path | None = None) -> SDFGrid:
    """SDF of a closed TriMesh (world coordinates) on a grid covering body-frame box [lo, hi].

    ``offset`` converts body-frame to world coordinates at the reference (world = body + offset).
    """
    n = np.maximum(np.ceil((hi - lo) / spacing).astype(int) + 1, 2)
    key = None
    if cache_dir is not None:
        h = hashlib.sha1(b"sdf-v3-bspline-band")
        for a in (mesh.vertices, mesh.faces, lo, n, np.array([spacing]), offset):
            h.update(np.ascontiguousarray(a).tobytes())
        key = Path(cache_dir) / f"sdf_{h.hexdigest()[:16]}.npz"
        if key.exists():
            z = np.load(key)
            return SDFGrid(z["origin"], float(z["spacing"]), z["values"])
    axes = [lo[k] + spacing * np.arange(n[k]) for k in range(3)]
    P = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3) + offset
    # coarse pass (4× spacing), then exact values only in the band |d| < band around the surface
    step = 4
    nc = (n - 1) // step + 5
    lo_c = np.asarray(lo, float) - step * spacing            # one coarse node of margin on every side
    coarse_axes = [lo_c[k] + step * spacing * np.arange(nc[k]) for k in range(3)]
    Pc = np.stack(np.meshgrid(*coarse_axes, indexing="ij"), axis=-1).reshape(-1, 3) + offset
    coarse = SDFGrid(lo_c, step * spacing, _signed_distance(mesh, Pc).reshape(tuple(nc)))
    sd, _, _ = coarse.evaluate(P - offset, extrapolate=False)
    band = ~np.isfinite(sd) | (np.abs(sd) < 1.0e-3 + step * spacing)
    sd[band] = _signed_distance(mesh, P[band])
    sd = sd.reshape(tuple(n))
    grid = SDFGrid(np.asarray(lo, float), float(spacing), sd)
    if key is not None:
        key.parent.mkdir(parents=True, exist_ok=True)
        # unique temporary name: rules running in parallel may build the same grid at the same time
        tmp = key.with_name(f"{key.stem}.{os.getpid()}.{threading.get_ident()}.tmp.npz")
        np.savez(tmp, origin=grid.origin, spacing=grid.spacing, values=grid.values)
        tmp.replace(key)
    return grid


def _signed_distance(mesh, P):
    """Exact signed distance to a closed TriMesh: trimesh closest point; sign from the closest face's
    outward normal, falling back to the generalised winding number where that is ambiguous."""
    tm = mesh.to_trimesh()
    c, dist, tri = trimesh.proximity.closest_point(tm, P)
    fn = tm.face_normals[tri]
    v = P - c
    dot = np.einsum("ij,ij->i", v, fn)
    sign = np.sign(dot)
    amb = np.abs(dot) < 0.5 * dist
    if np.any(amb):
        wn = mesh.winding_number(P[amb], chunk=512)
        sign[amb] = np.where(wn > 0.5, -1.0, 1.0)
    return np.where(dist == 0, 0.0, sign * dist)


# ---------------------------------------------------------------------------- contact law
@dataclass
class ContactEval:
    energy: float
    d: np.ndarray           # (n,) signed distance [m]
    f: np.ndarray           # (n,3) contact force on the nodes [N]
    Kxx: np.ndarray         # (n,3,3) −∂f/∂x
    Kxb: np.ndarray         # (n,3,6) −∂f/∂(δo, δθ) of the PD body
    Kbx: np.ndarray         # (n,6,3) −∂W/∂x (W: wrench on the PD body about its origin)
    Kbb: np.ndarray         # (6,6)   −∂W/∂(δo, δθ)
    W: np.ndarray           # (6,)    reaction wrench on the PD body


def penalty_law(g: np.ndarray, k: np.ndarray, delta: float):
    """Smoothed penalty on the penetration g = −d ≥ 0: F = k g²/(2δ) for g < δ, k (g − δ/2) beyond
    (C¹ force, continuous stiffness at contact onset). Returns (energy, F, dF/dg)."""
    g = np.maximum(g, 0.0)
    quad = g < delta
    F = np.where(quad, k * g ** 2 / (2 * delta), k * (g - delta / 2))
    dF = np.where(quad, k * g / delta, k)
    W = np.where(quad, k * g ** 3 / (6 * delta), k * (delta ** 2 / 6 + (g ** 2 - delta ** 2) / 2 - delta * (g - delta) / 2))
    return W, F, dF


def evaluate_contact(grid: SDFGrid, k_node: np.ndarray, X: np.ndarray, R: np.ndarray, o: np.ndarray,
                     delta: float = SMOOTHING_M) -> ContactEval:
    """Penalty contact of nodes X (world) with the SDF of a body at pose (R, o)."""
    y = (X - o) @ R
    d, gl, Hl = grid.evaluate(y)
    act = d < 0
    k = np.asarray(k_node, float)
    W_, F, dF = penalty_law(np.where(act, -d, 0.0), k, delta)
    n = gl @ R.T
    Hw = np.einsum("ij,njk,lk->nil", R, Hl, R)
    f = F[:, None] * n
    A = dF[act, None, None] * (n[act, :, None] * n[act, None, :]) - F[act, None, None] * Hw[act]
    m = len(X)
    Kxx = np.zeros((m, 3, 3))
    Kxb = np.zeros((m, 3, 6))
    Kbx = np.zeros((m, 6, 3))
    Kbb = np.zeros((6, 6))
    W = np.zeros(6)
    if np.any(act):
        r = X[act] - o
        Sr = skew(r)
        Sn = skew(n[act])
        fa = f[act]
        Sf = skew(fa)
        dfdx = -A
        dfdo = A
        dfdt = -A @ Sr - F[act, None, None] * Sn
        Kxx[act] = -dfdx
        Kxb[act, :, :3] = -dfdo
        Kxb[act, :, 3:] = -dfdt
        # body force −f, moment −r × f
        Kbx[act, :3, :] = dfdx
        Kbx[act, 3:, :] = -Sf + Sr @ dfdx
        Kbb[:3, :3] = dfdo.sum(0)
        Kbb[:3, 3:] = dfdt.sum(0)
        Kbb[3:, :3] = (Sf + Sr @ dfdo).sum(0)
        Kbb[3:, 3:] = (Sr @ dfdt).sum(0)
        W[:3] = -fa.sum(0)
        W[3:] = -np.cross(r, fa).sum(0)
    return ContactEval(float(np.sum(W_)), d, f, Kxx, Kxb, Kbx, Kbb, W)


# ---------------------------------------------------------------------------- force element
@dataclass(frozen=True, eq=False)
class ContactElement:
    """Penalty contact of the points ``nodes`` of a block with the SDF of table body ``body``
    (its wrench acts on that body about its frame origin: the body must be dynamic or fixed)."""

    nodes: np.ndarray
    body: int
    grid: SDFGrid
    k_node: np.ndarray
    name: str = "contact"

    def evaluate(self, ctx: Context, X: np.ndarray, tangent: bool = True) -> ElementResult:
        kin = ctx.kin
        ce = evaluate_contact(self.grid, self.k_node, X[self.nodes], kin.R_WB[self.body], kin.p_WB[self.body])
        npts = len(X)
        f = np.zeros((npts, 3))
        f[self.nodes] = ce.f
        out = ElementResult(energy=ce.energy, f=f, detail=ce)
        has_dofs = ctx.mb.carrier[self.body] == self.body
        if has_dofs:
            out.bodies = (int(self.body),)
            out.W = ce.W.copy()
        if tangent:
            act = np.flatnonzero(np.isfinite(ce.d) & (ce.d < 0))
            dd = (3 * self.nodes[act][:, None] + np.arange(3)).ravel()
            rr = np.repeat(dd.reshape(-1, 3), 3, axis=1).ravel()
            cc = np.tile(dd.reshape(-1, 3), (1, 3)).ravel()
            out.K = sp.csr_matrix((ce.Kxx[act].ravel(), (rr, cc)), shape=(3 * npts, 3 * npts))
            if has_dofs:
                out.Kxb = np.zeros((3 * npts, 6))
                out.Kbx = np.zeros((6, 3 * npts))
                out.Kxb[dd] = ce.Kxb[act].reshape(-1, 6)
                out.Kbx[:, dd] = ce.Kbx[act].transpose(1, 0, 2).reshape(6, -1)
                out.Kbb = ce.Kbb.copy()
        return out
