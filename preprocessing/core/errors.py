"""The project's single error type for bad input.

Every importer raises :class:`LSSInputError` for malformed data. The message always names the
file, the location (line number, element id or key) and what was expected, so a user can find
and fix the offending input without reading the code.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


class LSSInputError(ValueError):
    """Bad input data: names the file, the location within it and what was expected."""

    def __init__(self, file: str | Path | None, problem: str, *, line: int | None = None,
                 location: str | None = None, expected: str | None = None) -> None:
        self.file = None if file is None else str(file)
        self.line = line
        self.location = location
        self.problem = problem
        self.expected = expected
        where = [] if self.file is None else [self.file]
        if line is not None:
            where.append(f"line {line}")
        if location is not None:
            where.append(location)
        msg = (": ".join([", ".join(where), problem]) if where else problem)
        if expected is not None:
            msg += f" (expected {expected})"
        super().__init__(msg)


class ReferenceDataError(LSSInputError):
    """A reference-data file is missing or does not match its pinned checksum."""


@dataclass(frozen=True)
class SourceLine:
    """One line of an input file with its 1-based number, for error messages."""

    file: Path
    number: int
    text: str

    def error(self, problem: str, expected: str | None = None) -> LSSInputError:
        return LSSInputError(self.file, problem, line=self.number, expected=expected)


def read_lines(path: str | Path) -> list[SourceLine]:
    """Read a text file (CRLF tolerant) into numbered lines; raises LSSInputError if unreadable."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise LSSInputError(p, "file not found") from None
    except OSError as exc:  # pragma: no cover - permissions etc.
        raise LSSInputError(p, f"cannot read file: {exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return [SourceLine(p, i + 1, t.rstrip("\r")) for i, t in enumerate(text.split("\n"))]


def parse_floats(line: SourceLine, tokens: list[str], what: str = "numbers") -> list[float]:
    """Convert tokens to floats, raising an error naming the line if one is not numeric."""
    out = []
    for t in tokens:
        try:
            out.append(float(t))
        except ValueError:
            raise line.error(f"non-numeric value {t!r}", expected=what) from None
    return out


def parse_ints(line: SourceLine, tokens: list[str], what: str = "integers") -> list[int]:
    """Convert tokens to ints, raising an error naming the line if one is not an integer."""
    out = []
    for t in tokens:
        try:
            out.append(int(t))
        except ValueError:
            raise line.error(f"non-integer value {t!r}", expected=what) from None
    return out
