"""Schema of the `abdominal:` config section and the stage configuration object."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from preprocessing.core.configuration import load_schema, validate_section
from preprocessing.core.errors import LSSInputError
from analysis.stages.abdominal import StageConfig

ROOT = Path(__file__).resolve().parents[2]
SCHEMA = ROOT / "workflow" / "schemas" / "abdominal.schema.yaml"


def test_defaults_filled():
    c = validate_section({}, load_schema(SCHEMA), "abdominal")
    assert c["input"] == "synthetic" and c["n_subjects"] == 4 and c["noise_m"] == 0.001
    assert c["fit"]["mesh_expansion"] == 2.0 and c["fit"]["mesh_contraction"] == 0.5
    assert c["fit"]["max_iterations_per_variable"] == 100 and c["fit"]["max_evaluations_per_variable"] == 2000
    assert c["fit"]["complete_poll"] is False
    cfg = StageConfig.from_mapping({})
    assert cfg.synthetic and cfg.cohort == "synthetic" and cfg.geometry().sagittal_sense == 1
    assert cfg.fit.options_for(10).max_function_evaluations == 20000


def test_config_yaml_section_valid():
    cfg = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    c = StageConfig.from_mapping(cfg.get("abdominal") or {})
    assert c.n_subjects >= 1


@pytest.mark.parametrize("bad, key", [({"seeds": 1}, "abdominal.seeds"), ({"noise_m": -1}, "abdominal.noise_m"),
                                      ({"sagittal_sense": "up"}, "abdominal.sagittal_sense"),
                                      ({"fit": {"mesh_contraction": 1.5}}, "abdominal.fit.mesh_contraction"),
                                      ({"dtw": {"band": 0}}, "abdominal.dtw.band")])
def test_bad_values_named(bad, key):
    with pytest.raises(LSSInputError, match=key.replace(".", r"\.")):
        StageConfig.from_mapping(bad)


def test_measured_input_label():
    c = StageConfig.from_mapping({"input": "data/mocap"})
    assert not c.synthetic and c.cohort == "measured"


def test_synthetic_files_never_labelled_measured(tmp_path):
    from preprocessing.mocap import synthetic
    from analysis.stages.abdominal import run_abdominal_reference_curves

    synthetic.generate_cohort(tmp_path / "c", seed=1, n_subjects=1)
    with pytest.raises(LSSInputError, match="SYNTHETIC"):
        run_abdominal_reference_curves(tmp_path / "c", tmp_path / "s.csv", tmp_path / "r.csv", tmp_path / "p.json",
                      StageConfig.from_mapping({"input": str(tmp_path / "c")}))
    assert not (tmp_path / "r.csv").exists()


def test_measured_folder_runs_and_is_labelled_measured(tmp_path):
    """A folder of non-synthetic recordings (here: synthetic data re-written with the measured flag) goes
    through the reader and the reference step with the 'measured' label."""
    import csv

    from preprocessing.mocap import c3d_io

    from preprocessing.mocap import synthetic
    from analysis.stages.abdominal import run_abdominal_reference_curves

    src, dst = tmp_path / "src", tmp_path / "dst"
    synthetic.generate_cohort(src, seed=3, n_subjects=2)
    dst.mkdir()
    subs = c3d_io.read_sidecar(src / "subjects.csv")
    c3d_io.write_sidecar(dst / "subjects.csv", [c3d_io.Subject(s.subject, s.age_years, s.height_m, s.mass_kg, False)
                                                for s in subs])
    for f in src.glob("*.c3d"):
        r = c3d_io.read_c3d(f)
        c3d_io.write_c3d(dst / f.name, r.positions, r.labels, r.rate_hz, subject=r.subject, movement=r.movement,
                         synthetic=False)
    cfg = StageConfig.from_mapping({"input": str(dst)})
    run_abdominal_reference_curves(dst, tmp_path / "s.csv", tmp_path / "r.csv", tmp_path / "p.json", cfg)
    with open(tmp_path / "r.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["cohort"] for r in rows} == {"measured"}
    assert {r["direction"] for r in rows} == {"flexion", "extension", "lateral_bending", "axial_rotation"}
