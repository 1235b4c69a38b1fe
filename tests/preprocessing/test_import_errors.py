"""Bad input raises LSSInputError naming the file, the line (or element/node id) and what was expected.

Small broken files are written to ``tmp_path``; assembly-level defects use a copy of the real geometry
folder made of symlinks in which single files are replaced.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from preprocessing.core.errors import LSSInputError
from preprocessing.passive.fe_io import read_elem_file, read_fe_part, read_fibre_file, read_node_file, read_node_set
from preprocessing.passive.fibre_tables import read_stress_strain_table
from preprocessing.passive.ligament_io import load_two_point_ligaments, read_as_lig, read_mp_lig, read_uwmat
from preprocessing.core.meshes import read_obj
from preprocessing.passive.passive_model import check_vertebra, load_disc, load_facet, load_mp_ligaments

FE = Path("FE") / "LSS_20200529"


def _write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def _raises(fn, *args, file: str, where: str, expected: str | None = None, **kw) -> LSSInputError:
    with pytest.raises(LSSInputError) as ei:
        fn(*args, **kw)
    msg = str(ei.value)
    assert file in msg, msg
    assert re.search(where, msg), msg
    if expected is not None:
        assert "expected" in msg and re.search(expected, msg), msg
    return ei.value


# ------------------------------------------------------------------------------------------------
# OBJ
# ------------------------------------------------------------------------------------------------
TETRA = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"


def test_obj_crlf_and_normals_ok(tmp_path):
    text = "# c\r\nmtllib x.mtl\r\no K\r\nv 0 0 0\r\nv 1 0 0\r\nv 0 1 0\r\nv 0 0 1\r\nvn 0 0 -1\r\nvn 0 -1 0\r\n" \
           "vn -1 0 0\r\nvn 1 1 1\r\nf 1//1 3//1 2//1\r\nf 1//2 2//2 4//2\r\nf 1//3 4//3 3//3\r\nf 2//4 3//4 4//4\r\n"
    m = read_obj(_write(tmp_path / "t.obj", text))
    assert m.watertight and not m.inside_out and m.signed_volume_m3 == pytest.approx(1 / 6)
    assert np.allclose(m.face_normals_file[3], np.ones(3) / np.sqrt(3))
    assert m.contains(np.array([[0.1, 0.1, 0.1], [1, 1, 1]])).tolist() == [True, False]


def test_obj_inside_out_detected(tmp_path):
    flipped = TETRA.replace("f 1 3 2", "f 1 2 3").replace("f 1 2 4", "f 1 4 2").replace(
        "f 1 4 3", "f 1 3 4").replace("f 2 3 4", "f 2 4 3")
    m = read_obj(_write(tmp_path / "inv.obj", flipped))
    assert m.inside_out and m.signed_volume_m3 < 0 and m.to_trimesh().volume > 0


@pytest.mark.parametrize("bad, line, expected", [
    ("l 1 2\n", 9, "one of"),                      # unknown keyword
    ("v 0 0 x\n", 9, "numbers"),                    # non-numeric
    ("v 0 0\n", 9, "3..6 numbers"),                 # wrong column count
    ("f 1 2 9\n", 9, r"1\.\.4"),                    # index out of range
    ("f 1 2 3 4\n", 9, "triangles"),                # quad
    ("f 1/ 2 3//q\n", 9, "integer OBJ index"),      # malformed corner
])
def test_obj_errors(tmp_path, bad, line, expected):
    p = _write(tmp_path / "bad.obj", TETRA + bad)
    _raises(read_obj, p, file="bad.obj", where=f"line {line}", expected=expected)


def test_obj_degenerate_face(tmp_path):
    p = _write(tmp_path / "deg.obj", TETRA + "v 0 0 0\nf 1 2 5\n")
    _raises(read_obj, p, file="deg.obj", where="face 5", expected="three distinct corners")
    # with merging the face collapses and is dropped (and counted)
    assert read_obj(p, merge_tol=1e-9).n_faces_dropped == 1


# ------------------------------------------------------------------------------------------------
# .node / .elem
# ------------------------------------------------------------------------------------------------
HEX_NODES = "".join(f"{i + 11} \t {x} \t {y} \t {z}\n" for i, (x, y, z) in enumerate(
    [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]))
HEX_ELEM = "11 12 13 14 15 16 17 18  1 1 1 1 0  7\n"


def _hex(tmp_path, elem=HEX_ELEM, nodes=HEX_NODES):
    return _write(tmp_path / "p.node", nodes), _write(tmp_path / "p.elem", elem)


def test_fe_part_ok(tmp_path):
    part = read_fe_part(*_hex(tmp_path))
    assert part.cell_type == "hex8" and part.volume_m3 == pytest.approx(1.0)
    assert part.elem_ids.tolist() == [7] and part.node_ids.tolist() == list(range(11, 19))


def test_wedge_padding(tmp_path):
    nodes = "".join(f"{i + 1} {x} {y} {z}\n" for i, (x, y, z) in enumerate(
        [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (0, 1, 1)]))
    part = read_fe_part(_write(tmp_path / "w.node", nodes), _write(tmp_path / "w.elem", "1 2 3 4 5 6 0 0 1 1 1 1 0 3\n"))
    assert part.cell_type == "wedge6" and part.volume_m3 == pytest.approx(0.5)


@pytest.mark.parametrize("nodes, line, expected", [
    (HEX_NODES + "19 0.5 0.5\n", 9, "4 columns"),
    (HEX_NODES + "19 0.5 abc 0.5\n", 9, "coordinates"),
    (HEX_NODES + "12 0.5 0.5 0.5\n", 9, "unique node ids"),
    (HEX_NODES + "1.5 0.5 0.5 0.5\n", 9, "integer node id"),
    (HEX_NODES + "-3 0.5 0.5 0.5\n", 9, "positive"),
])
def test_node_file_errors(tmp_path, nodes, line, expected):
    _raises(read_node_file, _write(tmp_path / "b.node", nodes), file="b.node", where=f"line {line}", expected=expected)


@pytest.mark.parametrize("elem, where, expected", [
    (HEX_ELEM + "11 12 13 14 15 16 17 18  1 1 1 1  8\n", "line 2", "14 integer columns"),
    (HEX_ELEM + "11 12 13 14 15 16 17 18  1 1 1 1 0 8 9\n", "line 2", "14 integer columns"),
    (HEX_ELEM + "11 12 13 14 15 16 17 x  1 1 1 1 0  8\n", "line 2", "integer"),
    (HEX_ELEM + "11 12 13 14 15 16 17 17  1 1 1 1 0  8\n", "line 2, element 8", "8 \\(hex8\\) or 6"),
    (HEX_ELEM + "11 12 13 14 15 16 17 18  1 1 1 1 0  7\n", "line 2", "unique element ids"),
    (HEX_ELEM + "11 12 13 14 15 16 0 0  1 1 1 1 0  8\n", "line 2, element 8", "only hex8"),
])
def test_elem_file_errors(tmp_path, elem, where, expected):
    _raises(read_elem_file, _write(tmp_path / "b.elem", elem), file="b.elem", where=where, expected=expected)


def test_dangling_node_in_element(tmp_path):
    _raises(read_fe_part, *_hex(tmp_path, HEX_ELEM + "11 12 13 14 15 16 17 99  1 1 1 1 0  8\n"),
            file="p.elem", where="line 2, element 8: node id 99 not in p.node")


def test_inverted_element(tmp_path):
    # top and bottom faces swapped: consistently inverted, volume -1
    _raises(read_fe_part, *_hex(tmp_path, HEX_ELEM + "15 16 17 18 11 12 13 14  1 1 1 1 0  8\n"),
            file="p.elem", where=r"line 2, element 8: hex8 element is inverted.*volume -1e\+09 mm\^3",
            expected="positive Jacobian")


def test_degenerate_element(tmp_path):
    # node 17 moved onto the bottom plane: zero Jacobian at a corner
    nodes = HEX_NODES.replace("17 \t 1 \t 1 \t 1", "17 \t 1 \t 1 \t 0")
    _raises(read_fe_part, *_hex(tmp_path, HEX_ELEM, nodes), file="p.elem", where="line 1, element 7",
            expected="positive Jacobian")


def test_node_set_errors(tmp_path):
    nodes = read_node_file(_write(tmp_path / "p.node", HEX_NODES))
    _raises(read_node_set, _write(tmp_path / "s.txt", "11\n12\n99\n"), nodes, file="s.txt",
            where="line 3: node id 99 not in p.node")
    _raises(read_node_set, _write(tmp_path / "t.txt", "11\n1x\n"), file="t.txt", where="line 2", expected="integer")
    _raises(read_node_set, _write(tmp_path / "u.txt", "11\n12 11\n"), file="u.txt", where="line 2",
            expected="unique")


# ------------------------------------------------------------------------------------------------
# .fiber
# ------------------------------------------------------------------------------------------------
FIB = "2 \n11\t12\t13\t14\t15\t16\t17\t\n18\t17\t16\t15\t14\t13\t12\t\nend \n3.5"


def test_fibre_ok(tmp_path):
    ff = read_fibre_file(_write(tmp_path / "f.fiber", FIB))
    assert ff.strand_ids.shape == (2, 7) and ff.total_length_m == 3.5


@pytest.mark.parametrize("text, where, expected", [
    (FIB.replace("2 \n", "3 \n", 1), "line 4", "3 fibre lines"),
    (FIB.replace("end \n", ""), "f.fiber", "'end'"),
    (FIB.replace("\t17\t\n18", "\t\n18"), "line 2", "7 node ids"),
    (FIB.replace("3.5", "3.5 m"), "line 5", "one number"),
    (FIB.replace("3.5", "abc"), "line 5", "summed fibre length"),
    (FIB.replace("2 \n", "two \n", 1), "line 1", "number of fibres"),
])
def test_fibre_errors(tmp_path, text, where, expected):
    _raises(read_fibre_file, _write(tmp_path / "f.fiber", text), file="f.fiber", where=where, expected=expected)


def test_fibre_dangling_node(tmp_path):
    nodes = read_node_file(_write(tmp_path / "p.node", HEX_NODES))
    _raises(read_fibre_file, _write(tmp_path / "f.fiber", FIB.replace("18\t17", "99\t17")), nodes,
            file="f.fiber", where="line 3: node id 99 not in p.node")


# ------------------------------------------------------------------------------------------------
# ligaments
# ------------------------------------------------------------------------------------------------
AS = "2\nL12_SSL, 1, 0.03\n-0.04, 0, 0.17, -0.045, 0, 0.15\nL12_ITL_R, 2, 0.1\n" \
     "0, -0.03, 0.17, 0, -0.03, 0.15\n0, -0.031, 0.17, 0, -0.031, 0.15\n"
UW = "2\nL45_SSL, -0.08, 0.2, 35.84, 30\nL45_ITL_R, 0.02, 0.1, 150, 12"
MP = "1\nL12_ALL, 2, 3\n0,0,0,\t0,0,1,\t0,0,2\n1,0,0,\t1,0,1,\t1,0,2\n"


def test_ligament_ok(tmp_path):
    g = read_as_lig(_write(tmp_path / "L12_Ligs_AS.lig", AS))
    assert [x.name for x in g] == ["SSL", "ITL_R"] and g[1].p_lower.shape == (2, 3)
    m = read_uwmat(_write(tmp_path / "L12_Ligs_AS_UWMat.lig", UW))
    assert m[0].k_N == 35.84 and m[0].area_m2 == pytest.approx(30e-6)
    assert read_mp_lig(_write(tmp_path / "L12_Ligs_MP.lig", MP))[0].points.shape == (2, 3, 3)


@pytest.mark.parametrize("text, where, expected", [
    (AS.replace("L12_ITL_R, 2", "L12_ITL_R, 3"), "line 4", "3 lines as its header says"),
    (AS.replace("L12_SSL, 1", "L12_SSL, 2"), "line 4", "2 data lines for L12_SSL"),
    (AS.replace("2\n", "3\n", 1), "line 6", "3 ligaments"),
    (AS.replace("2\n", "1\n", 1), "line 4", "1 ligaments"),
    (AS.replace("-0.045, 0,", "-0.045,"), "line 3", "6 coordinates"),
    (AS.replace("0.17, -0.045", "0.17, -O.045"), "line 3", "coordinates in m"),
    (AS.replace("L12_SSL", "L12_XYZ"), "line 2", "one of CL_R"),
    (AS.replace("L12_SSL", "L23_SSL"), "line 2", "prefix L12_"),
    (AS.replace("L12_SSL, 1, 0.03", "L12_SSL, 1"), "line 2", "3 fields|'name, nSprings"),
])
def test_as_lig_errors(tmp_path, text, where, expected):
    _raises(read_as_lig, _write(tmp_path / "L12_Ligs_AS.lig", text), file="L12_Ligs_AS.lig", where=where,
            expected=expected)


@pytest.mark.parametrize("text, where, expected", [
    (UW.replace("2\n", "3\n", 1), "line 3", "3 material lines"),
    (UW.replace("35.84", "3S.84"), "line 2", "numbers eps_r"),
    (UW.replace(", 30\n", "\n"), "line 2", "5 fields"),
    (UW.replace("0.2,", "-0.2,"), "line 2: eps_t = -0.2", "> 0"),
])
def test_uwmat_errors(tmp_path, text, where, expected):
    _raises(read_uwmat, _write(tmp_path / "M_UWMat.lig", text), file="M_UWMat.lig", where=where, expected=expected)


def test_uwmat_count_and_order_vs_geometry(tmp_path):
    _write(tmp_path / "L12_Ligs_AS.lig", AS)
    _write(tmp_path / "L12_Ligs_AS_UWMat.lig", "1\nL45_SSL, -0.08, 0.2, 35.84, 30\n")
    _raises(load_two_point_ligaments, tmp_path, "L12", file="L12_Ligs_AS_UWMat.lig", where="line 1",
            expected="2 materials")
    swapped = "2\nL45_ITL_R, 0.02, 0.1, 150, 12\nL45_SSL, -0.08, 0.2, 35.84, 30\n"
    _write(tmp_path / "L12_Ligs_AS_UWMat.lig", swapped)
    _raises(load_two_point_ligaments, tmp_path, "L12", file="L12_Ligs_AS_UWMat.lig", where="line 2",
            expected="matched by position")


def test_mp_lig_errors(tmp_path):
    _raises(read_mp_lig, _write(tmp_path / "L12_Ligs_MP.lig", MP.replace("1,0,1,\t", "")),
            file="L12_Ligs_MP.lig", where="line 4", expected="9 coordinates")
    _raises(read_mp_lig, _write(tmp_path / "L12_Ligs_MP.lig", MP.replace("L12_ALL", "L12_TLL")),
            file="L12_Ligs_MP.lig", where="line 2", expected="ALL, PLL")


# ------------------------------------------------------------------------------------------------
# stress-strain tables
# ------------------------------------------------------------------------------------------------
def test_table_errors(tmp_path):
    _raises(read_stress_strain_table, _write(tmp_path / "t.txt", "0,0\n0.1,5\n0.05,6\n"), file="t.txt",
            where="line 3", expected="strictly increasing")
    _raises(read_stress_strain_table, _write(tmp_path / "t.txt", "0,0\n0.1;5\n"), file="t.txt", where="line 2",
            expected="'strain,stress'")
    _raises(read_stress_strain_table, _write(tmp_path / "t.txt", "0,0\n0.1,x\n"), file="t.txt", where="line 2")


# ------------------------------------------------------------------------------------------------
# assembly-level defects on a symlinked copy of the real geometry
# ------------------------------------------------------------------------------------------------
@pytest.fixture()
def geo(vhp_geometry, tmp_path):
    root = tmp_path / "geometry"
    for src in vhp_geometry.rglob("*"):
        if src.is_file():
            dst = root / src.relative_to(vhp_geometry)
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.symlink_to(src)
    return root


def _edit(root: Path, rel: str, fn) -> Path:
    p = root / rel
    text = p.resolve().read_text()
    p.unlink()
    p.write_text(fn(text))
    return p


def _line_of(path: Path, token: str) -> int:
    for i, t in enumerate(path.read_text().splitlines(), 1):
        if t.split() and t.split()[0] == token:
            return i
    raise AssertionError(token)


def test_disc_shared_node_moved(geo):
    p = _edit(geo, str(FE / "L12_AN_R1.node"),
              lambda t: t.replace("   631 \t -0.00048471", "   631 \t -0.00058471", 1))
    _raises(load_disc, geo, "L12", file="L12_AN_R1.node", where="node 631: node id 631 is also in L12_NP.node",
            expected="identical coordinates")


def test_disc_inverted_element_named(geo):
    def flip(t):
        lines = t.splitlines(keepends=True)
        v = lines[4].split()
        lines[4] = "\t".join(v[4:8] + v[0:4] + v[8:]) + "\n"
        return "".join(lines)
    _edit(geo, str(FE / "L12_AN_R3.elem"), flip)
    _raises(load_disc, geo, "L12", file="L12_AN_R3.elem", where="line 5, element 245", expected="positive Jacobian")


def test_disc_node_set_dangling(geo):
    _edit(geo, str(FE / "L23_AN_R2O.txt"), lambda t: t + "99999\n")
    _raises(load_disc, geo, "L23", file="L23_AN_R2O.txt", where="node id 99999 not in L23_AN_R2.node")


def test_disc_tie_node_not_shared(geo):
    # an interior NP node (not on the AN_R1 interface, not on the top/bottom faces) added to NPA
    d = geo / FE
    inner = np.setdiff1d(read_node_file(d / "L12_NP.node").ids, read_node_file(d / "L12_AN_R1.node").ids)
    inner = np.setdiff1d(inner, np.union1d(read_node_set(d / "L12_NPO.txt"), read_node_set(d / "L12_NPU.txt")))
    nid = int(inner[0])
    _edit(geo, str(FE / "L12_NPA.txt"), lambda t: t.rstrip() + f"\n{nid}\n")
    _raises(load_disc, geo, "L12", file="L12_NPA.txt", where=f"node {nid}", expected="shared")


def test_fibre_end_not_on_rim(geo):
    p = _edit(geo, str(FE / "L34_AN_R2A.fiber"), lambda t: t.replace("\n", "\n", 1))
    lines = p.read_text().splitlines()
    ids = lines[1].split()
    # put fibre 1's last node into the middle of the strand: the last node is then not on the bottom rim
    ids[-1], ids[3] = ids[3], ids[-1]
    lines[1] = "\t".join(ids)
    p.write_text("\n".join(lines))
    _raises(load_disc, geo, "L34", file="L34_AN_R2A.fiber", where="line 2", expected="bottom rim")


def test_fibre_length_mismatch(geo):
    _edit(geo, str(FE / "L45_AN_R4A.fiber"), lambda t: "\n".join(t.rstrip().splitlines()[:-1] + ["2.0455"]))
    _raises(load_disc, geo, "L45", file="L45_AN_R4A.fiber", where="line 83", expected="agreement within")


def test_aux_mesh_open(geo):
    def drop_first_face(t):
        lines = t.splitlines()
        k = next(i for i, x in enumerate(lines) if x.startswith("f "))
        return "\n".join(lines[:k] + lines[k + 1:])
    _edit(geo, "RB/auxGeometries/L51_latTriangle_30deg.obj", drop_first_face)
    _raises(load_disc, geo, "L51", file="L51_latTriangle_30deg.obj", where="not closed", expected="watertight")


def test_mp_point_far_from_an(geo, vhp_geometry):
    def move(t):
        lines = t.splitlines()
        lines[3] = lines[3].replace("0.", "0.0", 1)     # strand 2, first coordinate shrunk tenfold
        return "\n".join(lines)
    _edit(geo, "L12_Ligs_MP.lig", move)
    disc = load_disc(vhp_geometry, "L12")
    # only the interior points matter; the first point of strand 2 moved: no error
    load_mp_ligaments(geo, disc)

    def move_mid(t):
        lines = t.splitlines()
        parts = lines[3].split("\t")
        parts[2] = parts[2].replace("0.", "0.0", 1)
        lines[3] = "\t".join(parts)
        return "\n".join(lines)
    _edit(geo, "L12_Ligs_MP.lig", move_mid)
    _raises(load_mp_ligaments, geo, disc, file="L12_Ligs_MP.lig", where="line 4.*strand 2 point 3",
            expected="within 1 mm")


def test_facet_missing_file(geo):
    (geo / FE / "L23_FACR_L2_RB.txt").unlink()
    _raises(load_facet, geo, "L23", "r", file="L23_FACR_L2_RB.txt", where="file not found")


def test_unknown_names(vhp_geometry):
    _raises(load_disc, vhp_geometry, "L56", file="", where="unknown disc level 'L56'", expected="L12")
    _raises(check_vertebra, "T12", file="", where="unknown body name 'T12'", expected="L1")
    _raises(load_facet, vhp_geometry, "L12", "x", file="", where="unknown facet side")


# ------------------------------------------------------------------------------------------------
# the vectorised OBJ path and the checked parser agree; irregular files go to the checked parser
# ------------------------------------------------------------------------------------------------
def test_obj_fast_path_agrees_with_checked_parser(vhp_geometry):
    from preprocessing.core import meshes
    from preprocessing.core.errors import read_lines

    for rel in ("RB/L4_PDr_a.obj", "FE/LSS_Facets/L12FacL1r_i.obj", "RB/Humerus_l.obj"):
        p = vhp_geometry / rel
        fast = meshes._parse_obj_fast(meshes._raw_lines(p))
        slow = meshes._parse_obj_checked(p, read_lines(p))
        assert fast is not None and len(fast) == len(slow) == 5
        for a, b in zip(fast, slow, strict=True):
            assert np.array_equal(a, b)


@pytest.mark.parametrize("text", [
    TETRA.replace("f 1 3 2", "f -4 -2 -3"),                  # relative indices
    TETRA.replace("v 0 0 1", "v 0 0 1 1.0"),                 # homogeneous w
    TETRA.replace("f 1 3 2", "  f 1 3 2"),                   # leading blanks
    "vt 0 0\n" + TETRA.replace("f 1 3 2", "f 1/1 3/1 2/1"),  # mixed corner styles
])
def test_obj_irregular_but_valid(tmp_path, text):
    from preprocessing.core import meshes

    p = _write(tmp_path / "irr.obj", text)
    assert meshes._parse_obj_fast(meshes._raw_lines(p)) is None
    m = read_obj(p)
    assert m.watertight and m.signed_volume_m3 == pytest.approx(1 / 6)


def test_obj_face_before_its_vertex(tmp_path):
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\nv 0 0 1\nf 1 3 2\nf 1 4 3\nf 2 3 4\n"
    _raises(read_obj, _write(tmp_path / "ord.obj", text), file="ord.obj", where="line 4", expected=r"1\.\.3")


def test_disc_coincident_nodes_with_different_ids(geo):
    # renumber one R1/R2 interface node in the R2 files only: the by-id merge would leave a crack
    d = geo / FE
    shared = np.intersect1d(read_node_file(d / "L12_AN_R1.node").ids, read_node_file(d / "L12_AN_R2.node").ids)
    rows = np.union1d(read_node_set(d / "L12_AN_R2O.txt"), read_node_set(d / "L12_AN_R2U.txt"))
    nid = int(np.setdiff1d(shared, rows)[0])

    def renumber(t):
        return "\n".join(" ".join("99999" if tok == str(nid) else tok for tok in ln.split()) for ln in t.splitlines())
    _edit(geo, str(FE / "L12_AN_R2.node"), renumber)
    _edit(geo, str(FE / "L12_AN_R2.elem"), renumber)
    _raises(load_disc, geo, "L12", file="LSS_20200529", where=f"node 99999: nodes {nid} and 99999 of L12 coincide",
            expected="same id")


def test_obj_polygons_fan_triangulated_on_request(tmp_path):
    cube_v = "".join(f"v {x} {y} {z}\n" for x in (0, 1) for y in (0, 1) for z in (0, 1))
    quads = "f 1 3 7 5\nf 2 6 8 4\nf 1 5 6 2\nf 3 4 8 7\nf 1 2 4 3\nf 5 7 8 6\n"
    p = _write(tmp_path / "cube.obj", cube_v + quads)
    _raises(read_obj, p, file="cube.obj", where="line 9: face with 4 corners", expected="triangles")
    m = read_obj(p, allow_polygons=True)
    assert len(m.faces) == 12 and m.n_polygons_triangulated == 6
    assert m.watertight and abs(m.signed_volume_m3) == pytest.approx(1.0)


def test_christophy_meshes_readable(christophy_geometry):
    """The project reader also reads the reference (Christophy) meshes: tab separated, sacrum with quads."""
    objs = sorted(christophy_geometry.glob("*.obj"))
    assert len(objs) == 24
    for p in objs:
        m = read_obj(p, merge_tol=1e-9, allow_polygons=True)
        assert len(m.faces) > 0 and np.all(np.isfinite(m.vertices))
    sac = read_obj(christophy_geometry / "sacrum.obj", allow_polygons=True)
    assert sac.n_polygons_triangulated == 180 and len(sac.faces) == 20 + 2 * 180
