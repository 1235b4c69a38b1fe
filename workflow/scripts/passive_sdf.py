"""Snakemake wrapper: signed-distance grids of the articular processes (sdf_grids/)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.passive import run_sdf_stage  # noqa: E402

log = _logging.setup(snakemake)  # noqa: F821
run_sdf_stage(snakemake.input.record, dict(snakemake.params.cfg), snakemake.output.grids)  # noqa: F821
