"""Unstructured hexahedral mesh of the active elements of one or more voxel gels.

A gel is a structured grid: node positions ``(3, Nx+1, Ny+1, Nz+1)`` and an element mask
``(Nx, Ny, Nz)``. Element (i, j, k) has the corner nodes (i+a, j+b, k+c), a, b, c in {0, 1}.
This module numbers the *active* elements (mask True) and the *active* nodes (corners of at
least one active element) of every gel, gel after gel, and builds the connectivity in the
VTK / XDMF hexahedron node order (:data:`HEX_CORNERS`). Elements and nodes of a gel are
listed in C order of their grid index (i slowest, k fastest).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Corner offsets (a, b, c) of the 8 hexahedron nodes, in VTK_HEXAHEDRON / XDMF
#: "Hexahedron" order: the bottom face (c = 0) counter-clockwise seen from +z, then the top
#: face (c = 1) in the same order.
HEX_CORNERS: tuple[tuple[int, int, int], ...] = (
    (0, 0, 0),
    (1, 0, 0),
    (1, 1, 0),
    (0, 1, 0),
    (0, 0, 1),
    (1, 0, 1),
    (1, 1, 1),
    (0, 1, 1),
)

#: Per-point field shapes beyond the mesh axis: scalar, 3-vector, 3x3 tensor (row-major).
_COMPONENT_SHAPES = {(): "Scalar", (3,): "Vector", (3, 3): "Tensor"}


@dataclass(frozen=True)
class HexMesh:
    """Active elements and nodes of a list of gels, concatenated gel after gel.

    Attributes
    ----------
    connectivity : ndarray of int64, shape (n_cells, 8)
        Rows index the active-node list; columns follow :data:`HEX_CORNERS`.
    cell_gel_id, node_gel_id : ndarray of int32, shapes (n_cells,), (n_nodes,)
        Gel (position in the list of gels) of each cell / node.
    cell_index, node_index : ndarray of int32, shapes (n_cells, 3), (n_nodes, 3)
        Grid index (i, j, k) of each cell / node inside its own gel.
    cell_offsets, node_offsets : ndarray of int64, shape (n_gels + 1,)
        Cells of gel g are rows ``cell_offsets[g]:cell_offsets[g + 1]`` (nodes likewise).
    grid_shapes : ndarray of int64, shape (n_gels, 3)
        Element counts (Nx, Ny, Nz) of each gel's grid.
    """

    connectivity: np.ndarray
    cell_gel_id: np.ndarray
    node_gel_id: np.ndarray
    cell_index: np.ndarray
    node_index: np.ndarray
    cell_offsets: np.ndarray
    node_offsets: np.ndarray
    grid_shapes: np.ndarray

    @property
    def n_gels(self) -> int:
        return int(self.grid_shapes.shape[0])

    @property
    def n_cells(self) -> int:
        return int(self.connectivity.shape[0])

    @property
    def n_nodes(self) -> int:
        return int(self.node_index.shape[0])

    def cell_slice(self, gel: int) -> slice:
        """Rows of gel ``gel`` in the cell arrays."""
        return slice(int(self.cell_offsets[gel]), int(self.cell_offsets[gel + 1]))

    def node_slice(self, gel: int) -> slice:
        """Rows of gel ``gel`` in the node arrays."""
        return slice(int(self.node_offsets[gel]), int(self.node_offsets[gel + 1]))


def as_gel_list(value: Any, what: str) -> list[Any]:
    """Return ``value`` as a list with one entry per gel.

    A list or tuple is taken as one entry per gel; anything else (an array, a mapping, None)
    as the single entry of a one-gel world.
    """
    if isinstance(value, (list, tuple)):
        if not value:
            raise ValueError(f"{what}: the list of gels is empty")
        return list(value)
    return [value]


def active_nodes(mask: np.ndarray) -> np.ndarray:
    """Nodes touching at least one active element.

    Parameters
    ----------
    mask : ndarray of bool, shape (Nx, Ny, Nz)
        Element mask.

    Returns
    -------
    ndarray of bool, shape (Nx+1, Ny+1, Nz+1)
    """
    nx, ny, nz = mask.shape
    nodes = np.zeros((nx + 1, ny + 1, nz + 1), dtype=bool)
    for a, b, c in HEX_CORNERS:
        nodes[a : a + nx, b : b + ny, c : c + nz] |= mask
    return nodes


def _check_mask(mask: Any, gel: int) -> np.ndarray:
    mask = np.asarray(mask)
    if mask.ndim != 3 or mask.dtype != bool:
        raise ValueError(
            f"mask of gel {gel} must be a 3-D bool array (Nx, Ny, Nz), "
            f"got dtype {mask.dtype} and shape {mask.shape}"
        )
    return mask


def build_mesh(masks: Sequence[np.ndarray]) -> HexMesh:
    """Number the active cells and nodes of each gel and build the hexahedron connectivity.

    Parameters
    ----------
    masks : sequence of ndarray of bool, each shape (Nx, Ny, Nz)
        Element masks, one per gel (grids may differ in size).

    Returns
    -------
    HexMesh
    """
    parts: dict[str, list[np.ndarray]] = {
        key: [] for key in ("conn", "cgel", "ngel", "cidx", "nidx")
    }
    cell_offsets, node_offsets, shapes = [0], [0], []
    for gel, raw in enumerate(masks):
        mask = _check_mask(raw, gel)
        nodes = active_nodes(mask)
        node_number = np.full(nodes.shape, -1, dtype=np.int64)
        node_number[nodes] = node_offsets[-1] + np.arange(np.count_nonzero(nodes))
        cells = np.argwhere(mask)
        corners = [cells + np.array(offset) for offset in HEX_CORNERS]
        conn = np.stack([node_number[tuple(c.T)] for c in corners], axis=1)
        parts["conn"].append(conn.reshape(-1, 8))
        parts["cidx"].append(cells.astype(np.int32))
        parts["nidx"].append(np.argwhere(nodes).astype(np.int32))
        parts["cgel"].append(np.full(len(cells), gel, dtype=np.int32))
        parts["ngel"].append(np.full(np.count_nonzero(nodes), gel, dtype=np.int32))
        cell_offsets.append(cell_offsets[-1] + len(cells))
        node_offsets.append(node_offsets[-1] + int(np.count_nonzero(nodes)))
        shapes.append(mask.shape)
    if not shapes:
        raise ValueError("masks: the list of gels is empty")
    return HexMesh(
        connectivity=np.concatenate(parts["conn"]).astype(np.int64),
        cell_gel_id=np.concatenate(parts["cgel"]),
        node_gel_id=np.concatenate(parts["ngel"]),
        cell_index=np.concatenate(parts["cidx"]).reshape(-1, 3),
        node_index=np.concatenate(parts["nidx"]).reshape(-1, 3),
        cell_offsets=np.asarray(cell_offsets, dtype=np.int64),
        node_offsets=np.asarray(node_offsets, dtype=np.int64),
        grid_shapes=np.asarray(shapes, dtype=np.int64).reshape(-1, 3),
    )


def storage_dtype(dtype: np.dtype) -> np.dtype:
    """The dtype a field is stored with, so that ParaView's Xdmf3 reader and meshio agree.

    float32/float64/int32/int64/uint32 are kept; bool and 8/16-bit integers become int32,
    float16 becomes float32, uint64 becomes int64. Other kinds raise ``ValueError``.
    """
    dtype = np.dtype(dtype)
    if dtype.kind == "f":
        return np.dtype(np.float64 if dtype.itemsize == 8 else np.float32)
    if dtype.kind == "b" or (dtype.kind in "iu" and dtype.itemsize < 4):
        return np.dtype(np.int32)
    if dtype.kind == "i":
        return np.dtype(np.int64 if dtype.itemsize == 8 else np.int32)
    if dtype.kind == "u":
        return np.dtype(np.int64 if dtype.itemsize == 8 else np.uint32)
    raise ValueError(f"unsupported field dtype {dtype}: use float, int or bool")


def _gather(
    value: Any, index: np.ndarray, grid_shape: tuple[int, ...], name: str, gel: int
) -> np.ndarray:
    """Pick the rows ``index`` (n, 3) of a grid field with optional leading components."""
    array = np.asarray(value)
    components = array.shape[: array.ndim - 3]
    if array.shape[array.ndim - 3 :] != grid_shape or components not in _COMPONENT_SHAPES:
        raise ValueError(
            f"field {name!r} of gel {gel}: expected shape {grid_shape}, (3, *{grid_shape}) "
            f"or (3, 3, *{grid_shape}), got {array.shape}"
        )
    picked = array[(..., *index.T)]  # components..., n
    picked = np.moveaxis(picked.reshape(-1, index.shape[0]), 0, -1)
    picked = picked.reshape(index.shape[0]) if not components else picked
    return picked.astype(storage_dtype(array.dtype), copy=False)


def gather_points(mesh: HexMesh, positions: Sequence[Any]) -> np.ndarray:
    """Active node coordinates of all gels.

    Parameters
    ----------
    mesh : HexMesh
    positions : sequence of array-like, each shape (3, Nx+1, Ny+1, Nz+1)
        Node positions of each gel (element edge lengths).

    Returns
    -------
    ndarray of float64, shape (n_nodes, 3)
    """
    if len(positions) != mesh.n_gels:
        raise ValueError(f"positions: got {len(positions)} gels, the mesh has {mesh.n_gels}")
    rows = []
    for gel, value in enumerate(positions):
        grid = tuple(int(n) + 1 for n in mesh.grid_shapes[gel])
        array = np.asarray(value, dtype=np.float64)
        if array.shape != (3, *grid):
            raise ValueError(
                f"positions of gel {gel}: expected shape {(3, *grid)}, got {array.shape}"
            )
        index = mesh.node_index[mesh.node_slice(gel)]
        rows.append(array[(slice(None), *index.T)].T)
    return np.ascontiguousarray(np.concatenate(rows), dtype=np.float64)


def gather_fields(
    mesh: HexMesh, fields: Sequence[Mapping[str, Any] | None], center: str
) -> dict[str, np.ndarray]:
    """Concatenate per-gel element (``center="cell"``) or node (``"node"``) fields.

    Parameters
    ----------
    mesh : HexMesh
    fields : sequence of mapping or None, one per gel
        ``name -> array`` with shape grid, (3, *grid) or (3, 3, *grid), where grid is
        (Nx, Ny, Nz) for cells and (Nx+1, Ny+1, Nz+1) for nodes. Every gel must provide the
        same names (None means no fields for every gel).

    Returns
    -------
    dict of str to ndarray
        ``name -> (n, )``, ``(n, 3)`` or ``(n, 9)`` with n = n_cells or n_nodes, in the
        storage dtype of :func:`storage_dtype`.
    """
    if len(fields) != mesh.n_gels:
        raise ValueError(f"{center} fields: got {len(fields)} gels, the mesh has {mesh.n_gels}")
    per_gel = [dict(f or {}) for f in fields]
    names = list(per_gel[0])
    for gel, gel_fields in enumerate(per_gel):
        if set(gel_fields) != set(names):
            raise ValueError(
                f"{center} fields of gel {gel} are {sorted(gel_fields)}, gel 0 has "
                f"{sorted(names)}: every gel must provide the same fields"
            )
    extra = 0 if center == "cell" else 1
    result = {}
    for name in names:
        parts = []
        for gel, gel_fields in enumerate(per_gel):
            grid = tuple(int(n) + extra for n in mesh.grid_shapes[gel])
            rows = mesh.cell_slice(gel) if center == "cell" else mesh.node_slice(gel)
            index = (mesh.cell_index if center == "cell" else mesh.node_index)[rows]
            parts.append(_gather(gel_fields[name], index, grid, name, gel))
        result[name] = np.concatenate(parts)
    return result


def scatter(values: np.ndarray, index: np.ndarray, grid_shape: tuple[int, ...]) -> np.ndarray:
    """Inverse of the gather: put rows back onto a grid (components first).

    Parameters
    ----------
    values : ndarray, shape (n,), (n, 3) or (n, 9)
    index : ndarray of int, shape (n, 3)
    grid_shape : tuple of 3 ints

    Returns
    -------
    ndarray, shape grid_shape, (3, *grid_shape) or (3, 3, *grid_shape)
        Unlisted entries are NaN for float fields and 0 for integer fields.
    """
    n = index.shape[0]
    if values.ndim == 1:
        components: tuple[int, ...] = ()
    elif values.shape[1] == 3:
        components = (3,)
    else:
        components = (3, 3)
    fill = np.nan if values.dtype.kind == "f" else 0
    grid = np.full((*components, *grid_shape), fill, dtype=values.dtype)
    grid[(..., *index.T)] = np.moveaxis(values.reshape(n, -1), 0, -1).reshape(*components, n)
    return grid
