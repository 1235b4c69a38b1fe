"""Reading the project's own CSV tables (``data/*.csv``) with errors that name file and line."""
from __future__ import annotations

import csv
from pathlib import Path
from typing import Iterator, Sequence

from preprocessing.core.errors import LSSInputError


def iter_rows(path: str | Path, columns: Sequence[str], what: str) -> Iterator[tuple[int, dict]]:
    """Yield ``(line_number, row)`` of a CSV whose header must equal ``columns`` exactly."""
    path = Path(path)
    try:
        fh = path.open(newline="", encoding="utf-8")
    except FileNotFoundError:
        raise LSSInputError(path, f"{what} not found") from None
    with fh:
        reader = csv.DictReader(fh)
        if tuple(reader.fieldnames or ()) != tuple(columns):
            raise LSSInputError(path, f"header {reader.fieldnames}", line=1, expected=",".join(columns))
        for i, row in enumerate(reader, start=2):
            yield i, row


def optional_float(row: dict, key: str, path: str | Path, line: int) -> float:
    """The cell as float; an empty cell gives NaN; anything else non-numeric raises."""
    s = (row.get(key) or "").strip()
    if s == "":
        return float("nan")
    try:
        return float(s)
    except ValueError:
        raise LSSInputError(path, f"non-numeric {key} {s!r}", line=line, expected="a number or empty") from None
