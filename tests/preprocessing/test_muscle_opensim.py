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
from preprocessing.muscle_model.auxiliary_bodies import load_auxiliary_bodies
from sim.muscles.paths import build_path_set, evaluate_paths, obstacles_from_table  # noqa: E402
from sim.muscles.wrapping import path_geometry, solve_wrapping  # noqa: E402
from sim.muscles.moment_arms import MomentArmOptions, pose_sweep  # noqa: E402
from analysis.opensim_check import compare_level, posable_variant, summary  # noqa: E402  (after importorskip)
from sim.muscles.wrapping import obstacle_poses  # noqa: E402
from preprocessing.muscle_model import osim_export as ox  # noqa: E402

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


def _paths_at_neutral(folder, data_dir):
    """The exported table's paths on a test body table, wrapping solved at the neutral pose."""
    table = pd.read_csv(folder / "muscle_table.csv", keep_default_na=False, na_values=[""])
    mb = table_multibody(table)
    ps = build_path_set(table, mb, obstacles_from_table(load_auxiliary_bodies(data_dir / "auxiliary_bodies.csv"), mb))
    kin = neutral(mb)
    return mb, ps, kin, solve_wrapping(ps, kin, None)


def test_opensim_wrapped_lengths_vs_knot_strand(model, data_dir):
    """Neutral-pose lengths of the project's knot-strand wrapping (sim.muscles) vs OpenSim's WrapCylinder /
    WrapEllipsoid on the exported model. Unwrapped paths agree to rounding; wrapped ones are reported per
    group (OpenSim does not wrap a segment whose end point lies inside the obstacle, the strand does)."""
    full, _, folder = model
    mb, ps, kin, ws = _paths_at_neutral(folder, data_dir)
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
    mb, ps, kin, ws = _paths_at_neutral(folder, data_dir)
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
    ok = cmp[cmp["wrapped"] & ~cmp["point_inside"]]
    assert ok["diff"].abs().max() < 1e-3          # wrapped, comparable (no segment end inside): <= 1 mm


def test_export_wrap_objects_match_the_model_obstacles(model, data_dir):
    """Every exported WrapCylinder / WrapEllipsoid has the pose and size of the model's obstacle, every
    PathWrap the model's point range, and the cylinder (finite in OpenSim, infinite in the model) covers
    all knots in contact at the neutral pose."""
    full, _, folder = model
    mb, ps, kin, _ = _paths_at_neutral(folder, data_dir)
    R_WO, p_WO = obstacle_poses(ps, kin)
    osim = opensim.Model(str(folder / "lss_muscles.osim"))
    state = osim.initSystem()
    seen = set()
    for b in range(osim.getBodySet().getSize()):
        body = osim.getBodySet().get(b)
        for k in range(body.getWrapObjectSet().getSize()):
            w = body.getWrapObjectSet().get(k)
            o = [i for i, ob in enumerate(ps.obstacles) if ob.name == w.getName()][0]
            X = w.getFrame().getTransformInGround(state)
            T = w.getTransform()                          # wrap object in its body frame (body frame = world here)
            R = np.array([[T.R().get(i, j) for j in range(3)] for i in range(3)])
            p = np.array([T.p().get(i) for i in range(3)])
            Rg = np.array([[X.R().get(i, j) for j in range(3)] for i in range(3)])
            assert np.abs(Rg - np.eye(3)).max() < 1e-12
            assert np.abs(R - R_WO[o]).max() < 1e-12 and np.abs(p - p_WO[o]).max() < 1e-12
            ob = ps.obstacles[o]
            if ob.kind == "cylinder":
                cyl = opensim.WrapCylinder.safeDownCast(w)
                assert abs(cyl.get_radius() - ob.radius_m) < 1e-15
                ws = solve_wrapping(ps, kin, None)
                on = ws.knot_contact == o
                z = (ws.knots_W[on] - p_WO[o]) @ R_WO[o][:, 2]
                assert on.any() and np.abs(z).max() < 0.5 * cyl.get_length()
            else:
                ell = opensim.WrapEllipsoid.safeDownCast(w)
                d = ell.get_dimensions()
                assert np.allclose([d.get(i) for i in range(3)], ob.semi_axes_m, atol=1e-15)
            seen.add(ob.name)
    assert seen == {o.name for o in ps.obstacles}
    ms = osim.getMuscles()
    for i in range(ms.getSize()):
        m = ms.get(i)
        f = ps.index(m.getName())
        pws = m.getGeometryPath().getWrapSet()
        got = sorted((ps.obstacles.index([o for o in ps.obstacles if o.name == pws.get(k).getWrapObjectName()][0]),
                      pws.get(k).get_range(0), pws.get(k).get_range(1)) for k in range(pws.getSize()))
        want = sorted((o, lo + 1 if lo >= 0 else -1, hi + 1 if hi >= 0 else -1) for o, lo, hi in ps.wrap_specs[f])
        assert got == want, m.getName()


def test_export_takes_mass_properties_as_data(model, auxiliary_bodies, tmp_path):
    """The thorax (or any body) mass properties passed as data rows (the active model's body summary
    format) are what the .osim carries."""
    full, params, folder = model
    I = np.array([[0.9, 0.01, -0.02], [0.01, 0.8, 0.03], [-0.02, 0.03, 0.3]])
    rows_ = [{"name": "thorax", "mass_kg": 31.5, "com_m": [0.01, 0.0, 0.35], "inertia_kg_m2": I.tolist(),
              "source": "test row"}, {"name": "S1", "mass_kg": 0.4, "com_m": [0.0, 0.0, 0.0],
                                      "inertia_kg_m2": np.eye(3).tolist()}, {"name": "AP_IAP", "mass_kg": 1.0,
                                                                             "com_m": [0, 0, 0], "inertia_kg_m2": np.eye(3).tolist()}]
    masses = ox.body_masses_from_rows(rows_, only=("thorax",))
    assert set(masses) == {"thorax"}
    assert set(ox.body_masses_from_rows(rows_)) == {"thorax", "sacrum"}
    ox.write_osim(tmp_path / "m.osim", full, params, auxiliary_bodies, masses)
    osim = opensim.Model(str(tmp_path / "m.osim"))
    osim.initSystem()
    th = osim.getBodySet().get("thorax")
    assert th.getMass() == 31.5
    c = th.getMassCenter()
    assert np.allclose([c.get(i) for i in range(3)], [0.01, 0.0, 0.35], atol=0)
    J = th.getInertia()
    m_, p_ = J.getMoments(), J.getProducts()
    assert np.allclose([m_.get(i) for i in range(3)], np.diag(I)) and np.allclose([p_.get(i) for i in range(3)],
                                                                                   [I[0, 1], I[0, 2], I[1, 2]])
