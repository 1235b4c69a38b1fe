"""Snakemake wrapper: render the imported skeletons in the three views of the paper's Figure 1."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))  # noqa: F821
import _logging  # noqa: E402

from analysis.figures.skeleton_views import reference_surfaces, target_surfaces, write_skeleton_views  # noqa: E402
from preprocessing.passive.passive_model import load_passive_spine  # noqa: E402
from preprocessing.acquisition.reference_data import christophy_geometry, vhp_geometry  # noqa: E402

log = _logging.setup(snakemake)  # noqa: F821
root = Path(snakemake.input.record).parent  # noqa: F821
passive = load_passive_spine(vhp_geometry(root))
out = write_skeleton_views(snakemake.output.png, target_surfaces(passive),  # noqa: F821
                           reference_surfaces(christophy_geometry(root)))
log.info("wrote %s", out)
