"""Snakemake wrapper: QA figures (Figure 1 views, per-group summary) and wrap-contact table."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.muscle_model import FigureOptions, run_muscle_figures  # noqa: E402

_logging.setup(snakemake)  # noqa: F821
inp = snakemake.input  # noqa: F821
run_muscle_figures(inp.table, inp.record, inp.thorax_mesh, inp.auxiliary, dict(snakemake.output),  # noqa: F821
                   FigureOptions.from_mapping(snakemake.params.cfg))  # noqa: F821
