"""The PDF validation report.

The report is assembled from the files each stage wrote (tables as CSV, records as JSON, figures as
PNG), so it always shows what was actually computed. It states for every stage of the study whether
it ran, and lists the stages and comparisons that are not available yet instead of leaving them out.
"""
from __future__ import annotations

import datetime as _dt
import json
import subprocess
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.image as mpimg  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.backends.backend_pdf import PdfPages  # noqa: E402

from preprocessing.core.fileio import atomic_path  # noqa: E402

A4 = (8.27, 11.69)  # inches, portrait


@dataclass(frozen=True)
class StudyStage:
    key: str            # Snakemake aggregate rule name
    title: str
    paper_section: str
    synthetic_input: bool = False


# Every stage of the study, in pipeline order; `key` None means not built yet.
STUDY_STAGES: tuple[tuple[str | None, str, str], ...] = (
    ("inventory", "Input data and inventory", "Remus 2021; Christophy 2012"),
    ("passive_validation", "Passive hybrid FE-MB spine", "2.1"),
    ("spinebench", "SpineBench in vitro scorecard (passive model)", "2.1; SpineBench"),
    ("registration", "Muscle registration, TA, auxiliary bodies", "2.2-2.3"),
    ("abdominal", "Abdominal kinematics from motion capture", "2.4"),
    ("active_model", "Active model: thorax, auxiliary bodies, muscles, wrapping, IAP", "2.1-2.5"),
    (None, "Tracking controller (data tracking)", "2.6"),
    (None, "Calibration of the maximum specific muscle tension K", "2.7"),
    (None, "Calibration of lumbar segmental rotation contributions", "2.8"),
    (None, "13 sagittal load cases with/without TA vs in vivo data", "2.9"),
)

SYNTHETIC_STAGES = {"abdominal"}


def git_revision(root: Path) -> str:
    try:
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain"], capture_output=True, text=True,
                               timeout=10).stdout.strip()
        return out + ("+local changes" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _text_page(pdf: PdfPages, title: str, lines: Sequence[str], fontsize: float = 9.0) -> None:
    fig = plt.figure(figsize=A4)
    fig.text(0.07, 0.95, title, fontsize=15, weight="bold", va="top")
    y = 0.91
    for line in lines:
        for part in textwrap.wrap(line, 105) or [""]:
            if y < 0.05:
                pdf.savefig(fig)
                plt.close(fig)
                fig = plt.figure(figsize=A4)
                fig.text(0.07, 0.95, title + " (cont.)", fontsize=15, weight="bold", va="top")
                y = 0.91
            fig.text(0.07, y, part, fontsize=fontsize, family="monospace" if part.startswith("  ") else None,
                     va="top")
            y -= fontsize / 72.0 / A4[1] * 1.45
    pdf.savefig(fig)
    plt.close(fig)


def _title_page(pdf: PdfPages, title: str, lines: Sequence[str], status: pd.DataFrame) -> None:
    fig = plt.figure(figsize=A4)
    fig.text(0.07, 0.95, title, fontsize=16, weight="bold", va="top")
    fig.text(0.07, 0.91, "\n".join(lines), fontsize=9, va="top", linespacing=1.4)
    fig.text(0.07, 0.66, "Stage status", fontsize=12, weight="bold", va="top")
    ax = fig.add_axes((0.05, 0.25, 0.90, 0.39))
    ax.axis("off")
    tab = ax.table(cellText=status.astype(str).values.tolist(), colLabels=list(status.columns),
                   loc="upper center", cellLoc="left", colWidths=[0.14, 0.42, 0.17, 0.21, 0.06])
    tab.auto_set_font_size(False)
    tab.set_fontsize(7)
    tab.scale(1.0, 1.6)
    pdf.savefig(fig)
    plt.close(fig)


def _format_cell(v) -> str:
    if isinstance(v, float):
        if v != v:  # NaN
            return ""
        return f"{v:.4g}"
    s = str(v)
    return s if len(s) <= 70 else s[:67] + "..."


def _table_pages(pdf: PdfPages, title: str, df: pd.DataFrame, note: str | None = None,
                 rows_per_page: int = 38, max_cols: int = 10) -> None:
    if df.shape[1] > max_cols:
        note = ((note + " ") if note else "") + f"(first {max_cols} of {df.shape[1]} columns shown)"
        df = df.iloc[:, :max_cols]
    n_pages = max(1, -(-len(df) // rows_per_page))
    n_pages_shown = min(n_pages, 4)
    for page in range(n_pages_shown):
        chunk = df.iloc[page * rows_per_page:(page + 1) * rows_per_page]
        fig = plt.figure(figsize=A4)
        fig.text(0.07, 0.95, title + (f" ({page + 1}/{n_pages})" if n_pages > 1 else ""), fontsize=13,
                 weight="bold", va="top")
        if note:
            fig.text(0.07, 0.925, note, fontsize=8, va="top", style="italic", wrap=True)
        ax = fig.add_axes((0.03, 0.05, 0.94, 0.85))
        ax.axis("off")
        cells = [[_format_cell(v) for v in row] for row in chunk.itertuples(index=False)]
        if cells:
            labels = [str(c) for c in chunk.columns]
            # column widths follow the longest text of each column
            chars = [max([len(labels[j])] + [len(r[j]) for r in cells]) for j in range(len(labels))]
            widths = np.clip(np.asarray(chars, float) + 2, 10, 70)
            tab = ax.table(cellText=cells, colLabels=labels, loc="upper center", cellLoc="left",
                           colWidths=list(widths / widths.sum()))
            tab.auto_set_font_size(False)
            tab.set_fontsize(6.5)
            tab.scale(1.0, 1.25)
        pdf.savefig(fig)
        plt.close(fig)
    if n_pages > n_pages_shown:
        _text_page(pdf, title, [f"... {len(df) - n_pages_shown * rows_per_page} more rows in the CSV file."])


def _image_page(pdf: PdfPages, title: str, png: Path, note: str | None = None) -> None:
    fig = plt.figure(figsize=A4)
    fig.text(0.07, 0.95, title, fontsize=13, weight="bold", va="top")
    if note:
        fig.text(0.07, 0.925, note, fontsize=8, va="top", style="italic")
    ax = fig.add_axes((0.04, 0.05, 0.92, 0.85))
    ax.imshow(mpimg.imread(png))
    ax.axis("off")
    pdf.savefig(fig)
    plt.close(fig)


def _json_lines(path: Path, max_lines: int = 120) -> list[str]:
    try:
        obj = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        return [f"(could not read {path}: {exc})"]
    lines = json.dumps(obj, indent=1, sort_keys=True, default=str).splitlines()
    if len(lines) > max_lines:
        lines = lines[:max_lines] + [f"  ... ({len(lines) - max_lines} more lines in {path.name})"]
    return ["  " + ln for ln in lines]


def unsourced_parameters(data_dir: str | Path) -> pd.DataFrame:
    """Every row of the project's data tables whose ``source`` says it could not be sourced."""
    rows = []
    for csv_path in sorted(Path(data_dir).glob("*.csv")):
        try:
            df = pd.read_csv(csv_path, dtype=str, keep_default_na=False)
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError):
            continue
        if "source" not in df.columns:
            continue
        hit = df[df["source"].str.lower().str.contains("not sourced")]
        key_col = df.columns[0]
        value_col = next((c for c in ("value", "body_mass_kg") if c in df.columns), None)
        for _, r in hit.iterrows():
            rows.append({"table": csv_path.name, "item": r[key_col],
                         "value used": (r[value_col] or "(none)") if value_col else "",
                         "source": r["source"]})
    return pd.DataFrame(rows, columns=["table", "item", "value used", "source"])


MAX_TABLE_ROWS = 45     # larger CSV files are summarised, not printed
MAX_JSON_LINES = 90     # larger JSON records are shown as their scalar entries only


def _flat_scalars(obj, prefix: str = "", depth: int = 0, max_depth: int = 3) -> list[str]:
    out = []
    if isinstance(obj, dict):
        for k in sorted(obj):
            key = f"{prefix}.{k}" if prefix else str(k)
            v = obj[k]
            if isinstance(v, (dict, list)) and depth < max_depth:
                out += _flat_scalars(v, key, depth + 1, max_depth)
            elif not isinstance(v, (dict, list)):
                out.append(f"  {key} = {_format_cell(v) if isinstance(v, float) else v}")
    elif isinstance(obj, list) and obj and all(not isinstance(v, (dict, list)) for v in obj) and len(obj) <= 8:
        out.append(f"  {prefix} = [{', '.join(_format_cell(v) for v in obj)}]")
    return out


def _headline(path: Path) -> pd.DataFrame | None:
    """A compact view of files that are too large to print whole but carry headline numbers."""
    if path.name == "rom.csv":
        df = pd.read_csv(path)
        if "level" not in df or "moment_Nm" not in df:
            return None
        tot = df[df["level"] == "L1-S1"]
        idx = tot.groupby("case")["moment_Nm"].idxmax()
        cols = [c for c in ("case", "moment_Nm", "follower_N", "flexion_deg", "lateral_bending_deg",
                            "axial_rotation_deg", "idp_MPa", "facet_force_N", "converged") if c in tot]
        return tot.loc[idx, cols].reset_index(drop=True)
    return None


def _stage_pages(pdf: PdfPages, stage_title: str, files: Sequence[Path], synth: str | None) -> None:
    """Figures first, then tables and records; large files are summarised and listed."""
    files = [Path(f) for f in files]
    listing = []
    order = {".png": 0, ".md": 1, ".csv": 2, ".json": 3}
    for f in sorted(files, key=lambda p: (order.get(p.suffix, 9), p.name)):
        label = f"{stage_title}: {f.name}"
        if not f.exists():
            _text_page(pdf, label, [f"missing output: {f}"])
            continue
        if f.suffix == ".png":
            _image_page(pdf, label, f, note=synth)
        elif f.suffix == ".md":
            _text_page(pdf, label, f.read_text().splitlines(), fontsize=7.5)
        elif f.suffix == ".csv":
            try:
                df = pd.read_csv(f)
            except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError):
                listing.append(f"  {f}  (not a plain table)")
                continue
            head = _headline(f)
            if head is not None:
                _table_pages(pdf, label + " (L1-S1 at the full load of each case)", head, note=synth)
            elif len(df) <= MAX_TABLE_ROWS:
                _table_pages(pdf, label, df, note=synth)
            listing.append(f"  {f}  ({len(df)} rows; columns: {', '.join(map(str, df.columns))})")
        elif f.suffix == ".json" and f.with_suffix(".md") in files:
            listing.append(f"  {f}  (shown as {f.with_suffix('.md').name})")
        elif f.suffix == ".json":
            lines = _json_lines(f, max_lines=10 ** 6)
            if len(lines) > MAX_JSON_LINES:
                try:
                    lines = _flat_scalars(json.loads(f.read_text()))[:MAX_JSON_LINES]
                except json.JSONDecodeError:
                    lines = lines[:MAX_JSON_LINES]
                lines.append(f"  (scalar entries shown; the full record is {f})")
            _text_page(pdf, label, ([synth, ""] if synth else []) + lines, fontsize=7.5)
            listing.append(f"  {f}")
        else:
            listing.append(f"  {f}")
    if listing:
        _text_page(pdf, f"{stage_title}: output files", ["All outputs of this stage (tables larger than "
                                                         f"{MAX_TABLE_ROWS} rows are not printed):", ""] + listing,
                   fontsize=7.0)


def _by_name(files: Sequence[Path]) -> dict[str, Path]:
    return {f.name: f for f in files}


def active_model_tables(summary: Mapping, forward: Mapping | None, opensim: pd.DataFrame | None) -> dict:
    """The tables of the report's active-model section from the stage's records (SI inside, mm/deg/kg shown)."""
    bodies = pd.DataFrame([{"body": b["name"], "kind": b["kind"], "parent": b["parent"] or "",
                            "mass_kg": b["mass_kg"], "COM x, y, z [mm]": ", ".join(f"{1e3 * c:.1f}" for c in b["com_m"]),
                            "source": b["source"]} for b in summary["bodies"]])
    groups = pd.DataFrame(summary["groups"])
    groups = groups[groups["side"] == "R"].drop(columns="side").rename(columns={
        "fascicles": "fascicles/side", "table2_fascicles": "Table 2", "wrapped_lumbar": "wrapped lumbar",
        "table2_wrapped_lumbar": "Table 2 lumbar", "wrapped_thoracic": "wrapped thoracic",
        "table2_wrapped_thoracic": "Table 2 thoracic", "F0_sum_N": "sum F0 per side [N]"})
    gaps = pd.DataFrame(summary.get("not_sourced", []))
    out = {"bodies": bodies, "groups": groups, "gaps": gaps}
    if opensim is not None and len(opensim):
        c = opensim.assign(absdiff_mm=opensim["diff"].abs() * 1e3)
        c = c[~c["point_inside"].astype(bool)]
        out["opensim"] = (c.groupby(["quantity", "wrapped", "group"])["absdiff_mm"]
                          .agg(rows="size", median_mm="median", max_mm="max").reset_index())
    if forward is not None:
        fin = forward.get("final", {})
        out["forward"] = pd.DataFrame([
            {"quantity": "status", "value": forward.get("status")},
            {"quantity": "steps x h [s]", "value": f"{forward.get('steps')} x {forward.get('h_s')}"},
            {"quantity": "wall time [s]", "value": forward.get("wall_s")},
            {"quantity": "mean implicit step [s]", "value": forward.get("step_s_mean")},
            {"quantity": "mean wrap update [s]", "value": forward.get("wrap_s_mean")},
            {"quantity": "mean Newton iterations per step", "value": forward.get("iterations_mean")},
            {"quantity": "thorax flexion at the end [deg]", "value": fin.get("thorax_flexion_deg")},
            {"quantity": "sum of fascicle forces at the end [N]", "value": fin.get("muscle_force_sum_N")},
            {"quantity": "IAP at the end [mmHg]", "value": fin.get("iap_mmHg")},
            {"quantity": "smallest energy dissipated after the ramp [J] (>= 0)", "value": forward.get("dissipated_min_J")},
        ])
    return out


def _active_pages(pdf: PdfPages, stage_title: str, files: Sequence[Path]) -> None:
    f = _by_name(files)
    if "model_summary.json" not in f or not f["model_summary.json"].exists():
        _text_page(pdf, stage_title, ["missing output: model_summary.json"])
        return
    summary = json.loads(f["model_summary.json"].read_text())
    fw = json.loads(f["forward_summary.json"].read_text()) if "forward_summary.json" in f and \
        f["forward_summary.json"].exists() else None
    osim = None
    if "moment_arms_opensim.csv" in f and f["moment_arms_opensim.csv"].exists():
        osim = pd.read_csv(f["moment_arms_opensim.csv"])
    t = active_model_tables(summary, fw, osim)
    w = summary["wrapping"]
    _text_page(pdf, f"{stage_title} (Remus et al. 2023, Sect. 2.1-2.5)", [
        f"{summary['fascicles']} fascicles ({'with' if summary['include_ta'] else 'without'} TA), "
        f"{len(summary['exciters'])} exciters (12 activation groups per side), Millard2012 rigid tendon "
        f"({summary['curves']} curves, force-velocity {'on' if summary['force_velocity'] else 'off'}), "
        f"K = {summary['specific_tension_N_per_cm2']:g} N/cm2, resting tone {100 * summary['resting_activation']:g} %.",
        f"Body mass {summary['body_mass_kg']:.1f} kg ({summary['body_mass_source']}); gravity "
        f"{summary['gravity_m_s2']:g} m/s2.",
        f"Wrapping: {w['wrapped_segments']} wrapped segments, {w['knots']} knots (ArtiSynth knot strand), "
        f"{w['reference_solve_converged']} converged at the reference; {w['fascicles_lengthened_by_wrapping']} "
        f"fascicles lengthened by wrapping (median ratio {w['length_ratio_wrapped_median']:.4f}, max "
        f"{w['length_ratio_wrapped_max']:.4f}); their optimal fibre and tendon slack lengths are rescaled by it.",
        f"FrameSpring AP-AP_IAP: {summary['frame_spring']['source']}. IAP: Eq. 3, c_w = {summary['iap']['c_w']}, "
        f"d_AC = {summary['iap']['d_AC_ref_m']:.3f} m, h_AC = {summary['iap']['h_AC_ref_m']:.3f} m at the reference.",
        f"Abdominal plate kinematics: {summary['ap_coefficients']}.",
        "",
        "Forces on the kinematic bodies (abdominal plate AP, lumbar wrapping cylinder) are reacted, as in",
        "ArtiSynth; the tracking controller and the load cases (Sect. 2.6-2.9) are not built yet.",
        f"OpenSim check of lengths and moment arms: {summary.get('opensim_check', {}).get('status', 'not run')}.",
    ])
    _table_pages(pdf, f"{stage_title}: bodies", t["bodies"])
    _table_pages(pdf, f"{stage_title}: fascicles per group (right side; the left mirrors it)", t["groups"],
                 note="Wrapped counts: fascicles with a wrap segment on the lumbar cylinder / thoracic ellipsoids; "
                      "Table 2 of Remus et al. 2023 for comparison.")
    if "opensim" in t:
        _table_pages(pdf, f"{stage_title}: lengths and moment arms vs OpenSim (|model - OpenSim|)", t["opensim"],
                     note="About the L4/5 and L5/S1 disc centres, flexion / lateral bending / axial rotation; rows with "
                          "a path point inside an obstacle are excluded (the two wrap methods are not comparable).")
    if "forward" in t:
        _table_pages(pdf, f"{stage_title}: forward run with constant excitations", t["forward"])
    if len(t["gaps"]):
        _table_pages(pdf, f"{stage_title}: values not sourced", t["gaps"])
    for name in ("muscle_curves.png", "moment_arms_L45.png", "moment_arms_L51.png", "forward.png"):
        if name in f and f[name].exists():
            _image_page(pdf, f"{stage_title}: {name}", f[name])
    listing = [f"  {p}" for p in files]
    _text_page(pdf, f"{stage_title}: output files", listing, fontsize=7.0)


def stage_status(stage_files: Mapping[str, Iterable[str]]) -> pd.DataFrame:
    rows = []
    for key, title, section in STUDY_STAGES:
        files = [Path(f) for f in stage_files.get(key, [])] if key else []
        if key is None:
            status = "not built yet"
        elif not files:
            status = "stage not available in this workflow"
        else:
            missing = [f for f in files if not f.exists()]
            status = "done" if not missing else f"incomplete ({len(missing)} outputs missing)"
        if key in SYNTHETIC_STAGES and files:
            status += " - SYNTHETIC input"
        rows.append({"paper section": section, "stage": title, "rule": key or "-", "status": status,
                     "outputs": len(files)})
    return pd.DataFrame(rows)


def build_report(output: str | Path, stage_files: Mapping[str, Iterable[str]], invivo_csv: str | Path,
                 title: str, config: Mapping | None = None, root: str | Path = ".",
                 gaps_csv: str | Path | None = None) -> Path:
    """Write the PDF report atomically and return its path."""
    root = Path(root)
    status = stage_status(stage_files)
    invivo = pd.read_csv(invivo_csv)
    with atomic_path(output) as tmp, PdfPages(tmp) as pdf:
        now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
        intro = [
            "Rebuild of Remus et al. (2023) Front. Bioeng. Biotechnol. 11:1223007: a muscle-driven, forward-",
            "dynamic hybrid FE/multibody model of the human lumbosacral spine, validated against in vivo data.",
            "",
            f"Generated {now} from git revision {git_revision(root)}.",
            "Every number in this report was computed by the pipeline from the pinned, checksum-verified",
            "input data (data/reference_manifest.csv). Stages that are not built yet are listed as such;",
            "nothing is filled in by hand. Stages driven by SYNTHETIC input are labelled on every page.",
            "",
            "The configuration used (after validation and defaults) is listed in the appendix.",
        ]
        _title_page(pdf, title, intro, status)

        for key, stage_title, section in STUDY_STAGES:
            if key is None:
                continue
            files = [Path(f) for f in stage_files.get(key, [])]
            synth = "SYNTHETIC input (no public recordings): results show the method, not the study's subjects." \
                if key in SYNTHETIC_STAGES else None
            if not files:
                _text_page(pdf, f"{stage_title} (section {section})", ["This stage is not part of the workflow yet."])
                continue
            if key == "active_model":
                _active_pages(pdf, stage_title, files)
                continue
            _stage_pages(pdf, stage_title, files, synth)

        _table_pages(pdf, "In vivo comparison data (sourced values)", invivo,
                     note="Model values for these load cases need the tracking controller and the load cases "
                          "(sections 2.6-2.9), which are not built yet: no comparison is shown rather than an invented one.")
        if gaps_csv is not None:
            _table_pages(pdf, "Known gaps in the in vivo data", pd.read_csv(gaps_csv))
        unsourced = unsourced_parameters(Path(invivo_csv).parent)
        if len(unsourced):
            _table_pages(pdf, "Parameters that could not be sourced", unsourced,
                         note="Kept as configurable parameters; values marked here are modelling choices or "
                              "defaults, not literature values. Set them in config/config.yaml when sourced.")
        if config is not None:
            _text_page(pdf, "Appendix: configuration (after validation and defaults)",
                       ["  " + ln for ln in json.dumps(config, indent=1, sort_keys=True, default=str).splitlines()],
                       fontsize=7.0)
    return Path(output)
