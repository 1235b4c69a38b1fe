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

from preprocessing.core.errors import LSSInputError
from preprocessing.core.fileio import atomic_path, save_figure
from preprocessing.muscle_model.completion import LUMBAR_WRAPS, THORACIC_WRAPS
from preprocessing.muscles.muscle_set import Fascicle, MuscleSet, PathPoint, WrapRef
from preprocessing.muscle_model.musculotendon import MusculotendonParameters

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
    import pandas as pd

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
                "wraps_lumbar": bool(names & set(LUMBAR_WRAPS)), "wraps_thoracic": bool(names & set(THORACIC_WRAPS)),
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
    import pandas as pd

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


# --- QA outputs: per-group summary and the three views of the paper's Figure 1 -------------------

#: colours per group (tab20-like, fixed so that figures are comparable between runs)
GROUP_COLOURS = {"QL": "#1f77b4", "PM": "#ff7f0e", "MF": "#2ca02c", "IT": "#d62728", "IL": "#9467bd",
                 "LT": "#8c564b", "LL": "#e377c2", "RA": "#7f7f7f", "IO": "#bcbd22", "EO": "#17becf",
                 "LD": "#393b79", "TA": "#e7ba52"}
#: Figure 1 views: name → (horizontal screen axis, title) with vertical = +z
FIGURE1_VIEWS = {
    "A_right_lateral": (np.array([1.0, 0.0, 0.0]), "(A) right lateral"),
    "B_right_front": (np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0), "(B) right front"),
    "C_left_rear": (np.array([-1.0, -1.0, 0.0]) / np.sqrt(2.0), "(C) left rear"),
}


def group_summary_frame(muscles: MuscleSet, params: Sequence[MusculotendonParameters], include_ta: bool = True):
    """Per group and side: fascicles, Table 2 count, wrapped counts vs Table 2, ΣF0, ΣPCSA."""
    import pandas as pd

    from preprocessing.muscle_model.completion import TABLE2_COUNTS, TABLE2_WRAPPED, wrapped_counts
    from preprocessing.muscle_model.musculotendon import group_summary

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


def wrap_contact_frame(muscles: MuscleSet, aux):
    """Per wrapped fascicle and surface: fraction of the straight path inside the surface at the neutral pose."""
    import pandas as pd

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


def plot_figure1(muscles: MuscleSet, aux, path: str | Path, bone_vertices: dict | None = None,
                 max_bone_points: int = 4000, seed: int = 0) -> None:
    """The three views of the paper's Figure 1 (orthographic), muscles coloured by group."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    rng = np.random.default_rng(seed)
    fig, axes = plt.subplots(1, 3, figsize=(18, 8.5))
    for ax, (key, (h, title)) in zip(axes, FIGURE1_VIEWS.items()):
        for name, V in (bone_vertices or {}).items():
            V = np.asarray(V, float)
            if len(V) > max_bone_points:
                V = V[rng.choice(len(V), max_bone_points, replace=False)]
            ax.scatter(V @ h, V[:, 2], s=0.8, c="0.6", linewidths=0, zorder=1)
        for a in aux:
            if a.geometry == "ellipsoid":
                u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 60), np.linspace(0, np.pi, 30))
                L = np.c_[(np.cos(u) * np.sin(v)).ravel(), (np.sin(u) * np.sin(v)).ravel(), np.cos(v).ravel()]
                P = a.to_world(L * a.semi_axes_m)
            else:
                u, s = np.meshgrid(np.linspace(0, 2 * np.pi, 60), np.linspace(-0.5, 0.5, 15))
                L = np.c_[a.radius_m * np.cos(u).ravel(), a.radius_m * np.sin(u).ravel(), a.length_m * s.ravel()]
                P = a.to_world(L)
            ax.scatter(P @ h, P[:, 2], s=0.2, c="c", alpha=0.25, linewidths=0, zorder=2)
        for f in muscles:
            P = f.positions_m
            ax.plot(P @ h, P[:, 2], "-", lw=0.8, color=GROUP_COLOURS.get(f.group, "r"), zorder=3)
        ax.set_title(title)
        ax.set_aspect("equal")
        ax.set_xlabel("horizontal screen axis (m)")
        ax.set_ylabel("z superior (m)")
    handles = [Line2D([], [], color=c, label=g) for g, c in GROUP_COLOURS.items()
               if any(f.group == g for f in muscles)]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles))
    fig.suptitle("lss-hybrid muscle model at the neutral pose (auxiliary bodies cyan, bones grey)")
    save_figure(fig, path, dpi=130)


def plot_group_summary(summary, path: str | Path) -> None:
    """Bar chart: right-side ΣF0 per group, and fascicle/wrap counts against Table 2."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = summary[summary["side"] == "R"]
    x = np.arange(len(s))
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(14, 5))
    a1.bar(x, s["sum_F0_N"])
    a1.set_xticks(x, s["group"])
    a1.set_ylabel("sum of F0 per group, right side (N)")
    w = 0.2
    for k, (col, lab) in enumerate((("fascicles", "fascicles"), ("table2_fascicles", "Table 2"),
                                    ("wrapped_lumbar", "lumbar-wrapped"), ("table2_wrapped_lumbar", "Table 2 lumbar"))):
        a2.bar(x + (k - 1.5) * w, s[col], w, label=lab)
    a2.plot(x, s["wrapped_thoracic"], "k^", label="thoracic-wrapped")
    a2.plot(x, s["table2_wrapped_thoracic"], "kv", mfc="none", label="Table 2 thoracic")
    a2.set_xticks(x, s["group"])
    a2.set_ylabel("count (right side)")
    a2.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


def run_figures(table_csv: str | Path, record: str | Path, thorax_obj: str | Path, out: dict, seed: int = 0) -> None:
    """QA figures; ``out`` keys: figure1 (PNG), summary_plot (PNG), wrap_contact (CSV)."""
    import pandas as pd

    from preprocessing.muscle_model.auxiliary_bodies import load_auxiliary_bodies
    from preprocessing.acquisition.reference_data import vhp_geometry
    from preprocessing.registration.bones import load_obj, target_bone

    muscles, params = read_muscle_table(table_csv)
    aux = load_auxiliary_bodies()
    vg = vhp_geometry(Path(record).parent)
    bones = {n: target_bone(vg, n).mesh.vertices for n in ("L1", "L2", "L3", "L4", "L5", "sacrum", "pelvis",
                                                            "humerus_r", "humerus_l")}
    bones["thorax"] = load_obj(thorax_obj).vertices
    plot_figure1(muscles, aux, out["figure1"], bones, seed=seed)
    plot_group_summary(group_summary_frame(muscles, params, any(f.group == "TA" for f in muscles)), out["summary_plot"])
    with atomic_path(out["wrap_contact"]) as tmp:
        wrap_contact_frame(muscles, aux).to_csv(tmp, index=False, float_format="%.6g")
