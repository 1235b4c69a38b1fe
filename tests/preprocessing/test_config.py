"""Configuration validation: unknown keys, wrong types and out-of-range values name the key."""
from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from preprocessing.core.configuration import validate_config, validate_section
from preprocessing.core.errors import LSSInputError

ROOT = Path(__file__).resolve().parents[2]
SCHEMAS = ROOT / "workflow" / "schemas"


@pytest.fixture()
def config() -> dict:
    return yaml.safe_load((ROOT / "config" / "config.yaml").read_text())


def test_default_config_is_valid_and_defaults_are_filled(config):
    cfg = validate_config(copy.deepcopy(config), SCHEMAS)
    assert cfg["report"]["output"].endswith(".pdf")
    for section in cfg:
        assert isinstance(cfg[section], dict)


def test_every_section_schema_is_a_valid_schema_and_closed():
    from preprocessing.core.configuration import load_schema

    for path in SCHEMAS.glob("*.schema.yaml"):
        schema = load_schema(path)
        assert schema.get("additionalProperties") is False, f"{path.name} must reject unknown keys"


def test_unknown_top_level_key(config):
    config["pasive"] = {}
    with pytest.raises(LSSInputError, match="unknown key 'pasive'"):
        validate_config(config, SCHEMAS)


def test_unknown_nested_key(config):
    config["report"]["colour"] = "red"
    with pytest.raises(LSSInputError, match=r"unknown key 'report\.colour'"):
        validate_config(config, SCHEMAS)


def test_wrong_type_names_the_key(config):
    config["report"]["title"] = 3
    with pytest.raises(LSSInputError, match=r"key 'report\.title'.*not of type 'string'"):
        validate_config(config, SCHEMAS)


def test_out_of_range_value_names_the_key():
    schema = {"type": "object", "additionalProperties": False,
              "properties": {"moment_Nm": {"type": "number", "minimum": 0, "maximum": 50, "default": 7.5}}}
    assert validate_section({}, schema, "passive") == {"moment_Nm": 7.5}
    with pytest.raises(LSSInputError, match=r"key 'passive\.moment_Nm': 80 is greater than the maximum of 50"):
        validate_section({"moment_Nm": 80}, schema, "passive")


def test_report_output_must_be_pdf(config):
    config["report"]["output"] = "reports/report.html"
    with pytest.raises(LSSInputError, match=r"report\.output"):
        validate_config(config, SCHEMAS)
