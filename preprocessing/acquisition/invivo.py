"""The in vivo comparison tables of the report: sourced values (``invivo_reference.csv``) and known gaps
(``invivo_gaps.csv``), read against a schema each (errors name file, line and column).

Values are intradiscal pressures (IDP, MPa; Wilke et al. 1999, 2001), intra-abdominal pressures (IAP,
mmHg) and EMG trends, each row with a certainty grade and a source. Ranges per unit: an IDP is
positive and below 10 MPa (the largest in vivo value, lifting 20 kg with a round back, is 2.3 MPa,
Wilke et al. 1999); an IAP lies within 0-300 mmHg (the table's standing values are 1.5-7.5 mmHg;
300 mmHg bounds any physiological intra-abdominal pressure).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from preprocessing.core.errors import LSSInputError, check_number
from preprocessing.core.tables import Column, TableSchema, read_table

#: quantity -> unit and inclusive range of its values
UNITS = {"idp": ("MPa", 0.0, 10.0), "iap": ("mmHg", 0.0, 300.0)}
CERTAINTY = ("A", "B", "C")

REFERENCE_SCHEMA = TableSchema("in vivo reference table", (
    Column("quantity"), Column("level"), Column("posture"), Column("value", "float"), Column("unit"),
    Column("certainty", choices=CERTAINTY), Column("nearest_load_case", required=False), Column("source")),
    unique_together=(("quantity", "level", "posture"),))

GAPS_SCHEMA = TableSchema("in vivo gap table", (
    Column("quantity"), Column("what is missing"), Column("source")),
    unique_together=(("quantity", "what is missing"),))


@dataclass(frozen=True)
class InvivoValue:
    """One sourced in vivo value (unit as in the table: MPa or mmHg, the report's edge units)."""

    quantity: str
    level: str
    posture: str
    value: float
    unit: str
    certainty: str
    nearest_load_case: str
    source: str


def load_invivo_reference(path: str | Path) -> tuple[InvivoValue, ...]:
    """The sourced values; every value finite and within the range of its quantity (:data:`UNITS`)."""
    path = Path(path)
    out = []
    for i, r in read_table(path, REFERENCE_SCHEMA):
        q = r["quantity"]
        if q not in UNITS:
            raise LSSInputError(path, f"quantity {q!r}", line=i, location="column quantity",
                                expected=" or ".join(UNITS) + " (quantities with a numeric value)")
        unit, lo, hi = UNITS[q]
        if r["unit"] != unit:
            raise LSSInputError(path, f"{q} in {r['unit']!r}", line=i, location="column unit", expected=unit)
        check_number(r["value"], f"{q} value", lo=lo, hi=hi, lo_open=q == "idp", unit=unit, file=path, line=i,
                     location="column value")
        out.append(InvivoValue(q, r["level"], r["posture"], float(r["value"]), unit, r["certainty"],
                               r["nearest_load_case"], r["source"]))
    return tuple(out)


def load_invivo_gaps(path: str | Path) -> tuple[tuple[str, str, str], ...]:
    """The known gaps as (quantity, what is missing, source)."""
    return tuple((r["quantity"], r["what is missing"], r["source"]) for _, r in read_table(path, GAPS_SCHEMA))
