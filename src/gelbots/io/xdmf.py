"""Run output for ParaView: one HDF5 file per run plus an XDMF 3 sidecar; VTU snapshots.

Mesh
----
Every frame is ONE unstructured mesh of hexahedra: the active elements (mask True) of all
gels of the world, concatenated gel after gel (gel 0 first), and the active nodes (corners of
at least one active element), likewise concatenated. The cell field ``gel_id`` tells the gels
apart (ParaView: *Threshold* on ``gel_id``). Inside a gel, elements and nodes are listed in C
order of their grid index (i slowest, k fastest). The node order of each hexahedron is the
VTK_HEXAHEDRON / XDMF ``Hexahedron`` order, as corner offsets (a, b, c) from the element's
grid index (i, j, k) (:data:`gelbots.io.HEX_CORNERS`)::

    0: (0,0,0)  1: (1,0,0)  2: (1,1,0)  3: (0,1,0)     bottom face, c = 0
    4: (0,0,1)  5: (1,0,1)  6: (1,1,1)  7: (0,1,1)     top face, c = 1

The topology is fixed for the whole run and written once; geometry and fields are written per
frame. Units: lengths in undeformed element edges, time in tau0 (``time``) and optionally in
seconds (``time_seconds``).

Output file reference (``<run>.h5``)
------------------------------------
n_gels, n_cells (active elements of all gels), n_nodes (active nodes), n_frames::

    /                                   attributes: format = "gelbots-series",
                                        format_version = 1 (int), hex_node_order (str),
                                        time_units = "tau0", length_units (str),
                                        gel_names (JSON list of str), plus the writer's attrs
    /topology/connectivity              (n_cells, 8) int64: node rows, hex order above
    /topology/cell_gel_id               (n_cells,)   int32: gel of each cell
    /topology/cell_index                (n_cells, 3) int32: (i, j, k) of the cell in its gel
    /topology/node_gel_id               (n_nodes,)   int32: gel of each node
    /topology/node_index                (n_nodes, 3) int32: (i, j, k) of the node in its gel
    /topology/cell_offsets              (n_gels+1,)  int64: cells of gel g are rows
                                                     cell_offsets[g]:cell_offsets[g+1]
    /topology/node_offsets              (n_gels+1,)  int64: same for nodes
    /topology/grid_shape                (n_gels, 3)  int64: (Nx, Ny, Nz) of each gel's grid
    /time                               (n_frames,)  float64: t in tau0, strictly increasing
    /time_seconds                       (n_frames,)  float64: t in s, NaN where not given
    /frames/<k>/                        frame k = 0 .. n_frames-1, <k> zero-padded to 6
                                        digits; attributes time, time_seconds (float64)
    /frames/<k>/geometry                (n_nodes, 3) float64: node positions x, y, z
    /frames/<k>/cell/<name>             (n_cells,), (n_cells, 3) or (n_cells, 9): element
                                        field (scalar, vector, 3x3 tensor row-major)
    /frames/<k>/node/<name>             (n_nodes,), (n_nodes, 3) or (n_nodes, 9): node field

With a solution box (the chemistry stimulus, docs/chemistry.md), its regular grid of
nx x ny x nz cells is a second mesh::

    /solution                           attributes: shape (nx, ny, nz), lower (x, y, z) and
                                        spacing (x, y, z) in Delta0
    /solution/origin_zyx                (3,) float64: lower corner, z, y, x (XDMF order)
    /solution/spacing_zyx               (3,) float64: cell size, z, y, x
    /frames/<k>/solution/<name>         (nz, ny, nx) float64: cell field, x varying fastest
                                        (the transpose of a (nx, ny, nz) array)

Field dtypes are float32, float64, int32, int64 or uint32: bool and 8/16-bit integers are
stored as int32, float16 as float32 and uint64 as int64, because ParaView's Xdmf3 reader has no
exact XDMF name for the small types. The set of fields may differ between frames.

XDMF sidecar (``<run>.xdmf``, same stem, same directory)
--------------------------------------------------------
``Xdmf Version="3.0" / Domain / Grid GridType="Collection" CollectionType="Temporal"`` with one
``Grid GridType="Uniform"`` per frame holding ``Time Value=<t in tau0>``, a ``Topology
TopologyType="Hexahedron"`` (``/topology/connectivity``), a ``Geometry GeometryType="XYZ"``
(``/frames/<k>/geometry``) and one ``Attribute`` per field (``Center="Cell"`` or ``"Node"``;
``AttributeType`` Scalar, Vector or Tensor), plus ``gel_id`` (``/topology/cell_gel_id``). Every
``DataItem`` is a plain ``Format="HDF"`` reference ``<run>.h5:/path``, relative to the sidecar,
so ParaView (Xdmf3 readers) and VisIt read every frame; so do :func:`read_frames` and h5py.
With a solution box the ``Domain`` holds a second temporal collection, ``solution``: per
frame a ``Grid`` with a ``Topology TopologyType="3DCoRectMesh"`` (the box's nodes, ``Dimensions``
nz+1 ny+1 nx+1), a ``Geometry GeometryType="ORIGIN_DXDYDZ"`` (``/solution/origin_zyx``,
``/solution/spacing_zyx``) and one cell ``Attribute`` per field; ParaView shows both
collections as blocks of one dataset (*Extract Block*). (``meshio.xdmf.TimeSeriesReader``
reads one geometry for the whole series: its frames all
have the positions of frame 0.) The sidecar is regenerated from the HDF5 file's content at
every flush (:func:`xdmf_text`). The per-frame datasets are compressed with gzip by default
(:data:`DEFAULT_COMPRESSION`; every HDF5 reader decodes it).

Buffering and crash safety
--------------------------
:meth:`SeriesWriter.append` keeps frames in memory; :meth:`SeriesWriter.flush` writes them.
A flush copies the current HDF5 file to a temporary file beside it, appends the buffered frames
to the copy, fsyncs it and ``os.replace``-s it onto ``<run>.h5``; then it writes the new
sidecar the same way. Files on disk are therefore always complete: a process killed during a
flush leaves the previous HDF5 file and sidecar (and possibly a stale ``.<run>.h5.*.tmp``, which
the next writer on that path removes). Killed between the two replaces, the old sidecar lists a
prefix of the frames in the new HDF5 file, which is still consistent.

Cost: each flush copies the whole file, so flushing every frame costs O(n_frames^2) bytes of
I/O over a run. Buffer several frames per flush (``flush_every``) for long runs; on file
systems with reflinks (btrfs, XFS) the copy (``os.copy_file_range``) is nearly free.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import xml.etree.ElementTree as ET
from collections.abc import Collection, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import h5py
import meshio
import numpy as np

from gelbots.errors import GelbotsInputError
from gelbots.io._mesh import (
    HEX_CORNERS,
    HexMesh,
    as_gel_list,
    build_mesh,
    gather_fields,
    gather_points,
    scatter,
)
from gelbots.io.atomic import atomic_path, atomic_write_text, remove_stale_temporaries

SERIES_FORMAT = "gelbots-series"
SERIES_FORMAT_VERSION = 1
HEX_NODE_ORDER = " ".join(f"({a},{b},{c})" for a, b, c in HEX_CORNERS)
LENGTH_UNITS = "undeformed element edge"
GEL_ID_FIELD = "gel_id"

_TOPOLOGY_DATASETS = (
    "connectivity",
    "cell_gel_id",
    "cell_index",
    "node_gel_id",
    "node_index",
    "cell_offsets",
    "node_offsets",
    "grid_shape",
)
_XDMF_NUMBER_TYPES = {"f": "Float", "i": "Int", "u": "UInt"}
_ATTRIBUTE_TYPES = {1: "Scalar", 3: "Vector", 9: "Tensor"}


def frame_group(index: int) -> str:
    """HDF5 path of frame ``index``: ``/frames/000042``."""
    return f"/frames/{index:06d}"


# --------------------------------------------------------------------------------------------
# HDF5 writing
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SolutionGrid:
    """The regular grid of a solution box (its cells), written as the series' second mesh.

    Attributes
    ----------
    lower : tuple of 3 floats
        Lower corner x, y, z, Delta0 (the gels' frame).
    spacing : tuple of 3 floats
        Cell size along x, y, z, Delta0.
    shape : tuple of 3 ints
        Cells along x, y, z.
    """

    lower: tuple[float, float, float]
    spacing: tuple[float, float, float]
    shape: tuple[int, int, int]


@dataclass(frozen=True)
class _Frame:
    """One buffered frame, already reduced to the active cells and nodes; the solution box's
    cell fields transposed to (nz, ny, nx)."""

    time: float
    time_seconds: float
    geometry: np.ndarray
    cell_fields: dict[str, np.ndarray]
    node_fields: dict[str, np.ndarray]
    solution_fields: dict[str, np.ndarray] = field(default_factory=dict)


def _write_topology(h5: h5py.File, mesh: HexMesh) -> None:
    topology = h5.create_group("topology")
    topology["connectivity"] = mesh.connectivity
    topology["cell_gel_id"] = mesh.cell_gel_id
    topology["cell_index"] = mesh.cell_index
    topology["node_gel_id"] = mesh.node_gel_id
    topology["node_index"] = mesh.node_index
    topology["cell_offsets"] = mesh.cell_offsets
    topology["node_offsets"] = mesh.node_offsets
    topology["grid_shape"] = mesh.grid_shapes


def _write_solution_grid(h5: h5py.File, grid: SolutionGrid) -> None:
    group = h5.create_group("solution")
    group.attrs["shape"] = np.asarray(grid.shape, dtype=np.int64)
    group.attrs["lower"] = np.asarray(grid.lower, dtype=np.float64)
    group.attrs["spacing"] = np.asarray(grid.spacing, dtype=np.float64)
    group["origin_zyx"] = np.asarray(grid.lower[::-1], dtype=np.float64)
    group["spacing_zyx"] = np.asarray(grid.spacing[::-1], dtype=np.float64)


def _write_header(
    h5: h5py.File,
    mesh: HexMesh,
    gel_names: list[str],
    attrs: Mapping[str, Any],
    solution_grid: SolutionGrid | None,
) -> None:
    """Root attributes, topology (and solution grid) and empty time arrays of a new file."""
    h5.attrs["format"] = SERIES_FORMAT
    h5.attrs["format_version"] = SERIES_FORMAT_VERSION
    h5.attrs["hex_node_order"] = HEX_NODE_ORDER
    h5.attrs["time_units"] = "tau0"
    h5.attrs["length_units"] = LENGTH_UNITS
    h5.attrs["gel_names"] = json.dumps(gel_names)
    for key, value in attrs.items():
        h5.attrs[key] = value
    _write_topology(h5, mesh)
    if solution_grid is not None:
        _write_solution_grid(h5, solution_grid)
    for name in ("time", "time_seconds"):
        h5.create_dataset(name, shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(1024,))
    h5.create_group("frames", track_order=True)


#: HDF5 filters of the per-frame datasets: "gzip" (deflate, read by every HDF5 reader,
#: ParaView included), "lzf" (faster, h5py-based readers only) or None.
COMPRESSIONS = ("gzip", "lzf", None)
#: Filter of a new series unless told otherwise.
DEFAULT_COMPRESSION = "gzip"


def _create_dataset(group: h5py.Group, name: str, data: np.ndarray, compression: str | None):
    if compression is None or data.size == 0:
        group.create_dataset(name, data=data)
        return
    options = {"compression_opts": 4} if compression == "gzip" else {}
    # the byte shuffle groups the exponent bytes of the floats, which then compress well
    group.create_dataset(name, data=data, compression=compression, shuffle=True, **options)


def _write_frame(h5: h5py.File, index: int, frame: _Frame, compression: str | None) -> None:
    group = h5.create_group(frame_group(index), track_order=True)
    group.attrs["time"] = frame.time
    group.attrs["time_seconds"] = frame.time_seconds
    _create_dataset(group, "geometry", frame.geometry, compression)
    for center, fields in (("cell", frame.cell_fields), ("node", frame.node_fields)):
        sub = group.create_group(center, track_order=True)
        for name, values in fields.items():
            _create_dataset(sub, name, values, compression)
    if frame.solution_fields:
        sub = group.create_group("solution", track_order=True)
        for name, values in frame.solution_fields.items():
            _create_dataset(sub, name, values, compression)


def _truncate(h5: h5py.File, n_frames: int) -> None:
    """Drop frames ``n_frames`` and later (left by a failed flush or a restart)."""
    for index in range(n_frames, len(h5["time"])):
        path = frame_group(index)
        if path in h5:
            del h5[path]
    for name in ("time", "time_seconds"):
        h5[name].resize((min(n_frames, len(h5[name])),))


def _append_times(h5: h5py.File, frames: Sequence[_Frame]) -> None:
    start = len(h5["time"])
    for name in ("time", "time_seconds"):
        h5[name].resize((start + len(frames),))
        h5[name][start:] = [getattr(frame, name) for frame in frames]


def _copy_file(source: Path, destination: Path) -> None:
    """Copy a file's bytes; uses ``os.copy_file_range`` (reflinks where the file system can)."""
    try:
        with open(source, "rb") as src, open(destination, "wb") as dst:
            remaining = os.fstat(src.fileno()).st_size
            while remaining > 0:
                copied = os.copy_file_range(src.fileno(), dst.fileno(), remaining)
                if copied == 0:
                    raise OSError("copy_file_range made no progress")
                remaining -= copied
    except (AttributeError, OSError):
        shutil.copyfile(source, destination)


# --------------------------------------------------------------------------------------------
# XDMF
# --------------------------------------------------------------------------------------------


def _data_item(parent: ET.Element, h5_name: str, path: str, data) -> None:
    """A ``DataItem`` referencing ``<h5_name>:<path>``; ``data`` (array or h5py dataset)
    gives the shape and dtype."""
    dtype = data.dtype
    ET.SubElement(
        parent,
        "DataItem",
        Dimensions=" ".join(str(n) for n in data.shape),
        DataType=_XDMF_NUMBER_TYPES[dtype.kind],
        Precision=str(dtype.itemsize),
        Format="HDF",
    ).text = f"{h5_name}:{path}"


def _attribute(parent: ET.Element, name: str, center: str, h5_name: str, path: str, data):
    components = 1 if data.ndim == 1 else int(data.shape[1])
    element = ET.SubElement(
        parent, "Attribute", Name=name, AttributeType=_ATTRIBUTE_TYPES[components], Center=center
    )
    _data_item(element, h5_name, path, data)


def _stored_frame(h5: h5py.File, index: int) -> _Frame:
    """Frame ``index`` of an open file, its datasets in place of the arrays (for the sidecar)."""
    group = h5[frame_group(index)]
    time = float(h5["time"][index])
    solution = dict(group["solution"]) if "solution" in group else {}
    return _Frame(
        time, math.nan, group["geometry"], dict(group["cell"]), dict(group["node"]), solution
    )


def _grid_text(h5_name: str, index: int, frame: _Frame, mesh_data: Mapping[str, Any]) -> str:
    """The ``Grid`` element of frame ``index`` as text, indented for its place in the document.

    ``frame`` holds arrays or h5py datasets (only shapes and dtypes are used);
    ``mesh_data`` the topology's ``connectivity`` and ``cell_gel_id`` likewise. A frame's grid
    never changes once it is written.
    """
    connectivity = mesh_data["connectivity"]
    path = frame_group(index)
    grid = ET.Element("Grid", Name=f"frame_{index:06d}", GridType="Uniform")
    ET.SubElement(grid, "Time", Value=repr(float(frame.time)))
    topology = ET.SubElement(
        grid,
        "Topology",
        TopologyType="Hexahedron",
        NumberOfElements=str(connectivity.shape[0]),
        NodesPerElement="8",
    )
    _data_item(topology, h5_name, "/topology/connectivity", connectivity)
    geometry = ET.SubElement(grid, "Geometry", GeometryType="XYZ")
    _data_item(geometry, h5_name, f"{path}/geometry", frame.geometry)
    gel_id = mesh_data["cell_gel_id"]
    _attribute(grid, GEL_ID_FIELD, "Cell", h5_name, "/topology/cell_gel_id", gel_id)
    for center, fields in (("Cell", frame.cell_fields), ("Node", frame.node_fields)):
        for name, data in fields.items():
            _attribute(grid, name, center, h5_name, f"{path}/{center.lower()}/{name}", data)
    ET.indent(grid, level=3)
    return ET.tostring(grid, "unicode")


def _solution_grid_text(h5_name: str, index: int, frame: _Frame, origin) -> str | None:
    """The ``Grid`` element of frame ``index``'s solution box as text (None: the frame has
    no solution fields); ``origin`` is the ``/solution/origin_zyx`` array or dataset."""
    if not frame.solution_fields:
        return None
    path = frame_group(index)
    cells = next(iter(frame.solution_fields.values())).shape  # (nz, ny, nx)
    grid = ET.Element("Grid", Name=f"solution_{index:06d}", GridType="Uniform")
    ET.SubElement(grid, "Time", Value=repr(float(frame.time)))
    ET.SubElement(
        grid,
        "Topology",
        TopologyType="3DCoRectMesh",
        Dimensions=" ".join(str(n + 1) for n in cells),
    )
    geometry = ET.SubElement(grid, "Geometry", GeometryType="ORIGIN_DXDYDZ")
    _data_item(geometry, h5_name, "/solution/origin_zyx", origin)
    _data_item(geometry, h5_name, "/solution/spacing_zyx", origin)  # same shape and dtype
    for name, data in frame.solution_fields.items():
        element = ET.SubElement(grid, "Attribute", Name=name, AttributeType="Scalar", Center="Cell")
        _data_item(element, h5_name, f"{path}/solution/{name}", data)
    ET.indent(grid, level=3)
    return ET.tostring(grid, "unicode")


def _collection(name: str, grids: Sequence[str]) -> str:
    text = f'<Grid Name="{name}" GridType="Collection" CollectionType="Temporal"'
    if grids:
        return text + ">\n      " + "\n      ".join(grids) + "\n    </Grid>"
    return text + " />"


def _xdmf_document(grids: Sequence[tuple[str, str | None]]) -> str:
    """The XDMF 3 document of the frames' grids (:func:`_grid_text`, and
    :func:`_solution_grid_text` where a frame has a solution box): a temporal collection of
    the gels, and one of the box where there is one."""
    collections = [_collection("gelbots", [gels for gels, _ in grids])]
    boxes = [box for _, box in grids if box is not None]
    if boxes:
        collections.append(_collection("solution", boxes))
    return (
        '<?xml version="1.0" encoding="utf-8"?>\n<Xdmf Version="3.0">\n  <Domain>\n    '
        + "\n    ".join(collections)
        + "\n  </Domain>\n</Xdmf>\n"
    )


def _frame_grids(h5_name: str, index: int, frame: _Frame, mesh_data) -> tuple[str, str | None]:
    """The gels' and the solution box's ``Grid`` texts of one frame."""
    return (
        _grid_text(h5_name, index, frame, mesh_data),
        _solution_grid_text(h5_name, index, frame, mesh_data.get("origin_zyx")),
    )


def xdmf_text(h5: h5py.File, h5_name: str) -> str:
    """XDMF 3 description of every frame of an open series file.

    Parameters
    ----------
    h5 : h5py.File
        An open series file (layout in the module docstring).
    h5_name : str
        File name the ``DataItem`` references use (relative to the sidecar's directory).

    Returns
    -------
    str
        The complete XML document.
    """
    mesh_data = _mesh_data(h5)
    return _xdmf_document(
        [_frame_grids(h5_name, k, _stored_frame(h5, k), mesh_data) for k in range(len(h5["time"]))]
    )


def _mesh_data(h5: h5py.File) -> dict[str, Any]:
    """The stored datasets the frames' grids refer to (shapes and dtypes)."""
    data = {name: h5[f"topology/{name}"] for name in ("connectivity", "cell_gel_id")}
    if "solution" in h5:
        data["origin_zyx"] = h5["solution/origin_zyx"]
    return data


def write_xdmf(h5_path: str | os.PathLike[str]) -> Path:
    """(Re)write the XDMF sidecar of a series file from its content, atomically.

    Parameters
    ----------
    h5_path : path-like
        The series HDF5 file.

    Returns
    -------
    pathlib.Path
        The sidecar path (same stem, ``.xdmf``).
    """
    h5_path = Path(h5_path)
    with _open_series(h5_path) as h5:
        text = xdmf_text(h5, h5_path.name)
    xdmf_path = h5_path.with_suffix(".xdmf")
    atomic_write_text(xdmf_path, text)
    return xdmf_path


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------


def _check_field_names(fields: dict[str, np.ndarray], center: str) -> None:
    for name in fields:
        if not isinstance(name, str) or not name or "/" in name or "\0" in name or name == ".":
            raise ValueError(
                f"{center} field name {name!r}: use a non-empty name without '/' or NUL"
            )
        if center == "cell" and name == GEL_ID_FIELD:
            raise ValueError(
                f"cell field name {GEL_ID_FIELD!r} is reserved (written by the writer)"
            )


def _read_mesh(h5: h5py.File) -> HexMesh:
    topology = h5["topology"]
    return HexMesh(
        connectivity=topology["connectivity"][...],
        cell_gel_id=topology["cell_gel_id"][...],
        node_gel_id=topology["node_gel_id"][...],
        cell_index=topology["cell_index"][...],
        node_index=topology["node_index"][...],
        cell_offsets=topology["cell_offsets"][...],
        node_offsets=topology["node_offsets"][...],
        grid_shapes=topology["grid_shape"][...],
    )


def _same_mesh(a: HexMesh, b: HexMesh) -> bool:
    return all(
        np.array_equal(getattr(a, name), getattr(b, name))
        for name in ("connectivity", "cell_index", "node_index", "cell_offsets", "grid_shapes")
    )


@contextlib.contextmanager
def _open_series(path: Path) -> Iterator[h5py.File]:
    """Open a series file read-only; missing, corrupt or foreign files raise GelbotsInputError."""
    if not path.is_file():
        raise GelbotsInputError(f"series file {path} does not exist")
    try:
        h5 = h5py.File(path, "r")
    except OSError as error:
        raise GelbotsInputError(
            f"series file {path} is not a readable HDF5 file: {error}"
        ) from error
    with h5:
        if h5.attrs.get("format") != SERIES_FORMAT:
            raise GelbotsInputError(f"{path} is not a gelbots series file")
        version = int(h5.attrs.get("format_version", -1))
        if version != SERIES_FORMAT_VERSION:
            raise GelbotsInputError(
                f"series file {path} has format_version {version}; this gelbots reads "
                f"version {SERIES_FORMAT_VERSION}"
            )
        yield h5


class SeriesWriter:
    """Append frames of a run to ``<run>.h5`` and keep its ParaView sidecar ``<run>.xdmf``.

    The file layout is documented in the module docstring. Construction writes the file
    (topology, no frames) at once; :meth:`append` buffers a frame in memory, :meth:`flush`
    writes the buffered frames atomically, :meth:`close` (or leaving a ``with`` block, also on
    an exception) flushes.

    Parameters
    ----------
    path : path-like
        The HDF5 file (conventionally ``series.h5`` in the run directory); the sidecar gets
        the same stem and ``.xdmf``. The directory must exist; the name must not contain ':'.
    masks : ndarray of bool (Nx, Ny, Nz), or a sequence of them (one per gel)
        Element masks; the topology is fixed for the whole run.
    gel_names : sequence of str, optional
        Names of the gels (stored in the ``gel_names`` root attribute); default "gel0", ...
    mode : {"w", "a"}
        "w" creates (or replaces) the file. "a" continues an existing series whose topology
        must equal the one built from ``masks``.
    resume_time : float, optional
        Mode "a" only: drop the stored frames with time > ``resume_time`` (tau0), e.g. when a
        run restarts from a checkpoint taken at that time.
    flush_every : int, optional
        Flush automatically once this many frames are buffered (None: only on request).
    compression : {"gzip", "lzf", None}
        HDF5 filter of the per-frame datasets (:data:`COMPRESSIONS`; default
        :data:`DEFAULT_COMPRESSION`): "gzip" is readable by every HDF5 reader (ParaView's
        XDMF reader included), "lzf" only by h5py-based readers; None stores them raw.
    attrs : mapping of str to str, int, float or bool, optional
        Extra root attributes of a new file (mode "w").
    solution_grid : SolutionGrid, optional
        The cells of a solution box, whose fields :meth:`append` then takes
        (``solution_fields``) as the series' second mesh (mode "w"; mode "a" takes the
        file's).

    Examples
    --------
    >>> with SeriesWriter(run / "series.h5", [mask_a, mask_b]) as out:  # doctest: +SKIP
    ...     out.append(t, [x_a, x_b], [{"phi": phi_a}, {"phi": phi_b}])
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        masks: np.ndarray | Sequence[np.ndarray],
        *,
        gel_names: Sequence[str] | None = None,
        mode: Literal["w", "a"] = "w",
        resume_time: float | None = None,
        flush_every: int | None = None,
        compression: str | None = DEFAULT_COMPRESSION,
        attrs: Mapping[str, Any] | None = None,
        solution_grid: SolutionGrid | None = None,
    ) -> None:
        self.path = Path(path)
        self.xdmf_path = self.path.with_suffix(".xdmf")
        self._check_path()
        self.mesh = build_mesh(as_gel_list(masks, "masks"))
        self.gel_names = self._gel_names(gel_names)
        if flush_every is not None and flush_every < 1:
            raise ValueError(f"flush_every must be >= 1 or None, got {flush_every}")
        self.flush_every = flush_every
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {COMPRESSIONS}, got {compression!r}")
        self.compression = compression
        self._attrs = dict(attrs or {})
        self.solution_grid = solution_grid
        self._buffer: list[_Frame] = []
        # XDMF grids (gels, solution box) of the written frames, once known
        self._grids: list[tuple[str, str | None]] = []
        self._closed = False
        self._xdmf_current = False
        if mode not in ("w", "a"):
            raise ValueError(f"mode must be 'w' or 'a', got {mode!r}")
        if mode == "w" and resume_time is not None:
            raise ValueError("resume_time applies to mode 'a' only")
        if mode == "w":
            self._new_file = True
            self._n_written = 0
            self._last_time = -math.inf
        else:
            self._new_file = False
            self._n_written, self._last_time = self._resume(resume_time)
        remove_stale_temporaries(self.path)
        remove_stale_temporaries(self.xdmf_path)
        self._write(force=True)

    # -- properties ---------------------------------------------------------------------------

    @property
    def n_frames(self) -> int:
        """Frames of the series: written plus buffered."""
        return self._n_written + len(self._buffer)

    @property
    def n_buffered(self) -> int:
        """Frames appended but not yet flushed."""
        return len(self._buffer)

    @property
    def closed(self) -> bool:
        return self._closed

    # -- public API ---------------------------------------------------------------------------

    def append(
        self,
        time: float,
        positions: np.ndarray | Sequence[np.ndarray],
        element_fields: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None = None,
        node_fields: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None = None,
        *,
        time_seconds: float | None = None,
        solution_fields: Mapping[str, Any] | None = None,
    ) -> None:
        """Buffer one frame (copied: the caller may reuse its arrays).

        Parameters
        ----------
        time : float
            Simulation time in tau0; must exceed the previous frame's.
        positions : array-like (3, Nx+1, Ny+1, Nz+1), or a sequence of them (one per gel)
            Node positions in element edges (inactive nodes are ignored).
        element_fields : mapping of str to array-like, or a sequence of mappings (one per gel)
            Element fields of shape (Nx, Ny, Nz), (3, Nx, Ny, Nz) or (3, 3, Nx, Ny, Nz), e.g.
            phi, p_U, mean_stretch, T, region, volume. Every gel must give the same names.
        node_fields : mapping or sequence of mappings, optional
            Node fields of shape (Nx+1, Ny+1, Nz+1), (3, ...) or (3, 3, ...), e.g. velocity,
            contact.
        time_seconds : float, optional
            The same time in seconds (stored as NaN when omitted).
        solution_fields : mapping of str to array-like (nx, ny, nz), optional
            Cell fields of the solution box (the writer's ``solution_grid``), e.g. reagent,
            heating.
        """
        self._check_open()
        time = float(time)
        if not time > self._last_time:
            raise ValueError(
                f"frame time {time} must be greater than the previous frame's {self._last_time}"
            )
        frame = self._make_frame(time, positions, element_fields, node_fields, time_seconds)
        if solution_fields:
            frame = replace(frame, solution_fields=self._solution_fields(solution_fields))
        self._buffer.append(frame)
        self._last_time = time
        if self.flush_every is not None and len(self._buffer) >= self.flush_every:
            self.flush()

    def flush(self) -> None:
        """Write the buffered frames; the files on disk stay complete even if this fails.

        On an exception the buffered frames are kept, so a later flush can retry.
        """
        self._check_open()
        self._write(force=False)

    def close(self) -> None:
        """Flush and close; further appends raise. Calling it again does nothing."""
        if self._closed:
            return
        self.flush()
        self._closed = True

    def __enter__(self) -> SeriesWriter:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    # -- internals ----------------------------------------------------------------------------

    def _check_path(self) -> None:
        if ":" in self.path.name:
            raise GelbotsInputError(f"series file name {self.path.name!r} must not contain ':'")
        if not self.path.parent.is_dir():
            raise GelbotsInputError(f"directory {self.path.parent} of the series does not exist")

    def _gel_names(self, names: Sequence[str] | None) -> list[str]:
        if names is None:
            return [f"gel{g}" for g in range(self.mesh.n_gels)]
        names = [str(name) for name in names]
        if len(names) != self.mesh.n_gels:
            raise ValueError(f"gel_names: got {len(names)} names for {self.mesh.n_gels} gels")
        return names

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"series writer for {self.path} is closed")

    def _resume(self, resume_time: float | None) -> tuple[int, float]:
        """Check an existing file for mode "a"; return the frames to keep and the last time."""
        with _open_series(self.path) as h5:
            if not _same_mesh(_read_mesh(h5), self.mesh):
                raise GelbotsInputError(
                    f"series file {self.path}: its topology differs from the given masks"
                )
            times = h5["time"][...]
            if "solution" in h5:
                attrs = h5["solution"].attrs
                self.solution_grid = SolutionGrid(
                    tuple(float(v) for v in attrs["lower"]),
                    tuple(float(v) for v in attrs["spacing"]),
                    tuple(int(v) for v in attrs["shape"]),
                )
        if resume_time is not None:
            times = times[times <= resume_time]
        return len(times), float(times[-1]) if len(times) else -math.inf

    def _make_frame(self, time, positions, element_fields, node_fields, time_seconds) -> _Frame:
        n_gels = self.mesh.n_gels
        geometry = gather_points(self.mesh, as_gel_list(positions, "positions"))
        cells = gather_fields(self.mesh, self._per_gel(element_fields, n_gels), "cell")
        nodes = gather_fields(self.mesh, self._per_gel(node_fields, n_gels), "node")
        _check_field_names(cells, "cell")
        _check_field_names(nodes, "node")
        seconds = math.nan if time_seconds is None else float(time_seconds)
        return _Frame(time, seconds, geometry, cells, nodes)

    def _solution_fields(self, fields: Mapping[str, Any]) -> dict[str, np.ndarray]:
        if self.solution_grid is None:
            raise ValueError("solution_fields given, but the writer has no solution_grid")
        stored = {}
        for name, values in fields.items():
            values = np.asarray(values, dtype=np.float64)
            if values.shape != tuple(self.solution_grid.shape):
                raise ValueError(
                    f"solution field {name!r} has shape {values.shape}, the grid "
                    f"{tuple(self.solution_grid.shape)}"
                )
            stored[str(name)] = np.ascontiguousarray(values.T)  # x fastest (XDMF order)
        _check_field_names(stored, "solution")
        return stored

    @staticmethod
    def _per_gel(fields: Any, n_gels: int) -> list[Any]:
        if fields is None:
            return [None] * n_gels
        return as_gel_list(fields, "fields")

    def _write(self, force: bool) -> None:
        """Write the buffer into a copy of the file, replace the file, then the sidecar."""
        if not self._buffer and not force:
            if not self._xdmf_current:
                write_xdmf(self.path)
                self._xdmf_current = True
            return
        with atomic_path(self.path) as temporary:
            if not self._new_file:
                _copy_file(self.path, temporary)
            with h5py.File(temporary, "w" if self._new_file else "a") as h5:
                if self._new_file:
                    _write_header(h5, self.mesh, self.gel_names, self._attrs, self.solution_grid)
                _truncate(h5, self._n_written)
                for offset, frame in enumerate(self._buffer):
                    _write_frame(h5, self._n_written + offset, frame, self.compression)
                _append_times(h5, self._buffer)
                # the grids of frames already described are reused: a flush costs its new
                # frames, not the whole series (after a resume they are read once)
                known = len(self._grids) if len(self._grids) == self._n_written else 0
                name = self.path.name
                mesh_data = _mesh_data(h5)
                self._grids[known:] = [
                    _frame_grids(name, k, _stored_frame(h5, k), mesh_data)
                    for k in range(known, self._n_written)
                ] + [
                    _frame_grids(name, self._n_written + k, frame, mesh_data)
                    for k, frame in enumerate(self._buffer)
                ]
                text = _xdmf_document(self._grids)
        self._new_file = False
        self._n_written += len(self._buffer)
        self._buffer.clear()
        self._xdmf_current = False
        atomic_write_text(self.xdmf_path, text)
        self._xdmf_current = True


# --------------------------------------------------------------------------------------------
# Reading back
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GelFrame:
    """One gel of one frame, put back onto its structured grid.

    Attributes
    ----------
    name : str
    mask : ndarray of bool, shape (Nx, Ny, Nz)
    node_mask : ndarray of bool, shape (Nx+1, Ny+1, Nz+1)
        Active nodes.
    positions : ndarray of float64, shape (3, Nx+1, Ny+1, Nz+1)
        NaN at inactive nodes.
    element_fields, node_fields : dict of str to ndarray
        Grid-shaped fields (components first); NaN (float) or 0 (integer) where inactive.
    """

    name: str
    mask: np.ndarray
    node_mask: np.ndarray
    positions: np.ndarray
    element_fields: dict[str, np.ndarray] = field(default_factory=dict)
    node_fields: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass(frozen=True)
class SeriesFrame:
    """One frame of a series: times and the gels.

    Attributes
    ----------
    time : float
        tau0.
    time_seconds : float
        s (NaN when not recorded).
    gels : list of GelFrame
    """

    time: float
    time_seconds: float
    gels: list[GelFrame]


def read_times(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """Frame times of a series file.

    Returns
    -------
    time, time_seconds : ndarray of float64, shape (n_frames,)
        In tau0 and in seconds (NaN where not recorded).
    """
    with _open_series(Path(path)) as h5:
        return h5["time"][...], h5["time_seconds"][...]


def _gel_frame(
    group: h5py.Group, mesh: HexMesh, gel: int, name: str, fields: Collection[str] | None = None
) -> GelFrame:
    """Gel ``gel`` of one frame group on its grid; only the cell and node fields named in
    ``fields`` (None: all of them)."""
    cells, nodes = mesh.cell_slice(gel), mesh.node_slice(gel)
    grid = tuple(int(n) for n in mesh.grid_shapes[gel])
    node_grid = tuple(n + 1 for n in grid)
    cell_index, node_index = mesh.cell_index[cells], mesh.node_index[nodes]
    mask = scatter(np.ones(len(cell_index), dtype=bool), cell_index, grid)
    node_mask = scatter(np.ones(len(node_index), dtype=bool), node_index, node_grid)
    positions = scatter(group["geometry"][nodes], node_index, node_grid)

    def read(kind: str, rows: slice, index: np.ndarray, shape: tuple) -> dict:
        stored = group[kind]
        wanted = stored.keys() if fields is None else [k for k in fields if k in stored]
        return {k: scatter(stored[k][rows], index, shape) for k in wanted}

    elements = read("cell", cells, cell_index, grid)
    node_fields = read("node", nodes, node_index, node_grid)
    return GelFrame(name, mask, node_mask, positions, elements, node_fields)


def read_frame(path: str | os.PathLike[str], index: int) -> SeriesFrame:
    """Read frame ``index`` of a series file back onto the gels' grids.

    Parameters
    ----------
    path : path-like
        The series HDF5 file.
    index : int
        Frame number, 0 <= index < n_frames (negative counts from the end).

    Returns
    -------
    SeriesFrame
    """
    with _open_series(Path(path)) as h5:
        n_frames = len(h5["time"])
        if not -n_frames <= index < n_frames:
            raise IndexError(f"frame {index} out of range: {path} has {n_frames} frames")
        index %= n_frames
        mesh = _read_mesh(h5)
        names = json.loads(h5.attrs["gel_names"])
        group = h5[frame_group(index)]
        gels = [_gel_frame(group, mesh, g, names[g]) for g in range(mesh.n_gels)]
        return SeriesFrame(float(h5["time"][index]), float(h5["time_seconds"][index]), gels)


def read_frames(
    path: str | os.PathLike[str], fields: Collection[str] | None = None
) -> list[SeriesFrame]:
    """Every frame of a series file, in order (as :func:`read_frame`, the file opened once).

    Parameters
    ----------
    path : path-like
        The series HDF5 file.
    fields : collection of str, optional
        Read only the cell and node fields of these names (positions are always read);
        default: all fields.

    Returns
    -------
    list of SeriesFrame
    """
    with _open_series(Path(path)) as h5:
        mesh = _read_mesh(h5)
        names = json.loads(h5.attrs["gel_names"])
        times, seconds = h5["time"][...], h5["time_seconds"][...]
        return [
            SeriesFrame(
                float(times[k]),
                float(seconds[k]),
                [
                    _gel_frame(h5[frame_group(k)], mesh, g, names[g], fields)
                    for g in range(mesh.n_gels)
                ],
            )
            for k in range(len(times))
        ]


# --------------------------------------------------------------------------------------------
# VTU snapshot
# --------------------------------------------------------------------------------------------


def write_vtu_snapshot(
    path: str | os.PathLike[str],
    positions: np.ndarray | Sequence[np.ndarray],
    mask: np.ndarray | Sequence[np.ndarray],
    element_fields: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None = None,
    node_fields: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None = None,
) -> Path:
    """Write one frame as a VTK unstructured grid (``.vtu``, via meshio), atomically.

    Same mesh as the series (active elements, hex order of the module docstring, gels
    concatenated with a ``gel_id`` cell field); single gel or sequences, one entry per gel.

    Parameters
    ----------
    path : path-like
        Output file (written as VTU whatever its extension).
    positions : array-like (3, Nx+1, Ny+1, Nz+1) or a sequence of them
        Node positions in element edges.
    mask : ndarray of bool (Nx, Ny, Nz) or a sequence of them
        Element masks.
    element_fields, node_fields : mapping or sequence of mappings, optional
        As in :meth:`SeriesWriter.append`.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    path = Path(path)
    mesh = build_mesh(as_gel_list(mask, "mask"))
    points = gather_points(mesh, as_gel_list(positions, "positions"))
    per_gel = SeriesWriter._per_gel
    cells = gather_fields(mesh, per_gel(element_fields, mesh.n_gels), "cell")
    nodes = gather_fields(mesh, per_gel(node_fields, mesh.n_gels), "node")
    _check_field_names(cells, "cell")
    cell_data = {GEL_ID_FIELD: [mesh.cell_gel_id]} | {k: [v] for k, v in cells.items()}
    snapshot = meshio.Mesh(
        points, [("hexahedron", mesh.connectivity)], point_data=nodes, cell_data=cell_data
    )
    with atomic_path(path) as temporary:
        meshio.write(temporary, snapshot, file_format="vtu")
    return path
