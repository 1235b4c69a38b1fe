"""VTU export of a solid model state for ParaView (meshio), written atomically."""
from __future__ import annotations

from pathlib import Path

import meshio
import numpy as np

from preprocessing.core.fileio import atomic_path

from sim.fe.assembly import SolidModel

# VTK cell names and the permutation from our node order (preprocessing.core.elements) to VTK's.
# VTK_HEXAHEDRON uses the same order as ANSYS/ours. VTK_WEDGE expects the (0,1,2) face normal to
# point away from (3,4,5), the opposite of our convention, so the triangles are reversed.
_VTK = {"hex8": ("hexahedron", np.arange(8)), "wedge6": ("wedge", np.array([0, 2, 1, 3, 5, 4]))}


def write_vtu(path: str | Path, model: SolidModel, x=None, point_data: dict | None = None,
              cell_data: dict | None = None, displacement: bool = True) -> Path:
    """Write the mesh at coordinates ``x`` (default: reference) to ``path`` (.vtu).

    ``point_data`` arrays have n rows, ``cell_data`` arrays ne rows. With ``displacement`` the
    field ``displacement`` = x - X [m] is added so ParaView's "Warp by vector" works; ``material``
    (element material index) is always added. Returns the path.
    """
    path = Path(path)
    x = model.X if x is None else np.asarray(x, dtype=float)
    if x.shape != model.X.shape:
        raise ValueError(f"x has shape {x.shape}, expected {model.X.shape}")
    name, perm = _VTK[model.cell_type]
    pdata = {}
    if displacement:
        pdata["displacement"] = x - model.X
    for key, val in (point_data or {}).items():
        val = np.asarray(val)
        if val.shape[0] != model.n_nodes:
            raise ValueError(f"point_data[{key!r}] has {val.shape[0]} rows, expected {model.n_nodes}")
        pdata[key] = val
    cdata = {"material": [np.asarray(model.material_index, dtype=np.int32)]}
    for key, val in (cell_data or {}).items():
        val = np.asarray(val)
        if val.shape[0] != model.n_elements:
            raise ValueError(f"cell_data[{key!r}] has {val.shape[0]} rows, expected {model.n_elements}")
        cdata[key] = [val]
    mesh = meshio.Mesh(points=x, cells=[(name, np.asarray(model.conn)[:, perm])], point_data=pdata,
                       cell_data=cdata)
    with atomic_path(path, suffix=".vtu") as tmp:
        meshio.write(tmp, mesh, file_format="vtu")
    return path
