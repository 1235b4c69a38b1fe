"""Reader for the Christophy 2012 muscle file ``ChristophyMuscle.txt`` (SIMM-style ``beginmuscle …
endmuscle`` blocks; Christophy et al. 2012, Biomech Model Mechanobiol 11:19–34, as shipped with the
ArtiSynth port amir-abdi/artisynth-rl, ``lumbarspine/geometry/``).

The parser is keyword-driven: blank lines and trailing spaces are ignored, every keyword is parsed
with its unit (pennation degrees → radians at this edge), and any deviation (unknown keyword,
missing ``endmuscle``, wrong token count, non-numeric value, a value outside its physical range
(:data:`SCALAR_RANGES`, e.g. 0 < max_force < 1e5 N), a path point beyond the model's size, unknown
segment, a muscle name given twice) raises :class:`LSSInputError` naming the file, line and what was
expected.

Output: a :class:`MuscleSet` in frame ``reference_segment`` with project body names
(``lumbar1`` → ``L1`` ..., see :mod:`preprocessing.muscles.muscle_set`). The group comes from the name
prefix (the rule of the ArtiSynth port's ``MuscleParser``). The side comes from the geometry (sign of the REF world z, z = right) and is
corrected where the file is wrong (defects found by comparing the two sides of the file):

* a fascicle whose geometry lies on the other side *and* whose partner is also mis-sided is
  renamed (``rect_abd_r`` ↔ ``rect_abd_l``);
* a fascicle whose block is a copy of its partner (``LTpT_T12_l`` = ``LTpT_T12_r``) is rebuilt as
  the mirror image (z → −z, ``r_humerus`` ↔ ``l_humerus``, ``Chest_r`` ↔ ``Chest_l``) of the partner.

Every correction is recorded in ``Fascicle.corrections`` and ``MuscleSet.notes``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from preprocessing.core.errors import LSSInputError, SourceLine, check_coordinates, parse_floats, parse_ints, read_lines
from preprocessing.muscles.muscle_set import (MIRROR_BODY, REFERENCE_TO_PROJECT_BODY, Fascicle, MuscleSet, PathPoint, Quantity,
                      WrapRef, mirror_fascicle, point_kinds, strip_side)
from preprocessing.muscles.reference_skeleton import ReferenceSkeleton

# keyword -> (unit, kind) for the scalar lines; kind "float" or "int"
SCALAR_KEYWORDS: dict[str, tuple[str, str]] = {
    "max_force": ("N", "float"),
    "optimal_fiber_length": ("m", "float"),
    "tendon_slack_length": ("m", "float"),
    "pennation_angle": ("deg", "float"),
    "activation_time_constant": ("s", "float"),
    "deactivation_time_constant": ("s", "float"),
    "Vmax": ("optimal_fibre_lengths/s", "float"),
    "Vmax0": ("optimal_fibre_lengths/s", "float"),
    "FmaxTendonStrain": ("1", "float"),
    "FmaxMuscleStrain": ("1", "float"),
    "KshapeActive": ("1", "float"),
    "KshapePassive": ("1", "float"),
    "damping": ("1", "float"),
    "Af": ("1", "float"),
    "Flen": ("1", "float"),
    "muscle_model": ("index", "int"),
    "fiberRatio": ("1", "float"),
}
#: Physical ranges of the scalar keywords: (lo, lo_open, hi, hi_open). The file holds max_force 4.7-263 N,
#: optimal_fiber_length 0.015-0.43 m, tendon_slack_length 0.001-0.26 m, pennation 0-13.8 deg, fiberRatio
#: 0.254-1 and one value for each of the other keywords (measured on ChristophyMuscle.txt).
SCALAR_RANGES: dict[str, tuple[float, bool, float, bool]] = {
    "max_force": (0.0, True, 1e5, True),
    "optimal_fiber_length": (0.0, True, 1.0, True),
    "tendon_slack_length": (0.0, False, 1.0, True),
    "pennation_angle": (0.0, False, 90.0, True),
    "activation_time_constant": (0.0, True, 1.0, False),
    "deactivation_time_constant": (0.0, True, 1.0, False),
    "Vmax": (0.0, True, 100.0, False),
    "Vmax0": (0.0, True, 100.0, False),
    "FmaxTendonStrain": (0.0, True, 1.0, False),
    "FmaxMuscleStrain": (0.0, True, 10.0, False),
    "KshapeActive": (0.0, True, 100.0, False),
    "KshapePassive": (0.0, True, 100.0, False),
    "damping": (0.0, False, 10.0, False),
    "Af": (0.0, True, 10.0, False),
    "Flen": (1.0, False, 10.0, False),
    "muscle_model": (0.0, False, 100.0, False),
    "fiberRatio": (0.0, True, 1.0, False),
}
# keywords that become typed Fascicle fields; the rest go to Fascicle.raw
_TYPED = {"max_force", "optimal_fiber_length", "tendon_slack_length", "pennation_angle", "fiberRatio"}

# name prefix -> Remus et al. (2023) Table 2 group (prefixes of ChristophyMuscle.txt); longest prefix first
GROUP_PREFIXES: tuple[tuple[str, str], ...] = (
    ("LTpT_", "LT"), ("LTpL_", "LL"), ("IL_R", "IT"), ("IL_L", "IL"), ("rect_abd", "RA"),
    ("QL_", "QL"), ("Ps_", "PM"), ("MF_", "MF"), ("IO", "IO"), ("EO", "EO"), ("LD_", "LD"),
)
MIRROR_WRAP = {"Chest_r": "Chest_l", "Chest_l": "Chest_r"}
SIDE_TOLERANCE_M = 1e-3   # |mean world z| below this: midline, keep the file's suffix


def group_of(name: str) -> str | None:
    for prefix, group in GROUP_PREFIXES:
        if name.startswith(prefix):
            return group
    return None


@dataclass
class _Block:
    name: str
    line: SourceLine
    points: list[tuple[np.ndarray, str, SourceLine]] = field(default_factory=list)
    groups: list[str] = field(default_factory=list)
    wraps: list[WrapRef] = field(default_factory=list)
    scalars: dict[str, float] = field(default_factory=dict)


def _parse_blocks(path: Path) -> list[_Block]:
    lines = read_lines(path)
    blocks: list[_Block] = []
    cur: _Block | None = None
    state = "outside"   # outside | head | points | groups | body
    seen_points = False
    for ln in lines:
        tok = ln.text.split()
        if not tok:
            continue
        key = tok[0]
        if state == "outside":
            if key != "beginmuscle":
                raise ln.error(f"unexpected {key!r} outside a muscle block", expected="'beginmuscle <name>'")
            if len(tok) != 2:
                raise ln.error(f"{len(tok) - 1} tokens after beginmuscle", expected="exactly one muscle name")
            cur = _Block(tok[1], ln)
            state, seen_points = "head", False
            continue
        assert cur is not None
        if key == "beginmuscle":
            raise ln.error(f"beginmuscle {tok[1:]} before the end of muscle {cur.name!r} "
                           f"(begun on line {cur.line.number})", expected="'endmuscle'")
        if state == "points":
            if key == "endpoints":
                if len(cur.points) < 2:
                    raise ln.error(f"muscle {cur.name!r} has {len(cur.points)} path point(s)",
                                   expected="at least 2 points")
                state = "body"
                continue
            if len(tok) != 5 or tok[3] != "segment":
                raise ln.error(f"bad point line {ln.text.strip()!r}", expected="'<x> <y> <z> segment <BODY>'")
            xyz = np.array(parse_floats(ln, tok[:3], "three coordinates in metres"))
            check_coordinates(ln, xyz, "path point coordinate")
            if tok[4] not in REFERENCE_TO_PROJECT_BODY:
                raise ln.error(f"unknown segment {tok[4]!r}", expected=f"one of {sorted(REFERENCE_TO_PROJECT_BODY)}")
            cur.points.append((xyz, tok[4], ln))
            continue
        if state == "groups":
            if key == "endgroups":
                if len(tok) != 1:
                    raise ln.error("tokens after endgroups", expected="'endgroups' alone")
                state = "body"
            else:
                cur.groups.append(" ".join(tok))
            continue
        # head / body
        if key == "beginpoints":
            if seen_points:
                raise ln.error(f"second beginpoints in muscle {cur.name!r}", expected="one point list per muscle")
            if len(tok) != 1:
                raise ln.error("tokens after beginpoints", expected="'beginpoints' alone")
            state, seen_points = "points", True
        elif key == "begingroups":
            if len(tok) != 1:
                raise ln.error("tokens after begingroups", expected="'begingroups' alone")
            state = "groups"
        elif key == "wrapobject":
            if len(tok) != 5 or tok[2] != "range":
                raise ln.error(f"bad wrap line {ln.text.strip()!r}", expected="'wrapobject <NAME> range <i> <j>'")
            i, j = parse_ints(ln, tok[3:5], "integer point range")
            cur.wraps.append(WrapRef(tok[1], i, j))
        elif key == "endmuscle":
            if len(tok) != 1:
                raise ln.error("tokens after endmuscle", expected="'endmuscle' alone")
            if not seen_points:
                raise ln.error(f"muscle {cur.name!r} has no point list", expected="beginpoints ... endpoints")
            missing = [k for k in SCALAR_KEYWORDS if k not in cur.scalars]
            if missing:
                raise ln.error(f"muscle {cur.name!r} lacks {missing}", expected="all keywords of a ChristophyMuscle.txt block")
            blocks.append(cur)
            cur, state = None, "outside"
        elif key in SCALAR_KEYWORDS:
            unit, kind = SCALAR_KEYWORDS[key]
            if len(tok) != 2:
                raise ln.error(f"{key} has {len(tok) - 1} values", expected=f"exactly one value in {unit}")
            if key in cur.scalars:
                raise ln.error(f"duplicate {key} in muscle {cur.name!r}", expected="each keyword once")
            if kind == "int":
                v = float(parse_ints(ln, tok[1:], f"an integer ({unit})")[0])
            else:
                v = parse_floats(ln, tok[1:], f"a number in {unit}")[0]
            lo, lo_open, hi, hi_open = SCALAR_RANGES[key]
            cur.scalars[key] = ln.check(v, key, lo=lo, lo_open=lo_open, hi=hi, hi_open=hi_open, unit=unit)
        else:
            raise ln.error(f"unknown keyword {key!r} in muscle {cur.name!r}",
                           expected="a ChristophyMuscle.txt keyword (points, groups, wrapobject, parameters, endmuscle)")
    if cur is not None:
        raise LSSInputError(path, f"end of file inside muscle {cur.name!r} begun on line {cur.line.number}",
                            line=len(lines), expected="'endmuscle'")
    if not blocks:
        raise LSSInputError(path, "no muscle blocks", expected="at least one 'beginmuscle ... endmuscle'")
    return blocks


def _fascicle(b: _Block, path: Path) -> Fascicle:
    if not b.name.endswith(("_r", "_l")):
        raise b.line.error(f"muscle name {b.name!r} has no side suffix", expected="a name ending '_r' or '_l'")
    group = group_of(b.name)
    if group is None:
        raise b.line.error(f"muscle name {b.name!r} has no known group prefix",
                           expected=f"a prefix of {[p for p, _ in GROUP_PREFIXES]}")
    for w in b.wraps:
        if not (w.range_i == w.range_j == -1 or 1 <= w.range_i < w.range_j <= len(b.points)):
            raise b.line.error(f"wrap {w.name} range {w.range_i} {w.range_j} outside the {len(b.points)}-point path",
                               expected="'-1 -1' or 1 <= i < j <= n_points")
    kinds = point_kinds(len(b.points))
    pts = tuple(PathPoint(REFERENCE_TO_PROJECT_BODY[seg], xyz, k) for (xyz, seg, _), k in zip(b.points, kinds))
    s = b.scalars
    raw = {k: Quantity(v, SCALAR_KEYWORDS[k][0]) for k, v in s.items() if k not in _TYPED}
    raw["pennation_angle"] = Quantity(s["pennation_angle"], "deg")
    return Fascicle(name=b.name, side="R" if b.name.endswith("_r") else "L", group=group, points=pts,
                    wrap=tuple(b.wraps), max_force_N=s["max_force"], optimal_fibre_length_m=s["optimal_fiber_length"],
                    tendon_slack_length_m=s["tendon_slack_length"], pennation_rad=math.radians(s["pennation_angle"]),
                    fibre_ratio=s["fiberRatio"], raw=raw, source_name=b.name, declared_groups=tuple(b.groups))


def mirror_segment_fascicle(f: Fascicle, name: str, side: str, why: str) -> Fascicle:
    """Mirror a segment-frame fascicle about the sagittal plane (REF z → −z; humerus and Chest swap)."""
    return mirror_fascicle(f, 2, MIRROR_BODY, MIRROR_WRAP, name, side, f.corrections + (why,))


def world_mean_z(f: Fascicle, translation_z: dict[str, float]) -> float:
    """Mean REF world z (right positive) of a segment-frame fascicle."""
    return float(np.mean([p.position_m[2] + translation_z[p.body] for p in f.points]))


def read_christophy_muscles(path: str | Path, skeleton: ReferenceSkeleton | None,
                            correct_sides: bool = True) -> MuscleSet:
    """Parse ``ChristophyMuscle.txt`` into a reference-segment-frame :class:`MuscleSet` (see module doc).

    ``skeleton``: the reference body table (:func:`~preprocessing.muscles.reference_skeleton.load_reference_bodies`),
    whose segment translations decide the geometric side of each block; needed when ``correct_sides``."""
    path = Path(path)
    blocks = _parse_blocks(path)
    first_of: dict[str, int] = {}
    for b in blocks:
        if b.name in first_of:
            raise b.line.error(f"duplicate muscle name {b.name!r} (first on line {first_of[b.name]})",
                               expected="unique names")
        first_of[b.name] = b.line.number
    fas = {b.name: _fascicle(b, path) for b in blocks}
    if not correct_sides:
        return MuscleSet(tuple(fas.values()), "reference_segment", str(path))

    if skeleton is None:
        raise ValueError("the side correction needs the reference body table (skeleton)")
    tz = {b.body: float(b.translation_m[2]) for b in skeleton.bodies}
    geo_side = {}
    for n, f in fas.items():
        z = world_mean_z(f, tz)
        geo_side[n] = f.side if abs(z) < SIDE_TOLERANCE_M else ("R" if z > 0 else "L")
    notes = []
    out: dict[str, Fascicle] = {}
    for n, f in fas.items():
        if geo_side[n] == f.side:
            out[n] = f
            continue
        base = strip_side(n)
        partner_name = base + ("_l" if f.side == "R" else "_r")
        partner = fas.get(partner_name)
        if partner is not None and geo_side[partner_name] != partner.side:
            # both mis-sided: the names are swapped
            new_name = base + ("_r" if geo_side[n] == "R" else "_l")
            why = (f"{n}: geometry lies on the {'right' if geo_side[n] == 'R' else 'left'} (REF world z "
                   f"{world_mean_z(f, tz):+.4f} m); renamed {new_name}, side {geo_side[n]} (name defect of ChristophyMuscle.txt)")
            out[new_name] = replace(f, name=new_name, side=geo_side[n], corrections=f.corrections + (why,))
        elif partner is not None and np.allclose(partner.positions_m, f.positions_m, atol=1e-9, rtol=0) \
                and partner.bodies == f.bodies:
            why = (f"{n}: block is a copy of {partner_name} (lies on the "
                   f"{'right' if geo_side[n] == 'R' else 'left'}); rebuilt as the mirror image of {partner_name} "
                   f"(z -> -z, r_humerus <-> l_humerus, Chest_r <-> Chest_l) keeping its own parameters (copy defect of ChristophyMuscle.txt)")
            mirrored = mirror_segment_fascicle(partner, n, f.side, why)
            out[n] = replace(f, points=mirrored.points, wrap=mirrored.wrap, corrections=mirrored.corrections)
        else:
            raise _side_error(path, n, f"geometry lies on side {geo_side[n]} but the name says {f.side}, and no "
                              f"consistent correction exists (partner {partner_name} "
                              f"{'missing' if partner is None else 'correctly sided and different'})")
        new = out[list(out)[-1]]
        clash = new.name in fas and new.name != n and geo_side[new.name] == fas[new.name].side
        if clash:
            raise _side_error(path, n, f"side correction would duplicate the name {new.name}")
        notes.append(new.corrections[-1])
    # order: file order, with renamed fascicles at the file position of their source block
    ordered = tuple(out.values())
    return MuscleSet(ordered, "reference_segment", str(path), tuple(notes))


def _side_error(path: Path, name: str, problem: str) -> LSSInputError:
    return LSSInputError(path, problem, location=f"muscle {name}",
                         expected="side suffix consistent with the geometry (REF z > 0 right)")
