"""Snakemake wrapper: QA figures (Figure 1 views, per-group summary) and wrap-contact table."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from preprocessing.muscle_model.muscle_table import run_figures  # noqa: E402

_logging.setup(snakemake)  # noqa: F821
run_figures(snakemake.input.table, snakemake.input.record, snakemake.input.thorax_mesh,  # noqa: F821
            dict(snakemake.output), snakemake.params.seed)  # noqa: F821
