"""Independent check with OpenSim: the exported model's neutral-pose muscle lengths vs the project's."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

opensim = pytest.importorskip("opensim", reason="optional OpenSim Python package not installed (pip install opensim)")

from preprocessing.muscle_model import completion as mc  # noqa: E402
from preprocessing.muscle_model import musculotendon as mt  # noqa: E402
from preprocessing.muscle_model import osim_export as ox  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from test_muscle_completion import _bbox_transforms  # noqa: E402

pytestmark = pytest.mark.opensim


def test_opensim_lengths(christophy_geometry, vhp_geometry, tmp_path, data_dir, reference_skeleton, auxiliary_bodies,
                         ta_parameters):
    T = _bbox_transforms(christophy_geometry, vhp_geometry, reference_skeleton)
    full, thorax, lref, extras = mc.build_completed_model(christophy_geometry, vhp_geometry, T, reference_skeleton,
                                                          auxiliary_bodies, ta_parameters)
    params = mt.compute_parameters(full, lref, mt.MusculotendonSettings.from_mapping({}),
                                   mt.load_sarcomere_lengths(data_dir / "muscle_sarcomere_lengths.csv"))
    masses = ox.body_masses_for_export({n: b.mesh for n, b in extras["target_bones"].items()},
                                       reference_skeleton, extras["com_by_body"]["thorax"])
    path = tmp_path / "lss_muscles.osim"
    ox.write_osim(path, full, params, auxiliary_bodies, masses)
    model = opensim.Model(str(path))
    state = model.initSystem()
    muscles = model.getMuscles()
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
