"""Muscle model figures: the three views of Remus et al. (2023) Figure 1 with the muscles coloured by
group, and the per-group summary (sum of F0, fascicle and wrap counts against Table 2)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from preprocessing.core.fileio import save_figure  # noqa: E402
from preprocessing.muscle_model.auxiliary_bodies import AuxiliaryBodySet  # noqa: E402
from preprocessing.muscles.muscle_set import MuscleSet  # noqa: E402

#: colours per group (tab20-like, fixed so that figures are comparable between runs)
GROUP_COLOURS = {"QL": "#1f77b4", "PM": "#ff7f0e", "MF": "#2ca02c", "IT": "#d62728", "IL": "#9467bd",
                 "LT": "#8c564b", "LL": "#e377c2", "RA": "#7f7f7f", "IO": "#bcbd22", "EO": "#17becf",
                 "LD": "#393b79", "TA": "#e7ba52"}
#: Figure 1 views: name → (horizontal screen axis, title) with vertical = +z
FIGURE1_VIEWS = {
    "A_right_lateral": (np.array([1.0, 0.0, 0.0]), "(A) right lateral"),
    "B_right_front": (np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0), "(B) right front"),
    "C_left_rear": (np.array([-1.0, -1.0, 0.0]) / np.sqrt(2.0), "(C) left rear"),
}



def plot_figure1(muscles: MuscleSet, aux: AuxiliaryBodySet, path: str | Path, bone_vertices: dict | None = None,
                 max_bone_points: int = 4000, seed: int = 0) -> None:
    """The three views of the paper's Figure 1 (orthographic), muscles coloured by group."""
    rng = np.random.default_rng(seed)
    fig, axes = plt.subplots(1, 3, figsize=(18, 8.5))
    for ax, (key, (h, title)) in zip(axes, FIGURE1_VIEWS.items()):
        for name, V in (bone_vertices or {}).items():
            V = np.asarray(V, float)
            if len(V) > max_bone_points:
                V = V[rng.choice(len(V), max_bone_points, replace=False)]
            ax.scatter(V @ h, V[:, 2], s=0.8, c="0.6", linewidths=0, zorder=1)
        for a in aux:
            if a.geometry == "ellipsoid":
                u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 60), np.linspace(0, np.pi, 30))
                L = np.c_[(np.cos(u) * np.sin(v)).ravel(), (np.sin(u) * np.sin(v)).ravel(), np.cos(v).ravel()]
                P = a.to_world(L * a.semi_axes_m)
            else:
                u, s = np.meshgrid(np.linspace(0, 2 * np.pi, 60), np.linspace(-0.5, 0.5, 15))
                L = np.c_[a.radius_m * np.cos(u).ravel(), a.radius_m * np.sin(u).ravel(), a.length_m * s.ravel()]
                P = a.to_world(L)
            ax.scatter(P @ h, P[:, 2], s=0.2, c="c", alpha=0.25, linewidths=0, zorder=2)
        for f in muscles:
            P = f.positions_m
            ax.plot(P @ h, P[:, 2], "-", lw=0.8, color=GROUP_COLOURS.get(f.group, "r"), zorder=3)
        ax.set_title(title)
        ax.set_aspect("equal")
        ax.set_xlabel("horizontal screen axis (m)")
        ax.set_ylabel("z superior (m)")
    handles = [Line2D([], [], color=c, label=g) for g, c in GROUP_COLOURS.items()
               if any(f.group == g for f in muscles)]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles))
    fig.suptitle("lss-hybrid muscle model at the neutral pose (auxiliary bodies cyan, bones grey)")
    save_figure(fig, path, dpi=130)


def plot_group_summary(summary, path: str | Path) -> None:
    """Bar chart: right-side ΣF0 per group, and fascicle/wrap counts against Table 2."""
    s = summary[summary["side"] == "R"]
    x = np.arange(len(s))
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(14, 5))
    a1.bar(x, s["sum_F0_N"])
    a1.set_xticks(x, s["group"])
    a1.set_ylabel("sum of F0 per group, right side (N)")
    w = 0.2
    for k, (col, lab) in enumerate((("fascicles", "fascicles"), ("table2_fascicles", "Table 2"),
                                    ("wrapped_lumbar", "lumbar-wrapped"), ("table2_wrapped_lumbar", "Table 2 lumbar"))):
        a2.bar(x + (k - 1.5) * w, s[col], w, label=lab)
    a2.plot(x, s["wrapped_thoracic"], "k^", label="thoracic-wrapped")
    a2.plot(x, s["table2_wrapped_thoracic"], "kv", mfc="none", label="Table 2 thoracic")
    a2.set_xticks(x, s["group"])
    a2.set_ylabel("count (right side)")
    a2.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
