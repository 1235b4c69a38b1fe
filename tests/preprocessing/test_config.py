"""Configuration validation: unknown keys, wrong types and out-of-range values name the key."""
from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from preprocessing.core.configuration import read_config_file, require_directories, validate_config, validate_section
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


# --- one source of defaults: the schemas ----------------------------------------------------------

def _schema_defaults(name: str) -> dict:
    from preprocessing.core.configuration import load_schema

    return validate_section({}, load_schema(SCHEMAS / f"{name}.schema.yaml"), name)


def test_registration_dataclass_defaults_equal_the_schema():
    from dataclasses import fields

    from preprocessing.registration.affine import RegistrationConfig

    schema = _schema_defaults("registration")
    defaults = RegistrationConfig()
    for f in fields(RegistrationConfig):
        if f.name == "models":     # per-bone defaults sit one level down in the schema
            continue
        assert getattr(defaults, f.name) == schema[f.name], f.name
    from preprocessing.core.configuration import load_schema

    models = load_schema(SCHEMAS / "registration.schema.yaml")["properties"]["models"]["properties"]
    assert dict(defaults.models) == {b: m["default"] for b, m in models.items()}
    assert RegistrationConfig.from_mapping(schema) == defaults


def test_stage_options_take_every_default_from_the_schema():
    from analysis.stages.abdominal import StageConfig
    from analysis.stages.muscle_model import FigureOptions
    from preprocessing.muscle_model.completion import CompletionOptions
    from preprocessing.muscle_model.musculotendon import MusculotendonSettings

    mm = _schema_defaults("muscle_model")
    s = MusculotendonSettings.from_mapping({})
    assert (s.specific_tension_N_per_cm2, s.reference_specific_tension_N_per_cm2, s.optimal_sarcomere_length_um,
            s.body_mass_kg) == (mm["specific_tension_N_per_cm2"], mm["reference_specific_tension_N_per_cm2"],
                                mm["optimal_sarcomere_length_um"], mm["body_mass_kg"])
    c = CompletionOptions.from_mapping({})
    assert (c.include_ta, c.ta_pcsa_per_side_cm2, c.ta_fibre_ratio) == (mm["include_ta"], mm["ta_pcsa_per_side_cm2"],
                                                                        mm["ta_fibre_ratio"])
    assert FigureOptions.from_mapping({}).figure_seed == mm["figure_seed"]
    ab = _schema_defaults("abdominal")
    a = StageConfig.from_mapping({})
    assert (a.input, a.seed, a.n_subjects, a.noise_m, a.profile_points) == (
        ab["input"], ab["seed"], ab["n_subjects"], ab["noise_m"], ab["profiles"]["n_points"])
    assert a.processing.n_samples == ab["processing"]["n_samples"]
    # a value set in the config wins, a validated section reads back unchanged
    assert MusculotendonSettings.from_mapping({"specific_tension_N_per_cm2": 46}).specific_tension_N_per_cm2 == 46
    assert StageConfig.from_mapping(ab) == a


def test_test_configuration_is_a_full_valid_config(config):
    """.test/config.yaml (the CI end-to-end run) has every section and key of config/config.yaml."""
    test_cfg = yaml.safe_load((ROOT / ".test" / "config.yaml").read_text())
    assert set(test_cfg) == set(config)
    for section, values in config.items():
        if isinstance(values, dict):
            assert set(values) <= set(test_cfg[section]), section
    if "cases" in test_cfg.get("passive", {}):
        passive_schema = yaml.safe_load((SCHEMAS / "passive.schema.yaml").read_text())
        if "cases" not in passive_schema.get("properties", {}):
            pytest.skip("passive.cases is not in the passive schema of this revision yet")
    validate_config(test_cfg, SCHEMAS)


# --- bad configuration files: NaN, duplicates, syntax, encoding, missing folders ----------------------

@pytest.mark.parametrize("dotted, value", [("passive.moment_Nm", float("nan")), ("passive.follower_N", float("inf")),
                                           ("abdominal.noise_m", float("-inf"))])
def test_non_finite_value_is_rejected_naming_the_key(config, dotted, value):
    section, key = dotted.split(".")
    config[section][key] = value
    with pytest.raises(LSSInputError, match=rf"{dotted} = {value}"):
        validate_config(config, SCHEMAS)


def test_nan_in_a_list_is_rejected(config):
    config["abdominal"]["fit"]["mesh_tolerance"] = float("nan")
    with pytest.raises(LSSInputError, match=r"abdominal\.fit\.mesh_tolerance"):
        validate_config(config, SCHEMAS)


def _config_text() -> str:
    return (ROOT / "config" / "config.yaml").read_text()


def test_duplicate_section_names_both_lines(tmp_path):
    text = _config_text() + "\npassive:\n  moment_Nm: 5.0\n"
    f = tmp_path / "config.yaml"
    f.write_text(text)
    first = next(i for i, ln in enumerate(text.splitlines(), 1) if ln.startswith("passive:"))
    last = len(text.splitlines()) - 1
    with pytest.raises(LSSInputError) as err:
        read_config_file(f)
    msg = str(err.value)
    assert "'passive' given twice" in msg and f"first on line {first}" in msg and f"line {last}" in msg


def test_duplicate_nested_key_is_rejected(tmp_path):
    f = tmp_path / "config.yaml"
    f.write_text("passive:\n  moment_Nm: 7.5\n  moment_Nm: 5.0\n")
    with pytest.raises(LSSInputError, match=r"'moment_Nm' given twice \(first on line 2\)"):
        read_config_file(f)


def test_yaml_syntax_error_names_the_line(tmp_path):
    f = tmp_path / "config.yaml"
    f.write_text("passive:\n  moment_Nm: 7.5\n  follower_N: [500\nreport:\n  title: x\n")
    with pytest.raises(LSSInputError, match=r"config\.yaml.*line [45]"):
        read_config_file(f)


def test_bom_and_crlf_are_accepted_with_identical_content(tmp_path):
    f = tmp_path / "config.yaml"
    f.write_bytes(b"\xef\xbb\xbf" + _config_text().replace("\n", "\r\n").encode())
    assert read_config_file(f) == yaml.safe_load(_config_text())


@pytest.mark.parametrize("payload, problem", [(b"\xff\xfe\x00p\x00a", "not UTF-8"), (b"- a\n- b\n", "top level is a list")])
def test_not_utf8_or_not_a_mapping(tmp_path, payload, problem):
    f = tmp_path / "config.yaml"
    f.write_bytes(payload)
    with pytest.raises(LSSInputError, match=problem):
        read_config_file(f)


def test_validate_config_rereads_its_files_strictly(config, tmp_path):
    f = tmp_path / "config.yaml"
    f.write_text("report:\n  title: a\nreport:\n  title: b\n")
    with pytest.raises(LSSInputError, match="'report' given twice"):
        validate_config(config, SCHEMAS, files=(f,))


def test_missing_folders_named_by_the_config_are_errors(config, tmp_path):
    config["registration"]["landmark_dir"] = "data/no_such_folder"
    with pytest.raises(LSSInputError, match=r"registration\.landmark_dir.*no_such_folder"):
        require_directories(config, ("reference_data.mirror", "registration.landmark_dir"), ROOT)
    config["registration"]["landmark_dir"] = "data/landmarks"
    config["reference_data"]["mirror"] = str(tmp_path / "absent")
    with pytest.raises(LSSInputError, match=r"reference_data\.mirror"):
        require_directories(config, ("reference_data.mirror", "registration.landmark_dir"), ROOT)
    config["reference_data"]["mirror"] = None
    require_directories(config, ("reference_data.mirror", "registration.landmark_dir"), ROOT)  # both fine
