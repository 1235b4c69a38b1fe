"""Outputs of the calibration stages from synthetic run summaries: the tables, the selection files (keys, the
selected value, gaps listed) and the figures; ``auto`` read back from the written selection."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import pytest

from analysis.stages.calibration import write_k_outputs, write_rhythm_outputs
from preprocessing.core.errors import LSSInputError
from sim.control.rhythms import read_rhythms
from sim.studies.calibration import calibrated_choice

ROOT = Path(__file__).resolve().parents[2]
K_CFG = {"tracking_limit_deg": 1.0, "saturation": 0.999, "idp_tie_tolerance_MPa": 0.0, "rhythm": "R5",
         "tests": [{"name": "extension", "thorax_deg": -10.0, "force_N": 700.0},
                   {"name": "flexion", "thorax_deg": 10.0, "force_N": 870.0}]}


def _k_summary(K, test, passes, idp, da):
    return {"K_N_per_cm2": K, "test": test, "status": "completed", "passes": passes, "idp_L45_MPa": idp,
            "delta_alpha_max_deg": da, "saturated": not passes, "moment_held_Nm": 200.0}


def _steps(K, test):
    return [{"K_N_per_cm2": K, "test": test, "time_s": 0.01 * k, "phase": "load", "load_N": 10.0 * k,
             "moment_L5S1_Nm": 3.0 * k, "thorax_target_deg": 10.0, "delta_alpha_deg": 0.01 * k, "on_ramp": True,
             "excitation_max": 0.2, "idp_L45_MPa": 0.5, "iterations": 3, "h_s": 0.01, "step_s": 1.0}
            for k in range(20)]


def test_k_outputs_and_selection_file(tmp_path):
    out = {k: tmp_path / n for k, n in (("table", "calibration_k.csv"), ("runs", "k_runs.csv"), ("steps", "k_steps.csv"),
                                         ("iap", "k_iap.csv"), ("selection", "k_selection.json"),
                                         ("figure", "k_tracking.png"))}
    summ = [_k_summary(46, "extension", False, None, 2.0), _k_summary(46, "flexion", False, 1.2, 1.5),
            _k_summary(73, "extension", True, None, 0.6), _k_summary(73, "flexion", True, 0.95, 0.8),
            _k_summary(100, "extension", True, None, 0.3), _k_summary(100, "flexion", True, 0.9, 0.4)]
    steps = [s for K in (46, 73, 100) for t in ("extension", "flexion") for s in _steps(K, t)]
    iap_rows = [{"K_N_per_cm2": 100, "include_ta": True, "excitation": a, "iap_mmHg": 4 + 300 * a,
                 "uncapped_iap_mmHg": 4 + 300 * a, "F_AP_N": 1000 * a, "capped": False} for a in (0.0, 0.5)]
    iap_sel = [{"K_N_per_cm2": 100, "include_ta": True, "groups": ["EO", "IO", "TA"], "excitation_at_max_iap": 0.65}]
    doc = write_k_outputs(summ, steps, iap_rows, iap_sel, K_CFG, out,
                          {"force_point_m": [0.0, 0.0, 0.4], "force_direction": [1.0, 0.0, 0.0]})
    assert doc["selected"] == 73.0 and doc["qualified"]          # 73 and 100 qualify; 100 has no next value
    on_disk = json.loads(out["selection"].read_text())
    assert {"selected", "reason", "candidates", "qualified", "rule"} <= set(on_disk)
    assert [c["K_N_per_cm2"] for c in on_disk["candidates"]] == [46.0, 73.0, 100.0]
    assert on_disk["iap_max_activation"][0]["excitation_at_max_iap"] == 0.65
    assert len(pd.read_csv(out["runs"])) == 6 and len(pd.read_csv(out["steps"])) == 120
    assert len(pd.read_csv(out["iap"])) == 2 and out["figure"].stat().st_size > 1000
    # one row per K, the selected one marked (the report reads `selected` and the specific_tension column)
    t = pd.read_csv(out["table"])
    assert t["specific_tension_N_per_cm2"].tolist() == [46.0, 73.0, 100.0]
    assert t["selected"].tolist() == [False, True, False] and t["qualifies"].tolist() == [False, True, True]
    assert t.loc[1, "flexion_delta_alpha_max_deg"] == 0.8 and t.loc[2, "iap_max_excitation_TA"] == 0.65
    assert t.loc[1, "idp_difference_to_next_MPa"] == pytest.approx(0.05)
    assert calibrated_choice("auto", out["selection"]) == 73.0


def _r_summary(name, tilt, dev, change):
    s = {"rhythm": name, "tilt_deg": tilt, "status": "completed", "reason": "", "idp_L45_change_MPa": change,
         "rms_deviation_pct": dev}
    for lv in ("L23", "L34", "L45", "L51"):
        s.update({f"target_{lv}_deg": 0.2 * tilt, f"ivr_{lv}_deg": 0.2 * tilt + dev * abs(tilt) / 100,
                  f"deviation_{lv}_pct": dev})
    return s


def test_rhythm_outputs_list_the_gaps_and_select(tmp_path):
    entries = read_rhythms(ROOT / "data" / "rhythms.csv")
    out = {k: tmp_path / n for k, n in (("table", "calibration_rhythm.csv"), ("runs", "rhythm_runs.csv"),
                                         ("selection", "rhythm_selection.json"), ("figure", "rhythm.png"))}
    tilts = [-10.0, 15.0, 30.0]
    back = [math.degrees(math.radians(a)) for a in tilts]          # a run's tilt, as the stage records it
    summ = [_r_summary("R1", a, 5.0, c) for a, c in zip(back, (0.01, 0.2, 0.4))] + \
           [_r_summary("R5", a, 2.0, c) for a, c in zip(back, (0.01, 0.2, 0.4))]
    names = ["R1", "R2", "R5"]
    gaps = {"R2": entries["R2"].source}
    doc = write_rhythm_outputs(summ, names, gaps, entries, tilts, 73.0, {"rms_tie_tolerance_pct": 0.0}, out)
    assert doc["selected"] == "R5" and doc["qualified"] and doc["specific_tension_N_per_cm2"] == 73.0
    assert doc["gaps"] == [{"rhythm": "R2", "source": entries["R2"].source}]
    assert [c["status"] for c in doc["candidates"]] == ["completed", "gap", "completed"]
    assert doc["shares_pct"]["R5"] == [23.4, 29.3, 25.9, 16.0, 5.4]
    assert doc["percent"] == {"L12": 23.4, "L23": 29.3, "L34": 25.9, "L45": 16.0, "L51": 5.4}
    t = pd.read_csv(out["table"])
    assert t["rhythm"].tolist() == names and t["selected"].tolist() == [False, False, True]
    assert t.loc[t["status"] == "gap", "rhythm"].item() == "R2" and "not sourced" in t.loc[1, "source"]
    assert math.isclose(t.loc[t["rhythm"] == "R5", "share_L12_pct"].iloc[0], 23.4)
    assert t.loc[2, "idp_L45_change_+30deg_MPa"] == 0.4 and bool(t.loc[2, "agrees_wilke_2001"])
    change = [c for c in t.columns if c.startswith("idp_L45_change_")]
    assert change == ["idp_L45_change_-10deg_MPa", "idp_L45_change_+15deg_MPa", "idp_L45_change_+30deg_MPa"]
    assert list(t.columns[-2:]) == ["note", "source"]
    assert not any(c.startswith("specific_tension") for c in t.columns)    # the report reads K only from the K table
    assert len(pd.read_csv(out["runs"])) == 6
    assert out["figure"].stat().st_size > 1000
    assert calibrated_choice("auto", out["selection"]) == "R5"
    with pytest.raises(LSSInputError, match="file not found"):
        calibrated_choice("auto", tmp_path / "none.json")
