"""Counts, volumes and geometry facts of the real VHP passive-model files.

The files are those of the passive ArtiSynth model of Remus et al. (2021), PLoS ONE 16:e0250456
(RemusR9/artisynth_lumbosacralSpineModel, ``passiveComponents_PlosOne/geometry``). Expected counts,
id ranges, volumes (exact 2x2x2 Gauss integration), bounding boxes, fibre lengths and region counts
were measured on these files independently of the importer (numpy; ray-casting containment for the
fibre regions); material values are those of the ``*_UWMat.lig`` and ``L45_CFTreeMap_*Mat.txt``
files; assembly rules are those of ``LSSBase.java``.

The whole model is loaded once per test run (``passive`` fixture, ~5 s).
"""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from preprocessing.core.elements import hex8_shape
from preprocessing.passive import fe_io
from preprocessing.passive.fe_io import element_volumes, read_fe_part
from preprocessing.core.meshes import read_obj
from preprocessing.passive.passive_model import (FIBRE_LAYERS, LEVELS, RADIAL_FRACTIONS, load_legacy_facet,
                                         load_passive_spine)

MM = 1e-3
MM3 = 1e-9


@pytest.fixture(scope="session")
def passive(vhp_geometry):
    return load_passive_spine(vhp_geometry)


# ------------------------------------------------------------------------------------------------
# every disc FE file (nodes, id ranges, hex8 count, element id range, exact volume, bbox; measured)
# ------------------------------------------------------------------------------------------------
DISC_FILES = """
L12_NP 1001 631 2121 732 961 1692 7600.8 -12.09 -17.00 157.16 16.02 16.92 173.77
L12_AN_R1 560 631 1400 240 721 960 1738.1 -13.34 -18.75 156.89 17.59 18.66 174.25
L12_AN_R2 560 561 1274 240 481 720 2022.3 -14.83 -20.50 156.61 19.46 20.48 174.76
L12_AN_R3 560 2 1078 240 241 480 2413.0 -16.18 -22.33 156.31 21.40 22.31 175.29
L12_AN_R4 560 1 560 240 1 240 2806.7 -17.53 -24.35 156.06 23.33 24.26 175.88
L23_NP 973 1121 2093 708 961 1668 7488.9 -2.58 -16.12 119.02 24.55 16.10 133.68
L23_AN_R1 560 631 1400 240 721 960 2188.5 -4.00 -18.62 118.89 26.38 18.60 134.01
L23_AN_R2 560 561 1120 240 481 720 2191.4 -5.37 -20.48 118.76 28.41 20.46 134.39
L23_AN_R3 560 1 973 240 241 480 2485.2 -6.61 -22.28 118.63 30.40 22.25 134.69
L23_AN_R4 560 1 560 240 1 240 2868.7 -7.83 -24.03 118.48 32.46 24.01 135.02
L34_NP 973 988 2093 708 961 1668 8181.9 1.39 -17.11 78.38 28.06 17.10 91.62
L34_AN_R1 560 771 1400 240 721 960 2331.1 0.17 -19.28 78.23 30.49 19.27 91.74
L34_AN_R2 560 561 1281 240 481 720 2282.7 -1.16 -21.04 78.13 32.39 21.03 91.85
L34_AN_R3 560 2 979 240 241 480 2547.6 -2.48 -22.77 78.02 34.31 22.76 91.96
L34_AN_R4 560 1 560 240 1 240 2693.3 -3.66 -24.65 77.91 36.15 24.64 92.08
L45_NP 1029 1 2149 756 961 1716 9783.3 1.30 -19.01 34.32 27.19 19.01 51.36
L45_AN_R1 560 1 1232 240 1 240 2584.1 0.29 -20.96 33.75 29.17 20.96 51.46
L45_AN_R2 560 5 1288 240 241 480 2448.4 -0.62 -22.72 33.25 31.12 22.72 51.54
L45_AN_R3 560 299 1344 240 481 720 2919.9 -1.52 -24.73 32.73 33.02 24.73 51.63
L45_AN_R4 560 673 1400 240 721 960 3317.4 -2.57 -27.01 32.25 34.94 27.01 51.71
L51_NP 931 1233 2163 660 1057 1716 7892.7 -8.54 -19.89 -5.06 15.12 19.89 16.37
L51_AN_R1 616 925 1540 264 793 1056 2097.5 -9.50 -22.04 -5.93 16.61 22.04 16.87
L51_AN_R2 616 617 1232 264 529 792 2328.3 -10.46 -24.14 -6.85 18.10 24.14 17.44
L51_AN_R3 616 5 924 264 265 528 2797.5 -11.66 -26.36 -7.74 19.65 26.37 17.92
L51_AN_R4 616 1 616 264 1 264 3309.6 -13.28 -28.22 -8.71 21.20 28.23 18.44
"""
ROWS_DISC_FILES = [r.split() for r in DISC_FILES.strip().splitlines()]


@pytest.mark.parametrize("row", ROWS_DISC_FILES, ids=[r[0] for r in ROWS_DISC_FILES])
def test_disc_file_statistics(vhp_geometry, row):
    name = row[0]
    n_nodes, id_lo, id_hi, n_el, e_lo, e_hi = map(int, row[1:7])
    vol = float(row[7])
    bb = np.array(row[8:14], dtype=float).reshape(2, 3)
    d = vhp_geometry / "FE" / "LSS_20200529"
    part = read_fe_part(d / f"{name}.node", d / f"{name}.elem")
    assert part.cell_type == "hex8"
    assert len(part.node_ids) == n_nodes and (part.node_ids.min(), part.node_ids.max()) == (id_lo, id_hi)
    assert len(part.elem_ids) == n_el and (part.elem_ids.min(), part.elem_ids.max()) == (e_lo, e_hi)
    assert part.volume_m3 / MM3 == pytest.approx(vol, abs=0.05)
    # every element positive at all corners in file order (right-handed ANSYS hex8 ordering)
    assert np.all(fe_io.jacobian_dets(part.coords, part.conn, "hex8", "corner") > 0)
    assert np.allclose(part.coords.min(axis=0) / MM, bb[0], atol=0.006)
    assert np.allclose(part.coords.max(axis=0) / MM, bb[1], atol=0.006)


def test_gauss_volume_is_exact_for_a_skewed_hex():
    """2x2x2 Gauss is exact for trilinear hexes: compare with a fine tetrahedral decomposition of a
    parallelepiped-with-a-moved-corner (volume known from the divergence theorem on its faces)."""
    x = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0], [0, 0, 1], [2, 0, 1], [2.5, 1.4, 1.3], [0, 1, 1]], float)
    v_gauss = element_volumes(x, np.arange(8)[None], "hex8")[0]
    # reference: integrate det J on a 40^3 midpoint grid (converges to the exact value)
    n = 40
    g = (np.arange(n) + 0.5) / n * 2 - 1
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    dN = hex8_shape(pts)[1]
    det = np.linalg.det(np.einsum("gak,ai->gik", dN, x))
    assert v_gauss == pytest.approx(det.mean() * 8, rel=1e-4)
    assert v_gauss != pytest.approx(2.0, rel=1e-3)     # not the undistorted box


# ------------------------------------------------------------------------------------------------
# assembled discs (LSSBase.java assembly; counts measured)
# ------------------------------------------------------------------------------------------------
DISC = {  # level: nodes merged, free, NPO(=NPU), NP elems, AN elems, V_NP, V_AN [mm^3], nodes/ring
    "L12": (2121, 1515, 143, 732, 960, 7600.8, 8980.1, 560),
    "L23": (2093, 1495, 139, 708, 960, 7488.9, 9733.8, 560),
    "L34": (2093, 1495, 139, 708, 960, 8181.9, 9854.7, 560),
    "L45": (2149, 1535, 147, 756, 960, 9783.3, 11269.8, 560),
    "L51": (2163, 1545, 133, 660, 1056, 7892.7, 10532.8, 616),
}
PAIRS = {"L12": ("L1", "L2"), "L23": ("L2", "L3"), "L34": ("L3", "L4"), "L45": ("L4", "L5"), "L51": ("L5", "S1")}


def test_model_totals(passive):
    assert [d.level for d in passive.discs] == list(LEVELS)
    assert sum(d.n_nodes for d in passive.discs) == 10619
    assert sum(len(d.free_nodes) for d in passive.discs) == 7585
    assert sum(len(d.conn) for d in passive.discs) == 8460
    assert sum(int((d.region == 1).sum()) for d in passive.discs) == 4896
    assert sum(int((d.region == 0).sum()) for d in passive.discs) == 3564
    assert sum(f.n_fibres for d in passive.discs for f in d.fibres) == 2040
    assert sum(l.n_springs for l in passive.ligaments_2p) == 220
    assert sum(l.n_strands for l in passive.ligaments_mp) == 70
    assert len(passive.facets) == 10
    assert sorted(passive.vertebrae) == ["L1", "L2", "L3", "L4", "L5", "S1"]


@pytest.mark.parametrize("level", LEVELS)
def test_disc_assembly(passive, level):
    d = passive.disc(level)
    n, free, npo, n_np, n_an, v_np, v_an, per_ring = DISC[level]
    ring_rim = per_ring // 7                            # 80 (88) nodes in a top row (inner + outer)
    assert (d.upper, d.lower) == PAIRS[level]
    assert d.n_nodes == n == len(d.coords) and np.all(np.diff(d.node_ids) > 0)
    assert len(d.free_nodes) == free
    assert d.conn.shape == (n_np + n_an, 8) and d.conn.max() < n
    assert int((d.region == 0).sum()) == n_np and int((d.region == 1).sum()) == n_an
    assert [int((d.ring == k).sum()) for k in range(1, 5)] == [n_an // 4] * 4
    assert len(np.unique(d.elem_ids)) == len(d.elem_ids)
    # AN merged by id: 1400 (1540) unique ring nodes; unique top/bottom AN rows 200 (220)
    assert len(d.an_nodes) == 5 * per_ring // 2
    top_an = np.intersect1d(d.top_nodes, d.an_nodes)
    assert len(np.setdiff1d(d.top_nodes, d.np_nodes)) == 4 * ring_rim // 2     # 4 AN-only rim rows
    assert len(top_an) == {560: 200, 616: 220}[per_ring]
    assert len(np.intersect1d(d.bottom_nodes, d.an_nodes)) == {560: 200, 616: 220}[per_ring]
    # NP faces: NPO ∪ AN top rows; the NP rim row is shared with R1's inner top row
    assert len(np.intersect1d(d.top_nodes, d.np_nodes)) == npo
    assert len(d.top_nodes) == npo + len(top_an) - ring_rim // 2
    assert len(np.intersect1d(d.top_nodes, d.bottom_nodes)) == 0
    assert len(np.intersect1d(d.free_nodes, np.union1d(d.top_nodes, d.bottom_nodes))) == 0
    # NP/AN tie: 200 (220) shared NP surface nodes, each also an AN node
    assert len(d.tie_nodes) == {560: 200, 616: 220}[per_ring]
    assert np.all(np.isin(d.tie_nodes, d.an_nodes)) and np.all(np.isin(d.tie_nodes, d.np_nodes))
    # NP-R1 share 280 (308) nodes; NP and R2 none
    np_set, r1 = set(d.np_nodes.tolist()), set(np.unique(d.conn[d.ring == 1]).tolist())
    r2 = set(np.unique(d.conn[d.ring == 2]).tolist())
    assert len(np_set & r1) == per_ring // 2 and not (np_set & r2)
    assert d.volume_np_m3 / MM3 == pytest.approx(v_np, abs=0.05)
    assert d.volume_an_m3 / MM3 == pytest.approx(v_an, abs=0.05)
    # top nodes lie above bottom nodes along the disc axis (LSSBase.java pairs top -> upper vertebra)
    axis = d.coords[d.top_nodes].mean(0) - d.coords[d.bottom_nodes].mean(0)
    assert axis[2] > 5 * MM


def test_disc_coords_are_metres_and_arrays_read_only(passive):
    d = passive.disc("L45")
    assert 0.03 < d.coords[:, 2].min() < 0.06
    with pytest.raises(ValueError):
        d.coords[0, 0] = 1.0


# ------------------------------------------------------------------------------------------------
# fibres (.fiber files; regions by the LSSBase.java rule; counts and lengths measured)
# ------------------------------------------------------------------------------------------------
FIBRE_REGION_COUNTS = {  # dorsal/lateral/main per layer R1I R1A R2A R3A R4A (measured, ray casting)
    "L12": ["34/28/18"] * 5,
    "L23": ["34/28/18"] * 5,
    "L34": ["36/28/16"] + ["34/28/18"] * 4,
    "L45": ["38/26/16", "38/26/16", "38/24/18", "38/24/18", "36/26/18"],
    "L51": ["28/48/12", "32/40/16", "32/40/16", "34/38/16", "38/32/18"],
}
FIBRE_LAYER_LENGTH_M = {  # polyline sum per layer R1I R1A R2A R3A R4A (measured)
    "L12": (1.43851, 1.53950, 1.64904, 1.77121, 1.90329),
    "L23": (1.43163, 1.55471, 1.66636, 1.78614, 1.91464),
    "L34": (1.47833, 1.59785, 1.70472, 1.81709, 1.92884),
    "L45": (1.57880, 1.69483, 1.79724, 1.91180, 2.03552),
    "L51": (1.59636, 1.69145, 1.79216, 1.90739, 2.02982),
}


@pytest.mark.parametrize("level", LEVELS)
def test_fibre_layers(passive, level):
    d = passive.disc(level)
    nf = 88 if level == "L51" else 80
    assert [f.name for f in d.fibres] == list(FIBRE_LAYERS)
    for f, regions, length in zip(d.fibres, FIBRE_REGION_COUNTS[level], FIBRE_LAYER_LENGTH_M[level], strict=True):
        assert f.node_index.shape == (nf, 7)
        assert f.radial_fraction == RADIAL_FRACTIONS[f.name]
        assert np.all(np.isin(f.node_index, d.an_nodes))
        assert np.all(np.isin(f.node_index[:, 0], d.top_nodes))
        assert np.all(np.isin(f.node_index[:, -1], d.bottom_nodes))
        assert np.all(np.isin(f.node_index[:, 1:-1], d.free_nodes))
        pts = d.coords[f.node_index]
        poly = np.linalg.norm(np.diff(pts, axis=1), axis=2).sum()
        assert poly == pytest.approx(length, abs=1e-5)
        assert f.total_length_file_m == pytest.approx(poly, abs=1e-4)
        counts = "/".join(str(int((f.region == r).sum())) for r in ("dorsal", "lateral", "main"))
        assert counts == regions, f"{level} {f.name}"


def test_fibre_radial_fractions_order_and_reference_radius(passive):
    """Cross-section rule of ``LSSBase.java``: r_ref = sqrt(0.16 V_AN / (pi sum f_i^2 L_i)), 16 % fibre
    volume fraction (Shirazi-Adl et al. 1986), f_i of Schmidt et al. (2006); values measured (µm)."""
    expected_um = {"L12": 277.29, "L23": 287.70, "L34": 286.87, "L45": 298.48, "L51": 288.72}
    assert [d.level for d in passive.discs] == list(LEVELS)
    assert [RADIAL_FRACTIONS[k] for k in FIBRE_LAYERS] == sorted(RADIAL_FRACTIONS.values())   # inner to outer
    for d in passive.discs:
        s = sum(f.radial_fraction ** 2 * f.total_length_file_m for f in d.fibres)
        r_ref = np.sqrt(0.16 * d.volume_an_m3 / (np.pi * s))
        assert r_ref * 1e6 == pytest.approx(expected_um[d.level], abs=0.05)


def test_fibre_tables(passive):
    t = passive.fibre_tables
    assert sorted(t) == ["dorsal", "lateral", "main"]
    assert len(t["main"].strain) == 21 and len(t["dorsal"].strain) == 20 and len(t["lateral"].strain) == 22
    assert t["main"].stress(0.008) == pytest.approx(0.5e6)
    assert t["dorsal"].stress(0.106) == pytest.approx(75.625e6)
    assert t["lateral"].stress(0.600) == pytest.approx(156.0e6)
    # toe regions: zero stress up to 0.4 %, 3.0 %, 1.2 %
    assert t["main"].stress(0.004) == 0 and t["main"].stress(0.005) > 0
    assert t["dorsal"].stress(0.030) == 0 and t["lateral"].stress(0.012) == 0
    assert t["main"].strain[0] == -10 and t["main"].strain[-1] == 100


# ------------------------------------------------------------------------------------------------
# ligaments (*_Ligs_AS.lig, *_Ligs_MP.lig and their *_UWMat.lig)
# ------------------------------------------------------------------------------------------------
AS_SPRINGS = {"CL_R": 10, "CL_L": 10, "LF": 11, "ISL": 8, "SSL": 1, "ITL_R": 2, "ITL_L": 2}


def test_two_point_ligaments(passive):
    by_level = {}
    for l in passive.ligaments_2p:
        by_level.setdefault(l.level, []).append(l)
        assert (l.upper, l.lower) == PAIRS[l.level]
        assert l.p_upper.shape == l.p_lower.shape == (AS_SPRINGS[l.name], 3)
    assert sorted(by_level) == sorted(LEVELS)
    for lv, ls in by_level.items():
        assert [l.name for l in ls] == list(AS_SPRINGS)
        assert sum(l.n_springs for l in ls) == 44
        # point 1 on the upper vertebra: on average higher than point 2 (except the near-horizontal CL)
        lf = next(l for l in ls if l.name == "LF")
        assert np.mean(lf.p_upper[:, 2] - lf.p_lower[:, 2]) > 0
    l45 = {l.name: l for l in by_level["L45"]}
    assert (l45["CL_R"].eps_r, l45["CL_R"].eps_t, l45["CL_R"].k_N) == (0.55, 0.95, 40.0)
    assert l45["CL_R"].area_m2 == pytest.approx(36e-6)
    assert l45["SSL"].eps_r == -0.08 and l45["ITL_L"].k_N == 150.0
    l12 = {l.name: l for l in by_level["L12"]}
    assert l12["CL_R"].k_N == 55.6 and l12["ISL"].k_N == 2.88
    # spinous-process ligaments posterior (x < -30 mm)
    assert np.all(l45["SSL"].p_upper[:, 0] < -0.03) and np.all(l45["ISL"].p_upper[:, 0] < -0.02)
    # left/right are mirror images as point sets (the order around the capsule differs)
    mirrored = l45["CL_R"].p_upper * [1, -1, 1]
    assert np.linalg.norm(mirrored[:, None] - l45["CL_L"].p_upper[None], axis=2).min(axis=1).max() < 1e-5


def test_multi_point_ligaments(passive):
    assert len(passive.ligaments_mp) == 10
    for l in passive.ligaments_mp:
        d = passive.disc(l.level)
        ns = {"ALL": 9, "PLL": 5}[l.name]
        assert l.points.shape == (ns, 7, 3) and l.interior_node_index.shape == (ns, 5)
        assert (l.upper, l.lower) == (d.upper, d.lower)
        # interior points coincide (< 0.8 µm) with AN nodes of the outer ring 4 surface
        dist = np.linalg.norm(d.coords[l.interior_node_index] - l.points[:, 1:-1], axis=2)
        assert dist.max() < 1e-6
        r4 = np.unique(d.conn[d.ring == 4])
        assert np.all(np.isin(l.interior_node_index, r4))
        assert np.all(np.isin(l.interior_node_index, d.free_nodes))
        # ALL anterior, PLL posterior of the disc centre
        cx = d.coords[:, 0].mean()
        assert (l.points[:, :, 0].mean() > cx) == (l.name == "ALL")
    l23 = [l for l in passive.ligaments_mp if l.level == "L23"]
    assert [l.k_N for l in l23] == [509.25, 411.80] and l23[1].eps_r == 0.12


# ------------------------------------------------------------------------------------------------
# facets (FE/LSS_Facets/*_i.obj, RB/*_PD*_a.obj, V1.1 FE facet meshes; counts measured)
# ------------------------------------------------------------------------------------------------
FACET_OBJ = {"L12": (53, 79), "L23": (48, 71), "L34": (47, 70), "L45": (44, 65), "L51": (35, 51)}
LEGACY = {  # (level, side): nodes, wedges, attached of Lxx_FAC{L,R}_Lk.node/.elem/_RB.txt (measured)
    ("L12", "l"): (38, 24, 19), ("L12", "r"): (38, 24, 19), ("L23", "l"): (38, 24, 19), ("L23", "r"): (38, 24, 19),
    ("L34", "l"): (70, 52, 35), ("L34", "r"): (68, 50, 34), ("L45", "l"): (68, 50, 34), ("L45", "r"): (70, 52, 35),
    ("L51", "l"): (66, 48, 33), ("L51", "r"): (68, 50, 34),
}
PD_FACES = {"L2": (692, 692), "L3": (692, 692), "L4": (614, 612), "L5": (560, 560), "S1": (618, 618)}
LEFT_DIRECTION = {"L12": (-0.427, -0.904, -0.022), "L23": (-0.466, -0.884, 0.033), "L34": (-0.428, -0.896, 0.117),
                  "L45": (-0.549, -0.776, 0.310), "L51": (-0.394, -0.791, 0.468)}


def test_facets(passive):
    assert [(f.level, f.side) for f in passive.facets] == [(lv, s) for lv in LEVELS for s in "lr"]
    for f in passive.facets:
        assert (f.upper, f.lower) == PAIRS[f.level]
        s = f.surface
        assert (len(s.vertices), len(s.faces)) == FACET_OBJ[f.level]
        assert not s.watertight and not s.merged_vertices
        # file normals kept: left agree with the winding, right are opposite (measured)
        v = s.vertices[s.faces]
        geo = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        agree = np.einsum("ij,ij->i", geo, s.face_normals_file)
        assert np.all(agree > 0) if f.side == "l" else np.all(agree < 0)
        n = s.face_normals_file.sum(axis=0)
        n /= np.linalg.norm(n)
        expect = np.array(LEFT_DIRECTION[f.level]) * ([1, 1, 1] if f.side == "l" else [1, -1, 1])
        assert np.allclose(n, expect, atol=1.5e-3)
        pd = f.articular_process
        assert pd.watertight and pd.merged_vertices and not pd.inside_out
        assert len(pd.faces) == PD_FACES[f.lower][0 if f.side == "l" else 1]
        assert (pd.vertices[:, 1].mean() > 0) == (f.side == "l")      # l = +y
        nodes, wedges, att = LEGACY[(f.level, f.side)]
        assert f.legacy_fe.cell_type == "wedge6"
        assert (len(f.legacy_fe.node_ids), len(f.legacy_fe.elem_ids), len(f.legacy_attached)) == (nodes, wedges, att)
        # the original facet surface lies on the PD surface (the model's 0.5 mm gap is made by translating
        # it): measured max 0.045 mm (L1/2 r, mean 0.032 mm), all others <= 0.035 mm (docs/importers.md)
        _, dist, _ = trimesh.proximity.closest_point(pd.to_trimesh(), s.vertices)
        assert dist.max() < 0.05 * MM and dist.mean() < 0.035 * MM


def test_legacy_wed_variants(vhp_geometry):
    for side, (n, w, a) in {"l": (66, 48, 33), "r": (70, 52, 35)}.items():
        part, att = load_legacy_facet(vhp_geometry, "L45", side, "_WED")
        assert (len(part.node_ids), len(part.elem_ids), len(att)) == (n, w, a)
        assert np.all(part.volumes_m3 > 0)


# ------------------------------------------------------------------------------------------------
# rigid meshes (geometry/RB; counts and volumes measured)
# ------------------------------------------------------------------------------------------------
VERT_COUNTS = {"L1": (4026, 8052, 3823, 6774), "L2": (4350, 8700, 3936, 7034), "L3": (4631, 9262, 2956, 5240),
               "L4": (4369, 8738, 2356, 4078), "L5": (4551, 9102, 3409, 6050), "S1": (13255, 26550, 2653, 4442)}
SHRINK_CM3 = {"L1": 68.771, "L2": 73.761, "L3": 80.568, "L4": 72.609, "L5": 76.209, "S1": 244.615}


def test_vertebra_meshes(passive):
    for name, (wv, wf, bv, bf) in VERT_COUNTS.items():
        v = passive.vertebrae[name]
        assert (v.whole.n_vertices_file, len(v.whole.faces)) == (wv, wf)
        assert len(v.whole.vertices) == wv                      # shrink-wrap is closed as stored
        assert (v.body.n_vertices_file, len(v.body.faces)) == (bv, bf)
        assert v.whole.watertight and v.body.watertight and not v.whole.inside_out
        assert v.whole.volume_m3 * 1e6 == pytest.approx(SHRINK_CM3[name], abs=5e-4)
        # Euler characteristic: genus 1 (vertebral foramen) for L1-L5, genus 11 for S1 (measured)
        euler = len(v.whole.vertices) - len(v.whole.to_trimesh().edges_unique) + len(v.whole.faces)
        assert euler == (2 - 2 * 11 if name == "S1" else 0)


def test_pelvis_and_humeri(passive):
    assert len(passive.pelvis.vertices) == 13714
    b = passive.pelvis.vertices / MM
    assert np.allclose([b[:, 0].min(), b[:, 0].max(), b[:, 2].min(), b[:, 2].max()], [-76.0, 70.0, -171.6, 49.4],
                       atol=0.06)
    hl, hr = passive.humeri["l"], passive.humeri["r"]
    assert len(hl.vertices) == len(hr.vertices) == 2563
    assert hl.inside_out and not hr.inside_out                  # Humerus_l is stored inside-out
    assert hl.signed_volume_m3 < 0 < hr.signed_volume_m3
    assert hl.volume_m3 == pytest.approx(hr.volume_m3, rel=1e-6)
    assert hl.to_trimesh().volume > 0
    assert 166.1 < hl.vertices[:, 1].min() / MM < 166.3 and 486.7 < hl.vertices[:, 2].max() / MM < 486.9


def test_auxiliary_meshes_close_only_after_merging(vhp_geometry):
    for lv in LEVELS:
        for kind in ("postTriangle_100deg", "latTriangle_30deg"):
            p = vhp_geometry / "RB" / "auxGeometries" / f"{lv}_{kind}.obj"
            raw, merged = read_obj(p), read_obj(p, merge_tol=1e-9)
            assert not raw.watertight and merged.watertight
            chi = len(merged.vertices) - len(merged.to_trimesh().edges_unique) + len(merged.faces)
            assert chi == 2
            # containment by winding number agrees with trimesh's ray test away from the surface
            rng = np.random.default_rng(0)
            lo, hi = merged.vertices.min(0), merged.vertices.max(0)
            pts = lo + rng.random((100, 3)) * (hi - lo)
            wn = merged.winding_number(pts)
            clear = np.abs(wn - 0.5) > 0.1
            inside = merged.contains(pts)[clear]
            # the comparison must see points on both sides (measured: 19-51 of 100 inside, none ambiguous)
            assert clear.sum() >= 95 and 10 <= inside.sum() <= clear.sum() - 10
            assert np.array_equal(merged.contains(pts)[clear], merged.to_trimesh().contains(pts)[clear])


# ------------------------------------------------------------------------------------------------
# inventory (preprocessing/acquisition/inventory.py)
# ------------------------------------------------------------------------------------------------
def test_inventory(passive, vhp_geometry, christophy_geometry, reference_skeleton, tmp_path):
    import json

    from preprocessing.acquisition.inventory import build_inventory, write_inventory

    inv = build_inventory(vhp_geometry, christophy_geometry, passive=passive, reference_bodies=reference_skeleton)
    t = inv["totals"]
    assert (t["disc_nodes"], t["disc_free_nodes"], t["hex8"], t["hex8_an"], t["hex8_np"]) == (10619, 7585, 8460,
                                                                                              4896, 3564)
    assert (t["fibre_strands"], t["two_point_springs"], t["multi_point_strands"], t["facet_surfaces"]) == (2040, 220,
                                                                                                           70, 10)
    assert inv["discs"]["L51"]["fibres"]["R1I"]["lateral"] == 48
    assert inv["ligaments"]["L34"]["two_point"]["LF"]["springs"] == 11
    m = inv["muscles"]
    assert m["status"] == "ok", m.get("reason")                 # the Christophy file was given
    assert m["fascicles"] == 238 and m["by_side"] == {"R": 119, "L": 119}
    assert sum(c["R"] + c["L"] for c in m["by_group"].values()) == 238 and m["path_points"] == 644
    js, md = write_inventory(inv, tmp_path / "inventory.json", tmp_path / "inventory.md")
    assert json.loads(js.read_text())["totals"] == t
    text = md.read_text()
    assert "| L45 | L4/L5 | 2149 | 1535 |" in text and "Humerus_l" in text


# ------------------------------------------------------------------------------------------------
# node sets and interfaces of the raw files (one id space per level; counts measured)
# ------------------------------------------------------------------------------------------------
NODE_SETS = {"L12": (280, 143), "L23": (280, 139), "L34": (280, 139), "L45": (281, 147), "L51": (308, 133)}


@pytest.mark.parametrize("level", LEVELS)
def test_node_sets_and_interfaces(vhp_geometry, level):
    from preprocessing.passive.fe_io import read_node_file, read_node_set

    d = vhp_geometry / "FE" / "LSS_20200529"
    npa_n, npo_n = NODE_SETS[level]
    per = 308 if level == "L51" else 280
    nodes = {k: read_node_file(d / f"{level}_{k}.node") for k in ["NP", "AN_R1", "AN_R2", "AN_R3", "AN_R4"]}
    xyz = {k: dict(zip(v.ids.tolist(), map(tuple, v.coords))) for k, v in nodes.items()}
    sets = {s: read_node_set(d / f"{level}_NP{s}.txt", nodes["NP"]) for s in "AOU"}
    assert (len(sets["A"]), len(sets["O"]), len(sets["U"])) == (npa_n, npo_n, npo_n)
    assert len(np.setdiff1d(sets["A"], np.union1d(sets["O"], sets["U"]))) == per * 5 // 7
    for k in range(1, 5):
        ring = nodes[f"AN_R{k}"]
        counts = [len(read_node_set(d / f"{level}_AN_R{k}{s}.txt", ring)) for s in "AIOU"]
        assert counts == [per, per, per * 2 // 7, per * 2 // 7]
    # R1I coincides with NPA (by coordinates), R(k+1)I with RkA
    def pts(name, s, owner):
        return np.array([xyz[owner][i] for i in read_node_set(d / f"{level}_{name}{s}.txt")])
    npa_on_r1 = np.array([xyz["NP"][i] for i in sets["A"] if i in xyz["AN_R1"]])
    assert np.allclose(np.sort(pts("AN_R1", "I", "AN_R1"), axis=0), np.sort(npa_on_r1, axis=0))
    for k in range(1, 4):
        assert np.allclose(np.sort(pts(f"AN_R{k}", "A", f"AN_R{k}"), axis=0),
                           np.sort(pts(f"AN_R{k + 1}", "I", f"AN_R{k + 1}"), axis=0))
    # shared ids: NP-R1 and Rk-R(k+1) share `per` nodes, no other pair shares any
    names = list(nodes)
    for i in range(5):
        for j in range(i + 1, 5):
            n = len(np.intersect1d(nodes[names[i]].ids, nodes[names[j]].ids))
            assert n == (per if j == i + 1 else 0), (names[i], names[j])


@pytest.mark.parametrize("level", LEVELS)
def test_fibres_criss_cross(passive, level):
    """Each layer holds equal numbers of fibres of opposite helical sense (measured: 40+40, L5/S1 44+44)."""
    d = passive.disc(level)
    assert len(d.fibres) == 5
    c = d.coords[d.np_nodes].mean(axis=0)
    for f in d.fibres:
        p = d.coords[f.node_index] - c
        theta = np.arctan2(p[..., 1], p[..., 0])
        dtheta = np.angle(np.exp(1j * (theta[:, -1] - theta[:, 0])))
        assert int((dtheta > 0).sum()) == int((dtheta < 0).sum()) == f.n_fibres // 2
