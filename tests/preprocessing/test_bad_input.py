"""Damaged copies of the real input files: every reader stops with LSSInputError naming file and line.

For every input kind (one small real file per kind, copied into ``tmp_path``) and every damage class
(cut inside the last value, non-numeric token, wrong field count, empty file, binary garbage, a file
in UTF-16 or Latin-1 instead of UTF-8, duplicated id, dangling id, NaN, inf, 1e300, out-of-range
value) the reader must raise :class:`LSSInputError` whose message names the file and the line (or the
element/marker/key). A UTF-8 byte-order mark and CRLF line ends are accepted and give results identical
to the original file. Documented acceptances (a NaN sample of a C3D recording is a gap and is filled;
an OBJ file without a final newline is read with a warning) are asserted as such.
"""
from __future__ import annotations

import csv
import io
import logging
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import ezc3d
import numpy as np
import pytest

from preprocessing.core.errors import LSSInputError
from preprocessing.core.meshes import read_obj
from preprocessing.core.tables import Column, TableSchema, iter_rows, read_table
from preprocessing.mocap import c3d_io, synthetic
from preprocessing.mocap.markers import MARKER_NAMES
from preprocessing.muscles.christophy import read_christophy_muscles
from preprocessing.muscles.reference_skeleton import load_reference_bodies
from preprocessing.passive.fe_io import read_fe_part, read_fibre_file, read_node_file, read_node_set
from preprocessing.passive.fibre_tables import read_stress_strain_table
from preprocessing.passive.ligament_io import read_as_lig, read_mp_lig, read_uwmat
from preprocessing.registration.landmarks import read_user_landmarks

FE = Path("FE") / "LSS_20200529"
#: the project data tables (passed to the readers; the packages never locate them)
DATA = Path(__file__).resolve().parents[2] / "data"
BOM = b"\xef\xbb\xbf"
#: deterministic binary garbage with NUL bytes (what a mis-copied binary file looks like)
GARBAGE = bytes((i * 37 + 11) % 256 for i in range(600))

#: A user landmark override for L3 in the documented format (``data/landmarks/README.md``; no override
#: files are shipped, so this one is written here; values are the order of magnitude of VHP L3 landmarks).
LANDMARKS_L3 = ("name,x_m,y_m,z_m\n"
                "SP_tip,-0.061532,0.000000,0.081204\n"
                "L3_vertebral_body_centre,0.004511,0.000000,0.089870\n"
                "TP_L,-0.021890,0.041230,0.094410\n"
                "TP_R,-0.022310,-0.040870,0.094020\n")


# ------------------------------------------------------------------------------------------------
# text mutations (line numbers 1-based, as in the error messages)
# ------------------------------------------------------------------------------------------------
_TOKEN = re.compile(r"[^\s,]+")


def _lines(text: str) -> list[str]:
    return text.split("\n")


def set_token(text: str, line: int, k: int, new: str) -> str:
    """Replace the k-th comma/blank separated token of ``line``."""
    L = _lines(text)
    m = list(_TOKEN.finditer(L[line - 1]))[k]
    s = L[line - 1]
    L[line - 1] = s[:m.start()] + new + s[m.end():]
    return "\n".join(L)


def drop_last_token(text: str, line: int) -> str:
    L = _lines(text)
    m = list(_TOKEN.finditer(L[line - 1]))[-1]
    L[line - 1] = L[line - 1][:m.start()].rstrip(" ,\t")
    return "\n".join(L)


def cut_last_value(text: str, keep: int | None = None) -> tuple[str, int]:
    """Cut the file inside its last number (no final newline); returns (text, line of the cut)."""
    t = text.rstrip()
    m = list(_TOKEN.finditer(t))[-1]
    tok = m.group()
    n = keep if keep is not None else max(1, len(tok) // 2)
    return t[:m.start() + n], t.count("\n") + 1


def append_line(text: str, line: int) -> tuple[str, int]:
    """Append a copy of ``line`` at the end; returns (text, number of the new line)."""
    L = _lines(text.rstrip("\n"))
    L.append(L[line - 1])
    return "\n".join(L) + "\n", len(L)


def csv_set(text: str, line: int, column: str, value: str) -> str:
    rows = list(csv.reader(io.StringIO(text)))
    j = rows[0].index(column)
    rows[line - 1][j] = value
    out = io.StringIO()
    csv.writer(out, lineterminator="\n").writerows(rows)
    return out.getvalue()


# ------------------------------------------------------------------------------------------------
# input kinds
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Kind:
    name: str
    file: str                                   # file name used for the damaged copy
    source: Callable[[dict], bytes]             # the real file's bytes
    load: Callable[[Path, dict], object]        # read a (damaged) copy; returns a comparable fingerprint


def _fp(*arrays) -> tuple:
    return tuple(np.asarray(a) if not isinstance(a, (str, tuple)) else a for a in arrays)


def _src(rel: str) -> Callable[[dict], bytes]:
    return lambda env: (env["vhp"] / rel).read_bytes()


def _christophy_head(env: dict) -> bytes:
    """The first three muscle blocks of ChristophyMuscle.txt (byte-exact prefix of the real file)."""
    raw = (env["christophy"] / "ChristophyMuscle.txt").read_bytes()
    end = 0
    for _ in range(3):
        end = raw.index(b"endmuscle", end) + len(b"endmuscle\n")
    return raw[:end]


def _load_node(p, env):
    t = read_node_file(p)
    return _fp(t.ids, t.coords)


def _load_elem(p, env):
    part = read_fe_part(env["vhp"] / FE / "L12_FACL_L1.node", p)
    return _fp(part.elem_ids, part.conn, part.cell_type)


def _load_nodeset(p, env):
    return _fp(read_node_set(p, read_node_file(env["vhp"] / FE / "L12_FACL_L1.node")))


def _load_fiber(p, env):
    f = read_fibre_file(p, read_node_file(env["vhp"] / FE / "L12_AN_R1.node"))
    return _fp(f.strand_ids, f.total_length_m)


def _load_as(p, env):
    g = read_as_lig(p, "L45")
    return tuple((x.name, x.p_upper, x.p_lower, x.length_sum_m) for x in g)


def _load_mp(p, env):
    return tuple((x.name, x.points) for x in read_mp_lig(p, "L45"))


def _load_uw(p, env):
    return tuple((m.name, m.eps_r, m.eps_t, m.k_N, m.area_m2) for m in read_uwmat(p))


def _load_fibre_table(p, env):
    t = read_stress_strain_table(p, "main")
    return _fp(t.strain, t.stress_pa)


def _load_obj(p, env):
    m = read_obj(p)
    return _fp(m.vertices, m.faces, m.face_normals_file)


def _load_christophy(p, env):
    ms = read_christophy_muscles(p, None, correct_sides=False)
    return tuple((f.name, f.max_force_N, f.optimal_fibre_length_m, f.tendon_slack_length_m, f.positions_m)
                 for f in ms.fascicles)


def _load_bodies(p, env):
    sk = load_reference_bodies(p)
    return tuple((b.segment, b.translation_m, b.mesh_scale, b.mass_kg, b.com_m, b.inertia_diag_kg_m2, b.meshes)
                 for b in sk.bodies)


def _load_sidecar(p, env):
    return tuple((s.subject, s.age_years, s.height_m, s.mass_kg, s.synthetic) for s in c3d_io.read_sidecar(p))


def _load_landmarks(p, env):
    return tuple(sorted((k, tuple(v)) for k, v in read_user_landmarks(p, "L3").items()))


KINDS = {k.name: k for k in [
    Kind("node", "L12_FACL_L1.node", _src(str(FE / "L12_FACL_L1.node")), _load_node),
    Kind("elem", "L12_FACL_L1.elem", _src(str(FE / "L12_FACL_L1.elem")), _load_elem),
    Kind("nodeset", "L12_FACL_L1_RB.txt", _src(str(FE / "L12_FACL_L1_RB.txt")), _load_nodeset),
    Kind("fiber", "L12_AN_R1A.fiber", _src(str(FE / "L12_AN_R1A.fiber")), _load_fiber),
    Kind("as_lig", "L45_Ligs_AS.lig", _src("L45_Ligs_AS.lig"), _load_as),
    Kind("mp_lig", "L45_Ligs_MP.lig", _src("L45_Ligs_MP.lig"), _load_mp),
    Kind("uwmat", "L45_Ligs_AS_UWMat.lig", _src("L45_Ligs_AS_UWMat.lig"), _load_uw),
    Kind("fibre_table", "L45_CFTreeMap_mainMat.txt", _src("L45_CFTreeMap_mainMat.txt"), _load_fibre_table),
    Kind("obj", "L51FacL5r_i.obj", _src("FE/LSS_Facets/L51FacL5r_i.obj"), _load_obj),
    Kind("christophy", "ChristophyMuscle.txt", _christophy_head, _load_christophy),
    Kind("ref_bodies", "christophy_reference_bodies.csv", lambda env: (DATA / "christophy_reference_bodies.csv").read_bytes(),
         _load_bodies),
    Kind("sidecar", "subjects.csv", lambda env: (env["cohort"] / "subjects.csv").read_bytes(), _load_sidecar),
    Kind("landmarks", "reference_L3.csv", lambda env: LANDMARKS_L3.encode(), _load_landmarks),
]}


# ------------------------------------------------------------------------------------------------
# damage cases: (kind, damage, mutate(text) -> (text, line or None), what the message must contain)
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Case:
    kind: str
    damage: str
    mutate: Callable[[str], tuple[str | bytes, int | None]]
    match: str = ""                 # regex the message must contain besides file and line

    @property
    def id(self) -> str:
        return f"{self.kind}-{self.damage}"


def at(line: int, f: Callable[[str], str]) -> Callable[[str], tuple[str, int]]:
    return lambda t: (f(t), line)


def tok(line: int, k: int, new: str) -> Callable[[str], tuple[str, int]]:
    return at(line, lambda t: set_token(t, line, k, new))


def col(line: int, column: str, new: str) -> Callable[[str], tuple[str, int]]:
    return at(line, lambda t: csv_set(t, line, column, new))


def whole(data: bytes) -> Callable[[str], tuple[bytes, None]]:
    return lambda t: (data, None)


def utf16(t: str) -> tuple[bytes, None]:
    return t.encode("utf-16"), None


def latin1(old: str, new: str) -> Callable[[str], tuple[bytes, int]]:
    """The file as a spreadsheet exports it in Latin-1 (``new`` contains a non-ASCII letter)."""
    def f(t):
        b = t.replace(old, new, 1).encode("latin-1", errors="replace")
        return b, b[:next(i for i, c in enumerate(b) if c >= 0x80)].count(b"\n") + 1
    return f


def cut(keep: int | None = None) -> Callable[[str], tuple[str, int]]:
    return lambda t: cut_last_value(t, keep)


COMMON = [("empty", whole(b""), "empty"), ("blank", whole(b"\n \n\t\n"), "empty"),
          ("binary", whole(GARBAGE), "binary"), ("utf16", utf16, "UTF-16")]


def _numeric(kind: str, line: int, k: int, finite_match: str) -> list[Case]:
    return [Case(kind, "non_numeric", tok(line, k, "0.12.5")),
            Case(kind, "nan", tok(line, k, "nan"), finite_match),
            Case(kind, "inf", tok(line, k, "inf"), finite_match),
            Case(kind, "1e300", tok(line, k, "1e300"), finite_match)]


def _integer(kind: str, line: int, k: int) -> list[Case]:
    return [Case(kind, d, tok(line, k, v), "integer") for d, v in
            (("non_numeric", "7x"), ("nan", "nan"), ("inf", "inf"), ("1e300", "1e300"), ("fraction", "7.5"))]


def _dup_header(line_a: int, line_b: int):
    def f(t):
        name = _TOKEN.findall(_lines(t)[line_a - 1])[0]
        return set_token(t, line_b, 0, name), line_b
    return f


CASES: list[Case] = []
for _k in KINDS:
    if _k != "landmarks":           # a user file; the shipped-data kinds all have real content
        CASES += [Case(_k, d, m, r) for d, m, r in COMMON]
CASES += [Case("landmarks", d, m, r) for d, m, r in COMMON]

CASES += [
    # .node: id x y z
    *_numeric("node", 2, 1, "finite"),
    Case("node", "absurd", tok(2, 3, "150.2"), "coordinate"),           # mm written into a metre file
    Case("node", "columns", at(2, lambda t: drop_last_token(t, 2)), "4 columns"),
    Case("node", "duplicate", lambda t: append_line(t, 1), "duplicate node id"),
    Case("node", "truncated", cut(6), "cut|truncat"),
    Case("node", "id_negative", tok(2, 0, "-5"), "positive"),
    # .elem: 14 integer columns
    *_integer("elem", 2, 0),
    Case("elem", "columns", at(2, lambda t: drop_last_token(t, 2)), "14 integer columns"),
    Case("elem", "duplicate", lambda t: append_line(t, 1), "duplicate element id"),
    Case("elem", "dangling", tok(2, 0, "99999"), "not in"),
    Case("elem", "truncated", cut(1), ""),
    # node set
    *_integer("nodeset", 2, 0),
    Case("nodeset", "duplicate", lambda t: append_line(t, 1), "duplicate node id"),
    Case("nodeset", "dangling", tok(2, 0, "99999"), "not in"),
    Case("nodeset", "truncated", cut(2), ""),
    # .fiber: count, strands, end, summed length
    *_integer("fiber", 2, 0),
    Case("fiber", "columns", at(2, lambda t: drop_last_token(t, 2)), "7 node ids"),
    Case("fiber", "duplicate", lambda t: (lambda L: ("\n".join([str(int(L[0].split()[0]) + 1) + " "] + [L[1]] + L[1:]),
                                                      3))(_lines(t)), "duplicate|twice"),
    Case("fiber", "dangling", tok(2, 0, "99999"), "not in"),
    Case("fiber", "count", tok(1, 0, "81"), "fibre lines"),
    Case("fiber", "truncated", cut(4), "length"),
    Case("fiber", "length_nan", lambda t: (t.rstrip().rsplit("\n", 1)[0] + "\nnan", t.rstrip().count("\n") + 1),
         "length"),
    Case("fiber", "length_inf", lambda t: (t.rstrip().rsplit("\n", 1)[0] + "\ninf", t.rstrip().count("\n") + 1),
         "length"),
    Case("fiber", "length_1e300", lambda t: (t.rstrip().rsplit("\n", 1)[0] + "\n1e300", t.rstrip().count("\n") + 1),
         "length"),
    # two-point ligaments
    *_numeric("as_lig", 3, 2, "finite"),
    Case("as_lig", "absurd", tok(3, 2, "54.162"), "coordinate"),
    Case("as_lig", "columns", at(3, lambda t: drop_last_token(t, 3)), "6 coordinates"),
    Case("as_lig", "duplicate", _dup_header(2, 13), "twice"),
    Case("as_lig", "count", tok(2, 1, "11"), "header|data lines"),
    Case("as_lig", "truncated", cut(4), "cut|truncat"),
    Case("as_lig", "length_nan", tok(2, 2, "nan"), "finite"),
    Case("as_lig", "zero_length", at(3, lambda t: "\n".join(
        ", ".join(_TOKEN.findall(x)[:3] * 2) if i == 2 else x for i, x in enumerate(_lines(t)))), "coincide"),
    # multi-point ligaments
    *_numeric("mp_lig", 3, 1, "finite"),
    Case("mp_lig", "columns", at(3, lambda t: drop_last_token(t, 3)), "coordinates"),
    Case("mp_lig", "duplicate", lambda t: _dup_header(2, 2 + 1 + int(_TOKEN.findall(_lines(t)[1])[1]))(t), "twice"),
    Case("mp_lig", "truncated", cut(4), "cut|truncat"),
    Case("mp_lig", "zero_segment", at(3, lambda t: "\n".join(
        ", ".join(_TOKEN.findall(x)[:3] * 2 + _TOKEN.findall(x)[6:]) if i == 2 else x for i, x in enumerate(_lines(t)))),
         "coincide"),
    # UW materials
    *_numeric("uwmat", 2, 3, "finite"),
    Case("uwmat", "eps_r_nan", tok(2, 1, "nan"), "finite"),
    Case("uwmat", "k_zero", tok(2, 3, "0"), "k"),
    Case("uwmat", "k_negative", tok(2, 3, "-40"), "k"),
    Case("uwmat", "columns", at(2, lambda t: drop_last_token(t, 2)), "5 fields"),
    Case("uwmat", "duplicate", _dup_header(2, 3), "twice|duplicate"),
    Case("uwmat", "count", tok(1, 0, "6"), "material lines"),
    Case("uwmat", "truncated", cut(4), "cut|truncat"),
    # fibre stress-strain table: strain,stress per line
    *_numeric("fibre_table", 3, 1, "finite"),
    Case("fibre_table", "columns", at(3, lambda t: "\n".join(
        x.split(",")[0] if i == 2 else x for i, x in enumerate(_lines(t)))), "strain,stress"),
    Case("fibre_table", "duplicate", lambda t: (lambda L: ("\n".join(L[:3] + [L[2]] + L[3:]), 4))(_lines(t)),
         "increase"),
    Case("fibre_table", "negative", tok(3, 1, "-5"), "stress"),
    Case("fibre_table", "truncated", cut(9), "cut|truncat"),
    # OBJ
    *_numeric("obj", 9, 1, "finite"),
    Case("obj", "absurd", tok(9, 1, "-25.37395"), "coordinate"),
    Case("obj", "columns", at(9, lambda t: drop_last_token(t, 9)), "numbers"),
    Case("obj", "duplicate", lambda t: append_line(t, t.split("\n").index(next(x for x in t.split("\n")
                                                                                if x.startswith("f "))) + 1),
         "duplicate face"),
    Case("obj", "dangling", lambda t: (lambda L, i: ("\n".join(L[:i] + ["f 1//1 2//1 9999//1\r"] + L[i + 1:]), i + 1))(
        _lines(t), next(i for i, x in enumerate(_lines(t)) if x.startswith("f "))), "out of range"),
    # ChristophyMuscle.txt (first three blocks)
    *_numeric("christophy", 9, 1, "finite|max_force"),
    Case("christophy", "negative", tok(9, 1, "-97"), "max_force"),
    Case("christophy", "absurd", tok(9, 1, "9.7e7"), "max_force"),
    Case("christophy", "fibre_length_zero", tok(10, 1, "0"), "optimal_fiber_length"),
    Case("christophy", "point_nan", tok(3, 1, "nan"), "finite"),
    Case("christophy", "point_absurd", tok(3, 1, "23.27"), "coordinate"),
    Case("christophy", "columns", at(9, lambda t: drop_last_token(t, 9)), "value"),
    Case("christophy", "duplicate", lambda t: (lambda L, i: ("\n".join(L[:i] + [L[0]] + L[i + 1:]), i + 1))(
        _lines(t), [i for i, x in enumerate(_lines(t)) if x.startswith("beginmuscle")][1]), "duplicate"),
    Case("christophy", "dangling", tok(3, 4, "lumbar9"), "segment"),
    Case("christophy", "truncated", cut(2), "endmuscle"),
    # reference body table
    Case("ref_bodies", "non_numeric", col(3, "tx_m", "-0.1x"), "tx_m"),
    *[Case("ref_bodies", d, col(3, "tx_m", v), "tx_m") for d, v in (("nan", "nan"), ("inf", "inf"), ("1e300", "1e300"))],
    *[Case("ref_bodies", f"mass_{d}", col(3, "mass_kg", v), "mass_kg")
      for d, v in (("nan", "nan"), ("inf", "inf"), ("1e300", "1e300"), ("negative", "-1.677"))],
    Case("ref_bodies", "scale_zero", col(3, "mesh_scale_y", "0"), "mesh_scale_y"),
    Case("ref_bodies", "columns", at(3, lambda t: "\n".join(x.rsplit(",", 1)[0] if i == 2 else x
                                                             for i, x in enumerate(_lines(t)))), "field"),
    Case("ref_bodies", "duplicate", lambda t: append_line(t, 3), "duplicate"),
    Case("ref_bodies", "dangling", col(3, "body", "L9"), "body"),
    Case("ref_bodies", "latin1", latin1("welded to L1", "soudé à L1"), "UTF-8"),
    Case("ref_bodies", "truncated", cut(5), "quote|cut|truncat"),
    Case("ref_bodies", "header", at(1, lambda t: t.replace("tx_m", "tx_mm", 1)), "header|column"),
    # subjects sidecar
    Case("sidecar", "non_numeric", col(2, "height_m", "1.7x"), "height_m"),
    *[Case("sidecar", d, col(2, "height_m", v), "height_m") for d, v in (("nan", "nan"), ("inf", "inf"),
                                                                          ("1e300", "1e300"))],
    *[Case("sidecar", f"mass_{d}", col(2, "mass_kg", v), "mass_kg") for d, v in (("nan", "nan"), ("inf", "inf"),
                                                                                 ("1e300", "1e300"), ("zero", "0"))],
    *[Case("sidecar", f"age_{d}", col(2, "age_years", v), "age_years") for d, v in (("nan", "nan"), ("negative", "-3"))],
    Case("sidecar", "synthetic_2", col(2, "synthetic", "2"), "synthetic"),
    Case("sidecar", "columns", at(2, lambda t: "\n".join(x.rsplit(",", 1)[0] if i == 1 else x
                                                          for i, x in enumerate(_lines(t)))), "field"),
    Case("sidecar", "duplicate", lambda t: append_line(t, 2), "duplicate"),
    Case("sidecar", "latin1", latin1("SYN01", "SYNé1"), "UTF-8"),
    Case("sidecar", "truncated", cut(0), "synthetic"),
    # user landmark overrides
    Case("landmarks", "non_numeric", col(2, "x_m", "-0.06x"), "x_m"),
    *[Case("landmarks", d, col(2, "y_m", v), "y_m") for d, v in (("nan", "nan"), ("inf", "inf"), ("1e300", "1e300"))],
    Case("landmarks", "absurd", col(2, "z_m", "81.204"), "z_m"),
    Case("landmarks", "columns", at(3, lambda t: "\n".join(x.rsplit(",", 1)[0] if i == 2 else x
                                                            for i, x in enumerate(_lines(t)))), "field"),
    Case("landmarks", "duplicate", lambda t: append_line(t, 2), "duplicate"),
    Case("landmarks", "duplicate_alias", lambda t: (t.rstrip("\n") + "\nL3_spinous_process_tip,0,0,0.08\n", 6),
         "duplicate"),
    Case("landmarks", "dangling", col(3, "name", "L3_no_such_landmark"), "unknown landmark"),
    Case("landmarks", "latin1", latin1("TP_L", "TP_é"), "UTF-8"),
    Case("landmarks", "truncated", cut(4), "cut|truncat"),
]

#: damage classes that must be accepted with results identical to the real file
ACCEPT = [("bom", lambda b: BOM + b), ("crlf", lambda b: b.replace(b"\r\n", b"\n").replace(b"\n", b"\r\n")),
          ("lf", lambda b: b.replace(b"\r\n", b"\n")), ("no_final_newline", lambda b: b.rstrip(b"\r\n")),
          ("bom_crlf", lambda b: BOM + b.replace(b"\r\n", b"\n").replace(b"\n", b"\r\n"))]


@pytest.fixture(scope="module")
def env(vhp_geometry, christophy_geometry, tmp_path_factory) -> dict:
    cohort = tmp_path_factory.mktemp("cohort")
    synthetic.generate_cohort(cohort, seed=3, n_subjects=2, noise_m=1e-3)
    return {"vhp": vhp_geometry, "christophy": christophy_geometry, "cohort": cohort}


def _same(a, b) -> bool:
    if isinstance(a, tuple):
        return isinstance(b, tuple) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        if a is None or b is None:
            return False
        a, b = np.asarray(a), np.asarray(b)
        return np.array_equal(a, b, equal_nan=a.dtype.kind == "f" and b.dtype.kind == "f")
    if isinstance(a, float) and isinstance(b, float) and np.isnan(a) and np.isnan(b):
        return True
    return a == b


def _damaged(case: Case, env: dict, tmp_path: Path) -> tuple[Path, int | None]:
    kind = KINDS[case.kind]
    text = kind.source(env).decode("utf-8")
    new, line = case.mutate(text)
    p = tmp_path / kind.file
    p.write_bytes(new if isinstance(new, bytes) else new.encode("utf-8"))
    return p, line


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_damaged_input_is_rejected(case, env, tmp_path):
    p, line = _damaged(case, env, tmp_path)
    with pytest.raises(LSSInputError) as ei:
        KINDS[case.kind].load(p, env)
    msg = str(ei.value)
    assert p.name in msg, msg
    if line is not None:
        assert re.search(rf"\bline {line}\b", msg), msg
    if case.match:
        assert re.search(case.match, msg, re.IGNORECASE), msg
    assert "expected" in msg, msg


@pytest.mark.parametrize("kind", [k for k in KINDS])
@pytest.mark.parametrize("variant", [v for v, _ in ACCEPT])
def test_encoding_and_line_ends_accepted(kind, variant, env, tmp_path):
    k = KINDS[kind]
    raw = k.source(env)
    ref = tmp_path / "ref"
    ref.mkdir()
    (ref / k.file).write_bytes(raw)
    expected = k.load(ref / k.file, env)
    p = tmp_path / k.file
    p.write_bytes(dict(ACCEPT)[variant](raw))
    assert _same(k.load(p, env), expected)


def test_obj_cut_inside_last_face_warns(env, tmp_path, caplog):
    """An OBJ cut inside its last index still parses (the index stays in range): read with a warning."""
    text = KINDS["obj"].source(env).decode()
    new, line = cut_last_value(text, 5)
    p = tmp_path / "cut.obj"
    p.write_text(new)
    with caplog.at_level(logging.WARNING):
        m = read_obj(p)
    assert len(m.faces) == 51
    assert any("cut.obj" in r.getMessage() and f"line {line}" in r.getMessage() and "newline" in r.getMessage()
               for r in caplog.records), caplog.text


def test_real_inputs_without_final_newline_are_not_flagged(vhp_geometry):
    """The real files that end without a newline (UW materials, .fiber, some .lig) read as complete."""
    for lv in ("L12", "L23", "L34", "L45", "L51"):
        read_uwmat(vhp_geometry / f"{lv}_Ligs_AS_UWMat.lig")
        read_uwmat(vhp_geometry / f"{lv}_Ligs_MP_UWMat.lig")
        read_as_lig(vhp_geometry / f"{lv}_Ligs_AS.lig")
        read_mp_lig(vhp_geometry / f"{lv}_Ligs_MP.lig")


# ------------------------------------------------------------------------------------------------
# C3D recordings (binary: damage by bytes and by writing defective content)
# ------------------------------------------------------------------------------------------------
def _c3d(env) -> Path:
    return env["cohort"] / "SYN01_lateral_bending.c3d"


def _rewrite(env, tmp_path, edit, labels=MARKER_NAMES) -> Path:
    """Write an edited copy of the real recording with ezc3d directly (``write_c3d`` refuses such data).

    ``edit`` receives the (frames, markers, 3) positions in metres."""
    c = ezc3d.c3d(str(_c3d(env)))
    pts = np.array(c["data"]["points"], dtype=float)
    X = np.transpose(pts[:3], (2, 1, 0)) * 1e-3                       # stored in mm
    edit(X)
    with np.errstate(over="ignore"):
        pts[:3] = np.transpose(X, (2, 1, 0)) * 1e3
    c["data"]["points"] = pts
    c["parameters"]["POINT"]["LABELS"]["value"] = list(labels)
    p = tmp_path / "edited.c3d"
    c.write(str(p))
    return p


@pytest.mark.parametrize("fraction", [0.6, 0.9, 0.995])
def test_c3d_truncated_is_rejected(env, tmp_path, fraction):
    raw = _c3d(env).read_bytes()
    p = tmp_path / "cut.c3d"
    p.write_bytes(raw[:int(len(raw) * fraction)])
    with pytest.raises(LSSInputError, match=r"cut\.c3d.*(frames|truncat|readable)"):
        c3d_io.read_c3d(p)


@pytest.mark.parametrize("data, match", [(b"", "empty"), (GARBAGE, "C3D"), (b"\x00" * 512, "C3D")],
                         ids=["empty", "binary", "zeros"])
def test_c3d_not_a_c3d(tmp_path, data, match):
    p = tmp_path / "bad.c3d"
    p.write_bytes(data)
    with pytest.raises(LSSInputError, match=rf"bad\.c3d.*{match}"):
        c3d_io.read_c3d(p)


@pytest.mark.parametrize("value, name", [(1e6, "spike_1e6m"), (np.inf, "inf"), (1e300, "1e300"), (-np.inf, "-inf")])
def test_c3d_absurd_sample_is_rejected(env, tmp_path, value, name):
    def edit(X):
        X[57, 3, 1] = value
    p = _rewrite(env, tmp_path, edit)
    with pytest.raises(LSSInputError, match=rf"edited\.c3d.*marker {MARKER_NAMES[3]}.*frame 58"):
        c3d_io.read_c3d(p)


def test_c3d_nan_sample_is_a_filled_gap(env, tmp_path):
    """NaN is the C3D gap convention: a short interior gap is filled (documented acceptance)."""
    rec0 = c3d_io.read_c3d(_c3d(env))
    X = rec0.positions.copy()
    X[57:60, 3, :] = np.nan
    p = c3d_io.write_c3d(tmp_path / "gap.c3d", X, MARKER_NAMES, rec0.rate_hz, subject="S", movement="m",
                         synthetic=True)
    rec = c3d_io.read_c3d(p)
    assert dict(rec.filled_frames) == {MARKER_NAMES[3]: 3} and np.all(np.isfinite(rec.positions))


def test_c3d_duplicate_marker_label_is_rejected(env, tmp_path):
    labels = list(MARKER_NAMES)
    labels[5] = labels[2]
    with pytest.raises(LSSInputError, match=rf"duplicate marker label.*{labels[2]}"):
        c3d_io.read_c3d(_rewrite(env, tmp_path, lambda X: None, labels=labels))


@pytest.mark.parametrize("rate", [0.0, -100.0, float("nan"), float("inf")])
def test_write_c3d_invalid_rate_raises_before_writing(tmp_path, rate):
    """Run in a child interpreter: before the check, ezc3d aborted the whole process (exit 134)."""
    code = ("import sys, numpy as np\n"
            "from pathlib import Path\n"
            "from preprocessing.core.errors import LSSInputError\n"
            "from preprocessing.mocap.c3d_io import write_c3d\n"
            f"p = Path({str(tmp_path / 'r.c3d')!r})\n"
            "try:\n"
            f"    write_c3d(p, np.zeros((5, 2, 3)), ['A', 'B'], float({str(rate)!r}), subject='S', movement='m',"
            " synthetic=True)\n"
            "except LSSInputError as e:\n"
            "    print('LSSInputError', e); sys.exit(0 if not p.exists() else 3)\n"
            "sys.exit(2)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       cwd=Path(__file__).resolve().parents[2])
    assert r.returncode == 0, (r.returncode, r.stdout, r.stderr[-2000:])
    assert "rate" in r.stdout


@pytest.mark.parametrize("edit, match", [
    (lambda X: X.__setitem__((7, 1, 1), np.inf), "infinite or absurd"),
    (lambda X: X.__setitem__((7, 1, 1), 1e6), "infinite or absurd"),
], ids=["inf", "spike"])
def test_write_c3d_refuses_absurd_positions(tmp_path, edit, match):
    X = np.zeros((10, 2, 3))
    edit(X)
    with pytest.raises(LSSInputError, match=match):
        c3d_io.write_c3d(tmp_path / "w.c3d", X, ["A", "B"], 100.0, subject="S", movement="m", synthetic=True)
    assert not (tmp_path / "w.c3d").exists()


def test_write_c3d_refuses_duplicate_labels(tmp_path):
    with pytest.raises(LSSInputError, match="duplicate marker label"):
        c3d_io.write_c3d(tmp_path / "w.c3d", np.zeros((10, 2, 3)), ["A", "A"], 100.0, subject="S", movement="m",
                         synthetic=True)


def test_sidecar_subject_without_recordings(env, tmp_path):
    text = (env["cohort"] / "subjects.csv").read_text()
    p = tmp_path / "subjects.csv"
    p.write_text(text.rstrip("\n") + "\nSYN99,40.00,1.7000,70.00,1\n")
    subs = c3d_io.read_sidecar(p)
    with pytest.raises(LSSInputError, match=r"SYN99_flexion_extension\.c3d.*SYN99"):
        c3d_io.cohort_files(env["cohort"], subs)


# ------------------------------------------------------------------------------------------------
# the schema table reader itself
# ------------------------------------------------------------------------------------------------
SCHEMA = TableSchema("test table", (Column("group"), Column("level", "int", min=1, max=5),
                                    Column("value_m", "float", min=0.0, min_open=True, required=False, unit="m"),
                                    Column("note", required=False)), unique_together=(("group", "level"),))


def test_read_table_types_and_optional_cells(tmp_path):
    p = tmp_path / "t.csv"
    p.write_bytes(BOM + b"group,level,value_m,note\r\nA,1,0.5,\r\nA,2,,\"x, y\"\r\nB,1,1e-3,z\r\n")
    t = read_table(p, SCHEMA)
    assert t.lines == (2, 3, 4) and len(t) == 3
    assert t.rows[0] == {"group": "A", "level": 1, "value_m": 0.5, "note": ""}
    assert np.isnan(t.rows[1]["value_m"]) and t.rows[1]["note"] == "x, y" and t.rows[2]["value_m"] == 1e-3


@pytest.mark.parametrize("body, line, match", [
    ("A,1,0.5,\nA,1,0.7,\n", 3, r"duplicate group/level \('A', 1\) \(first on line 2\)"),
    ("A,1.5,0.5,\n", 2, "non-numeric level"),
    ("A,6,0.5,\n", 2, r"level = 6\.0.*<= 5"),
    ("A,1,0,\n", 2, r"value_m = 0\.0.*> 0"),
    ("A,1,nan,\n", 2, "not finite"),
    (",1,0.5,\n", 2, "column group: empty cell"),
    ("A,1\n", 2, "2 fields"),
    ("A,1,0.5,\"open\n", 2, "unterminated quote"),
], ids=["duplicate_key", "int_fraction", "int_range", "open_min", "nan", "required_empty", "short_row", "quote"])
def test_read_table_rejects(tmp_path, body, line, match):
    p = tmp_path / "t.csv"
    p.write_text("group,level,value_m,note\n" + body)
    with pytest.raises(LSSInputError, match=rf"t\.csv, line {line}\b.*{match}"):
        read_table(p, SCHEMA)


@pytest.mark.parametrize("header, match", [("group,level,value,note", r"missing column\(s\) \['value_m'\]"),
                                           ("level,group,value_m,note", "order differs")])
def test_read_table_header(tmp_path, header, match):
    p = tmp_path / "t.csv"
    p.write_text(header + "\nA,1,0.5,\n")
    with pytest.raises(LSSInputError, match=rf"t\.csv, line 1: .*{match}"):
        read_table(p, SCHEMA)


# ``iter_rows`` (text cells, for readers that check the cells themselves) gets the same decoding and
# structure checks: damaged copies of the real sarcomere table
SARCOMERE = Path(__file__).resolve().parents[2] / "data" / "muscle_sarcomere_lengths.csv"
SARC_COLUMNS = ("group", "sarcomere_length_um", "source")


@pytest.mark.parametrize("mutate, line, match", [
    (lambda b: b.replace(b'LD,2.30,"', b'LD,2.30\n"', 1), 2, "2 fields"),
    (lambda b: b.replace(b"as LD", "wie LD, über".encode("latin-1"), 1), 3, "not UTF-8"),
    (lambda b: b.decode().encode("utf-16"), 1, "UTF-16"),
    (lambda b: b.rstrip(b"\n")[:-3], None, "unterminated quote"),
], ids=["short_row", "latin1", "utf16", "cut_in_quote"])
def test_iter_rows_rejects(tmp_path, mutate, line, match):
    p = tmp_path / "sarc.csv"
    p.write_bytes(mutate(SARCOMERE.read_bytes()))
    where = str(line) if line else r"\d+"
    with pytest.raises(LSSInputError, match=rf"sarc\.csv, line {where}\b.*{match}"):
        list(iter_rows(p, SARC_COLUMNS, "sarcomere table"))


def test_iter_rows_bom_crlf_identical(tmp_path):
    p = tmp_path / "sarc.csv"
    p.write_bytes(BOM + SARCOMERE.read_bytes().replace(b"\n", b"\r\n"))
    assert list(iter_rows(p, SARC_COLUMNS, "t")) == list(iter_rows(SARCOMERE, SARC_COLUMNS, "t"))
