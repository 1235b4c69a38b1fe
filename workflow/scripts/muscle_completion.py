"""Snakemake wrapper: complete the registered muscle set (mirror, sacral points, thorax, abdomen, TA)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.muscle_model import run_muscle_completion  # noqa: E402
from preprocessing.muscle_model.completion import CompletionOptions  # noqa: E402

_logging.setup(snakemake)  # noqa: F821
inp = snakemake.input  # noqa: F821
run_muscle_completion(inp.record, inp.registered_points, inp.transforms,
                      {"reference": inp.landmarks_reference, "target": inp.landmarks_target},
                      {"reference_bodies": inp.reference_bodies, "auxiliary": inp.auxiliary,
                       "transversus": inp.transversus},
                      dict(snakemake.output), CompletionOptions.from_mapping(snakemake.params.cfg))  # noqa: F821
