"""Figures of the active-model stage: the forward run with constant excitations."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from preprocessing.core.fileio import save_figure  # noqa: E402


def plot_forward(record: pd.DataFrame, path: str | Path, title: str = "") -> Path:
    """Thorax angles, energies and muscle force / IAP against time (four panels)."""
    t = record["time_s"]
    fig, ax = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    for col, lab in (("thorax_flexion_deg", "flexion (+) / extension (−)"), ("thorax_lateral_deg", "lateral"),
                     ("thorax_axial_deg", "axial")):
        ax[0, 0].plot(t, record[col], label=lab)
    ax[0, 0].set_ylabel("thorax rotation from the reference [deg]")
    ax[0, 0].legend(fontsize=8)
    ax[0, 1].plot(t, record["kinetic_J"], label="kinetic")
    ax[0, 1].plot(t, record["dissipated_J"], label="dissipated since the ramp end")
    ax[0, 1].plot(t, record["work_nonconservative_J"], label="work of muscles and IAP")
    ax[0, 1].set_ylabel("energy [J]")
    ax[0, 1].legend(fontsize=8)
    ax[1, 0].plot(t, record["muscle_force_sum_N"], color="C3")
    ax[1, 0].set_ylabel("sum of fascicle forces [N]")
    ax[1, 1].plot(t, record["iap_mmHg"], color="C4")
    ax[1, 1].set_ylabel("IAP [mmHg]")
    for a in ax[1]:
        a.set_xlabel("time [s]")
    for a in ax.ravel():
        a.grid(True, alpha=0.3)
    fig.suptitle(title or "Forward simulation with constant excitations")
    fig.tight_layout()
    return save_figure(fig, path)
