"""Tests of gelbots.io: series files for ParaView, VTU snapshots, checkpoints, run dirs."""

from __future__ import annotations

import json
import os
import re
import stat
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import meshio
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import gelbots
import gelbots.io.xdmf as xdmf_module
from gelbots.errors import GelbotsInputError
from gelbots.io import (
    CHECKPOINT_SCHEMA_VERSION,
    DEFAULT_COMPRESSION,
    SeriesWriter,
    atomic_open,
    atomic_write_json,
    atomic_write_text,
    checkpoint_name,
    create_run_dir,
    latest_checkpoint,
    load_checkpoint,
    read_frame,
    read_times,
    save_checkpoint,
    write_json,
    write_meta,
    write_vtu_snapshot,
)

# VTK_HEXAHEDRON corner order, written out independently of the package constant.
VTK_HEX = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]

# --------------------------------------------------------------------------------------------
# Two gels: a 2x2x2 box and an L-shaped 3x2x1 mask (4 elements, 20 active nodes)
# --------------------------------------------------------------------------------------------

BOX = np.ones((2, 2, 2), dtype=bool)
L_SHAPE = np.zeros((3, 2, 1), dtype=bool)
L_SHAPE[:, 0, 0] = True
L_SHAPE[0, :, 0] = True
MASKS = [BOX, L_SHAPE]
N_CELLS = 8 + 4
N_NODES = 27 + 20
TIMES = [0.0, 0.5, 1.25]


def grid_positions(mask: np.ndarray, shift: tuple[float, float, float]) -> np.ndarray:
    """Undeformed node positions (3, Nx+1, Ny+1, Nz+1), shifted."""
    nodes = np.indices(np.array(mask.shape) + 1).astype(np.float64)
    return nodes + np.asarray(shift, dtype=np.float64).reshape(3, 1, 1, 1)


def frame_inputs(k: int):
    """Positions, element fields and node fields of frame k for the two gels."""
    rng = np.random.default_rng(k)
    positions = [
        grid_positions(BOX, (0.1 * k, 0.0, 0.0)),
        grid_positions(L_SHAPE, (5.0, 0.0, 0.02 * k)),
    ]
    elements = []
    nodes = []
    for gel, mask in enumerate(MASKS):
        elements.append(
            {
                "phi": rng.uniform(0.05, 0.5, mask.shape),
                "region": np.full(mask.shape, gel + 1, dtype=np.int64),
                "in_contact": rng.uniform(size=mask.shape) > 0.5,
            }
        )
        node_shape = tuple(n + 1 for n in mask.shape)
        nodes.append({"velocity": rng.normal(size=(3, *node_shape))})
    return positions, elements, nodes


def write_series(path: Path, n_frames: int = 3, **kwargs) -> None:
    with SeriesWriter(path, MASKS, gel_names=["box", "ell"], **kwargs) as writer:
        for k in range(n_frames):
            positions, elements, nodes = frame_inputs(k)
            writer.append(TIMES[k], positions, elements, nodes, time_seconds=2.0 * TIMES[k])


@pytest.fixture
def series(tmp_path: Path) -> Path:
    path = tmp_path / "series.h5"
    write_series(path)
    return path


# --------------------------------------------------------------------------------------------
# HDF5 layout
# --------------------------------------------------------------------------------------------


def test_series_datasets_and_shapes(series: Path):
    with h5py.File(series, "r") as h5:
        assert h5.attrs["format"] == "gelbots-series"
        assert int(h5.attrs["format_version"]) == 1
        assert json.loads(h5.attrs["gel_names"]) == ["box", "ell"]
        topology = h5["topology"]
        assert topology["connectivity"].shape == (N_CELLS, 8)
        assert topology["cell_gel_id"][...].tolist() == [0] * 8 + [1] * 4
        assert topology["cell_index"].shape == (N_CELLS, 3)
        assert topology["node_gel_id"].shape == (N_NODES,)
        assert topology["node_index"].shape == (N_NODES, 3)
        assert topology["cell_offsets"][...].tolist() == [0, 8, 12]
        assert topology["node_offsets"][...].tolist() == [0, 27, 47]
        assert topology["grid_shape"][...].tolist() == [[2, 2, 2], [3, 2, 1]]
        np.testing.assert_array_equal(h5["time"][...], TIMES)
        np.testing.assert_array_equal(h5["time_seconds"][...], 2.0 * np.asarray(TIMES))
        for k in range(3):
            frame = h5[f"/frames/{k:06d}"]
            assert frame.attrs["time"] == TIMES[k]
            assert frame["geometry"].shape == (N_NODES, 3)
            assert frame["geometry"].dtype == np.float64
            assert frame["cell/phi"].shape == (N_CELLS,)
            assert frame["cell/region"].dtype == np.int64
            assert frame["cell/in_contact"].dtype == np.int32  # bool stored as int32
            assert frame["node/velocity"].shape == (N_NODES, 3)


def test_every_dataset_is_documented(series: Path):
    doc = xdmf_module.__doc__
    paths = []

    def collect(name, obj):
        if isinstance(obj, h5py.Dataset):
            paths.append(name)

    with h5py.File(series, "r") as h5:
        h5.visititems(collect)
    assert len(paths) > 10
    for name in paths:
        generic = re.sub(r"^frames/\d{6}/", "frames/<k>/", name)
        generic = re.sub(r"/(cell|node)/[^/]+$", r"/\1/<name>", generic)
        assert f"/{generic}" in doc, f"dataset /{name} is not in the output file reference"


def test_hex_connectivity_follows_vtk_order(series: Path):
    with h5py.File(series, "r") as h5:
        conn = h5["topology/connectivity"][...]
        cell_index = h5["topology/cell_index"][...]
        node_index = h5["topology/node_index"][...]
        node_gel = h5["topology/node_gel_id"][...]
        cell_gel = h5["topology/cell_gel_id"][...]
        geometry = h5["frames/000000/geometry"][...]
    for c in range(N_CELLS):
        for n, corner in enumerate(VTK_HEX):
            assert node_gel[conn[c, n]] == cell_gel[c]
            assert tuple(node_index[conn[c, n]]) == tuple(cell_index[c] + corner)
    # right-handed: positive volume of the corner frame (0->1, 0->3, 0->4) in the geometry
    p = geometry[conn]
    volume = np.einsum(
        "ci,ci->c", np.cross(p[:, 1] - p[:, 0], p[:, 3] - p[:, 0]), p[:, 4] - p[:, 0]
    )
    np.testing.assert_allclose(volume, 1.0)


def test_values_round_trip_onto_grids(series: Path):
    for k in range(3):
        positions, elements, nodes = frame_inputs(k)
        frame = read_frame(series, k)
        assert frame.time == TIMES[k]
        assert frame.time_seconds == 2.0 * TIMES[k]
        for gel, mask in enumerate(MASKS):
            got = frame.gels[gel]
            assert got.name == ["box", "ell"][gel]
            np.testing.assert_array_equal(got.mask, mask)
            active = got.node_mask
            assert active.sum() == [27, 20][gel]
            np.testing.assert_array_equal(got.positions[:, active], positions[gel][:, active])
            assert np.isnan(got.positions[:, ~active]).all()
            for name in ("phi", "region", "in_contact"):
                expected = elements[gel][name][mask]
                np.testing.assert_array_equal(got.element_fields[name][mask], expected)
            np.testing.assert_array_equal(
                got.node_fields["velocity"][:, active], nodes[gel]["velocity"][:, active]
            )


@pytest.mark.parametrize("compression", ["gzip", "lzf", None])
def test_frames_are_compressed_as_asked_and_read_back_exactly(tmp_path: Path, compression):
    path = tmp_path / "series.h5"
    write_series(path, compression=compression)
    with h5py.File(path) as h5:
        assert h5["frames/000000/geometry"].compression == compression
        assert h5["frames/000002/cell/phi"].compression == compression
    positions, elements, _ = frame_inputs(2)
    frame = read_frame(path, 2).gels[0]
    np.testing.assert_array_equal(frame.positions, positions[0])
    np.testing.assert_array_equal(frame.element_fields["phi"], elements[0]["phi"])


def test_frames_are_gzip_compressed_by_default(series: Path):
    with h5py.File(series) as h5:
        assert h5["frames/000001/geometry"].compression == DEFAULT_COMPRESSION == "gzip"
    with pytest.raises(ValueError, match="compression must be one of"):
        SeriesWriter(series.with_name("x.h5"), MASKS, compression="zstd")


def test_single_gel_accepts_bare_arrays(tmp_path: Path):
    path = tmp_path / "one.h5"
    with SeriesWriter(path, L_SHAPE) as writer:
        writer.append(0.0, grid_positions(L_SHAPE, (0, 0, 0)), {"T": np.full((3, 2, 1), 30.0)})
    frame = read_frame(path, -1)
    assert len(frame.gels) == 1
    assert np.isnan(frame.time_seconds)
    np.testing.assert_array_equal(frame.gels[0].element_fields["T"][L_SHAPE], 30.0)


def test_tensor_and_vector_cell_fields(tmp_path: Path):
    path = tmp_path / "t.h5"
    stress = np.arange(9 * 8, dtype=np.float64).reshape(3, 3, 2, 2, 2)
    with SeriesWriter(path, BOX) as writer:
        writer.append(0.0, grid_positions(BOX, (0, 0, 0)), {"stress": stress})
    with h5py.File(path, "r") as h5:
        stored = h5["frames/000000/cell/stress"][...]
    assert stored.shape == (8, 9)
    np.testing.assert_array_equal(stored[0], stress[:, :, 0, 0, 0].ravel())
    np.testing.assert_array_equal(read_frame(path, 0).gels[0].element_fields["stress"], stress)
    root = ET.parse(path.with_suffix(".xdmf")).getroot()
    assert root.find(".//Attribute[@Name='stress']").get("AttributeType") == "Tensor"


def test_bad_frames_are_rejected(tmp_path: Path):
    with SeriesWriter(tmp_path / "s.h5", MASKS) as writer:
        positions, elements, nodes = frame_inputs(0)
        writer.append(1.0, positions, elements)
        with pytest.raises(ValueError, match="greater than"):
            writer.append(1.0, positions, elements)
        with pytest.raises(ValueError, match="same fields"):
            writer.append(2.0, positions, [elements[0], {}])
        with pytest.raises(ValueError, match="reserved"):
            writer.append(2.0, positions, [{"gel_id": e["phi"]} for e in elements])
        with pytest.raises(ValueError, match="expected shape"):
            writer.append(2.0, positions, [{"phi": np.zeros((2, 2))}, {"phi": elements[1]["phi"]}])
        with pytest.raises(ValueError, match="positions"):
            writer.append(2.0, positions[:1], elements)
        assert writer.n_frames == 1
    with pytest.raises(ValueError, match="closed"):
        writer.append(3.0, positions, elements)


def test_solution_box_is_a_second_mesh_of_the_series(tmp_path: Path):
    """The cells of a solution box: /solution/*, per frame (nz, ny, nx) cell fields with x
    fastest, and a temporal collection of 3DCoRectMesh grids whose references exist; a
    continued file keeps the grid."""
    path = tmp_path / "s.h5"
    grid = xdmf_module.SolutionGrid((-1.0, 0.5, 2.0), (0.5, 1.0, 2.0), (3, 4, 5))
    rng = np.random.default_rng(3)
    boxes = [{"reagent": rng.random((3, 4, 5)), "heating": rng.random((3, 4, 5))} for _ in TIMES]
    with SeriesWriter(path, BOX, solution_grid=grid) as writer:
        for t, box in zip(TIMES[:2], boxes, strict=False):
            writer.append(t, grid_positions(BOX, (0, 0, 0)), solution_fields=box)
            writer.flush()
        with pytest.raises(ValueError, match="shape"):
            writer.append(9.0, grid_positions(BOX, (0, 0, 0)), solution_fields={"c": np.ones(3)})
    with SeriesWriter(path, BOX, mode="a") as writer:
        writer.append(TIMES[2], grid_positions(BOX, (0, 0, 0)), solution_fields=boxes[2])
    xdmf_path = path.with_suffix(".xdmf")
    root = ET.parse(xdmf_path).getroot()
    gels, solution = root.findall("Domain/Grid")
    assert gels.get("Name") == "gelbots" and solution.get("Name") == "solution"
    frames = solution.findall("Grid")
    assert [float(g.find("Time").get("Value")) for g in frames] == TIMES
    with h5py.File(path, "r") as h5:
        np.testing.assert_array_equal(h5["solution/origin_zyx"][...], [2.0, 0.5, -1.0])
        np.testing.assert_array_equal(h5["solution/spacing_zyx"][...], [2.0, 1.0, 0.5])
        for k, (frame, box) in enumerate(zip(frames, boxes, strict=True)):
            topology = frame.find("Topology")
            assert topology.get("TopologyType") == "3DCoRectMesh"
            assert topology.get("Dimensions") == "6 5 4"
            assert frame.find("Geometry").get("GeometryType") == "ORIGIN_DXDYDZ"
            for item in frame.iter("DataItem"):
                file_name, h5_path = item.text.strip().split(":")
                assert (xdmf_path.parent / file_name).resolve() == path.resolve()
                dims = tuple(int(n) for n in item.get("Dimensions").split())
                assert h5[h5_path].shape == dims
            names = {a.get("Name") for a in frame.findall("Attribute")}
            assert names == {"reagent", "heating"}
            for name, values in box.items():
                stored = h5[f"{xdmf_module.frame_group(k)}/solution/{name}"]
                assert stored.compression == DEFAULT_COMPRESSION
                np.testing.assert_array_equal(stored[...].T, values)  # x varies fastest


# --------------------------------------------------------------------------------------------
# XDMF sidecar
# --------------------------------------------------------------------------------------------

_XDMF_DTYPES = {("Float", "8"): "f8", ("Float", "4"): "f4", ("Int", "8"): "i8", ("Int", "4"): "i4"}


def test_xdmf_references_exist_with_declared_dimensions(series: Path):
    xdmf_path = series.with_suffix(".xdmf")
    root = ET.parse(xdmf_path).getroot()
    assert root.tag == "Xdmf" and root.get("Version") == "3.0"
    collection = root.find("Domain/Grid")
    assert collection.get("GridType") == "Collection"
    assert collection.get("CollectionType") == "Temporal"
    grids = collection.findall("Grid")
    assert [float(g.find("Time").get("Value")) for g in grids] == TIMES
    items = root.findall(".//DataItem")
    assert len(items) == 3 * (2 + 1 + 3 + 1)  # topology, geometry, gel_id, 3 cell, 1 node
    with h5py.File(series, "r") as h5:
        for item in items:
            assert item.get("Format") == "HDF"
            file_name, h5_path = item.text.strip().split(":")
            assert (xdmf_path.parent / file_name).resolve() == series.resolve()
            assert h5_path in h5, h5_path
            dims = tuple(int(n) for n in item.get("Dimensions").split())
            assert h5[h5_path].shape == dims
            declared = _XDMF_DTYPES[(item.get("DataType"), item.get("Precision"))]
            assert h5[h5_path].dtype == np.dtype(declared)
    for grid in grids:
        topology = grid.find("Topology")
        assert topology.get("TopologyType") == "Hexahedron"
        assert topology.get("NumberOfElements") == str(N_CELLS)
        assert grid.find("Geometry").get("GeometryType") == "XYZ"
        centers = {a.get("Name"): a.get("Center") for a in grid.findall("Attribute")}
        assert centers == {
            "gel_id": "Cell",
            "phi": "Cell",
            "region": "Cell",
            "in_contact": "Cell",
            "velocity": "Node",
        }


def test_meshio_reads_the_time_series(series: Path):
    positions, elements, _ = frame_inputs(0)
    with meshio.xdmf.TimeSeriesReader(series.with_suffix(".xdmf")) as reader:
        points, cells = reader.read_points_cells()
        assert reader.num_steps == 3
        assert points.shape == (N_NODES, 3)
        np.testing.assert_array_equal(points[:27], positions[0].reshape(3, -1).T)
        assert cells[0].type == "hexahedron" and cells[0].data.shape == (N_CELLS, 8)
        for k in range(3):
            t, point_data, cell_data = reader.read_data(k)
            assert t == TIMES[k]
            assert point_data["velocity"].shape == (N_NODES, 3)
            _, elements, _ = frame_inputs(k)
            expected_phi = np.concatenate([e["phi"][m] for e, m in zip(elements, MASKS)])
            np.testing.assert_array_equal(cell_data["phi"][0], expected_phi)
            np.testing.assert_array_equal(cell_data["gel_id"][0], [0] * 8 + [1] * 4)


def test_vtu_snapshot(tmp_path: Path):
    positions, elements, nodes = frame_inputs(1)
    path = write_vtu_snapshot(tmp_path / "snap.vtu", positions, MASKS, elements, nodes)
    mesh = meshio.read(path)
    assert mesh.points.shape == (N_NODES, 3)
    assert mesh.cells[0].type == "hexahedron" and len(mesh.cells[0].data) == N_CELLS
    expected_phi = np.concatenate([e["phi"][m] for e, m in zip(elements, MASKS)])
    np.testing.assert_array_equal(mesh.cell_data["phi"][0], expected_phi)
    np.testing.assert_array_equal(mesh.cell_data["gel_id"][0], [0] * 8 + [1] * 4)
    assert mesh.point_data["velocity"].shape == (N_NODES, 3)
    assert sorted(os.listdir(tmp_path)) == ["snap.vtu"]


# --------------------------------------------------------------------------------------------
# Buffering and atomic flushes
# --------------------------------------------------------------------------------------------


def test_buffering_and_flush_every(tmp_path: Path):
    path = tmp_path / "s.h5"
    writer = SeriesWriter(path, MASKS, flush_every=2)
    assert read_times(path)[0].size == 0  # the file exists and is valid from the start
    for k in range(3):
        positions, elements, nodes = frame_inputs(k)
        writer.append(TIMES[k], positions, elements, nodes)
        assert len(read_times(path)[0]) == [0, 2, 2][k]
    assert writer.n_buffered == 1 and writer.n_frames == 3
    writer.close()
    writer.close()
    assert len(read_times(path)[0]) == 3
    assert sorted(os.listdir(tmp_path)) == ["s.h5", "s.xdmf"]


def test_failed_flush_keeps_previous_file_and_removes_temp(tmp_path: Path, monkeypatch):
    path = tmp_path / "s.h5"
    writer = SeriesWriter(path, MASKS)
    for k in range(2):
        positions, elements, nodes = frame_inputs(k)
        writer.append(TIMES[k], positions, elements, nodes)
    writer.flush()
    before_xdmf = path.with_suffix(".xdmf").read_text()
    positions, elements, nodes = frame_inputs(2)
    writer.append(TIMES[2], positions, elements, nodes)

    original = xdmf_module._write_frame

    def failing_write_frame(h5, index, frame, compression):
        original(h5, index, frame, compression)  # half of the frame is in the temp copy
        raise RuntimeError("disk full")

    monkeypatch.setattr(xdmf_module, "_write_frame", failing_write_frame)
    with pytest.raises(RuntimeError, match="disk full"):
        writer.flush()
    assert sorted(os.listdir(tmp_path)) == ["s.h5", "s.xdmf"]
    np.testing.assert_array_equal(read_times(path)[0], TIMES[:2])
    assert read_frame(path, 1).time == TIMES[1]
    assert path.with_suffix(".xdmf").read_text() == before_xdmf
    with h5py.File(path, "r") as h5:
        assert "/frames/000002" not in h5

    monkeypatch.setattr(xdmf_module, "_write_frame", original)
    assert writer.n_buffered == 1  # kept for a retry
    writer.close()
    np.testing.assert_array_equal(read_times(path)[0], TIMES)


_KILL_SCRIPT = """
import os
import numpy as np
import gelbots.io.xdmf as xdmf_module

mask = np.ones((2, 2, 2), dtype=bool)
positions = np.indices((3, 3, 3)).astype(float)
writer = xdmf_module.SeriesWriter({path!r}, mask)
for t in (0.0, 0.5):
    writer.append(t, positions, {{"phi": np.full((2, 2, 2), t)}})
writer.flush()
writer.append(1.0, positions, {{"phi": np.full((2, 2, 2), 1.0)}})

def die(*args):
    os._exit(9)

xdmf_module._write_frame = die
writer.flush()
"""


def test_killed_mid_flush_leaves_readable_files(tmp_path: Path):
    path = tmp_path / "s.h5"
    script = _KILL_SCRIPT.format(path=str(path))
    result = subprocess.run([sys.executable, "-c", script], capture_output=True)
    assert result.returncode == 9, result.stderr.decode()
    np.testing.assert_array_equal(read_times(path)[0], [0.0, 0.5])
    assert read_frame(path, 1).gels[0].element_fields["phi"][0, 0, 0] == 0.5
    with meshio.xdmf.TimeSeriesReader(path.with_suffix(".xdmf")) as reader:
        reader.read_points_cells()
        assert reader.num_steps == 2
    leftovers = [n for n in os.listdir(tmp_path) if n.endswith(".tmp")]
    assert len(leftovers) == 1  # killed: nobody could clean up
    # a writer continuing the series removes the stale temporary file
    with SeriesWriter(path, BOX, mode="a") as writer:
        assert writer.n_frames == 2
    assert sorted(os.listdir(tmp_path)) == ["s.h5", "s.xdmf"]


def test_failed_sidecar_write_leaves_consistent_files(tmp_path: Path, monkeypatch):
    path = tmp_path / "s.h5"
    writer = SeriesWriter(path, MASKS)
    for k in range(2):
        writer.append(TIMES[k], *frame_inputs(k))
    writer.flush()
    writer.append(TIMES[2], *frame_inputs(2))

    def failing_write_text(*args, **kwargs):
        raise OSError("killed before the sidecar was replaced")

    monkeypatch.setattr(xdmf_module, "atomic_write_text", failing_write_text)
    with pytest.raises(OSError, match="sidecar"):
        writer.flush()
    # the HDF5 file has all 3 frames, the old sidecar lists the first 2: still consistent
    np.testing.assert_array_equal(read_times(path)[0], TIMES)
    with h5py.File(path, "r") as h5:
        root = ET.parse(path.with_suffix(".xdmf")).getroot()
        assert len(root.findall("Domain/Grid/Grid")) == 2
        for item in root.findall(".//DataItem"):
            assert item.text.split(":")[1] in h5
    with meshio.xdmf.TimeSeriesReader(path.with_suffix(".xdmf")) as reader:
        reader.read_points_cells()
        assert reader.read_data(1)[0] == TIMES[1]
    assert sorted(os.listdir(tmp_path)) == ["s.h5", "s.xdmf"]
    monkeypatch.undo()
    writer.close()  # the stale sidecar is rewritten
    root = ET.parse(path.with_suffix(".xdmf")).getroot()
    assert len(root.findall("Domain/Grid/Grid")) == 3


def test_append_mode_resumes_and_truncates(series: Path):
    with SeriesWriter(series, MASKS, mode="a", resume_time=0.5) as writer:
        assert writer.n_frames == 2
        positions, elements, nodes = frame_inputs(2)
        writer.append(0.75, positions, elements, nodes)
    np.testing.assert_array_equal(read_times(series)[0], [0.0, 0.5, 0.75])
    root = ET.parse(series.with_suffix(".xdmf")).getroot()
    assert [g.find("Time").get("Value") for g in root.findall("Domain/Grid/Grid")] == [
        "0.0",
        "0.5",
        "0.75",
    ]
    with pytest.raises(GelbotsInputError, match="topology"):
        SeriesWriter(series, [BOX], mode="a")


def test_series_reader_errors(tmp_path: Path):
    with pytest.raises(GelbotsInputError, match="does not exist"):
        read_times(tmp_path / "missing.h5")
    (tmp_path / "junk.h5").write_bytes(b"not hdf5")
    with pytest.raises(GelbotsInputError, match="junk.h5"):
        read_frame(tmp_path / "junk.h5", 0)
    with pytest.raises(GelbotsInputError, match="':'"):
        SeriesWriter(tmp_path / "a:b.h5", BOX)


# --------------------------------------------------------------------------------------------
# Atomic writes
# --------------------------------------------------------------------------------------------


def test_atomic_text_failure_leaves_target(tmp_path: Path):
    target = tmp_path / "out.txt"
    atomic_write_text(target, "old")
    with pytest.raises(KeyError), atomic_open(target) as handle:
        handle.write("new, half written")
        raise KeyError("writer failed")
    assert target.read_text() == "old"
    assert os.listdir(tmp_path) == ["out.txt"]
    with pytest.raises(TypeError):
        atomic_write_json(target, {"x": object()})
    assert target.read_text() == "old" and os.listdir(tmp_path) == ["out.txt"]


def test_atomic_file_mode_follows_umask(tmp_path: Path):
    target = tmp_path / "out.json"
    atomic_write_json(target, {"a": 1})
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask


# --------------------------------------------------------------------------------------------
# Checkpoints
# --------------------------------------------------------------------------------------------

_dtypes = st.one_of(
    hnp.boolean_dtypes(),
    hnp.integer_dtypes(endianness="?"),
    hnp.unsigned_integer_dtypes(endianness="?"),
    hnp.floating_dtypes(endianness="?", sizes=(16, 32, 64)),
    hnp.complex_number_dtypes(endianness="?"),
)
_arrays = _dtypes.flatmap(
    lambda dtype: hnp.arrays(
        dtype, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4)
    )
)
_names = st.text(st.characters(codec="utf-8", exclude_characters="/\x00"), min_size=1, max_size=8)
_names = _names.filter(lambda name: name != ".")
_trees = st.recursive(
    st.dictionaries(_names, _arrays, max_size=3),
    lambda children: st.dictionaries(_names, st.one_of(_arrays, children), max_size=3),
    max_leaves=6,
)
_json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=5),
    lambda children: st.lists(children, max_size=3) | st.dictionaries(st.text(), children),
    max_leaves=8,
)


def assert_trees_identical(got, expected):
    assert isinstance(got, dict)
    assert list(got) == list(expected)
    for key, value in expected.items():
        if isinstance(value, dict):
            assert_trees_identical(got[key], value)
        else:
            assert isinstance(got[key], np.ndarray)
            assert got[key].dtype == value.dtype, key
            assert got[key].shape == value.shape, key
            assert got[key].tobytes() == value.tobytes(), key


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(arrays=_trees, metadata=st.dictionaries(st.text(max_size=5), _json_values, max_size=4))
@pytest.mark.slow
def test_checkpoint_exact_round_trip(arrays, metadata):
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / checkpoint_name(7)
        save_checkpoint(path, arrays, metadata)
        got_arrays, got_metadata = load_checkpoint(path)
    assert_trees_identical(got_arrays, arrays)
    assert got_metadata == metadata


def test_checkpoint_special_values(tmp_path: Path):
    floats = np.array([np.nan, -0.0, np.inf, -np.inf, 5e-324, np.finfo(float).max])
    payload_nan = np.array([0x7FF8_0000_DEAD_BEEF], dtype=np.uint64).view(np.float64)
    arrays = {
        "floats": floats,
        "payload_nan": payload_nan,
        "scalar": np.float64(0.1),
        "flag": np.array(True),
        "ints": np.arange(-3, 3, dtype=np.int8).reshape(2, 3),
        "empty": np.zeros((0, 3)),
        "engine": {"positions": np.ones((3, 2, 2, 2)), "nested": {}},
    }
    metadata = {"step": 12, "t": 0.1 + 0.2, "big": 2**70, "nan": float("nan"), "np": np.int64(3)}
    save_checkpoint(tmp_path / "c.h5", arrays, metadata)
    got, meta = load_checkpoint(tmp_path / "c.h5")
    assert_trees_identical(
        got, {k: v if isinstance(v, dict) else np.asarray(v) for k, v in arrays.items()}
    )
    assert got["scalar"].shape == () and got["flag"].dtype == bool
    assert meta["t"] == 0.1 + 0.2 and meta["big"] == 2**70 and np.isnan(meta["nan"])
    assert meta["np"] == 3 and type(meta["np"]) is int and type(meta["step"]) is int


def test_checkpoint_rejects_bad_input(tmp_path: Path):
    with pytest.raises(GelbotsInputError, match="dtype"):
        save_checkpoint(tmp_path / "c.h5", {"s": np.array(["text"])}, {})
    with pytest.raises(GelbotsInputError, match="'/'"):
        save_checkpoint(tmp_path / "c.h5", {"a/b": np.zeros(2)}, {})
    with pytest.raises(GelbotsInputError, match="NUL"):
        save_checkpoint(tmp_path / "c.h5", {"a": {"b\0": np.zeros(2)}}, {})
    with pytest.raises(GelbotsInputError, match="metadata"):
        save_checkpoint(tmp_path / "c.h5", {}, {"x": object()})
    assert os.listdir(tmp_path) == []


def test_checkpoint_schema_mismatch_and_corruption(tmp_path: Path):
    path = tmp_path / "checkpoint_000001.h5"
    save_checkpoint(path, {"x": np.zeros(3)}, {"step": 1})
    with h5py.File(path, "a") as h5:
        assert h5.attrs["schema_version"] == CHECKPOINT_SCHEMA_VERSION == 1
        h5.attrs["schema_version"] = 2
    with pytest.raises(GelbotsInputError, match=r"schema_version 2.*") as info:
        load_checkpoint(path)
    assert str(path) in str(info.value)
    with pytest.raises(GelbotsInputError, match="does not exist"):
        load_checkpoint(tmp_path / "nope.h5")
    garbage = tmp_path / "garbage.h5"
    garbage.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 64)
    with pytest.raises(GelbotsInputError, match="garbage.h5"):
        load_checkpoint(garbage)
    with h5py.File(tmp_path / "other.h5", "w") as h5:
        h5["x"] = 1
    with pytest.raises(GelbotsInputError, match="not a gelbots checkpoint"):
        load_checkpoint(tmp_path / "other.h5")


def test_latest_checkpoint(tmp_path: Path):
    assert latest_checkpoint(tmp_path / "missing") is None
    assert latest_checkpoint(tmp_path) is None
    for step in (1, 5, 12):
        save_checkpoint(tmp_path / checkpoint_name(step), {"step": np.int64(step)}, {})
    valid = tmp_path / checkpoint_name(12)
    # newer but broken: truncated to half, and a wrong schema version
    truncated = tmp_path / checkpoint_name(30)
    truncated.write_bytes(valid.read_bytes()[: valid.stat().st_size // 2])
    save_checkpoint(tmp_path / checkpoint_name(20), {}, {})
    with h5py.File(tmp_path / checkpoint_name(20), "a") as h5:
        h5.attrs["schema_version"] = 99
    save_checkpoint(tmp_path / "snapshot_000999.h5", {}, {})  # not a checkpoint name
    (tmp_path / "checkpoint_000100.h5.tmp").write_bytes(b"")
    assert latest_checkpoint(tmp_path) == valid
    assert int(load_checkpoint(latest_checkpoint(tmp_path))[0]["step"]) == 12


# --------------------------------------------------------------------------------------------
# Run directories
# --------------------------------------------------------------------------------------------


def test_create_run_dir_refuses_reuse(tmp_path: Path):
    run = create_run_dir(tmp_path / "a" / "run")
    assert run.is_dir()
    assert create_run_dir(run) == run  # empty: fine
    (run / "series.h5").write_bytes(b"x")
    with pytest.raises(GelbotsInputError, match="not empty"):
        create_run_dir(run)
    with pytest.raises(GelbotsInputError, match="meta.json"):
        create_run_dir(run, overwrite=True)  # not a run dir: nothing is deleted
    assert (run / "series.h5").exists()
    write_meta(run)
    (run / "checkpoints").mkdir()
    (run / "checkpoints" / checkpoint_name(3)).write_bytes(b"x")
    assert create_run_dir(run, overwrite=True) == run
    assert list(run.iterdir()) == []
    (tmp_path / "file").write_text("x")
    with pytest.raises(GelbotsInputError, match="not a directory"):
        create_run_dir(tmp_path / "file", overwrite=True)


def test_write_json_converts_numpy(tmp_path: Path):
    obj = {
        "f": np.float64(0.1),
        "i": np.int32(-4),
        "b": np.bool_(True),
        "a": np.arange(4).reshape(2, 2),
        "t": (1, 2),
        "p": tmp_path,
    }
    path = write_json(tmp_path / "x.json", obj)
    assert json.loads(path.read_text()) == {
        "f": 0.1,
        "i": -4,
        "b": True,
        "a": [[0, 1], [2, 3]],
        "t": [1, 2],
        "p": str(tmp_path),
    }


def test_write_meta_keys(tmp_path: Path):
    path = write_meta(tmp_path, {"scenario": "walker", "seed": np.int64(3)})
    meta = json.loads(path.read_text())
    for key in (
        "gelbots_version",
        "git_commit",
        "started_at",
        "host",
        "python_version",
        "jax_devices",
    ):
        assert key in meta, key
    assert meta["gelbots_version"] == gelbots.__version__
    assert meta["scenario"] == "walker" and meta["seed"] == 3
    assert meta["python_version"] == ".".join(map(str, sys.version_info[:3]))
    assert meta["jax_devices"] and all(isinstance(d, str) for d in meta["jax_devices"])
    package_dir = Path(gelbots.__file__).parent
    git = subprocess.run(
        ["git", "-C", str(package_dir), "rev-parse", "HEAD"], capture_output=True, text=True
    )
    if git.returncode == 0:
        assert meta["git_commit"] == git.stdout.strip()
        assert re.fullmatch(r"[0-9a-f]{40}", meta["git_commit"])


def test_write_meta_without_git(tmp_path: Path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path / "empty-bin"))
    meta = json.loads(write_meta(tmp_path).read_text())
    assert meta["git_commit"] is None


def test_remove_stale_temporaries_in_a_directory(tmp_path):
    from gelbots.io import remove_stale_temporaries_in

    stale = [tmp_path / ".meta.json.0123456789ab.tmp", tmp_path / ".series.h5.a1b2c3d4e5f6.tmp"]
    kept = [tmp_path / ".hidden", tmp_path / "x.tmp", tmp_path / ".a.tmp", tmp_path / "meta.json"]
    for path in stale + kept:
        path.write_text("x", encoding="utf-8")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / ".c.json.0123456789ab.tmp").write_text("x", encoding="utf-8")
    assert sorted(remove_stale_temporaries_in(tmp_path)) == sorted(stale)
    assert all(p.exists() for p in kept) and not any(p.exists() for p in stale)
    assert (tmp_path / "sub" / ".c.json.0123456789ab.tmp").exists()
    assert remove_stale_temporaries_in(tmp_path / "missing") == []
