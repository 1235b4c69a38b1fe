"""Moment arm vs pose per muscle group and axis, model vs OpenSim (table of :func:`analysis.opensim_check.compare_level`)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from preprocessing.core.fileio import save_figure  # noqa: E402

AXIS_ORDER = ("flexion", "lateral_bending", "axial_rotation")


def moment_arm_figure(comparison: pd.DataFrame, level: str, out: str | Path, side: str = "_r",
                      quantity: str = "moment_arm_total") -> Path:
    """One panel per axis: the group median (over the fascicles of one side) of the moment arm [mm] vs the
    pose [deg], model (solid) and OpenSim (dashed), same colour per group."""
    c = comparison[(comparison["level"] == level) & (comparison["quantity"] == quantity)
                   & comparison["fascicle"].str.endswith(side)]
    axes_present = [a for a in AXIS_ORDER if a in set(c["axis"])]
    fig, axs = plt.subplots(1, max(1, len(axes_present)), figsize=(5.0 * max(1, len(axes_present)), 4.2),
                            squeeze=False)
    groups = sorted(c["group"].unique())
    colours = plt.cm.tab20(np.linspace(0, 1, max(1, len(groups))))
    for ax, name in zip(axs[0], axes_present):
        d = c[c["axis"] == name].groupby(["group", "pose_deg"])[["model", "opensim"]].median().reset_index()
        for g, col in zip(groups, colours):
            s = d[d["group"] == g]
            ax.plot(s["pose_deg"], 1e3 * s["model"], "-o", color=col, ms=3, label=g)
            ax.plot(s["pose_deg"], 1e3 * s["opensim"], "--", color=col)
        ax.set_title(f"{level} {name.replace('_', ' ')}")
        ax.set_xlabel("pose [deg]")
        ax.set_ylabel("moment arm -dl/dθ [mm] (group median)")
        ax.axhline(0.0, color="0.7", lw=0.5)
    axs[0][0].legend(fontsize=7, ncol=2, title="solid model, dashed OpenSim", title_fontsize=7)
    fig.tight_layout()
    return save_figure(fig, out)
