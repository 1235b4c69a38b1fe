"""Snakemake wrapper: musculotendon parameters (Eq. 1) and the muscle table."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from preprocessing.muscle_model.musculotendon import run_musculotendon  # noqa: E402

_logging.setup(snakemake)  # noqa: F821
run_musculotendon(snakemake.input.muscles, snakemake.input.reference_lengths, dict(snakemake.output),  # noqa: F821
                  snakemake.params.cfg)  # noqa: F821
