"""Stage function of the PDF validation report (``workflow/rules/report.smk``)."""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Iterable, Mapping

from analysis.report import build_report

log = logging.getLogger(__name__)


def run_report(stage_files: Mapping[str, Iterable[str]], invivo_csv: str | Path, pdf: str | Path, title: str,
               config: Mapping) -> Path:
    """The report from the files of every stage (report section -> files), the in vivo table and the config."""
    out = build_report(pdf, stage_files, invivo_csv, title=title, config=dict(config))
    log.info("report written to %s", out)
    return out
