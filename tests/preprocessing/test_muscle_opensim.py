"""Independent check with OpenSim: the exported model's neutral-pose muscle lengths vs the project's."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

opensim = pytest.importorskip("opensim", reason="optional OpenSim Python package not installed (pip install opensim)")


sys.path.insert(0, str(Path(__file__).parent))
from test_muscle_outputs import model  # noqa: E402,F401  (the exported model, built once per module)

import pandas as pd  # noqa: E402

sys.path.insert(0, str(Path(__file__).parents[1] / "sim"))
from _paths_helpers import neutral, table_multibody  # noqa: E402
from sim.muscles.paths import build_path_set, evaluate_paths, obstacles_from_table  # noqa: E402
from sim.muscles.wrapping import path_geometry, solve_wrapping  # noqa: E402
from sim.muscles.moment_arms import MomentArmOptions, pose_sweep  # noqa: E402
from analysis.opensim_check import compare_level, posable_variant, summary  # noqa: E402  (after importorskip)

pytestmark = pytest.mark.opensim


def test_opensim_lengths(model):
    full, _, folder = model
    path = folder / "lss_muscles.osim"
    osim = opensim.Model(str(path))
    state = osim.initSystem()
    muscles = osim.getMuscles()
    assert muscles.getSize() == len(full)
    diffs = {}
    for i in range(muscles.getSize()):
        m = muscles.get(i)
        f = full[m.getName()]
        diffs[f.name] = (bool(f.wrap), m.getLength(state) - f.path_length_m())
    straight = np.array([d for w, d in diffs.values() if not w])
    wrapped = {n: d for n, (w, d) in diffs.items() if w}
    assert np.abs(straight).max() < 1e-6
    # wrapping only lengthens a path; report the differences (the project does not solve wrapping)
    vals = np.array(list(wrapped.values()))
    assert vals.min() > -1e-6
    print(f"\nOpenSim vs project lengths: {len(straight)} straight fascicles max |diff| "
          f"{np.abs(straight).max():.2e} m; {len(vals)} wrapped: diff min {vals.min() * 1e3:.2f} mm, "
          f"median {np.median(vals) * 1e3:.2f} mm, max {vals.max() * 1e3:.2f} mm "
          f"({max(wrapped, key=wrapped.get)})")


def test_opensim_wrapped_lengths_vs_knot_strand(model, data_dir):
    """Neutral-pose lengths of the project's knot-strand wrapping (sim.muscles) vs OpenSim's WrapCylinder /
    WrapEllipsoid on the exported model. Unwrapped paths agree to rounding; wrapped ones are reported per
    group (OpenSim does not wrap a segment whose end point lies inside the obstacle, the strand does)."""
    full, _, folder = model
    table = pd.read_csv(folder / "muscle_table.csv", keep_default_na=False, na_values=[""])
    mb = table_multibody(table)
    ps = build_path_set(table, mb, obstacles_from_table(pd.read_csv(data_dir / "auxiliary_bodies.csv"), mb))
    kin = neutral(mb)
    ws = solve_wrapping(ps, kin, None)
    ours = evaluate_paths(path_geometry(ps, ws), mb, kin).lengths
    osim = opensim.Model(str(folder / "lss_muscles.osim"))
    state = osim.initSystem()
    ms = osim.getMuscles()
    os_len = {ms.get(i).getName(): ms.get(i).getLength(state) for i in range(ms.getSize())}
    wrapped = {ps.names[ps.seg_muscle[s]] for s in ps.wseg_segment}
    diff = np.array([ours[ps.index(n)] - os_len[n] for n in ps.names])
    unw = np.array([n not in wrapped for n in ps.names])
    assert np.abs(diff[unw]).max() <= 1e-4
    groups = {}
    for n, d in zip(ps.names, diff):
        if n in wrapped:
            groups.setdefault(full[n].group, []).append(d)
    lines = [f"{g}: n={len(v)} median {np.median(np.abs(v)) * 1e3:.3f} mm, max {np.abs(v).max() * 1e3:.3f} mm"
             for g, v in sorted(groups.items())]
    print("\nknot strand - OpenSim, wrapped fascicles:\n  " + "\n  ".join(lines) +
          f"\nunwrapped: max |diff| {np.abs(diff[unw]).max():.1e} m")
    assert np.median(np.abs(diff[~unw])) <= 1e-3


@pytest.mark.slow
def test_opensim_moment_arms_at_five_poses(model, data_dir, tmp_path):
    """Lengths and moment arms about the L4/5 centre at five flexion and five axial-rotation poses: the
    model (sim.muscles.moment_arms) vs OpenSim on the posable variant of the exported model (ball joint at
    the centre). Unwrapped fascicles agree to the difference error; wrapped ones are reported per group,
    bounded where no segment end lies inside its obstacle."""
    opensim.Logger.setLevelString("error")
    full, _, folder = model
    table = pd.read_csv(folder / "muscle_table.csv", keep_default_na=False, na_values=[""])
    mb = table_multibody(table)
    ps = build_path_set(table, mb, obstacles_from_table(pd.read_csv(data_dir / "auxiliary_bodies.csv"), mb))
    kin = neutral(mb)
    ws = solve_wrapping(ps, kin, None)
    c = 0.5 * (mb.origin_ref[mb.index["L4"]] + mb.origin_ref[mb.index["L5"]]) * np.array([1.0, 0.0, 1.0])
    variant = tmp_path / "posable.osim"
    posable_variant(folder / "lss_muscles.osim", variant, "L45", c, ps, mb)
    opts = MomentArmOptions(levels=("L45",), carried=())
    groups = [full[n].group for n in ps.names]
    cmp = pd.concat([compare_level(variant, ps, mb, "L45", c, pose_sweep(ps, mb, kin, ws, c, "L45", ax, opts),
                                   opts.step_deg, groups) for ax in ("flexion", "axial_rotation")])
    assert sorted(cmp["pose_deg"].unique()) == [-10.0, -5.0, 0.0, 5.0, 10.0]
    unw = cmp[~cmp["wrapped"]]
    assert unw.loc[unw["quantity"] == "length", "diff"].abs().max() < 1e-9
    assert unw.loc[unw["quantity"] == "moment_arm_total", "diff"].abs().max() < 1e-9      # same difference quotient
    assert unw.loc[unw["quantity"] == "moment_arm_held", "diff"].abs().max() < 1e-4       # computeMomentArm, O(h^2)
    s = summary(cmp)
    w = s[s["wrapped"]]
    print("\nmodel - OpenSim, wrapped fascicles (m):\n" + w.to_string())
    ok = cmp[cmp["wrapped"] & ~cmp["point_inside"] & (cmp["quantity"] == "length")]
    assert ok["diff"].abs().median() < 1e-3
