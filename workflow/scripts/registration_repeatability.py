"""Snakemake wrapper: landmark repeatability under seeded perturbations; registration landmark sets."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.registration import run_landmark_repeatability  # noqa: E402
from preprocessing.registration.affine import RegistrationConfig  # noqa: E402

_logging.setup(snakemake)  # noqa: F821
run_landmark_repeatability(snakemake.input.record, snakemake.input.reference_bodies,  # noqa: F821
                           {"reference": snakemake.input.reference, "target": snakemake.input.target},  # noqa: F821
                           snakemake.output.table, RegistrationConfig.from_mapping(snakemake.params.cfg))  # noqa: F821
