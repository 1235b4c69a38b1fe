"""Snakemake wrapper: obtain and verify the reference input data."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from preprocessing.acquisition import reference_data
from preprocessing.core import fileio  # noqa: E402

log = _logging.setup(snakemake)  # noqa: F821
record = reference_data.obtain(dest=Path(snakemake.output.record).parent, mirror=snakemake.params.mirror,  # noqa: F821
                               manifest=snakemake.input.manifest)  # noqa: F821
log.info("reference data: %(files)d files, %(copied)d copied, %(already_present)d already present, "
         "source %(source)s, %(seconds).2f s", record)
fileio.write_json(snakemake.output.record, record)  # noqa: F821
