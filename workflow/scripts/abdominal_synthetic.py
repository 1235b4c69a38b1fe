"""Snakemake wrapper: write the SYNTHETIC motion-capture cohort (C3D + sidecar + manifest)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.abdominal import StageConfig, run_synthetic_mocap  # noqa: E402

_logging.setup(snakemake)  # noqa: F821
run_synthetic_mocap(Path(snakemake.output.sidecar).parent, snakemake.output.manifest,  # noqa: F821
                    StageConfig.from_mapping(snakemake.params.cfg))  # noqa: F821
