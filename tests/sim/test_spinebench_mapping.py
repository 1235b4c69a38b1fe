"""Mapping of SpineBench tests (farghea/SpineBench, CC BY-NC 4.0) to simulations of the passive model:
at least one real test per category mapped to its load case, the reasons for non-applicable rows,
the grouping into shared ramps, and the evaluation of probes on known records."""
from __future__ import annotations

import dataclasses
import math

import pytest

from preprocessing.acquisition.reference_data import vhp_geometry
from preprocessing.passive.passive_model import load_passive_spine
from preprocessing.spinebench.reader import CATEGORIES, DataRow, read_tests
from sim.model.spine import LEVELS, SpineOptions
from sim.solver.newton import SolverOptions
from sim.studies import spinebench as sb


@pytest.fixture(scope="module")
def tests(resources):
    return read_tests(resources / "spinebench", CATEGORIES)


@pytest.fixture(scope="module")
def full_plan(tests):
    return sb.plan(tests)


def _rows(p, test_id):
    return [m for m in p.measurements if m.test_id == test_id]


def test_labels_directions_and_loads():
    assert sb.level_key("L4-L5") == "L45" and sb.level_key("L5-S1") == "L51" and sb.level_key("L4L5") == "L45"
    assert sb.level_key("T12-L1") is None and sb.level_key("L3-L5") is None
    assert sb.vertebra_range("L1", "S1") == LEVELS and sb.vertebra_range("L2", "L5") == ("L23", "L34", "L45")
    assert sb.parse_direction("flexion_extension_total") == ("total", ("flexion", "extension"))
    assert sb.parse_direction("lateral_bending_right") == ("one", ("right_lateral_bending",))
    assert sb.parse_direction("axial_rotation_left+right")[0] == "total"
    assert sb.parse_direction("lateral_bending")[0] == "mean"
    row = DataRow(0, "flexion", "", None, None, None, None, ())
    assert sb.parse_load("4.7 Nm + 400 N axial preload", row) == ({"": 4.7}, "axial", 400.0)
    assert sb.parse_load("8 Nm flexion / 6 Nm extension + 450 N follower", row) == \
        ({"flexion": 8.0, "extension": 6.0}, "follower", 450.0)
    assert sb.parse_load("±7.5 Nm, no preload", row) == ({"": 7.5}, "none", 0.0)
    assert sb.parse_load("8 Nm flexion / 6 Nm extension + 0 N follower (neutral path)", row)[1:] == ("none", 0.0)
    assert sb.parse_load("2 kN compression", row) == ({}, "axial", 2000.0)
    for bad in ("10 deg imposed on T12", "eccentric 0-12 Nm + 75-300 N", "140 kg compression", "up to 7.1 Nm"):
        assert isinstance(sb.parse_load(bad, row), str)


def test_stations_include_every_value_with_bounded_gaps():
    st = sb._stations({1.0, 2.5, 10.0}, 2.5)
    assert st[0] == 0.0 and {1.0, 2.5, 10.0} <= set(st) and st[-1] == 10.0
    assert max(b - a for a, b in zip(st[:-1], st[1:])) <= 2.5 + 1e-12
    assert list(st) == sorted(st)


def test_fsu_rom_test_maps_to_the_isolated_segment_moment_ramp(full_plan):
    """Heuer 2007a: L5 fixed, pure moments 1-10 N m on L4; one ramp per direction answers all magnitudes."""
    rows = _rows(full_plan, "fe_rom_lumbar_fsu.heuer2007a.L4L5_intact")
    assert len(rows) == 20 and all(m.applicable for m in rows)
    m = next(m for m in rows if m.load == "7.5 Nm" and m.probes[0].sim[3] == "flexion")
    (p,) = m.probes
    assert p.sim == (("L45",), "none", 0.0, "flexion") and p.station == 7.5 and (p.component, p.sign) == (0, 1.0)
    ext = next(m for m in rows if m.probes[0].sim[3] == "extension")
    assert ext.probes[0].sign == -1.0
    sim = next(s for s in full_plan.simulations if s.key == (("L45",), "none", 0.0, "flexion"))
    assert {1.0, 2.5, 5.0, 7.5, 10.0} <= set(sim.stations)
    o = sb.segment_options(SpineOptions(), sim)
    assert o.levels == ("L45",) and o.dynamic == ("L4",) and o.follower is False


def test_multi_segment_test_maps_to_the_range_model(full_plan):
    """Cook 2015: L1-S1 specimen, S1 fixed, ±7.5 N m on L1; per-level range = flexion + extension."""
    rows = _rows(full_plan, "fe_rom_lumbar_multi.cook2015.L1S1_intact_pooled")
    assert len(rows) == 10 and all(m.applicable for m in rows)
    m = next(m for m in rows if m.level == "L4-L5" and "flexion" in m.probes[0].sim[3])
    assert [p.sim for p in m.probes] == [(LEVELS, "none", 0.0, "flexion"), (LEVELS, "none", 0.0, "extension")]
    assert all(p.level == "L45" and p.station == 7.5 for p in m.probes) and m.combine == "sum"
    o = sb.segment_options(SpineOptions(), sb.Simulation(LEVELS, "none", 0.0, "flexion", (0.0, 7.5)))
    assert o.dynamic == ("L1", "L2", "L3", "L4", "L5")
    busscher = _rows(full_plan, "fe_rom_lumbar_multi.busscher2009.L2L3_in_L1L4_intact_rom_4Nm")
    assert busscher[0].probes[0].sim[0] == ("L12", "L23", "L34") and busscher[0].probes[0].level == "L23"
    follower = _rows(full_plan, "fe_rom_lumbar_multi.renner2007.L1S1_follower800N_rom")
    tot = next(m for m in follower if m.level.startswith("L1-S1"))
    assert [p.sim for p in tot.probes] == [(LEVELS, "follower", 800.0, "flexion"),
                                           (LEVELS, "follower", 800.0, "extension")]
    assert [p.station for p in tot.probes] == [8.0, 6.0] and tot.probes[0].level == "total"


def test_idp_test_maps_to_a_compression_ramp(full_plan):
    """Brinckmann 1991: L4-L5 axial compression 300 and 1000 N, IDP of the L4/5 nucleus."""
    rows = _rows(full_plan, "fe_idp_invitro.brinckmann1991.L4L5_idp_vs_compression_secondary")
    m = next(m for m in rows if m.load == "1000 N")
    assert m.applicable and m.quantity == "idp"
    assert m.probes[0].sim == (("L45",), "axial", 0.0, None) and m.probes[0].station == 1000.0
    sim = next(s for s in full_plan.simulations if s.key == (("L45",), "axial", 0.0, None))
    assert {0.0, 300.0, 1000.0} <= set(sim.stations)
    inc = _rows(full_plan, "fe_idp_invitro.schultz1979.lumbarFSU_intact_idp_increase")[0]
    assert inc.combine == "diff" and inc.pool == 4                   # L1-L2 ... L4-L5 FSUs pooled
    assert [(p.station, p.sim[1], p.sim[2]) for p in inc.probes[:2]] == [(4.7, "axial", 400.0), (0.0, "axial", 400.0)]


def test_facet_test_maps_to_the_joint_named_by_the_row(full_plan):
    """Sawa 2008: L1-L2 at 7.5 N m; flexion rows give no side (mean of the two joints), axial rotation
    rows name the contralateral (loaded) and ipsilateral joint."""
    rows = _rows(full_plan, "fe_facet.sawa2008.L1L2_intact_facet_force")
    flex = next(m for m in rows if m.probes and m.probes[0].sim[3] == "flexion")
    assert flex.probes[0].sim[:2] == (("L12",), "none") and flex.probes[0].side == "mean"
    sides = {m.probes[0].side for m in rows if m.applicable and m.probes[0].sim[3].endswith("axial_rotation")}
    assert sides == {"max", "min"}
    zhu = _rows(full_plan, "fe_facet.zhu2008.L3L4_intact_facet_force_Tekscan")
    assert {m.probes[0].side for m in zhu} == {"l", "r"}


def test_compression_stiffness_tests_map_to_follower_ramps(full_plan):
    renner = _rows(full_plan, "fe_compression_stiffness.renner2007.L1S1_follower1200N_disc_compression")
    assert len(renner) == 5 and all(m.applicable and m.quantity == "disc_compression" for m in renner)
    assert [(p.sim, p.station, p.what) for p in renner[0].probes] == [((LEVELS, "follower", 0.0, None), 0.0, "height"),
                                                                       ((LEVELS, "follower", 0.0, None), 1200.0,
                                                                        "height")]
    post = _rows(full_plan, "fe_compression_stiffness.patwardhan2003.L1S1_follower_posture")
    assert [m.applicable for m in post] == [True, False, False, False]
    assert post[0].probes[0].level == "total" and post[0].probes[0].station == 1200.0


@pytest.mark.parametrize("test_id,reason", [
    ("fe_rom_lumbar_fsu.cannella2008.ACU_intact_rom", "anterior column unit"),
    ("fe_rom_lumbar_fsu.wilke2025.T12L1_intact", "T12-L1"),
    ("fe_rom_lumbar_fsu.heuer2007a.L4L5_intact_nz", "neutral zone"),
    ("fe_facet.wilson2006.L3L4_injured_facet_force_Tekscan", "not intact"),
    ("fe_idp_invitro.heuer2007b.L4L5_woALL", "not intact"),
    ("fe_rom_lumbar_fsu.kettler2011.L1L5pooled_grade2", "degenerated"),
    ("fe_compression_stiffness.crisco1992.L1S1_intact_postbuckling", "buckling"),
    ("fe_idp_invitro.anderson2016.T4T5_T8T9_intact_follower_idp_abs", "T4-T5"),
])
def test_not_applicable_rows_say_why(full_plan, test_id, reason):
    rows = _rows(full_plan, test_id)
    assert rows and not any(m.applicable for m in rows)
    assert any(reason in m.reason for m in rows)


def test_range_limit_makes_long_specimens_not_applicable(tests):
    p = sb.plan([t for t in tests if t.id == "fe_rom_lumbar_multi.cook2015.L1S1_intact_pooled"], max_range_levels=3)
    assert not any(m.applicable for m in p.measurements) and not p.simulations
    assert "max_range_levels = 3" in p.measurements[0].reason


def test_one_ramp_per_model_preload_and_direction(full_plan):
    keys = [s.key for s in full_plan.simulations]
    assert len(keys) == len(set(keys))
    probed = {p.sim for m in full_plan.measurements for p in m.probes}
    assert probed == set(keys)
    for m in full_plan.measurements:
        for p in m.probes:
            sim = next(s for s in full_plan.simulations if s.key == p.sim)
            assert p.station in sim.stations


def _record(station, rot_total, idp, facet, height, converged=True):
    return {"station": station, "converged": converged, "rotation_rad": {"L45": rot_total, "total": rot_total},
            "idp_Pa": {"L45": idp}, "facet_N": {"L45": facet}, "disc_height_m": {"L45": height}}


def test_evaluate_combines_probes_exactly():
    kf, ke = (("L45",), "none", 0.0, "flexion"), (("L45",), "none", 0.0, "extension")
    results = {kf: [_record(0.0, (0, 0, 0), 1e4, (0, 0), 0.011), _record(7.5, (0.10, 0.01, 0), 3e5, (0, 0), 0.011)],
               ke: [_record(0.0, (0, 0, 0), 1e4, (0, 0), 0.011), _record(7.5, (-0.04, 0, 0), 2e5, (30.0, 10.0), 0.011)]}
    total = sb.Measurement("t", "c", "s", 0, "rotation", "L4-L5", "", "deg", math.pi / 180, (), True,
                           probes=(sb.Probe(kf, 7.5, "rotation", "L45", 0, 1.0),
                                   sb.Probe(ke, 7.5, "rotation", "L45", 0, -1.0)))
    assert sb.evaluate(total, results) == (pytest.approx(0.14), "")
    inc = dataclass_replace(total, quantity="idp_increase", combine="diff",
                            probes=(sb.Probe(kf, 7.5, "idp", "L45"), sb.Probe(kf, 0.0, "idp", "L45")))
    assert sb.evaluate(inc, results)[0] == pytest.approx(2.9e5)
    for side, v in (("l", 30.0), ("r", 10.0), ("mean", 20.0), ("sum", 40.0), ("max", 30.0), ("min", 10.0)):
        f = dataclass_replace(total, probes=(sb.Probe(ke, 7.5, "facet", "L45", side=side),))
        assert sb.evaluate(f, results)[0] == v
    missing = dataclass_replace(total, probes=(sb.Probe(kf, 10.0, "rotation", "L45"),))
    v, problem = sb.evaluate(missing, results)
    assert math.isnan(v) and "stopped before 10" in problem
    results[kf][1]["converged"] = False
    assert "did not converge at 7.5" in sb.evaluate(total, results)[1]


def dataclass_replace(obj, **kw):
    return dataclasses.replace(obj, **kw)


@pytest.mark.slow
def test_tiny_compression_ramp_on_l45(resources, tmp_path):
    """Real simulation: isolated L4/5 under 300 N axial compression raises the IDP, shortens the disc, converges."""
    sim = sb.Simulation(("L45",), "axial", 0.0, None, (0.0, 300.0))
    rec = sb.run_simulation(load_passive_spine(vhp_geometry(resources)), SpineOptions(sdf_cache_dir=str(tmp_path)),
                            SolverOptions(load_steps=1), sim)
    assert [r["station"] for r in rec] == [0.0, 300.0] and all(r["converged"] for r in rec)
    assert rec[1]["idp_Pa"]["L45"] > rec[0]["idp_Pa"]["L45"] + 1e5
    assert rec[1]["disc_height_m"]["L45"] < rec[0]["disc_height_m"]["L45"]
    assert all(f >= 0 for f in rec[1]["facet_N"]["L45"])
