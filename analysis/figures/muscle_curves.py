"""Millard2012 fibre curves figure: active force-length, passive force-length and force-velocity of the ArtiSynth
(cubic Hermite) and OpenSim (quintic Bezier) curve sets, with the ArtiSynth knots marked."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from preprocessing.core.fileio import save_figure  # noqa: E402
from sim.muscles.curves import CURVE_SETS, HermiteCurve, millard_curves  # noqa: E402

_STYLE = {"artisynth": dict(color="#1f77b4", ls="-", label="ArtiSynth (cubic Hermite)"),
          "opensim": dict(color="#d62728", ls="--", label="OpenSim (quintic Bezier)")}
_PANELS = (("afl", np.linspace(0.3, 2.0, 600), "normalised fibre length l_f / l_opt", "active force-length fL"),
           ("pfl", np.linspace(0.9, 1.9, 600), "normalised fibre length l_f / l_opt", "passive force-length fP"),
           ("fv", np.linspace(-1.1, 1.1, 600), "normalised fibre velocity (shortening < 0)", "force-velocity fV"))


def plot_muscle_curves(path: str | Path, curve_sets: tuple[str, ...] = CURVE_SETS) -> Path:
    """Three panels (AFL, PFL, FV), one line per curve set; written atomically to ``path``."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    for name in curve_sets:
        curves = millard_curves(name)
        for ax, (attr, x, xlabel, ylabel) in zip(axes, _PANELS):
            c = getattr(curves, attr)
            y, _ = c.evaluate(x)
            if attr == "fv":
                y = np.where(x < -1.0, 0.0, y)      # the muscle law sets fV = 0 below -v_max
            ax.plot(x, y, lw=1.5, **_STYLE[name])
            if isinstance(c, HermiteCurve):
                ax.plot(c.x, c.y, "o", ms=4, color=_STYLE[name]["color"], mfc="none")
            ax.set_xlabel(xlabel)
            ax.set_ylabel(ylabel)
            ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    fig.suptitle("Millard2012 fibre curves (circles: ArtiSynth spline knots)")
    fig.tight_layout()
    return save_figure(fig, path)
