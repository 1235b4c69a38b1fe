"""Snakemake wrapper: IDP / facet-force / symmetry checks of the passive model (idp_checks.json)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.passive import run_passive_idp_checks  # noqa: E402

log = _logging.setup(snakemake)  # noqa: F821
run_passive_idp_checks(snakemake.input.record, snakemake.input.grids, dict(snakemake.params.cfg),  # noqa: F821
                 snakemake.output.checks, snakemake.output.verification,  # noqa: F821
                 (list(snakemake.input.follower_path) or [None])[0])  # noqa: F821
