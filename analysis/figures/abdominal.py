"""Figure 5D-style plots (per direction) and the 1-D objective profiles."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from preprocessing.core.fileio import save_figure

from preprocessing.mocap.ap_fit import NAMES


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def direction_figure(path: Path, direction: str, panels: list[dict], cohort_label: str) -> None:
    """panels: one dict per plane coordinate with tau, subjects {name: curve}, reference, polynomial,
    fitted, optional true (all mm)."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.2), squeeze=False)
    for ax, pn in zip(axes[0], panels):
        for k, (s, c) in enumerate(pn["subjects"].items()):
            ax.plot(pn["tau"], c, color="0.6", lw=0.9, label="subject curves" if k == 0 else None)
        ax.plot(pn["tau"], pn["reference"], color="k", lw=2.0, label="DTW reference")
        ax.plot(pn["tau"], pn["polynomial"], color="tab:red", ls="--", lw=1.6,
                label=f"polynomial (degree {pn['degree']})")
        ax.plot(pn["tau"], pn["fitted"], color="tab:blue", lw=1.6, label="virtual LAL41, fitted p_i")
        if pn.get("true") is not None:
            ax.plot(pn["tau"], pn["true"], color="tab:green", ls=":", lw=1.6, label="virtual LAL41, true p_i")
        ax.set_xlabel("normalised movement time tau [-]")
        ax.set_ylabel(f"LAL41 {pn['coordinate']} displacement [mm]")
        ax.set_title(f"{direction.replace('_', ' ')}: {pn['coordinate']}")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"{cohort_label.upper()} COHORT - LAL41, {direction.replace('_', ' ')} (Figure 5D style)",
                 fontsize=11, color="tab:red" if "synthetic" in cohort_label else "k")
    fig.tight_layout()
    save_figure(fig, path, dpi=120)


def profile_figure(path: Path, profiles: dict, p_hat: np.ndarray, p_true: np.ndarray | None,
                   flags: dict[str, str], cohort_label: str) -> None:
    plt = _plt()
    lines = profiles.get("lines", {})
    fig, axes = plt.subplots(3, 5, figsize=(17, 9.8))
    for ax in axes[2]:
        ax.set_visible(False)
    for ax, (name, ln) in zip(axes[2], lines.items()):
        ax.set_visible(True)
        ax.plot(ln["t_units"], ln["objective_mm"], color="tab:purple")
        ax.axvline(0.0, color="tab:blue", ls="--", lw=0.8)
        if name.startswith("fit -> truth"):
            ax.axvline(1.0, color="tab:green", ls=":", lw=1.2)
            ax.set_xlabel("t (0 = fit, 1 = truth)")
        else:
            items = [f"{k} {v:+.2g}" for k, v in ln["direction"].items() if abs(v) > 1e-12]
            comps = "\n".join(", ".join(items[i:i + 2]) for i in range(0, len(items), 2))
            ax.set_xlabel(f"t (p = fit + t d), d:\n{comps}", fontsize=7)
        ax.set_title(name, fontsize=9)
        ax.set_ylabel("objective [mm]")
        ax.grid(alpha=0.3)
    for ax, (i, n) in zip(axes[:2].ravel(), enumerate(NAMES)):
        pr = profiles["profiles"][n]
        x = p_hat[i] + np.asarray(pr["offset"])
        ax.plot(x, pr["objective_mm"], color="tab:blue")
        ax.axvline(p_hat[i], color="tab:blue", ls="--", lw=0.8, label="fitted")
        if p_true is not None:
            ax.axvline(p_true[i], color="tab:green", ls=":", lw=1.2, label="true")
        ax.set_title(f"{n}\n{flags.get(n, '')}", fontsize=9)
        ax.set_xlabel("coefficient value")
        ax.set_ylabel("objective [mm]")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"{cohort_label.upper()} COHORT - 1-D objective profiles (others held at the fit)", fontsize=11)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
