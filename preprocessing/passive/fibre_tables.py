"""Collagen-fibre stress–strain look-up tables ``Lxx_CFTreeMap_{main,dorsal,lateral}Mat.txt`` of the
VHP model (RemusR9/artisynth_lumbosacralSpineModel, ``geometry/``; read by ``MyImportFunctions.java``).

Entries are ``strain,stress`` (m/m, Pa), separated by blanks or newlines. Only the L4/5 tables exist
and they are used for every disc (``LSSBase.java``). Strains must increase strictly (the
ArtiSynth look-up interpolates between the strictly lower and strictly higher key); every entry is
finite and inside STRAIN_RANGE / 0..MAX_STRESS_PA, and a file cut inside its last entry is an error.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

import re

from preprocessing.core.errors import LSSInputError, check_last_line_complete, parse_floats, read_lines

REGIONS = ("main", "dorsal", "lateral")
TABLE_LEVEL = "L45"   # the only tables in the data; used for all discs
#: Ranges of the entries: the tables span strain -10..100 (guard points) and stress 0..74.5 MPa.
STRAIN_RANGE = (-1e3, 1e3)
MAX_STRESS_PA = 1e10


@dataclass(frozen=True, eq=False)
class StressStrainTable:
    """Piecewise-linear fibre stress [Pa] over engineering strain [m/m]."""

    name: str               # "main" | "dorsal" | "lateral"
    strain: np.ndarray      # (n,) strictly increasing
    stress_pa: np.ndarray   # (n,)
    source: str

    def stress(self, strain: np.ndarray | float) -> np.ndarray:
        """Linear interpolation (float64) inside the table; outside the guard points raises ValueError."""
        e = np.asarray(strain, dtype=float)
        if np.any(e < self.strain[0]) or np.any(e > self.strain[-1]):
            raise ValueError(f"strain outside the table {self.name} [{self.strain[0]}, {self.strain[-1]}]")
        return np.interp(e, self.strain, self.stress_pa)


def read_stress_strain_table(path: str | Path, name: str | None = None) -> StressStrainTable:
    """Read one ``strain,stress`` table; errors name file and line."""
    path = Path(path)
    strain, stress, nums = [], [], []
    lines = read_lines(path)
    check_last_line_complete(lines, lambda t: [x for x in re.split(r"[,\s]+", t.strip()) if x])
    for line in lines:
        for tok in line.text.split():
            parts = tok.split(",")
            if len(parts) != 2 or not parts[0] or not parts[1]:
                raise line.error(f"entry {tok!r}", expected="'strain,stress' (strain in m/m, stress in Pa)")
            e, s = parse_floats(line, parts, "numbers 'strain,stress'")
            line.check(e, "strain", lo=STRAIN_RANGE[0], hi=STRAIN_RANGE[1], unit="m/m")
            line.check(s, "stress", lo=0.0, hi=MAX_STRESS_PA, unit="Pa")
            strain.append(e)
            stress.append(s)
            nums.append(line.number)
    if len(strain) < 2:
        raise LSSInputError(path, f"{len(strain)} table entries", expected="at least 2 'strain,stress' entries")
    e = np.asarray(strain)
    s = np.asarray(stress)
    if not np.all(np.isfinite(e)) or not np.all(np.isfinite(s)):
        k = int(np.flatnonzero(~(np.isfinite(e) & np.isfinite(s)))[0])
        raise LSSInputError(path, "non-finite entry", line=nums[k], expected="finite numbers")
    d = np.diff(e)
    if np.any(d <= 0):
        k = int(np.flatnonzero(d <= 0)[0]) + 1
        raise LSSInputError(path, f"strain {e[k]} does not increase (previous {e[k - 1]})", line=nums[k],
                            expected="strictly increasing strains")
    if np.any(s < 0):
        k = int(np.flatnonzero(s < 0)[0])
        raise LSSInputError(path, f"negative stress {s[k]}", line=nums[k], expected="stress >= 0 Pa")
    if name is None:
        stem = path.stem
        name = next((r for r in REGIONS if f"_{r}Mat" in stem), stem)
    return StressStrainTable(name, e, s, str(path))


def load_fibre_tables(geometry_root: str | Path, level: str = TABLE_LEVEL) -> dict[str, StressStrainTable]:
    """The three region tables {main, dorsal, lateral} (L4/5 files, used for all discs)."""
    root = Path(geometry_root)
    return {r: read_stress_strain_table(root / f"{level}_CFTreeMap_{r}Mat.txt", r) for r in REGIONS}
