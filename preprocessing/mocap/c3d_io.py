"""C3D reading/writing (ezc3d) and the subject sidecar, with input validation and gap filling.

File layout of a cohort folder::

    subjects.csv                     sidecar, one row per subject (see SIDECAR_COLUMNS)
    <subject>_flexion_extension.c3d  one file per subject and movement
    <subject>_lateral_bending.c3d
    <subject>_axial_rotation.c3d

Validation (each failure raises :class:`~preprocessing.core.errors.LSSInputError` naming file and item):

* file unreadable / not C3D; point rate missing or <= 0;
* a marker of :data:`~preprocessing.mocap.markers.MARKER_NAMES` missing from ``POINT:LABELS``;
* ``POINT:UNITS`` not one of mm / cm / m, or positions inconsistent with the declared unit (the
  side of the CS1 triangle must be 60 mm within +-50 %: catches files written in metres but declared
  as mm and vice versa);
* gaps: samples with negative residual or non-finite coordinates are gaps.  Interior gaps of at most
  ``max_gap_frames`` frames are filled by a cubic spline through the valid samples of that marker
  (documented gap-filling step, counted in ``Recording.filled_frames``); longer gaps, gaps touching
  the first/last frame, and markers without any valid sample are errors.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from preprocessing.core.errors import LSSInputError
from preprocessing.core.fileio import atomic_path

from preprocessing.mocap.markers import MARKER_NAMES, MOVEMENTS, THORAX_CLUSTER, TRIANGLE_SIDE_M

UNIT_TO_M = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
SIDECAR_COLUMNS = ("subject", "age_years", "height_m", "mass_kg", "synthetic")


@dataclass(frozen=True)
class Recording:
    """One marker recording; positions in metres, lab frame, shape (n_frames, n_markers, 3)."""

    path: str
    subject: str
    movement: str
    rate_hz: float
    labels: tuple[str, ...]
    positions: np.ndarray
    synthetic: bool
    filled_frames: Mapping[str, int] = field(default_factory=dict)

    def marker(self, name: str) -> np.ndarray:
        return self.positions[:, self.labels.index(name), :]

    def markers(self, names: Sequence[str]) -> np.ndarray:
        return self.positions[:, [self.labels.index(n) for n in names], :]


def write_c3d(path: str | Path, positions_m: np.ndarray, labels: Sequence[str], rate_hz: float, *,
              subject: str, movement: str, synthetic: bool, description: str = "",
              units: str = "mm") -> Path:
    """Write marker positions (n_frames, n_markers, 3) [m] as C3D (stored in ``units``), atomically.

    Non-finite samples are written as NaN with residual -1 (the C3D convention for a gap).
    Metadata group ``LSS``: SUBJECT, MOVEMENT, SYNTHETIC (1/0), DESCRIPTION.
    """
    import ezc3d

    pos = np.asarray(positions_m, float)
    if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[1] != len(labels):
        raise ValueError("positions must be (n_frames, n_markers, 3) matching labels")
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = np.array([float(rate_hz)])
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    pts = np.ones((4, pos.shape[1], pos.shape[0]))
    pts[:3] = np.transpose(pos, (2, 1, 0)) / UNIT_TO_M[units]
    c["data"]["points"] = pts
    c.add_parameter("POINT", "UNITS", [units])
    c.add_parameter("LSS", "SUBJECT", [subject])
    c.add_parameter("LSS", "MOVEMENT", [movement])
    c.add_parameter("LSS", "SYNTHETIC", [1 if synthetic else 0])
    c.add_parameter("LSS", "DESCRIPTION", [description or ("synthetic cohort" if synthetic else "recording")])
    with atomic_path(path, suffix=".c3d") as tmp:
        c.write(str(tmp))
    return Path(path)


def _nan_runs(bad: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs of runs of True."""
    d = np.diff(np.concatenate([[0], bad.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def fill_gaps(x: np.ndarray, *, max_gap_frames: int, file: str, marker: str) -> tuple[np.ndarray, int]:
    """Cubic-spline fill of interior gaps (n_frames, 3); returns (filled, n_filled). Raises on long gaps."""
    from scipy.interpolate import CubicSpline

    bad = ~np.all(np.isfinite(x), axis=1)
    if not bad.any():
        return x, 0
    n = x.shape[0]
    if bad.all():
        raise LSSInputError(file, "marker has no valid sample", location=f"marker {marker}",
                            expected="a visible marker")
    for a, b in _nan_runs(bad):
        where = f"marker {marker}, frames {a + 1}-{b} (1-based)"
        if a == 0 or b == n:
            raise LSSInputError(file, "gap at the start/end of the recording cannot be interpolated",
                                location=where, expected="valid first and last frames")
        if b - a > max_gap_frames:
            raise LSSInputError(file, f"gap of {b - a} frames exceeds the gap-fill limit", location=where,
                                expected=f"gaps of at most {max_gap_frames} frames")
    t = np.arange(n)
    cs = CubicSpline(t[~bad], x[~bad], axis=0)
    out = x.copy()
    out[bad] = cs(t[bad])
    return out, int(bad.sum())


def read_c3d(path: str | Path, *, required: Sequence[str] = MARKER_NAMES, max_gap_frames: int = 10,
             subject: str | None = None, movement: str | None = None) -> Recording:
    """Read and validate one C3D file (see module docstring). Positions are returned in metres."""
    import ezc3d

    path = Path(path)
    if not path.is_file():
        raise LSSInputError(path, "file not found", expected="a C3D file")
    try:
        c = ezc3d.c3d(str(path))
    except Exception as exc:  # ezc3d raises RuntimeError/IOError types
        raise LSSInputError(path, f"not a readable C3D file ({exc})", expected="a C3D file") from None
    params = c["parameters"]
    point = params.get("POINT", {})
    labels = tuple(str(s).strip() for s in point.get("LABELS", {}).get("value", []))
    missing = [m for m in required if m not in labels]
    if missing:
        raise LSSInputError(path, f"marker(s) missing: {', '.join(missing)}", location="POINT:LABELS",
                            expected=f"all of {', '.join(required)}")
    rate = point.get("RATE", {}).get("value", [])
    rate = float(rate[0]) if len(rate) else float(c["header"]["points"]["frame_rate"])
    if not rate > 0:
        raise LSSInputError(path, f"invalid point rate {rate}", location="POINT:RATE", expected="> 0 Hz")
    units_val = point.get("UNITS", {}).get("value", [])
    units = str(units_val[0]).strip().lower() if len(units_val) else ""
    if units not in UNIT_TO_M:
        raise LSSInputError(path, f"unsupported or missing point unit {units!r}", location="POINT:UNITS",
                            expected="one of mm, cm, m")
    pts = np.asarray(c["data"]["points"], float)
    res = np.asarray(c["data"]["meta_points"]["residuals"], float)[0]
    xyz = np.transpose(pts[:3], (2, 1, 0)) * UNIT_TO_M[units]          # (frames, markers, 3) [m]
    xyz[np.transpose(res, (1, 0)) < 0] = np.nan
    idx = [labels.index(m) for m in required]
    xyz = xyz[:, idx, :]
    req = tuple(required)
    filled: dict[str, int] = {}
    for k, name in enumerate(req):
        xyz[:, k, :], nf = fill_gaps(xyz[:, k, :], max_gap_frames=max_gap_frames, file=str(path), marker=name)
        if nf:
            filled[name] = nf
    if all(m in req for m in THORAX_CLUSTER):
        tri = xyz[:, [req.index(m) for m in THORAX_CLUSTER], :]
        side = float(np.median(np.linalg.norm(tri[:, 0] - tri[:, 1], axis=-1)))
        if not (0.5 * TRIANGLE_SIDE_M <= side <= 1.5 * TRIANGLE_SIDE_M):
            raise LSSInputError(path, f"CS1 triangle side is {side:.4g} m with POINT:UNITS={units!r}: "
                                "wrong units", location="POINT:UNITS / CS11-CS12",
                                expected=f"{TRIANGLE_SIDE_M * 1e3:.0f} mm +- 50 %")
    lss = params.get("LSS", {})

    def meta(key, default):
        v = lss.get(key, {}).get("value", [])
        return v[0] if len(v) else default
    synthetic = bool(int(float(meta("SYNTHETIC", 0))))
    subj = subject or str(meta("SUBJECT", path.stem.rsplit("_", 2)[0])).strip()
    mov = movement or str(meta("MOVEMENT", "")).strip()
    return Recording(path=str(path), subject=subj, movement=mov, rate_hz=rate, labels=req,
                     positions=xyz, synthetic=synthetic, filled_frames=filled)


# --------------------------------------------------------------------------------------------- sidecar
@dataclass(frozen=True)
class Subject:
    subject: str
    age_years: float
    height_m: float
    mass_kg: float
    synthetic: bool


def write_sidecar(path: str | Path, subjects: Sequence[Subject]) -> Path:
    with atomic_path(path, suffix=".csv") as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(SIDECAR_COLUMNS)
            for s in subjects:
                w.writerow([s.subject, f"{s.age_years:.2f}", f"{s.height_m:.4f}", f"{s.mass_kg:.2f}",
                            int(s.synthetic)])
    return Path(path)


def read_sidecar(path: str | Path) -> list[Subject]:
    path = Path(path)
    if not path.is_file():
        raise LSSInputError(path, "subject sidecar not found", expected="subjects.csv")
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows or tuple(c.strip() for c in rows[0]) != SIDECAR_COLUMNS:
        raise LSSInputError(path, "bad header", line=1, expected=",".join(SIDECAR_COLUMNS))
    out = []
    for ln, r in enumerate(rows[1:], start=2):
        if not r or not "".join(r).strip():
            continue
        if len(r) != len(SIDECAR_COLUMNS):
            raise LSSInputError(path, f"{len(r)} fields", line=ln, expected=f"{len(SIDECAR_COLUMNS)} fields")
        try:
            age, h, m = float(r[1]), float(r[2]), float(r[3])
            syn = bool(int(r[4]))
        except ValueError:
            raise LSSInputError(path, "non-numeric field", line=ln,
                                expected="age_years, height_m, mass_kg numbers and synthetic 0/1") from None
        if not (0.5 < h < 2.5):
            raise LSSInputError(path, f"height {h} m out of range", line=ln, location="height_m",
                                expected="metres, 0.5-2.5")
        out.append(Subject(r[0].strip(), age, h, m, syn))
    if not out:
        raise LSSInputError(path, "no subjects", expected="at least one subject row")
    return out


def cohort_files(folder: str | Path, subjects: Sequence[Subject]) -> dict[tuple[str, str], Path]:
    """Expected C3D path per (subject, movement); raises if one is missing."""
    folder = Path(folder)
    out = {}
    for s in subjects:
        for mv in MOVEMENTS:
            p = folder / f"{s.subject}_{mv}.c3d"
            if not p.is_file():
                raise LSSInputError(p, "recording missing", location=f"subject {s.subject}, movement {mv}",
                                    expected=f"{s.subject}_{mv}.c3d next to the sidecar")
            out[(s.subject, mv)] = p
    return out
