"""Range of motion of the passive L1–S1 model: pure moments ± follower load and combined modes (Remus et al. 2021; Dreischarf et al. 2014).

Every case starts from the reference (settled) state. With a follower load the FL is ramped first
(phase 1, moment 0), then the moment is ramped in ``n_output`` equal increments with the FL held
(phase 2); rotations are always measured from the reference state (LSSBase.java l. 1300-1372, Cardan y–x′–z″, see
sim.model.outputs). One row per (case, moment increment, level) in ``rom.csv``:

case, moment_Nm (applied magnitude at that increment, ≥ 0), follower_N, direction, level
(L12 … L51, L1-S1, L1-L5), flexion_deg, lateral_bending_deg, axial_rotation_deg, idp_MPa (disc of that
level; L1-S1 and L1-L5: L4/5; the NP-node mean, sim.model.outputs), idp_volume_mean_MPa (the volume-weighted
mean over the NP elements, same discs; for the IDP diagnosis), facet_force_N (Σ|f| of the level's left + right joint, i.e. the SUM of
the two joints; L1-S1: all facets; L1-L5: the facets of L1/2 … L4/5), facet_left_N / facet_right_N
(the same per joint; L1-S1 / L1-L5: summed over the levels), ligament_force_N (Σ tension of the
level's ligaments ALL, PLL, LF, ISL, SSL, ITL, CL; ranges: their levels), fibre_force_N (Σ tension of
the level's annulus fibres; ranges: their levels), disc_height_mm (centroid distance of the bonded
end-plate node sets; ranges: empty), converged, iterations (Newton iterations of that increment),
seconds (wall time of that increment).
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from preprocessing.core.errors import LSSInputError
from preprocessing.core.fileio import atomic_path
from sim.bodies.multibody import kinematics
from sim.forces.elements import StepInputs
from sim.forces.loads import LoadCase, moment_in_load_frame
from sim.model.outputs import summarise
from sim.studies.parallel import run_each
from sim.solver.newton import SolverOptions, State, assemble, new_workspace, solve_static

log = logging.getLogger(__name__)

COLUMNS = ("case", "moment_Nm", "follower_N", "direction", "level", "flexion_deg", "lateral_bending_deg",
           "axial_rotation_deg", "idp_MPa", "idp_volume_mean_MPa", "facet_force_N", "facet_left_N", "facet_right_N", "ligament_force_N", "fibre_force_N", "disc_height_mm",
           "converged", "iterations", "seconds")
DIRECTIONS = ("flexion", "extension", "left_lateral_bending", "right_lateral_bending", "left_axial_rotation",
              "right_axial_rotation")
#: Combined loading modes (moment on L1 + follower load): the moment and force ranges of the model
#: repository's README (5.5-7.8 N m, 500-1175 N), in the assignment commonly used for the four combined
#: modes of Dreischarf et al. (2014, J Biomech 47:1757-1766); the per-mode assignment is not confirmed
#: against Remus et al. (2021)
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


def run_case(model, ref_state: State, case: RomCase, opts: SolverOptions, n_output: int = 5) -> list[dict]:
    """Solve one case from the reference state (own workspace); returns the rows of rom.csv."""
    ws = new_workspace(model)
    st = ref_state
    kin_ref = kinematics(model.mb, ws.data, st.q, jacobian=False)
    rows = []
    if case.follower_N > 0:
        t0 = time.perf_counter()
        st, r = solve_static(model, ws, st, LoadCase("FL", follower_N=case.follower_N), opts, lam_start=0.0,
                             lam_end=1.0, raise_on_failure=False)
        if not r.converged:
            log.warning("%s: follower-load phase did not converge: %s", case.name, r.message)
            return _rows(model, ws, st, case, 0.0, None, kin_ref, False, r.iterations, time.perf_counter() - t0)
        rows += _rows(model, ws, st, case, 0.0, LoadCase("FL", follower_N=case.follower_N), kin_ref, True,
                      r.iterations, time.perf_counter() - t0)
    top = model.mb.dynamic[0]                      # L1 for the L1–S1 model (the top-most dynamic vertebra)
    M = moment_in_load_frame(model, case.moment_Nm, case.direction, body=top)
    load = LoadCase(case.name, moment_Nm=M, moment_body=top, follower_N=case.follower_N, follower_ramped=False)
    st = st.replace(load_factor=0.0)
    for k in range(1, n_output + 1):
        t0 = time.perf_counter()
        st, r = solve_static(model, ws, st, load, opts, lam_start=(k - 1) / n_output, lam_end=k / n_output,
                             raise_on_failure=False)
        rows += _rows(model, ws, st, case, case.moment_Nm * st.load_factor, load, kin_ref, r.converged, r.iterations,
                      time.perf_counter() - t0)
        if not r.converged:
            log.warning("%s: stopped at λ=%.3f: %s", case.name, st.load_factor, r.message)
            break
    return rows


def _rows(model, ws, st, case, moment, load, kin_ref, converged, iterations, seconds):
    asm = assemble(model, ws, st, load if load is not None else LoadCase(), StepInputs(st.load_factor),
                   tangent=False)
    s = summarise(model, asm, kin_ref)
    out = []
    lig = {}
    for key, v in s["ligament_force_N"].items():
        lv = key.split("_", 1)[0]
        lig[lv] = lig.get(lv, 0.0) + v
    ranges = {"L1-S1": ("L12", "L23", "L34", "L45", "L51"), "L1-L5": ("L12", "L23", "L34", "L45")}
    ff = s["facet_force_N"]
    for level, (fe_, lb, ar) in s["rotation_deg"].items():
        if level in ranges:
            lvs = ranges[level]
            idp = s["idp_Pa"].get("L45", np.nan)
            idpv = s.get("idp_volume_mean_Pa", {}).get("L45", np.nan)
            fl = sum(ff.get(f"{lv}l", 0.0) for lv in lvs)
            fr = sum(ff.get(f"{lv}r", 0.0) for lv in lvs)
            lf = sum(lig.get(lv, 0.0) for lv in lvs)
            cf, h = sum(s.get("fibre_force_N", {}).get(lv, 0.0) for lv in lvs), np.nan
        else:
            idp = s["idp_Pa"].get(level, np.nan)
            idpv = s.get("idp_volume_mean_Pa", {}).get(level, np.nan)
            fl, fr = ff.get(f"{level}l", 0.0), ff.get(f"{level}r", 0.0)
            lf, cf = lig.get(level, 0.0), s.get("fibre_force_N", {}).get(level, 0.0)
            h = s["disc_height_m"].get(level, np.nan) * 1e3
        out.append({"case": case.name, "moment_Nm": round(float(moment), 6), "follower_N": case.follower_N,
                    "direction": case.direction, "level": level, "flexion_deg": fe_, "lateral_bending_deg": lb,
                    "axial_rotation_deg": ar, "idp_MPa": idp / 1e6, "idp_volume_mean_MPa": idpv / 1e6,
                    "facet_force_N": fl + fr, "facet_left_N": fl,
                    "facet_right_N": fr, "ligament_force_N": lf,
                    "fibre_force_N": cf, "disc_height_mm": h, "converged": bool(converged),
                    "iterations": int(iterations), "seconds": float(seconds)})
    return out


@dataclass(frozen=True, eq=False)
class CaseRunner:
    """What a worker process needs to run cases: the frozen model, the reference state and options."""

    model: object
    ref_state: State
    opts: SolverOptions
    n_output: int

    def __call__(self, case: RomCase) -> list[dict]:
        return run_case(self.model, self.ref_state, case, self.opts, self.n_output)


def run_rom(model, ref_state: State, cases, opts: SolverOptions, n_output: int = 5, progress=None,
            workers: int = 1, partial: str | Path | None = None) -> pd.DataFrame:
    """Run the cases (independent, each from the reference state); ``workers`` > 1 forks processes
    that receive the frozen model through the pool initializer (results are identical to the
    sequential run). ``partial``: a CSV rewritten after every finished case (progress file)."""
    rows = []
    runner = CaseRunner(model, ref_state, opts, n_output)

    def done(c):
        if partial is not None:
            with atomic_path(partial) as tmp:
                pd.DataFrame(rows, columns=list(COLUMNS)).to_csv(tmp, index=False, float_format="%.6g")
        if progress is not None:
            progress(c)
    for c, r in run_each(runner, cases, workers):
        rows += r
        log.info("ROM case %s (%.2f Nm, FL %.0f N) done (%d rows)", c.name, c.moment_Nm, c.follower_N, len(r))
        done(c)
    return pd.DataFrame(rows, columns=list(COLUMNS))


def compare(rom, reference_csv: str | Path):
    """Join with a user table in the rom.csv layout; differences model − reference [deg]."""
    ref = pd.read_csv(reference_csv)
    missing = [c for c in ("case", "moment_Nm", "level") if c not in ref.columns]
    if missing:
        raise LSSInputError(reference_csv, f"missing columns {missing}", line=1, expected=",".join(COLUMNS))
    keys = ["case", "moment_Nm", "level"]
    m = rom.merge(ref, on=keys, suffixes=("_model", "_reference"))
    for q in ("flexion_deg", "lateral_bending_deg", "axial_rotation_deg", "idp_MPa", "facet_force_N",
              "ligament_force_N", "fibre_force_N", "disc_height_mm"):
        if f"{q}_reference" in m.columns:
            m[f"{q}_difference"] = m[f"{q}_model"] - m[f"{q}_reference"]
    return m
