"""Stage function of the PDF validation report (``workflow/rules/report.smk``)."""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Iterable, Mapping

from analysis.report import build_report
from preprocessing.acquisition.invivo import load_invivo_gaps, load_invivo_reference

log = logging.getLogger(__name__)


def run_report(stage_files: Mapping[str, Iterable[str]], invivo_csv: str | Path, invivo_gaps_csv: str | Path,
               pdf: str | Path, title: str, config: Mapping) -> Path:
    """The report from the files of every stage (report section -> files), the in vivo tables and the config.

    Both in vivo tables are validated first (schema of :mod:`preprocessing.acquisition.invivo`: errors name
    file, line and column)."""
    load_invivo_reference(invivo_csv)
    load_invivo_gaps(invivo_gaps_csv)
    out = build_report(pdf, stage_files, invivo_csv, title=title, config=dict(config), gaps_csv=invivo_gaps_csv)
    log.info("report written to %s", out)
    return out
