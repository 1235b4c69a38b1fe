"""Snakemake wrapper: the active model, its summary and a forward run with constant excitations."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.active import run_active_model  # noqa: E402

_logging.setup(snakemake)  # noqa: F821
inp = snakemake.input  # noqa: F821
run_active_model(inp.record, inp.grids, dict(inp), inp.ap_fit or None, dict(snakemake.params.cfg),  # noqa: F821
                 dict(snakemake.params.passive), dict(snakemake.params.muscle_model),  # noqa: F821
                 dict(snakemake.output))  # noqa: F821
