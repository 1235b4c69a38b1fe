"""Readers for the ANSYS-style FE files of the VHP disc and legacy facet meshes
(``FE/LSS_20200529/`` of RemusR9/artisynth_lumbosacralSpineModel; format as read by ArtiSynth's
``AnsysReader`` and ``MyImportFunctions.java``).

* ``.node``  — ``id x y z [ignored …]``, ids 1-based, not necessarily contiguous, metres.
* ``.elem``  — 14 integer columns ``I J K L M N O P MAT TYPE REAL SECNUM ESYS ELEM_ID``; node ids ≤ 0
  (the ``0 0`` padding of wedges) and repeated ids are dropped; 8 unique nodes = hex8, 6 = wedge6.
* node-set ``.txt`` and ``_RB.txt`` — whitespace separated node ids of one ``.node`` file.
* ``.fiber`` — count, one strand of node ids per line, ``end``, summed length [m].

Every reader raises :class:`~preprocessing.core.errors.LSSInputError` naming the file, the line (or the
element id) and what was expected: for text that is not UTF-8 (a BOM is accepted), empty files, short or
non-numeric lines, coordinates that are not finite or beyond the model's size (``MAX_COORDINATE_M``),
duplicate node / element / node-set ids and fibre strands, dangling node ids, wrong counts, and a file cut
inside its last value (``check_last_line_complete``; the ``.fiber`` summed length is also checked
against the strands when the nodes are given). Element orientation is checked with the exact Jacobian at the
corners and at the Gauss points: the disc files are right-handed in file order (measured on every disc hex), so a
non-positive Jacobian is a data error, never silently flipped.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from preprocessing.core.elements import REFERENCE_ELEMENTS, REFERENCE_NODES, REFERENCE_SHAPES, ReferenceElement
from preprocessing.core.errors import (MAX_COORDINATE_M, LSSInputError, check_coordinates, check_last_line_complete,
                                       parse_floats, parse_ints, read_lines)

ELEM_COLUMNS = 14
CELL_TYPES = {8: "hex8", 6: "wedge6"}
CELL_NODES = {"hex8": 8, "wedge6": 6}
#: tolerance between a .fiber file's stored total length and the polyline sum [m]. The files store
#: the total rounded to 4–6 significant digits (e.g. "1.5395"), so 1e-4 m is the honest bound.
FIBRE_LENGTH_TOL_M = 1e-4


# ----------------------------------------------------------------------------------------------
# contract type
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class FEPart:
    """One FE mesh read from a ``.node``/``.elem`` pair (positions in m, indices 0-based)."""

    name: str
    node_ids: np.ndarray     # (n,) int64 file ids
    coords: np.ndarray       # (n, 3) float64 [m]
    elem_ids: np.ndarray     # (ne,) int64 file ids
    conn: np.ndarray         # (ne, k) int64 indices into coords
    cell_type: str           # "hex8" | "wedge6"
    source: str              # the .elem path (the .node path is the same stem)

    @property
    def volumes_m3(self) -> np.ndarray:
        """Exact element volumes [m^3] (2x2x2 Gauss for hex8, 3x2 for wedge6)."""
        return element_volumes(self.coords, self.conn, self.cell_type)

    @property
    def volume_m3(self) -> float:
        return float(self.volumes_m3.sum())

    def index_of(self, ids: np.ndarray) -> np.ndarray:
        """0-based indices of file node ids (all must exist)."""
        return _lookup(self.node_ids, np.asarray(ids, dtype=np.int64))


@dataclass(frozen=True, eq=False)
class NodeTable:
    ids: np.ndarray          # (n,) int64, file order
    coords: np.ndarray       # (n, 3) [m]
    lines: np.ndarray        # (n,) 1-based line numbers
    source: str


@dataclass(frozen=True, eq=False)
class ElemTable:
    elem_ids: np.ndarray     # (ne,) int64
    node_ids: np.ndarray     # (ne, k) int64 file node ids (after dropping padding/repeats)
    cell_type: str
    lines: np.ndarray        # (ne,) line numbers
    source: str


@dataclass(frozen=True, eq=False)
class FibreFile:
    strand_ids: np.ndarray   # (c, p) int64 file node ids
    total_length_m: float    # last line of the file
    source: str


# ----------------------------------------------------------------------------------------------
# readers
# ----------------------------------------------------------------------------------------------
def _token_lines(path: Path):
    """(line, tokens) of every non-blank line of a complete whitespace-separated file."""
    lines = read_lines(path)
    check_last_line_complete(lines)
    for line in lines:
        toks = line.text.split()
        if toks:
            yield line, toks


def read_node_file(path: str | Path) -> NodeTable:
    """Read an ANSYS ``.node`` list. Errors: short lines, non-numeric values, ids ≤ 0, duplicate ids,
    coordinates not finite or beyond the model's size (|x| > MAX_COORDINATE_M), a file cut inside its last value."""
    path = Path(path)
    ids, xyz, nums = [], [], []
    seen: dict[int, int] = {}
    for line, toks in _token_lines(path):
        if len(toks) < 4:
            raise line.error(f"{len(toks)} columns", expected="'id x y z' (4 columns)")
        (i,) = parse_ints(line, toks[:1], "an integer node id")
        x = parse_floats(line, toks[1:4], "coordinates x y z in m")
        check_coordinates(line, x, "node coordinate")
        if i <= 0:
            raise line.error(f"node id {i}", expected="a positive node id")
        if i in seen:
            raise line.error(f"duplicate node id {i} (first on line {seen[i]})", expected="unique node ids")
        seen[i] = line.number
        ids.append(i)
        xyz.append(x)
        nums.append(line.number)
    if not ids:
        raise LSSInputError(path, "no nodes", expected="at least one 'id x y z' line")
    coords = np.asarray(xyz, dtype=float)
    return NodeTable(np.asarray(ids, dtype=np.int64), coords, np.asarray(nums), str(path))


def read_elem_file(path: str | Path) -> ElemTable:
    """Read an ANSYS ``.elem`` list of hex8 or wedge6 elements (one cell type per file)."""
    path = Path(path)
    eids, conn, nums = [], [], []
    cell_type = None
    seen: dict[int, int] = {}
    for line, toks in _token_lines(path):
        vals = parse_ints(line, toks, "integer columns")
        if len(vals) < ELEM_COLUMNS:
            raise line.error(f"{len(vals)} columns",
                             expected=f"{ELEM_COLUMNS} integer columns 'I J K L M N O P MAT TYPE REAL SECNUM ESYS "
                                      "ELEM_ID' (continuation lines of >8-node elements are not supported)")
        if len(vals) > ELEM_COLUMNS:
            raise line.error(f"{len(vals)} columns", expected=f"{ELEM_COLUMNS} integer columns")
        eid = vals[13]
        if eid <= 0:
            raise line.error(f"element id {eid}", expected="a positive element id")
        if eid in seen:
            raise line.error(f"duplicate element id {eid} (first on line {seen[eid]})", expected="unique element ids")
        seen[eid] = line.number
        nodes = []
        for n in vals[:8]:
            if n > 0 and n not in nodes:
                nodes.append(n)
        ct = CELL_TYPES.get(len(nodes))
        if ct is None:
            raise LSSInputError(path, f"{len(nodes)} distinct node ids {nodes}", line=line.number,
                                location=f"element {eid}", expected="8 (hex8) or 6 (wedge6, padded with '0 0')")
        if cell_type is None:
            cell_type = ct
        elif ct != cell_type:
            raise LSSInputError(path, f"{ct} element in a {cell_type} file", line=line.number,
                                location=f"element {eid}", expected=f"only {cell_type} elements")
        eids.append(eid)
        conn.append(nodes)
        nums.append(line.number)
    if not eids:
        raise LSSInputError(path, "no elements", expected="at least one element line")
    return ElemTable(np.asarray(eids, dtype=np.int64), np.asarray(conn, dtype=np.int64), cell_type,
                     np.asarray(nums), str(path))


def read_id_list(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Whitespace-separated positive integer ids of a node-set file; returns (ids, line numbers)."""
    path = Path(path)
    ids, nums = [], []
    seen: dict[int, int] = {}
    for line, toks in _token_lines(path):
        for v in parse_ints(line, toks, "integer node ids"):
            if v <= 0:
                raise line.error(f"node id {v}", expected="a positive node id")
            if v in seen:
                raise line.error(f"duplicate node id {v} (first on line {seen[v]})", expected="unique node ids")
            seen[v] = line.number
            ids.append(v)
            nums.append(line.number)
    if not ids:
        raise LSSInputError(path, "empty node set", expected="at least one node id")
    return np.asarray(ids, dtype=np.int64), np.asarray(nums)


def read_node_set(path: str | Path, nodes: NodeTable | FEPart | None = None) -> np.ndarray:
    """Node ids of a node-set ``.txt`` (or ``_RB.txt``) file, checked against ``nodes`` if given."""
    ids, nums = read_id_list(path)
    if nodes is not None:
        _check_ids(Path(path), ids, nums, nodes)
    return ids


def read_fibre_file(path: str | Path, nodes: NodeTable | FEPart | None = None,
                    points_per_fibre: int | None = 7, check_length: bool = True) -> FibreFile:
    """Read a ``.fiber`` file (count, strands, ``end``, summed length [m]).

    With ``nodes``, the ids are checked against them and (``check_length``) the stored summed length
    against the polyline lengths of the strands (within FIBRE_LENGTH_TOL_M; this also catches a file
    cut inside its last value; the disc loader checks it itself after its rim checks). A strand listed twice is an error (it would double that fibre's stiffness).
    """
    path = Path(path)
    lines = [ln for ln in read_lines(path) if ln.text.strip()]
    head = lines[0]
    toks = head.text.split()
    if len(toks) != 1:
        raise head.error(f"{len(toks)} values on the count line", expected="one integer (number of fibres)")
    (count,) = parse_ints(head, toks, "the number of fibres")
    if count <= 0:
        raise head.error(f"fibre count {count}", expected="a positive number of fibres")
    body = lines[1:]
    end_at = next((k for k, ln in enumerate(body) if ln.text.strip().lower() == "end"), None)
    if end_at is None:
        raise LSSInputError(path, "no 'end' line", expected=f"{count} fibre lines followed by 'end' and the summed length")
    if end_at != count:
        where = body[end_at].number
        raise LSSInputError(path, f"{end_at} fibre lines before 'end' but the header (line {head.number}) says {count}",
                            line=where, expected=f"{count} fibre lines")
    strands = []
    first_of: dict[tuple[int, ...], int] = {}
    for ln in body[:count]:
        ids = parse_ints(ln, ln.text.replace(",", " ").split(), "integer node ids")
        key = tuple(ids)
        if key in first_of:
            raise ln.error(f"duplicate fibre: the same node ids as line {first_of[key]}", expected="each fibre once")
        first_of[key] = ln.number
        if points_per_fibre is not None and len(ids) != points_per_fibre:
            raise ln.error(f"fibre with {len(ids)} points", expected=f"{points_per_fibre} node ids (one per axial layer)")
        if strands and len(ids) != len(strands[0]):
            raise ln.error(f"fibre with {len(ids)} points", expected=f"{len(strands[0])} like the first fibre")
        strands.append(ids)
    rest = body[count + 1:]
    if len(rest) != 1:
        where = rest[1].number if len(rest) > 1 else body[end_at].number
        raise LSSInputError(path, f"{len(rest)} lines after 'end'", line=where,
                            expected="exactly one line with the summed fibre length [m]")
    ltoks = rest[0].text.split()
    if len(ltoks) != 1:
        raise rest[0].error(f"{len(ltoks)} values", expected="one number (summed fibre length in m)")
    (total,) = parse_floats(rest[0], ltoks, "the summed fibre length in m")
    rest[0].check(total, "summed fibre length", lo=0.0, lo_open=True, hi=count * 2 * MAX_COORDINATE_M, unit="m")
    arr = np.asarray(strands, dtype=np.int64)
    if nodes is not None:
        line_of = np.repeat([ln.number for ln in body[:count]], arr.shape[1])
        _check_ids(path, arr.ravel(), line_of, nodes)
    if nodes is not None and check_length:
        known, coords = (nodes.node_ids, nodes.coords) if isinstance(nodes, FEPart) else (nodes.ids, nodes.coords)
        pts = coords[_lookup(known, arr)]
        polyline = float(np.linalg.norm(np.diff(pts, axis=1), axis=2).sum())
        if abs(polyline - total) > FIBRE_LENGTH_TOL_M:
            raise rest[0].error(f"stored summed length {total} m but the fibres sum to {polyline:.6f} m",
                                expected=f"the summed fibre length within {FIBRE_LENGTH_TOL_M:g} m (a cut file "
                                         "or a changed strand shows here)")
    return FibreFile(arr, float(total), str(path))


def read_fe_part(node_path: str | Path, elem_path: str | Path, name: str | None = None) -> FEPart:
    """Read a ``.node``/``.elem`` pair into an :class:`FEPart` and check every element's orientation.

    Raises for dangling node ids (naming the element) and for any element with a non-positive
    Jacobian at a corner or Gauss point (naming the element id); nothing is flipped.
    """
    nodes = read_node_file(node_path)
    elems = read_elem_file(elem_path)
    flat = elems.node_ids.ravel()
    idx = _lookup(nodes.ids, flat, missing=-1)
    if np.any(idx < 0):
        k = int(np.flatnonzero(idx < 0)[0])
        e = k // elems.node_ids.shape[1]
        raise LSSInputError(elems.source, f"node id {int(flat[k])} not in {Path(nodes.source).name}",
                            line=int(elems.lines[e]), location=f"element {int(elems.elem_ids[e])}",
                            expected=f"node ids defined in {nodes.source}")
    conn = idx.reshape(elems.node_ids.shape)
    check_orientation(nodes.coords, conn, elems.cell_type, elems.elem_ids, elems.source, elems.lines)
    return FEPart(name=name or Path(elem_path).stem, node_ids=nodes.ids, coords=nodes.coords,
                  elem_ids=elems.elem_ids, conn=conn, cell_type=elems.cell_type, source=elems.source)


# ----------------------------------------------------------------------------------------------
# geometry of hex8 / wedge6
# ----------------------------------------------------------------------------------------------
def _corner_derivatives(ref: ReferenceElement) -> np.ndarray:
    """dN_a/dxi_k at the element's own nodes (k, k, 3)."""
    return REFERENCE_SHAPES[ref.name](REFERENCE_NODES[ref.name])[1]


def jacobian_dets(coords: np.ndarray, conn: np.ndarray, cell_type: str, where: str = "gauss") -> np.ndarray:
    """Jacobian determinants (ne, g) at the Gauss points or the corners (``where='corner'``) of the
    reference elements of :mod:`preprocessing.core.elements`."""
    if cell_type not in REFERENCE_ELEMENTS:
        raise ValueError(f"unknown cell type {cell_type!r}")
    ref = REFERENCE_ELEMENTS[cell_type]
    dN = ref.dN if where == "gauss" else _corner_derivatives(ref)
    J = np.einsum("gak,eai->egik", dN, coords[conn])             # (ne, g, 3, 3)  dx_i/dxi_k
    return np.linalg.det(J)


def element_volumes(coords: np.ndarray, conn: np.ndarray, cell_type: str) -> np.ndarray:
    """Exact volumes [m^3]: trilinear hex by 2x2x2 Gauss, linear wedge by 3-point triangle x 2-point Gauss."""
    det = jacobian_dets(coords, conn, cell_type, "gauss")
    w = REFERENCE_ELEMENTS[cell_type].gauss_weights
    if np.all(w == w[0]):     # equal weights (hex8, wedge6): pairwise sum, then the weight (no BLAS dot order)
        return det.sum(axis=1) * w[0]
    return det @ w


def check_orientation(coords: np.ndarray, conn: np.ndarray, cell_type: str, elem_ids: np.ndarray,
                      source: str, lines: np.ndarray | None = None) -> None:
    """Raise LSSInputError for the first element with a non-positive Jacobian (corner or Gauss point)."""
    bad = (jacobian_dets(coords, conn, cell_type, "corner") <= 0).any(axis=1)
    bad |= (jacobian_dets(coords, conn, cell_type, "gauss") <= 0).any(axis=1)
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        vol = float(element_volumes(coords, conn[k:k + 1], cell_type)[0])
        raise LSSInputError(source, f"{cell_type} element is inverted or degenerate in file order "
                                    f"(volume {vol * 1e9:.4g} mm^3; {int(bad.sum())} such element(s))",
                            line=None if lines is None else int(lines[k]), location=f"element {int(elem_ids[k])}",
                            expected="a positive Jacobian at every corner and Gauss point (right-handed node order)")


# ----------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------
def _lookup(sorted_or_not_ids: np.ndarray, query: np.ndarray, missing: int | None = None) -> np.ndarray:
    """Indices of ``query`` ids in ``ids`` (any order). Missing ids give ``missing`` or raise KeyError."""
    ids = np.asarray(sorted_or_not_ids)
    order = np.argsort(ids, kind="stable")
    pos = np.searchsorted(ids[order], query)
    pos = np.clip(pos, 0, len(ids) - 1)
    found = ids[order][pos] == query
    out = order[pos].astype(np.int64)
    if not np.all(found):
        if missing is None:
            raise KeyError(int(query[~found][0]))
        out[~found] = missing
    return out


def _check_ids(path: Path, ids: np.ndarray, line_of: np.ndarray, nodes: NodeTable | FEPart) -> None:
    if isinstance(nodes, FEPart):
        known, node_file = nodes.node_ids, Path(nodes.source).with_suffix(".node")
    else:
        known, node_file = nodes.ids, Path(nodes.source)
    idx = _lookup(known, ids, missing=-1)
    if np.any(idx < 0):
        k = int(np.flatnonzero(idx < 0)[0])
        raise LSSInputError(path, f"node id {int(ids[k])} not in {node_file.name}", line=int(line_of[k]),
                            expected=f"node ids defined in {node_file}")
