"""Muscle groups of the model: Remus et al. (2023) Table 2 counts and the wrap surfaces they refer to.

Table 2 lists, per muscle group of the right side, the number of fascicles and how many of them wrap
the lumbar wrapping body and a thoracic wrapping body (Table 1 rows 2-4). The wrap-surface names are
those of ``data/auxiliary_bodies.csv``.
"""
from __future__ import annotations

from typing import Mapping

from preprocessing.muscles.muscle_set import MuscleSet

THORACIC_WRAPS = ("thoracic_wrap_r", "thoracic_wrap_l")
LUMBAR_WRAPS = ("lumbar_wrap",)
#: Table 2 right-side fascicle counts (Remus et al. 2023)
TABLE2_COUNTS: Mapping[str, int] = {"QL": 18, "PM": 11, "MF": 25, "IT": 8, "IL": 4, "LT": 21, "LL": 5, "RA": 1,
                                    "IO": 6, "EO": 6, "LD": 14, "TA": 10}
#: Table 2 wrapped-fascicle counts per group: (lumbar body, thoracic body)
TABLE2_WRAPPED: Mapping[str, tuple[int, int]] = {"QL": (0, 0), "PM": (0, 0), "MF": (1, 0), "IT": (7, 0),
                                                 "IL": (4, 0), "LT": (2, 5), "LL": (1, 0), "RA": (0, 0),
                                                 "IO": (0, 0), "EO": (0, 0), "LD": (3, 14), "TA": (0, 0)}


def wraps_lumbar(wrap_names: set[str]) -> bool:
    return bool(wrap_names & set(LUMBAR_WRAPS))


def wraps_thoracic(wrap_names: set[str]) -> bool:
    return bool(wrap_names & set(THORACIC_WRAPS))


def wrapped_counts(muscles: MuscleSet, side: str = "R") -> dict[str, tuple[int, int]]:
    """Per group: (fascicles wrapping the lumbar body, fascicles wrapping a thoracic body)."""
    out: dict[str, tuple[int, int]] = {}
    for f in muscles.select(side=side):
        names = {w.name for w in f.wrap}
        lum, tho = out.get(f.group, (0, 0))
        out[f.group] = (lum + wraps_lumbar(names), tho + wraps_thoracic(names))
    return out


def table2_comparison(muscles: MuscleSet, include_ta: bool = True) -> list[dict]:
    """Rows comparing fascicle and wrapped counts per group (right side) with Table 2."""
    counts = muscles.count_by_group("R")
    wraps = wrapped_counts(muscles, "R")
    rows = []
    for g, n in TABLE2_COUNTS.items():
        if g == "TA" and not include_ta:
            continue
        lum, tho = wraps.get(g, (0, 0))
        rows.append({"group": g, "fascicles": counts.get(g, 0), "table2_fascicles": n,
                     "wrapped_lumbar": lum, "table2_wrapped_lumbar": TABLE2_WRAPPED[g][0],
                     "wrapped_thoracic": tho, "table2_wrapped_thoracic": TABLE2_WRAPPED[g][1]})
    return rows
