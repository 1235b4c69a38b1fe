"""Figure of the SpineBench scorecard (farghea/SpineBench, CC BY-NC 4.0): rows passed / failed / not
applicable per category, and the normalised difference of every scored row (|·| ≤ 1 = pass band)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from preprocessing.core.fileio import save_figure  # noqa: E402

CLIP = 6.0


def plot_scorecard(card: pd.DataFrame, out: str | Path, title: str = "SpineBench scorecard (passive model)") -> Path:
    cats = sorted(card["category"].unique())
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 5.2), gridspec_kw={"width_ratios": [1, 1.4]})
    y = np.arange(len(cats))
    passed, failed, na = [], [], []
    for c in cats:
        d = card[card["category"] == c]
        app = d[d["applicable"]]
        p = int((app["pass"].astype(str) == "True").sum())
        passed.append(p)
        failed.append(len(app) - p)
        na.append(len(d) - len(app))
    a1.barh(y, passed, color="tab:green", label="passed")
    a1.barh(y, failed, left=passed, color="tab:red", label="failed")
    a1.barh(y, na, left=np.add(passed, failed), color="0.8", label="not applicable")
    for i, (p, f) in enumerate(zip(passed, failed)):
        a1.text(1, i, f"{p}/{p + f}", va="center", fontsize=8)
    a1.set_yticks(y, cats, fontsize=8)
    a1.set_xlabel("data rows")
    a1.legend(fontsize=8, loc="lower right")
    a1.set_title("rows per category (passed/applicable)", fontsize=9)
    app = card[card["applicable"]]
    rng = np.random.default_rng(0)                       # fixed jitter, reproducible figure
    for i, c in enumerate(cats):
        d = app[app["category"] == c]
        nd = np.clip(d["normalised_difference"].astype(float).to_numpy(), -CLIP, CLIP)
        ok = (d["pass"].astype(str) == "True").to_numpy()
        jit = i + rng.uniform(-0.25, 0.25, len(nd))
        a2.scatter(nd[ok], jit[ok], s=8, color="tab:green", alpha=0.7)
        a2.scatter(nd[~ok], jit[~ok], s=8, color="tab:red", alpha=0.7)
    a2.axvspan(-1, 1, color="tab:green", alpha=0.08)
    a2.axvline(0, color="k", lw=0.6)
    a2.set_yticks(y, cats, fontsize=8)
    a2.set_xlim(-CLIP - 0.3, CLIP + 0.3)
    a2.set_xlabel(f"normalised difference (model − reference) / allowed deviation (clipped at ±{CLIP:g})")
    a2.set_title("scored rows; shaded: pass band of the rule", fontsize=9)
    fig.suptitle(title + " — SpineBench (farghea/SpineBench, CC BY-NC 4.0)", fontsize=10)
    fig.tight_layout()
    path = save_figure(fig, out)
    plt.close(fig)
    return path
