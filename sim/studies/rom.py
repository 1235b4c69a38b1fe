"""Range of motion of the passive L1–S1 model: pure moments ± follower load and combined modes (spec §6).

Every case starts from the reference (settled) state. With a follower load the FL is ramped first
(phase 1, moment 0), then the moment is ramped in ``n_output`` equal increments with the FL held
(phase 2); rotations are always measured from the reference state (spec §5.3, Cardan y–x′–z″, see
sim.model.outputs). One row per (case, moment increment, level) in ``rom.csv``:

case, moment_Nm (applied magnitude at that increment, ≥ 0), follower_N, direction, level
(L12 … L51, L1-S1), flexion_deg, lateral_bending_deg, axial_rotation_deg, idp_MPa (disc of that level;
L1-S1: L4/5), facet_force_N (Σ|f| of the level's left + right facet; L1-S1: all facets),
ligament_force_N (Σ tension of the level's ligaments ALL, PLL, LF, ISL, SSL, ITL, CL; L1-S1: all levels),
fibre_force_N (Σ tension of the level's annulus fibres; L1-S1: all), disc_height_mm (centroid distance
of the bonded end-plate node sets; L1-S1: empty), converged, iterations (Newton iterations of that
increment), seconds (wall time of that increment).
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.forces.loads import LoadCase, moment_in_load_frame
from sim.bodies.multibody import kinematics
from sim.model.outputs import summarise
from sim.solver.newton import ConvergenceError, SolverOptions, assemble, clone_state, solve_static

log = logging.getLogger(__name__)

COLUMNS = ("case", "moment_Nm", "follower_N", "direction", "level", "flexion_deg", "lateral_bending_deg",
           "axial_rotation_deg", "idp_MPa", "facet_force_N", "ligament_force_N", "fibre_force_N", "disc_height_mm",
           "converged", "iterations", "seconds")
DIRECTIONS = ("flexion", "extension", "left_lateral_bending", "right_lateral_bending", "left_axial_rotation",
              "right_axial_rotation")
#: Combined loading modes, spec §6 ("commonly used assignment ... unverified; confirm against the paper")
COMBINED = (("combined_flexion", "flexion", 7.5, 1175.0), ("combined_extension", "extension", 7.5, 500.0),
            ("combined_lateral_bending", "left_lateral_bending", 7.8, 700.0),
            ("combined_axial_rotation", "left_axial_rotation", 5.5, 720.0))


@dataclass(frozen=True)
class RomCase:
    name: str
    direction: str
    moment_Nm: float
    follower_N: float


def default_cases(moment_Nm: float = 7.5, follower_N: float = 500.0, combined: bool = True) -> list[RomCase]:
    cases = []
    for fl in (0.0, follower_N):
        for d in DIRECTIONS:
            cases.append(RomCase(f"{'FL' if fl else 'pure'}_{d}", d, moment_Nm, fl))
    if combined:
        cases += [RomCase(n, d, m, f) for n, d, m, f in COMBINED]
    return cases


def run_case(model, ref_state, case: RomCase, opts: SolverOptions, n_output: int = 5) -> list[dict]:
    """Solve one case from a copy of the reference state; returns the rows of rom.csv."""
    st = clone_state(ref_state)
    kin_ref = kinematics(model.mb, st.data, st.q, jacobian=False)
    rows = []
    if case.follower_N > 0:
        t0 = time.perf_counter()
        r = solve_static(model, st, LoadCase("FL", follower_N=case.follower_N), opts, lam_start=0.0, lam_end=1.0,
                         raise_on_failure=False)
        if not r.converged:
            log.warning("%s: follower-load phase did not converge: %s", case.name, r.message)
            return _rows(model, st, case, 0.0, None, kin_ref, False, r.iterations, time.perf_counter() - t0)
        rows += _rows(model, st, case, 0.0, LoadCase("FL", follower_N=case.follower_N), kin_ref, True, r.iterations,
                      time.perf_counter() - t0)
    top = model.mb.dynamic[0]                      # L1 for the L1–S1 model (the top-most dynamic vertebra)
    M = moment_in_load_frame(model, case.moment_Nm, case.direction, body=top)
    load = LoadCase(case.name, moment_Nm=M, moment_body=top, follower_N=case.follower_N, follower_ramped=False)
    st.lam = 0.0
    for k in range(1, n_output + 1):
        t0 = time.perf_counter()
        r = solve_static(model, st, load, opts, lam_start=(k - 1) / n_output, lam_end=k / n_output,
                         raise_on_failure=False)
        rows += _rows(model, st, case, case.moment_Nm * st.lam, load, kin_ref, r.converged, r.iterations,
                      time.perf_counter() - t0)
        if not r.converged:
            log.warning("%s: stopped at λ=%.3f: %s", case.name, st.lam, r.message)
            break
    return rows


def _rows(model, st, case, moment, load, kin_ref, converged, iterations, seconds):
    asm = assemble(model, st, load if load is not None else LoadCase(), st.lam, tangent=False)
    s = summarise(model, asm, kin_ref)
    out = []
    lig = {}
    for key, v in s["ligament_force_N"].items():
        lv = key.split("_", 1)[0]
        lig[lv] = lig.get(lv, 0.0) + v
    for level, (fe_, lb, ar) in s["rotation_deg"].items():
        if level == "L1-S1":
            idp = s["idp_Pa"].get("L45", np.nan)
            ff = sum(s["facet_force_N"].values())
            lf, cf, h = sum(lig.values()), sum(s.get("fibre_force_N", {}).values()), np.nan
        else:
            idp = s["idp_Pa"].get(level, np.nan)
            ff = s["facet_force_N"].get(f"{level}l", 0.0) + s["facet_force_N"].get(f"{level}r", 0.0)
            lf, cf = lig.get(level, 0.0), s.get("fibre_force_N", {}).get(level, 0.0)
            h = s["disc_height_m"].get(level, np.nan) * 1e3
        out.append({"case": case.name, "moment_Nm": round(float(moment), 6), "follower_N": case.follower_N,
                    "direction": case.direction, "level": level, "flexion_deg": fe_, "lateral_bending_deg": lb,
                    "axial_rotation_deg": ar, "idp_MPa": idp / 1e6, "facet_force_N": ff, "ligament_force_N": lf,
                    "fibre_force_N": cf, "disc_height_mm": h, "converged": bool(converged),
                    "iterations": int(iterations), "seconds": float(seconds)})
    return out


_WORKER: dict = {}


def _worker_case(case):
    w = _WORKER
    return run_case(w["model"], w["ref"], case, w["opts"], w["n_output"])


def run_rom(model, ref_state, cases, opts: SolverOptions, n_output: int = 5, progress=None,
            workers: int = 1, partial: str | Path | None = None) -> "pd.DataFrame":
    """Run the cases (independent, each from the reference state); ``workers`` > 1 forks processes
    that share the frozen model (results are identical to the sequential run). ``partial``: a CSV
    rewritten after every finished case (progress file)."""
    import pandas as pd

    rows = []
    _progress = progress

    def progress(c):
        if partial is not None:
            from preprocessing.core.fileio import atomic_path
            with atomic_path(partial) as tmp:
                pd.DataFrame(rows, columns=list(COLUMNS)).to_csv(tmp, index=False, float_format="%.6g")
        if _progress is not None:
            _progress(c)
    if workers > 1 and len(cases) > 1:
        import multiprocessing as mp

        _WORKER.update(model=model, ref=ref_state, opts=opts, n_output=n_output)
        with mp.get_context("fork").Pool(min(workers, len(cases))) as pool:
            for c, r in zip(cases, pool.imap(_worker_case, cases)):
                rows += r
                log.info("ROM case %s done (%d rows)", c.name, len(r))
                if progress is not None:
                    progress(c)
        _WORKER.clear()
    else:
        for c in cases:
            log.info("ROM case %s (%.2f Nm, FL %.0f N)", c.name, c.moment_Nm, c.follower_N)
            rows += run_case(model, ref_state, c, opts, n_output)
            if progress is not None:
                progress(c)
    return pd.DataFrame(rows, columns=list(COLUMNS))


def compare(rom, reference_csv: str | Path):
    """Join with a user table in the rom.csv layout; differences model − reference [deg]."""
    import pandas as pd

    ref = pd.read_csv(reference_csv)
    missing = [c for c in ("case", "moment_Nm", "level") if c not in ref.columns]
    if missing:
        from preprocessing.core.errors import LSSInputError
        raise LSSInputError(reference_csv, f"missing columns {missing}", line=1, expected=",".join(COLUMNS))
    keys = ["case", "moment_Nm", "level"]
    m = rom.merge(ref, on=keys, suffixes=("_model", "_reference"))
    for q in ("flexion_deg", "lateral_bending_deg", "axial_rotation_deg", "idp_MPa", "facet_force_N",
              "ligament_force_N", "fibre_force_N", "disc_height_mm"):
        if f"{q}_reference" in m.columns:
            m[f"{q}_difference"] = m[f"{q}_model"] - m[f"{q}_reference"]
    return m


PLANE = {"flexion": "flexion_deg", "extension": "flexion_deg", "left_lateral_bending": "lateral_bending_deg",
         "right_lateral_bending": "lateral_bending_deg", "left_axial_rotation": "axial_rotation_deg",
         "right_axial_rotation": "axial_rotation_deg"}
SIGN = {"flexion": 1, "extension": -1, "left_lateral_bending": -1, "right_lateral_bending": 1,
        "left_axial_rotation": 1, "right_axial_rotation": -1}


def plot_rom(rom, path_curves: str | Path, path_levels: str | Path) -> None:
    """Moment–rotation curves of L1–S1 (three planes, with/without FL) and per-level ROM at the full moment."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from preprocessing.core.fileio import save_figure

    planes = (("flexion–extension", ("flexion", "extension")),
              ("lateral bending", ("left_lateral_bending", "right_lateral_bending")),
              ("axial rotation", ("left_axial_rotation", "right_axial_rotation")))
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    tot = rom[(rom.level == "L1-S1") & rom.case.str.match(r"^(pure|FL)_")]
    for ax, (title, dirs) in zip(axes, planes):
        for fl, style in ((0.0, "-o"), (tot.follower_N.max() if len(tot) else 0.0, "--s")):
            for d in dirs:
                sub = tot[(tot.direction == d) & (tot.follower_N == fl)].sort_values("moment_Nm")
                if sub.empty:
                    continue
                sub = sub.drop_duplicates("moment_Nm", keep="last")
                x = SIGN[d] * sub.moment_Nm.to_numpy()
                y = sub[PLANE[d]].to_numpy()
                if not np.any(sub.moment_Nm.to_numpy() == 0):      # FL cases have their own 0 N m point
                    x, y = np.r_[0.0, x], np.r_[0.0, y]
                ax.plot(x, y, style, ms=3,
                        color="C0" if fl == 0 else "C1", label=f"FL {fl:.0f} N" if d == dirs[0] else None)
        ax.set_title(f"L1–S1 {title}")
        ax.set_xlabel("moment [N m] (signed)")
        ax.set_ylabel("rotation [deg]")
        ax.axhline(0, color="0.7", lw=0.5)
        ax.axvline(0, color="0.7", lw=0.5)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path_curves, dpi=130)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    levels = ["L12", "L23", "L34", "L45", "L51"]
    full = rom[rom.case.str.match(r"^(pure|FL)_")]
    for ax, (title, dirs) in zip(axes, planes):
        w = 0.2
        for j, (fl, d) in enumerate([(f, d) for f in sorted(full.follower_N.unique()) for d in dirs]):
            sub = full[(full.direction == d) & (full.follower_N == fl)]
            sub = sub[sub.moment_Nm == sub.moment_Nm.max()] if len(sub) else sub
            vals = [float(sub[sub.level == lv][PLANE[d]].iloc[-1]) if (sub.level == lv).any() else np.nan for lv in levels]
            ax.bar(np.arange(5) + (j - 1.5) * w, vals, w, label=f"{d.replace('_', ' ')}, FL {fl:.0f} N")
        ax.set_xticks(np.arange(5), levels)
        ax.set_title(f"per-level rotation, {title}")
        ax.set_ylabel("rotation [deg]")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6)
    fig.tight_layout()
    save_figure(fig, path_levels, dpi=130)
