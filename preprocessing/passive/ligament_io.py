"""Readers for the ligament files of the VHP model (``geometry/*.lig`` of
RemusR9/artisynth_lumbosacralSpineModel; format as read by ``MyImportFunctions.java``) and the contract ligament types.

* ``Lxx_Ligs_AS.lig``  — two-point axial springs: count; per ligament ``name, nSprings, lengthSum``
  and nSprings lines ``x1,y1,z1, x2,y2,z2`` (point 1 on the upper, point 2 on the lower vertebra) [m].
* ``Lxx_Ligs_MP.lig``  — multi-point strands: count; per ligament ``name, nStrands, nPoints`` and one
  line of 3·nPoints comma/blank/tab separated coordinates per strand [m].
* ``Lxx_Ligs_{AS,MP}_UWMat.lig`` — ``name, eps_r, eps_t, k, A`` per ligament, matched **by position**
  to the geometry file (the names all say ``L45_…`` at every level). ``k`` is the force per unit strain
  of each spring/strand [N]; ``A`` is in mm² and is converted to m² here (it is unused by the force law).

Every coordinate must be finite and within the model's size (MAX_COORDINATE_M), springs and strand
segments must have a length, the material fields lie in the ranges below (stiffness k > 0), names are
unique, and a file cut inside its last value is detected (see ``check_last_line_complete``).

As a guard against a reordered material file, the part of the material name after the level prefix
must equal the geometry ligament's (``L45_CL_R`` ↔ ``L12_CL_R``); the level prefix is ignored.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from preprocessing.core.errors import (MAX_COORDINATE_M, LSSInputError, SourceLine, check_coordinates,
                                       check_last_line_complete, parse_floats, parse_ints, read_lines)

LEVELS = ("L12", "L23", "L34", "L45", "L51")
LEVEL_BODIES = {"L12": ("L1", "L2"), "L23": ("L2", "L3"), "L34": ("L3", "L4"), "L45": ("L4", "L5"),
                "L51": ("L5", "S1")}
AS_NAMES = ("CL_R", "CL_L", "LF", "ISL", "SSL", "ITL_R", "ITL_L")
MP_NAMES = ("ALL", "PLL")
_NAME_RE = re.compile(r"^(L\d\d)_([A-Za-z_]+)$")
#: Ranges of the UW material fields (``name, eps_r, eps_t, k, A``). l0 = L (1 + eps_r) > 0 needs eps_r > -1;
#: the files hold eps_r -0.08..0.55, eps_t 0.05..0.95, k 2.5..582 N, A 12..75 mm^2 (measured on all levels).
EPS_R_RANGE = (-1.0, 2.0)           # open at -1
EPS_T_RANGE = (0.0, 2.0)            # open at 0
K_MAX_N = 1e5                       # force per unit strain of one spring/strand, > 0
AREA_MAX_MM2 = 1e4
#: Shortest spring / strand segment accepted [m]: coincident points make the strain undefined (the files'
#: shortest spring is 1.2 mm, the shortest strand segment 1.6 mm).
MIN_SEGMENT_M = 1e-6


# ----------------------------------------------------------------------------------------------
# contract types
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class TwoPointLigament:
    """A ligament of ``ns`` independent two-point springs (UW material, SI)."""

    level: str
    name: str               # "CL_R", "CL_L", "LF", "ISL", "SSL", "ITL_R", "ITL_L"
    upper: str
    lower: str
    p_upper: np.ndarray     # (ns, 3) [m], on the upper vertebra
    p_lower: np.ndarray     # (ns, 3) [m], on the lower vertebra
    eps_r: float            # reference strain; l0 = L_geo (1 + eps_r)
    eps_t: float            # transition strain
    k_N: float              # force per unit strain of EACH spring [N]
    area_m2: float          # cross-section (read, unused by the UW law)
    source: str = ""

    @property
    def n_springs(self) -> int:
        return len(self.p_upper)


@dataclass(frozen=True, eq=False)
class MultiPointLigament:
    """A ligament of ``ns`` strands with ``np`` points each, running over the outer AN surface."""

    level: str
    name: str               # "ALL" | "PLL"
    upper: str
    lower: str
    points: np.ndarray                 # (ns, np, 3) [m] as in the file
    interior_node_index: np.ndarray    # (ns, np-2) int64 into the level's DiscMesh nodes
    eps_r: float
    eps_t: float
    k_N: float              # per strand [N]
    area_m2: float
    source: str = ""

    @property
    def n_strands(self) -> int:
        return self.points.shape[0]


# ----------------------------------------------------------------------------------------------
# raw file records
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ASGeometry:
    level: str
    name: str
    p_upper: np.ndarray
    p_lower: np.ndarray
    length_sum_m: float     # read, unused (as in MyImportFunctions.java)
    line: int
    source: str


@dataclass(frozen=True, eq=False)
class MPGeometry:
    level: str
    name: str
    points: np.ndarray      # (ns, np, 3)
    line: int
    source: str


@dataclass(frozen=True)
class UWMaterial:
    name: str               # as written (ignored except for the suffix check)
    eps_r: float
    eps_t: float
    k_N: float
    area_m2: float
    line: int
    source: str


def _fields(line: SourceLine) -> list[str]:
    """Comma/blank/tab separated fields, empty ones dropped."""
    return [t for t in re.split(r"[,\s]+", line.text.strip()) if t]


def _content(path: Path) -> list[SourceLine]:
    lines = read_lines(path)
    check_last_line_complete(lines, lambda t: [x for x in re.split(r"[,\s]+", t.strip()) if x])
    return [ln for ln in lines if ln.text.strip()]


def _level_of(path: Path, level: str | None) -> str:
    lv = level or path.name[:3]
    if lv not in LEVELS:
        raise LSSInputError(path, f"cannot tell the level from {path.name!r}", expected="a name starting with one of "
                            + ", ".join(LEVELS))
    return lv


def _count_line(path: Path, lines: list[SourceLine], what: str) -> int:
    if not lines:
        raise LSSInputError(path, "empty file", expected=f"the number of {what} on line 1")
    f = _fields(lines[0])
    if len(f) != 1:
        raise lines[0].error(f"{len(f)} values on the count line", expected=f"one integer (number of {what})")
    (n,) = parse_ints(lines[0], f, f"the number of {what}")
    if n <= 0:
        raise lines[0].error(f"count {n}", expected=f"a positive number of {what}")
    return n


def _split_name(line: SourceLine, name: str, level: str, known: tuple[str, ...]) -> str:
    m = _NAME_RE.match(name)
    if not m:
        raise line.error(f"ligament name {name!r}", expected=f"'{level}_<name>' with <name> one of {', '.join(known)}")
    if m.group(1) != level:
        raise line.error(f"ligament {name!r} in a {level} file", expected=f"the prefix {level}_")
    if m.group(2) not in known:
        raise line.error(f"unknown ligament {m.group(2)!r}", expected="one of " + ", ".join(known))
    return m.group(2)


def _is_header(line: SourceLine) -> bool:
    f = _fields(line)
    return bool(f) and _NAME_RE.match(f[0]) is not None


def _read_blocks(path: Path, level: str | None, known: tuple[str, ...], kind: str):
    """Yield (level, short name, header line, header numbers, data lines) per ligament block."""
    lines = _content(path)
    lv = _level_of(path, level)
    n_lig = _count_line(path, lines, "ligaments")
    pos = 1
    names: set[str] = set()
    for k in range(n_lig):
        if pos >= len(lines):
            raise LSSInputError(path, f"file ends after {k} ligament(s) but line {lines[0].number} says {n_lig}",
                                line=lines[-1].number, expected=f"{n_lig} ligaments")
        head = lines[pos]
        f = _fields(head)
        if len(f) != 3:
            raise head.error(f"{len(f)} fields in a ligament header",
                             expected=f"'name, {kind}, {'lengthSum' if kind == 'nSprings' else 'nPoints'}'")
        short = _split_name(head, f[0], lv, known)
        if short in names:
            raise head.error(f"ligament {f[0]!r} appears twice", expected="each ligament once")
        names.add(short)
        (n,) = parse_ints(head, f[1:2], f"an integer {kind}")
        if n <= 0:
            raise head.error(f"{kind} = {n}", expected=f"a positive {kind}")
        data = lines[pos + 1: pos + 1 + n]
        for d in data:
            if _is_header(d):
                raise d.error(f"new ligament header inside {f[0]!r}",
                              expected=f"{n} data lines for {f[0]} (header on line {head.number})")
        if len(data) < n:
            raise LSSInputError(path, f"ligament {f[0]!r} has {len(data)} data lines", line=head.number,
                                expected=f"{n} lines as its header says")
        yield lv, short, head, f, data
        pos += 1 + n
    if pos < len(lines):
        raise lines[pos].error(f"extra content after {n_lig} ligaments",
                               expected=f"{n_lig} ligaments as line {lines[0].number} says")


def read_as_lig(path: str | Path, level: str | None = None) -> list[ASGeometry]:
    """Read a two-point ligament file (``Lxx_Ligs_AS.lig``)."""
    path = Path(path)
    out = []
    for lv, short, head, f, data in _read_blocks(path, level, AS_NAMES, "nSprings"):
        (lsum,) = parse_floats(head, f[2:3], "the summed length in m")
        head.check(lsum, "lengthSum", lo=0.0, hi=len(data) * 2 * MAX_COORDINATE_M, unit="m")
        pts = []
        for d in data:
            v = _fields(d)
            if len(v) != 6:
                raise d.error(f"{len(v)} values", expected="6 coordinates 'x1,y1,z1, x2,y2,z2' in m")
            pts.append(parse_floats(d, v, "coordinates in m"))
            check_coordinates(d, pts[-1], "ligament point coordinate")
            if float(np.linalg.norm(np.subtract(pts[-1][:3], pts[-1][3:]))) < MIN_SEGMENT_M:
                raise d.error("the spring's two points coincide", expected=f"points at least {MIN_SEGMENT_M:g} m apart")
        P = np.asarray(pts, dtype=float)
        out.append(ASGeometry(lv, short, P[:, :3].copy(), P[:, 3:].copy(), lsum, head.number, str(path)))
    return out


def read_mp_lig(path: str | Path, level: str | None = None) -> list[MPGeometry]:
    """Read a multi-point ligament file (``Lxx_Ligs_MP.lig``)."""
    path = Path(path)
    out = []
    for lv, short, head, f, data in _read_blocks(path, level, MP_NAMES, "nStrands"):
        (npts,) = parse_ints(head, f[2:3], "an integer nPoints")
        if npts < 2:
            raise head.error(f"nPoints = {npts}", expected="at least 2 points per strand")
        strands = []
        for d in data:
            v = _fields(d)
            if len(v) != 3 * npts:
                raise d.error(f"{len(v)} values", expected=f"{3 * npts} coordinates ({npts} points x,y,z) in m")
            strands.append(parse_floats(d, v, "coordinates in m"))
            check_coordinates(d, strands[-1], "ligament point coordinate")
            seg = np.linalg.norm(np.diff(np.reshape(strands[-1], (npts, 3)), axis=0), axis=1)
            if np.any(seg < MIN_SEGMENT_M):
                k = int(np.flatnonzero(seg < MIN_SEGMENT_M)[0])
                raise d.error(f"strand points {k + 1} and {k + 2} coincide",
                              expected=f"consecutive points at least {MIN_SEGMENT_M:g} m apart")
        out.append(MPGeometry(lv, short, np.asarray(strands, dtype=float).reshape(len(data), npts, 3),
                              head.number, str(path)))
    return out


def read_uwmat(path: str | Path) -> list[UWMaterial]:
    """Read a ``*_UWMat.lig`` file (count line, then ``name, eps_r, eps_t, k[N], A[mm^2]`` per ligament)."""
    path = Path(path)
    lines = _content(path)
    n = _count_line(path, lines, "materials")
    rows = lines[1:]
    if len(rows) != n:
        where = rows[n].number if len(rows) > n else (rows[-1].number if rows else lines[0].number)
        raise LSSInputError(path, f"{len(rows)} material lines but line {lines[0].number} says {n}", line=where,
                            expected=f"{n} material lines")
    out = []
    first_of: dict[str, int] = {}
    for r in rows:
        f = _fields(r)
        if len(f) != 5:
            raise r.error(f"{len(f)} fields", expected="'name, eps_r, eps_t, k, A' (5 fields)")
        if _NAME_RE.match(f[0]) is None:
            raise r.error(f"material name {f[0]!r}", expected="'Lxx_<ligament>'")
        if f[0] in first_of:
            raise r.error(f"material {f[0]!r} appears twice (first on line {first_of[f[0]]})",
                          expected="each ligament's material once")
        first_of[f[0]] = r.number
        eps_r, eps_t, k, a = parse_floats(r, f[1:], "numbers eps_r, eps_t, k [N], A [mm^2]")
        r.check(eps_r, "eps_r", lo=EPS_R_RANGE[0], lo_open=True, hi=EPS_R_RANGE[1], unit="(reference strain)")
        r.check(eps_t, "eps_t", lo=EPS_T_RANGE[0], lo_open=True, hi=EPS_T_RANGE[1], unit="(transition strain)")
        r.check(k, "k", lo=0.0, lo_open=True, hi=K_MAX_N, unit="N (stiffness per unit strain)")
        r.check(a, "A", lo=0.0, hi=AREA_MAX_MM2, unit="mm^2")
        out.append(UWMaterial(f[0], eps_r, eps_t, k, a * 1e-6, r.number, str(path)))
    return out


def _match(geo: list, mats: list[UWMaterial], geo_path: Path, mat_path: Path) -> None:
    if len(mats) != len(geo):
        raise LSSInputError(mat_path, f"{len(mats)} materials for {len(geo)} ligaments in {geo_path.name}", line=1,
                            expected=f"{len(geo)} materials, one per ligament, in the same order")
    for g, m in zip(geo, mats):
        suffix = _NAME_RE.match(m.name).group(2)
        if suffix != g.name:
            raise LSSInputError(mat_path, f"material {m.name!r} at the position of ligament {g.level}_{g.name} "
                                          f"({geo_path.name} line {g.line})", line=m.line,
                                expected=f"'<level>_{g.name}' (materials are matched by position)")


def load_two_point_ligaments(geometry_root: str | Path, level: str) -> tuple[TwoPointLigament, ...]:
    """The 7 two-point ligaments of one level, geometry + UW material."""
    root = Path(geometry_root)
    gp, mp = root / f"{level}_Ligs_AS.lig", root / f"{level}_Ligs_AS_UWMat.lig"
    geo = read_as_lig(gp, level)
    mats = read_uwmat(mp)
    _match(geo, mats, gp, mp)
    up, lo = LEVEL_BODIES[level]
    return tuple(TwoPointLigament(level, g.name, up, lo, g.p_upper, g.p_lower, m.eps_r, m.eps_t, m.k_N, m.area_m2,
                                  g.source) for g, m in zip(geo, mats))


def load_mp_geometry(geometry_root: str | Path, level: str) -> list[tuple[MPGeometry, UWMaterial]]:
    """Multi-point ligament geometry with its material (interior nodes are resolved by passive_model)."""
    root = Path(geometry_root)
    gp, mp = root / f"{level}_Ligs_MP.lig", root / f"{level}_Ligs_MP_UWMat.lig"
    geo = read_mp_lig(gp, level)
    mats = read_uwmat(mp)
    _match(geo, mats, gp, mp)
    return list(zip(geo, mats))
