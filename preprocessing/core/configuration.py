"""Validation of the workflow configuration against JSON schemas, with defaults filled in.

``config/config.yaml`` is checked when the workflow starts: the top level against
``workflow/schemas/config.schema.yaml`` and each section against ``<section>.schema.yaml`` when that
file exists. Unknown keys, wrong types, out-of-range and non-finite values (NaN, inf pass JSON-schema
range checks, so they are rejected separately) raise :class:`LSSInputError` naming the dotted key (e.g.
``passive.moment_Nm``) and what was expected. The configuration files themselves are re-read strictly
(:func:`read_config_file`): a YAML syntax error names its line, and a key or section given twice in one
mapping (which YAML loaders silently resolve to the last one) is an error naming both lines.
"""
from __future__ import annotations

import copy
import json
import math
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


class _StrictLoader(yaml.SafeLoader):
    """Safe YAML loader that refuses a key given twice in one mapping."""


def _mapping_without_duplicates(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen: dict = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            first = seen.get(key)
        except TypeError:
            continue  # unhashable key: let the constructor report it
        if first is not None:
            raise yaml.constructor.ConstructorError(
                None, None, f"key {key!r} given twice (first on line {first + 1})", key_node.start_mark)
        seen[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping_without_duplicates)


def read_config_file(path: str | Path) -> dict:
    """Read a YAML configuration file strictly: UTF-8 (a BOM is accepted), no duplicate keys or
    sections, a mapping at the top level. Errors name the file and the line."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except OSError as exc:
        raise LSSInputError(path, f"cannot read configuration: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise LSSInputError(path, f"not UTF-8 text (byte {exc.start})", expected="a UTF-8 YAML file") from None
    try:
        data = yaml.load(text, Loader=_StrictLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc)
        raise LSSInputError(path, f"invalid YAML: {problem}",
                            line=(mark.line + 1) if mark is not None else None) from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise LSSInputError(path, f"top level is a {type(data).__name__}", expected="a mapping of sections")
    return data


def _non_finite(obj: Any, prefix: str = "") -> list[str]:
    """Dotted keys of every NaN or infinite number in a nested mapping/list."""
    bad = []
    if isinstance(obj, Mapping):
        for k, v in obj.items():
            bad += _non_finite(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            bad += _non_finite(v, f"{prefix}[{i}]")
    elif isinstance(obj, float) and not math.isfinite(obj):
        bad.append(f"{prefix} = {obj}")
    return bad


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
    bad = _non_finite(instance, name)
    if bad:
        raise LSSInputError(source, "non-finite value(s): " + "; ".join(bad[:5]), expected="finite numbers")
    errors = sorted(_DefaultingValidator(schema).iter_errors(instance), key=lambda e: list(e.absolute_path))
    if errors:
        msgs = "; ".join(_describe(e, name) for e in errors[:5])
        raise LSSInputError(source, msgs, expected="values allowed by workflow/schemas/"
                            f"{name + '.schema.yaml' if name else 'config.schema.yaml'}")
    return instance


def validate_config(cfg: dict, schema_dir: str | Path, source: str | Path = "config/config.yaml",
                    files: tuple[str | Path, ...] = ()) -> dict:
    """Validate the whole configuration (in place, defaults filled) and return it. ``files`` are the
    configuration files it was read from: each is re-read strictly first (syntax, duplicate keys)."""
    for f in files:
        read_config_file(f)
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


def require_directories(cfg: Mapping, keys: tuple[str, ...], root: str | Path,
                        source: str | Path = "config/config.yaml") -> None:
    """Every dotted key in ``keys`` whose value is not null must name an existing folder (relative paths
    from ``root``); a misspelt folder is an error, not silently an empty one."""
    for dotted in keys:
        node: Any = cfg
        for part in dotted.split("."):
            node = node.get(part) if isinstance(node, Mapping) else None
        if node is None:
            continue
        p = Path(node)
        p = p if p.is_absolute() else Path(root) / p
        if not p.is_dir():
            raise LSSInputError(source, f"key '{dotted}': folder {p} does not exist", expected="an existing folder")
