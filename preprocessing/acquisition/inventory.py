"""Inventory of what the importers read: counts per disc, fibre layer, ligament, facet and muscle group.

Everything is counted from the imported objects (``load_passive_spine`` and, for the muscles, the
Christophy reader ``preprocessing.muscles.christophy.read_christophy_muscles``), never copied from a document.
Volumes are reported in mm³ (``_mm3``) at this edge; positions inside the package stay SI.
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from preprocessing.core.fileio import write_json, write_text
from preprocessing.muscles.christophy import read_christophy_muscles
from preprocessing.muscles.reference_skeleton import ReferenceSkeleton
from preprocessing.passive.ligament_io import AS_NAMES, MP_NAMES
from preprocessing.passive.passive_model import FIBRE_LAYERS, FIBRE_REGIONS, PassiveSpineData, load_passive_spine

log = logging.getLogger(__name__)

CHRISTOPHY_MUSCLE_FILE = "ChristophyMuscle.txt"


def _disc_entry(d) -> dict:
    an = d.region == 1
    fib = {}
    for f in d.fibres:
        fib[f.name] = {"strands": int(f.n_fibres), "points_per_strand": int(f.node_index.shape[1]),
                       **{r: int((f.region == r).sum()) for r in FIBRE_REGIONS},
                       "summed_length_file_m": f.total_length_file_m, "radial_fraction": f.radial_fraction}
    return {
        "upper": d.upper, "lower": d.lower,
        "nodes": int(d.n_nodes), "free_nodes": int(len(d.free_nodes)),
        "np_nodes": int(len(d.np_nodes)), "an_nodes": int(len(d.an_nodes)),
        "top_nodes": int(len(d.top_nodes)), "bottom_nodes": int(len(d.bottom_nodes)),
        "np_an_tie_nodes": int(len(d.tie_nodes)),
        "hex8": int(len(d.conn)), "hex8_np": int((~an).sum()), "hex8_an": int(an.sum()),
        "hex8_per_ring": {f"R{k}": int((d.ring == k).sum()) for k in range(1, 5)},
        "volume_np_mm3": round(d.volume_np_m3 * 1e9, 2), "volume_an_mm3": round(d.volume_an_m3 * 1e9, 2),
        "np_volume_fraction": round(d.volume_np_m3 / (d.volume_np_m3 + d.volume_an_m3), 4),
        "fibres": fib, "fibre_strands": int(sum(f.n_fibres for f in d.fibres)),
        "fibre_strands_per_ring": {f"R{k}": int(sum(f.n_fibres for f in d.fibres if f.name[1] == str(k)))
                                   for k in range(1, 5)},
    }


def _muscle_entry(christophy_root: Path, reference_bodies: ReferenceSkeleton) -> dict:
    path = Path(christophy_root) / CHRISTOPHY_MUSCLE_FILE
    ms = read_christophy_muscles(path, reference_bodies)
    groups = [g for g in ms.count_by_group()]
    by_group = {g: {s: ms.count_by_group(s).get(g, 0) for s in ("R", "L")} for g in groups}
    return {"status": "ok", "source": str(path), "fascicles": len(ms), "by_side": ms.count_by_side(),
            "by_group": by_group, "path_points": ms.n_points(), "corrections": list(ms.notes)}


def build_inventory(geometry_root_vhp: str | Path, christophy_root: str | Path | None = None,
                    passive: PassiveSpineData | None = None, reference_bodies: ReferenceSkeleton | None = None) -> dict:
    """Counts of every imported input (see module doc). ``passive`` may be passed to avoid re-reading;
    ``reference_bodies`` (the reference body table) is needed with ``christophy_root`` (side correction of
    the muscle file)."""
    p = passive if passive is not None else load_passive_spine(geometry_root_vhp)
    discs = {d.level: _disc_entry(d) for d in p.discs}
    ligs: dict[str, dict] = {}
    for l in p.ligaments_2p:
        e = ligs.setdefault(l.level, {"upper": l.upper, "lower": l.lower, "two_point": {}, "multi_point": {}})
        e["two_point"][l.name] = {"springs": int(l.n_springs), "k_N": l.k_N, "eps_r": l.eps_r, "eps_t": l.eps_t}
    for l in p.ligaments_mp:
        ligs[l.level]["multi_point"][l.name] = {"strands": int(l.n_strands), "points": int(l.points.shape[1]),
                                                "k_N": l.k_N, "eps_r": l.eps_r, "eps_t": l.eps_t}
    for e in ligs.values():
        e["two_point_springs"] = sum(v["springs"] for v in e["two_point"].values())
        e["multi_point_strands"] = sum(v["strands"] for v in e["multi_point"].values())
    facets = []
    for f in p.facets:
        facets.append({
            "level": f.level, "side": f.side, "upper": f.upper, "lower": f.lower,
            "surface": Path(f.surface.source).name, "surface_vertices": len(f.surface.vertices),
            "surface_faces": len(f.surface.faces),
            "surface_area_mm2": round(float(f.surface.to_trimesh().area) * 1e6, 2),
            "articular_process": Path(f.articular_process.source).name,
            "pd_faces": len(f.articular_process.faces), "pd_vertices_merged": len(f.articular_process.vertices),
            "pd_vertices_file": f.articular_process.n_vertices_file,
            "pd_volume_mm3": round(f.articular_process.volume_m3 * 1e9, 2),
            "legacy_nodes": None if f.legacy_fe is None else len(f.legacy_fe.node_ids),
            "legacy_wedges": None if f.legacy_fe is None else len(f.legacy_fe.elem_ids),
            "legacy_attached": None if f.legacy_attached is None else len(f.legacy_attached),
        })
    rigid = {}
    for name, v in p.vertebrae.items():
        rigid[name] = {"whole_vertices": len(v.whole.vertices), "whole_faces": len(v.whole.faces),
                       "whole_volume_mm3": round(v.whole.volume_m3 * 1e9, 1),
                       "body_vertices_file": v.body.n_vertices_file, "body_vertices_merged": len(v.body.vertices),
                       "body_faces": len(v.body.faces), "body_volume_mm3": round(v.body.volume_m3 * 1e9, 1)}
    other = {m.name: {"vertices_file": m.n_vertices_file, "vertices": len(m.vertices), "faces": len(m.faces),
                      "watertight": m.watertight, "inside_out": m.inside_out}
             for m in (p.pelvis, p.humeri["l"], p.humeri["r"])}
    tables = {k: {"entries": len(t.strain), "toe_strain": float(t.strain[np.flatnonzero(t.stress_pa > 0)[0] - 1]),
                  "source": Path(t.source).name} for k, t in p.fibre_tables.items()}
    totals = {
        "discs": len(p.discs),
        "disc_nodes": sum(d["nodes"] for d in discs.values()),
        "disc_free_nodes": sum(d["free_nodes"] for d in discs.values()),
        "hex8": sum(d["hex8"] for d in discs.values()),
        "hex8_an": sum(d["hex8_an"] for d in discs.values()),
        "hex8_np": sum(d["hex8_np"] for d in discs.values()),
        "fibre_strands": sum(d["fibre_strands"] for d in discs.values()),
        "two_point_springs": sum(e["two_point_springs"] for e in ligs.values()),
        "multi_point_strands": sum(e["multi_point_strands"] for e in ligs.values()),
        "facet_surfaces": len(facets),
        "legacy_facet_nodes": sum(f["legacy_nodes"] or 0 for f in facets),
        "legacy_facet_wedges": sum(f["legacy_wedges"] or 0 for f in facets),
    }
    inv = {"geometry_root_vhp": str(geometry_root_vhp), "totals": totals, "discs": discs, "ligaments": ligs,
           "facets": facets, "vertebrae": rigid, "other_meshes": other, "fibre_tables": tables}
    if christophy_root is None:
        inv["muscles"] = {"status": "not requested"}
    else:
        if reference_bodies is None:
            raise ValueError("the muscle inventory needs the reference body table (reference_bodies)")
        inv["christophy_root"] = str(christophy_root)
        inv["muscles"] = _muscle_entry(Path(christophy_root), reference_bodies)
        if inv["muscles"].get("status") == "ok":
            totals["muscle_fascicles"] = inv["muscles"]["fascicles"]
    return inv


def _table(header: list[str], rows: list[list]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def inventory_markdown(inv: dict) -> str:
    """A readable Markdown rendering of :func:`build_inventory`'s dict."""
    t = inv["totals"]
    parts = ["# Input inventory", "",
             f"Geometry: `{inv['geometry_root_vhp']}`. Counted from the imported objects "
             "(`preprocessing.passive.passive_model.load_passive_spine`, `preprocessing.muscles.christophy`).", "",
             "## Totals", "", _table(["item", "count"], [[k, v] for k, v in t.items()]), "",
             "## Discs (NP + 4 AN rings merged by node id)", ""]
    rows = []
    for lv, d in inv["discs"].items():
        rows.append([lv, f"{d['upper']}/{d['lower']}", d["nodes"], d["free_nodes"], d["top_nodes"], d["bottom_nodes"],
                     d["np_an_tie_nodes"], d["hex8_np"], d["hex8_an"], f"{d['volume_np_mm3']:.2f}",
                     f"{d['volume_an_mm3']:.2f}", f"{d['np_volume_fraction']:.3f}"])
    parts += [_table(["disc", "bodies", "nodes", "free", "top", "bottom", "NP/AN tie", "hex8 NP", "hex8 AN",
                      "V_NP [mm³]", "V_AN [mm³]", "NP fraction"], rows), "",
              "## Collagen fibre strands per layer (dorsal/lateral/main)", ""]
    rows = []
    for lv, d in inv["discs"].items():
        rows.append([lv] + [f"{d['fibres'][n]['strands']} ({d['fibres'][n]['dorsal']}/{d['fibres'][n]['lateral']}/"
                            f"{d['fibres'][n]['main']})" for n in FIBRE_LAYERS] + [d["fibre_strands"]])
    parts += [_table(["disc", *FIBRE_LAYERS, "total"], rows), "", "## Ligaments per level", ""]
    rows = []
    for lv, e in inv["ligaments"].items():
        rows.append([lv] + [e["two_point"].get(n, {}).get("springs", 0) for n in AS_NAMES] + [e["two_point_springs"]]
                    + [e["multi_point"].get(n, {}).get("strands", 0) for n in MP_NAMES] + [e["multi_point_strands"]])
    parts += [_table(["level", *AS_NAMES, "2-point springs", *[f"{n} strands" for n in MP_NAMES], "MP strands"], rows),
              "", "## Facet joints", ""]
    rows = [[f["level"], f["side"], f["surface"], f"{f['surface_vertices']}/{f['surface_faces']}",
             f["surface_area_mm2"], f["articular_process"], f["pd_faces"],
             f"{f['legacy_nodes']}/{f['legacy_wedges']}/{f['legacy_attached']}"] for f in inv["facets"]]
    parts += [_table(["level", "side", "inferior facet OBJ", "v/f", "area [mm²]", "PD mesh", "PD faces",
                      "V1.x wedge6 nodes/wedges/attached"], rows), "", "## Vertebra meshes", ""]
    rows = [[n, f"{v['whole_vertices']}/{v['whole_faces']}", f"{v['whole_volume_mm3']:.1f}",
             f"{v['body_vertices_file']}/{v['body_faces']}", v["body_vertices_merged"]]
            for n, v in inv["vertebrae"].items()]
    parts += [_table(["vertebra", "shrink-wrap v/f", "shrink-wrap V [mm³]", "body v/f (file)", "body v merged"], rows),
              "", "## Other meshes", ""]
    rows = [[n, m["vertices"], m["faces"], m["watertight"], m["inside_out"]] for n, m in inv["other_meshes"].items()]
    parts += [_table(["mesh", "vertices", "faces", "closed", "inside-out"], rows), "",
              "## Collagen-fibre tables (L4/5 files, used for every disc)", ""]
    rows = [[k, v["entries"], v["toe_strain"], v["source"]] for k, v in inv["fibre_tables"].items()]
    parts += [_table(["region", "entries", "zero-stress up to strain", "file"], rows), "",
              "## Muscle fascicles (Christophy reference set)", ""]
    m = inv["muscles"]
    if m.get("status") == "ok":
        rows = [[g, c["R"], c["L"], c["R"] + c["L"]] for g, c in m["by_group"].items()]
        rows.append(["total", m["by_side"]["R"], m["by_side"]["L"], m["fascicles"]])
        parts += [f"Source `{m['source']}`.", "", _table(["group", "right", "left", "total"], rows), ""]
        if m["corrections"]:
            parts += ["Side corrections made by the reader:", ""] + [f"* {c}" for c in m["corrections"]] + [""]
    else:
        parts += [f"Not available: {m.get('reason', m.get('status'))}.", ""]
    return "\n".join(parts)


def write_inventory(inv: dict, json_path: str | Path, md_path: str | Path) -> tuple[Path, Path]:
    """Write the inventory atomically as JSON and Markdown."""
    return write_json(json_path, inv), write_text(md_path, inventory_markdown(inv))
