"""Snakemake wrapper: inventory of the imported passive-model and muscle inputs."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from preprocessing.acquisition.inventory import run  # noqa: E402

log = _logging.setup(snakemake)  # noqa: F821
run(Path(snakemake.input.record).parent, snakemake.output.json, snakemake.output.md)  # noqa: F821
log.info("wrote %s and %s", snakemake.output.json, snakemake.output.md)  # noqa: F821
