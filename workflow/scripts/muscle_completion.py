"""Snakemake wrapper: complete the registered muscle set (mirror, sacral points, thorax, abdomen, TA)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from preprocessing.muscle_model.completion import run_completion  # noqa: E402

_logging.setup(snakemake)  # noqa: F821
run_completion(snakemake.input.record, snakemake.input.registered_points, snakemake.input.transforms,  # noqa: F821
               dict(snakemake.output), snakemake.params.cfg,  # noqa: F821
               {"reference": snakemake.input.landmarks_reference, "target": snakemake.input.landmarks_target})  # noqa: F821
