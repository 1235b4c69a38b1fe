"""Automatic anatomical landmarks on bone surfaces, TGT axes.

The recipes are this project's automatic stand-in for the supervised virtual palpation of Remus et
al. (2023), §2.2; they were designed and tested on the REF (Christophy 2012) and TGT (VHP) meshes.

Both skeletons are first brought into TGT axes (x anterior, y left, z superior; the REF by its
segment placement ``S·v + t`` and the axis change R). Every recipe uses only symmetric, axis-based queries in a *canonical bone frame*: the
frame in which the bone is upright with its mid-sagittal plane at y = 0. By default that is the
world frame. ``detect(..., pose=T)`` says the bone was moved by the rigid 4x4 ``T`` (canonical →
world): the mesh is brought back by T⁻¹, detected, and the landmarks moved by T, so detection is
exactly equivariant under announced rigid motions. Unannounced small motions test the recipes'
pose sensitivity (see :mod:`preprocessing.registration.affine`, repeatability).

Recipes (codes; anatomist names are ``<bone>_<label>``, :data:`LABELS`):

* vertebra (L1–L5, and any T1–T12): mid-sagittal section at y = +0.2 mm, loops chained, the most
  anterior loop is the vertebral body (VB). VB_c (VB loop area centroid), local ``up`` from the
  endplate face normals (3 iterations from +z), ``ant`` = y × up; VB_sup/VB_inf/VB_ant/VB_post
  (line VB_c ± t·axis ∩ VB loop), SP_tip / LAM (posterior loops, min / max ant-coordinate),
  TP_L/R (centroid of the 2 mm band at the ±y extreme), SAP_L/R and IAP_L/R (max / min
  up-coordinate among vertices posterior of VB_post − 2 mm with 4 mm < ±y < 35 mm) — set A, 13.
* sacrum: S1_sup (area centroid of faces facing the L5 inferior endplate: n·u > 0.7, < 25 mm,
  |y| < 20 mm, needs ``context['L5_VB_inf']``), PROM, APEX, ALA_L/R.
* pelvis: ASIS_L/R, ICtop_L/R, PSIS_L/R, LAT_L/R, PS, HJC_L/R (seeded RANSAC sphere, radius
  18–32 mm, 1.5 mm band, concavity check) — 11.
* humerus (side R or L): HH (iterative sphere fit to the top 35 mm), GT, LT, SH100, SH150.

Refinements of the first recipe versions, for repeatability (measured, docs/registration.md): every
"extreme vertex" landmark (SAP/IAP, ASIS, ICtop, PSIS, LAT, GT, LT) is the centroid of the
candidate vertices within ``extreme_band_m`` (2 mm) of the extreme, not a single vertex; the
shaft centroids SH100/SH150 are perimeter centroids of the horizontal section at that level
instead of the centroid of the vertices within ±12 mm (vertex centroids move with remeshing);
the acetabular RANSAC sphere is refined by 5 robust least-squares rounds.

Landmark sides: ``_L`` = left = +y, ``_R`` = right = −y (TGT axes).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping

import numpy as np
import trimesh

from preprocessing.core.errors import MAX_COORDINATE_M, LSSInputError
from preprocessing.core.geometry import fit_sphere
from preprocessing.core.tables import Column, TableSchema, read_table

MM = 1e-3

LABELS: Mapping[str, str] = {
    "VB_c": "vertebral_body_centre", "VB_sup": "superior_endplate_centre", "VB_inf": "inferior_endplate_centre",
    "VB_ant": "vertebral_body_anterior_wall_midpoint", "VB_post": "vertebral_body_posterior_wall_midpoint",
    "LAM": "laminar_junction", "SP_tip": "spinous_process_tip",
    "TP_L": "transverse_process_tip_L", "TP_R": "transverse_process_tip_R",
    "SAP_L": "superior_articular_process_tip_L", "SAP_R": "superior_articular_process_tip_R",
    "IAP_L": "inferior_articular_process_tip_L", "IAP_R": "inferior_articular_process_tip_R",
    "S1_sup": "S1_superior_endplate_centre", "PROM": "promontory", "APEX": "apex",
    "ALA_L": "ala_lateral_tip_L", "ALA_R": "ala_lateral_tip_R",
    "ASIS_L": "anterior_superior_iliac_spine_L", "ASIS_R": "anterior_superior_iliac_spine_R",
    "ICtop_L": "iliac_crest_top_L", "ICtop_R": "iliac_crest_top_R",
    "PSIS_L": "posterior_superior_iliac_spine_L", "PSIS_R": "posterior_superior_iliac_spine_R",
    "LAT_L": "iliac_tubercle_L", "LAT_R": "iliac_tubercle_R", "PS": "pubic_symphysis",
    "HJC_L": "hip_joint_centre_L", "HJC_R": "hip_joint_centre_R",
    "HH": "head_centre", "GT": "greater_tubercle", "LT": "lesser_tubercle",
    "SH100": "shaft_centroid_100mm", "SH150": "shaft_centroid_150mm",
}
CODE_OF_LABEL = {v: k for k, v in LABELS.items()}


class LandmarkError(RuntimeError):
    """A recipe could not find its landmark on this mesh (names bone, landmark and why)."""


def landmark_name(bone: str, code: str) -> str:
    return f"{bone}_{LABELS[code]}"


def code_of(bone: str, name: str) -> str:
    return CODE_OF_LABEL[name[len(bone) + 1:]]


# --- geometry helpers ----------------------------------------------------------------------------

def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    if n == 0:
        raise LandmarkError("zero vector")
    return v / n


def section_loops(mesh: trimesh.Trimesh, y: float, min_area_m2: float = 1e-6) -> list[np.ndarray]:
    """Closed loops of the section of ``mesh`` with the plane y = const, as (n, 3) arrays.

    Segments from ``trimesh.intersections.mesh_plane`` are chained by shared end points (rounded
    to 0.1 µm); open chains (non-manifold input) and loops under ``min_area_m2`` are dropped.
    """
    seg = trimesh.intersections.mesh_plane(mesh, plane_normal=[0.0, 1.0, 0.0], plane_origin=[0.0, y, 0.0])
    if len(seg) == 0:
        return []
    ends = seg.reshape(-1, 3)
    keys = np.round(ends[:, [0, 2]] / 1e-7).astype(np.int64)
    _, node = np.unique(keys, axis=0, return_inverse=True)
    node = node.reshape(-1, 2)
    pos = np.zeros((node.max() + 1, 3))
    pos[node.reshape(-1)] = ends
    adj: dict[int, list[int]] = {}
    for e, (a, b) in enumerate(node):
        if a == b:
            continue
        adj.setdefault(int(a), []).append(e)
        adj.setdefault(int(b), []).append(e)
    used = np.zeros(len(node), bool)
    used[node[:, 0] == node[:, 1]] = True
    loops = []
    for e0 in range(len(node)):
        if used[e0]:
            continue
        used[e0] = True
        start, cur = int(node[e0, 0]), int(node[e0, 1])
        chain = [start, cur]
        closed = False
        while True:
            nxt = [e for e in adj.get(cur, []) if not used[e]]
            if not nxt:
                closed = cur == start
                break
            e = nxt[0]
            used[e] = True
            a, b = node[e]
            cur = int(b if a == cur else a)
            if cur == start:
                closed = True
                break
            chain.append(cur)
        if closed and len(chain) >= 3:
            P = pos[chain]
            if abs(_shoelace(P[:, [0, 2]])[0]) >= min_area_m2:
                loops.append(P)
    return loops


def _shoelace(P2: np.ndarray) -> tuple[float, np.ndarray]:
    """Signed area and area centroid of a closed 2-D polygon (n, 2)."""
    x, y = P2[:, 0], P2[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    A = cr.sum() / 2.0
    if A == 0:
        return 0.0, P2.mean(axis=0)
    c = np.array([((x + xn) * cr).sum(), ((y + yn) * cr).sum()]) / (6.0 * A)
    return float(A), c


def ray_polygon(origin2: np.ndarray, d2: np.ndarray, P2: np.ndarray) -> np.ndarray:
    """First intersection (t > 0) of the ray origin + t·d with the closed polygon P2 (n, 2)."""
    a, b = P2, np.roll(P2, -1, axis=0)
    e = b - a
    den = d2[0] * e[:, 1] - d2[1] * e[:, 0]
    w = a - origin2
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[:, 0] * e[:, 1] - w[:, 1] * e[:, 0]) / den
        s = (w[:, 0] * d2[1] - w[:, 1] * d2[0]) / den
    ok = (np.abs(den) > 1e-18) & (t > 0) & (s >= 0) & (s <= 1)
    if not ok.any():
        raise LandmarkError("ray does not meet the vertebral-body loop")
    return origin2 + t[ok].min() * d2


def _band_centroid(V: np.ndarray, score: np.ndarray, band: float) -> np.ndarray:
    return V[score >= score.max() - band].mean(axis=0)


def _extreme(V: np.ndarray, score: np.ndarray, mask: np.ndarray | None, band: float, what: str) -> np.ndarray:
    """Centroid of the (masked) vertices within ``band`` of the maximum score (band 0: the single vertex)."""
    idx = np.flatnonzero(mask) if mask is not None else np.arange(len(V))
    if len(idx) == 0:
        raise LandmarkError(f"no candidate vertex for {what}")
    sc = score[idx]
    if band <= 0:
        return V[idx[np.argmax(sc)]]
    return V[idx[sc >= sc.max() - band]].mean(axis=0)


def plane_section_centroid(mesh: trimesh.Trimesh, z: float) -> np.ndarray:
    """Perimeter centroid (segment-length weighted) of the section z = const."""
    seg = trimesh.intersections.mesh_plane(mesh, plane_normal=[0.0, 0.0, 1.0], plane_origin=[0.0, 0.0, z])
    if len(seg) == 0:
        raise LandmarkError(f"no section at z = {z * 1e3:.1f} mm")
    w = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
    return (w[:, None] * seg.mean(axis=1)).sum(axis=0) / w.sum()


# --- recipes -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RecipeParams:
    """Recipe constants (this project's choices, see the module docstring), metres."""

    section_y_m: float = 0.2 * MM
    min_loop_area_m2: float = 1.0 * MM * MM
    up_face_halfwidth_m: float = 20 * MM
    up_cos: float = 0.6
    up_iterations: int = 3
    band_m: float = 2 * MM
    sap_post_margin_m: float = 2 * MM
    sap_y_min_m: float = 4 * MM
    sap_y_max_m: float = 35 * MM
    s1_cos: float = 0.7
    s1_dist_m: float = 25 * MM
    s1_halfwidth_m: float = 20 * MM
    prom_halfwidth_m: float = 6 * MM
    prom_depth_m: float = 20 * MM
    ps_halfwidth_m: float = 5 * MM
    hjc_r_min_m: float = 18 * MM
    hjc_r_max_m: float = 32 * MM
    hjc_band_m: float = 1.5 * MM
    hjc_min_y_m: float = 40 * MM
    hjc_concave_fraction: float = 0.8
    hjc_iterations: int = 3000
    hjc_seed: int = 20230
    hjc_refine_rounds: int = 5
    hh_window_m: float = 35 * MM
    hh_rounds: int = 5
    gt_window_m: float = 45 * MM
    extreme_band_m: float = 2 * MM   # extreme-vertex landmarks: centroid of the 2 mm band (0 = single vertex)


def vertebra(mesh: trimesh.Trimesh, p: RecipeParams, context=None) -> dict[str, np.ndarray]:
    loops = section_loops(mesh, p.section_y_m, p.min_loop_area_m2)
    if len(loops) < 2:
        raise LandmarkError(f"mid-sagittal section has {len(loops)} loop(s); need the body and the arch")
    cx = [np.mean(L[:, 0]) for L in loops]
    k = int(np.argmax(cx))
    vb = loops[k][:, [0, 2]]
    post = np.vstack([L for i, L in enumerate(loops) if i != k])
    _, c2 = _shoelace(vb)
    vbc = np.array([c2[0], 0.0, c2[1]])
    # local up from endplate normals
    fn, fc, fa = mesh.face_normals, mesh.triangles_center, mesh.area_faces
    sel = (fc[:, 0] > vb[:, 0].min()) & (np.abs(fc[:, 1]) < p.up_face_halfwidth_m)
    up = np.array([0.0, 0.0, 1.0])
    for _ in range(p.up_iterations):
        c = fn[sel] @ up
        w = fa[sel][:, None] * fn[sel]
        v = w[c > p.up_cos].sum(axis=0) - w[c < -p.up_cos].sum(axis=0)
        v[1] = 0.0
        up = _unit(v)
    ant = _unit(np.cross([0.0, 1.0, 0.0], up))
    if ant[0] < 0:
        ant = -ant
    out = {"VB_c": vbc}
    o2 = c2
    for code, d in (("VB_sup", up), ("VB_inf", -up), ("VB_ant", ant), ("VB_post", -ant)):
        q = ray_polygon(o2, d[[0, 2]], vb)
        out[code] = np.array([q[0], 0.0, q[1]])
    a_post = (post - vbc) @ ant
    out["SP_tip"] = post[np.argmin(a_post)] * [1, 0, 1]
    out["LAM"] = post[np.argmax(a_post)] * [1, 0, 1]
    V = mesh.vertices
    out["TP_L"] = _band_centroid(V, V[:, 1], p.band_m)
    out["TP_R"] = _band_centroid(V, -V[:, 1], p.band_m)
    a = (V - vbc) @ ant
    u = (V - vbc) @ up
    a_lim = (out["VB_post"] - vbc) @ ant - p.sap_post_margin_m
    for s, tag in ((1.0, "L"), (-1.0, "R")):
        m = (a < a_lim) & (s * V[:, 1] > p.sap_y_min_m) & (s * V[:, 1] < p.sap_y_max_m)
        out[f"SAP_{tag}"] = _extreme(V, u, m, p.extreme_band_m, f"SAP_{tag}")
        out[f"IAP_{tag}"] = _extreme(V, -u, m, p.extreme_band_m, f"IAP_{tag}")
    return out


def sacrum(mesh: trimesh.Trimesh, p: RecipeParams, context=None) -> dict[str, np.ndarray]:
    if not context or "L5_VB_inf" not in context:
        raise LandmarkError("the S1_sup recipe needs the L5 inferior endplate centre (context['L5_VB_inf'])")
    l5 = np.asarray(context["L5_VB_inf"], float)
    fc, fn, fa = mesh.triangles_center, mesh.face_normals, mesh.area_faces
    d = l5 - fc
    dist = np.linalg.norm(d, axis=1)
    u = d / np.maximum(dist, 1e-12)[:, None]
    m = ((fn * u).sum(axis=1) > p.s1_cos) & (dist < p.s1_dist_m) & (np.abs(fc[:, 1]) < p.s1_halfwidth_m)
    if not m.any():
        raise LandmarkError("no sacrum face faces the L5 inferior endplate")
    s1 = (fa[m][:, None] * fc[m]).sum(axis=0) / fa[m].sum()
    s1[1] = 0.0
    V = mesh.vertices
    out = {"S1_sup": s1}
    mm = (np.abs(V[:, 1]) < p.prom_halfwidth_m) & (V[:, 2] > s1[2] - p.prom_depth_m)
    if not mm.any():
        raise LandmarkError("no midline vertex near S1_sup for the promontory")
    idx = np.flatnonzero(mm)
    out["PROM"] = V[idx[np.argmax(V[idx, 0] + V[idx, 2])]] * [1, 0, 1]
    out["APEX"] = _band_centroid(V, -V[:, 2], p.band_m)
    out["ALA_L"] = _band_centroid(V, V[:, 1], p.band_m)
    out["ALA_R"] = _band_centroid(V, -V[:, 1], p.band_m)
    return out


def _ransac_sphere(P: np.ndarray, N: np.ndarray, p: RecipeParams, rng: np.random.Generator):
    n = len(P)
    if n < 4:
        raise LandmarkError(f"{n} candidate vertices for the acetabular sphere")
    K = p.hjc_iterations
    S = np.array([rng.choice(n, 4, replace=False) for _ in range(K)])
    Q = P[S]                                             # (K, 4, 3)
    A = np.concatenate([2 * Q, np.ones((K, 4, 1))], axis=2)
    b = (Q ** 2).sum(axis=2)
    det = np.linalg.det(A)
    ok = np.abs(det) > 1e-30
    sol = np.full((K, 4), np.nan)
    sol[ok] = np.linalg.solve(A[ok], b[ok][..., None])[..., 0]
    c = sol[:, :3]
    r = np.sqrt(np.maximum(sol[:, 3] + (c ** 2).sum(axis=1), 0.0))
    ok &= (r >= p.hjc_r_min_m) & (r <= p.hjc_r_max_m)
    best, best_n = None, 0
    idx_ok = np.flatnonzero(ok)
    if len(idx_ok) == 0:
        raise LandmarkError("no RANSAC sample gave a sphere within the radius bounds")
    D = np.linalg.norm(P[None, :, :] - c[idx_ok, None, :], axis=2)   # (k, n)
    inl = np.abs(D - r[idx_ok, None]) < p.hjc_band_m
    to_c = c[idx_ok, None, :] - P[None, :, :]
    concave = (to_c * N[None, :, :]).sum(axis=2) > 0
    n_in = inl.sum(axis=1)
    frac = (inl & concave).sum(axis=1) / np.maximum(n_in, 1)
    score = np.where(frac >= p.hjc_concave_fraction, n_in, 0)
    j = int(np.argmax(score))
    if score[j] < 4:
        raise LandmarkError("RANSAC found no concave sphere")
    best = inl[j]
    cc, rr = fit_sphere(P[best])
    # robust refinement around the best sample: re-select concave points near the sphere, refit
    for _ in range(p.hjc_refine_rounds):
        dev = np.abs(np.linalg.norm(P - cc, axis=1) - rr)
        conc = ((cc - P) * N).sum(axis=1) > 0
        sel = (dev < max(p.hjc_band_m, 2 * np.median(dev[best]))) & conc
        if sel.sum() < 4:
            break
        c2, r2 = fit_sphere(P[sel])
        if not (p.hjc_r_min_m <= r2 <= p.hjc_r_max_m):
            break
        cc, rr, best = c2, r2, sel
    best_n = int(best.sum())
    return cc, rr, best_n


def pelvis(mesh: trimesh.Trimesh, p: RecipeParams, context=None) -> dict[str, np.ndarray]:
    V = mesh.vertices
    zbar = V[:, 2].mean()
    hw = np.abs(V[:, 1]).max()
    out = {}
    for s, tag in ((1.0, "L"), (-1.0, "R")):
        sy = s * V[:, 1]
        b = p.extreme_band_m
        out[f"ASIS_{tag}"] = _extreme(V, V[:, 0], (V[:, 2] > zbar) & (sy > 0.3 * hw), b, f"ASIS_{tag}")
        out[f"ICtop_{tag}"] = _extreme(V, V[:, 2], sy > 0, b, f"ICtop_{tag}")
        out[f"PSIS_{tag}"] = _extreme(V, -V[:, 0], (V[:, 2] > zbar) & (sy > 0) & (sy < 0.5 * hw), b, f"PSIS_{tag}")
        out[f"LAT_{tag}"] = _extreme(V, sy, sy > 0.3 * hw, b, f"LAT_{tag}")
    m = (np.abs(V[:, 1]) < p.ps_halfwidth_m) & (V[:, 2] < zbar)
    if not m.any():
        raise LandmarkError("no midline vertex below the mean height for the pubic symphysis")
    idx = np.flatnonzero(m)
    ps = V[idx[V[idx, 0] >= V[idx, 0].max() - p.band_m]].mean(axis=0)
    ps[1] = 0.0
    out["PS"] = ps
    Nv = mesh.vertex_normals
    rng = np.random.default_rng(p.hjc_seed)
    for s, tag in ((1.0, "L"), (-1.0, "R")):
        m = (s * V[:, 1] > p.hjc_min_y_m) & (V[:, 2] > ps[2] - 10 * MM) & (V[:, 2] < out[f"ASIS_{tag}"][2]) \
            & (s * Nv[:, 1] > 0.2)
        c, r, n_in = _ransac_sphere(V[m], Nv[m], p, rng)
        out[f"HJC_{tag}"] = c
    return out


def _humerus(side: str):
    s_lat = -1.0 if side == "R" else 1.0

    def recipe(mesh: trimesh.Trimesh, p: RecipeParams, context=None) -> dict[str, np.ndarray]:
        V = mesh.vertices
        top = V[:, 2].max()
        P = V[V[:, 2] > top - p.hh_window_m]
        keep = np.ones(len(P), bool)
        for _ in range(p.hh_rounds):
            if keep.sum() < 4:
                raise LandmarkError("too few vertices for the head sphere")
            c, r = fit_sphere(P[keep])
            dev = np.abs(np.linalg.norm(P - c, axis=1) - r)
            keep = dev < max(2 * MM, 2 * np.median(dev[keep]))
        out = {"HH": c}
        w = V[:, 2] > top - p.gt_window_m
        out["GT"] = _extreme(V, s_lat * V[:, 1], w, p.extreme_band_m, "GT")
        out["LT"] = _extreme(V, V[:, 0], w, p.extreme_band_m, "LT")
        for code, depth in (("SH100", 0.100), ("SH150", 0.150)):
            if V[:, 2].min() > top - depth:
                raise LandmarkError(f"the shaft does not reach {depth * 1e3:.0f} mm below the top")
            out[code] = plane_section_centroid(mesh, top - depth)
        return out

    return recipe


Recipe = Callable[[trimesh.Trimesh, RecipeParams, Mapping | None], dict]
RECIPES: Mapping[str, Recipe] = {
    "vertebra": vertebra, "sacrum": sacrum, "pelvis": pelvis,
    "humerus_R": _humerus("R"), "humerus_L": _humerus("L"),
}
RECIPE_CODES: Mapping[str, tuple[str, ...]] = {
    "vertebra": ("VB_c", "VB_sup", "VB_inf", "VB_ant", "VB_post", "LAM", "SP_tip", "TP_L", "TP_R",
                 "SAP_L", "SAP_R", "IAP_L", "IAP_R"),
    "sacrum": ("S1_sup", "PROM", "APEX", "ALA_L", "ALA_R"),
    "pelvis": ("ASIS_L", "ASIS_R", "ICtop_L", "ICtop_R", "PSIS_L", "PSIS_R", "LAT_L", "LAT_R", "PS",
               "HJC_L", "HJC_R"),
    "humerus_R": ("HH", "GT", "LT", "SH100", "SH150"),
    "humerus_L": ("HH", "GT", "LT", "SH100", "SH150"),
}


def recipe_for(bone: str) -> str:
    """Recipe name for a bone: L1–L5 and T1–T12 vertebra, sacrum, pelvis, humerus_r/l."""
    if (bone[0] in "LT" and bone[1:].isdigit()):
        return "vertebra"
    if bone in ("sacrum", "pelvis"):
        return bone
    if bone in ("humerus_r", "humerus_l"):
        return "humerus_" + bone[-1].upper()
    raise KeyError(f"no landmark recipe for bone {bone!r}")


def _apply(T: np.ndarray, P: np.ndarray) -> np.ndarray:
    return np.asarray(P, float) @ T[:3, :3].T + T[:3, 3]


def detect(mesh: trimesh.Trimesh, bone: str, recipe: str | None = None, context: Mapping | None = None,
           pose: np.ndarray | None = None, params: RecipeParams = RecipeParams()) -> dict[str, np.ndarray]:
    """Landmarks (code → (3,) m, world) of ``bone`` on ``mesh``; ``pose`` = canonical → world (4x4)."""
    recipe = recipe or recipe_for(bone)
    ctx = dict(context or {})
    if pose is not None:
        T = np.asarray(pose, float)
        Ti = np.linalg.inv(T)
        mesh = trimesh.Trimesh(_apply(Ti, mesh.vertices), mesh.faces, process=False)
        ctx = {k: _apply(Ti, v) for k, v in ctx.items()}
    try:
        out = RECIPES[recipe](mesh, params, ctx)
    except LandmarkError as exc:
        raise LandmarkError(f"{bone}: {exc}") from None
    if pose is not None:
        out = {k: _apply(T, v) for k, v in out.items()}
    return {k: np.asarray(v, float) for k, v in out.items()}


# --- landmark sets and user overrides ---------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Landmark:
    name: str          # anatomist name, e.g. L3_spinous_process_tip
    code: str          # recipe code, e.g. SP_tip
    bone: str
    position_m: np.ndarray
    source: str        # "auto:<recipe>" or "user:<csv file>"


def landmark_set(bone: str, detected: Mapping[str, np.ndarray], recipe: str) -> dict[str, Landmark]:
    out = {}
    for code, p in detected.items():
        a = np.array(p, float)
        a.setflags(write=False)
        out[landmark_name(bone, code)] = Landmark(landmark_name(bone, code), code, bone, a, f"auto:{recipe}")
    return out


def user_landmark_file(landmark_dir: str | Path, skeleton: str, bone: str) -> Path:
    return Path(landmark_dir) / f"{skeleton}_{bone}.csv"


#: Schema of a user landmark override (``name,x_m,y_m,z_m``; TGT axes, metres, within the model's size).
LANDMARK_SCHEMA = TableSchema("landmark override", (
    Column("name", unique=True),
    *(Column(f"{a}_m", "float", min=-MAX_COORDINATE_M, max=MAX_COORDINATE_M, unit="m") for a in "xyz")))


def read_user_landmarks(path: str | Path, bone: str) -> dict[str, np.ndarray]:
    """User landmarks ``name,x_m,y_m,z_m`` (TGT axes; REF already mapped by ``S·v + t`` and R).

    ``name`` is the anatomist name (``L3_spinous_process_tip``) or the recipe code (``SP_tip``); both
    spellings of one landmark count as a duplicate. Read with :data:`LANDMARK_SCHEMA` (UTF-8 with or
    without BOM, finite coordinates within the model's size, no short rows, no cut last line)."""
    path = Path(path)
    out: dict[str, np.ndarray] = {}
    first: dict[str, int] = {}
    for i, r in read_table(path, LANDMARK_SCHEMA):
        name = r["name"]
        if name in LABELS:
            name = landmark_name(bone, name)
        if not name.startswith(bone + "_") or name[len(bone) + 1:] not in CODE_OF_LABEL:
            raise LSSInputError(path, f"unknown landmark {r['name']!r}", line=i, location="column name",
                                expected=f"a name '{bone}_<label>' with a label of {sorted(CODE_OF_LABEL)}")
        if name in out:
            raise LSSInputError(path, f"duplicate landmark {name} (first on line {first[name]})", line=i,
                                expected="each landmark once")
        first[name] = i
        out[name] = np.array([r["x_m"], r["y_m"], r["z_m"]], dtype=float)
    return out


def apply_overrides(landmarks: Mapping[str, Landmark], bone: str, path: str | Path | None) -> dict[str, Landmark]:
    """Replace or add landmarks from a user CSV (if it exists)."""
    out = dict(landmarks)
    if path is None or not Path(path).is_file():
        return out
    for name, xyz in read_user_landmarks(path, bone).items():
        xyz.setflags(write=False)
        out[name] = Landmark(name, code_of(bone, name), bone, xyz, f"user:{path}")
    return out
