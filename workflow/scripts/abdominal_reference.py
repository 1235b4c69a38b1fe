"""Snakemake wrapper: C3D cohort -> LAL41 subject curves, DTW reference curves, polynomial fits."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.abdominal import StageConfig, run_abdominal_reference_curves  # noqa: E402

_logging.setup(snakemake)  # noqa: F821
out = snakemake.output  # noqa: F821
run_abdominal_reference_curves(Path(snakemake.input.sidecar).parent, out.subject_curves, out.reference,  # noqa: F821
                               out.polynomials, StageConfig.from_mapping(snakemake.params.cfg))  # noqa: F821
