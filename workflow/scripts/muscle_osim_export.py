"""Snakemake wrapper: OpenSim 4 model file of the completed muscle model."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.muscle_model import run_osim_export  # noqa: E402

_logging.setup(snakemake)  # noqa: F821
inp = snakemake.input  # noqa: F821
run_osim_export(inp.table, inp.body_masses, inp.auxiliary, snakemake.output.osim)  # noqa: F821
