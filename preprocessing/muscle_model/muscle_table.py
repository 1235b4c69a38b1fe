"""The muscle table of the completed model: one CSV row per path point + a JSON schema of its columns.

Fascicle-level values (group, activation group, wrap surfaces, musculotendon parameters) are repeated
on every point row of the fascicle, so the file is self-contained and reads back into a
:class:`~preprocessing.muscles.muscle_set.MuscleSet` plus parameters (:func:`read_muscle_table`). SI units.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from preprocessing.core.errors import LSSInputError
from preprocessing.core.fileio import atomic_path
from preprocessing.muscle_model.auxiliary_bodies import AuxiliaryBodySet
from preprocessing.muscle_model.groups import TABLE2_COUNTS, TABLE2_WRAPPED, wrapped_counts, wraps_lumbar, wraps_thoracic
from preprocessing.muscle_model.musculotendon import MusculotendonParameters, group_summary
from preprocessing.muscles.muscle_set import Fascicle, MuscleSet, PathPoint, WrapRef

# column → (JSON type, unit, description)
COLUMNS: dict[str, tuple[str, str, str]] = {
    "fascicle": ("string", "-", "fascicle name, side suffix _r/_l"),
    "side": ("string", "-", "R (right, y < 0) or L (left, y > 0)"),
    "group": ("string", "-", "muscle group of Remus et al. 2023 Table 2"),
    "activation_group": ("string", "-", "exciter group of the tracking controller: <group>_<side>, 12 per side"),
    "point_index": ("integer", "-", "0-based position of the point along the path"),
    "n_points": ("integer", "-", "number of path points of the fascicle"),
    "body": ("string", "-", "body the point is fixed to (target body names)"),
    "kind": ("string", "-", "origin | via | insertion"),
    "is_via": ("boolean", "-", "true for intermediate (via) points"),
    "x_m": ("number", "m", "x (anterior), target frame = body-local frame"),
    "y_m": ("number", "m", "y (left), target frame"),
    "z_m": ("number", "m", "z (superior), target frame"),
    "wrap_surfaces": ("string", "-", "wrap surfaces as name:i:j joined by ';' (i j = point range, -1 -1 = whole path)"),
    "wraps_lumbar": ("boolean", "-", "fascicle wraps the lumbar wrapping body"),
    "wraps_thoracic": ("boolean", "-", "fascicle wraps a thoracic wrapping body"),
    "dataset": ("string", "-", "reference data set: christophy_2012 or bayoglu_2017 (TA, constructed)"),
    "pcsa_m2": ("number", "m^2", "reference physiological cross-sectional area"),
    "F0_ref_N": ("number", "N", "PCSA x specific tension K"),
    "mass_ratio": ("number", "1", "b / b_ref of Eq. 1 (1 where a body mass is not sourced)"),
    "length_ratio": ("number", "1", "l_ref^MT / l^MT of Eq. 1"),
    "max_isometric_force_N": ("number", "N", "F0 of Eq. 1"),
    "musculotendon_length_m": ("number", "m", "neutral-pose path length (polyline through the points)"),
    "reference_musculotendon_length_m": ("number", "m", "path length in the reference model (REF world)"),
    "fibre_ratio": ("number", "1", "fascicle length / musculotendon length (literature ratio)"),
    "sarcomere_length_m": ("number", "m", "measured sarcomere length of the group"),
    "optimal_fibre_length_m": ("number", "m", "fibre_ratio * l^MT * 2.8 um / sarcomere length"),
    "tendon_slack_length_m": ("number", "m", "tendon length at the neutral pose"),
    "pennation_rad": ("number", "rad", "pennation angle"),
    "notes": ("string", "-", "parameter provenance"),
    "corrections": ("string", "-", "what the pipeline changed relative to the source data, joined by ' | '"),
}


def table_schema() -> dict:
    """JSON Schema (draft 2020-12) of one row, units in ``x-unit``."""
    props = {k: {"type": t, "x-unit": u, "description": d} for k, (t, u, d) in COLUMNS.items()}
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": "lss-hybrid muscle table row",
            "description": "results/registration/muscle_table.csv: one row per path point; SI units",
            "type": "object", "additionalProperties": False, "required": list(COLUMNS), "properties": props}


def muscle_frame(muscles: MuscleSet, params: Sequence[MusculotendonParameters]):
    by = {p.fascicle: p for p in params}
    rows = []
    for f in muscles:
        p = by.get(f.name)
        if p is None:
            raise ValueError(f"no parameters for {f.name}")
        names = {w.name for w in f.wrap}
        wrap = ";".join(f"{w.name}:{w.range_i}:{w.range_j}" for w in f.wrap)
        for i, pt in enumerate(f.points):
            rows.append({
                "fascicle": f.name, "side": f.side, "group": f.group, "activation_group": f"{f.group}_{f.side}",
                "point_index": i, "n_points": f.n_points, "body": pt.body, "kind": pt.kind, "is_via": pt.kind == "via",
                "x_m": pt.position_m[0], "y_m": pt.position_m[1], "z_m": pt.position_m[2], "wrap_surfaces": wrap,
                "wraps_lumbar": wraps_lumbar(names), "wraps_thoracic": wraps_thoracic(names),
                "dataset": p.dataset, "pcsa_m2": p.pcsa_m2, "F0_ref_N": p.F0_ref_N, "mass_ratio": p.mass_ratio,
                "length_ratio": p.length_ratio, "max_isometric_force_N": p.max_isometric_force_N,
                "musculotendon_length_m": p.musculotendon_length_m,
                "reference_musculotendon_length_m": p.reference_musculotendon_length_m, "fibre_ratio": p.fibre_ratio,
                "sarcomere_length_m": p.sarcomere_length_m, "optimal_fibre_length_m": p.optimal_fibre_length_m,
                "tendon_slack_length_m": p.tendon_slack_length_m, "pennation_rad": p.pennation_rad, "notes": p.notes,
                "corrections": " | ".join(f.corrections)})
    return pd.DataFrame(rows, columns=list(COLUMNS))


def write_muscle_table(muscles: MuscleSet, params: Sequence[MusculotendonParameters], csv_path: str | Path,
                       schema_path: str | Path) -> None:
    df = muscle_frame(muscles, params)
    with atomic_path(csv_path) as tmp:
        df.to_csv(tmp, index=False, float_format="%.9g")
    with atomic_path(schema_path) as tmp:
        Path(tmp).write_text(json.dumps(table_schema(), indent=2) + "\n", encoding="utf-8")


def read_muscle_table(csv_path: str | Path) -> tuple[MuscleSet, list[MusculotendonParameters]]:
    """Inverse of :func:`write_muscle_table`."""
    path = Path(csv_path)
    try:
        df = pd.read_csv(path, keep_default_na=False, na_values=[""])
    except FileNotFoundError:
        raise LSSInputError(path, "muscle table not found") from None
    missing = [c for c in COLUMNS if c not in df.columns]
    if missing:
        raise LSSInputError(path, f"columns missing: {missing}", line=1, expected=", ".join(COLUMNS))
    fas, params = [], []
    for name, g in df.groupby("fascicle", sort=False):
        g = g.sort_values("point_index")
        r = g.iloc[0]
        xyz = g[["x_m", "y_m", "z_m"]].to_numpy(float)
        pts = tuple(PathPoint(str(b), xyz[k], str(kd)) for k, (b, kd) in enumerate(zip(g["body"], g["kind"])))
        ws = r["wrap_surfaces"] if isinstance(r["wrap_surfaces"], str) else ""
        wrap = tuple(WrapRef(a, int(i), int(j)) for a, i, j in (w.split(":") for w in ws.split(";") if w))
        corr = r["corrections"] if isinstance(r["corrections"], str) else ""
        fas.append(Fascicle(str(name), str(r["side"]), str(r["group"]), pts, wrap=wrap,
                            pennation_rad=float(r["pennation_rad"]), fibre_ratio=float(r["fibre_ratio"]),
                            corrections=tuple(c for c in corr.split(" | ") if c)))
        params.append(MusculotendonParameters(
            fascicle=str(name), group=str(r["group"]), side=str(r["side"]), dataset=str(r["dataset"]),
            pcsa_m2=float(r["pcsa_m2"]), F0_ref_N=float(r["F0_ref_N"]), mass_ratio=float(r["mass_ratio"]),
            length_ratio=float(r["length_ratio"]), max_isometric_force_N=float(r["max_isometric_force_N"]),
            musculotendon_length_m=float(r["musculotendon_length_m"]),
            reference_musculotendon_length_m=float(r["reference_musculotendon_length_m"]),
            fibre_ratio=float(r["fibre_ratio"]), sarcomere_length_m=float(r["sarcomere_length_m"]),
            optimal_fibre_length_m=float(r["optimal_fibre_length_m"]),
            tendon_slack_length_m=float(r["tendon_slack_length_m"]), pennation_rad=float(r["pennation_rad"]),
            notes=str(r["notes"])))
    if np.any(df["point_index"].to_numpy() < 0):
        raise LSSInputError(path, "negative point_index", expected=">= 0")
    return MuscleSet(tuple(fas), "target", str(path)), params


# --- QA tables: per-group summary against Table 2, wrap contact ----------------------------------

def group_summary_frame(muscles: MuscleSet, params: Sequence[MusculotendonParameters], include_ta: bool = True):
    """Per group and side: fascicles, Table 2 count, wrapped counts vs Table 2, ΣF0, ΣPCSA."""
    summ = {(r["group"], r["side"]): r for r in group_summary(list(params))}
    rows = []
    for side in ("R", "L"):
        counts = muscles.count_by_group(side)
        wraps = wrapped_counts(muscles, side)
        for g in TABLE2_COUNTS:
            if g == "TA" and not include_ta:
                continue
            s = summ.get((g, side), {})
            lum, tho = wraps.get(g, (0, 0))
            rows.append({"group": g, "side": side, "fascicles": counts.get(g, 0), "table2_fascicles": TABLE2_COUNTS[g],
                         "wrapped_lumbar": lum, "table2_wrapped_lumbar": TABLE2_WRAPPED[g][0],
                         "wrapped_thoracic": tho, "table2_wrapped_thoracic": TABLE2_WRAPPED[g][1],
                         "sum_F0_N": s.get("sum_F0_N", 0.0), "sum_pcsa_cm2": s.get("sum_pcsa_cm2", 0.0),
                         "mean_optimal_fibre_length_m": s.get("mean_optimal_fibre_length_m", float("nan")),
                         "mean_musculotendon_length_m": s.get("mean_musculotendon_length_m", float("nan"))})
    return pd.DataFrame(rows)


def wrap_contact_frame(muscles: MuscleSet, aux: AuxiliaryBodySet):
    """Per wrapped fascicle and surface: fraction of the straight path inside the surface at the neutral pose."""
    rows = []
    for f in muscles:
        for w in f.wrap:
            try:
                body = aux[w.name]
            except KeyError:
                continue
            rows.append({"fascicle": f.name, "group": f.group, "side": f.side, "surface": w.name,
                         "inside_fraction": body.polyline_penetration(f.positions_m)})
    return pd.DataFrame(rows, columns=["fascicle", "group", "side", "surface", "inside_fraction"])


def write_frame(df: pd.DataFrame, path: str | Path, float_format: str = "%.9g") -> None:
    """One of the muscle model's tables as CSV, written atomically."""
    with atomic_path(path) as tmp:
        df.to_csv(tmp, index=False, float_format=float_format)
