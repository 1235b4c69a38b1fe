"""What each stage of the study contributes to the validation report.

Every builder takes the stage's files by name (``{"rom.csv": Path, ...}``, see :func:`files_by_name`) and
returns a :class:`StageReport`: the stage's :class:`~analysis.document.Section` (tables and figures whose
captions are written from the values they show), the headline results for the summary page and the
deviations found (a failed check, a count that differs from the paper, a test category that mostly fails).
A builder shows what its files contain and says which expected file is missing; it never fills in a value.

Load cases and calibrations (:func:`load_case_report`, :func:`calibration_report`) take whichever of their
tables and figures exist and show the status "not run" when their summary table is absent.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from analysis.document import Block, Column, Figure, Paragraph, Section, Table, figure, format_number
from analysis.load_case_comparison import LEVEL_LABELS
from preprocessing.core.errors import LSSInputError
from sim.studies.calibration import EVALUATED_LEVELS, SATURATION, TRACKING_LIMIT_DEG

NOT_RUN = "not run"


@dataclass(frozen=True)
class Deviation:
    """A result that differs from what was expected (a criterion, the paper, the reference data)."""
    stage: str
    item: str
    found: str
    expected: str
    ref: str | None = None        # label of the table or figure that shows it
    short: str | None = None      # the summary's wording (default: "item: found (expected ...)")

    def sentence(self) -> str:
        where = f" ([[{self.ref}]])" if self.ref else ""
        return f"{self.stage}: {self.item}: {self.found} (expected {self.expected}){where}."


@dataclass(frozen=True)
class StageReport:
    section: Section
    headlines: tuple[str, ...] = ()
    deviations: tuple[Deviation, ...] = ()


# ----------------------------------------------------------------------------------------------------------
# reading the stage files
# ----------------------------------------------------------------------------------------------------------

def files_by_name(paths: Iterable[str | Path]) -> dict[str, Path]:
    """Stage files keyed by file name; of several files of one name the one nearest the top of the
    folder tree is kept (``load_cases/summary.csv`` before ``load_cases/N0_1_TA/summary.csv``)."""
    ps = [Path(p) for p in paths]
    out: dict[str, Path] = {}
    for _, p in sorted(enumerate(ps), key=lambda ip: (len(ip[1].parts), ip[0])):   # stable: input order kept
        out.setdefault(p.name, p)
    return {n: p for n, p in sorted(out.items(), key=lambda kv: ps.index(kv[1]))}


def _find(files: Mapping[str, Path], suffix: str) -> Path | None:
    """The existing file whose name is ``suffix`` or ends with ``_<suffix>``."""
    for name in sorted(files):
        if (name == suffix or name.endswith("_" + suffix)) and Path(files[name]).is_file():
            return Path(files[name])
    return None


def read_csv(path: Path | None) -> pd.DataFrame | None:
    if path is None or not Path(path).is_file():
        return None
    try:
        return pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise LSSInputError(path, f"not a readable CSV table ({exc})", expected="the table the stage writes")


def read_json(path: Path | None) -> dict | None:
    if path is None or not Path(path).is_file():
        return None
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise LSSInputError(path, f"not a readable JSON record ({exc})", expected="the record the stage writes")


def _require(df: pd.DataFrame, cols: Sequence[str], path: Path | None) -> None:
    missing = [c for c in cols if c not in df.columns]
    if missing:
        raise LSSInputError(path, f"missing column(s) {missing}", expected=f"columns {list(cols)}")


def _missing(files: Mapping[str, Path], names: Sequence[str]) -> list[str]:
    return [n for n in names if _find(files, n) is None]


def _missing_note(names: Sequence[str]) -> list[Block]:
    return [Paragraph("Expected output(s) not present: " + ", ".join(names) + ".", "note")] if names else []


def _fig(files: Mapping[str, Path], name: str, caption: str, **kw) -> list[Figure]:
    p = _find(files, name)
    return [figure(p, caption, **kw)] if p is not None else []


def _num(x, digits: int = 3) -> str:
    return format_number(x, digits)


def _as_bool(v) -> bool | None:
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return None
    s = str(v).strip().lower()
    if s in ("true", "pass", "passed", "yes", "1", "ok", "met", "within", "agrees"):
        return True
    if s in ("false", "fail", "failed", "no", "0", "not met", "outside", "disagrees"):
        return False
    return None


def _range(values: pd.Series, names: pd.Series, unit: str, scale: float = 1.0) -> str:
    v = values.astype(float) * scale
    i, j = int(np.argmin(v.values)), int(np.argmax(v.values))
    return f"{_num(v.iloc[i])} {unit} ({names.iloc[i]}) to {_num(v.iloc[j])} {unit} ({names.iloc[j]})"


# ----------------------------------------------------------------------------------------------------------
# input data
# ----------------------------------------------------------------------------------------------------------

def inventory_report(files: Mapping[str, Path]) -> StageReport:
    inv = read_json(_find(files, "inventory.json"))
    blocks: list[Block] = []
    heads: list[str] = []
    if inv is not None:
        t = inv.get("totals", {})
        labels = [("discs", "intervertebral discs (FE)"), ("disc_nodes", "disc nodes"),
                  ("disc_free_nodes", "free disc nodes (not bonded to a vertebra)"),
                  ("hex8_np", "hex8 elements, nucleus (NP)"), ("hex8_an", "hex8 elements, annulus (AN)"),
                  ("fibre_strands", "annulus collagen-fibre strands"), ("two_point_springs", "two-point ligament springs"),
                  ("multi_point_strands", "multi-point ligament strands (ALL, PLL)"),
                  ("facet_surfaces", "facet contact surfaces"), ("muscle_fascicles", "muscle fascicles (reference set)")]
        rows = [{"component": lab, "count": t[k]} for k, lab in labels if k in t]
        blocks.append(Paragraph(
            "The passive model is imported from the published ArtiSynth model of Remus et al. (2021) (VHP-based "
            "lumbosacral spine); the muscles from the reference set of Christophy et al. (2012). The counts below "
            "are read from the imported objects, not from the papers."))
        if rows:
            blocks.append(Table(pd.DataFrame(rows), "Components of the imported model, counted from the input files "
                                f"({t.get('discs', '?')} discs, {t.get('muscle_fascicles', '?')} fascicles).",
                                label="tab_inventory"))
        discs = inv.get("discs", {})
        if discs:
            d = pd.DataFrame([{"disc": k, **{c: v.get(c) for c in ("nodes", "hex8_np", "hex8_an", "fibre_strands",
                                                                   "volume_np_mm3", "volume_an_mm3", "np_volume_fraction")}}
                              for k, v in discs.items()])
            frac = d["np_volume_fraction"].astype(float)
            blocks.append(Table(d, f"Finite-element discs as imported. The nucleus takes {_num(frac.min())}–"
                                   f"{_num(frac.max())} of the disc volume.",
                                columns=(Column("disc"), Column("nodes"), Column("hex8_np", "hex8 NP"),
                                         Column("hex8_an", "hex8 AN"), Column("fibre_strands", "fibre strands"),
                                         Column("volume_np_mm3", "volume NP", "mm³"),
                                         Column("volume_an_mm3", "volume AN", "mm³"),
                                         Column("np_volume_fraction", "NP fraction", "-"))))
        corr = inv.get("muscles", {}).get("corrections", [])
        if corr:
            blocks.append(Paragraph(f"The reader of the reference muscle file made {len(corr)} correction(s) of "
                                    "defects of the file (listed in inventory.md).", "note"))
    blocks += _fig(files, "skeleton_views.png",
                   "Imported skeletons in the three views of Remus et al. (2023) Fig. 1 (A right lateral, B right "
                   "front, C left rear). Top: target, the VHP lumbosacral spine with its FE discs (blue), pelvis and "
                   "humeri; bottom: the reference skeleton of Christophy et al. (2012) in the target axes. The "
                   "reference is taller and posed differently; the registration ([[sec_registration]]) maps "
                   "its muscle points onto the target.", max_height_in=5.2)
    blocks += _missing_note(_missing(files, ["inventory.json", "skeleton_views.png"]))
    return StageReport(Section("Input data and model inventory", tuple(blocks), label="sec_inventory"), tuple(heads))


# ----------------------------------------------------------------------------------------------------------
# passive model
# ----------------------------------------------------------------------------------------------------------

_MAIN_AXIS = {"flexion": "flexion_deg", "extension": "flexion_deg", "left_lateral_bending": "lateral_bending_deg",
              "right_lateral_bending": "lateral_bending_deg", "left_axial_rotation": "axial_rotation_deg",
              "right_axial_rotation": "axial_rotation_deg"}
_LEVELS = ("L12", "L23", "L34", "L45", "L51")


def rom_tables(rom: pd.DataFrame, path: Path | None = None) -> dict[str, pd.DataFrame]:
    """The ROM tables of the report from ``rom.csv``: ``total`` (L1-S1 at the largest moment of each case,
    with the L4/5 IDP and the facet force of all joints) and ``levels`` (the rotation about the case's
    main axis of every level at that moment)."""
    _require(rom, ["case", "moment_Nm", "follower_N", "direction", "level", "flexion_deg", "lateral_bending_deg",
                   "axial_rotation_deg"], path)
    full = rom.loc[rom.groupby("case", sort=False)["moment_Nm"].transform("max") == rom["moment_Nm"]]
    tot = full[full["level"] == "L1-S1"].copy()
    tot["main_deg"] = [r[_MAIN_AXIS.get(r["direction"], "flexion_deg")] for _, r in tot.iterrows()]
    rows = []
    for _, r in full[full["level"].isin(_LEVELS)].iterrows():
        rows.append({"case": r["case"], "level": r["level"], "value": r[_MAIN_AXIS.get(r["direction"], "flexion_deg")]})
    lv = pd.DataFrame(rows)
    levels = (lv.pivot_table(index="case", columns="level", values="value", sort=False).reset_index()
              if len(lv) else pd.DataFrame(columns=["case"]))
    levels = levels.merge(tot[["case", "main_deg"]], on="case", how="left")
    levels.columns.name = None
    return {"total": tot.reset_index(drop=True), "levels": levels}


def _stiffening(rom: pd.DataFrame) -> str:
    """How the L1-S1 rotation per N m changes from the first to the last moment increment (the cases'
    main axes): a spine that stiffens with load rotates less per N m at the end."""
    tot = rom[rom["level"] == "L1-S1"]
    first, last, names = [], [], []
    for case, g in tot.groupby("case", sort=False):
        g = g.sort_values("moment_Nm")
        if len(g) < 3:
            continue
        col = _MAIN_AXIS.get(str(g["direction"].iloc[0]), "flexion_deg")
        m, r = g["moment_Nm"].to_numpy(float), g[col].abs().to_numpy(float)
        dm = np.diff(m)
        ok = dm > 0
        if ok.sum() < 2:
            continue
        slope = np.diff(r)[ok] / dm[ok]
        first.append(slope[0])
        last.append(slope[-1])
        names.append(case)
    if not names:
        return ""
    first, last = np.array(first), np.array(last)
    n_stiff = int((last < first).sum())
    return (f"The rotation per N m falls from {_num(np.median(first))}°/N m in the first moment increment to "
            f"{_num(np.median(last))}°/N m in the last (medians over the cases): {n_stiff} of {len(names)} cases stiffen "
            "with the moment, the non-linear shape of the lumbar spine in vitro.")


def _rom_headline(tot: pd.DataFrame) -> str | None:
    """L1-S1 range of motion per direction (left/right means) of the pure-moment cases or else the
    follower-load cases."""
    for prefix, what in (("pure_", "pure moment"), ("FL_", "with follower load")):
        sub = tot[tot["case"].str.startswith(prefix)]
        if not len(sub):
            continue
        parts = []
        for label, dirs in (("flexion", ["flexion"]), ("extension", ["extension"]),
                            ("lateral bending", ["left_lateral_bending", "right_lateral_bending"]),
                            ("axial rotation", ["left_axial_rotation", "right_axial_rotation"])):
            v = sub[sub["direction"].isin(dirs)]["main_deg"].abs()
            if len(v):
                parts.append(f"{label} {_num(v.mean())}°")
        m, fl = sub["moment_Nm"].max(), sub["follower_N"].max()
        load = f"{_num(m)} N m {what}" + (f" ({_num(fl)} N)" if prefix == "FL_" else "")
        return f"Passive L1–S1 range of motion at {load}: " + ", ".join(parts) + " ([[tab_rom]])."
    return None


def passive_report(files: Mapping[str, Path]) -> StageReport:
    blocks: list[Block] = []
    heads: list[str] = []
    devs: list[Deviation] = []
    stage = "Passive model"

    # -- range of motion --------------------------------------------------------------------------------
    rom_path = _find(files, "rom.csv")
    rom = read_csv(rom_path)
    rom_blocks: list[Block] = []
    if rom is not None and len(rom):
        t = rom_tables(rom, rom_path)
        tot = t["total"]
        conv = tot["converged"].map(_as_bool) if "converged" in tot else pd.Series([True] * len(tot))
        n_fail = int((conv == False).sum())  # noqa: E712
        fl_cases = tot[tot["follower_N"] > 0]
        rom_blocks.append(Paragraph(
            f"{len(tot)} load cases of the passive L1–S1 model (pure moments, moments under a follower load, and "
            "the combined loads of Dreischarf et al. 2014) were solved statically, each moment in increments; "
            "rotations are Cardan angles (y–x′–z″) of each vertebra relative to the one below, from the "
            "unloaded reference state (flexion, right lateral bending and left axial rotation positive)."))
        cols = [Column("case"), Column("moment_Nm", "moment", "N m"), Column("follower_N", "follower", "N"),
                Column("flexion_deg", "flexion", "deg"), Column("lateral_bending_deg", "lateral bending", "deg"),
                Column("axial_rotation_deg", "axial rotation", "deg")]
        if "idp_MPa" in tot:
            cols.append(Column("idp_MPa", "IDP L4/5", "MPa"))
        if "facet_force_N" in tot:
            cols.append(Column("facet_force_N", "facet force, all joints", "N"))
        if "converged" in tot:
            cols.append(Column("converged"))
        flex = tot[tot["direction"] == "flexion"]["main_deg"]
        ext = tot[tot["direction"] == "extension"]["main_deg"]
        concl = (f"Flexion reaches {_num(flex.abs().max())}° and extension {_num(ext.abs().max())}°; "
                 if len(flex) and len(ext) else "")
        coupled = ""
        lb = tot[tot["direction"].str.contains("lateral_bending")]
        if len(lb):
            coupled = (f"lateral bending couples at most {_num(lb['axial_rotation_deg'].abs().max())}° of axial "
                       "rotation. ")
        rom_blocks.append(Table(
            tot, f"L1–S1 rotations at the largest moment of each load case, with the L4/5 intradiscal pressure "
                 f"and the summed contact force of the ten facet joints. {concl}{coupled}"
                 + (f"{len(tot) - n_fail} of {len(tot)} cases converged." if "converged" in tot else ""),
            columns=tuple(cols), label="tab_rom"))
        if len(t["levels"].columns) > 2:
            lvl = t["levels"]
            lcols = [Column("case")] + [Column(c, f"{c[:2]}/{c[2:]}".replace("/1", "/S1") if c == "L51" else
                                               f"{c[:2]}/L{c[2:]}", "deg") for c in _LEVELS if c in lvl] + \
                [Column("main_deg", "L1–S1", "deg")]
            share = ""
            if "L51" in lvl and "L45" in lvl and len(flex):
                fx = lvl[lvl["case"].isin(tot[tot["direction"] == "flexion"]["case"])]
                if len(fx):
                    seg = fx[[c for c in _LEVELS if c in fx]].abs()
                    top = seg.mean().idxmax()
                    share = f" In flexion the largest segmental rotation is at {top[:2]}/{top[2:]}."
                    share = share.replace("L5/1", "L5/S1")
            rom_blocks.append(Table(lvl, "Segmental rotation about the main axis of each load case at its largest "
                                         "moment (L1/L2 … L5/S1) and the L1–S1 total." + share,
                                    columns=tuple(lcols), label="tab_rom_levels"))
        h = _rom_headline(tot)
        if h:
            heads.append(h)
        if n_fail:
            devs.append(Deviation(stage, "ROM load cases not converged", f"{n_fail} of {len(tot)}", "all converged",
                                  "tab_rom"))
        stiff = _stiffening(rom)
        fl_only = tot[tot["case"].str.startswith("FL_")]
        rom_blocks += _fig(files, "rom_moment_rotation.png",
                           "L1–S1 moment–rotation curves in the three anatomical planes"
                           + (f" (follower load {_num(fl_only['follower_N'].max())} N)" if len(fl_only) else "")
                           + ". " + stiff, label="fig_rom")
        rom_blocks += _fig(files, "rom_levels.png",
                           "Segmental rotations at the full moment per level and load case; compare the distribution "
                           "over the levels with [[tab_rom_levels]]." if len(t["levels"].columns) > 2 else
                           "Segmental rotations at the full moment per level and load case.")
    cmp_ = read_csv(_find(files, "rom_comparison.csv"))
    if cmp_ is not None and len(cmp_):
        qs = sorted({c[:-len("_difference")] for c in cmp_.columns if c.endswith("_difference")})
        rows = []
        for q in qs:
            d = cmp_[f"{q}_difference"].astype(float).abs()
            rows.append({"quantity": q, "rows": int(d.notna().sum()), "median": d.median(), "max": d.max()})
        tab = pd.DataFrame(rows)
        rom_blocks.append(Table(tab, "Passive model against the in vitro reference table (data/passive_rom_reference"
                                     ".csv): absolute differences model − reference per quantity.",
                                columns=(Column("quantity"), Column("rows"), Column("median", "median |difference|"),
                                         Column("max", "max |difference|")), label="tab_rom_reference"))
        heads.append(f"Passive ROM against the in vitro reference table: {len(cmp_)} rows compared ([[tab_rom_reference]]).")
    elif rom is not None:
        rom_blocks.append(Paragraph(
            "The in vitro ROM targets of the 2021 validation (Remus et al. 2021, PLoS ONE, tables and figures) are "
            "not available to this project ([[sec_gaps]]); the passive model is compared with published in "
            "vitro tests through the SpineBench scorecard ([[sec_spinebench]]).", "note"))
    missing = _missing(files, ["rom.csv", "rom_moment_rotation.png", "rom_levels.png"])
    blocks.append(Section("Range of motion", tuple(rom_blocks + _missing_note(missing)), label="sec_rom"))

    # -- verification checks ----------------------------------------------------------------------------
    ver_path = _find(files, "verification.csv")
    ver = read_csv(ver_path)
    vblocks: list[Block] = []
    if ver is not None and len(ver):
        _require(ver, ["check", "value", "unit", "criterion", "status"], ver_path)
        st = ver["status"].astype(str).str.lower()
        judged = ver[st.isin(["pass", "fail"])]
        failed = ver[st == "fail"]
        concl = (f"{len(judged) - len(failed)} of {len(judged)} checks with a criterion pass"
                 + (f"; failing: {'; '.join(f'{r.check} = {_num(r.value)} (criterion {r.criterion})' for r in failed.itertuples())}"
                    if len(failed) else "") + ". Rows marked 'reported' have no criterion.")
        cols = [Column("check"), Column("value", fmt="auto"), Column("unit", fmt="text"), Column("criterion", fmt="text"),
                Column("status")]
        if "source" in ver:
            cols.append(Column("source"))
        vblocks.append(Table(ver, "Physics checks of the passive model (intradiscal pressure under axial compression, "
                                  "facet contact in flexion and extension, mirror symmetry). " + concl,
                             columns=tuple(cols), label="tab_verification"))
        heads.append(f"Passive-model checks: {len(judged) - len(failed)} of {len(judged)} pass ([[tab_verification]]).")
        for r in failed.itertuples():
            devs.append(Deviation(stage, str(r.check), f"{_num(r.value)} {r.unit if r.unit != '-' else ''}".strip(),
                                  str(r.criterion), "tab_verification"))
    idp = read_json(_find(files, "idp_checks.json"))
    if idp is not None and isinstance(idp.get("follower_500N"), dict):
        f5 = idp["follower_500N"]
        idp_lv = f5.get("idp_MPa", {})
        if idp_lv:
            ff = f5.get("facet_force_N", {})
            tab = pd.DataFrame([{"disc": k, "idp_MPa": v, "facet_left_N": ff.get(f"{k}l"), "facet_right_N": ff.get(f"{k}r")}
                                for k, v in idp_lv.items()])
            vals = pd.Series(idp_lv, dtype=float)
            vblocks.append(Table(tab, f"Intradiscal pressure (NP-node mean) and facet contact force per joint of the full "
                                      f"model under a {_num(f5.get('follower_N', 500))} N follower load alone. The IDP "
                                      f"ranges from {_num(vals.min())} MPa ({vals.idxmin()}) to {_num(vals.max())} MPa "
                                      f"({vals.idxmax()}).",
                                 columns=(Column("disc"), Column("idp_MPa", "IDP", "MPa"),
                                          Column("facet_left_N", "facet force, left", "N"),
                                          Column("facet_right_N", "facet force, right", "N"))))
    missing = _missing(files, ["verification.csv", "idp_checks.json"])
    blocks.append(Section("Verification checks", tuple(vblocks + _missing_note(missing)), label="sec_verification"))

    # -- performance ------------------------------------------------------------------------------------
    bench = read_json(_find(files, "benchmark.json"))
    pblocks: list[Block] = []
    if bench is not None and bench.get("targets"):
        tg = pd.DataFrame(bench["targets"])
        cols = [Column("figure", "quantity")] + [Column(c, h, "s") for c, h in (("today_s", "numpy + SuperLU"),
                                                                              ("new_s", "compiled + CHOLMOD"),
                                                                              ("target_s", "target")) if c in tg]
        if "met" in tg:
            cols.append(Column("met"))
        met = tg["met"].map(_as_bool) if "met" in tg else pd.Series(dtype=bool)
        n_met = int((met == True).sum())  # noqa: E712
        new = bench.get("new", {})
        size = (f" Model size: {new.get('free_fe_dofs')} free FE DoFs, {new.get('rigid_dofs')} rigid DoFs, "
                f"{new.get('disc_elements')} disc and {new.get('facet_elements')} facet elements." if new else "")
        pblocks.append(Table(tg, f"Computing times of the passive model on this machine ({bench.get('machine', {}).get('cpus', '?')} "
                                 f"CPUs) for the two solver paths against the project's targets: {n_met} of {len(tg)} "
                                 f"targets met.{size}", columns=tuple(cols), label="tab_benchmark"))
        if len(tg) and n_met < len(tg):
            devs.append(Deviation("Performance", "timing targets of the passive model",
                                  f"{len(tg) - n_met} of {len(tg)} not met", "all met", "tab_benchmark"))
    pblocks += _missing_note(_missing(files, ["benchmark.json"]))
    blocks.append(Section("Computing performance", tuple(pblocks), label="sec_benchmark"))
    return StageReport(Section("Passive model and its validation", tuple(blocks), label="sec_passive"),
                       tuple(heads), tuple(devs))


def spinebench_report(files: Mapping[str, Path]) -> StageReport:
    stage = "SpineBench"
    blocks: list[Block] = []
    heads: list[str] = []
    devs: list[Deviation] = []
    rec = read_json(_find(files, "spinebench.json")) or {}
    cat_path = _find(files, "summary_by_category.csv")
    cat = read_csv(cat_path)
    if rec.get("citation"):
        blocks.append(Paragraph(
            f"{rec['citation']} Each SpineBench test is mapped to simulations of the isolated segments or segment "
            "ranges it describes and scored by its own pass rule; tests whose specimen, load or quantity the model "
            "cannot represent are judged not applicable (with the reason). Nothing is tuned to the scorecard"
            + (f"; follower path: {rec['follower_path']}." if rec.get("follower_path") else ".")))
    if cat is not None and len(cat):
        _require(cat, ["category", "tests", "tests_applicable", "tests_passed", "rows_applicable", "rows_passed"], cat_path)
        n_t, n_a, n_p = int(cat["tests"].sum()), int(cat["tests_applicable"].sum()), int(cat["tests_passed"].sum())
        r_a, r_p = int(cat["rows_applicable"].sum()), int(cat["rows_passed"].sum())
        best = cat.loc[(cat["rows_passed"] / cat["rows_applicable"].where(cat["rows_applicable"] > 0)).idxmax()]
        cols = [Column("category"), Column("tests"), Column("tests_applicable", "applicable"),
                Column("tests_passed", "passed"), Column("rows", "data rows") if "rows" in cat else None,
                Column("rows_applicable", "rows applicable"), Column("rows_passed", "rows passed"),
                Column("rows_pass_fraction", "rows passed", fmt="pct") if "rows_pass_fraction" in cat else None,
                Column("median_abs_normalised_difference", "median |normalised difference|", "-")
                if "median_abs_normalised_difference" in cat else None]
        blocks.append(Table(cat, f"SpineBench scorecard per category: {n_p} of {n_a} applicable tests pass ({n_t} tests, "
                                 f"{r_p} of {r_a} applicable data rows). A test passes when all its rows pass. The "
                                 f"normalised difference is (model − reference) / allowed deviation, so values above 1 lie "
                                 f"outside the pass band; the best agreement is in {best['category']}.",
                            columns=tuple(c for c in cols if c is not None), label="tab_spinebench"))
        heads.append(f"SpineBench in vitro scorecard: {n_p} of {n_a} applicable tests pass ({r_p} of {r_a} data rows); "
                     + ", ".join(f"{r.category} {int(r.tests_passed)}/{int(r.tests_applicable)}" for r in cat.itertuples())
                     + " ([[tab_spinebench]]).")
        for r in cat.itertuples():
            if r.tests_applicable > 0 and r.tests_passed / r.tests_applicable < 0.5:
                md = getattr(r, "median_abs_normalised_difference", float("nan"))
                devs.append(Deviation(stage, r.category, f"{int(r.tests_passed)} of {int(r.tests_applicable)} applicable "
                                      f"tests pass, median |normalised difference| {_num(md)}",
                                      "most tests within their pass band", "tab_spinebench",
                                      short=f"{r.category} {int(r.tests_passed)}/{int(r.tests_applicable)} tests pass"))
    if rec.get("not_converged_simulations"):
        devs.append(Deviation(stage, "simulations not converged", str(len(rec["not_converged_simulations"])), "none"))
    sc_path = _find(files, "scorecard.csv")
    sc = read_csv(sc_path)
    bias = ""
    if sc is not None and len(sc) and {"applicable", "pass", "normalised_difference", "category"} <= set(sc.columns):
        f = sc[(sc["applicable"].map(_as_bool) == True) & (sc["pass"].map(_as_bool) == False)]  # noqa: E712
        f = f[f["normalised_difference"].notna()]
        if len(f):
            share = f.groupby("category")["normalised_difference"].agg(lambda x: float((x > 0).mean()))
            n_f = f.groupby("category").size()
            parts = [f"{c}: {_num(100 * share[c])} % of {int(n_f[c])} above" for c in share.index if n_f[c] >= 5]
            if parts:
                bias = (" Share of the failed rows that lie above the band (model larger than the reference) per "
                        "category: " + "; ".join(parts) + " (near 50 %: scatter; near 0 or 100 %: a one-sided bias).")
    blocks += _fig(files, "spinebench.png",
                   "SpineBench scorecard. Left: data rows per category, passed (green), failed (red) and not applicable "
                   "(grey). Right: normalised difference of every scored row; the shaded band is the pass band of the "
                   "rule." + bias, label="fig_spinebench")
    if sc is not None and len(sc) and {"test_id", "applicable", "pass"} <= set(sc.columns):
        a = sc[sc["applicable"].map(_as_bool) == True].copy()  # noqa: E712
        if len(a):
            a["passed"] = a["pass"].map(_as_bool) == True  # noqa: E712
            a["absnd"] = a["normalised_difference"].astype(float).abs() if "normalised_difference" in a else np.nan
            g = a.groupby("test_id", sort=False).agg(category=("category", "first"), source=("source", "first"),
                                                     quantity=("quantity", "first"), level=("level", "first"),
                                                     rows=("passed", "size"), passed=("passed", "sum"),
                                                     absnd=("absnd", "median")).reset_index()
            worst = g[g["passed"] < g["rows"]].sort_values("absnd", ascending=False).head(10)
            if len(worst):
                blocks.append(Table(worst, f"The {len(worst)} failing SpineBench tests with the largest median |normalised "
                                           f"difference| (of {int((g['passed'] < g['rows']).sum())} failing tests). These "
                                           "are where the passive model deviates most from the in vitro data.",
                                    columns=(Column("test_id", "test"), Column("source"), Column("quantity"),
                                             Column("level"), Column("passed", "rows passed"), Column("rows", "rows"),
                                             Column("absnd", "median |normalised difference|", "-")),
                                    label="tab_spinebench_worst"))
    na = read_csv(_find(files, "not_applicable.csv"))
    if na is not None and len(na) and "reason" in na:
        cls = na["reason"].astype(str).str.replace(r"'[^']*'", "'…'", regex=True).str.split(r":| \(", n=1).str[0]
        na = na.assign(reason_class=cls.str.strip())
        agg = na.groupby("reason_class").agg(tests=("test_id", "nunique"),
                                             rows=("rows", "sum") if "rows" in na else ("test_id", "size"))
        agg = agg.reset_index().sort_values("tests", ascending=False)
        top = agg.iloc[0]
        blocks.append(Table(agg, f"Why {na['test_id'].nunique()} SpineBench tests are not applicable to the model, grouped "
                                 f"by reason (quoted labels collapsed); the most frequent reason is '{top['reason_class']}' "
                                 f"({int(top['tests'])} tests).",
                            columns=(Column("reason_class", "reason"), Column("tests"), Column("rows", "data rows"))))
    idd = read_csv(_find(files, "idp_diagnosis.csv"))
    if idd is not None and len(idd) and {"quantity", "case", "value"} <= set(idd.columns):
        names = {"idp_node_mean": "IDP, NP-node mean (the model's IDP)", "idp_volume_mean": "IDP, volume-weighted NP mean",
                 "idp_central": "IDP, central NP element", "idp_all_elements": "IDP, nodal over all disc elements",
                 "np_pressure_anterior_half": "NP pressure, anterior half", "np_pressure_posterior_half":
                 "NP pressure, posterior half", "axial_force_disc": "axial force on the disc",
                 "axial_force_facets": "axial force on the facets", "axial_force_ligaments": "axial force on the ligaments"}
        keep = list(names)
        sub = idd[idd["quantity"].isin(keep) & (idd["case"] != "reference")]
        if len(sub):
            pv = sub.pivot_table(index="quantity", columns="case", values="value", sort=False)
            units = idd.drop_duplicates("quantity").set_index("quantity")["unit"] if "unit" in idd else None
            pv = pv.reindex([k for k in keep if k in pv.index]).reset_index()
            if units is not None:
                pv.insert(1, "unit", pv["quantity"].map(units))
            pv.columns.name = None
            cases = [c for c in pv.columns if c not in ("quantity", "unit")]
            v = pv.set_index("quantity")
            txt = ""
            if "idp_node_mean" in v.index and "idp_volume_mean" in v.index and cases:
                c0 = cases[0]
                txt = (f" Under {c0} the IDP definitions differ by "
                       f"{_num(abs(v.loc['idp_node_mean', c0] - v.loc['idp_volume_mean', c0]))} MPa.")
                if "np_pressure_anterior_half" in v.index and "np_pressure_posterior_half" in v.index:
                    a, p_ = v.loc["np_pressure_anterior_half", c0], v.loc["np_pressure_posterior_half", c0]
                    rel = abs(a - p_) / max(abs(0.5 * (a + p_)), 1e-12)
                    txt += (f" The anterior and posterior halves of the nucleus differ by {_num(100 * rel)} % of their mean "
                            + ("(not hydrostatic)." if rel > 0.1 else "(close to hydrostatic)."))
            pv["quantity"] = pv["quantity"].map(lambda q: names.get(q, q))
            blocks.append(Table(pv, "Intradiscal pressure of the isolated L4/5 segment under compression alone and with a "
                                    "flexion or extension moment: the IDP definitions (NP-node mean = the model's IDP), "
                                    "the nucleus pressure field and the share of the axial force carried by disc, facets "
                                    "and ligaments (a measurement, no tuning)." + txt,
                                columns=tuple([Column("quantity", fmt="text"), Column("unit", fmt="text")] +
                                              [Column(c) for c in cases]) if units is not None else
                                tuple([Column("quantity", fmt="text")] + [Column(c) for c in cases]),
                                label="tab_idp_diagnosis"))
    blocks += _fig(files, "idp_diagnosis.png",
                   "IDP diagnosis of the isolated L4/5 segment: the IDP by definition, the pressure in the anterior "
                   "and posterior halves of the nucleus, and the load sharing between disc, facets and ligaments "
                   "(values in [[tab_idp_diagnosis]]).")
    fd = read_csv(_find(files, "follower_diagnosis.csv"))
    if fd is not None and len(fd) and {"follower_N", "level"} <= set(fd.columns):
        tot = fd[fd["level"] == "total"]
        if len(tot):
            mx = tot["flexion_deg"].abs().max()
            blocks.append(Table(tot, f"Rotation of L1–S1 under the follower load alone. A follower load along the "
                                     f"spine's curvature should barely rotate it; the largest flexion–extension is "
                                     f"{_num(mx)}°.",
                                columns=(Column("follower_N", "follower load", "N"), Column("flexion_deg", "flexion", "deg"),
                                         Column("lateral_bending_deg", "lateral bending", "deg"),
                                         Column("axial_rotation_deg", "axial rotation", "deg"),
                                         Column("converged"))))
    blocks += _missing_note(_missing(files, ["summary_by_category.csv", "scorecard.csv", "spinebench.png"]))
    return StageReport(Section("SpineBench in vitro scorecard of the passive model", tuple(blocks),
                               label="sec_spinebench"), tuple(heads), tuple(devs))


# ----------------------------------------------------------------------------------------------------------
# registration and muscle model
# ----------------------------------------------------------------------------------------------------------

def _group_corrections(corrections: Sequence[str]) -> pd.DataFrame:
    """Corrections of the muscle completion grouped by what was done: fascicle names, one line each."""
    groups: dict[str, list[str]] = {}
    for c in corrections:
        name, _, what = str(c).partition(": ")
        if not what:
            name, what = "", name
        what = re.sub(r"\s*\(rank \d+ of \d+[^)]*\)", "", what)
        name = re.sub(r" point \d+$", "", name)
        groups.setdefault(what.strip(), []).append(name)
    return pd.DataFrame([{"correction": k, "fascicles": ", ".join(dict.fromkeys(v)), "n": len(dict.fromkeys(v))}
                         for k, v in groups.items()])


def registration_report(files: Mapping[str, Path]) -> StageReport:
    stage = "Muscle registration"
    blocks: list[Block] = []
    heads: list[str] = []
    devs: list[Deviation] = []
    res_path = _find(files, "registration_residuals.csv")
    res = read_csv(res_path)
    reg: list[Block] = [Paragraph(
        "The reference muscle points (Christophy et al. 2012) are mapped onto the target skeleton bone by bone: "
        "landmarks on both skeletons, an affine (vertebrae, pelvis) or similarity (sacrum, humeri) transform per bone "
        "fitted to them, then the points projected onto the target bone surfaces (Remus et al. 2023, Sect. 2.2).")]
    if res is not None and len(res):
        _require(res, ["bone", "n_landmarks", "model", "rms_m", "max_m"], res_path)
        worst = res.loc[res["loo_rms_m"].astype(float).idxmax()] if "loo_rms_m" in res else None
        cap = (f"Landmark residuals of the per-bone registration: the RMS residual ranges from "
               f"{_range(res['rms_m'], res['bone'], 'mm', 1e3)}.")
        if worst is not None:
            cap += (f" The leave-one-out error, which tests the transform on a landmark it was not fitted to, is largest "
                    f"for {worst['bone']} ({_num(1e3 * worst['loo_rms_m'])} mm RMS, {int(worst['n_landmarks'])} "
                    "landmarks).")
        cols = [Column("bone"), Column("model"), Column("n_landmarks", "landmarks"),
                Column("rms_m", "RMS", "mm", scale=1e3), Column("max_m", "max", "mm", scale=1e3)]
        if "loo_rms_m" in res:
            cols += [Column("loo_rms_m", "LOO RMS", "mm", scale=1e3), Column("loo_max_m", "LOO max", "mm", scale=1e3)]
        if "excluded" in res:
            res = res.assign(excluded=res["excluded"].fillna("").astype(str).str.replace(" ", ", "))
            cols.append(Column("excluded", "landmarks excluded (repeatability)", fmt="text"))
        reg.append(Table(res, cap, columns=tuple(cols), label="tab_registration"))
        heads.append(f"Registration: landmark RMS residual {_range(res['rms_m'], res['bone'], 'mm', 1e3)} "
                     "([[tab_registration]]).")
    rep_path = _find(files, "landmark_repeatability.csv")
    rep = read_csv(rep_path)
    if rep is not None and len(rep) and {"skeleton", "flagged", "rms_from_mean_m"} <= set(rep.columns):
        rep = rep.assign(flagged_b=rep["flagged"].map(_as_bool) == True,  # noqa: E712
                         kept_b=(rep["kept_despite_flag"].map(_as_bool) == True) if "kept_despite_flag" in rep else False)  # noqa: E712
        g = rep.groupby("skeleton").agg(landmarks=("name", "size") if "name" in rep else ("flagged_b", "size"),
                                        flagged=("flagged_b", "sum"), kept=("kept_b", "sum"),
                                        median=("rms_from_mean_m", "median"), max=("rms_from_mean_m", "max"),
                                        threshold=("threshold_m", "first") if "threshold_m" in rep else ("rms_from_mean_m", "max"))
        g = g.reset_index()
        n_runs = int(rep["n_runs"].max()) if "n_runs" in rep else None
        reg.append(Table(g, "Repeatability of the automatic landmarks: RMS distance from the mean position over "
                            f"{n_runs or 'repeated'} runs with perturbed meshes (re-posed, jittered, decimated, subdivided). "
                            f"{int(g['flagged'].sum())} landmarks exceed the threshold and are excluded from the "
                            f"registration, {int(g['kept'].sum())} kept despite the flag.",
                         columns=(Column("skeleton"), Column("landmarks"), Column("flagged"),
                                  Column("kept", "kept despite flag"),
                                  Column("median", "median RMS", "mm", scale=1e3), Column("max", "max RMS", "mm", scale=1e3),
                                  Column("threshold", "threshold", "mm", scale=1e3))))
        if int(g["kept"].sum()):
            devs.append(Deviation(stage, "landmarks kept despite the repeatability flag", str(int(g["kept"].sum())),
                                  "none"))
    pr_path = _find(files, "projection_distances.csv")
    pr = read_csv(pr_path)
    if pr is not None and len(pr) and {"group", "median_m", "max_m"} <= set(pr.columns):
        nfl = int(pr["n_flagged"].sum()) if "n_flagged" in pr else 0
        cols = [Column("side"), Column("group"), Column("n_points", "points"),
                Column("median_m", "median", "mm", scale=1e3), Column("p90_m", "90th percentile", "mm", scale=1e3),
                Column("max_m", "max", "mm", scale=1e3)]
        if "n_flagged" in pr:
            cols.append(Column("n_flagged", "flagged"))
        reg.append(Table(pr, f"Distance each muscle point moved when projected onto the target bone surface after the "
                             f"affine map, per muscle group: median {_num(1e3 * pr['median_m'].min())}–"
                             f"{_num(1e3 * pr['median_m'].max())} mm, at most {_num(1e3 * pr['max_m'].max())} mm "
                             f"({pr.loc[pr['max_m'].idxmax(), 'group']}); {nfl} points flagged.",
                         columns=tuple(c for c in cols if c.key in pr.columns)))
        if nfl:
            devs.append(Deviation(stage, "muscle points flagged by the surface projection", str(nfl), "none"))
    plots = sorted(p for n, p in files.items() if Path(p).parent.name == "plots" and n.endswith(".png") and Path(p).is_file())
    if plots:
        reg.append(figure(plots, f"Registration per bone ({', '.join(p.stem for p in plots)}): target landmarks (dots), "
                                 "mapped reference landmarks (crosses) and landmarks excluded for poor repeatability "
                                 "(circles), in sagittal, frontal and axial views; the title of each panel gives its "
                                 "residuals ([[tab_registration]]).", ncols=2, max_height_in=8.8))
    blocks.append(Section("Landmarks, transforms and surface projection", tuple(reg), label="sec_registration_fit"))

    # -- muscle model -----------------------------------------------------------------------------------
    mm: list[Block] = []
    comp = read_json(_find(files, "muscle_completion.json"))
    gs_path = _find(files, "muscle_group_summary.csv")
    gs = read_csv(gs_path)
    if gs is not None and len(gs) and "group" in gs:
        right = gs[gs["side"] == "R"] if "side" in gs else gs
        t = right.copy()
        diffs = []
        for what, a, b in (("fascicles", "fascicles", "table2_fascicles"),
                           ("lumbar-wrapped", "wrapped_lumbar", "table2_wrapped_lumbar"),
                           ("thoracic-wrapped", "wrapped_thoracic", "table2_wrapped_thoracic")):
            if a in t and b in t:
                t[f"{a}_vs"] = [f"{int(x)} / {int(y)}" for x, y in zip(t[a], t[b])]
                d = t[t[a] != t[b]]
                if len(d):
                    diffs.append((what, d, a, b))
        cols = [Column("group")] + [Column(f"{a}_vs", h + " (model / Table 2)", fmt="text")
                                    for a, h in (("fascicles", "fascicles"), ("wrapped_lumbar", "lumbar-wrapped"),
                                                 ("wrapped_thoracic", "thoracic-wrapped")) if f"{a}_vs" in t]
        cols += [Column(c, h, u, scale=s) for c, h, u, s in (("sum_F0_N", "sum F0", "N", 1.0),
                                                             ("sum_pcsa_cm2", "sum PCSA", "cm²", 1.0),
                                                             ("mean_optimal_fibre_length_m", "mean optimal fibre length", "mm", 1e3),
                                                             ("mean_musculotendon_length_m", "mean musculotendon length", "mm", 1e3))
                 if c in t]
        n_total = int(gs["fascicles"].sum()) if "fascicles" in gs else None
        concl = ("All counts match Table 2." if not diffs else
                 "; ".join(f"{what.capitalize()} counts differ from Table 2 in {len(d)} of {len(t)} groups ("
                           + ", ".join(f"{r['group']} {int(r[a])}/{int(r[b])}" for _, r in d.iterrows()) + ")"
                           for what, d, a, b in diffs) + ".")
        mm.append(Table(t, f"Muscle groups of the completed model (right side; the left side mirrors it"
                           + (f"; {n_total} fascicles in total" if n_total else "") + ") against Remus et al. (2023) "
                           f"Table 2, with the summed maximum isometric force and PCSA (Eq. 1). {concl}",
                        columns=tuple(cols), label="tab_groups"))
        heads.append(f"Muscle model: {n_total} fascicles; " + ("counts match Table 2." if not diffs else
                     "; ".join(f"{what} counts differ from Table 2 in {len(d)} of {len(t)} groups" for what, d, a, b in diffs)
                     + " ([[tab_groups]])."))
        for what, d, a, b in diffs:
            devs.append(Deviation(stage, f"{what} fascicles per group",
                                  ", ".join(f"{r['group']} {int(r[a])}" for _, r in d.iterrows()),
                                  "Table 2: " + ", ".join(f"{r['group']} {int(r[b])}" for _, r in d.iterrows()),
                                  "tab_groups"))
        if comp and comp.get("wrap_difference_reason") and diffs:
            mm.append(Paragraph(str(comp["wrap_difference_reason"]), "note"))
    if comp and comp.get("corrections"):
        cg = _group_corrections(comp["corrections"])
        mm.append(Table(cg, f"Changes made to the reference muscle set while completing the model ({len(comp['corrections'])} "
                            f"corrections in {len(cg)} kinds): renamed or re-attached points, points mapped onto the "
                            "abdominal plate, and the constructed transversus abdominis (TA).",
                        columns=(Column("correction"), Column("n", "fascicles"), Column("fascicles", "names")),
                        label="tab_corrections"))
    bm_path = _find(files, "body_mass_properties.csv")
    bm = read_csv(bm_path)
    if bm is not None and len(bm) and "mass_kg" in bm:
        bm = bm.assign(com=[", ".join(f"{1e3 * float(r[c]):.1f}" for c in ("com_x_m", "com_y_m", "com_z_m"))
                            for _, r in bm.iterrows()] if {"com_x_m", "com_y_m", "com_z_m"} <= set(bm.columns) else "")
        mm.append(Table(bm, f"Mass properties of the rigid bodies of the muscle model (total {_num(bm['mass_kg'].sum())} kg).",
                        columns=tuple(c for c in (Column("body"), Column("mass_kg", "mass", "kg"),
                                                  Column("com", "COM x, y, z", "mm", fmt="text"),
                                                  Column("source") if "source" in bm else None) if c is not None)))
    wc = read_csv(_find(files, "wrap_contact.csv"))
    if wc is not None and len(wc) and "inside_fraction" in wc:
        inside = wc[wc["inside_fraction"].astype(float) > 0]
        mm.append(Paragraph(f"Wrapping: of {len(wc)} fascicle–surface pairs, {len(inside)} have path points inside the "
                            "wrapping surface at the reference pose" + (" (" + ", ".join(
                                f"{r['fascicle']} on {r['surface']} {_num(100 * r['inside_fraction'])} %"
                                for _, r in inside.head(8).iterrows()) + ")." if len(inside) else "."), "small"))
    mm += _fig(files, "muscles_figure1_views.png",
               "The completed muscle model on the target skeleton, coloured by group, in the views of Remus et al. "
               "(2023) Fig. 1; compare the layout of the groups with the paper's figure.", max_height_in=4.5)
    mm += _fig(files, "muscle_group_summary.png",
               "Per muscle group (right side): summed maximum isometric force (left) and the fascicle and wrapped counts "
               "against Table 2 (right)" + (" (numbers in [[tab_groups]])." if gs is not None and len(gs) else "."))
    blocks.append(Section("Muscle model", tuple(mm), label="sec_muscle_model"))
    missing = _missing(files, ["registration_residuals.csv", "muscle_group_summary.csv", "muscle_completion.json"])
    blocks += _missing_note(missing)
    return StageReport(Section("Muscle registration and muscle model", tuple(blocks), label="sec_registration"),
                       tuple(heads), tuple(devs))


# ----------------------------------------------------------------------------------------------------------
# abdominal kinematics
# ----------------------------------------------------------------------------------------------------------

def abdominal_report(files: Mapping[str, Path], synthetic: bool = True) -> StageReport:
    stage = "Abdominal kinematics"
    blocks: list[Block] = []
    heads: list[str] = []
    devs: list[Deviation] = []
    coef = read_json(_find(files, "fitted_coefficients.json")) or {}
    synthetic = bool(coef.get("synthetic", synthetic))
    label = "SYNTHETIC" if synthetic else "measured"
    if synthetic:
        blocks.append(Paragraph("SYNTHETIC input: no motion-capture recordings of the study's subjects are public. A "
                                "seeded synthetic cohort generated from the paper's Table 3 coefficients is fitted "
                                "instead, so this section shows that the method recovers known coefficients, not "
                                "the study's subjects.", "status"))
    blocks.append(Paragraph(
        "The abdominal plate follows the thorax through Eq. 2 of Remus et al. (2023) with ten coefficients p_i. "
        "They are fitted so that a virtual marker on the plate (LAL41) follows the dynamic-time-warped reference "
        "curve of the cohort in flexion, extension, lateral bending and axial rotation (Sect. 2.4, Table 3)."))
    rc_path = _find(files, "parameter_recovery.csv")
    rc = read_csv(rc_path)
    if rc is not None and len(rc):
        _require(rc, ["coefficient", "fitted"], rc_path)
        ident = rc["identifiable"].map(_as_bool) if "identifiable" in rc else pd.Series([True] * len(rc))
        good = rc[ident == True]  # noqa: E712
        bad = rc[ident == False]  # noqa: E712
        cap = f"Eq. 2 coefficients fitted to the {label} cohort"
        if "true" in rc and synthetic:
            cap += " against the values the cohort was generated with"
        cap += f": {len(good)} of {len(rc)} are identifiable from the marker"
        if "rel_error_pct" in rc and len(good):
            w = good.loc[good["rel_error_pct"].astype(float).abs().idxmax()]
            cap += f" and recovered within {_num(abs(w['rel_error_pct']))} % ({w['coefficient']})"
        if len(bad):
            cap += f"; not identifiable: {', '.join(bad['coefficient'])} (the marker barely moves with them)"
        cap += "."
        cols = [Column("coefficient"), Column("unit", fmt="text")]
        cols += [Column(c) for c in ("true", "fitted") if c in rc]
        if "rel_error_pct" in rc:
            cols.append(Column("rel_error_pct", "relative error", "%"))
        if "identifiable" in rc:
            cols.append(Column("identifiable"))
        if "profile_rise_at_0p1_unit_mm" in rc:
            cols.append(Column("profile_rise_at_0p1_unit_mm", "objective rise at ±0.1 unit", "mm"))
        blocks.append(Table(rc, cap, columns=tuple(cols), label="tab_recovery"))
        head = f"Abdominal kinematics ({label}): {len(good)} of {len(rc)} Eq. 2 coefficients identifiable"
        if "rel_error_pct" in rc and len(good) and synthetic:
            head += f", recovered within {_num(good['rel_error_pct'].astype(float).abs().max())} %"
        heads.append(head + " ([[tab_recovery]]).")
        if len(bad):
            devs.append(Deviation(stage, "Eq. 2 coefficients not identifiable from the LAL41 marker",
                                  ", ".join(bad["coefficient"]), "all ten identifiable (Table 3 fits all)", "tab_recovery"))
    mr = coef.get("marker_rms_fit_vs_reference_mm")
    if isinstance(mr, dict) and mr:
        mt = coef.get("marker_rms_fit_vs_true_mm", {})
        tab = pd.DataFrame([{"movement": k.replace("_", " "), "ref": v, "true": mt.get(k)} for k, v in mr.items()])
        cols = [Column("movement"), Column("ref", "fit vs reference curve", "mm")]
        if mt and synthetic:
            cols.append(Column("true", "fit vs generating coefficients", "mm"))
        blocks.append(Table(tab, f"RMS distance of the virtual LAL41 marker moved with the fitted coefficients from the "
                                 f"reference curve per movement: {_num(min(mr.values()))}–{_num(max(mr.values()))} mm.",
                            columns=tuple(cols)))
    poly = read_json(_find(files, "polynomial_fits.json"))
    if poly and isinstance(poly.get("fits"), dict):
        rows = [{"curve": k, "degree": v.get("degree"), "rms_mm": v.get("rms_mm"), "subjects": len(v.get("subjects", [])),
                 "dtw_iterations": v.get("dtw_iterations")} for k, v in poly["fits"].items()]
        pt = pd.DataFrame(rows)
        blocks.append(Table(pt, f"Polynomial lines of best fit of the DTW reference curves (degree by BIC): RMS "
                                f"{_num(pt['rms_mm'].min())}–{_num(pt['rms_mm'].max())} mm about the reference.",
                            columns=(Column("curve"), Column("degree"), Column("rms_mm", "RMS", "mm"),
                                     Column("subjects"), Column("dtw_iterations", "DTW iterations"))))
    fig5 = [p for d in ("flexion", "extension", "lateral_bending", "axial_rotation")
            for p in [_find(files, f"fig5d_{d}.png")] if p is not None]
    if fig5:
        blocks.append(figure(fig5, f"LAL41 marker displacement over normalised movement time (style of Remus et al. "
                                   f"2023 Fig. 5D), {label} cohort: subject curves (grey), DTW reference (black), its "
                                   "polynomial (red dashed) and the virtual marker moved by the fitted coefficients "
                                   "(blue)" + (" and by the generating ones (green dotted)" if synthetic else "")
                                   + ". Where blue follows black the fit reproduces the plate motion.",
                             width=0.82, max_height_in=9.0, label="fig_fig5d"))
    obj = ""
    if coef.get("objective_mm") is not None:
        obj = f" The objective is {_num(coef['objective_mm'])} mm at the fit"
        if synthetic and coef.get("objective_at_true_mm") is not None:
            obj += (f" and {_num(coef['objective_at_true_mm'])} mm at the generating coefficients"
                    + (" (the fit follows the noise of the cohort)." if coef["objective_mm"] < coef["objective_at_true_mm"] else "."))
        else:
            obj += "."
    nid = coef.get("not_identifiable") or []
    blocks += _fig(files, "objective_profiles.png",
                   "Fit objective (marker distance) along each coefficient with the others held at the fit (dashed: "
                   "fitted" + (", dotted: generating value" if synthetic else "") + "), along the flat combinations of "
                   "the coefficients that are not identifiable, and on the line from the fit to the generating "
                   "coefficients." + (f" Along the flat combinations the objective hardly changes, so {', '.join(nid)} "
                                      "cannot be fitted from LAL41 alone." if nid else "") + obj, max_height_in=5.0)
    blocks += _missing_note(_missing(files, ["parameter_recovery.csv", "fitted_coefficients.json"]))
    return StageReport(Section("Abdominal kinematics", tuple(blocks), label="sec_abdominal"), tuple(heads), tuple(devs))


# ----------------------------------------------------------------------------------------------------------
# active model
# ----------------------------------------------------------------------------------------------------------

def active_model_tables(summary: Mapping, forward: Mapping | None, opensim: pd.DataFrame | None) -> dict:
    """The tables of the active-model section from the stage's records (SI inside, mm/deg/kg shown)."""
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


def _flexors(osim: pd.DataFrame | None, level: str) -> str:
    """Which groups flex (positive moment arm in flexion at the neutral pose) and which extend, from the
    model's moment arms."""
    if osim is None or not len(osim) or not {"quantity", "axis", "pose_deg", "level", "model", "group"} <= set(osim.columns):
        return ""
    d = osim[(osim["quantity"] == "moment_arm_total") & (osim["axis"] == "flexion") & (osim["level"] == level)
             & (osim["pose_deg"].astype(float) == 0.0)]
    if not len(d):
        return ""
    med = d.groupby("group")["model"].median() * 1e3
    flex = [g for g, v in med.sort_values(ascending=False).items() if v > 1.0]
    ext = [g for g, v in med.sort_values().items() if v < -1.0]
    out = ""
    if flex:
        out += f" At the neutral pose {', '.join(flex)} flex (moment arm > 1 mm)"
    if ext:
        out += ("; " if out else " At the neutral pose ") + f"{', '.join(ext)} extend (< −1 mm)"
    return out


def active_report(files: Mapping[str, Path]) -> StageReport:
    stage = "Active model"
    blocks: list[Block] = []
    heads: list[str] = []
    devs: list[Deviation] = []
    summary = read_json(_find(files, "model_summary.json"))
    if summary is None:
        return StageReport(Section("Active model", tuple(_missing_note(["model_summary.json"])), label="sec_active"))
    fw = read_json(_find(files, "forward_summary.json"))
    osim = read_csv(_find(files, "moment_arms_opensim.csv"))
    t = active_model_tables(summary, fw, osim)
    w = summary.get("wrapping", {})
    iap = summary.get("iap", {})
    blocks.append(Paragraph(
        f"The active model adds the thorax, the auxiliary bodies and {summary['fascicles']} Millard2012 fascicles "
        f"({'with' if summary.get('include_ta') else 'without'} TA; {len(summary.get('exciters', []))} exciters, 12 "
        f"activation groups per side) with via points and wrapping, the FrameSpring AP–AP_IAP and the intra-abdominal "
        f"pressure (Eq. 3) to the passive spine (Remus et al. 2023, Sect. 2.1–2.5). Maximum specific tension K = "
        f"{_num(summary.get('specific_tension_N_per_cm2'))} N/cm², resting activation "
        f"{_num(100 * summary.get('resting_activation', 0))} %, force–velocity "
        f"{'on' if summary.get('force_velocity') else 'off'}; body mass {_num(summary.get('body_mass_kg'))} kg "
        f"({summary.get('body_mass_source', '')})."))
    if w:
        blocks.append(Paragraph(
            f"Wrapping: {w.get('wrapped_segments')} wrapped segments with {w.get('knots')} knots; "
            f"{w.get('reference_solve_converged')} of them converged at the reference pose. {w.get('fascicles_lengthened_by_wrapping')} "
            f"fascicles are lengthened by wrapping (median ratio {_num(w.get('length_ratio_wrapped_median', float('nan')), 4)}, "
            f"max {_num(w.get('length_ratio_wrapped_max', float('nan')), 4)}); their optimal fibre and tendon slack "
            f"lengths are rescaled by it. IAP: c_w = {iap.get('c_w')}, d_AC = {_num(1e3 * iap.get('d_AC_ref_m', float('nan')))} mm, "
            f"h_AC = {_num(1e3 * iap.get('h_AC_ref_m', float('nan')))} mm at the reference.", "small"))
        if w.get("reference_solve_converged") is not None and w.get("wrapped_segments") and \
                w["reference_solve_converged"] < w["wrapped_segments"]:
            devs.append(Deviation(stage, "wrap segments converged at the reference",
                                  f"{w['reference_solve_converged']} of {w['wrapped_segments']}", "all"))
    b = t["bodies"]
    com = pd.DataFrame([[1e3 * float(c) for c in body["com_m"]] for body in summary["bodies"]],
                       columns=["com_x", "com_y", "com_z"])
    b = pd.concat([b.reset_index(drop=True), com], axis=1)
    blocks.append(Table(b, f"Rigid bodies of the active model ({len(b)}; total mass {_num(b['mass_kg'].sum())} kg) with "
                           "their kind, parent, mass and centre of mass (target axes: x anterior, y left, z up).",
                        columns=(Column("body"), Column("kind"), Column("parent"), Column("mass_kg", "mass", "kg"),
                                 Column("com_x", "COM x", "mm", fmt="fixed", digits=1),
                                 Column("com_y", "COM y", "mm", fmt="fixed", digits=1),
                                 Column("com_z", "COM z", "mm", fmt="fixed", digits=1), Column("source")),
                        label="tab_active_bodies"))
    g = t["groups"]
    cnt_diff = g[g["fascicles/side"] != g["Table 2"]] if "Table 2" in g else g.iloc[0:0]
    wl = g[g["wrapped lumbar"] != g["Table 2 lumbar"]] if "Table 2 lumbar" in g else g.iloc[0:0]
    wt = g[g["wrapped thoracic"] != g["Table 2 thoracic"]] if "Table 2 thoracic" in g else g.iloc[0:0]
    gcap = (f"Fascicles per group of the active model (right side) against Table 2: counts match in "
            f"{len(g) - len(cnt_diff)} of {len(g)} groups, lumbar-wrapped counts in {len(g) - len(wl)}, thoracic-wrapped "
            f"in {len(g) - len(wt)}; summed F0 {_num(g['sum F0 per side [N]'].sum())} N per side.")
    blocks.append(Table(g, gcap, columns=(Column("group"), Column("fascicles/side"), Column("Table 2"),
                                          Column("wrapped lumbar"), Column("Table 2 lumbar"),
                                          Column("wrapped thoracic"), Column("Table 2 thoracic"),
                                          Column("sum F0 per side [N]", "sum F0 per side", "N")),
                        label="tab_active_groups"))
    heads.append(f"Active model: {summary['fascicles']} fascicles, {len(b)} bodies; fascicle counts match Table 2 in "
                 f"{len(g) - len(cnt_diff)} of {len(g)} groups ([[tab_active_groups]]).")
    if len(cnt_diff):
        devs.append(Deviation(stage, "fascicles per group", ", ".join(f"{r['group']} {r['fascicles/side']}" for _, r in cnt_diff.iterrows()),
                              "Table 2: " + ", ".join(f"{r['group']} {r['Table 2']}" for _, r in cnt_diff.iterrows()),
                              "tab_active_groups"))
    if "opensim" in t:
        o = t["opensim"]
        agg = o.groupby(["quantity", "wrapped"]).agg(groups=("group", "nunique"), rows=("rows", "sum"),
                                                     median_mm=("median_mm", "median"), max_mm=("max_mm", "max")).reset_index()
        unw = agg[~agg["wrapped"].astype(bool)]
        wr = agg[agg["wrapped"].astype(bool)]
        cap = ("Musculotendon lengths and moment arms of the model against the exported OpenSim model (OpenSim 4 "
               "computes them independently), about the L4/5 and L5/S1 disc centres in flexion, lateral bending and axial "
               "rotation; rows with a path point inside an obstacle are excluded.")

        def per_q(df):
            return ", ".join(f"{r.quantity.replace('_', ' ')} {_num(r.max_mm)} mm" for r in df.itertuples())
        if len(unw):
            cap += f" Unwrapped paths (same geometry in both programs) agree within: {per_q(unw)}."
        if len(wr):
            cap += (f" Wrapped paths differ by up to: {per_q(wr)}; the knot-strand wrapping of the model and OpenSim's "
                    "wrap objects take different paths.")
        blocks.append(Table(agg, cap, columns=(Column("quantity"), Column("wrapped"), Column("groups"), Column("rows"),
                                               Column("median_mm", "median |model − OpenSim|", "mm"),
                                               Column("max_mm", "max |model − OpenSim|", "mm")), label="tab_opensim"))
        if len(unw):
            heads.append(f"Lengths and moment arms against OpenSim: unwrapped paths agree within {_num(unw['max_mm'].max())} mm"
                         + (f", wrapped ones differ by up to {_num(wr['max_mm'].max())} mm" if len(wr) else "")
                         + " ([[tab_opensim]]).")
        if len(wr):
            ma = wr[wr["quantity"].str.startswith("moment_arm")]
            if len(ma):
                oo = osim[(osim["wrapped"].astype(bool)) & (~osim["point_inside"].astype(bool))
                          & osim["quantity"].str.startswith("moment_arm")]
                worst = oo.loc[oo["diff"].abs().idxmax()] if len(oo) else None
                devs.append(Deviation(stage, "wrapped moment arms against OpenSim",
                                      f"up to {_num(ma['max_mm'].max())} mm apart"
                                      + (f" ({worst['fascicle']} at {worst['level']}, {worst['axis']})" if worst is not None else ""),
                                      "the same moment arm from both wrapping methods", "tab_opensim"))
    if "forward" in t and fw is not None:
        fin = fw.get("final", {})
        ok = fw.get("status") == "completed"
        cap = (f"Forward run with constant excitations (no controller) for {_num(fw.get('simulated_s'))} s: status "
               f"{fw.get('status')}. Without the tracking controller the trunk is not held upright: the thorax ends at "
               f"{_num(fin.get('thorax_flexion_deg'))}° flexion. The energy dissipated after the gravity ramp stays "
               f"≥ 0 (smallest value {_num(fw.get('dissipated_min_J'))} J), as backward Euler and damping require.")
        blocks.append(Table(t["forward"], cap, columns=(Column("quantity"), Column("value")), label="tab_forward"))
        heads.append(f"Forward run without controller: {fw.get('status')}, {fw.get('steps')} steps, thorax at "
                     f"{_num(fin.get('thorax_flexion_deg'))}° after {_num(fw.get('simulated_s'))} s, IAP "
                     f"{_num(fin.get('iap_mmHg'))} mmHg ([[tab_forward]]).")
        if not ok:
            devs.append(Deviation(stage, "forward run", str(fw.get("status")), "completed", "tab_forward"))
        dmin = fw.get("dissipated_min_J")
        if dmin is not None and dmin < -1e-6:
            devs.append(Deviation(stage, "energy dissipated after the ramp", f"{_num(dmin)} J", "≥ 0", "tab_forward"))
    blocks += _fig(files, "muscle_curves.png",
                   "Normalised Millard2012 curves of the fascicles: active and passive force–length and "
                   "force–velocity; ArtiSynth cubic Hermite (solid, circles: its spline knots) against OpenSim quintic "
                   f"Bézier (dashed). The model uses the {summary.get('curves', '?')} curves.")
    for lv, nm in (("L45", "L4/5"), ("L51", "L5/S1")):
        blocks += _fig(files, f"moment_arms_{lv}.png",
                       f"Moment arms −dl/dθ about the {nm} disc centre per muscle group (group median) over the pose, in "
                       "flexion, lateral bending and axial rotation; solid: model, dashed: OpenSim"
                       + (f" ([[tab_opensim]]).{_flexors(osim, lv)}" if "opensim" in t else f".{_flexors(osim, lv)}")
                       + ("." if _flexors(osim, lv) else ""))
    blocks += _fig(files, "forward.png",
                   "Forward run with constant excitations: thorax rotation, energy balance, summed fascicle force and "
                   "IAP over time ([[tab_forward]])." if "forward" in t else "Forward run with constant excitations.")
    blocks += _missing_note(_missing(files, ["forward_summary.json", "moment_arms_opensim.csv"]))
    return StageReport(Section("Active model", tuple(blocks), label="sec_active"), tuple(heads), tuple(devs))


# ----------------------------------------------------------------------------------------------------------
# load cases and calibrations (sections the coordinator's stages feed)
# ----------------------------------------------------------------------------------------------------------

def _generic_table(df: pd.DataFrame, caption: str, label: str | None = None, max_rows: int = 60) -> Table:
    note = None
    if len(df) > max_rows:
        note = f"First {max_rows} of {len(df)} rows; the full table is listed in the appendix."
        df = df.head(max_rows)
    return Table(df, caption, label=label, note=note)


def _extra_figures(files: Mapping[str, Path], used: set[str], captions: Mapping[str, str]) -> list[Figure]:
    """The figures of ``files`` not shown yet, captioned from ``captions`` (file name -> text) or their name."""
    out = []
    for name in sorted(files):
        p = Path(files[name])
        if name.endswith(".png") and name not in used and p.is_file():
            out.append(figure(p, captions.get(name, f"{p.stem.replace('_', ' ')}.")))
    return out


def _count_true(series: pd.Series) -> tuple[int, int]:
    """(number True, number judged) of a True/False/empty column."""
    v = series.map(_as_bool)
    return int((v == True).sum()), int(v.notna().sum())  # noqa: E712


def _variants_text(df: pd.DataFrame, ok: pd.Series) -> str:
    if "variant" not in df or df["variant"].nunique() < 2:
        return ""
    return " (" + ", ".join(f"{v}: {int(ok[df['variant'] == v].sum())} of {int((df['variant'] == v).sum())}"
                            for v in df["variant"].unique()) + ")"


# load-case figures (analysis.load_case_comparison OUTPUT_KEYS fig_*) by a part of the file name
_LOAD_CASE_FIGURES = (
    ("idp_relative", "IDP relative to upright standing (N0_1 of the same variant) per load case at L4/5 and L3/4: "
                     "model with and without TA beside the in vivo values relative to the upright standing of the "
                     "same series (mean ± SD; dotted: range; open marker: approximate match; hatched: failed run).",
     ("idp_relative", None)),
    ("idp_L45", "Intradiscal pressure at L4/5 per load case: model with and without TA beside the in vivo mean ± SD "
                "(dotted: range; open marker: approximate match; hatched: failed run).", ("idp", "L4/5")),
    ("idp_L34", "Intradiscal pressure at L3/4 per load case: model with and without TA beside the in vivo mean ± SD "
                "(dotted: range; open marker: approximate match; hatched: failed run).", ("idp", "L3/4")),
    ("iap", "Intra-abdominal pressure per load case: model with and without TA beside the in vivo values.", ("iap", None)),
    ("muscle_forces", "Summed fascicle force per muscle group and load case, with and without TA.", None),
    ("rhythm", "Share of each level in the L1–S1 rotation per run against the target rhythm of the run.", None),
)


def _within_text(comp: pd.DataFrame, quantity: str, level: str | None) -> str:
    """" Model within 1 SD in a of b comparisons, within the range in c of d." for one quantity (and level)."""
    if comp is None or "quantity" not in comp:
        return ""
    d = comp[comp["quantity"] == quantity]
    if level is not None and "level" in d:
        d = d[d["level"] == level]
    parts = []
    for col, what in (("within_1sd", "within 1 SD"), ("within_range", "within the range")):
        if col in d:
            k, n = _count_true(d[col])
            if n:
                parts.append(f"{what} in {k} of {n}")
    return (" The model lies " + " and ".join(parts) + " comparisons.") if parts else ""


def load_case_report(files: Mapping[str, Path], captions: Mapping[str, str] | None = None,
                     invivo: pd.DataFrame | None = None) -> StageReport:
    """Section "Load cases" (Remus et al. 2023 Sect. 2.9, Table 4) from the tables of
    :mod:`analysis.load_case_comparison`: ``summary.csv`` (one row per run), ``comparison.csv`` (model against
    the in vivo values, with the Table 4 cells without one as gap rows), ``emg_trends.csv`` (signs of the
    activation changes against the published trends), ``rhythm.csv`` (rotation shares against the target
    rhythm) and its figures (PNG, recognised by name: ``idp_L45``, ``idp_L34``, ``idp_relative``, ``iap``,
    ``muscle_forces``, ``rhythm``; other PNGs are shown too). ``captions`` (file name -> text) replaces a
    caption. Without runs (no ``summary.csv`` or no row in it) the section shows the status "not run" and the
    in vivo values the runs will be compared with."""
    captions = dict(captions or {})
    stage = "Load cases"
    blocks: list[Block] = []
    heads: list[str] = []
    devs: list[Deviation] = []
    used: set[str] = set()
    summ_path = _find(files, "summary.csv")
    summ = read_csv(summ_path)
    comp_path = _find(files, "comparison.csv")
    comp = read_csv(comp_path)
    status = None
    if summ is None or not len(summ):
        status = NOT_RUN
        blocks.append(Paragraph("The 13 sagittal load cases of Remus et al. (2023) Table 4 (standing, flexion, extension, "
                                "holding weights; each with and without the transversus abdominis) have not been run in "
                                "this workflow: no model values are compared with the in vivo data, rather than "
                                "invented ones."))
    else:
        _require(summ, ["case", "status"], summ_path)
        used.add(summ_path.name)
        st = summ["status"].astype(str).str.lower()
        done = st == "completed"
        failed = summ[st == "failed"]
        missing = summ[st == "missing"]
        per_var = _variants_text(summ, done)
        cap = f"Load-case runs: {int(done.sum())} of {len(summ)} completed{per_var}"
        cap += (f", {len(failed)} failed" if len(failed) else "") + (f", {len(missing)} missing" if len(missing) else "") + "."
        if "thorax_error_deg" in summ and done.any():
            te = summ.loc[done, "thorax_error_deg"].astype(float).abs()
            cap += f" In the completed runs the thorax is within {_num(te.max())}° of its target."
        cap += " Values of a failed run are those of its last converged state."
        show = [c for c in ("case", "variant", "status", "reason", "thorax_target_deg", "load_N", "idp_L34_MPa",
                            "idp_L45_MPa", "idp_L51_MPa", "iap_mmHg", "muscle_force_sum_N", "thorax_error_deg")
                if c in summ.columns]
        heads_cols = {"thorax_target_deg": ("thorax target", "deg"), "load_N": ("load", "N"),
                      "idp_L34_MPa": ("IDP L3/4", "MPa"), "idp_L45_MPa": ("IDP L4/5", "MPa"),
                      "idp_L51_MPa": ("IDP L5/S1", "MPa"), "iap_mmHg": ("IAP", "mmHg"),
                      "muscle_force_sum_N": ("muscle force sum", "N"), "thorax_error_deg": ("thorax error", "deg")}
        blocks.append(Table(summ, cap, columns=tuple(Column(c, *heads_cols[c]) if c in heads_cols else Column(c)
                                                     for c in show), label="tab_load_summary"))
        heads.append(f"Load cases: {int(done.sum())} of {len(summ)} runs completed{per_var} ([[tab_load_summary]]).")
        for _, r in failed.iterrows():
            reason = str(r.get("reason", "")) if str(r.get("reason", "")) not in ("", "nan") else ""
            devs.append(Deviation(stage, f"run {r['case']}" + (f" {r['variant']}" if "variant" in summ else ""),
                                  "failed" + (f" ({reason})" if reason else ""), "completed", "tab_load_summary"))
        if len(missing):
            devs.append(Deviation(stage, "runs missing", ", ".join(f"{r['case']} {r.get('variant', '')}".strip()
                                                                   for _, r in missing.iterrows()),
                                  "every run of the configuration", "tab_load_summary"))
    if comp is not None and len(comp) and {"quantity", "model_value"} <= set(comp.columns):
        used.add(comp_path.name)
        gap = comp["gap"].map(_as_bool) == True if "gap" in comp else pd.Series(False, index=comp.index)  # noqa: E712
        cmp_rows = comp[~gap & comp["model_value"].notna()]
        n_gap = int(gap.sum())
        if len(cmp_rows):
            keys = [k for k in ("quantity", "level", "variant") if k in cmp_rows]
            rows = []
            for key, g in cmp_rows.groupby(keys, sort=False, dropna=False):
                key = key if isinstance(key, tuple) else (key,)
                r = dict(zip(keys, key))
                r["compared"] = len(g)
                for col in ("within_1sd", "within_range"):
                    k, n = _count_true(g[col]) if col in g else (0, 0)
                    r[col] = f"{k} / {n}" if n else "–"
                r["median_rel_pct"] = g["relative_difference_pct"].astype(float).median() \
                    if "relative_difference_pct" in g else float("nan")
                ok = sum(_count_true(g[c])[0] for c in ("within_1sd", "within_range") if c in g)
                judged = sum(_count_true(g[c])[1] for c in ("within_1sd", "within_range") if c in g)
                r["_ok"], r["_judged"] = ok, judged
                rows.append(r)
            agg = pd.DataFrame(rows)
            k_all = sum(_count_true(cmp_rows[c])[0] for c in ("within_1sd", "within_range") if c in cmp_rows)
            n_all = sum(_count_true(cmp_rows[c])[1] for c in ("within_1sd", "within_range") if c in cmp_rows)
            cap = (f"Model values of the load cases against the in vivo values per quantity, level and variant: "
                   f"{len(cmp_rows)} comparisons; of the judgements (within 1 SD where an SD is published, within the "
                   f"range where a range is) {k_all} of {n_all} agree. The median relative difference is "
                   "(model − in vivo) / in vivo."
                   + (f" {n_gap} Table 4 cells have no in vivo value (gap rows of comparison.csv)." if n_gap else ""))
            blocks.append(Table(agg, captions.get("comparison.csv", cap),
                                columns=tuple(c for c in (Column("quantity"), Column("level") if "level" in agg else None,
                                                          Column("variant") if "variant" in agg else None,
                                                          Column("compared"),
                                                          Column("within_1sd", "within 1 SD", fmt="text"),
                                                          Column("within_range", "within range", fmt="text"),
                                                          Column("median_rel_pct", "median relative difference", "%"))
                                              if c is not None), label="tab_load_comparison"))
            heads.append(f"Load cases against in vivo data: {k_all} of {n_all} judgements agree "
                         f"({len(cmp_rows)} comparisons; [[tab_load_comparison]]).")
            for r in rows:
                if r["_judged"] and r["_ok"] < 0.5 * r["_judged"]:
                    what = " ".join(str(r[k]) for k in keys if str(r[k]) not in ("", "nan"))
                    devs.append(Deviation(stage, f"{what} against in vivo", f"{r['_ok']} of {r['_judged']} within",
                                          "within the in vivo SD or range", "tab_load_comparison",
                                          short=f"{what}: {r['_ok']}/{r['_judged']} within"))
            main = cmp_rows[cmp_rows["quantity"].isin(["idp", "idp_relative", "iap"])]
            if len(main) and "case" in main:
                cols = [c for c in ("quantity", "level", "case", "variant", "model_value", "unit", "invivo_value",
                                    "invivo_sd", "invivo_min", "invivo_max", "within_1sd", "within_range", "certainty")
                        if c in main]
                names = {"model_value": ("model", None), "invivo_value": ("in vivo", None), "invivo_sd": ("SD", None),
                         "invivo_min": ("min", None), "invivo_max": ("max", None), "within_1sd": ("within 1 SD", None),
                         "within_range": ("within range", None)}
                blocks.append(Table(main, "Intradiscal and intra-abdominal pressures of every run beside their in vivo "
                                          "values (unit per row).",
                                    columns=tuple(Column(c, *names[c]) if c in names else Column(c) for c in cols),
                                    label="tab_load_pressures"))
    emg = read_csv(_find(files, "emg_trends.csv"))
    if emg is not None and len(emg) and "agree" in emg:
        used.add("emg_trends.csv")
        keys = [k for k in ("variant", "basis") if k in emg]
        rows = []
        for key, g in (emg.groupby(keys, sort=False) if keys else [((), emg)]):
            key = key if isinstance(key, tuple) else (key,)
            k, n = _count_true(g["agree"])
            rows.append({**dict(zip(keys, key)), "trends": len(g), "judged": n, "agree": k})
        t = pd.DataFrame(rows)
        k, n = int(t["agree"].sum()), int(t["judged"].sum())
        blocks.append(Table(t, captions.get("emg_trends.csv",
                                            f"Direction of the change of the muscle activations between load cases "
                                            f"against the published EMG trends: {k} of {n} judged trends agree "
                                            "(a change of at most 1 percentage point counts as no change)."),
                            label="tab_load_emg"))
        heads.append(f"EMG trends: {k} of {n} agree ([[tab_load_emg]]).")
        if n and k < 0.5 * n:
            devs.append(Deviation(stage, "EMG trends", f"{k} of {n} agree", "the published trends", "tab_load_emg"))
    rh = read_csv(_find(files, "rhythm.csv"))
    if rh is not None and len(rh) and "rms_L2S1_pct" in rh:
        used.add("rhythm.csv")
        runs = rh.drop_duplicates([c for c in ("case", "variant") if c in rh])
        cols = [Column(c) for c in ("case", "variant", "status", "rhythm") if c in runs] + \
            [Column("rms_L2S1_pct", "RMS deviation L2–S1", "%")] + \
            ([Column("rms_L1S1_pct", "RMS deviation L1–S1", "%")] if "rms_L1S1_pct" in runs else [])
        v = runs["rms_L2S1_pct"].astype(float)
        blocks.append(Table(runs, captions.get("rhythm.csv",
                                               f"Deviation of the levels' shares in the L1–S1 rotation from the target "
                                               f"rhythm of each run (root mean square over L2–S1, as Remus et al. 2023 "
                                               f"Sect. 2.8 evaluates): median {_num(v.median())} %, largest "
                                               f"{_num(v.max())} %."), columns=tuple(cols), label="tab_load_rhythm"))
        heads.append(f"Segmental rhythm: median RMS deviation from the target {_num(v.median())} % over L2–S1 "
                     "([[tab_load_rhythm]]).")
    order = ("idp_L45", "idp_L34", "idp_relative", "iap", "muscle_forces", "rhythm")

    def rank(name: str) -> tuple[int, str]:
        return next((i for i, k in enumerate(order) if k in name), len(order)), name
    for name in sorted(files, key=rank):
        p = Path(files[name])
        if not (name.endswith(".png") and p.is_file()):
            continue
        used.add(name)
        if name in captions:
            blocks.append(figure(p, captions[name]))
            continue
        hit = next(((c, q) for key, c, q in _LOAD_CASE_FIGURES if key in name), None)
        if hit is None:
            blocks.append(figure(p, f"{p.stem.replace('_', ' ')}."))
        else:
            cap, q = hit
            blocks.append(figure(p, cap + (_within_text(comp, *q) if q else "")))
    if invivo is not None and len(invivo) and "quantity" in invivo:
        keys = [k for k in ("quantity", "level") if k in invivo]
        rows = []
        for key, g in invivo.groupby(keys, sort=False):
            key = key if isinstance(key, tuple) else (key,)
            cases = sorted({c for v in g.get("load_case", pd.Series(dtype=str)).dropna().astype(str)
                            for c in v.split(";") if c})
            rows.append({**dict(zip(keys, key)), "values": len(g), "load_cases": ", ".join(cases) or "–",
                         "certainty": ", ".join(sorted(g["certainty"].dropna().astype(str).unique()))
                         if "certainty" in g else ""})
        t = pd.DataFrame(rows)
        blocks.append(Table(t, f"In vivo reference values available for the comparison ({len(invivo)} values in "
                               "data/invivo_reference.csv) per quantity and level, with the load cases they are matched "
                               "to and their certainty (A: measured values from the original papers, B: secondary "
                               "summaries, C: digitised or third-party).",
                            columns=tuple(Column(c) for c in t.columns if c != "load_cases") +
                            (Column("load_cases", "load cases"),), label="tab_invivo"))
    return StageReport(Section("Load cases", tuple(blocks), label="sec_load_cases", status=status), tuple(heads),
                       tuple(devs))


_K_TABLE_COLUMNS = (Column("specific_tension_N_per_cm2", "K", "N/cm²"), Column("selected", fmt="text"),
                    Column("qualifies", fmt="text"), Column("failed_tests", "Failed tests", fmt="text"),
                    Column("extension_delta_alpha_max_deg", "Ext. Δα_y max", "°", fmt="fixed", digits=2),
                    Column("extension_moment_held_Nm", "Ext. moment held", "N m", fmt="fixed", digits=1),
                    Column("flexion_delta_alpha_max_deg", "Flex. Δα_y max", "°", fmt="fixed", digits=2),
                    Column("flexion_moment_held_Nm", "Flex. moment held", "N m", fmt="fixed", digits=1),
                    Column("flexion_idp_L45_MPa", "Flex. L4/5 IDP", "MPa", fmt="fixed", digits=3),
                    Column("idp_difference_to_next_MPa", "ΔIDP to next", "MPa", fmt="fixed", digits=3))

_K_RUN_COLUMNS = (Column("K_N_per_cm2", "K", "N/cm²"), Column("test", fmt="text"), Column("outcome", fmt="text"),
                  Column("load_final_N", "Force reached", "N", fmt="fixed", digits=0),
                  Column("delta_alpha_load_start_deg", "Δα_y at load start", "°", fmt="fixed", digits=2),
                  Column("delta_alpha_max_deg", "Δα_y max", "°", fmt="fixed", digits=2),
                  Column("held", "Moment held at limit", "N m", fmt="text"),
                  Column("excitation_at_limit", "Max. excitation at limit", fmt="fixed", digits=2),
                  Column("moment_at_saturation_Nm", "Moment at first saturation", "N m", fmt="fixed", digits=1),
                  Column("saturated_groups", "Saturated", fmt="text"),
                  Column("idp_L45_MPa", "L4/5 IDP, last state", "MPa", fmt="fixed", digits=3))

def k_step_marks(steps: pd.DataFrame, limit_deg: float, saturation: float, path: Path | None = None) -> pd.DataFrame:
    """Per K test (``k_steps.csv`` rows on the force ramp): the largest excitation at the first step whose Δα_y
    exceeds ``limit_deg`` (``excitation_at_limit``: below 1, the controller's effort term, not the muscles'
    strength, ended the tracking) and the moment about L5/S1 at the first step with an excitation at or above
    ``saturation`` (``moment_at_saturation_Nm``: what the strongest-loaded group holds). NaN where the run never
    got there."""
    _require(steps, ["K_N_per_cm2", "test", "on_ramp", "delta_alpha_deg", "excitation_max", "moment_L5S1_Nm"], path)
    rows = []
    for (K, test), g in steps[steps["on_ramp"].map(_as_bool) == True].groupby(["K_N_per_cm2", "test"], sort=False):  # noqa: E712
        over = g[g["delta_alpha_deg"] > limit_deg]
        full = g[g["excitation_max"] >= saturation]
        rows.append({"K_N_per_cm2": K, "test": test,
                     "excitation_at_limit": float(over["excitation_max"].iloc[0]) if len(over) else np.nan,
                     "moment_at_saturation_Nm": abs(float(full["moment_L5S1_Nm"].iloc[0])) if len(full) else np.nan})
    return pd.DataFrame(rows, columns=["K_N_per_cm2", "test", "excitation_at_limit", "moment_at_saturation_Nm"])


def _used_figure(files: Mapping[str, Path], name: str, caption: str, used: set[str]) -> list[Figure]:
    """:func:`_fig`, recording the file in ``used`` (not repeated among the extra figures)."""
    out = _fig(files, name, caption)
    if out:
        used.add(name)
    return out


def _outcome(row) -> str:
    status, reason = str(row.get("status", "")), row.get("reason", "")
    reason = "" if reason is None or (isinstance(reason, float) and np.isnan(reason)) else str(reason)
    return f"{status} ({reason})" if reason and status != "completed" else status


def _k_calibration_blocks(files: Mapping[str, Path], df: pd.DataFrame, cap: str, used: set[str]) -> list[Block]:
    """The K-calibration subsection: the per-K table, the per-run table (k_runs.csv), the selection
    (k_selection.json), the IAP-maximum excitation and the figure."""
    out: list[Block] = []
    cols = tuple(c for c in _K_TABLE_COLUMNS if c.key in df.columns)
    out.append(Table(df, cap, columns=cols if len(cols) >= 3 else (), label="tab_calibration_k",
                     note="Δα_y = |α_y* − α_y| (Remus et al. 2023 Eq. 4) over the force ramp; moment held: the moment "
                          "of the T7 force about the L5/S1 disc centre when Δα_y first exceeds the limit."
                     if len(cols) >= 3 else None))
    sel = read_json(_find(files, "k_selection.json"))
    if sel is not None:
        used.add("k_selection.json")
        limit = sel.get("tracking_limit_deg")
        out.append(Paragraph(
            f"Selection rule: {sel.get('rule', '')}. Limit Δα_y ≤ {_num(limit)}°, a group counts as fully "
            f"activated at excitation ≥ {_num(sel.get('saturation_excitation'))}. Outcome: "
            f"{'K = ' + _num(sel['selected']) + ' N/cm²' if sel.get('selected') is not None else 'nothing selected'}"
            f" — {sel.get('reason', '')}."))
    runs = read_csv(_find(files, "k_runs.csv"))
    if runs is not None and len(runs):
        used.add("k_runs.csv")
        r = runs.copy()
        steps_path = _find(files, "k_steps.csv")
        steps = read_csv(steps_path)
        if steps is not None:
            used.add("k_steps.csv")
            limit = float((sel or {}).get("tracking_limit_deg", TRACKING_LIMIT_DEG))
            sat = float((sel or {}).get("saturation_excitation", SATURATION))
            marks = k_step_marks(steps, limit, sat, steps_path)
            r = r.merge(marks, on=["K_N_per_cm2", "test"], how="left")
        r["outcome"] = [_outcome(x) for x in r.to_dict("records")]
        lb = r.get("moment_held_is_lower_bound", pd.Series(False, index=r.index)).map(_as_bool).fillna(False)
        r["held"] = [("≥ " if b else "") + (f"{abs(float(m)):.1f}" if pd.notna(m) else "–")
                     for m, b in zip(r["moment_held_Nm"], lb)]
        r["saturated_groups"] = (r.get("saturated_groups", pd.Series("", index=r.index)).fillna("").replace("", "none")
                                 .str.replace(";", ", "))
        out.append(Table(r, f"K tests: one run per tested K and test ({len(r)} runs).",
                         columns=tuple(c for c in _K_RUN_COLUMNS if c.key in r.columns), label="tab_k_runs",
                         note="≥: the limit was never exceeded, the model holds at least the final moment; "
                              "stopped (tracking_lost): the run ended once Δα_y exceeded the abort angle. Max. "
                              "excitation at limit: the largest excitation when Δα_y first exceeded the limit (below 1: "
                              "the QP's effort term, not the muscles' strength, ended the tracking); moment at first "
                              "saturation: the moment when a group first reached full excitation."))
    iap = (sel or {}).get("iap_max_activation") or []
    if iap:
        t = pd.DataFrame([{"K_N_per_cm2": v["K_N_per_cm2"], "variant": "w/TA" if v["include_ta"] else "w/oTA",
                           "groups": ", ".join(v.get("groups", [])),
                           "excitation": (f"{v['excitation_at_max_iap']:.3f}" if v.get("cap_reached")
                                          else "cap not reached"),
                           "iap_full_mmHg": v.get("iap_at_full_excitation_mmHg")} for v in iap])
        out.append(Table(t, "Abdominal excitation at which the IAP reaches its maximum in upright posture (Remus et "
                            "al. 2023 Sect. 2.7), per K and model variant.",
                         columns=(Column("K_N_per_cm2", "K", "N/cm²"), Column("variant", fmt="text"),
                                  Column("groups", "Groups", fmt="text"),
                                  Column("excitation", "Excitation at IAP max.", fmt="text"),
                                  Column("iap_full_mmHg", "IAP at full excitation", "mmHg", fmt="fixed", digits=1)),
                         label="tab_k_iap"))
    out += _used_figure(files, "k_tracking.png", "K tests: tracking error Δα_y over the force at T7 per K (extension "
                                                 "and flexion); the dashed line is the limit of Eq. 4.", used)
    return out


def _rhythm_calibration_blocks(files: Mapping[str, Path], df: pd.DataFrame, cap: str, used: set[str]) -> list[Block]:
    """The rhythm-calibration subsection: per rhythm (shares, RMS deviation, IDP agreement, selection), per run
    (rhythm_runs.csv: deviation per level and tilt, L4/5 IDP change), the selection and the gaps."""
    out: list[Block] = []
    shares = [c for c in df.columns if c.startswith("share_") and c.endswith("_pct")]
    cols = ((Column("rhythm", fmt="text"), Column("status", fmt="text"))
            + tuple(Column(c, LEVEL_LABELS.get(c[6:-4], c[6:-4]), "%", fmt="fixed", digits=1) for c in shares)
            + (Column("rms_deviation_pct", "RMS deviation", "%", fmt="fixed", digits=1),
               Column("agrees_wilke_2001", "IDP agrees", fmt="text"), Column("selected", fmt="text")))
    cols = tuple(c for c in cols if c.key in df.columns)
    out.append(Table(df, cap, columns=cols if len(cols) >= 3 else (), label="tab_calibration_rhythm",
                     note="Shares: the rotation contributions of the vertebral target frames (renormalised to 100 %); "
                          "RMS deviation over the levels L2/3–L5/S1 and the three tilts; gap: percentages not "
                          "sourced, not run." if len(cols) >= 3 else None))
    runs = read_csv(_find(files, "rhythm_runs.csv"))
    if runs is not None and len(runs):
        used.add("rhythm_runs.csv")
        r = runs.copy()
        r["outcome"] = [_outcome(x) for x in r.to_dict("records")]
        rc = [Column("rhythm", fmt="text"), Column("tilt_deg", "Tilt", "°", fmt="fixed", digits=0),
              Column("outcome", fmt="text")]
        for lv in EVALUATED_LEVELS:
            name = LEVEL_LABELS.get(lv, lv)
            rc += [Column(f"target_{lv}_deg", f"{name} target", "°", fmt="fixed", digits=2),
                   Column(f"ivr_{lv}_deg", f"{name} IVR", "°", fmt="fixed", digits=2)]
        rc += [Column("rms_deviation_pct", "RMS dev.", "%", fmt="fixed", digits=1),
               Column("idp_L45_change_MPa", "ΔIDP L4/5", "MPa", fmt="fixed", digits=3)]
        out.append(Table(r, f"Rhythm tests: vertebral target-frame rotation and resulting intervertebral rotation "
                            f"(IVR) per level, RMS deviation and the L4/5 IDP change from upright ({len(r)} runs).",
                         columns=tuple(c for c in rc if c.key in r.columns), label="tab_rhythm_runs",
                         note="A run that did not reach a static state is evaluated at its last state and does not "
                              "count for the selection."))
    sel = read_json(_find(files, "rhythm_selection.json"))
    if sel is not None:
        used.add("rhythm_selection.json")
        out.append(Paragraph(
            f"Selection rule: {sel.get('rule', '')}. Deviation: {sel.get('deviation_definition', '')}. Outcome: "
            f"{sel['selected'] if sel.get('selected') is not None else 'nothing selected'} — {sel.get('reason', '')}."))
        for g in sel.get("gaps", []):
            out.append(Paragraph(f"{g['rhythm']}: not run, its percentages could not be sourced ({g['source']}).",
                                 "small_bullet"))
    out += _used_figure(files, "rhythm.png", "Rhythm tests: RMS deviation between the vertebral target-frame rotations "
                                             "and the resulting intervertebral rotations per rhythm and tilt, and the "
                                             "L4/5 IDP change.", used)
    return out


def calibration_report(files: Mapping[str, Path], captions: Mapping[str, str] | None = None) -> StageReport:
    """Section "Calibrations" (Remus et al. 2023 Sect. 2.7, 2.8) from ``calibration_k.csv`` (the maximum
    specific muscle tension K; with ``k_runs.csv``, ``k_selection.json``, ``k_tracking.png``) and
    ``calibration_rhythm.csv`` (the lumbar segmental rotation contributions; with ``rhythm_runs.csv``,
    ``rhythm_selection.json``, ``rhythm.png``) and any further figures (PNG; captions by file name in
    ``captions``). A calibration whose table is absent is shown as "not run"."""
    captions = dict(captions or {})
    blocks: list[Block] = []
    heads: list[str] = []
    used: set[str] = set()
    statuses = []
    for name, title, sect in (("calibration_k.csv", "Maximum specific muscle tension K", "2.7"),
                              ("calibration_rhythm.csv", "Lumbar segmental rotation contributions", "2.8")):
        p = _find(files, name)
        df = read_csv(p)
        if df is None:
            statuses.append(NOT_RUN)
            blocks.append(Section(title, (Paragraph(f"The calibration of Remus et al. (2023) Sect. {sect} has not "
                                                    f"been run in this workflow.", "note"),), status=NOT_RUN))
            continue
        used.add(p.name)
        statuses.append("done")
        cap = captions.get(name, f"{title}: the calibration table ({len(df)} rows).")
        sel = next((c for c in ("selected", "chosen", "optimal", "best") if c in df.columns), None)
        if sel is not None and name not in captions:
            pick = df[df[sel].map(_as_bool) == True]  # noqa: E712
            if len(pick):
                kcol = next((c for c in df.columns if c.startswith("specific_tension") or c in ("K", "k")), None)
                if kcol is not None:
                    k = _num(pick[kcol].iloc[0])
                    qualified = "qualifies" not in df.columns or _as_bool(pick["qualifies"].iloc[0]) is True
                    note = "" if qualified else "; no tested value passes both tests, the largest is used, flagged"
                    cap = f"{title}: K = {k} N/cm² selected ({len(df)} candidates{note})."
                    heads.append(f"Calibrated K = {k} N/cm²." if qualified else
                                 f"K calibration: no tested K qualifies (K = {k} N/cm² used, flagged).")
                elif "rhythm" in df.columns:
                    r = str(pick["rhythm"].iloc[0])
                    cap = f"{title}: rhythm {r} selected ({len(df)} rhythms, gaps included)."
                    heads.append(f"Calibrated rhythm: {r}.")
        sub = (_k_calibration_blocks(files, df, cap, used) if name == "calibration_k.csv"
               else _rhythm_calibration_blocks(files, df, cap, used))
        blocks.append(Section(title, tuple(sub)))
    blocks += _extra_figures(files, used, captions)
    status = NOT_RUN if all(s == NOT_RUN for s in statuses) else None
    return StageReport(Section("Calibrations", tuple(blocks), label="sec_calibrations", status=status), tuple(heads))


def load_case_section(files: Mapping[str, Path], captions: Mapping[str, str] | None = None,
                      invivo: pd.DataFrame | None = None) -> Section:
    """The "Load cases" section alone (see :func:`load_case_report`)."""
    return load_case_report(files, captions, invivo).section


def calibration_section(files: Mapping[str, Path], captions: Mapping[str, str] | None = None) -> Section:
    """The "Calibrations" section alone (see :func:`calibration_report`)."""
    return calibration_report(files, captions).section
