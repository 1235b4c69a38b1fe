"""Snakemake wrapper: OpenSim 4 model file of the completed muscle model."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from preprocessing.muscle_model.osim_export import run_osim_export  # noqa: E402

_logging.setup(snakemake)  # noqa: F821
run_osim_export(snakemake.input.table, snakemake.input.body_masses, snakemake.output.osim)  # noqa: F821
