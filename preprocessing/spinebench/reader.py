"""Reader of SpineBench test files (farghea/SpineBench, CC BY-NC 4.0; format ``bench/SCHEMA.md``).

One experimental test per JSON file ``bench/tests/<category>/<id>.json``: the source study, the
specimen levels and condition, the measured quantity, the protocol (``how_to_simulate``), the data
rows (mean / SD / range / median ... with the load and, per row, the level and side) and the pass
rule. :func:`read_test` returns a frozen :class:`SpineBenchTest`; every reference number is stored
in SI units (rad, Pa, m, N, N m, and their ratios; ``%`` as a fraction) with the conversion factor of
the file's unit kept so outputs can be shown in the study's own unit. A file whose unit is not one
of :data:`UNITS` is read with ``unit_si = None`` (its numbers unconverted); the mapping then marks it
not applicable. A malformed file raises :class:`LSSInputError` naming the file and the field as a
JSON path (``data[3].sd``).

The pass rule is kept verbatim and parsed into a :class:`PassRule` (the first criterion of the
text that has a recognised form; see :func:`parse_pass_rule`).
"""
from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

from preprocessing.core.errors import LSSInputError

#: the in vitro categories the passive model can answer
CATEGORIES = ("fe_rom_lumbar_fsu", "fe_rom_lumbar_multi", "fe_idp_invitro", "fe_facet", "fe_compression_stiffness")

#: file unit -> (SI unit, factor: SI value = factor × file value)
UNITS = {
    "deg": ("rad", math.pi / 180.0),
    "mpa": ("Pa", 1.0e6),
    "kpa": ("Pa", 1.0e3),
    "n": ("N", 1.0),
    "nm": ("N m", 1.0),
    "mm": ("m", 1.0e-3),
    "%": ("1", 0.01),
    "deg/nm": ("rad/(N m)", math.pi / 180.0),
    "kpa/n": ("Pa/N", 1.0e3),
    "mpa/kn": ("Pa/N", 1.0e3),
    "n/nm": ("N/(N m)", 1.0),
    "mpa/deg": ("Pa/rad", 1.0e6 * 180.0 / math.pi),
    "kpa/nm": ("Pa/(N m)", 1.0e3),
}

#: statistics of a data row that are numbers in the file's unit (converted to SI)
STAT_FIELDS = ("mean", "sd", "min", "max", "median", "sem", "mad", "q1", "q3", "ci95_lo", "ci95_hi")
_STAT_ALIASES = {"ci95_low": "ci95_lo", "ci95_high": "ci95_hi"}


@dataclass(frozen=True)
class Source:
    short: str
    authors: str
    year: int
    journal: str
    doi: str
    n: int | None
    sample: str

    @property
    def citation(self) -> str:
        doi = f", doi:{self.doi}" if self.doi else ""
        return f"{self.authors} ({self.year}) {self.journal}{doi}"


@dataclass(frozen=True)
class Quantity:
    name: str
    definition: str
    unit: str                # the file's unit (shown at the edges)
    unit_si: str | None      # None: unit not understood (numbers kept unconverted)
    factor: float            # SI value = factor × file value (1.0 if unit_si is None)


@dataclass(frozen=True)
class Protocol:
    summary: str
    how_to_simulate: tuple[str, ...]
    notes: str


@dataclass(frozen=True)
class DataRow:
    index: int
    x: str                   # direction / condition label (``flexion``, ``lateral_bending_total``, ...)
    load: str                # the load as written (``7.5 Nm``, ``4.7 Nm + 400 N axial preload``)
    level: str | None        # per-row level label, if given
    side: str | None         # per-row side label, if given
    n: int | None
    moment_Nm: float | None  # explicit per-row moment [N m], if given
    stats: tuple             # ((name, SI value), ...) for the STAT_FIELDS present and not null

    def stat(self, name: str) -> float | None:
        return dict(self.stats).get(name)


@dataclass(frozen=True)
class PassRule:
    text: str
    kind: str                # sd | mad | range | iqr | ci95 | tolerance | relative | factor | upper | abs_max | unparsed
    k: float = 1.0           # multiple of SD / MAD; relative fraction; factor
    abs_tol: float = 0.0     # absolute tolerance [SI] of ``tolerance`` rules
    rel_tol: float = 0.0     # relative tolerance of ``tolerance`` rules
    centre: str = "mean"     # mean | median | value
    sd_from_sem: float = 0.0  # SD = SEM × this (``SD = SEM*sqrt(16)``), 0: not used


@dataclass(frozen=True)
class SpineBenchTest:
    path: str
    id: str
    title: str
    category: str
    subcategory: str
    region: str
    levels: tuple[str, ...]
    condition: str
    quantity: Quantity
    source: Source
    protocol: Protocol
    data: tuple[DataRow, ...]
    pass_rule: PassRule
    combine_group: str
    tags: tuple[str, ...]


# ------------------------------------------------------------------------------------- helpers
class _Fields:
    """Typed access to a JSON object with errors naming the file and the JSON path."""

    def __init__(self, path: Path, obj, where: str):
        self.path, self.obj, self.where = path, obj, where
        if not isinstance(obj, dict):
            raise LSSInputError(path, f"{type(obj).__name__} instead of an object", location=where or "top level",
                                expected="a JSON object")

    def _loc(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def get(self, key: str, types, required: bool = True, default=None):
        if key not in self.obj:
            if required:
                raise LSSInputError(self.path, "missing field", location=self._loc(key),
                                    expected=f"field {key!r} ({_names(types)})")
            return default
        v = self.obj[key]
        if v is None and not required:
            return default
        if isinstance(v, bool) or not isinstance(v, types):
            raise LSSInputError(self.path, f"wrong type {type(v).__name__} ({v!r:.60})", location=self._loc(key),
                                expected=_names(types))
        if isinstance(v, float) and not math.isfinite(v):
            raise LSSInputError(self.path, f"non-finite number {v!r}", location=self._loc(key),
                                expected="a finite number")
        return v

    def number(self, key: str, required: bool = False) -> float | None:
        v = self.get(key, (int, float), required=required)
        return None if v is None else float(v)

    def child(self, key: str) -> "_Fields":
        return _Fields(self.path, self.get(key, dict), self._loc(key))


def _names(types) -> str:
    types = types if isinstance(types, tuple) else (types,)
    names = {int: "integer", float: "number", str: "string", list: "list", dict: "object"}
    return " or ".join(names.get(t, t.__name__) for t in types)


def unit_to_si(unit: str) -> tuple[str | None, float]:
    """(SI unit, factor) of a SpineBench unit string; (None, 1.0) if not understood."""
    key = re.sub(r"\s+", "", unit.strip().lower()).replace("n·m", "nm").replace("n m", "nm")
    if key in UNITS:
        return UNITS[key]
    return None, 1.0


def _pct(text: str) -> float:
    return float(text) / 100.0


def parse_pass_rule(text: str, factor: float) -> PassRule:
    """The first recognised criterion of a pass-rule text; ``factor`` converts absolute tolerances
    written in the test's unit (or in a unit named in the rule: deg, MPa, kPa) to SI."""
    t = text.replace("±", "+-").replace("+/-", "+-").replace("\u2264", "<=").replace(" ", "")
    tl = t.lower()
    unit_factor = {"deg": math.pi / 180.0, "mpa": 1.0e6, "kpa": 1.0e3, "mm": 1.0e-3, "n": 1.0}
    m = re.search(r"\|model-(mean|median|value)\|<=max\(([\d.]+)(deg|mpa|kpa|mm|n)?,([\d.]+)%", tl)
    if m:
        f = unit_factor.get(m.group(3), factor) if m.group(3) else factor
        return PassRule(text, "tolerance", abs_tol=float(m.group(2)) * f, rel_tol=_pct(m.group(4)),
                        centre=m.group(1))
    m = re.search(r"\|model-(mean|median|value)\|<=([\d.]+)(deg|mpa|kpa|mm)", tl)
    if m:
        return PassRule(text, "tolerance", abs_tol=float(m.group(2)) * unit_factor[m.group(3)], centre=m.group(1))
    m = re.search(r"\|change\|<=([\d.]+)(deg|mpa|kpa|mm)", tl)
    if m:
        return PassRule(text, "abs_max", abs_tol=float(m.group(1)) * unit_factor[m.group(2)], centre="value")
    if re.search(r"inside(the)?mean\+-1sdcorridor", tl):
        return PassRule(text, "sd", k=1.0)
    m = re.search(r"\|model-(mean|median)\|<=([\d.]+)?mad", tl)
    if m:
        return PassRule(text, "mad", k=float(m.group(2) or 1.0), centre=m.group(1))
    m = re.search(r"\|model-mean\|<=([\d.]+)?sd", tl)
    if m:
        sem = re.search(r"sd=sem\*sqrt\((\d+)\)", tl)
        range_fallback = "min<=model<=max" in tl
        return PassRule(text, "sd", k=float(m.group(1) or 1.0), sd_from_sem=math.sqrt(float(sem.group(1))) if sem else 0.0,
                        centre="mean|range" if range_fallback else "mean")
    if re.search(r"ci95_lo[a-z]*<=model<=ci95_hi", tl):
        return PassRule(text, "ci95")
    if "q1<=model<=q3" in tl:
        return PassRule(text, "iqr")
    if "min<=model<=max" in tl or "within[min,max]" in tl:
        return PassRule(text, "range")
    m = re.search(r"\|model-(mean|median|value)\|<=([\d.]+)%", tl)
    if m:
        return PassRule(text, "relative", k=_pct(m.group(2)), centre=m.group(1))
    m = re.search(r"within\+-([\d.]+)%of(?:the)?(mean|median)", tl)
    if m:
        return PassRule(text, "relative", k=_pct(m.group(1)), centre=m.group(2))
    m = re.search(r"within\+-([\d.]+)%", tl)
    if m:
        return PassRule(text, "relative", k=_pct(m.group(1)), centre="mean")
    m = re.search(r"withinfactor([\d.]+)", tl)
    if m:
        return PassRule(text, "factor", k=float(m.group(1)))
    m = re.search(r"<=reportedvalue\+([\d.]+)%", tl)
    if m:
        return PassRule(text, "upper", k=_pct(m.group(1)))
    return PassRule(text, "unparsed")


# ---------------------------------------------------------------------------------------- read
def read_test(path: str | Path) -> SpineBenchTest:
    """Read and validate one SpineBench test file."""
    path = Path(path)
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise LSSInputError(path, "file not found") from None
    except json.JSONDecodeError as exc:
        raise LSSInputError(path, f"invalid JSON: {exc.msg}", line=exc.lineno, expected="a JSON object") from None
    top = _Fields(path, obj, "")
    tid = top.get("id", str)
    category = top.get("category", str)
    levels = top.get("levels", list)
    for i, lv in enumerate(levels):
        if not isinstance(lv, str):
            raise LSSInputError(path, f"wrong type {type(lv).__name__}", location=f"levels[{i}]", expected="string")
    q = top.child("quantity")
    unit = q.get("unit", str)
    unit_si, factor = unit_to_si(unit)
    quantity = Quantity(q.get("name", str), q.get("definition", str, required=False, default=""), unit, unit_si,
                        factor)
    s = top.child("source")
    n = s.get("n", (int, str), required=False)
    source = Source(s.get("short", str), s.get("authors", str, required=False, default=""), s.get("year", int),
                    s.get("journal", str, required=False, default=""), s.get("doi", str, required=False, default=""),
                    n if isinstance(n, int) else None, s.get("sample", str, required=False, default=""))
    p = top.child("protocol")
    how = p.get("how_to_simulate", list)
    for i, h in enumerate(how):
        if not isinstance(h, str):
            raise LSSInputError(path, f"wrong type {type(h).__name__}", location=f"protocol.how_to_simulate[{i}]",
                                expected="string")
    protocol = Protocol(p.get("summary", str, required=False, default=""), tuple(how),
                        p.get("notes", str, required=False, default=""))
    rows = top.get("data", list)
    if not rows:
        raise LSSInputError(path, "no data rows", location="data", expected="at least one row")
    data = tuple(_row(path, i, r, factor) for i, r in enumerate(rows))
    pr = top.child("pass_rule")
    rule = parse_pass_rule(pr.get("rule", str), factor)
    tags = top.get("tags", list, required=False, default=[])
    return SpineBenchTest(str(path), tid, top.get("title", str), category, top.get("subcategory", str, False, ""),
                          top.get("region", str, False, ""), tuple(levels), top.get("condition", str, False, ""),
                          quantity, source, protocol, data, rule, top.get("combine_group", str, False, ""),
                          tuple(str(t) for t in tags))


def _row(path: Path, i: int, obj, factor: float) -> DataRow:
    f = _Fields(path, obj, f"data[{i}]")
    stats = []
    for key, value in obj.items() if isinstance(obj, dict) else ():
        name = _STAT_ALIASES.get(key, key)
        if name in STAT_FIELDS:
            v = f.number(key)
            if v is not None:
                stats.append((name, v * factor))
    for key in ("mean", "sd"):
        if key not in obj:
            raise LSSInputError(path, "missing field", location=f"data[{i}].{key}", expected="a number or null")
    m = f.number("moment_Nm")
    if m is None:
        m = f.number("moment_nm")
    n = f.get("n", (int, float), required=False)
    return DataRow(i, f.get("x", str), f.get("load", str), f.get("level", str, required=False),
                   f.get("side", str, required=False), None if n is None else int(n), m, tuple(stats))


def read_tests(root: str | Path, categories=CATEGORIES) -> list[SpineBenchTest]:
    """Every test of the categories under ``root`` (the folder holding ``bench/``), sorted by id."""
    root = Path(root)
    out = []
    for c in categories:
        folder = root / "bench" / "tests" / c
        if not folder.is_dir():
            raise LSSInputError(folder, "category folder not found", expected=f"bench/tests/{c}/ with test files")
        for f in sorted(folder.glob("*.json")):
            t = read_test(f)
            if t.category != c:
                raise LSSInputError(f, f"category {t.category!r} in folder {c!r}", location="category",
                                    expected=c)
            out.append(t)
    return sorted(out, key=lambda t: t.id)
