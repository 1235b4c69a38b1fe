"""Snakemake wrapper: project the registered attachment points onto the target bone surfaces."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.registration import run_surface_projection  # noqa: E402
from preprocessing.registration.affine import RegistrationConfig  # noqa: E402

_logging.setup(snakemake)  # noqa: F821
run_surface_projection(snakemake.input.record, snakemake.input.affine_points,  # noqa: F821
                       {"registered_points": snakemake.output.registered_points,  # noqa: F821
                        "projection_distances": snakemake.output.projection_distances},  # noqa: F821
                       RegistrationConfig.from_mapping(snakemake.params.cfg))  # noqa: F821
