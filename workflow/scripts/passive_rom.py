"""Snakemake wrapper: ROM of the passive L1-S1 model (rom.csv, plots, summary, VTU, optional comparison)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.stages.passive import run_rom_stage  # noqa: E402

log = _logging.setup(snakemake)  # noqa: F821
out = snakemake.output  # noqa: F821
run_rom_stage(snakemake.input.record, snakemake.input.grids, dict(snakemake.params.cfg),  # noqa: F821
              {"rom": out.rom, "curves": out.curves, "levels": out.levels, "summary": out.summary, "vtu": out.vtu},
              snakemake.params.reference_table, snakemake.params.comparison)  # noqa: F821
