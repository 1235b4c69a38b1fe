"""Validation of the workflow configuration against JSON schemas, with defaults filled in.

``config/config.yaml`` is checked when the workflow starts: the top level against
``workflow/schemas/config.schema.yaml`` and each section against ``<section>.schema.yaml`` when that
file exists. Unknown keys, wrong types and out-of-range values raise :class:`LSSInputError` naming the
dotted key (e.g. ``passive.moment_Nm``) and what was expected.
"""
from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any, Mapping

import yaml
from jsonschema import Draft202012Validator, validators

from preprocessing.core.errors import LSSInputError


def _with_defaults(cls):
    validate_props = cls.VALIDATORS["properties"]

    def set_defaults(validator, properties, instance, schema):
        if isinstance(instance, dict):
            for key, sub in properties.items():
                if isinstance(sub, dict) and "default" in sub and key not in instance:
                    instance[key] = copy.deepcopy(sub["default"])
        yield from validate_props(validator, properties, instance, schema)

    return validators.extend(cls, {"properties": set_defaults})


_DefaultingValidator = _with_defaults(Draft202012Validator)

#: the workflow's schemas: the one source of every configuration default
SCHEMA_DIR = Path(__file__).resolve().parents[2] / "workflow" / "schemas"


def load_schema(path: str | Path) -> dict:
    path = Path(path)
    try:
        schema = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise LSSInputError(path, f"cannot read schema: {exc}") from None
    Draft202012Validator.check_schema(schema)
    return schema


def _describe(error, prefix: str) -> str:
    parts = [str(p) for p in error.absolute_path]
    if error.validator == "additionalProperties":
        # the offending key is not in the path: name it from the instance
        allowed = set(error.schema.get("properties", {}))
        extra = sorted(k for k in error.instance if k not in allowed) if isinstance(error.instance, dict) else []
        key = ".".join([prefix, *parts, *(extra[:1])]).strip(".")
        return f"unknown key '{key}' (allowed: {', '.join(sorted(allowed)) or 'none'})"
    key = ".".join([prefix, *parts]).strip(".") or "<top level>"
    return f"key '{key}': {error.message}"


def validate_section(instance: Any, schema: Mapping, name: str, source: str | Path = "config/config.yaml") -> Any:
    """Validate ``instance`` in place (defaults filled) and return it; raise on the first errors."""
    errors = sorted(_DefaultingValidator(schema).iter_errors(instance), key=lambda e: list(e.absolute_path))
    if errors:
        msgs = "; ".join(_describe(e, name) for e in errors[:5])
        raise LSSInputError(source, msgs, expected="values allowed by workflow/schemas/"
                            f"{name + '.schema.yaml' if name else 'config.schema.yaml'}")
    return instance


def validate_config(cfg: dict, schema_dir: str | Path, source: str | Path = "config/config.yaml") -> dict:
    """Validate the whole configuration (in place, defaults filled) and return it."""
    schema_dir = Path(schema_dir)
    validate_section(cfg, load_schema(schema_dir / "config.schema.yaml"), "", source)
    for section in sorted(cfg):
        schema_path = schema_dir / f"{section}.schema.yaml"
        if schema_path.is_file():
            if cfg[section] is None:
                cfg[section] = {}
            validate_section(cfg[section], load_schema(schema_path), section, source)
    return cfg


def validated_section(name: str, cfg: Mapping | None, schema_dir: str | Path = SCHEMA_DIR) -> dict:
    """A plain copy of the config section ``name`` validated against ``<name>.schema.yaml``, schema
    defaults filled in. Idempotent: a section the workflow already validated comes back unchanged, so
    stage options built from it (``X.from_mapping``) read every value from the config or the schema."""
    raw = json.loads(json.dumps(dict(cfg or {})))
    return validate_section(raw, load_schema(Path(schema_dir) / f"{name}.schema.yaml"), name)
