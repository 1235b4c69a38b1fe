"""Snakemake wrapper: performance figures of the passive model (benchmark.json)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.passive import run_benchmark_stage  # noqa: E402

log = _logging.setup(snakemake)  # noqa: F821
run_benchmark_stage(snakemake.input.record, snakemake.input.grids, dict(snakemake.params.cfg),  # noqa: F821
                    snakemake.output.benchmark)  # noqa: F821
