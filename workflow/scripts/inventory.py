"""Snakemake wrapper: inventory of the imported passive-model and muscle inputs."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.inventory import run_inventory  # noqa: E402

_logging.setup(snakemake)  # noqa: F821
run_inventory(snakemake.input.record, snakemake.input.reference_bodies, snakemake.output.json,  # noqa: F821
              snakemake.output.md)  # noqa: F821
