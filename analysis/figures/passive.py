"""Figures of the passive L1–S1 model: moment–rotation curves and per-level rotations (rom.csv)."""
from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np

from preprocessing.core.fileio import save_figure

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

PLANE = {"flexion": "flexion_deg", "extension": "flexion_deg", "left_lateral_bending": "lateral_bending_deg",
         "right_lateral_bending": "lateral_bending_deg", "left_axial_rotation": "axial_rotation_deg",
         "right_axial_rotation": "axial_rotation_deg"}
SIGN = {"flexion": 1, "extension": -1, "left_lateral_bending": -1, "right_lateral_bending": 1,
        "left_axial_rotation": 1, "right_axial_rotation": -1}


def plot_rom(rom, path_curves: str | Path, path_levels: str | Path) -> None:
    """Moment–rotation curves of L1–S1 (three planes, with/without FL) and per-level ROM at the full moment."""
    planes = (("flexion–extension", ("flexion", "extension")),
              ("lateral bending", ("left_lateral_bending", "right_lateral_bending")),
              ("axial rotation", ("left_axial_rotation", "right_axial_rotation")))
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    tot = rom[(rom.level == "L1-S1") & rom.case.str.match(r"^(pure|FL)_")]
    for ax, (title, dirs) in zip(axes, planes):
        for fl, style in ((0.0, "-o"), (tot.follower_N.max() if len(tot) else 0.0, "--s")):
            for d in dirs:
                sub = tot[(tot.direction == d) & (tot.follower_N == fl)].sort_values("moment_Nm")
                if sub.empty:
                    continue
                sub = sub.drop_duplicates("moment_Nm", keep="last")
                x = SIGN[d] * sub.moment_Nm.to_numpy()
                y = sub[PLANE[d]].to_numpy()
                if not np.any(sub.moment_Nm.to_numpy() == 0):      # FL cases have their own 0 N m point
                    x, y = np.r_[0.0, x], np.r_[0.0, y]
                ax.plot(x, y, style, ms=3,
                        color="C0" if fl == 0 else "C1", label=f"FL {fl:.0f} N" if d == dirs[0] else None)
        ax.set_title(f"L1–S1 {title}")
        ax.set_xlabel("moment [N m] (signed)")
        ax.set_ylabel("rotation [deg]")
        ax.axhline(0, color="0.7", lw=0.5)
        ax.axvline(0, color="0.7", lw=0.5)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path_curves, dpi=130)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    levels = ["L12", "L23", "L34", "L45", "L51"]
    full = rom[rom.case.str.match(r"^(pure|FL)_")]
    for ax, (title, dirs) in zip(axes, planes):
        w = 0.2
        for j, (fl, d) in enumerate([(f, d) for f in sorted(full.follower_N.unique()) for d in dirs]):
            sub = full[(full.direction == d) & (full.follower_N == fl)]
            sub = sub[sub.moment_Nm == sub.moment_Nm.max()] if len(sub) else sub
            vals = [float(sub[sub.level == lv][PLANE[d]].iloc[-1]) if (sub.level == lv).any() else np.nan for lv in levels]
            ax.bar(np.arange(5) + (j - 1.5) * w, vals, w, label=f"{d.replace('_', ' ')}, FL {fl:.0f} N")
        ax.set_xticks(np.arange(5), levels)
        ax.set_title(f"per-level rotation, {title}")
        ax.set_ylabel("rotation [deg]")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6)
    fig.tight_layout()
    save_figure(fig, path_levels, dpi=130)
