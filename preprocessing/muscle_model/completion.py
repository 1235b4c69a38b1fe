"""Completion of the registered muscle set: target-frame right side → full model.

Steps (each recorded in ``Fascicle.corrections`` / ``MuscleSet.notes``):

1. **Assemble the right side in the target frame** (:func:`assemble_right_side`). Points on the
   registered bones (L1–L5, sacrum, pelvis, humeri) come from the registration stage
   (``registered_points.csv``; a missing point is mapped with that bone's 4×4 of ``transforms.json``).
   Thorax points are mapped with the substitute-thorax transform (
   :mod:`preprocessing.muscle_model.thorax_substitute`). Abdomen points (EO1–EO4, IO1–IO3) are attached to the
   abdominal plate (the paper: "EO, IO and TA attach to AP_IAP"): the REF abdomen is a plate with
   the same lateral and vertical semi-axes as Table 1's plate, so each point keeps its normalised
   plate coordinates (:func:`plate_correspondence`; the mean of the pelvis and thorax transforms is
   the fallback when no plate is given).
2. **Sacral points labelled pelvis** (``ChristophyMuscle.txt``: 23–41 mm from the REF pelvis mesh,
   0.3–7 mm from the REF sacrum mesh): the pelvis points of ``MF_m3t.1/.2/.3``,
   ``MF_m4t.2/.3`` and ``MF_m5.laminar`` lie on the sacrum; they are re-assigned to the sacrum and
   mapped with the sacrum transform.
3. **Wrap references → Table 1 surfaces**: ``Chest_r/l`` → ``thoracic_wrap_r/l``; ``Cylinder`` and
   ``Cylinder2`` → ``lumbar_wrap`` (the paper kept only one lumbar wrapping body, Remus et al. 2023, Discussion).
   ``LD_R12_r`` has no wrap in the file while ``LD_R12_l`` has ``Chest_l`` and Table 2 lists all 14
   LD fascicles as thoracic-wrapped: the wrap is added to the right one (data defect of ``ChristophyMuscle.txt``).
4. **Rectus abdominis** is redirected over the abdominal plate by a via point (Remus et al. 2023, Discussion,
   :func:`redirect_rectus_over_plate`); **transversus abdominis** (optional,
   :mod:`preprocessing.muscle_model.transversus`) is appended to the right side.
5. **Left side = mirror image of the right** about the target sagittal plane y = 0 (exact negation of
   y, so the sides are symmetric to round-off), with ``humerus_r`` ↔ ``humerus_l`` and
   ``thoracic_wrap_r`` ↔ ``thoracic_wrap_l``. The reference file's own left side is not used (its
   defects, e.g. ``rect_abd_r``/``rect_abd_l`` on the wrong sides, disappear with it).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Mapping

import numpy as np
import trimesh

from preprocessing.core.configuration import validated_section
from preprocessing.core.errors import LSSInputError
from preprocessing.core.geometry import partner_name
from preprocessing.muscle_model.auxiliary_bodies import AuxiliaryBodySet
from preprocessing.muscle_model.musculotendon import reference_lengths as _reference_lengths
from preprocessing.muscle_model.thorax_substitute import (fit_substitute_thorax, fit_substitute_thorax_landmarks,
                                                          humeral_head_centre)
from preprocessing.muscle_model.transversus import (TAParameter, build_transversus, default_origins,
                                                    lateral_wall_half_width, transverse_process_tip)
from preprocessing.muscles.christophy import read_christophy_muscles
from preprocessing.muscles.muscle_set import Fascicle, MuscleSet, PathPoint, WrapRef, mirror_fascicle, strip_side
from preprocessing.muscles.reference_skeleton import (ReferenceSkeleton, muscles_to_reference_world,
                                                      muscles_to_tgt_axes, ref_to_tgt)
from preprocessing.registration.bones import load_obj, reference_bone, target_bone

#: fascicles (base names) whose ``pelvis`` points lie on the sacrum (measured on ChristophyMuscle.txt and the REF meshes)
PELVIS_POINTS_ON_SACRUM: tuple[str, ...] = ("MF_m3t.1", "MF_m3t.2", "MF_m3t.3", "MF_m4t.2", "MF_m4t.3",
                                            "MF_m5.laminar")
#: reference wrap object → project wrap surface (Table 1 names, data/auxiliary_bodies.csv)
WRAP_MAP: Mapping[str, str] = {"Chest_r": "thoracic_wrap_r", "Chest_l": "thoracic_wrap_l",
                               "Cylinder": "lumbar_wrap", "Cylinder2": "lumbar_wrap"}
MIRROR_NAME = {"humerus_r": "humerus_l", "humerus_l": "humerus_r",
               "thoracic_wrap_r": "thoracic_wrap_l", "thoracic_wrap_l": "thoracic_wrap_r"}
#: bodies the registration stage maps (preprocessing.registration.bones.REGISTERED_BONES)
REGISTERED_BODIES = ("L1", "L2", "L3", "L4", "L5", "sacrum", "pelvis", "humerus_r", "humerus_l")
ABDOMINAL_PLATE = "abdominal_plate"
Transform = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class CompletionOptions:
    """Completion keys of the ``muscle_model:`` config section (schema ``muscle_model.schema.yaml``)."""

    include_ta: bool
    ta_pcsa_per_side_cm2: float | None    # None: the TA parameter table's value
    ta_fibre_ratio: float | None          # None: the TA parameter table's value

    @classmethod
    def from_mapping(cls, cfg: Mapping) -> "CompletionOptions":
        c = validated_section("muscle_model", cfg)
        return cls(include_ta=bool(c["include_ta"]), ta_pcsa_per_side_cm2=c["ta_pcsa_per_side_cm2"],
                   ta_fibre_ratio=c["ta_fibre_ratio"])


# --- transforms --------------------------------------------------------------------------------

def affine(matrix: np.ndarray) -> Transform:
    M = np.asarray(matrix, float)
    if M.shape != (4, 4) or not np.all(np.isfinite(M)):
        raise ValueError(f"expected a finite 4x4 matrix, got shape {M.shape}")
    return lambda P: np.asarray(P, float) @ M[:3, :3].T + M[:3, 3]


def load_transforms(path: str | Path) -> dict[str, np.ndarray]:
    """Read the registration stage's ``transforms.json``: bone → 4×4 (REF in TGT axes → target).

    Accepted layouts: ``{bone: 4x4}``, ``{bone: {"matrix"|"matrix_4x4"|"T": 4x4, ...}}``, or either
    of these under a top-level ``"transforms"`` or ``"bones"`` key.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise LSSInputError(path, "transform file not found") from None
    except json.JSONDecodeError as exc:
        raise LSSInputError(path, f"not valid JSON: {exc.msg}", line=exc.lineno) from None
    for key in ("transforms", "bones"):
        if isinstance(data, dict) and isinstance(data.get(key), dict):
            data = data[key]
            break
    out = {}
    for bone, v in (data.items() if isinstance(data, dict) else ()):
        if isinstance(v, dict):
            v = next((v[k] for k in ("matrix", "matrix_4x4", "T", "transform") if k in v), None)
        try:
            M = np.asarray(v, float)
        except (TypeError, ValueError):
            M = None
        if M is None or M.shape != (4, 4):
            continue
        out[str(bone)] = M
    if not out:
        raise LSSInputError(path, "no 4x4 transforms found", expected="{bone: 4x4 matrix} (optionally under 'transforms')")
    return out


def mean_transform(*matrices: np.ndarray) -> np.ndarray:
    """Element-wise mean of 4×4 affine matrices (the average of the pelvis and torso transforms)."""
    return np.mean([np.asarray(m, float) for m in matrices], axis=0)


# --- registered points -------------------------------------------------------------------------

def registered_lookup(table, source: str | Path | None = None) -> dict[tuple[str, int], tuple[str, np.ndarray, str]]:
    """(fascicle, point_index) → (body, xyz, mapping bone) from a registered-points table (pandas).

    Rows without finite coordinates (points the registration stage does not map: thorax, abdomen)
    are skipped; ``mapping_bone`` defaults to ``body`` when the column is absent."""
    need = ("fascicle", "point_index", "body", "x_m", "y_m", "z_m")
    missing = [c for c in need if c not in table.columns]
    if missing:
        raise LSSInputError(source, f"registered points lack columns {missing}", line=1, expected=", ".join(need))
    xyz = table[["x_m", "y_m", "z_m"]].to_numpy(float)
    mb = (table["mapping_bone"].fillna("").astype(str) if "mapping_bone" in table.columns
          else table["body"].astype(str))
    ok = np.all(np.isfinite(xyz), axis=1)
    return {(str(f), int(i)): (str(b), xyz[k], str(m)) for k, (f, i, b, m) in
            enumerate(zip(table["fascicle"], table["point_index"], table["body"], mb)) if ok[k]}


def plate_correspondence(ref_centre_m: np.ndarray, ref_semi_axes_m: np.ndarray, plate) -> Transform:
    """Map points of the REF abdomen plate onto the target abdominal plate at equal normalised coordinates.

    The REF ``Abdomen`` body is a half-ellipsoid plate (ArtiSynth ``LumbarSpineBaseDemo.addAbdomen``) with centre ``ref_centre_m`` and
    semi-axes ``ref_semi_axes_m`` (both REF world in TGT axes, unrotated at the default pose); Table 1's
    plate has the same lateral and vertical semi-axes (0.05, 0.08 m). A point with normalised plate
    coordinates u = (p − c_ref)/a_ref is placed at ``plate.to_world(u · a_tgt)``.
    """
    c = np.asarray(ref_centre_m, float)
    a_ref = np.asarray(ref_semi_axes_m, float)
    a_tgt = np.asarray(plate.semi_axes_m, float)
    return lambda P: plate.to_world((np.asarray(P, float) - c) / a_ref * a_tgt)


def assemble_right_side(reference_tgt_axes: MuscleSet, transforms: Mapping[str, np.ndarray],
                        thorax: Transform, registered=None, abdomen: Transform | None = None,
                        registered_source: str | Path | None = None) -> MuscleSet:
    """Right-side fascicles in the target frame (steps 1–3 of the module doc).

    ``reference_tgt_axes``: the corrected reference set in frame ``reference_tgt_axes`` (REF world in
    TGT axes); ``transforms``: bone → 4×4; ``thorax``: the substitute-thorax map; ``registered``: the
    registration table (pandas) or None.
    """
    if reference_tgt_axes.frame != "reference_tgt_axes":
        raise ValueError(f"expected frame reference_tgt_axes, got {reference_tgt_axes.frame}")
    maps: dict[str, Transform] = {b: affine(M) for b, M in transforms.items()}
    if "pelvis" not in transforms:
        raise LSSInputError(None, "no pelvis transform", expected="transforms for " + ", ".join(REGISTERED_BODIES))
    abdomen_how = "the plate correspondence (normalised REF plate coordinates)" if abdomen is not None else \
        "mean(pelvis, thorax) transforms"
    if abdomen is None:
        abdomen = affine(mean_transform(transforms["pelvis"], _as_matrix(thorax)))
    lookup = registered_lookup(registered, registered_source) if registered is not None else {}
    out = []
    n_from_table = n_from_transform = 0
    for f in reference_tgt_axes.select(side="R"):
        notes = list(f.corrections)
        base = strip_side(f.name)
        pts = []
        for i, p in enumerate(f.points):
            body, pos = p.body, p.position_m
            if body == "pelvis" and base in PELVIS_POINTS_ON_SACRUM:
                body = "sacrum"
                reg = lookup.get((f.name, i))
                if reg is not None and reg[2] == "sacrum":
                    new = reg[1]
                    n_from_table += 1
                    how = "registered with the sacrum transform by the registration stage"
                else:
                    new = maps["sacrum"](pos[None])[0]
                    n_from_transform += 1
                    how = "mapped with the sacrum transform"
                notes.append(f"{f.name} point {i}: labelled pelvis but lies on the sacrum; {how} and attached "
                             "to the sacrum (23-41 mm from the REF pelvis mesh, 0.3-7 mm from the REF sacrum mesh)")
            elif body == "thorax":
                new = thorax(pos[None])[0]
            elif body == "abdomen":
                new = abdomen(pos[None])[0]
                body = ABDOMINAL_PLATE
            elif (f.name, i) in lookup and lookup[(f.name, i)][0] == body:
                new = lookup[(f.name, i)][1]
                n_from_table += 1
            elif body in maps:
                new = maps[body](pos[None])[0]
                n_from_transform += 1
            else:
                raise LSSInputError(None, f"no transform for body {body!r}", location=f"fascicle {f.name} point {i}",
                                    expected="a registered bone, thorax or abdomen")
            pts.append(PathPoint(body, new, p.kind))
        if any(p.body == "abdomen" for p in f.points):
            notes.append(f"{f.name}: abdomen points mapped with {abdomen_how} and attached to the abdominal plate")
        wrap = tuple(WrapRef(WRAP_MAP.get(w.name, w.name), w.range_i, w.range_j) for w in f.wrap)
        if base == "LD_R12" and not wrap:
            wrap = (WrapRef("thoracic_wrap_r", -1, -1),)
            notes.append("LD_R12_r: no wrap in the file while LD_R12_l has Chest_l and Table 2 counts 14 "
                         "thoracic-wrapped LD fascicles; thoracic_wrap_r added (data defect of ChristophyMuscle.txt)")
        out.append(replace(f, points=tuple(pts), wrap=wrap, corrections=tuple(notes)))
    note = (f"right side assembled in the target frame: {n_from_table} points from registered_points.csv, "
            f"{n_from_transform} mapped with bone transforms, thorax by the substitute-thorax transform, abdomen "
            f"by {abdomen_how}")
    return MuscleSet(tuple(out), "target", reference_tgt_axes.source, reference_tgt_axes.notes + (note,))


def _as_matrix(fn: Transform) -> np.ndarray:
    """Recover the 4×4 of an affine map by probing it."""
    E = np.vstack([np.zeros(3), np.eye(3)])
    img = fn(E)
    M = np.eye(4)
    M[:3, 3] = img[0]
    M[:3, :3] = (img[1:] - img[0]).T
    return M


def redirect_rectus_over_plate(right: MuscleSet, plate, body: str = ABDOMINAL_PLATE) -> MuscleSet:
    """Give each right RA fascicle a via point on the anterior surface of the abdominal plate.

    Discussion notes: "RA is redirected over AP (no IAP effect)"; Table 2 counts RA as not wrapped,
    so the redirection is a via point. Its position is not given: it is placed on the plate's anterior
    surface at the plate-centre height, at the lateral offset of the straight RA line there
    (modelling choice).
    """
    out = []
    for f in right:
        if f.group != "RA" or f.side != "R" or any(p.body == body for p in f.points):
            out.append(f)
            continue
        P = plate.to_local(f.positions_m)
        k = int(np.argmax(P[1:, 2] >= 0)) if np.any(P[:, 2] >= 0) else len(P) - 2   # segment crossing z_l = 0
        a, b = P[k], P[k + 1]
        t = 0.0 if b[2] == a[2] else float(np.clip(-a[2] / (b[2] - a[2]), 0.0, 1.0))
        yl = float(np.clip(a[1] + t * (b[1] - a[1]), -0.95 * plate.semi_axes_m[1], 0.95 * plate.semi_axes_m[1]))
        xl = plate.semi_axes_m[0] * np.sqrt(1.0 - (yl / plate.semi_axes_m[1]) ** 2)
        via = PathPoint(body, plate.to_world(np.array([[xl, yl, 0.0]]))[0], "via")
        pts = f.points[:k + 1] + (via,) + f.points[k + 1:]
        note = (f"{f.name}: via point on the anterior surface of the abdominal plate ('RA is redirected over AP', "
                f"Remus et al. 2023, Discussion; position: plate-centre height, straight-line lateral offset, not sourced)")
        out.append(replace(f, points=pts, corrections=f.corrections + (note,)))
    return MuscleSet(tuple(out), right.frame, right.source, right.notes)


# --- mirroring ---------------------------------------------------------------------------------

def mirror_name(name: str) -> str:
    """The fascicle of the other side (``..._r`` <-> ``..._l``)."""
    partner = partner_name(name, ("_l", "_r"))
    if partner is None:
        raise ValueError(f"fascicle name {name!r} has no side suffix")
    return partner


def mirror_target_fascicle(f: Fascicle) -> Fascicle:
    """Mirror a target-frame fascicle about y = 0 (body and wrap names swapped side)."""
    return mirror_fascicle(f, 1, MIRROR_NAME, MIRROR_NAME, mirror_name(f.name), {"R": "L", "L": "R"}[f.side],
                           (f"mirror image of {f.name} about y = 0",))


def with_mirrored_left(right: MuscleSet) -> MuscleSet:
    """Right fascicles followed by their mirror images (step 5)."""
    if right.frame != "target":
        raise ValueError("mirroring is defined in the target frame (sagittal plane y = 0)")
    r = right.select(side="R")
    if len(r) != len(right):
        raise ValueError("with_mirrored_left expects a right-side-only set")
    left = tuple(mirror_target_fascicle(f) for f in r)
    return MuscleSet(r.fascicles + left, "target", right.source,
                     right.notes + ("left side = mirror image of the right side about y = 0",))


# --- checks ------------------------------------------------------------------------------------

def symmetry_error_m(muscles: MuscleSet) -> float:
    """Max |p_left − mirror(p_right)| over all point pairs (0 for an exactly mirrored set)."""
    worst = 0.0
    for f in muscles.select(side="R"):
        g = muscles[mirror_name(f.name)]
        if g.bodies != tuple(MIRROR_NAME.get(b, b) for b in f.bodies):
            raise ValueError(f"{f.name}/{g.name}: bodies not mirrored")
        worst = max(worst, float(np.abs(g.positions_m - f.positions_m * [1, -1, 1]).max()))
    return worst


#: why the data differ from Table 2's wrapped counts (written into the summary)
WRAP_DIFFERENCE_REASON = (
    "The reference file assigns wrap objects to 8 right fascicles of the lumbar group set (IL_L1-L4, IL_R5-R6, "
    "LTpL_L1, LTpT_R12) and 18 (+LD_R12 from the left record) of the thoracic set. Table 2 reports more lumbar wraps "
    "(MF 1, IT 7, LT 2, LD 3), which the authors added during their manual finalisation ('minor adjustments ... "
    "considering muscle wrapping', Remus et al. 2023, §2.2); which fascicles they are is documented only in the unavailable "
    "Supplementary Material S5, so the reference assignments are kept.")


# --- end-to-end build on the real data ----------------------------------------------------------

def build_completed_model(christophy_geometry: str | Path, vhp_geometry: str | Path,
                          transforms: Mapping[str, np.ndarray], skeleton: ReferenceSkeleton, aux: AuxiliaryBodySet,
                          ta_parameters: Mapping[str, TAParameter] | None, registered=None, include_ta: bool = True,
                          ta_pcsa_per_side_cm2: float | None = None, ta_fibre_ratio: float | None = None,
                          registered_source: str | Path | None = None, landmarks=None):
    """Run steps 1–5 on the real inputs.

    ``skeleton``: the reference body table (``load_reference_bodies``); ``aux``: the Table 1 bodies
    (``load_auxiliary_bodies``); ``ta_parameters``: the TA table (``load_ta_parameters``; needed when
    ``include_ta``). Returns ``(muscles, thorax_transform, reference_lengths, extras)`` where ``muscles`` is the
    complete target-frame set (both sides), ``reference_lengths`` maps fascicle names to REF path
    lengths and ``extras`` holds geometry for figures/export (substitute thorax mesh, TGT bone
    centroids, TA origin info). ``landmarks``: optional ``(reference_table, target_table)`` of the
    registration stage (pandas); with them the substitute thorax is fitted to the L1 recipe-A landmarks
    and humeral heads, without them the fallback of
    :func:`preprocessing.muscle_model.thorax_substitute.fit_substitute_thorax` is used.
    """
    cg, vg = Path(christophy_geometry), Path(vhp_geometry)
    sk = skeleton
    ref = read_christophy_muscles(cg / "ChristophyMuscle.txt", sk)
    tgtax = muscles_to_tgt_axes(muscles_to_reference_world(ref, sk))
    if "L1" not in transforms:
        raise LSSInputError(None, "no L1 transform", expected="an L1 entry in transforms.json (the substitute thorax is fitted to L1)")
    tgt_bones = {n: target_bone(vg, n) for n in ("L1", "L2", "L3", "L4", "L5", "sacrum", "pelvis", "humerus_r",
                                                  "humerus_l")}
    if landmarks is not None:
        thorax = fit_substitute_thorax_landmarks(*landmarks)
        thorax_how = "L1 recipe-A landmarks + humeral heads x3 (registration landmark tables)"
    else:
        ref_l1 = reference_bone(cg, "L1", sk).mesh.vertices
        ref_hh = {s: humeral_head_centre(reference_bone(cg, f"humerus_{s.lower()}", sk).mesh.vertices)[0]
                  for s in "RL"}
        tgt_hh = {s: humeral_head_centre(tgt_bones[f"humerus_{s.lower()}"].mesh.vertices)[0] for s in "RL"}
        thorax = fit_substitute_thorax(ref_l1, transforms["L1"], ref_hh, tgt_hh)
        thorax_how = "REF L1 vertices through the L1 transform + sphere-fitted humeral heads x3 (fallback)"
    ab = sk["abdomen"]
    abdomen = plate_correspondence(ref_to_tgt(ab.translation_m), np.abs(ref_to_tgt(ab.mesh_scale)),
                                   aux["abdominal_plate"])
    right = assemble_right_side(tgtax, transforms, thorax.apply, registered, abdomen, registered_source)
    right = redirect_rectus_over_plate(right, aux["abdominal_plate"])

    ref_thorax = reference_bone(cg, "thorax", sk).mesh
    thorax_mesh = trimesh.Trimesh(thorax.apply(ref_thorax.vertices), ref_thorax.faces, process=False)
    extras = {"thorax_mesh": thorax_mesh, "target_bones": tgt_bones, "aux": aux, "ta_origins": (),
              "thorax_fit": thorax_how}
    if include_ta:
        if ta_parameters is None:
            raise ValueError("include_ta needs the TA parameter table")
        params = ta_parameters
        rib = load_obj(cg / "ribcage_s.obj")
        comps = rib.split(only_watertight=False)
        cart = max(comps, key=lambda c: len(c.vertices))     # sternum + costal cartilages (largest component of ribcage_s.obj)
        cart_v = thorax.apply(ref_to_tgt(sk["thorax"].mesh_to_world(cart.vertices)))
        tps = {lv: transverse_process_tip(tgt_bones[lv].mesh.vertices, "R") for lv in ("L1", "L2", "L3")}
        pelvis_v = tgt_bones["pelvis"].mesh.vertices
        origins = default_origins(cart_v, tps, pelvis_v, params)
        ta = build_transversus(origins, aux["abdominal_plate"], lateral_wall_half_width(pelvis_v), params,
                               ta_pcsa_per_side_cm2, ta_fibre_ratio)
        right = MuscleSet(right.fascicles + ta, "target", right.source,
                          right.notes + ("transversus abdominis constructed (preprocessing.muscle_model.transversus)",))
        extras["ta_origins"] = tuple(origins)
    full = with_mirrored_left(right)
    com = {n: np.asarray(b.mesh.center_mass if b.mesh.is_watertight else b.mesh.vertices.mean(axis=0))
           for n, b in tgt_bones.items()}
    th = sk["thorax"]
    com["thorax"] = thorax.apply(ref_to_tgt(th.translation_m + th.com_m)[None])[0]
    extras["com_by_body"] = com
    return full, thorax, _reference_lengths(tgtax), extras
