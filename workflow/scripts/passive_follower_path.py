"""Snakemake wrapper: optimised follower-load guide particles (follower_path.csv, rotations, record)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.passive import run_passive_follower_path  # noqa: E402

_logging.setup(snakemake)  # noqa: F821
run_passive_follower_path(snakemake.input.record, snakemake.input.grids, dict(snakemake.params.cfg),  # noqa: F821
                          dict(snakemake.output))  # noqa: F821
