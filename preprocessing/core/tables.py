"""Reading the project's CSV tables (``data/*.csv``, sidecars, user overrides) against a schema.

A :class:`TableSchema` lists the columns in file order; each :class:`Column` states its type, range
and whether it is required and unique. :func:`read_table` decodes UTF-8 (a byte-order mark, as
spreadsheet programs write it, is accepted; CRLF too), checks the header, the field count of every
row, every value and the unique keys, and raises :class:`LSSInputError` naming file, line and column
for the first defect: a file that is not UTF-8, binary or empty, a short or long row, a non-numeric,
non-finite or out-of-range number, an empty required cell, a duplicated key, an unterminated quote, or
a last row cut inside its last number (see :func:`~preprocessing.core.errors.check_last_line_complete`).
"""
from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Mapping, Sequence

from preprocessing.core.errors import LSSInputError, SourceLine, check_last_line_complete, check_number, read_text

#: column types: text, float (NaN for an empty optional cell), integer, 0/1 flag
TYPES = ("str", "float", "int", "bool01")
_WANT = {"str": "a value", "float": "a number", "int": "an integer", "bool01": "0 or 1"}


@dataclass(frozen=True)
class Column:
    """One table column: name, type (``str``/``float``/``int``/``bool01``), range, required, unique.

    ``min``/``max`` are inclusive unless ``min_open``/``max_open``. An empty cell of an optional
    ``float`` column reads as NaN (meaning "not given"); a written ``nan``/``inf`` is always an error.
    ``choices``: the allowed values of a ``str`` column (None: any text).
    """

    name: str
    type: str = "str"
    min: float | None = None
    max: float | None = None
    min_open: bool = False
    max_open: bool = False
    required: bool = True
    unique: bool = False
    unit: str = ""
    choices: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.type not in TYPES:
            raise ValueError(f"column {self.name}: unknown type {self.type!r}")
        if self.choices is not None and self.type != "str":
            raise ValueError(f"column {self.name}: choices need a str column")


@dataclass(frozen=True)
class TableSchema:
    """The columns of one table (in file order) and the column tuples that must be unique together."""

    what: str                               # e.g. "reference body table" (for messages)
    columns: tuple[Column, ...]
    unique_together: tuple[tuple[str, ...], ...] = ()

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.columns)


@dataclass(frozen=True)
class Table:
    """Parsed rows (dicts of typed values, file order) with their 1-based line numbers."""

    path: Path
    rows: tuple[Mapping[str, object], ...]
    lines: tuple[int, ...]

    def __iter__(self) -> Iterator[tuple[int, Mapping[str, object]]]:
        return iter(zip(self.lines, self.rows))

    def __len__(self) -> int:
        return len(self.rows)


def _records(path: Path, what: str) -> Iterator[tuple[int, list[str]]]:
    """(line number, fields) of every non-blank CSV record; decoding and quoting errors name the line."""
    text = read_text(path)
    if not text.strip():
        raise LSSInputError(path, "empty file", expected=f"a {what} with a header line")
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    start = 1
    while True:
        try:
            rec = next(reader)
        except StopIteration:
            break
        except csv.Error as exc:
            raise LSSInputError(path, f"malformed CSV ({exc}; an unterminated quote means a cut file)",
                                line=reader.line_num, expected="well-formed comma separated values") from None
        line, start = start, reader.line_num + 1
        if rec and "".join(rec).strip():
            yield line, rec
    lines = [SourceLine(path, i + 1, t.rstrip("\r")) for i, t in enumerate(text.split("\n"))]
    check_last_line_complete(lines, _csv_fields)


def _csv_fields(s: str) -> list[str]:
    try:
        return next(csv.reader([s])) if s.strip() else []
    except csv.Error:
        return []


def _header(path: Path, rec: list[str], names: Sequence[str], line: int) -> None:
    got = [c.strip() for c in rec]
    if got != list(names):
        missing = [n for n in names if n not in got]
        extra = [c for c in got if c not in names]
        what = (f"missing column(s) {missing}" if missing else "") + ("; " if missing and extra else "") + \
               (f"unknown column(s) {extra}" if extra else "")
        raise LSSInputError(path, f"header {got}" + (f" ({what})" if what else " (order differs)"), line=line,
                            expected=",".join(names))


def _value(path: Path, line: int, col: Column, cell: str):
    s = cell.strip()
    where = f"column {col.name}"
    if s == "":
        if col.required:
            raise LSSInputError(path, "empty cell", line=line, location=where, expected=_WANT[col.type]
                                + (f" in {col.unit}" if col.unit else ""))
        return float("nan") if col.type == "float" else ("" if col.type == "str" else None)
    if col.type == "str":
        if col.choices is not None and s not in col.choices:
            raise LSSInputError(path, f"{col.name} {s!r}", line=line, location=where, expected=" or ".join(col.choices))
        return s
    if col.type == "bool01":
        if s not in ("0", "1"):
            raise LSSInputError(path, f"{s!r}", line=line, location=where, expected="0 or 1")
        return s == "1"
    try:
        v = int(s) if col.type == "int" else float(s)
    except ValueError:
        raise LSSInputError(path, f"non-numeric {col.name} {s!r}", line=line, location=where,
                            expected=f"{'an integer' if col.type == 'int' else 'a number'}"
                                     + (f" in {col.unit}" if col.unit else "")) from None
    check_number(float(v), col.name, lo=col.min, hi=col.max, lo_open=col.min_open, hi_open=col.max_open,
                 unit=col.unit, file=path, line=line, location=where)
    return v


def read_table(path: str | Path, schema: TableSchema) -> Table:
    """Read and validate a CSV table against ``schema`` (see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise LSSInputError(path, f"{schema.what} not found", expected="an existing CSV file")
    recs = iter(_records(path, schema.what))
    first = next(recs, None)
    if first is None:
        raise LSSInputError(path, "empty file", expected=f"a {schema.what} with a header line")
    _header(path, first[1], schema.names, first[0])
    n = len(schema.columns)
    rows, lines = [], []
    seen: dict[tuple[str, ...], dict[tuple, int]] = {}
    keys = [(c.name,) for c in schema.columns if c.unique] + [tuple(k) for k in schema.unique_together]
    for line, rec in recs:
        if len(rec) != n:
            raise LSSInputError(path, f"{len(rec)} fields", line=line,
                                expected=f"{n} fields ({','.join(schema.names)})")
        row = {c.name: _value(path, line, c, cell) for c, cell in zip(schema.columns, rec)}
        for key in keys:
            kv = tuple(row[k] for k in key)
            if any(v in ("", None) or (isinstance(v, float) and math.isnan(v)) for v in kv):
                continue
            first_line = seen.setdefault(key, {}).setdefault(kv, line)
            if first_line != line:
                raise LSSInputError(path, f"duplicate {'/'.join(key)} {kv if len(kv) > 1 else kv[0]!r} "
                                          f"(first on line {first_line})", line=line,
                                    expected=f"unique {'/'.join(key)} values")
        rows.append(row)
        lines.append(line)
    if not rows:
        raise LSSInputError(path, "no data rows", line=first[0], expected=f"at least one row after the header")
    return Table(path, tuple(rows), tuple(lines))


def iter_rows(path: str | Path, columns: Sequence[str], what: str) -> Iterator[tuple[int, dict]]:
    """Yield ``(line_number, row)`` of a CSV whose header must equal ``columns`` exactly (cells as text).

    Same decoding and structure checks as :func:`read_table` (BOM, encoding, field count, quoting,
    cut last line); the values are left to the caller. New readers should use :func:`read_table`.
    """
    path = Path(path)
    if not path.is_file():
        raise LSSInputError(path, f"{what} not found")
    recs = list(_records(path, what))
    if not recs:
        raise LSSInputError(path, "empty file", expected=f"a {what} with a header line")
    _header(path, recs[0][1], columns, recs[0][0])
    for line, rec in recs[1:]:
        if len(rec) != len(columns):
            raise LSSInputError(path, f"{len(rec)} fields", line=line,
                                expected=f"{len(columns)} fields ({','.join(columns)})")
        yield line, dict(zip(columns, rec))


def optional_float(row: dict, key: str, path: str | Path, line: int) -> float:
    """The cell as float; an empty cell gives NaN; anything else non-numeric or non-finite raises."""
    s = (row.get(key) or "").strip()
    if s == "":
        return float("nan")
    try:
        v = float(s)
    except ValueError:
        raise LSSInputError(path, f"non-numeric {key} {s!r}", line=line, expected="a number or empty") from None
    if not math.isfinite(v):
        raise LSSInputError(path, f"non-finite {key} {s!r}", line=line, expected="a finite number or empty")
    return v
