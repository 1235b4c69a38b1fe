"""Shared fixtures of the sim tests: the passive data set and the L4/5 segment model (built once)."""
from __future__ import annotations

import pytest

from preprocessing.passive.passive_model import load_passive_spine
from _helpers import segment_options  # tests/sim helper module
from sim.model.spine import build_spine_model


@pytest.fixture(scope="package")
def data(vhp_geometry):
    return load_passive_spine(vhp_geometry)


@pytest.fixture(scope="package")
def sdf_cache(tmp_path_factory):
    return str(tmp_path_factory.mktemp("sdf"))




@pytest.fixture(scope="package")
def seg(data, sdf_cache):
    return build_spine_model(data, segment_options(sdf_cache))
