"""Snakemake wrapper: per-bone affine/similarity transforms, residuals, plots, mapped muscle points."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from preprocessing.registration.affine import RegistrationConfig  # noqa: E402
from analysis.stages.registration import run_affine  # noqa: E402

log = _logging.setup(snakemake)  # noqa: F821
out = snakemake.output  # noqa: F821
run_affine(snakemake.input.record,  # noqa: F821
           {"reference": snakemake.input.reference, "target": snakemake.input.target},  # noqa: F821
           snakemake.input.repeatability,  # noqa: F821
           {"transforms": out.transforms, "residuals": out.residuals, "landmark_residuals": out.landmark_residuals,
            "affine_points": out.affine_points, "plots": Path(out.plots[0]).parent},
           RegistrationConfig.from_mapping(snakemake.params.cfg))  # noqa: F821
