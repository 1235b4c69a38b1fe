"""Snakemake wrapper: obtain and verify the reference input data."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.data import run_reference_data  # noqa: E402

_logging.setup(snakemake)  # noqa: F821
run_reference_data(snakemake.input.manifest, snakemake.output.record, snakemake.params.mirror)  # noqa: F821
