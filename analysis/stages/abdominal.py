"""Stage functions of the abdominal-plate kinematics (rules of ``workflow/rules/abdominal.smk``).

``run_synthetic_mocap``             -> synthetic C3D cohort + sidecar + manifest (truth, seed)
``run_abdominal_reference_curves``  -> subject curves, DTW reference curves, polynomial fits
``run_abdominal_fit``               -> fitted p_i (5 optimisations, histories), recovery table, profiles, figures
"""
from __future__ import annotations

import csv
import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from analysis.figures import abdominal as plots
from preprocessing.core.configuration import validated_section
from preprocessing.core.errors import LSSInputError
from preprocessing.core.fileio import atomic_path, write_json
from preprocessing.mocap import ap_fit, identifiability, reference, synthetic
from preprocessing.mocap.chain import DEG, TABLE3, APChainGeometry, APCoefficients, chain_poses, joint_coordinates
from preprocessing.mocap.kinematics import ROM_DEG
from preprocessing.mocap.markers import DIRECTIONS
from preprocessing.mocap.pattern_search import PatternSearchOptions

log = logging.getLogger(__name__)

COEF_UNITS = {"theta1_flex_p1": "deg/deg", "theta1_flex_p2": "deg/deg^2", "theta1_ext_p1": "deg/deg",
              "theta1_ext_p2": "deg/deg^2", "phi_p1": "deg/deg", "theta2_flex_p1": "deg/deg",
              "theta2_ext_p1": "deg/deg", "z_flex_p1": "mm/deg", "z_ext_p1": "mm/deg", "theta3_p1": "deg/deg"}


@dataclass(frozen=True)
class StageConfig:
    """The ``abdominal:`` config section (schema ``workflow/schemas/abdominal.schema.yaml``)."""

    input: str
    seed: int
    n_subjects: int
    noise_m: float
    rate_hz: float
    sagittal_sense: str
    processing: reference.ProcessingSettings
    fit: ap_fit.FitSettings
    fit_raw: Mapping[str, Any]
    profile_half_width_units: float
    profile_points: int

    @property
    def synthetic(self) -> bool:
        return self.input == "synthetic"

    @property
    def cohort(self) -> str:
        return "synthetic" if self.synthetic else "measured"

    def geometry(self) -> APChainGeometry:
        return APChainGeometry(sagittal_sense=1 if self.sagittal_sense == "thorax" else -1)

    @classmethod
    def from_mapping(cls, cfg: Mapping[str, Any] | None) -> "StageConfig":
        """From the ``abdominal:`` section, validated with the schema defaults filled in."""
        c = validated_section("abdominal", cfg)
        pr, dt, ft, pf = c["processing"], c["dtw"], c["fit"], c["profiles"]
        proc = reference.ProcessingSettings(n_samples=pr["n_samples"], lowpass_hz=pr["lowpass_hz"],
                                            standing_s=pr["standing_s"], max_gap_frames=pr["max_gap_frames"],
                                            dtw_derivative_weight=dt["derivative_weight"], dtw_band=dt["band"],
                                            max_poly_degree=pr["max_poly_degree"])
        return cls(input=c["input"], seed=c["seed"], n_subjects=c["n_subjects"], noise_m=c["noise_m"],
                   rate_hz=c["rate_hz"], sagittal_sense=c["sagittal_sense"], processing=proc,
                   fit=fit_settings(ft, dt), fit_raw=ft, profile_half_width_units=pf["half_width_units"],
                   profile_points=pf["n_points"])


def fit_settings(ft: Mapping[str, Any], dt: Mapping[str, Any]) -> ap_fit.FitSettings:
    """FitSettings with MATLAB-style per-variable limits (MaxIterations = k N etc.) resolved per run."""
    opts = PatternSearchOptions(initial_mesh_size=ft["initial_mesh_size"], mesh_expansion=ft["mesh_expansion"],
                                mesh_contraction=ft["mesh_contraction"], mesh_tolerance=ft["mesh_tolerance"],
                                step_tolerance=ft["step_tolerance"], function_tolerance=ft["function_tolerance"],
                                complete_poll=ft["complete_poll"])
    return ap_fit.FitSettings(derivative_weight=dt["derivative_weight"], band=dt["band"], options=opts,
                              bound_units=ft["bound_units"], max_iterations_per_variable=ft["max_iterations_per_variable"],
                              max_evaluations_per_variable=ft["max_evaluations_per_variable"])


# --------------------------------------------------------------------------------------------- rules
def run_synthetic_mocap(out_dir: str | Path, manifest_path: str | Path, cfg: StageConfig) -> dict:
    t0 = time.perf_counter()
    man = synthetic.generate_cohort(out_dir, seed=cfg.seed, n_subjects=cfg.n_subjects, noise_m=cfg.noise_m,
                                    rate_hz=cfg.rate_hz, true=TABLE3, geom=cfg.geometry())
    man["label"] = "SYNTHETIC cohort (generated, not measured data)"
    man["time_s"] = time.perf_counter() - t0
    write_json(manifest_path, man)
    log.info("synthetic cohort: %d files in %.2f s", len(man["files"]), man["time_s"])
    return man


def run_abdominal_reference_curves(input_dir: str | Path, out_subject: str | Path, out_reference: str | Path,
                  out_poly: str | Path, cfg: StageConfig) -> None:
    t0 = time.perf_counter()
    curves, all_syn = reference.cohort_curves(input_dir, cfg.processing)
    if cfg.synthetic != all_syn:
        # output names and labels follow the config; never let synthetic data appear as "measured" (or v.v.)
        raise LSSInputError(Path(input_dir) / "subjects.csv",
                            f"recordings are {'SYNTHETIC' if all_syn else 'measured'} but abdominal.input is "
                            f"{cfg.input!r}", location="LSS:SYNTHETIC / column synthetic",
                            expected="abdominal.input: synthetic for generated data, a folder for measured data")
    refs = reference.build_references(curves, cfg.processing)
    reference.write_outputs(refs, cfg.cohort, Path(out_subject), Path(out_reference), Path(out_poly), cfg.processing)
    log.info("reference curves written in %.2f s", time.perf_counter() - t0)


def _panel_data(refs_csv: Path, subj_csv: Path) -> dict[tuple[str, str], dict]:
    ref = reference.read_reference_csv(refs_csv)
    subj: dict[tuple[str, str], dict[str, list]] = {}
    with open(subj_csv, newline="") as fh:
        for r in csv.DictReader(fh):
            subj.setdefault((r["direction"], r["coordinate"]), {}).setdefault(r["subject"], []).append(
                float(r["displacement_mm"]))
    for k in ref:
        ref[k]["subjects"] = {s: np.array(v) for s, v in subj.get(k, {}).items()}
    return ref


def run_abdominal_fit(reference_csv: str | Path, subject_csv: str | Path, poly_json: str | Path,
            manifest: str | Path | None, outputs: Mapping[str, str | Path], cfg: StageConfig) -> dict:
    """outputs keys: coefficients (json), recovery (csv), profiles_png, figures {direction: png}."""
    t_start = time.perf_counter()
    geom = cfg.geometry()
    ref = _panel_data(Path(reference_csv), Path(subject_csv))
    poly = json.loads(Path(poly_json).read_text())
    targets = ap_fit.targets_from_reference(ref, max_degree=cfg.processing.max_poly_degree)
    res = ap_fit.run_fit(targets, geom, cfg.fit)
    p_hat = np.array([res["p"][n] for n in ap_fit.NAMES])
    man = json.loads(Path(manifest).read_text()) if manifest else None
    p_true = np.array([man["true_coefficients"][n] for n in ap_fit.NAMES]) if man else None
    t0 = time.perf_counter()
    prof = ap_fit.objective_profiles(targets, geom, p_hat, cfg.fit, half_width_units=cfg.profile_half_width_units,
                                     n_points=cfg.profile_points)
    sens = identifiability.sensitivity(targets, geom, p_true if p_true is not None else p_hat)
    unid = identifiability.unidentifiable_set(sens)
    # profiles from the fit along the flat combinations (singular vectors at the truth if known, else at
    # the fit) and along fit -> truth
    line_profiles = {}
    t_line = np.linspace(-3.0, 3.0, cfg.profile_points)
    for d, v in sens.items():
        for k, comb in enumerate(v["unidentifiable_combinations"]):
            vec = np.zeros(10)
            for n, c in comb.items():
                vec[ap_fit.NAMES.index(n)] = c * ap_fit.COEF_SCALE[ap_fit.NAMES.index(n)]
            line_profiles[f"flat combination, {d}" + (f" #{k + 1}" if k else "")] = {
                "t_units": t_line.tolist(), "direction": dict(zip(ap_fit.NAMES, vec.tolist())),
                "objective_mm": ap_fit.line_profile(targets, geom, p_hat, vec, t_line, cfg.fit)}
    if p_true is not None:
        t_true = np.linspace(-0.5, 1.5, cfg.profile_points)
        line_profiles["fit -> truth (t = 1 at the true p)"] = {
            "t_units": t_true.tolist(), "direction": dict(zip(ap_fit.NAMES, (p_true - p_hat).tolist())),
            "objective_mm": ap_fit.line_profile(targets, geom, p_hat, p_true - p_hat, t_true, cfg.fit)}
    prof["lines"] = line_profiles
    log.info("profiles and sensitivity in %.1f s; not identifiable: %s", time.perf_counter() - t0, sorted(unid))
    fitted_traj = ap_fit.Objective(targets, geom, derivative_weight=cfg.fit.derivative_weight,
                                   band=cfg.fit.band).simulate(p_hat)
    true_traj = (ap_fit.Objective(targets, geom, derivative_weight=0.0, band=None).simulate(p_true)
                 if p_true is not None else None)
    fit_vs_ref = {}
    for k, t in enumerate(targets):
        fit_vs_ref.setdefault(t.direction, []).append(fitted_traj[k] - t.target_mm)
    fit_vs_ref_rms = {d: float(np.sqrt(np.mean(np.square(v)))) for d, v in fit_vs_ref.items()}
    rms_true = ap_fit.marker_rms(p_hat, p_true, geom) if p_true is not None else None
    flags = {n: ("NOT identifiable from LAL41 (flat combination)" if n in unid else "identifiable") for n in ap_fit.NAMES}

    # ---- recovery / coefficient table
    rows = []
    for i, n in enumerate(ap_fit.NAMES):
        row = {"coefficient": n, "unit": COEF_UNITS[n], "fitted": p_hat[i]}
        if p_true is not None:
            err = p_hat[i] - p_true[i]
            row.update(true=p_true[i], error=err, abs_error=abs(err),
                       rel_error_pct=100 * abs(err) / abs(p_true[i]) if p_true[i] else np.nan)
        else:
            row.update(true="", error="", abs_error="", rel_error_pct="")
        row.update(identifiable=n not in unid, profile_rise_at_0p1_unit_mm=prof["profiles"][n]["rise_at_0.1_mm"],
                   scale_unit=ap_fit.COEF_SCALE[i])
        rows.append(row)
    cols = ["coefficient", "unit", "true", "fitted", "error", "abs_error", "rel_error_pct", "identifiable",
            "profile_rise_at_0p1_unit_mm", "scale_unit"]
    with atomic_path(outputs["recovery"]) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, (float, np.floating)) else v) for k, v in r.items()})

    # ---- figures
    for d in DIRECTIONS:
        panels = []
        for k, t in enumerate(targets):
            if t.direction != d:
                continue
            r = ref[(d, t.coordinate)]
            panels.append({"coordinate": t.coordinate, "tau": r["tau"], "subjects": r["subjects"],
                           "reference": r["reference_mm"], "polynomial": r["polynomial_mm"],
                           "degree": poly["fits"][f"{d}/{t.coordinate}"]["degree"], "fitted": fitted_traj[k],
                           "true": None if true_traj is None else true_traj[k]})
        plots.direction_figure(Path(outputs["figures"][d]), d, panels, cfg.cohort)
    plots.profile_figure(Path(outputs["profiles_png"]), prof, p_hat, p_true, flags, cfg.cohort)

    total = time.perf_counter() - t_start
    out = {"cohort": cfg.cohort, "synthetic": cfg.synthetic,
           "label": "SYNTHETIC cohort - fitted to generated data" if cfg.synthetic else "measured cohort",
           "seed": cfg.seed if cfg.synthetic else None, "units": "Eq. 2 with angles in deg, Z in mm; see COEF_UNITS",
           "coefficient_units": COEF_UNITS, "sagittal_sense": cfg.sagittal_sense,
           "p": res["p"], "true_p": None if p_true is None else dict(zip(ap_fit.NAMES, p_true.tolist())),
           "objective_mm": res["objective_mm"], "distances_mm": res["distances_mm"],
           "objective_at_true_mm": (ap_fit.Objective(targets, geom, derivative_weight=cfg.fit.derivative_weight,
                                                     band=cfg.fit.band)(p_true) if p_true is not None else None),
           "marker_rms_fit_vs_true_mm": rms_true, "marker_rms_fit_vs_reference_mm": fit_vs_ref_rms,
           "identifiability": sens, "not_identifiable": sorted(unid), "profiles": prof,
           "identifiability_model_only": {
               "note": "data-free singular values over a linear 0..ROM ramp at the reported p: LAL41 alone vs "
                       "with the other markers of the LAL4 triangle on the plate",
               "LAL41": identifiability.model_sensitivity(geom, p_hat, ("LAL41",)),
               "LAL41+LAL42": identifiability.model_sensitivity(geom, p_hat, ("LAL41", "LAL42")),
               "LAL41+LAL42+LAL43": identifiability.model_sensitivity(geom, p_hat, ("LAL41", "LAL42", "LAL43"))},
           "optimisations": res["optimisations"],
           "settings": {"fit": cfg.fit_raw, "dtw_derivative_weight": cfg.fit.derivative_weight,
                        "dtw_band": cfg.fit.band},
           "time_s": total}
    write_json(outputs["coefficients"], out)
    log.info("fit stage finished in %.1f s (J = %.3f mm)", total, res["objective_mm"])
    return out


def ap_motion_summary(geom: APChainGeometry, p: APCoefficients = TABLE3) -> dict:
    """Plausibility numbers: AP centre displacement [mm] and AP normal tilt [deg] at each ROM end."""
    out = {}
    for d, (_, ax, sign, _) in DIRECTIONS.items():
        a = np.zeros(3)
        a[ax] = sign * ROM_DEG[d] * DEG
        R, pos = chain_poses(joint_coordinates(a, p), geom)["ap"]
        n = R[:, 0]
        out[d] = {"ap_centre_displacement_mm": ((pos - geom.ap[:3, 3]) * 1e3).tolist(),
                  "ap_normal_pitch_deg": float(np.degrees(np.arctan2(-n[2], n[0])))}
    return out
