"""Snakemake wrapper: per-bone affine/similarity transforms, residuals, plots, mapped muscle points."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.registration import run_affine_registration  # noqa: E402
from preprocessing.registration.affine import RegistrationConfig  # noqa: E402

_logging.setup(snakemake)  # noqa: F821
inp, out = snakemake.input, snakemake.output  # noqa: F821
run_affine_registration(inp.record, {"reference": inp.reference, "target": inp.target}, inp.repeatability,
                        inp.reference_bodies,
                        {"transforms": out.transforms, "residuals": out.residuals,
                         "landmark_residuals": out.landmark_residuals, "affine_points": out.affine_points,
                         "plots": Path(out.plots[0]).parent},
                        RegistrationConfig.from_mapping(snakemake.params.cfg))  # noqa: F821
