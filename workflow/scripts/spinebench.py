"""Snakemake wrapper: the SpineBench scorecard of the passive model."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.spinebench import run_spinebench  # noqa: E402

_logging.setup(snakemake)  # noqa: F821
run_spinebench(snakemake.input.record, snakemake.input.grids, dict(snakemake.params.passive),  # noqa: F821
               dict(snakemake.params.cfg), dict(snakemake.output),  # noqa: F821
               (list(snakemake.input.follower_path) or [None])[0])  # noqa: F821
