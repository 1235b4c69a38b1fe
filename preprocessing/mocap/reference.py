"""Cohort -> per-subject LAL41 curves -> modified-DTW reference curves -> polynomial fits, and their files.

Written files (all distances in millimetres, angles in degrees, tau = normalised movement time 0..1):

* ``subject_curves.csv``: cohort, subject, direction, coordinate, tau, displacement_mm, primary_angle_deg
* ``reference_curves.csv``: cohort, direction, coordinate, tau, reference_mm, alpha_ref_deg,
  alpha_x_deg, alpha_y_deg, alpha_z_deg, polynomial_mm
  (``alpha_ref_deg``: the primary thorax-vs-pelvis angle, sign-adjusted so the movement is positive,
  and ``alpha_x/y/z_deg`` all three angles, averaged along the same DTW alignment as the curve)
* ``polynomial_fits.json``: per direction and coordinate degree, s_i [mm], BIC per degree, RMS [mm]
"""
from __future__ import annotations

import csv
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from preprocessing.core.errors import LSSInputError
from preprocessing.core.fileio import atomic_path, write_json
from preprocessing.core.tables import Column, TableSchema, read_table

from preprocessing.mocap.c3d_io import cohort_files, read_c3d, read_sidecar
from preprocessing.mocap.dtw import dtw_reference
from preprocessing.mocap.kinematics import MovementCurve, extract_movement, process_recording
from preprocessing.mocap.markers import DIRECTIONS
from preprocessing.mocap.polyfit import fit_polynomial

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ProcessingSettings:
    n_samples: int = 101
    lowpass_hz: float = 6.0
    standing_s: float = 0.5
    max_gap_frames: int = 10
    dtw_derivative_weight: float = 0.05
    dtw_band: float | None = 0.15
    max_poly_degree: int = 8


def cohort_curves(folder: str | Path, st: ProcessingSettings) -> tuple[dict[str, list[MovementCurve]], bool]:
    """All subjects' trimmed curves per direction; second value: True if every file is SYNTHETIC."""
    folder = Path(folder)
    subjects = read_sidecar(folder / "subjects.csv")
    files = cohort_files(folder, subjects)
    out: dict[str, list[MovementCurve]] = {d: [] for d in DIRECTIONS}
    flags = []
    for (subj, mv), path in sorted(files.items()):
        rec = read_c3d(path, max_gap_frames=st.max_gap_frames, subject=subj, movement=mv)
        flags.append(rec.synthetic)
        if rec.filled_frames:
            log.warning("%s: gap-filled frames %s", path.name, dict(rec.filled_frames))
        pr = process_recording(rec, lowpass_hz=st.lowpass_hz, standing_s=st.standing_s)
        for d, (mv_d, *_rest) in DIRECTIONS.items():
            if mv_d == mv:
                out[d].append(extract_movement(pr, d, n_samples=st.n_samples, file=str(path)))
    sidecar_syn = {s.synthetic for s in subjects}
    if len(sidecar_syn) > 1 or sidecar_syn != {all(flags)}:
        raise LSSInputError(folder / "subjects.csv", "synthetic flag of sidecar and C3D files disagree",
                            location="column synthetic", expected="the same flag as LSS:SYNTHETIC in every C3D")
    return out, all(flags)


@dataclass(frozen=True)
class DirectionReference:
    direction: str
    coordinate: str
    tau: np.ndarray
    reference_mm: np.ndarray
    alpha_ref_deg: np.ndarray
    alpha_xyz_deg: np.ndarray      # (n, 3)
    poly: object
    subjects: tuple[str, ...]
    subject_mm: np.ndarray        # (K, n)
    subject_alpha_deg: np.ndarray  # (K, n)
    dtw_iterations: int


def build_references(curves: dict[str, list[MovementCurve]], st: ProcessingSettings) -> list[DirectionReference]:
    out = []
    for d, lst in curves.items():
        if not lst:
            continue
        coords = DIRECTIONS[d][3]
        alpha = np.stack([c.primary_deg for c in lst])
        extras = {"alpha": alpha}
        for j, ax in enumerate("xyz"):
            extras[f"alpha_{ax}"] = np.stack([c.alpha[:, j] for c in lst]) / np.pi * 180.0
        for co in coords:
            Y = np.stack([c.plane()[co] for c in lst]) * 1e3
            ref = dtw_reference(Y, extras=extras, derivative_weight=st.dtw_derivative_weight,
                                band=st.dtw_band)
            poly = fit_polynomial(ref.tau, ref.value, max_degree=st.max_poly_degree)
            log.info("reference %s/%s: %d DTW iterations (converged %s), polynomial degree %d (rms %.3f mm)", d,
                     co, ref.iterations, ref.converged, poly.degree, poly.rms_mm)
            if not ref.converged:
                log.warning("DTW reference %s/%s did not converge within the iteration limit", d, co)
            axyz = np.stack([ref.extras[f"alpha_{ax}"] for ax in "xyz"], axis=1)
            out.append(DirectionReference(d, co, ref.tau, ref.value, ref.extras["alpha"], axyz, poly,
                                          tuple(c.subject for c in lst), Y, alpha, ref.iterations))
    return out


def write_outputs(refs: list[DirectionReference], cohort: str, out_subject: Path, out_ref: Path,
                  out_poly: Path, settings: ProcessingSettings) -> None:
    with atomic_path(out_subject) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["cohort", "subject", "direction", "coordinate", "tau", "displacement_mm", "primary_angle_deg"])
        for r in refs:
            for k, s in enumerate(r.subjects):
                for i, t in enumerate(r.tau):
                    w.writerow([cohort, s, r.direction, r.coordinate, f"{t:.6f}", f"{r.subject_mm[k, i]:.6f}",
                                f"{r.subject_alpha_deg[k, i]:.6f}"])
    with atomic_path(out_ref) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(REFERENCE_COLUMNS)
        for r in refs:
            pv = r.poly(r.tau)
            for i, t in enumerate(r.tau):
                w.writerow([cohort, r.direction, r.coordinate, f"{t:.6f}", f"{r.reference_mm[i]:.6f}",
                            f"{r.alpha_ref_deg[i]:.6f}", *(f"{v:.6f}" for v in r.alpha_xyz_deg[i]), f"{pv[i]:.6f}"])
    write_json(out_poly, {
        "cohort": cohort,
        "synthetic": cohort == "synthetic",
        "description": "polynomial lines of best fit c(tau) = sum_i s_i tau^i of the LAL41 DTW reference curves "
                       "(Supplementary S1 analogue); c in mm, tau = normalised movement time; degree by BIC",
        "settings": settings.__dict__,
        "fits": {f"{r.direction}/{r.coordinate}": {"degree": r.poly.degree, "s_mm": r.poly.coefficients.tolist(),
                                                    "bic": r.poly.bic, "rms_mm": r.poly.rms_mm,
                                                    "dtw_iterations": r.dtw_iterations,
                                                    "subjects": list(r.subjects)} for r in refs},
    })


REFERENCE_COLUMNS = ["cohort", "direction", "coordinate", "tau", "reference_mm", "alpha_ref_deg", "alpha_x_deg",
                     "alpha_y_deg", "alpha_z_deg", "polynomial_mm"]


#: Schema of ``reference_curves.csv`` (one row per cohort, direction, coordinate and tau).
REFERENCE_SCHEMA = TableSchema("reference curve table", (
    Column("cohort"), Column("direction"), Column("coordinate"), Column("tau", "float", min=0.0, max=1.0),
    *(Column(c, "float", min=-1e4, max=1e4, unit="mm" if c.endswith("_mm") else "deg") for c in REFERENCE_COLUMNS[4:])),
    unique_together=(("cohort", "direction", "coordinate", "tau"),))


def read_reference_csv(path: str | Path) -> dict[tuple[str, str], dict[str, np.ndarray]]:
    """Read ``reference_curves.csv`` back: (direction, coordinate) -> tau, reference_mm, alpha_ref_deg, polynomial_mm."""
    path = Path(path)
    cols = REFERENCE_COLUMNS
    data: dict[tuple[str, str], dict[str, list]] = {}
    for _, r in read_table(path, REFERENCE_SCHEMA):
        dd = data.setdefault((r["direction"], r["coordinate"]), {c: [] for c in cols[3:]})
        dd["cohort"] = r["cohort"]
        for c in cols[3:]:
            dd[c].append(r[c])
    return {k: {c: (np.array(v) if c != "cohort" else v) for c, v in d.items()} for k, d in data.items()}
