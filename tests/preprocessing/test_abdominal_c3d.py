"""C3D write/read round trip, sidecar, and bad-file errors of the abdominal stage's reader."""
from __future__ import annotations

import numpy as np
import pytest

from preprocessing.core.errors import LSSInputError
from preprocessing.mocap import c3d_io
from preprocessing.mocap import synthetic
from preprocessing.mocap.markers import MARKER_NAMES


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    d = tmp_path_factory.mktemp("syn")
    man = synthetic.generate_cohort(d, seed=11, n_subjects=2, noise_m=1e-3)
    return d, man


def _positions(n=300, seed=0):
    rng = np.random.default_rng(seed)
    s = synthetic.draw_subjects(rng, 1)[0]
    from preprocessing.mocap.chain import TABLE3, APChainGeometry
    alpha = synthetic.trunk_angle_profile(s, "lateral_bending", 100.0)[:n]
    return synthetic.subject_markers(s, alpha, TABLE3, APChainGeometry())


def test_round_trip_mm(tmp_path):
    X = _positions()
    p = c3d_io.write_c3d(tmp_path / "a.c3d", X, MARKER_NAMES, 100.0, subject="SYN09", movement="lateral_bending",
                         synthetic=True)
    rec = c3d_io.read_c3d(p)
    assert rec.labels == MARKER_NAMES and rec.rate_hz == 100.0 and rec.synthetic
    assert rec.subject == "SYN09" and rec.movement == "lateral_bending"
    # C3D stores float32 millimetres: |x| ~ 1000 mm -> resolution ~ 1e-4 mm
    assert np.max(np.abs(rec.positions - X)) < 1e-6


def test_round_trip_metres_declared(tmp_path):
    X = _positions()
    p = c3d_io.write_c3d(tmp_path / "m.c3d", X, MARKER_NAMES, 100.0, subject="S", movement="m", synthetic=False,
                         units="m")
    rec = c3d_io.read_c3d(p)
    assert not rec.synthetic
    assert np.max(np.abs(rec.positions - X)) < 1e-6


def test_cohort_files_and_sidecar(cohort):
    d, man = cohort
    subs = c3d_io.read_sidecar(d / "subjects.csv")
    assert [s.subject for s in subs] == ["SYN01", "SYN02"] and all(s.synthetic for s in subs)
    files = c3d_io.cohort_files(d, subs)
    assert len(files) == 6 and all(p.name.startswith("SYN") for p in files.values())
    assert man["synthetic"] and man["seed"] == 11


def test_generator_is_reproducible(tmp_path):
    a = synthetic.generate_cohort(tmp_path / "a", seed=5, n_subjects=1)
    b = synthetic.generate_cohort(tmp_path / "b", seed=5, n_subjects=1)
    assert a["subjects"] == b["subjects"]
    ra = c3d_io.read_c3d(tmp_path / "a" / "SYN01_axial_rotation.c3d").positions
    rb = c3d_io.read_c3d(tmp_path / "b" / "SYN01_axial_rotation.c3d").positions
    assert np.array_equal(ra, rb)


def test_missing_marker(tmp_path):
    X = _positions()
    labels = list(MARKER_NAMES)
    labels[labels.index("LAL41")] = "LAL4X"
    p = c3d_io.write_c3d(tmp_path / "b.c3d", X, labels, 100.0, subject="S", movement="m", synthetic=False)
    with pytest.raises(LSSInputError, match="LAL41") as ei:
        c3d_io.read_c3d(p)
    assert ei.value.location == "POINT:LABELS" and "b.c3d" in str(ei.value)


def test_wrong_units(tmp_path):
    X = _positions()
    # metres written but declared as mm: values 1000x too small once read
    p = c3d_io.write_c3d(tmp_path / "u.c3d", X * 1e-3, MARKER_NAMES, 100.0, subject="S", movement="m",
                         synthetic=False)
    with pytest.raises(LSSInputError, match="wrong units"):
        c3d_io.read_c3d(p)


def test_unknown_unit(tmp_path):
    import ezc3d

    X = _positions()
    p = c3d_io.write_c3d(tmp_path / "k.c3d", X, MARKER_NAMES, 100.0, subject="S", movement="m", synthetic=False)
    c = ezc3d.c3d(str(p))
    c["parameters"]["POINT"]["UNITS"]["value"] = ["inch"]
    c.write(str(p))
    with pytest.raises(LSSInputError, match="unit") as ei:
        c3d_io.read_c3d(p)
    assert ei.value.location == "POINT:UNITS"


def test_short_gap_is_filled(tmp_path):
    X = _positions()
    Y = X.copy()
    Y[100:106, MARKER_NAMES.index("LAL41")] = np.nan          # 6 frames < limit 10
    p = c3d_io.write_c3d(tmp_path / "g.c3d", Y, MARKER_NAMES, 100.0, subject="S", movement="m", synthetic=True)
    rec = c3d_io.read_c3d(p, max_gap_frames=10)
    assert rec.filled_frames == {"LAL41": 6}
    # smooth noise-free motion: spline fill within 0.05 mm of the truth
    assert np.max(np.abs(rec.marker("LAL41")[100:106] - X[100:106, MARKER_NAMES.index("LAL41")])) < 5e-5


def test_nan_run_beyond_limit(tmp_path):
    X = _positions()
    X[100:125, MARKER_NAMES.index("CS12")] = np.nan            # 25 frames > limit 10
    p = c3d_io.write_c3d(tmp_path / "n.c3d", X, MARKER_NAMES, 100.0, subject="S", movement="m", synthetic=True)
    with pytest.raises(LSSInputError, match="gap of 25 frames") as ei:
        c3d_io.read_c3d(p, max_gap_frames=10)
    assert "CS12" in ei.value.location and "101-125" in ei.value.location


def test_gap_at_start(tmp_path):
    X = _positions()
    X[:3, 0] = np.nan
    p = c3d_io.write_c3d(tmp_path / "s.c3d", X, MARKER_NAMES, 100.0, subject="S", movement="m", synthetic=True)
    with pytest.raises(LSSInputError, match="start/end"):
        c3d_io.read_c3d(p)


def test_not_a_c3d(tmp_path):
    p = tmp_path / "x.c3d"
    p.write_text("hello")
    with pytest.raises(LSSInputError, match="C3D"):
        c3d_io.read_c3d(p)


def test_bad_sidecar(tmp_path):
    p = tmp_path / "subjects.csv"
    p.write_text("subject,age_years,height_m,mass_kg,synthetic\nA,30,180,70,0\n")
    with pytest.raises(LSSInputError, match="height") as ei:
        c3d_io.read_sidecar(p)
    assert ei.value.line == 2


def test_missing_recording(tmp_path, cohort):
    d, _ = cohort
    subs = c3d_io.read_sidecar(d / "subjects.csv")
    subs = subs + [c3d_io.Subject("SYN77", 30, 1.8, 70, True)]
    with pytest.raises(LSSInputError, match="recording missing"):
        c3d_io.cohort_files(d, subs)
