"""Stage function of the reference-data rule (``workflow/rules/data.smk``)."""
from __future__ import annotations

import logging
from pathlib import Path

from preprocessing.acquisition.reference_data import obtain
from preprocessing.core.fileio import write_json

log = logging.getLogger(__name__)


def run_reference_data(manifest: str | Path, record: str | Path, mirror: str | Path | None) -> dict:
    """Obtain every manifest file into the folder of ``record`` (mirror or upstream), verified; write the record."""
    rec = obtain(dest=Path(record).parent, mirror=mirror, manifest=manifest)
    log.info("reference data: %(files)d files, %(copied)d copied, %(already_present)d already present, "
             "source %(source)s, %(seconds).2f s", rec)
    write_json(record, rec)
    return rec
