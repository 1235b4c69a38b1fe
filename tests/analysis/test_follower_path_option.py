"""passive.follower_path: the optimised guide table is required and read; lssbase needs none."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from analysis.stages.passive import options_from_config, path_settings
from preprocessing.core.errors import LSSInputError
from sim.model.spine import SpineOptions
from sim.solver.newton import SolverOptions
from sim.studies.follower_path import FOLLOWER_CONFIG_KEYS, path_table

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture()
def cfg():
    return yaml.safe_load((ROOT / "config" / "config.yaml").read_text())["passive"]


def test_optimised_path_needs_and_reads_the_table(cfg, tmp_path):
    assert cfg["follower_path"] == "optimised"          # the default: what in vitro studies do
    with pytest.raises(LSSInputError, match="follower_path"):
        options_from_config(cfg, tmp_path)
    p = tmp_path / "follower_path.csv"
    path_table((("L2", 1.25), ("S1", -0.5))).to_csv(p, index=False)
    so, _ = options_from_config(cfg, tmp_path, p)
    assert dict(so.follower_x_shift_mm) == {"L1": 0.0, "L2": 1.25, "L3": 0.0, "L4": 0.0, "L5": 0.0, "S1": -0.5}
    so2, _ = options_from_config(dict(cfg, follower_path="lssbase"), tmp_path, p)
    assert so2.follower_x_shift_mm == ()
    s = path_settings(cfg)
    assert s.forces_N == tuple(cfg["follower_path_forces_N"]) and s.bound_mm == cfg["follower_path_bound_mm"]


def test_the_follower_rule_passes_every_key_its_stage_reads(cfg):
    """Rule passive_follower_path hands its stage only FOLLOWER_CONFIG_KEYS (so that ROM settings do not rerun
    it): the spine options, the solver options and the path settings must all build from that subset."""
    sub = {k: cfg[k] for k in FOLLOWER_CONFIG_KEYS}
    so, opts = SpineOptions.from_mapping(sub), SolverOptions.from_mapping(sub)     # as run_passive_follower_path
    assert opts.refactor_rule == cfg["refactor_rule"] and so.facet_variant == cfg["facet_variant"]
    assert path_settings(sub).bound_mm == cfg["follower_path_bound_mm"]
