"""Snakemake wrapper: fit the ten AP coefficients p_i (five pattern searches), recovery table, figures."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.abdominal import StageConfig, run_abdominal_fit  # noqa: E402

_logging.setup(snakemake)  # noqa: F821
inp, out = snakemake.input, snakemake.output  # noqa: F821
run_abdominal_fit(inp.reference, inp.subject_curves, inp.polynomials, inp.manifest[0] if len(inp.manifest) else None,
                  {"coefficients": out.coefficients, "recovery": out.recovery, "profiles_png": out.profiles,
                   "figures": dict(zip(snakemake.params.directions, out.figures))},  # noqa: F821
                  StageConfig.from_mapping(snakemake.params.cfg))  # noqa: F821
