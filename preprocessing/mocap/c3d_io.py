"""C3D reading/writing (ezc3d) and the subject sidecar, with input validation and gap filling.

File layout of a cohort folder::

    subjects.csv                     sidecar, one row per subject (see SIDECAR_COLUMNS)
    <subject>_flexion_extension.c3d  one file per subject and movement
    <subject>_lateral_bending.c3d
    <subject>_axial_rotation.c3d

Validation (each failure raises :class:`~preprocessing.core.errors.LSSInputError` naming file and item):

* file missing, empty, unreadable / not C3D; point rate missing or <= 0;
* a file shorter than its header declares (``POINT:DATA_START``, ``POINT:FRAMES``, points and analog
  channels per frame): a cut file is an error, never a shorter recording;
* a marker of :data:`~preprocessing.mocap.markers.MARKER_NAMES` missing from ``POINT:LABELS``, or a
  label given twice;
* an infinite coordinate, or one beyond ``MAX_LAB_COORDINATE_M`` from the lab origin (a spike), names
  marker and frame (NaN or a negative residual is the C3D gap convention, see below);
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
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from preprocessing.core.errors import LSSInputError
from preprocessing.core.fileio import atomic_path
from preprocessing.core.tables import Column, TableSchema, read_table

from preprocessing.mocap.markers import MARKER_NAMES, MOVEMENTS, THORAX_CLUSTER, TRIANGLE_SIDE_M

UNIT_TO_M = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
SIDECAR_COLUMNS = ("subject", "age_years", "height_m", "mass_kg", "synthetic")
#: The sidecar's schema: one row per subject (unique), adult body data in plausible human ranges.
SIDECAR_SCHEMA = TableSchema("subject sidecar", (
    Column("subject", unique=True), Column("age_years", "float", min=0.0, max=120.0, unit="years"),
    Column("height_m", "float", min=0.5, max=2.5, unit="m"),
    Column("mass_kg", "float", min=0.0, max=300.0, min_open=True, unit="kg"), Column("synthetic", "bool01")))
#: Bound on marker coordinates [m]: a motion-capture volume is a few metres across; a sample further than
#: this from the lab origin is a spike or a unit error.
MAX_LAB_COORDINATE_M = 10.0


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
    if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[1] != len(labels) or pos.shape[0] == 0:
        raise LSSInputError(path, f"positions of shape {pos.shape} for {len(labels)} labels", location="positions_m",
                            expected="(n_frames >= 1, n_markers, 3) matching the labels")
    # ezc3d aborts the interpreter on some invalid headers: validate everything before building the file
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise LSSInputError(path, f"point rate {rate_hz!r} Hz", location="rate_hz", expected="a finite rate > 0 Hz")
    if units not in UNIT_TO_M:
        raise LSSInputError(path, f"unit {units!r}", location="units", expected="one of mm, cm, m")
    bad = [str(x) for x in labels if not isinstance(x, str) or not x.strip()]
    if bad or len(set(labels)) != len(labels):
        dup = sorted({x for x in labels if list(labels).count(x) > 1})
        raise LSSInputError(path, f"marker labels {bad} empty" if bad else f"duplicate marker label(s) {dup}",
                            location="labels",
                            expected="unique, non-empty marker labels")
    if np.any(np.isinf(pos)) or np.nanmax(np.abs(pos), initial=0.0) > MAX_LAB_COORDINATE_M:
        raise LSSInputError(path, "infinite or absurd marker position", location="positions_m",
                            expected=f"finite positions within {MAX_LAB_COORDINATE_M:g} m of the lab origin "
                                     "(NaN marks a gap)")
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
    size = path.stat().st_size
    if size < 512:
        raise LSSInputError(path, "empty file" if size == 0 else f"{size} bytes, shorter than a C3D header",
                            expected="a C3D file (512-byte header, parameters, data)")
    head = path.read_bytes()[:2]
    if head[1] != 0x50:
        raise LSSInputError(path, f"first bytes {head.hex()} are not a C3D header", location="header byte 2",
                            expected="a C3D file (byte 2 = 0x50)")
    try:
        c = ezc3d.c3d(str(path))
    except Exception as exc:  # ezc3d raises RuntimeError/IOError types
        raise LSSInputError(path, f"not a readable C3D file ({exc})", expected="a C3D file") from None
    params = c["parameters"]
    point = params.get("POINT", {})
    _check_complete(path, size, c)
    labels = tuple(str(s).strip() for s in point.get("LABELS", {}).get("value", []))
    dups = sorted({x for x in labels if labels.count(x) > 1})
    if dups:
        raise LSSInputError(path, f"duplicate marker label(s) {', '.join(dups)}", location="POINT:LABELS",
                            expected="each marker label once")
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
    gap = np.transpose(res, (1, 0)) < 0
    absurd = (np.isinf(xyz) | (np.abs(np.nan_to_num(xyz, nan=0.0)) > MAX_LAB_COORDINATE_M)).any(axis=2) & ~gap
    if absurd.any():
        f, m = (int(v[0]) for v in np.nonzero(absurd))
        raise LSSInputError(path, f"position {xyz[f, m].tolist()} m ({int(absurd.sum())} such sample(s))",
                            location=f"marker {labels[m]}, frame {f + 1} (1-based)",
                            expected=f"finite positions within {MAX_LAB_COORDINATE_M:g} m of the lab origin "
                                     "(a gap is NaN or a negative residual)")
    xyz[gap] = np.nan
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


def _check_complete(path: Path, size: int, c) -> None:
    """The file holds all frames its 512-byte header declares.

    ezc3d returns the frames present (and rewrites ``POINT:FRAMES`` to match), so the declared count is
    read from the header itself (C3D format: words 2-5 = points, analog values per frame, first and
    last frame; word 9 = data start block; byte order from the processor byte of the parameter section).
    """
    with open(path, "rb") as fh:
        header = fh.read(512)
        fh.seek((header[0] - 1) * 512 + 3)
        proc = fh.read(1)
    endian = ">" if proc == b"\x56" else "<"           # 86 = MIPS (big-endian); 84 Intel / 85 DEC
    n_points, analog_values, first, last = struct.unpack(endian + "4H", header[2:10])
    (start,) = struct.unpack(endian + "H", header[16:18])
    scale = c["parameters"].get("POINT", {}).get("SCALE", {}).get("value", [-1.0])
    bytes_per_value = 4 if float(scale[0]) < 0 else 2
    frames = last - first + 1
    frame_bytes = (4 * n_points + analog_values) * bytes_per_value
    if frames <= 0 or start < 1 or frame_bytes == 0 or last == 0xFFFF:
        return
    need = (start - 1) * 512 + frames * frame_bytes
    if size < need:
        complete = max(0, (size - (start - 1) * 512) // frame_bytes)
        raise LSSInputError(path, f"the file has {size} bytes but its header declares {frames} frames ({need} bytes): "
                                  f"cut after frame {complete}", location="header / data",
                            expected="a complete C3D file (the whole recording)")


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
    """Read ``subjects.csv`` (:data:`SIDECAR_SCHEMA`: unique subjects, ranges per field)."""
    path = Path(path)
    if not path.is_file():
        raise LSSInputError(path, "subject sidecar not found", expected="subjects.csv")
    table = read_table(path, SIDECAR_SCHEMA)
    return [Subject(r["subject"], r["age_years"], r["height_m"], r["mass_kg"], r["synthetic"]) for _, r in table]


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
