"""The passive config schema is the one source of defaults: SolverOptions / SpineOptions built from
a validated (defaults-filled) empty section equal the dataclass defaults, field by field."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from preprocessing.core.configuration import load_schema, validate_section
from sim.model.spine import SPINE_CONFIG_KEYS, SpineOptions
from sim.solver.newton import CONFIG_KEYS, SolverOptions
from sim.studies.rom import default_cases

SCHEMA = Path(__file__).resolve().parents[2] / "workflow" / "schemas" / "passive.schema.yaml"


@pytest.fixture(scope="module")
def schema():
    return load_schema(SCHEMA)


@pytest.mark.parametrize("cls,keys", [(SolverOptions, CONFIG_KEYS), (SpineOptions, SPINE_CONFIG_KEYS)])
def test_dataclass_defaults_equal_the_schema_defaults(schema, cls, keys):
    props = schema["properties"]
    defaults = {f.name: f.default for f in dataclasses.fields(cls)}
    for k in keys:
        assert k in props and "default" in props[k], k
        assert defaults[k] == props[k]["default"], (k, defaults[k], props[k]["default"])
    assert cls.from_mapping(validate_section({}, schema, "passive")) == cls()


def test_from_mapping_takes_the_configured_values_without_fallbacks(schema):
    cfg = validate_section({"load_steps": 1, "tol_force_N": 1e-4, "facet_variant": "v1_legacy"}, schema, "passive")
    assert SolverOptions.from_mapping(cfg).load_steps == 1 and SolverOptions.from_mapping(cfg).tol_force_N == 1e-4
    assert SpineOptions.from_mapping(cfg).facet_variant == "v1_legacy"
    with pytest.raises(KeyError):
        SolverOptions.from_mapping({"load_steps": 1})          # an unvalidated section is an error, not a default


def test_case_names_in_the_schema_are_the_rom_cases(schema):
    names = [c.name for c in default_cases()]
    assert schema["properties"]["cases"]["default"] == names
    assert schema["properties"]["cases"]["items"]["enum"] == names
