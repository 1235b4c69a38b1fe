"""The ``resources`` fixture of the preprocessing tests also provides the reference-data record.

The stage functions verify the reference data against the record beside it
(``reference_data.verify_record``), as in a pipeline run. The record is written, as the
``reference_data`` rule writes it, only when the folder has none (or one without the file list):
an existing pipeline record is left untouched, so the tests never make a workflow rerun.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from preprocessing.acquisition import reference_data
from preprocessing.core.fileio import write_json

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def resources(data_dir: Path) -> Path:
    """The verified reference data under ``resources/`` with its record ``reference_data.json``."""
    dest = Path(os.environ.get("LSS_RESOURCES", ROOT / "resources"))
    rec = reference_data.obtain(dest=dest, manifest=data_dir / "reference_manifest.csv", progress=False)
    record = dest / "reference_data.json"
    try:
        ok = reference_data.RECORD_FILES in json.loads(record.read_text(encoding="utf-8"))
    except (FileNotFoundError, ValueError):
        ok = False
    if not ok:
        write_json(record, rec)
    return dest
