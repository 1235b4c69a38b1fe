"""Musculotendon parameters (Remus et al. 2023, §2.3, Eq. 1) for the completed muscle set.

Per fascicle:

* reference PCSA: ``max_force / K_ref`` for the Christophy fascicles, with ``K_ref`` the specific
  tension behind the reference forces (46 N/cm², Remus et al. 2023, §2.7 lists Christophy et al. 2012 among the
  46 N/cm² models); TA: ``data/transversus_abdominis.csv``;
* ``F0_ref = PCSA · K`` (K = model specific tension, a calibration parameter, default 100 N/cm²);
* Eq. 1 (Correa & Pandy 2011): ``F0 = F0_ref · (b / b_ref) · (l_ref^MT / l^MT)`` with b the target
  body mass, b_ref the reference data set's, ``l^MT`` the target neutral-pose path length and
  ``l_ref^MT`` the reference model's (REF world, same fascicle). For TA there is no reference
  geometry: the length ratio is 1 (stated in the table). Where a body mass is not sourced
  (``None``), the mass ratio is 1 and the table says so;
* neutral fibre length ``l_f = fibreRatio · l^MT`` (fiberRatio = literature fascicle/MT-length ratio,
  the ``fiberRatio`` keyword of ``ChristophyMuscle.txt``); optimal fibre length ``l_opt = l_f · 2.8 µm / sarcomere length`` (sarcomere length
  2.8 µm assumed optimal, Remus et al. 2023, §2.3; measured sarcomere lengths per group,
  ``data/muscle_sarcomere_lengths.csv``);
* tendon slack length = tendon length at the neutral pose: ``l_ts = l^MT − l_f · cos(pennation)``.

Path lengths are polyline lengths through the path points; wrapping is not solved here, so for
wrapped fascicles ``l^MT`` is the via-point polyline length (see the OpenSim cross-check).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Mapping

import numpy as np

from preprocessing.core.configuration import validated_section
from preprocessing.core.tables import Column, TableSchema, read_table
from preprocessing.muscles.muscle_set import MuscleSet

#: body mass table subject of the target model and the reference data sets (data/body_masses.csv)
TARGET_SUBJECT = "visible_human_male"
DATASETS = ("christophy_2012", "bayoglu_2017")
CM2 = 1e-4  # m² per cm²
N_PER_CM2 = 1e4  # Pa per N/cm²


@dataclass(frozen=True)
class MusculotendonSettings:
    """Eq. 1 settings: the ``muscle_model:`` config section, body masses completed from the body mass table."""

    specific_tension_N_per_cm2: float
    reference_specific_tension_N_per_cm2: float
    optimal_sarcomere_length_um: float
    body_mass_kg: float | None
    reference_body_mass_kg: Mapping[str, float | None]  # data set → mass

    @classmethod
    def from_mapping(cls, cfg: Mapping) -> "MusculotendonSettings":
        """From the ``muscle_model:`` section (validated, schema defaults filled in); body masses left
        ``null`` stay None until :meth:`with_body_masses`."""
        c = validated_section("muscle_model", cfg)
        return cls(specific_tension_N_per_cm2=float(c["specific_tension_N_per_cm2"]),
                   reference_specific_tension_N_per_cm2=float(c["reference_specific_tension_N_per_cm2"]),
                   optimal_sarcomere_length_um=float(c["optimal_sarcomere_length_um"]),
                   body_mass_kg=c["body_mass_kg"],
                   reference_body_mass_kg={k: c["reference_body_mass_kg"].get(k) for k in DATASETS})

    def with_body_masses(self, table: Mapping[str, tuple[float | None, str]]) -> "MusculotendonSettings":
        """Body masses left None taken from the body mass table (:func:`load_body_masses`; empty there =
        not sourced, mass ratio 1); the config overrides the table."""
        ref = {k: v if v is not None else table.get(k, (None, ""))[0] for k, v in self.reference_body_mass_kg.items()}
        body = self.body_mass_kg if self.body_mass_kg is not None else table.get(TARGET_SUBJECT, (None, ""))[0]
        return replace(self, body_mass_kg=body, reference_body_mass_kg=ref)

    def mass_ratio(self, dataset: str) -> tuple[float, str]:
        ref = self.reference_body_mass_kg.get(dataset)
        if self.body_mass_kg is None or ref is None:
            return 1.0, "b/b_ref = 1: body mass not sourced (data/body_masses.csv)"
        return float(self.body_mass_kg) / float(ref), f"b/b_ref = {self.body_mass_kg}/{ref} kg"


@dataclass(frozen=True)
class MusculotendonParameters:
    """Parameters of one fascicle, SI units (area m², force N, length m, angle rad)."""

    fascicle: str
    group: str
    side: str
    dataset: str
    pcsa_m2: float
    F0_ref_N: float
    mass_ratio: float
    length_ratio: float
    max_isometric_force_N: float
    musculotendon_length_m: float
    reference_musculotendon_length_m: float
    fibre_ratio: float
    sarcomere_length_m: float
    optimal_fibre_length_m: float
    tendon_slack_length_m: float
    pennation_rad: float
    notes: str


#: ``data/muscle_sarcomere_lengths.csv``: one row per muscle group. Range: the measured human trunk
#: sarcomere lengths of the reference port lie between 2.27 and 3.11 µm; 1.5–4.5 µm spans the
#: physiological range of skeletal muscle (the filament overlap ends near 4 µm).
SARCOMERE_SCHEMA = TableSchema("sarcomere table", (
    Column("group", unique=True),
    Column("sarcomere_length_um", "float", min=1.5, max=4.5, unit="µm"),
    Column("source")))

#: ``data/body_masses.csv``: one row per subject (target model, reference data sets). An empty mass means
#: "not sourced" (mass ratio 1); a given mass must be an adult body mass, 20–300 kg.
BODY_MASS_SCHEMA = TableSchema("body mass table", (
    Column("subject", unique=True), Column("role"),
    Column("body_mass_kg", "float", min=20.0, max=300.0, required=False, unit="kg"),
    Column("source")), unique_together=(("subject", "role"),))


def load_sarcomere_lengths(path: str | Path) -> dict[str, float]:
    """Group → sarcomere length [m] (:data:`SARCOMERE_SCHEMA`; errors name file, line and column)."""
    return {r["group"]: float(r["sarcomere_length_um"]) * 1e-6 for _, r in read_table(path, SARCOMERE_SCHEMA)}


def load_body_masses(path: str | Path) -> dict[str, tuple[float | None, str]]:
    """Subject → (mass kg or None if not sourced, source) (:data:`BODY_MASS_SCHEMA`)."""
    out = {}
    for _, r in read_table(path, BODY_MASS_SCHEMA):
        m = float(r["body_mass_kg"])
        out[r["subject"]] = (None if math.isnan(m) else m, r["source"])
    return out


def dataset_of(group: str) -> str:
    return "bayoglu_2017" if group == "TA" else "christophy_2012"


def compute_parameters(target: MuscleSet, reference_lengths_m: Mapping[str, float],
                       settings: MusculotendonSettings, sarcomere_m: Mapping[str, float]) -> list[MusculotendonParameters]:
    """Parameters for every fascicle of a target-frame set (module doc)."""
    if target.frame != "target":
        raise ValueError("musculotendon parameters need the target-frame muscle set")
    K = settings.specific_tension_N_per_cm2 * N_PER_CM2
    Kref = settings.reference_specific_tension_N_per_cm2 * N_PER_CM2
    out = []
    for f in target:
        l_mt = f.path_length_m()
        if not (l_mt > 0):
            raise ValueError(f"{f.name}: non-positive path length {l_mt}")
        ds = dataset_of(f.group)
        notes = []
        if f.group == "TA":
            q = f.raw.get("pcsa")
            if q is None or q.unit != "cm2":
                raise ValueError(f"{f.name}: TA fascicle without a PCSA in cm2")
            pcsa = q.value * CM2
            l_ref = l_mt
            notes.append("PCSA from data/transversus_abdominis.csv; no reference geometry: l_ref/l = 1")
        else:
            if not np.isfinite(f.max_force_N) or f.max_force_N <= 0:
                raise ValueError(f"{f.name}: reference max_force missing")
            pcsa = f.max_force_N / Kref
            l_ref = reference_lengths_m.get(f.name)
            if l_ref is None:
                raise ValueError(f"{f.name}: no reference musculotendon length")
            notes.append(f"PCSA = max_force / {settings.reference_specific_tension_N_per_cm2} N/cm2")
        mr, mnote = settings.mass_ratio(ds)
        notes.append(mnote)
        F0_ref = pcsa * K
        lr = l_ref / l_mt
        sarc = sarcomere_m.get(f.group)
        if sarc is None:
            raise ValueError(f"{f.name}: no sarcomere length for group {f.group}")
        r = f.fibre_ratio
        if not (0 < r <= 1):
            raise ValueError(f"{f.name}: fibre ratio {r} outside (0, 1]")
        l_f = r * l_mt
        l_opt = l_f * settings.optimal_sarcomere_length_um * 1e-6 / sarc
        l_ts = l_mt - l_f * np.cos(f.pennation_rad)
        out.append(MusculotendonParameters(
            fascicle=f.name, group=f.group, side=f.side, dataset=ds, pcsa_m2=pcsa, F0_ref_N=F0_ref, mass_ratio=mr,
            length_ratio=lr, max_isometric_force_N=F0_ref * mr * lr, musculotendon_length_m=l_mt,
            reference_musculotendon_length_m=l_ref, fibre_ratio=r, sarcomere_length_m=sarc,
            optimal_fibre_length_m=l_opt, tendon_slack_length_m=float(l_ts), pennation_rad=f.pennation_rad,
            notes="; ".join(notes)))
    return out


def reference_lengths(reference_world_right: MuscleSet) -> dict[str, float]:
    """Right-side REF world path lengths, also keyed by the mirrored left names (the left is the mirror)."""
    if reference_world_right.frame not in ("reference_world", "reference_tgt_axes"):
        raise ValueError("reference lengths need a REF world frame")
    out = {}
    for f in reference_world_right.select(side="R"):
        L = f.path_length_m()
        out[f.name] = L
        if f.name.endswith("_r"):
            out[f.name[:-2] + "_l"] = L
    return out


def group_summary(params: list[MusculotendonParameters]) -> list[dict]:
    """Per group and side: count, ΣF0, ΣPCSA, mean l_opt, mean l_MT."""
    rows: dict[tuple[str, str], dict] = {}
    for p in params:
        r = rows.setdefault((p.group, p.side), {"group": p.group, "side": p.side, "fascicles": 0,
                                                 "sum_F0_N": 0.0, "sum_pcsa_cm2": 0.0, "_lopt": [], "_lmt": []})
        r["fascicles"] += 1
        r["sum_F0_N"] += p.max_isometric_force_N
        r["sum_pcsa_cm2"] += p.pcsa_m2 / CM2
        r["_lopt"].append(p.optimal_fibre_length_m)
        r["_lmt"].append(p.musculotendon_length_m)
    out = []
    for r in rows.values():
        r["mean_optimal_fibre_length_m"] = float(np.mean(r.pop("_lopt")))
        r["mean_musculotendon_length_m"] = float(np.mean(r.pop("_lmt")))
        out.append(r)
    return out
