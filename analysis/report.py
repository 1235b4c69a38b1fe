"""The PDF validation report, written like the results section of a paper.

Structure: a title page with the contents; a one-page summary (what was run and the status of every
stage of the study, the headline comparisons, what deviates, the gaps); one section per subject (input
data, passive model, SpineBench, registration and muscle model, abdominal kinematics, active model, load
cases, calibrations); the deviations, unsourced parameters and gaps; an appendix listing every
machine-readable file with a one-line description (not printed) and the configuration used.

Everything is read from the files the stages wrote, so the report shows what was computed; captions are
written from the values they describe. A stage that did not run is listed with the status "not run"
instead of being left out. The content of each stage's section is built in :mod:`analysis.report_sections`;
the typesetting is :mod:`analysis.document`.
"""
from __future__ import annotations

import datetime as _dt
import json
import subprocess
from dataclasses import dataclass, replace
from fnmatch import fnmatch
from pathlib import Path
from typing import Callable, Iterable, Mapping, Sequence

import pandas as pd

from analysis.document import Column, Document, Layout, Paragraph, Section, Table, render_pdf
from analysis.report_sections import (NOT_RUN, Deviation, StageReport, abdominal_report, active_model_tables,
                                      active_report, calibration_report, calibration_section, files_by_name,
                                      inventory_report, load_case_report, load_case_section, passive_report,
                                      registration_report, spinebench_report)
from preprocessing.core.fileio import atomic_path

__all__ = ["STUDY_STAGES", "StudyStage", "build_report", "build_document", "stage_status", "unsourced_parameters",
           "active_model_tables", "load_case_section", "calibration_section", "load_case_report",
           "calibration_report", "file_listing", "summary_section", "git_revision", "Deviation", "StageReport"]


@dataclass(frozen=True)
class StudyStage:
    key: str                # report section key (workflow/rules/common.smk REPORT_STAGES)
    title: str
    paper_section: str
    synthetic_input: bool = False
    runs_in: str | None = None  # key of the stage that runs this one (the controller runs in the load cases)


# Every stage of the study, in pipeline order. A stage whose key has no files in the workflow is "not run".
STUDY_STAGES: tuple[StudyStage, ...] = (
    StudyStage("inventory", "Input data and inventory", "Remus 2021; Christophy 2012"),
    StudyStage("passive_validation", "Passive hybrid FE-MB spine", "2.1"),
    StudyStage("spinebench", "SpineBench in vitro scorecard (passive model)", "2.1; SpineBench"),
    StudyStage("registration", "Muscle registration, TA, auxiliary bodies", "2.2-2.3"),
    StudyStage("abdominal", "Abdominal kinematics from motion capture", "2.4", synthetic_input=True),
    StudyStage("active_model", "Active model: thorax, auxiliary bodies, muscles, wrapping, IAP", "2.1-2.5"),
    StudyStage("controller", "Tracking controller (data tracking)", "2.6", runs_in="load_cases"),
    StudyStage("calibration_k", "Calibration of the maximum specific muscle tension K", "2.7"),
    StudyStage("calibration_rhythm", "Calibration of lumbar segmental rotation contributions", "2.8"),
    StudyStage("load_cases", "13 sagittal load cases with/without TA vs in vivo data", "2.9"),
)

# stage key -> section builder (files by name -> StageReport); stages sharing a builder share its section
SectionBuilder = Callable[[Mapping[str, Path]], StageReport]
SECTION_ORDER: tuple[tuple[tuple[str, ...], SectionBuilder], ...] = (
    (("inventory",), inventory_report),
    (("passive_validation",), passive_report),
    (("spinebench",), spinebench_report),
    (("registration",), registration_report),
    (("abdominal",), abdominal_report),
    (("active_model",), active_report),
    (("calibration_k", "calibration_rhythm"), calibration_report),     # the paper's order: Sect. 2.7-2.8, then 2.9
    (("load_cases",), load_case_report),
)


def git_revision(root: Path) -> str:
    try:
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain"], capture_output=True, text=True,
                               timeout=10).stdout.strip()
        return out + ("+local changes" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def stage_status(stage_files: Mapping[str, Iterable[str]]) -> pd.DataFrame:
    """One row per stage of the study: "done", "incomplete (k of n outputs missing)" or "not run" (the
    stage has no outputs in this workflow), with " - SYNTHETIC input" for stages fed by synthetic data."""
    rows = []
    for st in STUDY_STAGES:
        files = [Path(f) for f in stage_files.get(st.key, [])]
        host = [Path(f) for f in stage_files.get(st.runs_in, [])] if st.runs_in and not files else []
        if host:
            status = "done (in the load cases)" if all(f.exists() for f in host) else \
                f"in the load cases: incomplete ({sum(not f.exists() for f in host)} of {len(host)} outputs missing)"
        elif not files:
            status = NOT_RUN
        else:
            missing = [f for f in files if not f.exists()]
            status = "done" if not missing else f"incomplete ({len(missing)} of {len(files)} outputs missing)"
            if st.synthetic_input:
                status += " - SYNTHETIC input"
        rows.append({"paper section": st.paper_section, "stage": st.title, "rule": st.key, "status": status,
                     "outputs": len(files)})
    return pd.DataFrame(rows)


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


# ----------------------------------------------------------------------------------------------------------
# summary
# ----------------------------------------------------------------------------------------------------------

MAX_DEVIATIONS_PER_STAGE = 4


def deviation_lines(devs: Sequence[Deviation]) -> list[str]:
    """One summary line per stage: its deviations (at most :data:`MAX_DEVIATIONS_PER_STAGE`, then a count)."""
    by_stage: dict[str, list[Deviation]] = {}
    for d in devs:
        by_stage.setdefault(d.stage, []).append(d)
    lines = []
    for stage, ds in by_stage.items():
        parts = [d.short or f"{d.item}: {d.found} (expected {d.expected})" for d in ds[:MAX_DEVIATIONS_PER_STAGE]]
        more = f"; {len(ds) - MAX_DEVIATIONS_PER_STAGE} more" if len(ds) > MAX_DEVIATIONS_PER_STAGE else ""
        refs = list(dict.fromkeys(d.ref for d in ds if d.ref))
        where = f" ({', '.join(f'[[{r}]]' for r in refs)})" if refs else ""
        lines.append(f"{stage}: " + "; ".join(parts) + more + where + ".")
    return lines


def summary_section(status: pd.DataFrame, reports: Sequence[StageReport], gaps: Sequence[str],
                    synthetic_note: str | None = None) -> Section:
    """The one-page summary: the status of every stage, the headline results, what deviates and the gaps,
    from the stage reports (nothing typed in by hand)."""
    done = status[status["status"].str.startswith("done")]
    blocks: list = [Paragraph(
        "Rebuild of the muscle-driven, forward-dynamic hybrid FE/multibody model of the lumbosacral spine of "
        f"Remus et al. (2023). {len(done)} of {len(status)} stages of the study ran in this workflow; every number "
        "below was computed by the pipeline from the pinned, checksum-verified inputs.", "small")]
    blocks.append(Table(status, "Stages of the study and their status in this run (paper section of Remus et al. 2023).",
                        columns=(Column("stage"), Column("paper section", "section", fmt="text"), Column("status")),
                        label="tab_status", font_size=7.5))
    heads = [h for r in reports for h in r.headlines]
    if heads:
        blocks.append(Paragraph("Headline results", "heading"))
        blocks += [Paragraph(h, "small_bullet") for h in heads]
    devs = [d for r in reports for d in r.deviations]
    blocks.append(Paragraph("What deviates", "heading"))
    if devs:
        blocks += [Paragraph(t, "small_bullet") for t in deviation_lines(devs)]
        blocks.append(Paragraph(f"All {len(devs)} deviations with what was expected: [[tab_deviations]].", "small"))
    else:
        blocks.append(Paragraph("No deviation from the criteria and reference values checked in this run.", "small_bullet"))
    blocks.append(Paragraph("Gaps", "heading"))
    blocks += [Paragraph(g, "small_bullet") for g in gaps]
    if synthetic_note:
        blocks.append(Paragraph(synthetic_note, "note"))
    return Section("Summary", tuple(blocks), label="sec_summary")


# ----------------------------------------------------------------------------------------------------------
# deviations, unsourced parameters and gaps
# ----------------------------------------------------------------------------------------------------------

def gaps_section(deviations: Sequence[Deviation], status: pd.DataFrame, unsourced: pd.DataFrame,
                 model_gaps: pd.DataFrame | None, invivo_gaps: pd.DataFrame | None) -> Section:
    blocks: list = []
    dev = pd.DataFrame([{"stage": d.stage, "item": d.item, "found": d.found, "expected": d.expected}
                        for d in deviations], columns=["stage", "item", "found", "expected"])
    blocks.append(Table(dev, f"All {len(dev)} deviations found in this run: results outside their criterion or "
                             "different from the paper or the reference data (also in the summary).",
                        label="tab_deviations"))
    not_run = status[status["status"] == NOT_RUN]
    if len(not_run):
        blocks.append(Paragraph("Stages of the study not run in this workflow: "
                                + "; ".join(f"{r['stage']} (Sect. {r['paper section']})" for _, r in not_run.iterrows())
                                + ". Their results are absent from this report rather than filled in."))
    blocks.append(Table(unsourced, f"Parameters of the project's data tables that could not be sourced ({len(unsourced)}). "
                                   "They are kept as configurable parameters; the values used are modelling choices or "
                                   "defaults, not literature values (set them in config/config.yaml or the data table "
                                   "when sourced).",
                        columns=(Column("table"), Column("item"), Column("value used", fmt="text"), Column("source")),
                        label="tab_unsourced"))
    if model_gaps is not None and len(model_gaps):
        cols = tuple(Column(c) for c in model_gaps.columns)
        blocks.append(Table(model_gaps, f"Values of the active model that are not sourced or are substitutes "
                                        f"({len(model_gaps)}), as recorded by the model build.", columns=cols,
                            label="tab_model_gaps"))
    if invivo_gaps is not None and len(invivo_gaps):
        blocks.append(Table(invivo_gaps, f"Comparison data that could not be obtained ({len(invivo_gaps)} gaps): these "
                                         "comparisons are absent from the report, not approximated.",
                            label="tab_invivo_gaps"))
    return Section("Deviations, unsourced parameters and gaps", tuple(blocks), label="sec_gaps")


# ----------------------------------------------------------------------------------------------------------
# appendix: machine-readable files
# ----------------------------------------------------------------------------------------------------------

# one-line descriptions of the stage outputs by file name (glob patterns; first match wins)
FILE_DESCRIPTIONS: tuple[tuple[str, str], ...] = (
    ("inventory.json", "counts of the imported model objects (discs, fibres, ligaments, facets, meshes, fascicles)"),
    ("inventory.md", "the inventory as readable tables"),
    ("rom.csv", "ROM per load case, moment increment and level: rotations [deg], IDP [MPa], facet, ligament and "
                "fibre forces [N], disc height [mm], convergence"),
    ("rom_summary.json", "L1-S1 at the full moment per case; combined cases per level; follower path used"),
    ("rom_comparison.csv", "model against data/passive_rom_reference.csv (model, reference, difference per quantity)"),
    ("idp_checks.json", "isolated L4/5 under 1000 N, L4/5 moments (facets, symmetry), 500 N follower load (IDP per disc)"),
    ("verification.csv", "physics checks of the passive model: value, unit, criterion, status, source"),
    ("benchmark.json", "computing times, sizes and memory of the passive model for both solver paths; targets"),
    ("follower_path*.csv", "follower-load guide particles and the rotations they cause"),
    ("follower_path.json", "follower-path optimisation record"),
    ("scorecard.csv", "every SpineBench data row: model value, reference, pass rule, pass, normalised difference"),
    ("summary_by_category.csv", "SpineBench tests and rows passed per category"),
    ("simulations.csv", "the SpineBench simulations per station and level"),
    ("not_applicable.csv", "SpineBench tests judged not applicable, with the reason"),
    ("follower_diagnosis.csv", "rotations and IDP under the follower load alone"),
    ("idp_diagnosis.csv", "IDP definitions, NP pressure field and load sharing of isolated L4/5"),
    ("scorecard_summary.md", "the SpineBench scorecard as text"),
    ("spinebench.json", "SpineBench run record: counts per category, follower path, timings"),
    ("landmarks_reference.csv", "landmarks on the reference skeleton (target axes) [m]"),
    ("landmarks_target.csv", "landmarks on the target skeleton [m]"),
    ("landmark_repeatability.csv", "repeatability of every automatic landmark over perturbed runs [m]"),
    ("transforms.json", "the 4x4 transform of every bone (stable layout), landmarks used and excluded"),
    ("registration_residuals.csv", "residuals of the per-bone fits, with leave-one-out errors [m]"),
    ("landmark_residuals.csv", "residual and leave-one-out error of every landmark [m]"),
    ("affine_points.csv", "muscle points after the per-bone transform [m]"),
    ("registered_points.csv", "muscle points projected onto the target bones (stable layout) [m]"),
    ("projection_distances.csv", "projection distances per side and group [m]"),
    ("completed_muscles.csv", "the completed muscle set (mirrored left side, sacral points, TA, abdomen) [m]"),
    ("reference_musculotendon_lengths.csv", "musculotendon lengths of the reference model [m]"),
    ("thorax_substitute.obj", "mesh of the substitute thorax (target axes) [m]"),
    ("thorax_substitute.json", "transform of the substitute thorax and what it was fitted to"),
    ("body_mass_properties.csv", "mass, COM and inertia of the bodies of the muscle model (SI)"),
    ("muscle_completion.json", "corrections made while completing the muscle set; counts per group vs Table 2"),
    ("muscle_table.csv", "one row per muscle path point with the musculotendon parameters (SI)"),
    ("muscle_table.schema.json", "units and meaning of every column of muscle_table.csv"),
    ("muscle_group_summary.csv", "fascicles, wrapped counts (vs Table 2), sum F0, PCSA and lengths per group"),
    ("lss_muscles.osim", "OpenSim 4 model of the muscles on the target skeleton"),
    ("wrap_contact.csv", "fraction of each wrapped fascicle's path inside its wrapping surface"),
    ("subjects.csv", "subjects of the motion-capture cohort (age, height, mass)"),
    ("manifest.json", "how the synthetic cohort was generated (seed, noise, per-subject parameters)"),
    ("*.c3d", "motion-capture recordings (C3D)"),
    ("*_subject_curves.csv", "marker displacement curves per subject and movement [mm]"),
    ("*_reference_curves.csv", "DTW reference curves and their polynomials [mm]"),
    ("*_polynomial_fits.json", "polynomial lines of best fit of the reference curves (degree by BIC)"),
    ("*_fitted_coefficients.json", "fitted Eq. 2 coefficients, identifiability, optimisation histories, seed"),
    ("*_parameter_recovery.csv", "fitted against generating coefficients, relative error, identifiability"),
    ("model_summary.json", "the active model: bodies, groups vs Table 2, exciters, wrapping, FrameSpring, IAP, "
                           "values not sourced, OpenSim check"),
    ("forward.csv", "forward run per time step: thorax rotation [deg], energies [J], forces [N], IAP [mmHg]"),
    ("forward_summary.json", "forward run record: status, timings, final state, energy balance"),
    ("lss_active.osim", "OpenSim 4 model of the active model"),
    ("moment_arms.csv", "musculotendon lengths and moment arms per fascicle, level, axis and pose [m]"),
    ("moment_arms_opensim.csv", "the same lengths and moment arms from OpenSim and the difference [m]"),
    ("summary.csv", "one row per load-case run: status, IDP, IAP, muscle force, thorax error"),
    ("comparison.csv", "load-case model values against the in vivo values"),
    ("emg_trends.csv", "load-case muscle activity against the published EMG trends"),
    ("rhythm.csv", "lumbar segmental rotation shares per load case"),
    ("equilibrium.json", "final static state of one load-case run"),
    ("timeseries.csv", "one load-case run per time step"),
    ("calibration_k.csv", "calibration of the maximum specific muscle tension K"),
    ("calibration_rhythm.csv", "calibration of the lumbar segmental rotation contributions"),
)


def _describe(path: Path) -> str:
    name = path.name
    base = next((d for pat, d in FILE_DESCRIPTIONS if fnmatch(name, pat)), "")
    shape = ""
    if path.is_dir():
        n = sum(1 for _ in path.iterdir())
        shape = f"folder, {n} files"
        base = base or {"vtu_flexion_FL": "VTU files of discs and facets at the full flexion moment with follower load "
                                          "(displacement [m], pressure [Pa], contact force [N])",
                        "sdf_grids": "signed-distance grids of the articular processes"}.get(name, "")
    elif path.suffix == ".csv" and path.is_file():
        try:
            with path.open(encoding="utf-8") as fh:
                header = fh.readline()
                n_rows = sum(1 for _ in fh)
            shape = f"{n_rows} rows × {len(header.split(','))} columns"
        except (OSError, UnicodeDecodeError):
            shape = ""
    elif path.suffix == ".json" and path.is_file():
        try:
            obj = json.loads(path.read_text(encoding="utf-8"))
            shape = f"{len(obj)} keys" if isinstance(obj, dict) else f"{len(obj)} entries"
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            shape = ""
    if not path.exists():
        shape = "missing"
    return "; ".join(s for s in (base, shape) if s)


def _size(path: Path) -> str:
    if not path.exists():
        return "–"
    n = path.stat().st_size if path.is_file() else sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    for unit, f in (("MB", 1e6), ("kB", 1e3)):
        if n >= f:
            return f"{n / f:.1f}\u00a0{unit}"
    return f"{n}\u00a0B"


def file_listing(stage_files: Mapping[str, Iterable[str | Path]], root: str | Path | None = None) -> pd.DataFrame:
    """The machine-readable outputs of every stage (figures are in the report) with a one-line description;
    files of one pattern in one folder (e.g. the C3D recordings) share a row."""
    rows, seen = [], set()
    titles = {st.key: st.title for st in STUDY_STAGES}
    for key, paths in stage_files.items():
        groups: dict[tuple[str, str], list[Path]] = {}
        for p in (Path(x) for x in paths):
            if p.suffix == ".png" or p in seen:
                continue
            seen.add(p)
            pat = next((pt for pt, _ in FILE_DESCRIPTIONS if pt.startswith("*.") and fnmatch(p.name, pt)), None)
            groups.setdefault((str(p.parent), pat or p.name), []).append(p)
        for (folder, _), ps in groups.items():
            p = ps[0]
            shown = p if root is None else _relative(p, Path(root))
            if len(ps) > 1:
                shown = Path(str(shown.parent)) / f"*{Path(ps[0]).suffix}"
                desc = _describe(p).split(";")[0] + f" ({len(ps)} files: {ps[0].name} … {ps[-1].name})"
                size = "–"
            else:
                desc, size = _describe(p), _size(p)
            rows.append({"stage": titles.get(key, key), "file": str(shown), "size": size, "content": desc})
    return pd.DataFrame(rows, columns=["stage", "file", "size", "content"])


def _relative(p: Path, root: Path) -> Path:
    try:
        return p.absolute().relative_to(root.absolute())
    except ValueError:
        return p


def _flatten(obj, prefix: str = "") -> list[tuple[str, str]]:
    out = []
    if isinstance(obj, Mapping):
        for k in sorted(obj, key=str):
            out += _flatten(obj[k], f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(obj, (list, tuple)) and any(isinstance(v, (Mapping, list, tuple)) for v in obj):
        out.append((prefix, json.dumps(obj, default=str)))
    else:
        out.append((prefix, ", ".join(map(str, obj)) if isinstance(obj, (list, tuple)) else str(obj)))
    return out


def appendix_section(listing: pd.DataFrame, config: Mapping | None, root_note: str) -> Section:
    blocks: list = [Paragraph("The machine-readable results of every stage are listed here, not printed: the tables "
                              "and figures of the sections above are drawn from them. " + root_note, "small"),
                    Table(listing, f"Machine-readable outputs of the stages ({len(listing)} entries, in the order of the "
                                   "sections; figures are shown in the sections).",
                          columns=(Column("file"), Column("size", fmt="text"), Column("content")), label="tab_files")]
    if config is not None:
        cfg = pd.DataFrame(_flatten(dict(config)), columns=["key", "value"])
        blocks.append(Section("Configuration", (Table(
            cfg, f"The configuration of this run after validation and defaults ({len(cfg)} keys).",
            columns=(Column("key"), Column("value", fmt="text")), label="tab_config"),), new_page=False))
    return Section("Appendix: machine-readable files and configuration", tuple(blocks), label="sec_appendix")


# ----------------------------------------------------------------------------------------------------------
# the document
# ----------------------------------------------------------------------------------------------------------

def build_document(stage_files: Mapping[str, Iterable[str | Path]], invivo_csv: str | Path, title: str,
                   config: Mapping | None = None, root: str | Path = ".", gaps_csv: str | Path | None = None,
                   data_dir: str | Path | None = None, generated: str | None = None,
                   revision: str | None = None) -> Document:
    """The report as a :class:`~analysis.document.Document` (see :func:`build_report`)."""
    root = Path(root)
    stage_files = {k: [Path(p) for p in v] for k, v in stage_files.items()}
    status = stage_status(stage_files)
    invivo = pd.read_csv(invivo_csv)
    status_of = dict(zip(status["rule"], status["status"]))
    reports: list[StageReport] = []
    for keys, builder in SECTION_ORDER:
        files = files_by_name([p for k in keys for p in stage_files.get(k, [])])
        rep = load_case_report(files, invivo=invivo) if builder is load_case_report else builder(files)
        present = any(stage_files.get(k) for k in keys)
        if not present and builder not in (calibration_report, load_case_report):
            rep = StageReport(Section(rep.section.title, (Paragraph(
                "This stage has no outputs in this workflow.", "note"),), label=rep.section.label, status=NOT_RUN))
        elif present and len(keys) == 1 and status_of.get(keys[0], "done") != "done":
            rep = replace(rep, section=replace(rep.section, status=status_of[keys[0]]))
        reports.append(rep)
    # SpineBench validates the passive model: its section is a sub-section of the passive one
    by_label = {r.section.label: r for r in reports}
    if "sec_passive" in by_label and "sec_spinebench" in by_label and by_label["sec_passive"].section.status is None:
        p, sb = by_label["sec_passive"], by_label["sec_spinebench"]
        merged = StageReport(Section(p.section.title, p.section.blocks + (sb.section,), label=p.section.label),
                             p.headlines + sb.headlines, p.deviations + sb.deviations)
        reports = [merged if r is p else r for r in reports if r is not sb]
    unsourced = unsourced_parameters(Path(data_dir) if data_dir else Path(invivo_csv).parent)
    invivo_gaps = pd.read_csv(gaps_csv) if gaps_csv is not None else None
    model_gaps = None
    active = files_by_name(stage_files.get("active_model", []))
    if "model_summary.json" in active and active["model_summary.json"].is_file():
        ns = json.loads(active["model_summary.json"].read_text(encoding="utf-8")).get("not_sourced", [])
        model_gaps = pd.DataFrame(ns) if ns else None
    devs = [d for r in reports for d in r.deviations]
    not_run = status[status["status"] == NOT_RUN]
    gaps = []
    if len(not_run):
        gaps.append(f"{len(not_run)} stages not run (Sect. {', '.join(not_run['paper section'])}; [[tab_status]]): "
                    "their results are absent, not filled in.")
    synth = status[status["status"].str.contains("SYNTHETIC")]
    if len(synth):
        gaps.append(f"Driven by SYNTHETIC input (no public recordings): {', '.join(synth['stage'])}.")
    gaps.append(f"{len(unsourced)} parameters of the data tables could not be sourced ([[tab_unsourced]])"
                + (f"; {len(model_gaps)} values of the active model are substitutes or not sourced ([[tab_model_gaps]])"
                   if model_gaps is not None else "") + ".")
    if invivo_gaps is not None and len(invivo_gaps):
        gaps.append(f"{len(invivo) } in vivo reference values are available; {len(invivo_gaps)} kinds of comparison "
                    f"data could not be obtained ([[tab_invivo_gaps]]).")
    sections = [summary_section(status, reports, gaps)]
    sections += [r.section for r in reports]
    sections.append(gaps_section(devs, status, unsourced, model_gaps, invivo_gaps))
    sections.append(appendix_section(file_listing(stage_files, root), config,
                                     "Paths are relative to the working directory of the run."))
    generated = generated or _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    revision = revision or git_revision(root)
    subtitle = (
        "Rebuild of Remus et al. (2023) Front. Bioeng. Biotechnol. 11:1223007: a muscle-driven, forward-dynamic "
        "hybrid FE/multibody model of the human lumbosacral spine, validated against in vitro and in vivo data.",
        f"Generated {generated} from git revision {revision}.",
        "Every number in this report was computed by the pipeline from the pinned, checksum-verified input data "
        "(data/reference_manifest.csv); stages that did not run are listed as such, nothing is filled in by hand.",
    )
    return Document(title, subtitle, tuple(sections), footer=title)


def build_report(output: str | Path, stage_files: Mapping[str, Iterable[str]], invivo_csv: str | Path,
                 title: str, config: Mapping | None = None, root: str | Path = ".",
                 gaps_csv: str | Path | None = None) -> Path:
    """Write the PDF report atomically and return its path.

    ``stage_files``: report section key (:data:`STUDY_STAGES`) -> the files of that stage; the keys
    ``load_cases``, ``calibration_k`` and ``calibration_rhythm`` feed the load-case and calibration
    sections (file names in :func:`analysis.report_sections.load_case_report` and
    :func:`~analysis.report_sections.calibration_report`)."""
    doc = build_document(stage_files, invivo_csv, title, config=config, root=root, gaps_csv=gaps_csv)
    with atomic_path(output) as tmp:
        render_pdf(doc, tmp)
    return Path(output)


def render_report(doc: Document, output: str | Path) -> Layout:
    """Write a document atomically; returns its layout (pages, section pages, table widths)."""
    with atomic_path(output) as tmp:
        lay = render_pdf(doc, tmp)
    return lay
