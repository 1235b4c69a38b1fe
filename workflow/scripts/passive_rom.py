"""Snakemake wrapper: ROM of the passive L1-S1 model (rom.csv, plots, summary, VTU, optional comparison)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.passive import run_passive_rom  # noqa: E402

log = _logging.setup(snakemake)  # noqa: F821
out = snakemake.output  # noqa: F821
reference = list(snakemake.input.reference_table)  # noqa: F821  (empty without data/passive_rom_reference.csv)
run_passive_rom(snakemake.input.record, snakemake.input.grids, dict(snakemake.params.cfg),  # noqa: F821
                {"rom": out.rom, "curves": out.curves, "levels": out.levels, "summary": out.summary, "vtu": out.vtu},
                reference[0] if reference else None, out.comparison[0] if reference else None,
                (list(snakemake.input.follower_path) or [None])[0])  # noqa: F821
