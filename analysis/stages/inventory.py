"""Stage functions of the input inventory (``workflow/rules/inventory.smk``, ``figures.smk``).

``run_inventory``       -> counts of every imported input (JSON + Markdown)
``run_skeleton_views``  -> Figure-1 views of the imported target and reference skeletons
"""
from __future__ import annotations

import logging
from pathlib import Path

from analysis.figures.skeleton_views import reference_surfaces, target_surfaces, write_skeleton_views
from preprocessing.acquisition.inventory import build_inventory, write_inventory
from preprocessing.acquisition.reference_data import christophy_geometry, verify_record, vhp_geometry
from preprocessing.muscles.reference_skeleton import load_reference_bodies
from preprocessing.passive.passive_model import load_passive_spine

log = logging.getLogger(__name__)


def run_inventory(record: str | Path, reference_bodies_csv: str | Path, json_path: str | Path,
                  md_path: str | Path) -> dict:
    """Inventory of the reference data beside ``record`` (``resources/reference_data.json``, verified first);
    ``reference_bodies_csv``: the reference body table (side correction of the muscle file)."""
    verify_record(record)
    root = Path(record).parent
    inv = build_inventory(vhp_geometry(root), christophy_geometry(root),
                          reference_bodies=load_reference_bodies(reference_bodies_csv))
    write_inventory(inv, json_path, md_path)
    log.info("inventory: %s", ", ".join(f"{k}={v}" for k, v in inv["totals"].items()))
    return inv


def run_skeleton_views(record: str | Path, reference_bodies_csv: str | Path, png: str | Path) -> Path:
    """The target skeleton with its FE discs and the reference skeleton in the views of Figure 1."""
    verify_record(record)
    root = Path(record).parent
    passive = load_passive_spine(vhp_geometry(root))
    out = write_skeleton_views(png, target_surfaces(passive),
                               reference_surfaces(christophy_geometry(root), load_reference_bodies(reference_bodies_csv)))
    log.info("wrote %s", out)
    return out
