"""The project's single error type for bad input.

Every importer raises :class:`LSSInputError` for malformed data. The message always names the
file, the location (line number, element id or key) and what was expected, so a user can find
and fix the offending input without reading the code.
"""
from __future__ import annotations

import math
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

    def check(self, value: float, field: str, **limits) -> float:
        """:func:`check_number` for a value read from this line."""
        return check_number(value, field, file=self.file, line=self.number, **limits)


#: Bound on any model-geometry coordinate [m]. The lumbosacral spine, pelvis, humeri and thorax of the
#: VHP and Christophy models lie within 1.0 m of their origins (measured on every file); millimetres
#: read as metres give values of 10 m and more.
MAX_COORDINATE_M = 2.0

_UTF16_32_BOMS = ((b"\xff\xfe\x00\x00", "UTF-32"), (b"\x00\x00\xfe\xff", "UTF-32"),
                  (b"\xff\xfe", "UTF-16"), (b"\xfe\xff", "UTF-16"))
UTF8_BOM = b"\xef\xbb\xbf"


def decode_text(path: str | Path, raw: bytes) -> str:
    """Decode the bytes of a text input file: UTF-8, with or without a byte-order mark.

    A UTF-16/32 file (a spreadsheet's "Unicode text"), a binary file (NUL bytes) or any other
    encoding raises :class:`LSSInputError` naming the line and column of the first bad byte.
    """
    for bom, name in _UTF16_32_BOMS:
        if raw.startswith(bom):
            raise LSSInputError(path, f"the file is {name} encoded", line=1, expected="a UTF-8 text file (save it as UTF-8)")
    if raw.startswith(UTF8_BOM):
        raw = raw[len(UTF8_BOM):]
    nul = raw.find(b"\x00")
    if nul >= 0:
        line = raw.count(b"\n", 0, nul) + 1
        raise LSSInputError(path, "binary data (NUL byte) in a text file", line=line,
                            expected="a UTF-8 text file, not a binary or UTF-16 file")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        column = exc.start - (raw.rfind(b"\n", 0, exc.start) + 1) + 1
        raise LSSInputError(path, f"byte 0x{raw[exc.start]:02x} is not UTF-8 (column {column}; the file is in another "
                                  "encoding such as Latin-1/Windows-1252)", line=line,
                            expected="a UTF-8 text file (save it as UTF-8)") from None


def read_text(path: str | Path) -> str:
    """The text of an input file (see :func:`decode_text`); a missing or unreadable file raises."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise LSSInputError(p, "file not found") from None
    except IsADirectoryError:
        raise LSSInputError(p, "is a folder", expected="a file") from None
    except OSError as exc:  # pragma: no cover - permissions etc.
        raise LSSInputError(p, f"cannot read file: {exc}") from None
    return decode_text(p, raw)


def read_lines(path: str | Path, allow_empty: bool = False) -> list[SourceLine]:
    """Read a UTF-8 text file (BOM and CRLF accepted) into numbered lines.

    Raises :class:`LSSInputError` if the file is missing, not UTF-8, binary, or (unless
    ``allow_empty``) empty or blank. The last element has empty text iff the file ends with a newline
    (see :func:`check_last_line_complete`).
    """
    p = Path(path)
    text = read_text(p)
    if not allow_empty and not text.strip():
        raise LSSInputError(p, "empty file" if not text else "empty file (only blank lines)",
                            expected="the file's content")
    return [SourceLine(p, i + 1, t.rstrip("\r")) for i, t in enumerate(text.split("\n"))]


def _decimals(token: str) -> int | None:
    """Digits after the decimal point of a plain decimal number, None if there is no point or an exponent."""
    t = token.strip()
    if "." not in t or "e" in t.lower():
        return None
    return len(t) - t.index(".") - 1


def check_last_line_complete(lines: list[SourceLine], fields=str.split) -> None:
    """Detect a file cut inside its last value.

    Only a file that does not end with a newline is examined (a cut file never does). Its last
    content line is compared with the content line before it (``fields`` splits a line into values):

    * fewer values than that line, or
    * a last value with fewer decimals than the same field there (the files write fixed decimals), or
    * a shorter line where all content lines before it have one fixed width (fixed-column files),

    raise :class:`LSSInputError` naming the line. A complete file without a final newline (as several
    upstream files are) passes; a false alarm is fixed by ending the file with a newline.
    """
    if not lines or lines[-1].text == "":
        return
    content = [ln for ln in lines if ln.text.strip()]
    if len(content) < 2:
        return
    last, prev = content[-1], content[-2]
    lf, pf = fields(last.text), fields(prev.text)
    expected = "a complete last line (the file looks cut; if it is complete, end it with a newline)"
    if len(lf) < len(pf):
        raise last.error(f"the file ends without a newline in a line of {len(lf)} values (line {prev.number} has "
                         f"{len(pf)})", expected=expected)
    if len(lf) == len(pf) and lf:
        dl, dp = _decimals(lf[-1]), _decimals(pf[-1])
        if dp is not None and (dl is None or dl < dp) and all(
                _decimals(a) == _decimals(b) for a, b in zip(lf[:-1], pf[:-1])):
            raise last.error(f"the file ends without a newline and its last value {lf[-1]!r} has fewer decimals than "
                             f"the same field on line {prev.number} ({pf[-1]!r})", expected=expected)
        widths = {len(ln.text.rstrip()) for ln in content[:-1]}
        if len(content) > 2 and len(widths) == 1 and len(last.text.rstrip()) < widths.pop():
            raise last.error("the file ends without a newline in a line shorter than the fixed width of all lines "
                             "before it", expected=expected)


def check_number(value: float, field: str, *, lo: float | None = None, hi: float | None = None,
                 lo_open: bool = False, hi_open: bool = False, unit: str = "", file: str | Path | None = None,
                 line: int | None = None, location: str | None = None) -> float:
    """Return ``value`` if finite and inside the stated range, else raise naming file, line and field."""
    rng = []
    if lo is not None:
        rng.append(f"{'>' if lo_open else '>='} {lo:g}")
    if hi is not None:
        rng.append(f"{'<' if hi_open else '<='} {hi:g}")
    want = "a finite number" + (" " + " and ".join(rng) if rng else "") + (f" {unit}" if unit else "")
    value = float(value)
    ok = math.isfinite(value)
    if ok and lo is not None:
        ok = value > lo if lo_open else value >= lo
    if ok and hi is not None:
        ok = value < hi if hi_open else value <= hi
    if not ok:
        raise LSSInputError(file, f"{field} = {value!r}" + ("" if math.isfinite(value) else " is not finite"),
                            line=line, location=location, expected=want)
    return value


def check_coordinates(line: SourceLine, values, what: str = "coordinate", bound: float = MAX_COORDINATE_M) -> None:
    """Every value finite and |value| <= ``bound`` [m] (the model's size), else an error naming the line."""
    for v in values:
        check_number(v, what, lo=-bound, hi=bound, unit="m (within the model's size)", file=line.file,
                     line=line.number)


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
