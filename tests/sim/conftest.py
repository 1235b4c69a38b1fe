"""Shared fixtures of the sim tests: the passive data set and the L4/5 segment model (built once)."""
from __future__ import annotations

import pytest

from preprocessing.passive.passive_model import load_passive_spine
from sim.model.spine import SpineOptions, build_spine_model


@pytest.fixture(scope="package")
def data(vhp_geometry):
    return load_passive_spine(vhp_geometry)


@pytest.fixture(scope="package")
def sdf_cache(tmp_path_factory):
    return str(tmp_path_factory.mktemp("sdf"))


def segment_options(cache, **kw) -> SpineOptions:
    """L4/5 segment, L4 dynamic, no follower path, 0.5 mm SDF grid (fast to build)."""
    base = dict(levels=("L45",), dynamic=("L4",), follower=False, sdf_spacing_m=0.5e-3, sdf_cache_dir=cache)
    base.update(kw)
    return SpineOptions(**base)


@pytest.fixture(scope="package")
def seg(data, sdf_cache):
    return build_spine_model(data, segment_options(sdf_cache))
