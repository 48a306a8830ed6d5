"""Run output: HDF5 + XDMF series for ParaView, VTU snapshots, checkpoints, run directories.

The file layouts are documented in :mod:`gelbots.io.xdmf` (series) and
:mod:`gelbots.io.checkpoint` (checkpoints). Every file is written atomically
(:mod:`gelbots.io.atomic`). Inputs are plain numpy (or JAX) arrays and dicts; nothing here
depends on the engine.
"""

from gelbots.io._mesh import HEX_CORNERS, HexMesh, active_nodes, build_mesh
from gelbots.io.atomic import (
    atomic_open,
    atomic_path,
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
    remove_stale_temporaries,
    remove_stale_temporaries_in,
)
from gelbots.io.checkpoint import (
    CHECKPOINT_SCHEMA_VERSION,
    checkpoint_name,
    is_valid_checkpoint,
    latest_checkpoint,
    load_checkpoint,
    save_checkpoint,
)
from gelbots.io.run_dir import (
    META_FILE,
    create_run_dir,
    git_commit,
    require_writable,
    run_metadata,
    write_json,
    write_meta,
)
from gelbots.io.xdmf import (
    COMPRESSIONS,
    DEFAULT_COMPRESSION,
    SERIES_FORMAT_VERSION,
    GelFrame,
    SeriesFrame,
    SeriesWriter,
    SolutionGrid,
    read_frame,
    read_frames,
    read_times,
    write_vtu_snapshot,
    write_xdmf,
)

__all__ = [
    "CHECKPOINT_SCHEMA_VERSION",
    "COMPRESSIONS",
    "DEFAULT_COMPRESSION",
    "HEX_CORNERS",
    "META_FILE",
    "SERIES_FORMAT_VERSION",
    "GelFrame",
    "HexMesh",
    "SeriesFrame",
    "SeriesWriter",
    "SolutionGrid",
    "active_nodes",
    "atomic_open",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "build_mesh",
    "checkpoint_name",
    "create_run_dir",
    "git_commit",
    "is_valid_checkpoint",
    "latest_checkpoint",
    "load_checkpoint",
    "read_frame",
    "read_frames",
    "read_times",
    "remove_stale_temporaries",
    "remove_stale_temporaries_in",
    "require_writable",
    "run_metadata",
    "save_checkpoint",
    "write_json",
    "write_meta",
    "write_vtu_snapshot",
    "write_xdmf",
]
