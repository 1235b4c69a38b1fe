"""Stage functions of the muscle model (rules of ``workflow/rules/muscle_model.smk``).

``run_muscle_completion``         -> completed muscle set, reference lengths, substitute thorax, body masses, record
``run_musculotendon_parameters``  -> muscle table + schema, per-group summary (Eq. 1)
``run_osim_export``               -> OpenSim 4 model file
``run_muscle_figures``            -> Figure-1 views, per-group summary plot, wrap-contact table

Every data table is read from the path the rule passes; the reference data beside the record are checked
against its hashes first. Files and columns: ``docs/muscle_model.md``.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np
import pandas as pd

from analysis.figures.muscles import plot_figure1, plot_group_summary
from preprocessing.acquisition.reference_data import christophy_geometry, verify_record, vhp_geometry
from preprocessing.core import fileio
from preprocessing.core.configuration import validated_section
from preprocessing.core.errors import LSSInputError
from preprocessing.muscle_model.auxiliary_bodies import load_auxiliary_bodies
from preprocessing.muscle_model.completion import (WRAP_DIFFERENCE_REASON, CompletionOptions, build_completed_model,
                                                   load_transforms, symmetry_error_m)
from preprocessing.muscle_model.groups import table2_comparison
from preprocessing.muscle_model.muscle_table import (group_summary_frame, read_muscle_table, wrap_contact_frame,
                                                     write_frame, write_muscle_table)
from preprocessing.muscle_model.musculotendon import (MusculotendonSettings, compute_parameters, load_body_masses,
                                                      load_sarcomere_lengths)
from preprocessing.muscle_model.osim_export import (body_mass_frame, body_masses_for_export, read_body_masses,
                                                    write_osim)
from preprocessing.muscle_model.transversus import load_ta_parameters
from preprocessing.muscles.muscle_set import MuscleSet
from preprocessing.muscles.reference_skeleton import load_reference_bodies
from preprocessing.registration.bones import REGISTERED_BONES, load_obj, target_bone

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class FigureOptions:
    """Figure keys of the ``muscle_model:`` config section."""

    figure_seed: int

    @classmethod
    def from_mapping(cls, cfg: Mapping) -> "FigureOptions":
        return cls(figure_seed=int(validated_section("muscle_model", cfg)["figure_seed"]))


def run_muscle_completion(record: str | Path, registered_csv: str | Path, transforms_json: str | Path,
                          landmarks: Mapping[str, str | Path] | None, data: Mapping[str, str | Path],
                          out: Mapping[str, str | Path], options: CompletionOptions) -> MuscleSet:
    """Complete the muscle set.

    ``landmarks``: {"reference": csv, "target": csv} of the registration stage, or None; ``data``: the
    project tables {"reference_bodies", "auxiliary", "transversus"}; ``out`` keys: muscles,
    reference_lengths, thorax_mesh, thorax_transform, body_masses, report."""
    t0 = time.perf_counter()
    verify_record(record)
    root = Path(record).parent
    skeleton = load_reference_bodies(data["reference_bodies"])
    registered = pd.read_csv(registered_csv)
    transforms = load_transforms(transforms_json)
    full, thorax, lref, extras = build_completed_model(
        christophy_geometry(root), vhp_geometry(root), transforms, skeleton, load_auxiliary_bodies(data["auxiliary"]),
        load_ta_parameters(data["transversus"]) if options.include_ta else None, registered, options.include_ta,
        options.ta_pcsa_per_side_cm2, options.ta_fibre_ratio, registered_csv,
        None if landmarks is None else (pd.read_csv(landmarks["reference"]), pd.read_csv(landmarks["target"])))
    write_frame(full.to_frame(), out["muscles"], float_format="%.12g")
    write_frame(pd.DataFrame({"fascicle": list(lref), "reference_musculotendon_length_m": list(lref.values())}),
                out["reference_lengths"], float_format="%.12g")
    with fileio.atomic_path(out["thorax_mesh"]) as tmp:
        extras["thorax_mesh"].export(tmp, file_type="obj")
    fileio.write_json(out["thorax_transform"], {
        "description": "substitute target thorax: x' = R S (x - o) + o + t, S = diag(s_h, s_h, s_v), target axes, "
                       "metres",
        "fitted_to": extras["thorax_fit"], "s_h": thorax.s_h, "s_v": thorax.s_v,
        "rotation_vector_deg": thorax.rotation_deg.tolist(),
        "t_m": thorax.t_m.tolist(), "origin_m": thorax.origin_m.tolist(), "matrix": thorax.matrix.tolist(),
        "rms_l1_m": thorax.rms_l1_m, "residual_humeral_heads_m": list(thorax.residual_hh_m)})
    masses = body_masses_for_export({n: b.mesh for n, b in extras["target_bones"].items()}, skeleton,
                                    extras["com_by_body"]["thorax"])
    write_frame(body_mass_frame(masses), out["body_masses"])
    sym = symmetry_error_m(full)
    fileio.write_json(out["report"], {
        "fascicles": full.count_by_side(), "groups_right": full.count_by_group("R"),
        "groups_left": full.count_by_group("L"), "include_ta": options.include_ta, "symmetry_error_m": sym,
        "table2": table2_comparison(full, options.include_ta), "wrap_difference_reason": WRAP_DIFFERENCE_REASON,
        "ta_origins": [{"fascicle": o.label + "_r", "region": o.region, "body": o.body,
                        "position_m": np.asarray(o.position_m).tolist()} for o in extras["ta_origins"]],
        "notes": list(full.notes), "corrections": list(full.select(side="R").corrections)})
    log.info("muscle completion: %s fascicles, symmetry %.2e m, thorax s_h %.3f s_v %.3f, %.1f s",
             full.count_by_side(), sym, thorax.s_h, thorax.s_v, time.perf_counter() - t0)
    return full


def run_musculotendon_parameters(muscles_csv: str | Path, reference_lengths_csv: str | Path,
                                 data: Mapping[str, str | Path], out: Mapping[str, str | Path],
                                 settings: MusculotendonSettings) -> list:
    """Musculotendon parameters (Eq. 1) and the muscle table.

    ``data``: {"sarcomere", "body_masses"} project tables (body masses not set in the config are taken
    from the latter); ``out`` keys: table (CSV), schema (JSON), summary (CSV)."""
    muscles = MuscleSet.from_frame(pd.read_csv(muscles_csv, keep_default_na=False, na_values=[""]), frame="target",
                                   source=str(muscles_csv))
    lref = pd.read_csv(reference_lengths_csv)
    lengths = dict(zip(lref["fascicle"].astype(str), lref["reference_musculotendon_length_m"].astype(float)))
    settings = settings.with_body_masses(load_body_masses(data["body_masses"]))
    sarcomere = load_sarcomere_lengths(data["sarcomere"])
    missing = sorted({f.group for f in muscles} - set(sarcomere))
    if missing:
        raise LSSInputError(data["sarcomere"], f"no row for muscle group(s) {missing}",
                            expected="one row per muscle group of the model")
    params = compute_parameters(muscles, lengths, settings, sarcomere)
    write_muscle_table(muscles, params, out["table"], out["schema"])
    summary = group_summary_frame(muscles, params, any(f.group == "TA" for f in muscles))
    write_frame(summary, out["summary"])
    tot = {s: float(summary.loc[summary["side"] == s, "sum_F0_N"].sum()) for s in ("R", "L")}
    log.info("musculotendon parameters: %d fascicles, total F0 per side %s N", len(params), tot)
    return params


def run_osim_export(table_csv: str | Path, body_masses_csv: str | Path, auxiliary_csv: str | Path,
                    out_osim: str | Path) -> None:
    """``.osim`` from the muscle table, the body mass table and the auxiliary bodies."""
    muscles, params = read_muscle_table(table_csv)
    write_osim(out_osim, muscles, params, load_auxiliary_bodies(auxiliary_csv), read_body_masses(body_masses_csv))
    log.info("osim export: %d muscles, %d path points -> %s", len(muscles), muscles.n_points(), out_osim)


def run_muscle_figures(table_csv: str | Path, record: str | Path, thorax_obj: str | Path, auxiliary_csv: str | Path,
                       out: Mapping[str, str | Path], options: FigureOptions) -> None:
    """QA figures; ``out`` keys: figure1 (PNG), summary_plot (PNG), wrap_contact (CSV)."""
    muscles, params = read_muscle_table(table_csv)
    aux = load_auxiliary_bodies(auxiliary_csv)
    verify_record(record)
    vg = vhp_geometry(Path(record).parent)
    bones = {n: target_bone(vg, n).mesh.vertices for n in REGISTERED_BONES}
    bones["thorax"] = load_obj(thorax_obj).vertices
    plot_figure1(muscles, aux, out["figure1"], bones, seed=options.figure_seed)
    plot_group_summary(group_summary_frame(muscles, params, any(f.group == "TA" for f in muscles)), out["summary_plot"])
    write_frame(wrap_contact_frame(muscles, aux), out["wrap_contact"], float_format="%.6g")
