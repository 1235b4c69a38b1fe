"""IDP definitions and facet forces per joint of sim.model.outputs."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from sim.model.outputs import central_np_element, facet_force_sum, idp_variants
from sim.solver import newton as solver
from sim.studies.rom import COLUMNS, RomCase, run_case


def test_idp_definitions_agree_on_a_uniform_pressure_field(seg):
    blk = seg.block("disc L45")
    ne = blk.solid.n_elements
    P, K = 0.6e6, 1.8e8
    ng = blk.solid.wdetJ0.shape[1]
    ev = SimpleNamespace(solid=SimpleNamespace(pressure=np.full(ne, -P), J_bar=np.full(ne, 1.0 - P / K),
                                               sigma_m_gp=np.full((ne, ng), -P)))
    v = idp_variants(seg, blk, ev)
    for k in ("node_mean", "all_elements", "volume_mean", "central"):
        assert v[k] == pytest.approx(P, rel=1e-12), k
    assert v["np_volume_change"] == pytest.approx(-P / K, rel=1e-9)
    # a field that is not uniform separates them (the volume mean weights by volume, the node mean by nodes)
    rng = np.random.default_rng(0)
    p = -P * (1.0 + 0.5 * rng.random(ne))
    ev2 = SimpleNamespace(solid=SimpleNamespace(pressure=p, J_bar=1.0 + p / K, sigma_m_gp=np.repeat(p[:, None], ng, 1)))
    v2 = idp_variants(seg, blk, ev2)
    assert v2["central"] == pytest.approx(-p[central_np_element(blk.solid)])
    assert abs(v2["node_mean"] - v2["volume_mean"]) > 1.0


def test_central_element_is_a_nucleus_element_near_its_centroid(seg):
    blk = seg.block("disc L45")
    e = central_np_element(blk.solid)
    assert int(np.asarray(blk.solid.material_index)[e]) == 0


def test_facet_sum_per_level():
    ff = {"L45l": 10.0, "L45r": 2.5, "L51l": 0.0, "L51r": 7.0}
    assert facet_force_sum(ff) == {"L45": 12.5, "L51": 7.0}


def test_rom_rows_give_each_joint_and_their_sum(seg):
    """Extension loads the facets: the rom.csv facet_force_N is the sum of the per-joint columns."""
    ref, _ = solver.reference_state(seg, solver.new_workspace(seg))
    rows = run_case(seg, ref, RomCase("pure_extension", "extension", 3.0, 0.0), solver.SolverOptions(), n_output=1)
    rom = pd.DataFrame(rows, columns=list(COLUMNS))
    assert rom.converged.all()
    assert np.allclose(rom.facet_force_N, rom.facet_left_N + rom.facet_right_N, rtol=1e-12)
    assert (rom.facet_left_N > 0).all() and (rom.facet_right_N > 0).all()
    assert np.isfinite(rom.idp_volume_mean_MPa).all()
