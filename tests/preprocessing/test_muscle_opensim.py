"""Independent check with OpenSim: the exported model's neutral-pose muscle lengths vs the project's."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

opensim = pytest.importorskip("opensim", reason="optional OpenSim Python package not installed (pip install opensim)")


sys.path.insert(0, str(Path(__file__).parent))
from test_muscle_outputs import model  # noqa: E402,F401  (the exported model, built once per module)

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
