"""Obtain the pinned reference input data, checksum-verified.

The manifest ``data/reference_manifest.csv`` lists every input file the pipeline uses: its path
under ``resources/``, the upstream repository, commit and path, its SHA-256, size and licence.
:func:`obtain` copies each file from a local mirror (``LSS_REFERENCE_MIRROR`` or an explicit
argument) or, without a mirror, downloads the pinned upstream revision. Every file is verified;
a mismatch raises :class:`ReferenceDataError` naming the file and both hashes. Files are written
to a temporary name and renamed only after verification, so nothing half-written is left. The record
of the copy lists every file with its hash; :func:`verify_record` checks the folder against it when a
stage starts from it, so a file changed after its verified copy stops the stage.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import time
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from tqdm import tqdm

from preprocessing.core.errors import LSSInputError, ReferenceDataError, read_text
from preprocessing.core.fileio import atomic_path
from preprocessing.core.tables import Column, TableSchema, read_table

MIRROR_ENV = "LSS_REFERENCE_MIRROR"
#: key of the record (``resources/reference_data.json``) listing every verified file with its hash and size
RECORD_FILES = "verified_files"
RAW_URL = "https://raw.githubusercontent.com/{repo}/{commit}/{path}"

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ManifestEntry:
    path: str           # relative to the resources folder (and to the mirror root)
    dataset: str        # vhp_lss | christophy_lumbar
    upstream_repo: str  # owner/name
    commit: str         # 40 hex digits
    upstream_path: str  # path inside the upstream repository
    sha256: str
    bytes: int
    licence: str
    licence_file: str

    @property
    def url(self) -> str:
        return RAW_URL.format(repo=self.upstream_repo, commit=self.commit, path=self.upstream_path)


#: ``data/reference_manifest.csv``: one row per pinned file. ``path`` unique (relative, checked below),
#: ``sha256`` 64 hex digits, ``commit`` 40 hex digits, ``bytes`` an integer >= 0.
MANIFEST_SCHEMA = TableSchema("manifest", (
    Column("path", unique=True), Column("dataset"), Column("upstream_repo"), Column("commit"),
    Column("upstream_path"), Column("sha256"), Column("bytes", "int", min=0, unit="bytes"), Column("licence"),
    Column("licence_file")))
MANIFEST_COLUMNS = MANIFEST_SCHEMA.names


def _hex(path: Path, line: int, row, column: str, digits: int) -> str:
    v = row[column].lower()
    if len(v) != digits or any(c not in "0123456789abcdef" for c in v):
        raise LSSInputError(path, f"bad {column} {row[column]!r}", line=line, location=f"column {column}",
                            expected=f"{digits} hex digits")
    return v


def read_manifest(path: str | Path) -> list[ManifestEntry]:
    """Read and validate the manifest (:data:`MANIFEST_SCHEMA`); errors name the file, line and column."""
    path = Path(path)
    entries, lines = [], []
    for i, row in read_table(path, MANIFEST_SCHEMA):
        sha = _hex(path, i, row, "sha256", 64)
        commit = _hex(path, i, row, "commit", 40)
        if row["path"].startswith("/") or ".." in Path(row["path"]).parts:
            raise LSSInputError(path, f"unsafe path {row['path']!r}", line=i, location="column path",
                                expected="a relative path")
        entries.append(ManifestEntry(row["path"], row["dataset"], row["upstream_repo"], commit,
                                     row["upstream_path"], sha, row["bytes"], row["licence"], row["licence_file"]))
        lines.append(i)
    paths = {e.path for e in entries}
    for i, e in zip(lines, entries):     # licence files travel with the data (this also catches a cut last row)
        if e.licence_file not in paths:
            raise LSSInputError(path, f"licence file {e.licence_file!r} is not a file of the manifest", line=i,
                                location="column licence_file",
                                expected="the path of a manifest row (otherwise mistyped, or the file is cut)")
    return entries


def sha256_of(path: str | Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


def _copy_from_mirror(entry: ManifestEntry, mirror: Path, tmp: Path) -> None:
    src = mirror / entry.path
    if not src.is_file():
        raise ReferenceDataError(src, "missing from the reference mirror",
                                 expected=f"file with sha256 {entry.sha256} (set {MIRROR_ENV} to the mirror root)")
    shutil.copyfile(src, tmp)


def _download(entry: ManifestEntry, tmp: Path, retries: int = 3, timeout: float = 60.0) -> None:
    last: Exception | None = None
    for attempt in range(retries):
        try:
            with urllib.request.urlopen(entry.url, timeout=timeout) as resp, open(tmp, "wb") as out:
                shutil.copyfileobj(resp, out)
            return
        except (urllib.error.URLError, TimeoutError, OSError) as exc:
            last = exc
            time.sleep(1.0 + attempt)
    raise ReferenceDataError(entry.path, f"download failed from {entry.url}: {last}",
                             expected=f"reachable upstream, or {MIRROR_ENV} pointing to an offline mirror")


def obtain(dest: str | Path, manifest: str | Path, mirror: str | Path | None = None, progress: bool = True) -> dict:
    """Make ``dest`` hold every file of ``manifest`` (``data/reference_manifest.csv``), verified.
    Returns a summary record.

    ``mirror`` defaults to the ``LSS_REFERENCE_MIRROR`` environment variable; without it the
    pinned upstream files are downloaded. Files already present with the right hash are kept.
    """
    dest = Path(dest)
    if mirror is None:
        mirror = os.environ.get(MIRROR_ENV) or None
    mirror_path = Path(mirror).resolve() if mirror else None
    if mirror_path is not None and not mirror_path.is_dir():
        raise ReferenceDataError(mirror_path, "reference mirror folder does not exist",
                                 expected=f"{MIRROR_ENV} naming a folder laid out like data/reference_manifest.csv")
    entries = read_manifest(manifest)
    t0 = time.perf_counter()
    copied = kept = 0
    iterator = entries
    if progress:
        iterator = tqdm(entries, desc="reference data", unit="file")
    for e in iterator:
        target = dest / e.path
        if target.is_file() and target.stat().st_size == e.bytes and sha256_of(target) == e.sha256:
            kept += 1
            continue
        with atomic_path(target) as tmp:
            if mirror_path is not None:
                _copy_from_mirror(e, mirror_path, tmp)
            else:
                _download(e, tmp)
            actual = sha256_of(tmp)
            if actual != e.sha256:
                raise ReferenceDataError(e.path, "checksum mismatch",
                                         expected=f"sha256 {e.sha256}, got {actual}")
        copied += 1
    return {
        "files": len(entries),
        "copied": copied,
        "already_present": kept,
        "source": (str(mirror_path) if mirror_path else "upstream download") if copied
        else "none needed (all files already present and verified)",
        "seconds": round(time.perf_counter() - t0, 3),
        "total_bytes": sum(e.bytes for e in entries),
        "licences": sorted({f"{e.dataset}: {e.licence} ({e.licence_file})" for e in entries}),
        # the verified copy: what :func:`verify_resources` checks whenever a stage starts from the folder
        RECORD_FILES: {e.path: {"sha256": e.sha256, "bytes": e.bytes} for e in entries},
    }


def verify_resources(dest: str | Path, files: Mapping[str, Mapping] | list[ManifestEntry]) -> int:
    """Check that every file of the verified copy in ``dest`` is unchanged; returns the number checked.

    ``files``: the record's ``verified_files`` ({path: {"sha256", "bytes"}}) or manifest entries. A missing
    file or one whose content changed raises :class:`ReferenceDataError` naming the file and both
    hashes (run the ``reference_data`` rule again, e.g. ``snakemake --forcerun reference_data``, to
    restore the pinned copy). Costs one SHA-256 pass over the files (about 29 MB).
    """
    dest = Path(dest)
    if not isinstance(files, Mapping):
        files = {e.path: {"sha256": e.sha256, "bytes": e.bytes} for e in files}
    restore = "the pinned file (restore it: snakemake --forcerun reference_data)"
    for rel, want in files.items():
        target = dest / rel
        if not target.is_file():
            raise ReferenceDataError(target, "missing from the verified reference data",
                                     expected=f"{restore}, sha256 {want['sha256']}")
        actual = sha256_of(target)
        if actual != want["sha256"]:
            raise ReferenceDataError(target, f"changed after its verified copy: sha256 {actual}",
                                     expected=f"{restore}, sha256 {want['sha256']}")
    return len(files)


def verify_record(record: str | Path) -> int:
    """:func:`verify_resources` for the folder of the reference-data record (``resources/reference_data.json``)
    against the file list the record holds; a record without that list raises (written by an older version:
    run ``snakemake --forcerun reference_data``)."""
    record = Path(record)
    try:
        rec = json.loads(read_text(record))
    except json.JSONDecodeError as exc:
        raise LSSInputError(record, f"not valid JSON ({exc.msg})", line=exc.lineno,
                            expected="the record written by the reference_data rule") from None
    files = rec.get(RECORD_FILES) if isinstance(rec, dict) else None
    if not isinstance(files, dict) or not files:
        raise ReferenceDataError(record, f"no {RECORD_FILES!r} list of the verified files",
                                 expected="a record written by the current reference_data rule "
                                          "(snakemake --forcerun reference_data)")
    n = verify_resources(record.parent, files)
    log.info("reference data: %d files unchanged since their verified copy (%s)", n, record)
    return n


def resource_path(rel: str, root: str | Path) -> Path:
    """Path of a manifest file under the resources folder (no I/O)."""
    return Path(root) / rel


def vhp_geometry(root: str | Path) -> Path:
    """Folder of the Visible Human passive-model geometry (``…/vhp_lss/geometry``)."""
    return Path(root) / "vhp_lss" / "geometry"


def christophy_geometry(root: str | Path) -> Path:
    """Folder of the Christophy reference muscle set and bones (``…/christophy_lumbar/geometry``)."""
    return Path(root) / "christophy_lumbar" / "geometry"
