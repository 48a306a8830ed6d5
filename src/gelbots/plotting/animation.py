"""Side-view animations of a walking gel bot: animated GIF (pillow) or MP4 (imageio-ffmpeg).

One figure is drawn once; every frame only updates the element quadrilaterals, their colours
and the centroid marker, then the frame's title is drawn onto the RGB buffer with pillow (in the
figure's font: matplotlib's text layout would cost more than the rest of the frame) and the
buffer goes to the encoder. At most
``max_frames`` frames are written (evenly subsampled, the last one always kept). The file is
written to a temporary name and renamed into place, so a failed run leaves no partial file.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from pathlib import Path

import imageio_ffmpeg
import numpy as np
from PIL import Image, ImageDraw, ImageFont

import gelbots.plotting  # noqa: F401  (Agg backend)
from gelbots.analysis import GelLayout, as_step_intervals, bot_centroid, require
from gelbots.io.atomic import atomic_path
from gelbots.plotting.walk import (
    SideSnapshot,
    SideViewFrame,
    check_series,
    draw_side_view,
    face_colors,
    side_view_columns,
    side_view_faces,
    side_view_frame,
    side_view_legend,
    time_unit,
)

from matplotlib.backends.backend_agg import FigureCanvasAgg  # isort: skip
from matplotlib.font_manager import FontProperties, findfont  # isort: skip
from matplotlib.figure import Figure  # isort: skip

MAX_FRAMES = 200
_TITLE_POINTS = 10.0  # font size of the frame titles
_MACRO_BLOCK = 16  # H.264 wants frame sizes divisible by 16 (no rescaling by ffmpeg)
_SUFFIXES = (".gif", ".mp4")


def subsample(n_frames: int, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """Indices of at most ``max_frames`` evenly spread frames out of ``n_frames``.

    Parameters
    ----------
    n_frames : int
        Number of available frames, >= 1.
    max_frames : int
        Cap, >= 2.

    Returns
    -------
    ndarray of int
        Increasing indices, first 0 and last ``n_frames - 1``.
    """
    require(n_frames >= 1, "no frames to animate")
    require(max_frames >= 2, f"max_frames = {max_frames} must be >= 2")
    if n_frames <= max_frames:
        return np.arange(n_frames)
    return np.unique(np.round(np.linspace(0, n_frames - 1, max_frames)).astype(int))


def animation_snapshots(
    times,
    positions,
    layout: GelLayout,
    steps=(),
    bottom_z: float | None = None,
    top_z: float | None = None,
    shading=None,
    max_frames: int = MAX_FRAMES,
) -> list[SideSnapshot]:
    """Side-view snapshots of a time series, subsampled, each labelled with its current step.

    Parameters
    ----------
    times : array, shape (F,)
        Frame times, τ0.
    positions : array, shape (F, 3, X, Y, Z)
        Node positions, Δ0.
    layout : GelLayout
        Mask and regions (blocks) of the gel.
    steps : iterable of (t_start, t_end, label, temperatures, cycle)
        Protocol steps; a frame takes the label and temperatures of the last step that started
        at or before its time (none before the first step).
    bottom_z, top_z : float or None
        Plate heights, Δ0.
    shading : array, shape (F, Nx, Ny, Nz), optional
        Per-element shading field per frame (e.g. p_U).
    max_frames : int
        Cap on the number of snapshots.

    Returns
    -------
    list of SideSnapshot
    """
    t = np.asarray(times, dtype=float)
    require(t.ndim == 1 and t.size > 0, f"times must have shape (F,), F >= 1; got {t.shape}")
    r, shading = check_series(positions, layout, t.size, shading)
    intervals = as_step_intervals(steps)
    starts = np.array([s.t_start for s in intervals])
    out = []
    for f in subsample(t.size, max_frames):
        current = int(np.searchsorted(starts, t[f], side="right")) - 1
        step = intervals[current] if current >= 0 else None
        out.append(
            SideSnapshot(
                positions=r[f],
                layout=layout,
                bottom_z=bottom_z,
                top_z=top_z,
                label=step_label(step),
                temperatures=dict(step.temperatures) if step else {},  # picklable
                time=float(t[f]),
                shading=None if shading is None else shading[f],
            )
        )
    return out


def step_label(step) -> str:
    if step is None:
        return ""
    return f"{step.label} (cycle {step.cycle + 1})" if step.cycle >= 0 else step.label


def _frame_title(snapshot: SideSnapshot, seconds_per_tau0: float | None, unit) -> str:
    """The title of one frame; ``unit`` = (name, seconds) of the clock in real time."""
    parts = []
    if snapshot.time is not None:
        clock = f"t = {snapshot.time:.1f} τ0"
        if seconds_per_tau0:
            clock += f" ({snapshot.time * seconds_per_tau0 / unit[1]:.1f} {unit[0]})"
        parts.append(clock)
    if snapshot.caption:
        parts.append(snapshot.caption)
    return "   |   ".join(parts)


def _figure_size(frame: SideViewFrame, width_px: int, dpi: int) -> tuple[int, int]:
    """Pixel size (multiples of 16) of a frame showing ``frame`` at equal aspect."""
    x_span = frame.x_range[1] - frame.x_range[0]
    z_span = frame.z_range[1] - frame.z_range[0]
    height = width_px * 0.9 * z_span / x_span + 1.0 * dpi  # plot + title and axis labels
    rounded = [int(np.ceil(v / _MACRO_BLOCK)) * _MACRO_BLOCK for v in (width_px, height)]
    return rounded[0], rounded[1]


def render_frames(
    snapshots: Sequence[SideSnapshot],
    width_px: int = 960,
    dpi: int = 100,
    seconds_per_tau0: float | None = None,
    vmin: float = 0.0,
    vmax: float = 1.0,
) -> Iterator[np.ndarray]:
    """Render side views one by one into RGB arrays, reusing one figure.

    Parameters
    ----------
    snapshots : sequence of SideSnapshot
        Frames to draw, all of the same gel layout.
    width_px : int
        Frame width in pixels (rounded up to a multiple of 16).
    dpi : int
        Resolution (sets the font size relative to the frame).
    seconds_per_tau0 : float, optional
        Time unit, s; adds minutes to the title.
    vmin, vmax : float
        Shading field values drawn lightest and darkest.

    Yields
    ------
    ndarray of uint8, shape (H, W, 3)
        The same (H, W) for every frame, both multiples of 16.
    """
    require(len(snapshots) > 0, "no frames to animate")
    layout = snapshots[0].layout
    require(
        all(s.layout.shape == layout.shape for s in snapshots),
        "all snapshots of an animation must have the same gel layout",
    )
    frame = side_view_frame(snapshots)
    width, height = _figure_size(frame, width_px, dpi)
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.07, 0.62 * dpi / height, 0.9, 1.0 - 1.05 * dpi / height))
    quads = draw_side_view(ax, snapshots[0], frame, vmin, vmax)
    regions = side_view_columns(layout).regions
    x0 = float(bot_centroid(snapshots[0].positions, layout)[0])
    start_line = ax.axvline(x0, color="k", ls=":", lw=1.2, zorder=3)
    (marker,) = ax.plot([x0], [0.96], "v", color="k", ms=7, transform=ax.get_xaxis_transform())
    ax.set_xlabel(r"x ($\Delta_0$)")
    ax.set_ylabel(r"z ($\Delta_0$)")
    fig.legend(
        handles=side_view_legend(layout),
        loc="lower right",
        ncol=3,
        fontsize=7,
        frameon=False,
        bbox_to_anchor=(0.995, 0.0),
    )
    moving = (quads, start_line, marker)
    for artist in moving:  # drawn per frame over a cached background
        artist.set_animated(True)
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    title_anchor = title_position(ax, height, dpi)
    font = title_font(dpi)
    last_time = max((s.time for s in snapshots if s.time is not None), default=0.0)
    unit = time_unit(last_time * (seconds_per_tau0 or 0.0))  # one clock unit for every frame
    for snapshot in snapshots:
        vertices, values = side_view_faces(snapshot.positions, snapshot.layout, snapshot.shading)
        quads.set_verts(vertices)
        quads.set_facecolor(face_colors(regions, values, layout, vmin, vmax))
        marker.set_xdata([float(bot_centroid(snapshot.positions, layout)[0])])
        canvas.restore_region(background)
        for artist in moving:
            fig.draw_artist(artist)
        yield titled_frame(
            canvas, title_anchor, _frame_title(snapshot, seconds_per_tau0, unit), font
        )


def title_position(ax, height: int, dpi: int) -> tuple[float, float]:
    """Where a frame's title goes: centred above ``ax``, pixels from the top-left corner."""
    box = ax.get_window_extent()
    return (box.x0 + box.x1) / 2.0, height - box.y1 - 0.06 * dpi


def title_font(dpi: int) -> ImageFont.FreeTypeFont:
    """The figure's font at the frame titles' size, for pillow."""
    return ImageFont.truetype(findfont(FontProperties()), size=round(_TITLE_POINTS * dpi / 72.0))


def titled_frame(canvas: FigureCanvasAgg, anchor, title: str, font) -> np.ndarray:
    """The canvas as an RGB frame (H, W, 3) of uint8 with ``title`` drawn at ``anchor`` by
    pillow (matplotlib's text layout per frame would cost more than the rest of it)."""
    width, height = canvas.get_width_height()
    image = Image.frombuffer("RGBA", (width, height), canvas.buffer_rgba()).convert("RGB")
    ImageDraw.Draw(image).text(anchor, title, fill="black", font=font, anchor="md")
    return np.asarray(image)


def write_animation(
    path: str | os.PathLike,
    snapshots: Sequence[SideSnapshot],
    fps: float = 10.0,
    max_frames: int = MAX_FRAMES,
    width_px: int = 960,
    seconds_per_tau0: float | None = None,
    vmin: float = 0.0,
    vmax: float = 1.0,
) -> Path:
    """Write a side-view animation; the format follows the suffix (.gif or .mp4).

    Parameters
    ----------
    path : path-like
        Output file, ``.gif`` (pillow, loops forever) or ``.mp4`` (H.264 via the ffmpeg
        binary bundled with imageio-ffmpeg); its directory must exist.
    snapshots : sequence of SideSnapshot
        Frames in time order (e.g. from :func:`animation_snapshots`); more than
        ``max_frames`` are evenly subsampled.
    fps : float
        Frames per second, > 0.
    max_frames : int
        Cap on the number of frames written, >= 2.
    width_px : int
        Frame width in pixels.
    seconds_per_tau0 : float, optional
        Time unit, s; adds minutes to the frame titles.
    vmin, vmax : float
        Shading field values drawn lightest and darkest.

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    GelbotsInputError
        On an unknown suffix, no snapshots, or a bad fps / max_frames.
    """
    chosen = [snapshots[i] for i in subsample(len(snapshots), max_frames)]
    images = render_frames(
        chosen, width_px, seconds_per_tau0=seconds_per_tau0, vmin=vmin, vmax=vmax
    )
    return encode_animation(path, images, fps)


def check_animation_path(path: str | os.PathLike, fps: float) -> None:
    """Refuse an animation path not ending in .gif or .mp4, or an fps that is not > 0."""
    require(
        Path(path).suffix.lower() in _SUFFIXES, f"animation path {path} must end in .gif or .mp4"
    )
    require(fps > 0, f"fps = {fps!r} must be > 0")


def encode_animation(path: str | os.PathLike, images: Iterator[np.ndarray], fps: float) -> Path:
    """Encode RGB frames (H, W, 3) of uint8, all of one size, into ``path`` (.gif: pillow,
    looping; .mp4: H.264, sizes multiples of 16), written to a temporary name and renamed
    into place. The frames are drawn (a generator is advanced) only after the path and
    ``fps`` are checked (:func:`check_animation_path`)."""
    path = Path(path)
    check_animation_path(path, fps)
    with atomic_path(path) as tmp:
        if path.suffix.lower() == ".gif":
            _write_gif(tmp, images, fps)
        else:
            _write_mp4(tmp, images, fps)
    return path


def _write_gif(path: Path, images: Iterator[np.ndarray], fps: float) -> None:
    frames = [
        Image.fromarray(rgb).quantize(colors=255, method=Image.Quantize.FASTOCTREE)
        for rgb in images
    ]
    frames[0].save(
        path,
        format="GIF",
        save_all=True,
        append_images=frames[1:],
        duration=max(int(round(1000.0 / fps)), 20),
        loop=0,
        disposal=1,
    )


def _write_mp4(path: Path, images: Iterator[np.ndarray], fps: float) -> None:
    first = next(images)
    height, width = first.shape[:2]
    writer = imageio_ffmpeg.write_frames(
        str(path),
        (width, height),
        fps=fps,
        codec="libx264",
        macro_block_size=_MACRO_BLOCK,
        output_params=["-f", "mp4", "-movflags", "+faststart"],
        ffmpeg_log_level="error",
    )
    writer.send(None)  # start ffmpeg
    try:
        writer.send(first)
        for rgb in images:
            writer.send(rgb)
    finally:
        writer.close()
