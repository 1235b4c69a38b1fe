"""Snakemake wrapper: render the imported skeletons in the three views of the paper's Figure 1."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.inventory import run_skeleton_views  # noqa: E402

_logging.setup(snakemake)  # noqa: F821
run_skeleton_views(snakemake.input.record, snakemake.input.reference_bodies, snakemake.output.png)  # noqa: F821
