"""Shared fixtures. ``resources`` obtains the real reference data exactly as the pipeline does;
``data_dir`` is the project's data tables folder (``data/``), passed to the readers explicitly."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from preprocessing.acquisition import reference_data

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The project data tables (``data/``): manifest, reference bodies, auxiliary bodies, TA, masses, ..."""
    return ROOT / "data"


@pytest.fixture(scope="session")
def resources(data_dir: Path) -> Path:
    """The verified reference data under ``resources/`` (mirror from LSS_REFERENCE_MIRROR, or download)."""
    dest = Path(os.environ.get("LSS_RESOURCES", ROOT / "resources"))
    reference_data.obtain(dest=dest, manifest=data_dir / "reference_manifest.csv", progress=False)
    return dest


@pytest.fixture(scope="session")
def vhp_geometry(resources: Path) -> Path:
    return reference_data.vhp_geometry(resources)


@pytest.fixture(scope="session")
def christophy_geometry(resources: Path) -> Path:
    return reference_data.christophy_geometry(resources)


@pytest.fixture(scope="session")
def auxiliary_bodies(data_dir: Path):
    """Table 1 auxiliary bodies read from ``data/auxiliary_bodies.csv``."""
    from preprocessing.muscle_model.auxiliary_bodies import load_auxiliary_bodies
    return load_auxiliary_bodies(data_dir / "auxiliary_bodies.csv")


@pytest.fixture(scope="session")
def reference_skeleton(data_dir: Path):
    """The reference body table ``data/christophy_reference_bodies.csv``."""
    from preprocessing.muscles.reference_skeleton import load_reference_bodies
    return load_reference_bodies(data_dir / "christophy_reference_bodies.csv")


@pytest.fixture(scope="session")
def ta_parameters(data_dir: Path):
    """The transversus abdominis table ``data/transversus_abdominis.csv``."""
    from preprocessing.muscle_model.transversus import load_ta_parameters
    return load_ta_parameters(data_dir / "transversus_abdominis.csv")
