"""Stage functions of the registration (rules of ``workflow/rules/registration.smk``).

``run_landmarks``               -> automatic landmarks on both skeletons (user CSVs override)
``run_landmark_repeatability``  -> repeatability under seeded perturbations, registration landmark sets
``run_affine_registration``     -> per-bone transforms, residual tables, plots, points after the transforms
``run_surface_projection``      -> attachment points projected onto the target bone surfaces

Inputs start from the reference-data record ``resources/reference_data.json``: the data lie beside
it under ``vhp_lss/geometry`` and ``christophy_lumbar/geometry`` and are checked against the record's
hashes when a stage starts. Outputs (``results/registration/``)
are described in ``docs/registration.md``.
"""
from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Mapping

import numpy as np
import pandas as pd

from analysis.figures.registration import plot_bone
from preprocessing.core import fileio
from preprocessing.muscles.christophy import read_christophy_muscles
from preprocessing.acquisition.reference_data import christophy_geometry, verify_record, vhp_geometry
from preprocessing.muscles.reference_skeleton import load_reference_bodies, muscles_to_reference_world, muscles_to_tgt_axes
from preprocessing.registration.affine import (RegistrationConfig, annotate_repeatability, detect_skeleton, fit_all,
                                              landmark_residuals_table, landmarks_from_table, landmarks_table,
                                              project_points, projection_distances_table, register_points,
                                              registration_sets, repeatability, residuals_table, transforms_record)
from preprocessing.registration.bones import REGISTERED_BONES, load_bones

log = logging.getLogger(__name__)


def geometry_roots(record: str | Path) -> dict[str, Path]:
    """The two geometry folders beside the reference-data record, verified against the record first
    (a file changed after its verified copy raises, naming the file and both hashes)."""
    verify_record(record)
    root = Path(record).parent
    return {"reference": christophy_geometry(root), "target": vhp_geometry(root)}


def _write_csv(df: pd.DataFrame, path: str | Path) -> None:
    with fileio.atomic_path(path) as tmp:
        df.to_csv(tmp, index=False, float_format="%.9g")


def run_landmarks(record, reference_bodies_csv: str | Path, out: Mapping[str, str | Path],
                  cfg: RegistrationConfig) -> dict:
    """Stage 1: ``out`` = {"reference": csv, "target": csv}; ``reference_bodies_csv``: the reference body
    table (places the reference bones)."""
    t0 = time.perf_counter()
    roots = geometry_roots(record)
    ref_bodies = load_reference_bodies(reference_bodies_csv)
    counts = {}
    for sk, csv in out.items():
        bones = load_bones(sk, roots[sk], ref_bodies)
        lms = detect_skeleton(bones, sk, cfg.landmark_dir)
        table = landmarks_table(sk, lms)
        _write_csv(table, csv)
        counts[sk] = len(table)
    log.info("landmarks: %s in %.1f s", counts, time.perf_counter() - t0)
    return counts


def run_landmark_repeatability(record, reference_bodies_csv: str | Path, landmarks: Mapping[str, str | Path],
                               out_csv, cfg: RegistrationConfig, progress: bool = True) -> pd.DataFrame:
    """Stage 2: repeatability of the automatic landmarks on both skeletons, registration sets;
    ``reference_bodies_csv``: the reference body table (places the reference bones)."""
    t0 = time.perf_counter()
    roots = geometry_roots(record)
    ref_bodies = load_reference_bodies(reference_bodies_csv)
    tabs, bases = [], {}
    for sk, csv in landmarks.items():
        bones = load_bones(sk, roots[sk], ref_bodies)
        bases[sk] = landmarks_from_table(pd.read_csv(csv))
        tabs.append(repeatability(bones, sk, bases[sk], cfg, progress=progress))
    rep = pd.concat(tabs, ignore_index=True)
    positions = {b: {n: lm.position_m for n, lm in d.items()} for b, d in bases.get("reference", {}).items()}
    sets = registration_sets(rep, cfg.repeatability_threshold_m, cfg.models, positions or None)
    rep = annotate_repeatability(rep, sets, cfg.repeatability_threshold_m)
    rep["threshold_m"] = cfg.repeatability_threshold_m
    rep["seed"] = cfg.seed
    _write_csv(rep, out_csv)
    log.info("repeatability: %d rows, %d flagged, in %.1f s", len(rep), int(rep["flagged"].sum()),
             time.perf_counter() - t0)
    return rep


def reference_muscles_tgt_axes(record, skeleton):
    roots = geometry_roots(record)
    ms = read_christophy_muscles(roots["reference"] / "ChristophyMuscle.txt", skeleton)
    return muscles_to_tgt_axes(muscles_to_reference_world(ms, skeleton))


def run_affine_registration(record, landmarks: Mapping[str, str | Path], repeatability_csv,
                            reference_bodies_csv: str | Path, out: Mapping[str, str | Path],
                            cfg: RegistrationConfig) -> dict:
    """Stage 3: per-bone fits, transforms.json, residual tables, plots, points after the transforms.

    ``reference_bodies_csv``: the reference body table (segment translations);
    ``out`` keys: transforms, residuals, landmark_residuals, affine_points, plots (dir)."""
    t0 = time.perf_counter()
    roots = geometry_roots(record)
    lms = {sk: landmarks_from_table(pd.read_csv(p)) for sk, p in landmarks.items()}
    rep = pd.read_csv(repeatability_csv)
    used = rep[rep["used_in_registration"]]
    sets = {b: list(dict.fromkeys(g["name"])) for b, g in used.groupby("bone", sort=False)}
    # user-added landmarks (not in the repeatability table) are used as given
    for b in REGISTERED_BONES:
        extra = [n for n, lm in lms["target"].get(b, {}).items()
                 if lm.source.startswith("user:") and n in lms["reference"].get(b, {}) and n not in sets.get(b, [])]
        sets.setdefault(b, []).extend(extra)
    fits = fit_all(lms["reference"], lms["target"], sets, cfg.models)
    sk = load_reference_bodies(reference_bodies_csv)
    fileio.write_json(out["transforms"], transforms_record(fits, {b: sk[b].translation_m for b in fits}))
    _write_csv(residuals_table(fits), out["residuals"])
    _write_csv(landmark_residuals_table(fits), out["landmark_residuals"])
    ref_bones = load_bones("reference", roots["reference"], sk)
    tgt_bones = load_bones("target", roots["target"])
    pts = register_points(reference_muscles_tgt_axes(record, sk), ref_bones, fits, cfg.pelvis_points_on_sacrum)
    _write_csv(pts, out["affine_points"])
    plots = Path(out["plots"])
    for b, f in fits.items():
        plot_bone(plots / f"{b}.png", tgt_bones[b], f, lms["reference"][b], lms["target"][b])
    log.info("affine registration: %d bones, %d points (%d with a transform) in %.1f s", len(fits), len(pts),
             int((pts["status"] == "registered").sum()), time.perf_counter() - t0)
    return fits


def run_surface_projection(record, affine_points_csv, out: Mapping[str, str | Path], cfg: RegistrationConfig) -> pd.DataFrame:
    """Stage 4: surface projection; ``out`` keys: registered_points, projection_distances."""
    t0 = time.perf_counter()
    roots = geometry_roots(record)
    pts = pd.read_csv(affine_points_csv, keep_default_na=True)
    pts["mapping_bone"] = pts["mapping_bone"].fillna("")
    tgt_bones = load_bones("target", roots["target"])
    res = project_points(pts, tgt_bones, cfg.projection_flag_threshold_m)
    _write_csv(res, out["registered_points"])
    dist = projection_distances_table(res)
    _write_csv(dist, out["projection_distances"])
    log.info("surface projection: %d points projected, median %.1f mm, %d flagged (> %.0f mm) in %.1f s",
             int(res["projected"].sum()), float(np.nanmedian(res.loc[res["projected"], "moved_m"])) * 1e3,
             int(res["flagged"].sum()), cfg.projection_flag_threshold_m * 1e3, time.perf_counter() - t0)
    return res
