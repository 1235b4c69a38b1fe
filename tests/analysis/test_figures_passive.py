"""ROM figures: the curves drawn are the table's rows (signed moments, reference point), and both
figures are written from a table with and without follower-load cases and with empty optional columns."""
import matplotlib.image as mpimg
import pandas as pd
import pytest

from analysis.figures.passive import plot_rom, rom_curves
from sim.studies.rom import COLUMNS


def _table(with_fl=True):
    rows = []
    for fl in ((0.0, 500.0) if with_fl else (0.0,)):
        for d, sgn in (("flexion", 1), ("extension", -1)):
            ms = (0.0, 3.75, 7.5) if fl else (3.75, 7.5)
            for m in ms:
                for lv in ("L12", "L23", "L34", "L45", "L51", "L1-S1"):
                    rows.append({"case": f"{'FL' if fl else 'pure'}_{d}", "moment_Nm": m, "follower_N": fl,
                                 "direction": d, "level": lv, "flexion_deg": sgn * m * (5 if lv == "L1-S1" else 1)
                                 - (3.0 if fl else 0.0), "lateral_bending_deg": 0.0, "axial_rotation_deg": 0.0,
                                 "converged": True})
    return pd.DataFrame(rows).reindex(columns=list(COLUMNS))


def test_curves_are_the_rows_with_signed_moments_and_the_right_start_point():
    c = rom_curves(_table())
    assert set(c) == {("flexion–extension", fl, d) for fl in (0.0, 500.0) for d in ("flexion", "extension")}
    x, y = c[("flexion–extension", 0.0, "flexion")]
    assert x.tolist() == [0.0, 3.75, 7.5] and y.tolist() == [0.0, 18.75, 37.5]      # (0, 0) prepended
    x, y = c[("flexion–extension", 0.0, "extension")]
    assert x.tolist() == [-0.0, -3.75, -7.5] and y.tolist() == [0.0, -18.75, -37.5]
    x, y = c[("flexion–extension", 500.0, "flexion")]
    assert x.tolist() == [0.0, 3.75, 7.5] and y.tolist() == [-3.0, 15.75, 34.5]     # own 0 N m point, no (0, 0)
    assert list(rom_curves(_table(with_fl=False))) == [("flexion–extension", 0.0, "flexion"),
                                                        ("flexion–extension", 0.0, "extension")]


@pytest.mark.parametrize("with_fl", [True, False])
def test_both_figures_are_drawn(tmp_path, with_fl):
    a, b = tmp_path / "curves.png", tmp_path / "levels.png"
    plot_rom(_table(with_fl), a, b)
    for png in (a, b):
        img = mpimg.imread(png)
        ink = (img[..., :3].mean(axis=2) < 0.9).mean()     # fraction of non-white pixels
        assert img.shape[1] > 1000 and 0.01 < ink < 0.5, (png.name, ink)
