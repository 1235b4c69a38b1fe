"""Contracts of the passive stage's tables and plots (no solves: synthetic records)."""
from __future__ import annotations

from sim.studies.checks import verification_table


def _record(ratio=1.13, fl=0.0, ex=62.6, sym=3e-5, converged=True):
    case = lambda f: {"facet_force_N": {"L45l": f / 2, "L45r": f / 2}, "converged": converged}
    return {"compression_L45": {"ratio_idp_over_F_per_A": ratio, "idp_MPa": 0.69, "axial_displacement_mm": 1.48,
                                "converged": True},
            "segment_L45_moments": {"moment_Nm": 7.5, "cases": {"flexion": case(fl), "extension": case(ex)},
                                    "symmetry": {"lateral_bending": {"relative_error_main_axis": sym}}},
            "follower_500N": {"follower_N": 500.0, "idp_MPa": {"L45": 0.34}, "converged": True}}


def test_verification_table_statuses_follow_the_criteria():
    t = verification_table(_record()).set_index("check")
    assert t.loc["IDP/(F/A), isolated L4/5, 1000 N axial", "status"] == "FAIL"     # 1.13 outside 1.2-1.8
    assert t.loc["facet force, L4/5 flexion 7.5 N m", "status"] == "pass"
    assert t.loc["facet force, L4/5 extension 7.5 N m", "status"] == "pass"
    assert t.loc["mirror symmetry, L4/5 lateral bending (relative error, main axis)", "status"] == "pass"
    assert t.loc["IDP L4/5, full model, 500 N follower load", "status"] == "reported"
    t2 = verification_table(_record(ratio=1.5, fl=3.0, ex=0.0, sym=0.2)).set_index("check")
    assert t2.loc["IDP/(F/A), isolated L4/5, 1000 N axial", "status"] == "pass"
    assert (t2.loc[[i for i in t2.index if "facet" in i or "symmetry" in i], "status"] == "FAIL").all()
    t3 = verification_table(_record(converged=False))
    assert "L4/5 flexion 7.5 N m converged" in t3.check.tolist()
    # every row names its source: literature or this model's own verification
    assert t.source.str.contains("Nachemson|this model's verification").all()
