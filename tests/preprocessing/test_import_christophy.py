"""Christophy muscle-file importer, reference skeleton and axis change: counts from the real file
(``ChristophyMuscle.txt`` of the ArtiSynth port amir-abdi/artisynth-rl; groups as in Remus et al. 2023,
Table 2; counts and side defects measured on the file) and error cases on small broken copies."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from preprocessing.muscles.christophy import read_christophy_muscles
from preprocessing.core.errors import LSSInputError
from preprocessing.muscles.muscle_set import MuscleSet, PathPoint
from preprocessing.muscles import reference_skeleton as rs

#: the project's reference body table (the packages never locate it; the tests pass it)
BODIES_CSV = Path(__file__).resolve().parents[2] / "data" / "christophy_reference_bodies.csv"

TABLE2_RIGHT = {"QL": 18, "PM": 11, "MF": 25, "IT": 8, "IL": 4, "LT": 21, "LL": 5, "RA": 1, "IO": 6, "EO": 6,
                "LD": 14}
# point use per segment, both sides (measured on the file), reference segment names -> project names
BODY_USE = {"thorax": 186, "pelvis": 118, "L2": 76, "L3": 60, "L4": 58, "sacrum": 46, "L1": 30, "L5": 28,
            "abdomen": 14, "humerus_r": 14, "humerus_l": 14}


@pytest.fixture(scope="module")
def muscle_file(christophy_geometry: Path) -> Path:
    return christophy_geometry / "ChristophyMuscle.txt"


@pytest.fixture(scope="module")
def ms(muscle_file: Path) -> MuscleSet:
    return read_christophy_muscles(muscle_file, rs.load_reference_bodies(BODIES_CSV))


def test_counts(ms):
    assert len(ms) == 238
    assert ms.count_by_side() == {"R": 119, "L": 119}
    assert ms.count_by_group("R") == TABLE2_RIGHT
    assert ms.count_by_group("L") == TABLE2_RIGHT
    assert sum(TABLE2_RIGHT.values()) == 119
    assert ms.n_points() == 644 and ms.n_points("R") == 322
    assert ms.body_use_counts() == BODY_USE
    assert ms.frame == "reference_segment"


def test_wraps_and_variants(ms):
    assert ms.wrap_counts() == {"Chest_r": 18, "Chest_l": 19, "Cylinder": 6, "Cylinder2": 10}
    assert sum(bool(f.wrap) for f in ms) == 53
    assert sum(bool(f.declared_groups) for f in ms) == 162
    ld12 = ms["LD_T12_r"].wrap[0]
    assert (ld12.name, ld12.range_i, ld12.range_j) == ("Chest_r", 1, 2)
    assert "Latissimus Dorsi" in ms["LD_L1_r"].declared_groups
    assert sum(f.n_points > 2 for f in ms.select(side="R")) == 26


def test_units_and_parameters(ms):
    ps = ms["Ps_L1_VB_r"]
    assert ps.max_force_N == pytest.approx(97.0)
    assert ps.optimal_fibre_length_m == pytest.approx(0.1841)
    assert ps.tendon_slack_length_m == pytest.approx(0.0647)
    assert ps.pennation_rad == pytest.approx(math.radians(10.699986824068))
    assert ps.fibre_ratio == pytest.approx(0.8)
    assert ps.raw["activation_time_constant"].value == pytest.approx(0.01)
    assert ps.raw["activation_time_constant"].unit == "s"
    assert ps.raw["muscle_model"].value == 9
    assert ps.raw["pennation_angle"].unit == "deg"
    assert ps.points[0].body == "L1" and ps.points[1].body == "pelvis"
    assert [p.kind for p in ms["IL_R5_r"].points] == ["origin"] + ["via"] * 6 + ["insertion"]
    pens = sorted({round(math.degrees(f.pennation_rad), 1) for f in ms})
    assert pens == [0.0, 7.4, 10.7, 12.6, 13.8]
    assert {f.raw["muscle_model"].value for f in ms} == {9.0}
    fr = [f.fibre_ratio for f in ms]
    assert min(fr) == pytest.approx(0.254) and max(fr) == pytest.approx(1.0)


def _world_z(ms, name):
    sk = rs.load_reference_bodies(BODIES_CSV)
    f = ms[name]
    return np.array([p.position_m[2] + sk[p.body].translation_m[2] for p in f.points])


def test_side_defects_detected_and_corrected(ms, muscle_file):
    raw = read_christophy_muscles(muscle_file, None, correct_sides=False)
    # the file's defects: rect_abd_r/_l swapped, LTpT_T12_l a copy of LTpT_T12_r
    assert np.all(_world_z(raw, "rect_abd_r") < 0) and np.all(_world_z(raw, "rect_abd_l") > 0)
    assert np.allclose(raw["LTpT_T12_l"].positions_m, raw["LTpT_T12_r"].positions_m)
    assert len(ms.notes) == 3 and len(ms.corrections) == 3
    # corrected: every right fascicle lies at z > 0 (REF right) and is the mirror of its left partner
    assert ms["rect_abd_r"].source_name == "rect_abd_l" and ms["rect_abd_l"].source_name == "rect_abd_r"
    assert np.all(_world_z(ms, "rect_abd_r") > 0)
    assert np.all(_world_z(ms, "LTpT_T12_l") < 0)
    m = np.array([1.0, 1.0, -1.0])
    worst = 0.0
    right = list(ms.select(side="R"))
    assert len(right) == 119
    for f in right:
        g = ms[f.base_name + "_l"]
        assert np.mean(_world_z(ms, f.name)) > 0
        assert f.n_points == g.n_points
        worst = max(worst, float(np.abs(f.positions_m * m - g.positions_m).max()))
    assert 0 < worst < 1.3e-3 + 1e-9  # measured: left = mirror of right within 1.3 mm, not exactly


def test_table_round_trip(ms):
    t = ms.to_frame()
    back = MuscleSet.from_frame(t, frame=ms.frame, source=ms.source)
    assert back.names == ms.names
    assert back.to_frame().equals(t)
    assert back["LD_T12_r"].wrap == ms["LD_T12_r"].wrap


def test_reference_world_attachments_near_own_mesh(ms, christophy_geometry):
    """LumbarSpineBaseDemo.java placement: with w = p + t and mesh w = S v + t, L4 points sit on the L4
    mesh (median < 1 mm; 58 L4 points over both sides, 29 on the right)."""
    import trimesh

    sk = rs.load_reference_bodies(BODIES_CSV)
    world = rs.muscles_to_reference_world(ms, sk)
    assert world.frame == "reference_world"
    b = sk["L4"]
    mesh = trimesh.load(christophy_geometry / b.meshes[0], process=False, force="mesh")
    verts = b.mesh_to_world(mesh.vertices)
    tm = trimesh.Trimesh(verts, mesh.faces, process=False)
    pts = np.array([p.position_m for f in world.select(side="R") for p in f.points if p.body == "L4"])
    assert len(pts) == 29
    d = np.abs(trimesh.proximity.signed_distance(tm, pts))
    assert np.median(d) < 1.0e-3


def test_axis_change_and_reference_bodies(ms):
    R = rs.R_REF_TO_TGT
    assert np.allclose(R @ R.T, np.eye(3)) and np.linalg.det(R) == pytest.approx(1.0)
    p = np.random.default_rng(0).normal(size=(10, 3))
    q = rs.ref_to_tgt(p)
    assert np.allclose(q[:, 0], p[:, 0]) and np.allclose(q[:, 1], -p[:, 2]) and np.allclose(q[:, 2], p[:, 1])
    assert np.allclose(rs.tgt_to_ref(q), p)
    # REF right (+z) becomes TGT right (-y); REF superior (+y) becomes TGT +z
    assert rs.ref_to_tgt([0, 0, 1])[1] == -1 and rs.ref_to_tgt([0, 1, 0])[2] == 1
    sk = rs.load_reference_bodies(BODIES_CSV)
    assert np.allclose(sk["L1"].inertia_diag_tgt(), [0.01113, 0.0064, 0.01753])
    assert np.allclose(sk["thorax"].translation_m, [-0.104, 1.0412, 0.0])
    assert np.allclose(sk["humerus_l"].mesh_scale, 0.98)
    assert all(b.source for b in sk.bodies)
    tgt = rs.muscles_to_tgt_axes(rs.muscles_to_reference_world(ms, sk))
    assert tgt.frame == "reference_tgt_axes"
    # right-side humerus insertion at TGT y < 0 (right)
    assert tgt["LD_L1_r"].points[1].position_m[1] < -0.1
    # inverse recovers the segment coordinates
    f0, f1 = ms["IL_R5_r"], tgt["IL_R5_r"]
    back = np.array([rs.tgt_to_ref(p.position_m) - sk[p.body].translation_m for p in f1.points])
    assert np.allclose(back, f0.positions_m, atol=1e-12)


def test_pathpoint_frozen():
    p = PathPoint("L1", [0.0, 1.0, 2.0], "origin")
    with pytest.raises(ValueError):
        p.position_m[0] = 3.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.body = "L2"
    with pytest.raises(ValueError):
        PathPoint("L1", [0.0, 1.0], "origin")
    with pytest.raises(ValueError):
        PathPoint("L1", [0.0, 1.0, 2.0], "middle")


# --- error cases ------------------------------------------------------------------------------

def _first_blocks(muscle_file: Path, n: int = 3) -> list[str]:
    lines = muscle_file.read_text().split("\n")
    ends = [i for i, t in enumerate(lines) if t.strip() == "endmuscle"]
    return lines[: ends[n - 1] + 1]


def _write(tmp_path: Path, lines: list[str]) -> Path:
    p = tmp_path / "broken.txt"
    p.write_text("\n".join(lines) + "\n")
    return p


def test_tolerant_to_blank_lines_and_spaces(tmp_path, muscle_file):
    lines = _first_blocks(muscle_file)
    noisy = []
    for t in lines:
        noisy += ["", "   ", t + "   "] if t.strip() else [t]
    ms = read_christophy_muscles(_write(tmp_path, noisy), None, correct_sides=False)
    assert ms.names == ("Ps_L1_VB_r", "Ps_L1_TP_r", "Ps_L1_L2_IVD_r")


@pytest.mark.parametrize("mutate, match, line", [
    (lambda L: L.__setitem__(10, "bogus_keyword 1.0"), "unknown keyword 'bogus_keyword'", 11),
    (lambda L: L.__setitem__(2, "-0.01 0.02 segment lumbar1"), "bad point line", 3),
    (lambda L: L.__setitem__(2, "-0.01 0.02 abc segment lumbar1"), "non-numeric value 'abc'", 3),
    (lambda L: L.__setitem__(2, "-0.01 0.02 0.03 segment lumbar9"), "unknown segment 'lumbar9'", 3),
    (lambda L: L.__setitem__(8, "max_force 97 98"), "max_force has 2 values", 9),
    (lambda L: L.__setitem__(8, "max_force lots"), "non-numeric value 'lots'", 9),
    (lambda L: L.__setitem__(9, "max_force 12"), "duplicate max_force", 10),
    (lambda L: L.__setitem__(23, "muscle_model 9.5"), "non-integer value", 24),
    (lambda L: L.__setitem__(25, ""), "before the end of muscle 'Ps_L1_VB_r'", 28),
    (lambda L: L.__setitem__(9, "max_force_typo 97"), "unknown keyword", 10),
])
def test_errors_name_file_and_line(tmp_path, muscle_file, mutate, match, line):
    lines = _first_blocks(muscle_file)
    mutate(lines)
    p = _write(tmp_path, lines)
    with pytest.raises(LSSInputError, match=match) as ei:
        read_christophy_muscles(p, None, correct_sides=False)
    assert ei.value.file == str(p) and ei.value.line == line and ei.value.expected


def test_missing_endmuscle_at_eof(tmp_path, muscle_file):
    lines = _first_blocks(muscle_file, 1)[:-1]
    p = _write(tmp_path, lines)
    with pytest.raises(LSSInputError, match="end of file inside muscle 'Ps_L1_VB_r'"):
        read_christophy_muscles(p, rs.load_reference_bodies(BODIES_CSV))


def test_missing_keyword_and_bad_name(tmp_path, muscle_file):
    lines = _first_blocks(muscle_file, 1)
    p = _write(tmp_path, [t for t in lines if not t.startswith("fiberRatio")])
    with pytest.raises(LSSInputError, match="lacks \\['fiberRatio'\\]") as ei:
        read_christophy_muscles(p, None, correct_sides=False)
    assert ei.value.line == 25
    lines2 = list(lines)
    lines2[0] = "beginmuscle XX_L1_VB_r"
    with pytest.raises(LSSInputError, match="no known group prefix"):
        read_christophy_muscles(_write(tmp_path, lines2), None, correct_sides=False)
    lines3 = list(lines)
    lines3[0] = "beginmuscle Ps_L1_VB"
    with pytest.raises(LSSInputError, match="no side suffix"):
        read_christophy_muscles(_write(tmp_path, lines3), None, correct_sides=False)


def test_uncorrectable_side_raises(tmp_path, muscle_file):
    lines = _first_blocks(muscle_file, 1)
    lines[0] = "beginmuscle Ps_L1_VB_l"   # right-side geometry with a left name and no partner
    with pytest.raises(LSSInputError, match="geometry lies on side R"):
        read_christophy_muscles(_write(tmp_path, lines), rs.load_reference_bodies(BODIES_CSV))


def test_reference_bodies_csv_errors(tmp_path):
    src = BODIES_CSV.read_text().split("\n")
    bad = list(src)
    bad[2] = bad[2].replace("-0.1065", "minus")
    p = tmp_path / "bodies.csv"
    p.write_text("\n".join(bad))
    with pytest.raises(LSSInputError, match="non-numeric tx_m") as ei:
        rs.load_reference_bodies(p)
    assert ei.value.line == 3
