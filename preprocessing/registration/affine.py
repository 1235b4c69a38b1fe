"""Per-bone registration of the reference muscle points onto the target skeleton (Remus et al.
2023, §2.2: landmark clouds, repeatability check, per-bone affine, projection onto the bone surface).

1. Landmarks on every bone of both skeletons (:mod:`preprocessing.registration.landmarks`), user overrides
   from ``data/landmarks/<skeleton>_<bone>.csv``.
2. Repeatability: detection re-run on perturbed inputs (unannounced small rigid re-posing, vertex
   jitter scaled to the mesh resolution, vertex-clustering decimation, midpoint subdivision),
   seeded. Per landmark the RMS distance from the mean over the runs; landmarks above the
   threshold on either skeleton are excluded from that bone's registration cloud (same names on
   both skeletons).
3. Per-bone least-squares transform REF (world, TGT axes) → TGT: 12-parameter affine, or a
   7-parameter similarity where the reference bone is too crude (sacrum: the 5-landmark affine is
   ill-conditioned, singular values 1.3/1.2/0.4 measured; humeri: 5 nearly collinear landmarks). RMS / max residual and
   leave-one-out errors per bone. Applied to every muscle point of that bone after the axis
   change; points labelled ``pelvis`` lying on the REF sacrum (``MF_m3t.*``, ``MF_m4t.2/.3``,
   ``MF_m5.laminar``: 23–41 mm from the pelvis mesh, < 7 mm from the sacrum mesh) use the sacrum
   transform.
4. Surface projection: every non-via point with a transform is moved to the closest point of its
   target bone surface; the moved distances are reported per group and flagged above a threshold.

Conventions: all positions metres, TGT axes (x anterior, y left, z superior). A transform ``T``
(4x4) maps REF world expressed in TGT axes to TGT world: ``x_tgt = T[:3,:3] @ x + T[:3,3]``.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np
import pandas as pd
import trimesh

from preprocessing.registration.landmarks import (RECIPE_CODES, Landmark, LandmarkError, RecipeParams, apply_overrides, detect, landmark_name,
                        landmark_set, recipe_for, user_landmark_file)
from preprocessing.core.geometry import partner_name
from preprocessing.muscles.muscle_set import MuscleSet
from preprocessing.muscles.reference_skeleton import R_REF_TO_TGT
from preprocessing.registration.bones import REGISTERED_BONES, Bone

log = logging.getLogger(__name__)

DEFAULT_MODELS = {"L1": "affine", "L2": "affine", "L3": "affine", "L4": "affine", "L5": "affine",
                  "sacrum": "similarity", "pelvis": "affine", "humerus_r": "similarity", "humerus_l": "similarity"}
MIN_LANDMARKS = {"affine": 6, "similarity": 4}
PERTURBATION_KINDS = ("repose", "jitter", "decimate", "subdivide")


@dataclass(frozen=True)
class RegistrationConfig:
    """The ``registration:`` config section (schema ``workflow/schemas/registration.schema.yaml``)."""

    seed: int = 20231223
    n_perturbations: int = 4
    repose_rotation_deg: float = 2.0
    repose_translation_m: float = 0.002
    jitter_fraction_of_edge: float = 0.1
    decimation_cell_fraction_of_edge: float = 1.0
    repeatability_threshold_m: float = 0.004
    projection_flag_threshold_m: float = 0.010
    pelvis_points_on_sacrum: bool = True
    landmark_dir: str = "data/landmarks"
    models: Mapping[str, str] = field(default_factory=lambda: dict(DEFAULT_MODELS))

    @classmethod
    def from_mapping(cls, m: Mapping | None) -> "RegistrationConfig":
        m = dict(m or {})
        models = dict(DEFAULT_MODELS)
        models.update(m.pop("models", {}) or {})
        unknown = set(m) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown registration config keys {sorted(unknown)}")
        return cls(models=models, **m)


# --- 1. landmarks ------------------------------------------------------------------------------------

def bone_order(names) -> list[str]:
    """Detection order: L5 before the sacrum (the S1_sup recipe needs L5_VB_inf)."""
    names = list(names)
    if "sacrum" in names and "L5" in names:
        names.remove("sacrum")
        names.insert(names.index("L5") + 1, "sacrum")
    return names


def detect_skeleton(bones: Mapping[str, Bone], skeleton: str, landmark_dir: str | Path | None = None,
                    params: RecipeParams = RecipeParams()) -> dict[str, dict[str, Landmark]]:
    """Landmarks of every bone of one skeleton (user CSVs override automatic ones)."""
    out: dict[str, dict[str, Landmark]] = {}
    for name in bone_order(bones):
        ctx = _context(name, out)
        lm = landmark_set(name, detect(bones[name].mesh, name, context=ctx, params=params), recipe_for(name))
        path = user_landmark_file(landmark_dir, skeleton, name) if landmark_dir else None
        out[name] = apply_overrides(lm, name, path)
        n_user = sum(v.source.startswith("user:") for v in out[name].values())
        log.info("%s %s: %d landmarks (%d from %s)", skeleton, name, len(out[name]), n_user, path)
    return out


def _context(name: str, done: Mapping[str, Mapping[str, Landmark]]) -> dict | None:
    if name == "sacrum":
        if "L5" not in done:
            raise LandmarkError("sacrum landmarks need the L5 landmarks of the same skeleton")
        return {"L5_VB_inf": done["L5"][landmark_name("L5", "VB_inf")].position_m}
    return None


def landmarks_table(skeleton: str, lms: Mapping[str, Mapping[str, Landmark]]):

    rows = [(skeleton, b, lm.name, lm.code, *lm.position_m.tolist(), lm.source)
            for b, d in lms.items() for lm in d.values()]
    return pd.DataFrame(rows, columns=["skeleton", "bone", "name", "code", "x_m", "y_m", "z_m", "source"])


def landmarks_from_table(table) -> dict[str, dict[str, Landmark]]:
    out: dict[str, dict[str, Landmark]] = {}
    for r in table.itertuples(index=False):
        p = np.array([r.x_m, r.y_m, r.z_m], float)
        p.setflags(write=False)
        out.setdefault(r.bone, {})[r.name] = Landmark(r.name, r.code, r.bone, p, r.source)
    return out


# --- 2. repeatability ---------------------------------------------------------------------------------

def random_rotation(rng: np.random.Generator, angle_rad: float) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle_rad) * K + (1 - np.cos(angle_rad)) * K @ K


def rigid(Rm: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = Rm, t
    return T


def cluster_decimate(mesh: trimesh.Trimesh, cell: float, offset: np.ndarray) -> trimesh.Trimesh:
    """Vertex-clustering decimation on a grid of size ``cell`` shifted by ``offset``."""
    key = np.floor((mesh.vertices - offset) / cell).astype(np.int64)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    V = np.zeros((counts.size, 3))
    np.add.at(V, inv, mesh.vertices)
    V /= counts[:, None]
    F = inv[mesh.faces]
    ok = (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])
    F = F[ok]
    _, first = np.unique(np.sort(F, axis=1), axis=0, return_index=True)
    F = F[np.sort(first)]
    m = trimesh.Trimesh(V, F, process=False)
    m.remove_unreferenced_vertices()
    return m


def perturbations(bone: Bone, cfg: RegistrationConfig, rng: np.random.Generator):
    """Yield (kind, run, perturbed mesh, 4x4 motion applied to the bone)."""
    mesh = bone.mesh
    edge = bone.mean_edge_m
    c = mesh.vertices.mean(axis=0)
    for k in range(cfg.n_perturbations):
        Rm = random_rotation(rng, np.radians(cfg.repose_rotation_deg))
        d = rng.normal(size=3)
        t = cfg.repose_translation_m * d / np.linalg.norm(d)
        T = rigid(Rm, c - Rm @ c + t)
        yield "repose", k, trimesh.Trimesh(mesh.vertices @ Rm.T + T[:3, 3], mesh.faces, process=False), T
    for k in range(cfg.n_perturbations):
        V = mesh.vertices + rng.normal(scale=cfg.jitter_fraction_of_edge * edge, size=mesh.vertices.shape)
        yield "jitter", k, trimesh.Trimesh(V, mesh.faces, process=False), np.eye(4)
    for k in range(cfg.n_perturbations):
        cell = cfg.decimation_cell_fraction_of_edge * edge
        yield "decimate", k, cluster_decimate(mesh, cell, rng.uniform(0, cell, 3)), np.eye(4)
    V, F = trimesh.remesh.subdivide(mesh.vertices, mesh.faces)
    yield "subdivide", 0, trimesh.Trimesh(V, F, process=False), np.eye(4)


def repeatability(bones: Mapping[str, Bone], skeleton: str, baseline: Mapping[str, Mapping[str, Landmark]],
                  cfg: RegistrationConfig, params: RecipeParams = RecipeParams(), progress: bool = False):
    """Per-landmark repeatability table of one skeleton (automatic landmarks only).

    Each bone gets its own generator seeded from (cfg.seed, skeleton, bone), so results do not
    depend on the bone order. Returned columns: skeleton, bone, name, code, n_runs, n_failed,
    rms_from_mean_m, max_from_baseline_m, rms_<kind>_m (about the baseline), source.
    """

    rows = []
    names = bone_order(bones)
    it = names
    if progress:
        from tqdm import tqdm

        it = tqdm(names, desc=f"repeatability {skeleton}", unit="bone")
    for bname in it:
        bone = bones[bname]
        seed = [cfg.seed, sum(map(ord, skeleton)), sum((i + 1) * ord(ch) for i, ch in enumerate(bname))]
        rng = np.random.default_rng(seed)
        base = baseline[bname]
        codes = RECIPE_CODES[recipe_for(bname)]
        runs: dict[str, list[tuple[str, np.ndarray]]] = {c: [] for c in codes}
        n_runs, failed = 0, []
        for kind, k, mesh, T in perturbations(bone, cfg, rng):
            n_runs += 1
            ctx = None
            if bname == "sacrum":
                l5 = baseline["L5"][landmark_name("L5", "VB_inf")].position_m
                ctx = {"L5_VB_inf": l5 @ T[:3, :3].T + T[:3, 3]}
            try:
                got = detect(mesh, bname, context=ctx, params=params)
            except LandmarkError as exc:
                failed.append(f"{kind}{k}: {exc}")
                continue
            Ti = np.linalg.inv(T)
            for c in codes:
                runs[c].append((kind, got[c] @ Ti[:3, :3].T + Ti[:3, 3]))
        if failed:
            log.warning("%s %s: %d of %d perturbed detections failed: %s", skeleton, bname, len(failed), n_runs,
                        "; ".join(failed))
        for c in codes:
            name = landmark_name(bname, c)
            P = np.array([p for _, p in runs[c]]) if runs[c] else np.zeros((0, 3))
            b = base[name].position_m if name in base else np.full(3, np.nan)
            row = {"skeleton": skeleton, "bone": bname, "name": name, "code": c, "n_runs": n_runs,
                   "n_failed": len(failed), "source": base[name].source if name in base else ""}
            if len(P):
                mean = P.mean(axis=0)
                row["rms_from_mean_m"] = float(np.sqrt(((P - mean) ** 2).sum(axis=1).mean()))
                row["max_from_baseline_m"] = float(np.linalg.norm(P - b, axis=1).max())
            else:
                row["rms_from_mean_m"] = row["max_from_baseline_m"] = float("nan")
            for kind in PERTURBATION_KINDS:
                Q = np.array([p for kd, p in runs[c] if kd == kind])
                row[f"rms_{kind}_m"] = float(np.sqrt(((Q - b) ** 2).sum(axis=1).mean())) if len(Q) else float("nan")
            rows.append(row)
    return pd.DataFrame(rows)


def _well_posed(names, positions, model: str) -> bool:
    """Enough landmarks, and not coplanar (affine) / not collinear (similarity)."""
    if len(names) < MIN_LANDMARKS[model]:
        return False
    if positions is None:
        return True
    X = np.array([positions[n] for n in names if n in positions])
    if len(X) < MIN_LANDMARKS[model]:
        return False
    sv = np.linalg.svd(X - X.mean(axis=0), compute_uv=False)
    need = 3 if model == "affine" else 2
    return bool(sv[need - 1] > 1e-3 * sv[0])   # spread in 3 (affine) or 2 (similarity) directions


def registration_sets(rep, threshold_m: float, models: Mapping[str, str],
                      positions: Mapping[str, Mapping[str, np.ndarray]] | None = None) -> dict[str, list[str]]:
    """Landmark names per bone used for registration: not flagged on either skeleton.

    A landmark is flagged when its RMS distance from the mean exceeds ``threshold_m`` on the
    reference or the target (or it was never detected in a perturbed run). Bilateral landmarks
    are kept or excluded in L/R pairs (the worse of the two decides), so the fit stays symmetric.
    If the remaining set is too small or degenerate for the bone's model (fewer than 6 / 4
    landmarks, or coplanar / collinear given ``positions`` = bone → name → xyz), the least variable
    flagged pairs are added back (logged, reported as ``kept_despite_flag``)."""
    out = {}
    for bone, g in rep.groupby("bone", sort=False):
        model = models.get(bone, "affine")
        pos = None if positions is None else positions.get(bone)
        worst = g.groupby("name", sort=False)["rms_from_mean_m"].max().fillna(np.inf)
        pair_worst = {n: max(v, worst.get(partner_name(n), -np.inf)) for n, v in worst.items()}
        ok = [n for n in worst.index if pair_worst[n] <= threshold_m]
        if not _well_posed(ok, pos, model):
            for n in sorted(worst.index, key=lambda k: pair_worst[k]):
                if _well_posed(ok, pos, model):
                    break
                if n not in ok:
                    ok += [n] + ([partner_name(n)] if partner_name(n) in worst.index and partner_name(n) not in ok else [])
            log.warning("%s: too few or degenerate landmarks below %.1f mm for a %s; kept the least variable "
                        "flagged ones", bone, threshold_m * 1e3, model)
        out[bone] = [n for n in worst.index if n in ok]
    return out


def annotate_repeatability(rep, sets: Mapping[str, list[str]], threshold_m: float):
    """Add ``flagged`` (this skeleton, this landmark) and ``used_in_registration`` columns."""
    rep = rep.copy()
    rep["flagged"] = ~(rep["rms_from_mean_m"] <= threshold_m)
    rep["used_in_registration"] = [n in sets.get(b, ()) for b, n in zip(rep["bone"], rep["name"])]
    rep["kept_despite_flag"] = rep["used_in_registration"] & rep.groupby("name")["flagged"].transform("any")
    return rep


# --- 3. transforms --------------------------------------------------------------------------------------

def fit_affine(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """12-parameter least-squares affine X → Y (n ≥ 4 non-coplanar), as 4x4."""
    X, Y = np.asarray(X, float), np.asarray(Y, float)
    if len(X) < 4:
        raise ValueError(f"an affine needs at least 4 landmarks, got {len(X)}")
    A = np.c_[X, np.ones(len(X))]
    if np.linalg.matrix_rank(A) < 4:
        raise ValueError("landmarks are coplanar: affine undetermined")
    M, *_ = np.linalg.lstsq(A, Y, rcond=None)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = M[:3].T, M[3]
    return T


def fit_similarity(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Least-squares similarity (rotation, isotropic scale, translation; Umeyama 1991) X → Y, as 4x4."""
    X, Y = np.asarray(X, float), np.asarray(Y, float)
    if len(X) < 3:
        raise ValueError(f"a similarity needs at least 3 landmarks, got {len(X)}")
    mx, my = X.mean(axis=0), Y.mean(axis=0)
    Xc, Yc = X - mx, Y - my
    U, S, Vt = np.linalg.svd(Yc.T @ Xc / len(X))
    D = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        D[2, 2] = -1
    Rm = U @ D @ Vt
    s = np.trace(np.diag(S) @ D) / (Xc ** 2).sum(axis=1).mean()
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = s * Rm, my - s * Rm @ mx
    return T


FITTERS = {"affine": fit_affine, "similarity": fit_similarity}


def apply_transform(T: np.ndarray, P: np.ndarray) -> np.ndarray:
    return np.asarray(P, float) @ np.asarray(T)[:3, :3].T + np.asarray(T)[:3, 3]


@dataclass(frozen=True, eq=False)
class BoneFit:
    bone: str
    model: str
    matrix: np.ndarray                  # 4x4
    names: tuple[str, ...]
    residuals_m: np.ndarray             # (n,) |T x - y|
    loo_errors_m: np.ndarray            # (n,) leave-one-out prediction errors
    singular_values: np.ndarray         # of the linear part
    excluded: tuple[str, ...] = ()

    @property
    def n_landmarks(self) -> int:
        return len(self.names)

    @property
    def rms_m(self) -> float:
        return float(np.sqrt(np.mean(self.residuals_m ** 2)))

    @property
    def max_m(self) -> float:
        return float(self.residuals_m.max())

    @property
    def loo_rms_m(self) -> float:
        return float(np.sqrt(np.mean(self.loo_errors_m ** 2)))

    @property
    def loo_max_m(self) -> float:
        return float(self.loo_errors_m.max())


def fit_bone(bone: str, ref: Mapping[str, Landmark], tgt: Mapping[str, Landmark], names, model: str,
             excluded=()) -> BoneFit:
    names = tuple(n for n in names if n in ref and n in tgt)
    X = np.array([ref[n].position_m for n in names])
    Y = np.array([tgt[n].position_m for n in names])
    fit = FITTERS[model]
    T = fit(X, Y)
    res = np.linalg.norm(apply_transform(T, X) - Y, axis=1)
    loo = np.empty(len(names))
    for i in range(len(names)):
        m = np.arange(len(names)) != i
        loo[i] = np.linalg.norm(apply_transform(fit(X[m], Y[m]), X[i:i + 1])[0] - Y[i])
    sv = np.linalg.svd(T[:3, :3], compute_uv=False)
    return BoneFit(bone, model, T, names, res, loo, sv, tuple(excluded))


def register_bone_pair(ref_mesh: trimesh.Trimesh, tgt_mesh: trimesh.Trimesh, bone: str, model: str = "affine",
                       recipe: str | None = None, ref_context: Mapping | None = None,
                       tgt_context: Mapping | None = None, names=None,
                       params: RecipeParams = RecipeParams()) -> BoneFit:
    """Landmark both meshes of one bone with the same recipe and fit REF → TGT (any bone with a recipe,
    e.g. a REF thoracic vertebra onto a substitute one). ``names``: landmark codes to use (default all)."""
    recipe = recipe or recipe_for(bone)
    ref = landmark_set(bone, detect(ref_mesh, bone, recipe, ref_context, params=params), recipe)
    tgt = landmark_set(bone, detect(tgt_mesh, bone, recipe, tgt_context, params=params), recipe)
    use = [landmark_name(bone, c) for c in names] if names is not None else list(ref)
    return fit_bone(bone, ref, tgt, use, model)


def fit_all(ref_lms, tgt_lms, sets: Mapping[str, list[str]], models: Mapping[str, str]) -> dict[str, BoneFit]:
    out = {}
    for bone in REGISTERED_BONES:
        if bone not in sets:
            continue
        all_names = [n for n in ref_lms[bone] if n in tgt_lms[bone]]
        excl = [n for n in all_names if n not in sets[bone]]
        out[bone] = fit_bone(bone, ref_lms[bone], tgt_lms[bone], sets[bone], models[bone], excl)
        f = out[bone]
        log.info("%s %s: n=%d RMS %.2f mm max %.2f LOO RMS %.2f max %.2f, sv %s", bone, f.model, f.n_landmarks,
                 f.rms_m * 1e3, f.max_m * 1e3, f.loo_rms_m * 1e3, f.loo_max_m * 1e3, np.round(f.singular_values, 3))
    return out


def residuals_table(fits: Mapping[str, BoneFit]):

    rows = [{"bone": b, "n_landmarks": f.n_landmarks, "model": f.model, "rms_m": f.rms_m, "max_m": f.max_m,
             "loo_rms_m": f.loo_rms_m, "loo_max_m": f.loo_max_m,
             "singular_values": " ".join(f"{s:.4f}" for s in f.singular_values),
             "excluded": " ".join(f.excluded)} for b, f in fits.items()]
    return pd.DataFrame(rows)


def landmark_residuals_table(fits: Mapping[str, BoneFit]):

    rows = [{"bone": b, "name": n, "residual_m": r, "loo_error_m": e}
            for b, f in fits.items() for n, r, e in zip(f.names, f.residuals_m, f.loo_errors_m)]
    return pd.DataFrame(rows)


def transforms_record(fits: Mapping[str, BoneFit], skeleton_translations: Mapping[str, np.ndarray]) -> dict:
    """JSON record: per bone the 4x4 REF-world(TGT axes) → TGT matrix and the REF segment → TGT matrix."""

    bones = {}
    for b, f in fits.items():
        pre = np.eye(4)
        pre[:3, :3] = R_REF_TO_TGT
        pre[:3, 3] = R_REF_TO_TGT @ np.asarray(skeleton_translations[b])
        bones[b] = {"model": f.model, "matrix": f.matrix.tolist(), "segment_to_target": (f.matrix @ pre).tolist(),
                    "n_landmarks": f.n_landmarks, "landmarks": list(f.names), "excluded": list(f.excluded),
                    "rms_m": f.rms_m, "max_m": f.max_m, "loo_rms_m": f.loo_rms_m, "loo_max_m": f.loo_max_m,
                    "singular_values": f.singular_values.tolist()}
    return {
        "description": "Per-bone transforms from the reference (Christophy) skeleton to the target (VHP) skeleton.",
        "units": "m",
        "convention": "x_tgt = M[:3,:3] @ x + M[:3,3] with 4x4 M; 'matrix' takes REF world expressed in TGT axes "
                      "(x_ref_world -> R x), 'segment_to_target' takes REF segment-frame muscle coordinates (REF axes, "
                      "as in ChristophyMuscle.txt) directly: M_seg = matrix @ [[R, R t_segment],[0,1]]",
        "axis_change_R": R_REF_TO_TGT.tolist(),
        "bones": bones,
    }


# --- point mapping ------------------------------------------------------------------------------------

def mapping_bones(ms_tgt_axes: MuscleSet, ref_bones: Mapping[str, Bone], pelvis_points_on_sacrum: bool):
    """Per point (in table order): the bone whose transform maps it and its REF distance to that bone."""
    table = ms_tgt_axes.to_frame()
    xyz = table[["x_m", "y_m", "z_m"]].to_numpy()
    mb = table["body"].to_numpy(dtype=object).copy()
    mb[~np.isin(mb, list(REGISTERED_BONES))] = ""
    dist = np.full(len(table), np.nan)
    for b in set(mb) - {""}:
        idx = np.flatnonzero(mb == b)
        _, d, _ = trimesh.proximity.closest_point(ref_bones[b].mesh, xyz[idx])
        dist[idx] = d
    if pelvis_points_on_sacrum:
        idx = np.flatnonzero(mb == "pelvis")
        _, ds, _ = trimesh.proximity.closest_point(ref_bones["sacrum"].mesh, xyz[idx])
        move = ds < dist[idx]
        mb[idx[move]] = "sacrum"
        dist[idx[move]] = ds[move]
    return table, mb, dist


def register_points(ms_tgt_axes: MuscleSet, ref_bones: Mapping[str, Bone], fits: Mapping[str, BoneFit],
                    pelvis_points_on_sacrum: bool = True):
    """Table of all points with REF coordinates (TGT axes) and their registered position (NaN if no transform)."""
    if ms_tgt_axes.frame != "reference_tgt_axes":
        raise ValueError(f"expected frame reference_tgt_axes, got {ms_tgt_axes.frame}")
    table, mb, dist = mapping_bones(ms_tgt_axes, ref_bones, pelvis_points_on_sacrum)
    xyz = table[["x_m", "y_m", "z_m"]].to_numpy()
    out = np.full_like(xyz, np.nan)
    for b in set(mb) - {""}:
        if b in fits:
            idx = np.flatnonzero(mb == b)
            out[idx] = apply_transform(fits[b].matrix, xyz[idx])
    res = table[["fascicle", "side", "group", "point_index", "n_points", "body", "kind"]].copy()
    res["mapping_bone"] = mb
    res["status"] = np.where(np.isfinite(out[:, 0]), "registered", "no_transform")
    res["x_ref_m"], res["y_ref_m"], res["z_ref_m"] = xyz.T
    res["ref_bone_distance_m"] = dist
    res["x_affine_m"], res["y_affine_m"], res["z_affine_m"] = out.T
    return res


def project_points(points, tgt_bones: Mapping[str, Bone], flag_threshold_m: float):
    """Surface projection of every registered non-via point onto its mapping bone's TGT surface."""
    res = points.copy()
    A = res[["x_affine_m", "y_affine_m", "z_affine_m"]].to_numpy()
    final = A.copy()
    proj = ((res["kind"] != "via") & (res["status"] == "registered")).to_numpy()
    moved = np.where(proj, np.nan, 0.0)
    moved[~np.isfinite(A[:, 0])] = np.nan
    signed = np.full(len(res), np.nan)
    mb = res["mapping_bone"].to_numpy()
    for b in sorted(set(mb[proj])):
        idx = np.flatnonzero(proj & (mb == b))
        mesh = tgt_bones[b].mesh
        cp, d, _ = trimesh.proximity.closest_point(mesh, A[idx])
        final[idx] = cp
        moved[idx] = d
        if mesh.is_watertight:
            signed[idx] = trimesh.proximity.signed_distance(mesh, A[idx])   # + inside
    res["projected"] = proj
    res["x_m"], res["y_m"], res["z_m"] = final.T
    res["moved_m"] = moved
    res["inside_bone_before"] = np.where(np.isfinite(signed), signed > 0, False)
    res["flagged"] = np.nan_to_num(moved, nan=0.0) > flag_threshold_m
    return res


def projection_distances_table(points):

    rows = []
    p = points[points["projected"]]
    for (side, group), g in p.groupby(["side", "group"], sort=True):
        d = g["moved_m"].to_numpy()
        rows.append({"side": side, "group": group, "n_points": len(d), "median_m": float(np.median(d)),
                     "p90_m": float(np.percentile(d, 90)), "max_m": float(d.max()), "mean_m": float(d.mean()),
                     "n_flagged": int(g["flagged"].sum()),
                     "flagged_points": " ".join(f"{a}#{b}" for a, b in
                                               zip(g.loc[g["flagged"], "fascicle"], g.loc[g["flagged"], "point_index"]))})
    return pd.DataFrame(rows)


# --- moment arms (check) ----------------------------------------------------------------------------------

def sagittal_moment_about(points_xyz: np.ndarray, centre: np.ndarray, upper_index: int, lower_index: int) -> float:
    """y-moment (TGT axes; + = flexion) about ``centre`` of a unit tension acting on the upper segment.

    The force on the upper body points from its attachment (``upper_index``) towards the next
    point on the lower side (``lower_index``)."""
    r = points_xyz[upper_index] - centre
    f = points_xyz[lower_index] - points_xyz[upper_index]
    f = f / np.linalg.norm(f)
    return float(np.cross(r, f)[1])
