"""Snakemake wrapper: musculotendon parameters (Eq. 1) and the muscle table."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.muscle_model import run_musculotendon_parameters  # noqa: E402
from preprocessing.muscle_model.musculotendon import MusculotendonSettings  # noqa: E402

_logging.setup(snakemake)  # noqa: F821
inp = snakemake.input  # noqa: F821
run_musculotendon_parameters(inp.muscles, inp.reference_lengths,
                             {"sarcomere": inp.sarcomere, "body_masses": inp.body_masses},
                             dict(snakemake.output), MusculotendonSettings.from_mapping(snakemake.params.cfg))  # noqa: F821
