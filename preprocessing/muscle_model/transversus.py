"""Transversus abdominis (TA): 10 fascicles per side from anatomical origins to the abdominal plate.

The reference file (Christophy 2012) has no TA; the paper took it from Bayoglu et al. (2017), whose
element coordinates are not available here. TA is therefore constructed on the target geometry from
its anatomical origins (``data/transversus_abdominis.csv``, each fact with a ``source``):

* **costal** (4): inner surface of the lower costal cartilages = points on the inferior border of the
  substitute thorax's sternum/costal-cartilage component, spread laterally to the lowest
  costal-margin point (thorax body);
* **thoracolumbar fascia** (3): through the fascia to the transverse-process tips of L1–L3 (the bony
  anchor of the fascia's middle layer; vertebra body);
* **iliac crest** (3): inner lip of the anterior two thirds of the iliac crest (pelvis body).

Insertion: the right margin of the abdominal plate (AP_IAP, Table 1 row 1), in the plate's y–z
plane; insertion heights are spread over the plate in the order of the origin heights, so upper
fascicles run about horizontally and lower ones inferomedially (Urquhart et al. 2005). Fascicles with
a posterior origin (x < 0: the fascia fascicles and the posterior crest ones) get one via point on
the lateral abdominal wall (half-width of the iliac crests, mid-way in x and z) attached to the
plate. Distribution over regions, the via rule, PCSA split and fibre ratio are modelling choices and
flagged "not sourced" in the data table. Everything here is built for the right side (y < 0); the
left side is its mirror image (:mod:`preprocessing.muscle_model.completion`).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from preprocessing.core.errors import MAX_COORDINATE_M, LSSInputError, check_number
from preprocessing.core.tables import Column, TableSchema, read_table
from preprocessing.muscle_model.auxiliary_bodies import AuxiliaryBody
from preprocessing.muscles.muscle_set import Fascicle, PathPoint, Quantity

BAND_M = 0.002


@dataclass(frozen=True)
class TAParameter:
    name: str
    value: str
    unit: str
    source: str

    @property
    def sourced(self) -> bool:
        return not self.source.lower().startswith("not sourced")

    def as_float(self) -> float:
        return float(self.value)


#: ``data/transversus_abdominis.csv``: one row per parameter (text value, unit, source).
TA_SCHEMA = TableSchema("TA parameter table", (
    Column("parameter", unique=True), Column("value"), Column("unit"), Column("source")))


@dataclass(frozen=True)
class TAParameterSpec:
    """What one TA parameter must hold: ``kind`` int/float/text, its unit and (numbers) its range."""

    kind: str
    unit: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    required: bool = True
    choices: tuple[str, ...] = ()


#: Every parameter of the TA table. Ranges: fascicle counts 0-100 per region (the paper's TA has 10 per
#: side, Remus et al. 2023 Table 2); PCSA per side 0-200 cm^2 (the largest human muscles reach about
#: 200 cm^2); fibre ratio (0, 1] (fascicle / musculotendon length); pennation [0, 90) deg; the
#: fascia attachment height within the model's size. ``pcsa_split``: only the equal split is built.
TA_PARAMETERS: dict[str, TAParameterSpec] = {
    "fascicles_per_side": TAParameterSpec("int", "1", 1, 100),
    "costal_fascicles": TAParameterSpec("int", "1", 0, 100),
    "thoracolumbar_fascia_fascicles": TAParameterSpec("int", "1", 0, 100),
    "iliac_crest_fascicles": TAParameterSpec("int", "1", 0, 100),
    "pcsa_per_side_cm2": TAParameterSpec("float", "cm2", 0.0, 200.0, lo_open=True),
    "fibre_ratio": TAParameterSpec("float", "1", 0.0, 1.0, lo_open=True),
    "pennation_deg": TAParameterSpec("float", "deg", 0.0, 90.0, hi_open=True),
    "tlf_attachment_height_m": TAParameterSpec("float", "m", 0.0, MAX_COORDINATE_M, lo_open=True, required=False),
    "origin_regions": TAParameterSpec("text", "-", required=False),
    "fibre_orientation": TAParameterSpec("text", "-", required=False),
    "pcsa_split": TAParameterSpec("text", "-", required=False, choices=("equal",)),
    "insertion_body": TAParameterSpec("text", "-", required=False),
    "via_points": TAParameterSpec("text", "-", required=False),
}
_REGION_COUNTS = ("costal_fascicles", "thoracolumbar_fascia_fascicles", "iliac_crest_fascicles")


def _check_ta_value(path: Path, line: int, name: str, value: str, unit: str) -> None:
    spec = TA_PARAMETERS.get(name)
    if spec is None:
        raise LSSInputError(path, f"unknown TA parameter {name!r}", line=line, location="column parameter",
                            expected=f"one of {sorted(TA_PARAMETERS)}")
    if unit != spec.unit:
        raise LSSInputError(path, f"{name}: unit {unit!r}", line=line, location="column unit",
                            expected=f"{spec.unit!r}")
    if spec.kind == "text":
        if spec.choices and value not in spec.choices:
            raise LSSInputError(path, f"{name} = {value!r}", line=line, location="column value",
                                expected=" or ".join(repr(c) for c in spec.choices) + " (the split implemented)")
        return
    try:
        v = int(value) if spec.kind == "int" else float(value)
    except ValueError:
        raise LSSInputError(path, f"non-numeric {name} {value!r}", line=line, location="column value",
                            expected=("an integer" if spec.kind == "int" else "a number") + f" in {spec.unit}") from None
    check_number(v, name, lo=spec.lo, hi=spec.hi, lo_open=spec.lo_open, hi_open=spec.hi_open, unit=spec.unit,
                 file=path, line=line, location="column value")


def load_ta_parameters(path: str | Path) -> dict[str, TAParameter]:
    """Read the TA table (:data:`TA_SCHEMA`); every value checked against :data:`TA_PARAMETERS`, the region
    counts must add up to ``fascicles_per_side``. Errors name file, line and column."""
    path = Path(path)
    out, lines = {}, {}
    for i, row in read_table(path, TA_SCHEMA):
        name = row["parameter"]
        _check_ta_value(path, i, name, row["value"], row["unit"])
        out[name] = TAParameter(name, row["value"], row["unit"], row["source"])
        lines[name] = i
    missing = [k for k, spec in TA_PARAMETERS.items() if spec.required and k not in out]
    if missing:
        raise LSSInputError(path, f"parameter(s) {missing} missing", expected="one row per TA parameter")
    total = sum(int(out[k].value) for k in _REGION_COUNTS)
    if total != int(out["fascicles_per_side"].value):
        raise LSSInputError(path, f"the region counts {', '.join(_REGION_COUNTS)} add up to {total}",
                            line=lines["fascicles_per_side"], location="column value",
                            expected=f"fascicles_per_side = {total} or region counts adding up to "
                                     f"{out['fascicles_per_side'].value}")
    return out


# --- origin geometry (right side: y < 0) -------------------------------------------------------

def transverse_process_tip(vertices: np.ndarray, side: str = "R") -> np.ndarray:
    """Centroid of the vertices within 2 mm of the lateral extreme (the TP recipe of :mod:`preprocessing.registration.landmarks`)."""
    V = np.asarray(vertices, float)
    s = -1.0 if side == "R" else 1.0
    y = s * V[:, 1]
    return V[y > y.max() - BAND_M].mean(axis=0)


def iliac_crest_points(pelvis_vertices: np.ndarray, fractions: Sequence[float], side: str = "R",
                       bin_m: float = 0.005) -> np.ndarray:
    """Points on the crest of one ilium at arc-length fractions measured from its anterior end.

    The crest is traced as the highest vertex per ``bin_m`` band in x among the upper lateral vertices
    (z above the mean, |y| > 0.3 half-width, as the pelvis recipe of :mod:`preprocessing.registration.landmarks`); fraction 0 = anterior end
    (ASIS region), 1 = posterior end.
    """
    V = np.asarray(pelvis_vertices, float)
    s = -1.0 if side == "R" else 1.0
    hw = np.abs(V[:, 1]).max()
    C = V[(V[:, 2] > V[:, 2].mean()) & (s * V[:, 1] > 0.3 * hw)]
    if len(C) < 10:
        raise ValueError("too few upper lateral pelvis vertices to trace the iliac crest")
    bins = np.floor((C[:, 0] - C[:, 0].min()) / bin_m).astype(int)
    order = np.lexsort((-C[:, 2], bins))
    first = np.r_[True, bins[order][1:] != bins[order][:-1]]
    crest = C[order][first]
    crest = crest[np.argsort(-crest[:, 0])]              # anterior → posterior
    seg = np.linalg.norm(np.diff(crest, axis=0), axis=1)
    arc = np.r_[0.0, np.cumsum(seg)]
    out = [np.array([np.interp(f * arc[-1], arc, crest[:, k]) for k in range(3)]) for f in fractions]
    return np.array(out)


def costal_margin_points(cartilage_vertices: np.ndarray, n: int, side: str = "R",
                         inner_fraction: float = 0.45, band_m: float = 0.005) -> np.ndarray:
    """``n`` points on the inferior border of the costal-cartilage component of one side.

    Lateral positions are spread evenly from ``inner_fraction`` of the lateral extent to the lateral
    end (the lowest costal-margin point); at each, the lowest vertex within ``band_m``.
    """
    V = np.asarray(cartilage_vertices, float)
    s = -1.0 if side == "R" else 1.0
    y = s * V[:, 1]
    W = V[y > 0]
    yy = s * W[:, 1]
    lo_end = W[np.argmin(W[:, 2])]                         # lowest costal-margin point
    ymax = s * lo_end[1]
    targets = np.linspace(inner_fraction * ymax, ymax, n)
    pts = []
    for t in targets:
        sel = W[np.abs(yy - t) < band_m]
        if len(sel) == 0:
            sel = W[[np.argmin(np.abs(yy - t))]]
        pts.append(sel[np.argmin(sel[:, 2])])
    return np.array(pts)


def lateral_wall_half_width(pelvis_vertices: np.ndarray) -> float:
    """Half-width of the abdominal wall taken as the iliac-crest half-width (max |y| of the pelvis)."""
    return float(np.abs(np.asarray(pelvis_vertices, float)[:, 1]).max())


# --- construction ------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class TAOrigin:
    label: str          # fascicle base name, e.g. "TA_C1"
    region: str         # costal | thoracolumbar_fascia | iliac_crest
    body: str
    position_m: np.ndarray


def plate_insertions(plate: AuxiliaryBody, n: int, side: str = "R", span: float = 0.8) -> np.ndarray:
    """``n`` insertion points on the plate's lateral margin, top to bottom (local y–z ellipse)."""
    a, b, c = plate.semi_axes_m
    s = -1.0 if side == "R" else 1.0
    zl = c * np.linspace(span, -span, n)
    yl = s * b * np.sqrt(1.0 - (zl / c) ** 2)
    return plate.to_world(np.c_[np.zeros(n), yl, zl])


def build_transversus(origins: Sequence[TAOrigin], plate: AuxiliaryBody, wall_half_width_m: float,
                      params: Mapping[str, TAParameter], pcsa_per_side_cm2: float | None = None,
                      fibre_ratio: float | None = None, plate_body: str = "abdominal_plate") -> tuple[Fascicle, ...]:
    """Right-side TA fascicles (origin → [lateral via] → plate margin)."""
    n_expected = int(params["fascicles_per_side"].as_float())
    if len(origins) != n_expected:
        raise ValueError(f"TA needs {n_expected} origins per side, got {len(origins)}")
    pcsa_total = params["pcsa_per_side_cm2"].as_float() if pcsa_per_side_cm2 is None else float(pcsa_per_side_cm2)
    ratio = params["fibre_ratio"].as_float() if fibre_ratio is None else float(fibre_ratio)
    pen = np.deg2rad(params["pennation_deg"].as_float())
    order = np.argsort([-o.position_m[2] for o in origins], kind="stable")
    ins = plate_insertions(plate, len(origins), "R")
    out = []
    for rank, k in enumerate(order):
        o = origins[k]
        O, I = np.asarray(o.position_m, float), ins[rank]
        pts = [PathPoint(o.body, O, "origin")]
        notes = [f"{o.label}_r: constructed TA fascicle, origin region {o.region} on {o.body}; insertion on the "
                 f"right margin of the abdominal plate (rank {rank + 1} of {len(origins)} by origin height)"]
        if O[0] < 0.0:
            V = np.array([0.5 * (O[0] + I[0]), -wall_half_width_m, 0.5 * (O[2] + I[2])])
            pts.append(PathPoint(plate_body, V, "via"))
            notes.append(f"{o.label}_r: via point on the lateral abdominal wall (y = -{wall_half_width_m:.4f} m), "
                         f"attached to the abdominal plate (modelling choice, not sourced)")
        pts.append(PathPoint(plate_body, I, "insertion"))
        out.append(Fascicle(
            name=f"{o.label}_r", side="R", group="TA", points=tuple(pts), max_force_N=float("nan"),
            pennation_rad=float(pen), fibre_ratio=ratio,
            raw={"pcsa": Quantity(pcsa_total / len(origins), "cm2")}, source_name=f"{o.label}_r",
            corrections=tuple(notes)))
    return tuple(out)


def default_origins(cartilage_vertices: np.ndarray, tp_tips: Mapping[str, np.ndarray],
                    pelvis_vertices: np.ndarray, params: Mapping[str, TAParameter],
                    thorax_body: str = "thorax") -> list[TAOrigin]:
    """The 4 + 3 + 3 origins of the module doc from target geometry (right side)."""
    nc = int(params["costal_fascicles"].as_float())
    nl = int(params["thoracolumbar_fascia_fascicles"].as_float())
    ni = int(params["iliac_crest_fascicles"].as_float())
    out = [TAOrigin(f"TA_C{k + 1}", "costal", thorax_body, p)
           for k, p in enumerate(costal_margin_points(cartilage_vertices, nc, "R"))]
    levels = sorted(tp_tips)[:nl]
    if len(levels) < nl:
        raise ValueError(f"need {nl} transverse-process tips, got {sorted(tp_tips)}")
    out += [TAOrigin(f"TA_TLF_{lv}", "thoracolumbar_fascia", lv, np.asarray(tp_tips[lv], float)) for lv in levels]
    fr = (np.arange(ni) + 0.5) / ni * (2.0 / 3.0)          # centres of the thirds of the anterior 2/3
    out += [TAOrigin(f"TA_IC{k + 1}", "iliac_crest", "pelvis", p)
            for k, p in enumerate(iliac_crest_points(pelvis_vertices, fr, "R"))]
    return out
