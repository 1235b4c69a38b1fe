"""Shared fixtures. ``resources`` obtains the real reference data exactly as the pipeline does."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from preprocessing.acquisition import reference_data

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def resources() -> Path:
    """The verified reference data under ``resources/`` (mirror from LSS_REFERENCE_MIRROR, or download)."""
    dest = Path(os.environ.get("LSS_RESOURCES", ROOT / "resources"))
    reference_data.obtain(dest=dest, progress=False)
    return dest


@pytest.fixture(scope="session")
def vhp_geometry(resources: Path) -> Path:
    return reference_data.vhp_geometry(resources)


@pytest.fixture(scope="session")
def christophy_geometry(resources: Path) -> Path:
    return reference_data.christophy_geometry(resources)
