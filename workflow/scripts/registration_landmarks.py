"""Snakemake wrapper: automatic landmarks on both skeletons (user CSVs override)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.registration import run_landmarks  # noqa: E402
from preprocessing.registration.affine import RegistrationConfig  # noqa: E402

_logging.setup(snakemake)  # noqa: F821
run_landmarks(snakemake.input.record, snakemake.input.reference_bodies,  # noqa: F821
              {"reference": snakemake.output.reference, "target": snakemake.output.target},  # noqa: F821
              RegistrationConfig.from_mapping(snakemake.params.cfg))  # noqa: F821
