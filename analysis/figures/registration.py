"""Registration figures: per bone, the target mesh with the target landmarks and the mapped reference ones."""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from preprocessing.core.fileio import save_figure  # noqa: E402
from preprocessing.registration.affine import BoneFit, apply_transform  # noqa: E402
from preprocessing.registration.bones import Bone  # noqa: E402
from preprocessing.registration.landmarks import Landmark  # noqa: E402


def plot_bone(path: str | Path, bone: Bone, fit: BoneFit, ref: Mapping[str, Landmark], tgt: Mapping[str, Landmark]):
    """Three orthographic views of the target bone with target and mapped reference landmarks."""
    V = bone.mesh.vertices * 1e3
    step = max(1, len(V) // 4000)
    names = [n for n in tgt if n in ref]
    Y = np.array([tgt[n].position_m for n in names]) * 1e3
    X = apply_transform(fit.matrix, np.array([ref[n].position_m for n in names])) * 1e3
    used = np.array([n in fit.names for n in names])
    fig, axes = plt.subplots(1, 3, figsize=(15, 5.2))
    for ax, (i, j, title) in zip(axes, ((0, 2, "sagittal (x ant, z up)"), (1, 2, "frontal (y left, z up)"),
                                        (0, 1, "axial (x ant, y left)"))):
        ax.scatter(V[::step, i], V[::step, j], s=0.5, c="0.8")
        ax.scatter(Y[used, i], Y[used, j], c="tab:blue", s=18, label="target landmark")
        ax.scatter(X[used, i], X[used, j], c="tab:red", marker="x", s=22, label="mapped reference")
        if (~used).any():
            ax.scatter(Y[~used, i], Y[~used, j], facecolors="none", edgecolors="tab:orange", s=40,
                       label="excluded (repeatability)")
        for a, b in zip(X, Y):
            ax.plot([a[i], b[i]], [a[j], b[j]], c="tab:red", lw=0.7)
        ax.set_aspect("equal")
        ax.set_title(title)
        ax.set_xlabel("mm")
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle(f"{bone.name}: {fit.model}, n={fit.n_landmarks}, RMS {fit.rms_m * 1e3:.1f} mm, "
                 f"max {fit.max_m * 1e3:.1f} mm, LOO RMS {fit.loo_rms_m * 1e3:.1f} mm")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
