"""Muscle data types shared by the whole project (importers, registration, model completion, export).

All objects are frozen; "changing" one returns a new object (``dataclasses.replace`` or the
helpers below). Positions are float64 metres in the frame named by ``MuscleSet.frame``.

Canonical body names
--------------------
The reference (Christophy 2012 / ArtiSynth port) segment names map to project body names:

=================  ============
reference segment  project body
=================  ============
``lumbar1..5``     ``L1..L5``
``torso``          ``thorax``
``sacrum``         ``sacrum``
``pelvis``         ``pelvis``
``Abdomen``        ``abdomen``
``r_humerus``      ``humerus_r``
``l_humerus``      ``humerus_l``
=================  ============

Further project bodies (auxiliary bodies added by the model completion) are allowed in
:class:`PathPoint` as long as they are non-empty identifiers; the names above are the ones the
reference importer produces.

Frames (``MuscleSet.frame``)
----------------------------
``reference_segment``  point coordinates as in ``ChristophyMuscle.txt``: OpenSim segment frame,
                       REF axes (x anterior, y superior, z right).
``reference_world``    REF world = segment + segment translation (``LumbarSpineBaseDemo.java``
                       placements of amir-abdi/artisynth-rl), REF axes.
``reference_tgt_axes`` REF world rotated into target axes by R (x anterior, y left, z superior),
                       no registration yet.
``target``             target (Visible Human) world = body-local coordinates, after registration.

Point kinds
-----------
``origin`` is the first point of the path in file order, ``insertion`` the last and ``via``
every point in between. The file order is kept (in ``ChristophyMuscle.txt`` it is *not* consistently caudal first: ``Ps_*``
list the lumbar point first, ``QL_post_*`` the pelvis point).

Groups
------
Paper Table 2 abbreviations (``GROUPS``); ``TA`` (transversus abdominis) is added by the model
completion and does not occur in the reference file.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Callable, Iterable, Mapping

import numpy as np

REFERENCE_TO_PROJECT_BODY: Mapping[str, str] = MappingProxyType({
    "lumbar1": "L1", "lumbar2": "L2", "lumbar3": "L3", "lumbar4": "L4", "lumbar5": "L5",
    "torso": "thorax", "sacrum": "sacrum", "pelvis": "pelvis", "Abdomen": "abdomen",
    "r_humerus": "humerus_r", "l_humerus": "humerus_l",
})
PROJECT_TO_REFERENCE_BODY: Mapping[str, str] = MappingProxyType({v: k for k, v in REFERENCE_TO_PROJECT_BODY.items()})
PROJECT_BODIES: tuple[str, ...] = tuple(REFERENCE_TO_PROJECT_BODY.values())
MIRROR_BODY: Mapping[str, str] = MappingProxyType({"humerus_r": "humerus_l", "humerus_l": "humerus_r"})

GROUPS: tuple[str, ...] = ("QL", "PM", "MF", "IT", "IL", "LT", "LL", "RA", "IO", "EO", "LD", "TA")
GROUP_NAMES: Mapping[str, str] = MappingProxyType({
    "QL": "quadratus lumborum", "PM": "psoas major", "MF": "multifidus",
    "IT": "iliocostalis lumborum pars thoracis", "IL": "iliocostalis lumborum pars lumborum",
    "LT": "longissimus thoracis pars thoracis", "LL": "longissimus thoracis pars lumborum",
    "RA": "rectus abdominis", "IO": "internal oblique", "EO": "external oblique",
    "LD": "latissimus dorsi", "TA": "transversus abdominis",
})
SIDES: tuple[str, ...] = ("R", "L")
POINT_KINDS: tuple[str, ...] = ("origin", "via", "insertion")
FRAMES: tuple[str, ...] = ("reference_segment", "reference_world", "reference_tgt_axes", "target")

_IDENT = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def _frozen_vec3(v) -> np.ndarray:
    a = np.array(v, dtype=np.float64).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"position must be 3 finite numbers, got {v!r}")
    a.setflags(write=False)
    return a


def point_kinds(n: int) -> tuple[str, ...]:
    """Kinds of an n-point path in order: origin, via..., insertion."""
    if n < 2:
        raise ValueError(f"a muscle path needs at least 2 points, got {n}")
    return ("origin",) + ("via",) * (n - 2) + ("insertion",)


@dataclass(frozen=True, eq=False)
class PathPoint:
    """One path point: the body it is fixed to, its position (m, frame of the owning MuscleSet), kind."""

    body: str
    position_m: np.ndarray
    kind: str

    def __post_init__(self) -> None:
        if not isinstance(self.body, str) or not _IDENT.match(self.body):
            raise ValueError(f"bad body name {self.body!r}")
        if self.kind not in POINT_KINDS:
            raise ValueError(f"bad point kind {self.kind!r}, expected one of {POINT_KINDS}")
        object.__setattr__(self, "position_m", _frozen_vec3(self.position_m))

    def moved(self, position_m, body: str | None = None) -> "PathPoint":
        return PathPoint(self.body if body is None else body, position_m, self.kind)

    def __repr__(self) -> str:
        p = self.position_m
        return f"PathPoint({self.body}, ({p[0]:.6f}, {p[1]:.6f}, {p[2]:.6f}), {self.kind})"


@dataclass(frozen=True)
class WrapRef:
    """A path-wrap reference as in the OpenSim file: wrap object name and point range (-1 -1 = whole path).

    The wrap geometry itself is in neither ``ChristophyMuscle.txt`` nor the ArtiSynth port's Java files;
    it belongs to the original OpenSim model of Christophy et al. (2012)."""

    name: str
    range_i: int
    range_j: int


@dataclass(frozen=True)
class Quantity:
    """A scalar with its unit (for the reference keywords kept verbatim in ``Fascicle.raw``)."""

    value: float
    unit: str


@dataclass(frozen=True, eq=False)
class Fascicle:
    """One muscle fascicle (a musculotendon path with its parameters).

    ``name`` is the project name (file name with the side suffix corrected from geometry where the
    file is wrong); ``source_name`` the name as written in the source file. ``corrections`` lists
    what the importer changed relative to the file, in words.
    """

    name: str
    side: str
    group: str
    points: tuple[PathPoint, ...]
    wrap: tuple[WrapRef, ...] = ()
    max_force_N: float = float("nan")
    optimal_fibre_length_m: float = float("nan")
    tendon_slack_length_m: float = float("nan")
    pennation_rad: float = 0.0
    fibre_ratio: float = float("nan")
    raw: Mapping[str, Quantity] = field(default_factory=dict)
    source_name: str = ""
    declared_groups: tuple[str, ...] = ()
    corrections: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.side not in SIDES:
            raise ValueError(f"{self.name}: bad side {self.side!r}, expected one of {SIDES}")
        if self.group not in GROUPS:
            raise ValueError(f"{self.name}: bad group {self.group!r}, expected one of {GROUPS}")
        pts = tuple(self.points)
        if len(pts) < 2:
            raise ValueError(f"{self.name}: a fascicle needs at least 2 path points")
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "wrap", tuple(self.wrap))
        object.__setattr__(self, "raw", MappingProxyType(dict(self.raw)))
        object.__setattr__(self, "declared_groups", tuple(self.declared_groups))
        object.__setattr__(self, "corrections", tuple(self.corrections))
        if not self.source_name:
            object.__setattr__(self, "source_name", self.name)

    @property
    def n_points(self) -> int:
        return len(self.points)

    @property
    def positions_m(self) -> np.ndarray:
        """(n, 3) copy of the point positions."""
        return np.array([p.position_m for p in self.points])

    @property
    def bodies(self) -> tuple[str, ...]:
        return tuple(p.body for p in self.points)

    @property
    def base_name(self) -> str:
        """Name without the ``_r``/``_l`` side suffix."""
        return strip_side(self.name)

    def path_length_m(self) -> float:
        """Polyline length (meaningful only in a world frame)."""
        return float(np.linalg.norm(np.diff(self.positions_m, axis=0), axis=1).sum())

    def with_points(self, points: Iterable[PathPoint], **changes) -> "Fascicle":
        return replace(self, points=tuple(points), **changes)


def mirror_fascicle(f: "Fascicle", axis: int, body_names: Mapping[str, str], wrap_names: Mapping[str, str],
                    name: str, side: str, corrections: tuple[str, ...]) -> "Fascicle":
    """The mirror image of ``f`` about the plane normal to coordinate ``axis`` (0, 1, 2) of its frame:
    points reflected, bodies and wrap surfaces renamed by the given maps (names not in a map are kept),
    with the given name, side and correction notes."""
    flip = np.ones(3)
    flip[axis] = -1.0
    pts = tuple(PathPoint(body_names.get(p.body, p.body), p.position_m * flip, p.kind) for p in f.points)
    wrap = tuple(WrapRef(wrap_names.get(w.name, w.name), w.range_i, w.range_j) for w in f.wrap)
    return replace(f, name=name, side=side, points=pts, wrap=wrap, corrections=corrections)


def strip_side(name: str) -> str:
    return name[:-2] if name.endswith(("_r", "_l")) else name


@dataclass(frozen=True, eq=False)
class MuscleSet:
    """An ordered set of fascicles in one frame, with provenance and importer notes."""

    fascicles: tuple[Fascicle, ...]
    frame: str
    source: str = ""
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.frame not in FRAMES:
            raise ValueError(f"bad frame {self.frame!r}, expected one of {FRAMES}")
        fas = tuple(self.fascicles)
        names = [f.name for f in fas]
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise ValueError(f"duplicate fascicle names: {dup}")
        object.__setattr__(self, "fascicles", fas)
        object.__setattr__(self, "notes", tuple(self.notes))

    # --- access ---------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.fascicles)

    def __iter__(self):
        return iter(self.fascicles)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fascicles)

    def __getitem__(self, name: str) -> Fascicle:
        for f in self.fascicles:
            if f.name == name:
                return f
        raise KeyError(name)

    def select(self, group: str | None = None, side: str | None = None) -> "MuscleSet":
        fs = tuple(f for f in self.fascicles
                   if (group is None or f.group == group) and (side is None or f.side == side))
        return replace(self, fascicles=fs)

    def count_by_group(self, side: str | None = None) -> dict[str, int]:
        out: dict[str, int] = {}
        for f in self.fascicles:
            if side is None or f.side == side:
                out[f.group] = out.get(f.group, 0) + 1
        return {g: out[g] for g in GROUPS if g in out}

    def count_by_side(self) -> dict[str, int]:
        return {s: sum(f.side == s for f in self.fascicles) for s in SIDES}

    def n_points(self, side: str | None = None) -> int:
        return sum(f.n_points for f in self.fascicles if side is None or f.side == side)

    def body_use_counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for f in self.fascicles:
            for p in f.points:
                out[p.body] = out.get(p.body, 0) + 1
        return out

    def wrap_counts(self) -> dict[str, int]:
        """Number of fascicles referencing each wrap object."""
        out: dict[str, int] = {}
        for f in self.fascicles:
            for w in {w.name for w in f.wrap}:
                out[w] = out.get(w, 0) + 1
        return out

    @property
    def corrections(self) -> tuple[str, ...]:
        return tuple(c for f in self.fascicles for c in f.corrections)

    # --- transformation -------------------------------------------------------------------
    def map_points(self, fn: Callable[[Fascicle, int, PathPoint], PathPoint], frame: str,
                   note: str | None = None) -> "MuscleSet":
        """New set with every point replaced by ``fn(fascicle, index, point)``, in ``frame``."""
        fs = tuple(f.with_points(fn(f, i, p) for i, p in enumerate(f.points)) for f in self.fascicles)
        return MuscleSet(fs, frame, self.source, self.notes + ((note,) if note else ()))

    def transformed(self, fn_by_body: Callable[[str, np.ndarray], np.ndarray], frame: str,
                    note: str | None = None) -> "MuscleSet":
        """Apply a vectorised per-body map ``fn_by_body(body, (n,3) positions) -> (n,3)``."""
        table = self.to_frame()
        xyz = table[["x_m", "y_m", "z_m"]].to_numpy(copy=True)
        for body, idx in table.groupby("body").indices.items():
            xyz[idx] = fn_by_body(body, xyz[idx])
        table[["x_m", "y_m", "z_m"]] = xyz
        out = MuscleSet.from_frame(table, frame=frame, source=self.source)
        return replace(out, notes=self.notes + ((note,) if note else ()))

    # --- tables ---------------------------------------------------------------------------
    TABLE_COLUMNS = ("fascicle", "side", "group", "point_index", "n_points", "body", "kind", "x_m", "y_m",
                     "z_m", "max_force_N", "optimal_fibre_length_m", "tendon_slack_length_m", "pennation_rad",
                     "fibre_ratio", "wrap", "source_name", "declared_groups", "corrections", "raw")

    def to_frame(self):
        """Long pandas table, one row per path point; fascicle-level values repeated on each row.

        ``wrap`` is ``name:i:j`` joined by ``;``; ``raw`` is JSON ``{keyword: [value, unit]}``;
        ``corrections`` and ``declared_groups`` are joined by `` | ``.
        """
        import pandas as pd

        rows = []
        for f in self.fascicles:
            wrap = ";".join(f"{w.name}:{w.range_i}:{w.range_j}" for w in f.wrap)
            raw = json.dumps({k: [q.value, q.unit] for k, q in f.raw.items()}, sort_keys=True)
            for i, p in enumerate(f.points):
                rows.append((f.name, f.side, f.group, i, f.n_points, p.body, p.kind, *p.position_m.tolist(),
                             f.max_force_N, f.optimal_fibre_length_m, f.tendon_slack_length_m, f.pennation_rad,
                             f.fibre_ratio, wrap, f.source_name, " | ".join(f.declared_groups),
                             " | ".join(f.corrections), raw))
        return pd.DataFrame(rows, columns=list(self.TABLE_COLUMNS))

    @classmethod
    def from_frame(cls, table, frame: str, source: str = "") -> "MuscleSet":
        """Inverse of :meth:`to_frame` (fascicle order = first appearance; points sorted by index)."""
        missing = [c for c in ("fascicle", "side", "group", "point_index", "body", "kind", "x_m", "y_m", "z_m")
                   if c not in table.columns]
        if missing:
            raise ValueError(f"muscle table lacks columns {missing}")
        fascicles = []
        for name, g in table.groupby("fascicle", sort=False):
            g = g.sort_values("point_index")
            first = g.iloc[0]
            xyz = g[["x_m", "y_m", "z_m"]].to_numpy(dtype=float)
            pts = tuple(PathPoint(str(b), xyz[k], str(kd)) for k, (b, kd) in enumerate(zip(g["body"], g["kind"])))

            def get(col, default=float("nan")):
                return first[col] if col in g.columns and not _isnan(first[col]) else default

            wrap_s = get("wrap", "")
            wrap = tuple(WrapRef(a, int(i), int(j)) for a, i, j in
                         (w.split(":") for w in str(wrap_s).split(";") if w)) if wrap_s else ()
            raw_s = get("raw", "")
            raw = {k: Quantity(float(v[0]), str(v[1])) for k, v in json.loads(raw_s).items()} if raw_s else {}
            split = lambda s: tuple(x for x in str(s).split(" | ") if x) if s else ()  # noqa: E731
            fascicles.append(Fascicle(
                name=str(name), side=str(first["side"]), group=str(first["group"]), points=pts, wrap=wrap,
                max_force_N=float(get("max_force_N")), optimal_fibre_length_m=float(get("optimal_fibre_length_m")),
                tendon_slack_length_m=float(get("tendon_slack_length_m")), pennation_rad=float(get("pennation_rad", 0.0)),
                fibre_ratio=float(get("fibre_ratio")), raw=raw, source_name=str(get("source_name", name)),
                declared_groups=split(get("declared_groups", "")), corrections=split(get("corrections", ""))))
        return cls(tuple(fascicles), frame, source)


def _isnan(v) -> bool:
    try:
        return bool(np.isnan(v))
    except TypeError:
        return v is None
