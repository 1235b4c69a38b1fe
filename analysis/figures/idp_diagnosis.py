"""Figure of the IDP diagnosis (analysis.idp_diagnosis): the four IDP definitions per case, and the NP
pressure of the anterior / posterior half with the load sharing of the segment."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from preprocessing.core.fileio import save_figure  # noqa: E402

IDP = (("idp_node_mean", "NP-node mean (model IDP)"), ("idp_volume_mean", "volume-weighted NP mean"),
       ("idp_central", "central NP element"), ("idp_all_elements", "nodal, all disc elements"))
CASES = ("compression", "compression+flexion", "compression+extension")


def plot_idp_diagnosis(table: pd.DataFrame, out: str | Path) -> Path:
    v = table.set_index(["case", "quantity"])["value"]
    fig, (a1, a2, a3) = plt.subplots(1, 3, figsize=(14, 4.4))
    x = np.arange(len(CASES))
    w = 0.2
    for k, (q, label) in enumerate(IDP):
        a1.bar(x + (k - 1.5) * w, [v.get((c, q), np.nan) for c in CASES], w, label=label)
    a1.set_xticks(x, CASES, fontsize=8)
    a1.set_ylabel("IDP [MPa]")
    a1.legend(fontsize=7)
    a1.set_title("IDP definitions", fontsize=9)
    for k, (q, label) in enumerate((("np_pressure_anterior_half", "anterior half"),
                                    ("np_pressure_posterior_half", "posterior half"))):
        a2.bar(x + (k - 0.5) * 0.35, [v.get((c, q), np.nan) for c in CASES], 0.35, label=label)
    a2.set_xticks(x, CASES, fontsize=8)
    a2.set_ylabel("mean NP element pressure [MPa]")
    a2.legend(fontsize=7)
    a2.set_title("NP pressure field (not hydrostatic)", fontsize=9)
    for k, g in enumerate(("disc", "facets", "ligaments")):
        a3.bar(x + (k - 1) * 0.25, [v.get((c, f"axial_force_{g}"), np.nan) for c in CASES], 0.25, label=g)
    a3.set_xticks(x, CASES, fontsize=8)
    a3.set_ylabel("force along the disc normal on the upper vertebra [N]")
    a3.legend(fontsize=7)
    a3.set_title("load sharing", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, out, dpi=120)
