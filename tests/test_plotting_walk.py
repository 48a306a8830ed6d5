"""Tests of the walking-bot figures and animations: valid files, geometry, bad inputs."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from gelbots.analysis import GelLayout, StepInterval, bot_centroid, stride_per_cycle
from gelbots.errors import GelbotsInputError
from gelbots.plotting import animation
from gelbots.plotting.animation import animation_snapshots, subsample, write_animation
from gelbots.plotting.shapes3d import (
    Gel3DPanel,
    boundary_faces,
    category_colors,
    face_polygons,
    plot_gel_3d,
)
from gelbots.plotting.sweep import sweep_figure
from gelbots.plotting.timeseries import stretch_figure
from gelbots.plotting.walk import (
    LOOP_COLORS,
    REPORT_STRIDES,
    SideSnapshot,
    WalkRun,
    face_colors,
    format_temperatures,
    gait_figure,
    gait_snapshots,
    plot_gait,
    plot_strides,
    plot_walk,
    series_color,
    side_view_faces,
    strides_figure,
    time_unit,
    walk_figure,
)
from gelbots.scenarios.pattern import KINDS

HOT, COLD = 30.0, 15.0
GAIT = (("cool M", "M", COLD), ("cool R", "R", COLD), ("heat L", "L", HOT))
GAIT += (("heat M", "M", HOT), ("cool L", "L", COLD), ("heat R", "R", HOT))


def small_bot() -> GelLayout:
    """L (2x1x4) | M (6x1x2) | R (2x1x4) along x."""
    mask = np.zeros((10, 1, 4), dtype=bool)
    ids = np.zeros((10, 1, 4), dtype=int)
    mask[0:2] = True
    mask[8:10] = True
    mask[2:8, :, 1:3] = True
    ids[2:8] = 1
    ids[8:10] = 2
    return GelLayout(mask, ids, ("L", "M", "R"))


def reference(layout: GelLayout) -> np.ndarray:
    grids = np.meshgrid(*(np.arange(n) for n in layout.node_shape), indexing="ij")
    return np.stack(grids).astype(float)


def walking_series(n_cycles=1, stride=1.5, frames_per_step=3, t_step=10.0):
    """A bot that translates by ``stride`` per cycle (1/6 per gait step), M swelling in z."""
    layout = small_bot()
    names = [("equilibrate", -1, None, None), ("cool L", -1, "L", COLD)]
    names += [(n, c, b, T) for c in range(n_cycles) for n, b, T in GAIT]
    temps = {"L": HOT, "M": HOT, "R": HOT}
    steps = []
    for s, (name, cycle, block, value) in enumerate(names):
        if block:
            temps = {**temps, block: value}
        steps.append(StepInterval(s * t_step, (s + 1) * t_step, name, temps, cycle))
    times = np.linspace(0.0, steps[-1].t_end, len(steps) * frames_per_step + 1)
    shift = np.interp(times, [steps[2].t_start, steps[-1].t_end], [0.0, stride * n_cycles])
    r0 = reference(layout)
    positions = np.repeat(r0[None], times.size, axis=0)
    positions[:, 0] += shift[:, None, None, None]
    wobble = 0.2 * np.sin(times / t_step)[:, None, None, None]
    positions[:, 2, 2:9] += wobble * (r0[2, 2:9] - 2.0)
    p_u = np.repeat(np.linspace(0.0, 1.0, times.size)[:, None, None, None], 40, axis=1)
    p_u = p_u.reshape(times.size, *layout.shape)
    return layout, times, positions, steps, p_u


def assert_png(path, min_size=(200, 150)):
    with Image.open(path) as image:
        assert image.format == "PNG"
        assert image.size[0] >= min_size[0] and image.size[1] >= min_size[1]
        return image.size


# ---------------------------------------------------------------------------------------------
# Figures


def test_plot_walk_writes_a_png_for_two_runs(tmp_path):
    runs = []
    for label, stride in (("no loops", 3.2), ("loops l = 4 in M", 7.0)):
        layout, times, positions, steps, _ = walking_series(n_cycles=2, stride=stride)
        runs.append(WalkRun(label, times, bot_centroid(positions, layout)[:, 0], steps))
    path = plot_walk(tmp_path / "walk.png", runs, seconds_per_tau0=11.0, title="walk")
    assert_png(path)
    assert not list(tmp_path.glob(".*.tmp"))  # the temporary file was renamed


def test_plot_strides_writes_a_png_with_reference_lines(tmp_path):
    layout, times, positions, steps, _ = walking_series(n_cycles=3, stride=3.2)
    strides = stride_per_cycle(times, bot_centroid(positions, layout)[:, 0], steps)
    np.testing.assert_allclose(strides, [3.2] * 3, atol=1e-12)
    runs = {"no loops": strides, "loops": 2.2 * strides}
    assert_png(plot_strides(tmp_path / "strides.png", runs, references=REPORT_STRIDES))


@pytest.mark.slow
def test_plot_gait_one_and_two_columns(tmp_path):
    layout, times, positions, steps, p_u = walking_series()
    plain = gait_snapshots(times, positions, layout, steps, bottom_z=-0.5, top_z=4.5)
    assert [s.label for s in plain] == ["equilibrate", "cool L"] + [g[0] for g in GAIT]
    assert plain[2].caption == "cool M: L 15 °C, M 15 °C, R 30 °C"
    shaded = gait_snapshots(times, positions, layout, steps, -0.5, 4.5, shading=p_u)
    one = assert_png(plot_gait(tmp_path / "gait1.png", plain))
    two = assert_png(
        plot_gait(
            tmp_path / "gait2.png",
            {"no loops": plain, "loops": shaded},
            shading_label="p_U",
            title="gait",
        )
    )
    assert two[0] > 1.6 * one[0]  # two columns side by side
    assert two[1] == pytest.approx(one[1], rel=0.1)


def test_gait_snapshots_are_drawn_by_a_spawned_painter_as_here(tmp_path):
    """``gelbots walk`` sends the gait snapshots to a worker process (spawned, so pickled):
    a step's read-only temperatures must not stop them, and the drawing is the same."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    layout, times, positions, steps, p_u = walking_series()
    snapshots = {"loops": gait_snapshots(times, positions, layout, steps, shading=p_u)}
    here = plot_gait(tmp_path / "here.png", snapshots, shading_label="p_U")
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=1, mp_context=context) as painter:
        there = painter.submit(
            plot_gait, tmp_path / "there.png", snapshots, shading_label="p_U"
        ).result()
    assert np.array_equal(np.asarray(Image.open(here)), np.asarray(Image.open(there)))


def _bands(ax) -> int:
    """Step bands (axvspan rectangles) behind a centroid track."""
    return sum(1 for patch in ax.patches if patch.get_width() > 0)


def test_walk_figure_shades_every_run_with_its_own_steps_and_reads_time_in_hours():
    runs = []
    for label, t_step in (("no loops", 10.0), ("loops", 25.0)):  # different step times
        layout, times, positions, steps, _ = walking_series(n_cycles=2, t_step=t_step)
        runs.append(WalkRun(label, times, bot_centroid(positions, layout)[:, 0], steps))
    fig = walk_figure(runs, seconds_per_tau0=360.0)  # 350 τ0 = 35 h: hours read best
    panels = [ax for ax in fig.axes if ax.get_ylabel().startswith("centroid")]
    assert len(panels) == 2
    assert [_bands(ax) for ax in panels] == [len(r.steps) for r in runs]
    top = [child.get_xlabel() for child in panels[0].child_axes]
    assert any(label.startswith("time (h") for label in top), top
    assert time_unit(5 * 86400.0)[0] == "d" and time_unit(600.0)[0] == "min"
    tracks = [
        line for ax, run in zip(panels, runs) for line in ax.lines if line.get_label() == run.label
    ]
    assert [line.get_color() for line in tracks] == [
        LOOP_COLORS["no loops"],
        LOOP_COLORS["loops"],
    ]


def test_strides_legend_gives_the_mean_of_cycles_2_on_and_references_follow_the_sign():
    references = {"report, no loops": -3.2}  # a mirrored gait walks towards -x
    fig = strides_figure({"no loops": np.array([-9.0, -3.0, -3.0])}, references=references)
    texts = [t.get_text() for legend in fig.legends for t in legend.get_texts()]
    assert any("-3.00 ± 0.00" in t and "mean of cycles 2-3" in t for t in texts)
    assert any(t.startswith("report, no loops: -3.2") for t in texts)
    low, high = fig.axes[0].get_ylim()
    assert low < -9.0 and high == pytest.approx(0.0)


def test_gait_figure_has_a_colour_bar_for_the_shading():
    layout, times, positions, steps, p_u = walking_series()
    plain = gait_snapshots(times, positions, layout, steps, bottom_z=-0.5, top_z=4.5)
    shaded = gait_snapshots(times, positions, layout, steps, -0.5, 4.5, shading=p_u)
    fig = gait_figure({"no loops": plain, "loops": shaded}, shading_label="p_U")
    bars = [ax for ax in fig.axes if "p_U" in ax.get_xlabel()]
    assert len(bars) == 1  # one bar, below the shaded column (the right one) and its panels
    bar = bars[0].get_position()
    panels = [ax.get_position() for ax in fig.axes if ax is not bars[0]]
    assert bar.x0 > 0.5 and bar.y1 < min(p.y0 for p in panels)


def test_sweep_figure_joins_the_points_of_a_grid_by_lines():
    rows = [
        {"a.friction": f, "b.loop_length": l, "value": f * 1e-3 + l}
        for f in (1e3, 1e5)
        for l in (0, 4)
    ]
    fig = sweep_figure(rows, ["a.friction", "b.loop_length"], "stride_mean", title="t")
    first, second = fig.axes
    assert [len(line.get_xdata()) for line in first.lines] == [2, 2]
    assert [len(line.get_xdata()) for line in second.lines] == [2, 2]
    assert first.get_xscale() == "log" and second.get_xscale() == "linear"
    assert first.get_xlabel() == "a.friction (τ0/Δ0 (drag law))"
    assert first.get_ylabel() == "stride_mean (Δ0 per cycle)"


def test_sweep_figure_names_a_table_axis_by_its_values():
    """An axis whose values are tables (six box faces with one heat coefficient) is a
    categorical axis labelled by the distinct values, in the grid's order."""
    faces = [{f: {"heat": h} for f in ("x-", "x+", "y-", "y+", "z-", "z+")} for h in (0.08, 0.005)]
    rows = [
        {"chemistry.heat_rise": q, "chemistry.faces": table, "value": q * h}
        for q in (20, 55)
        for table, h in zip(faces, (0.08, 0.005), strict=True)
    ]
    fig = sweep_figure(rows, ["chemistry.heat_rise", "chemistry.faces"], "heating_final")
    first, second = fig.axes
    assert [line.get_label() for line in first.lines] == ["heat = 0.08", "heat = 0.005"]
    assert list(second.lines[0].get_xdata()) == ["heat = 0.08", "heat = 0.005"]
    assert [line.get_label() for line in second.lines] == ["heat_rise = 20", "heat_rise = 55"]


def test_loops_have_one_colour_in_every_figure():
    fig = stretch_figure(
        [0.0, 1.0], {"with": [1, 2], "without": [1, 1]}, colors={"with": LOOP_COLORS["loops"]}
    )
    assert fig.axes[0].lines[0].get_color() == LOOP_COLORS["loops"]
    assert series_color("loops l = 4 in M", 0) == LOOP_COLORS["loops"]
    assert series_color("no loops", 1) == LOOP_COLORS["no loops"]
    assert category_colors(KINDS) == [LOOP_COLORS[k] for k in KINDS]


def test_side_view_of_the_reference_state_is_the_unit_squares():
    layout = small_bot()
    quads, values = side_view_faces(reference(layout), layout)
    assert quads.shape == (2 * 4 + 6 * 2 + 2 * 4, 4, 2)
    np.testing.assert_allclose(quads[0], [[0, 0], [1, 0], [1, 1], [0, 1]])
    assert np.all(np.isnan(values))
    colors = face_colors(np.array([0, 1]), np.array([0.0, 1.0]), layout)
    assert colors.shape == (2, 3) and np.all((colors >= 0) & (colors <= 1))
    assert colors[0].sum() > colors[1].sum()  # larger value = darker


def test_format_temperatures_follows_the_block_order():
    assert format_temperatures({"R": 30, "L": 15, "M": 15.5}, ("L", "M", "R")) == (
        "L 15 °C, M 15.5 °C, R 30 °C"
    )


# ---------------------------------------------------------------------------------------------
# Animations


def test_gif_has_one_frame_per_snapshot(tmp_path):
    layout, times, positions, steps, p_u = walking_series()
    snapshots = animation_snapshots(times, positions, layout, steps, -0.5, 4.5, shading=p_u)
    assert len(snapshots) == times.size == 25
    assert snapshots[7].label == "cool M (cycle 1)"
    path = write_animation(tmp_path / "walk.gif", snapshots[:12], fps=8, width_px=320)
    with Image.open(path) as gif:
        assert gif.format == "GIF"
        assert gif.n_frames == 12
        assert gif.size[0] % 16 == 0 and gif.size[1] % 16 == 0


def test_gif_frames_are_capped(tmp_path):
    layout, times, positions, steps, _ = walking_series()
    snapshots = animation_snapshots(times, positions, layout, steps)
    path = write_animation(tmp_path / "capped.gif", snapshots, max_frames=6, width_px=320)
    with Image.open(path) as gif:
        assert gif.n_frames == 6
    assert len(animation_snapshots(times, positions, layout, steps, max_frames=5)) == 5
    assert subsample(1000, 200).size == 200 and subsample(1000, 200)[-1] == 999


def test_mp4_is_an_iso_bmff_file(tmp_path):
    layout, times, positions, steps, _ = walking_series()
    snapshots = animation_snapshots(times, positions, layout, steps, -0.5, 4.5)
    path = write_animation(tmp_path / "walk.mp4", snapshots[:10], fps=5, width_px=320)
    data = path.read_bytes()
    assert len(data) > 1000
    assert data[4:8] == b"ftyp"
    assert not list(tmp_path.glob(".*.tmp"))


def test_a_failed_animation_leaves_no_file(tmp_path, monkeypatch):
    layout, times, positions, steps, _ = walking_series()
    snapshots = animation_snapshots(times, positions, layout, steps)[:3]

    def broken(path, images, fps):
        next(images)
        raise RuntimeError("encoder failed")

    monkeypatch.setattr(animation, "_write_gif", broken)
    with pytest.raises(RuntimeError, match="encoder failed"):
        write_animation(tmp_path / "broken.gif", snapshots, width_px=320)
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------------------------
# 3D shapes


def test_boundary_faces_of_a_hollow_cube():
    mask = np.ones((3, 3, 3), dtype=bool)
    mask[1, 1, 1] = False
    counts = [len(cells) for _, _, cells in boundary_faces(mask)]
    assert counts == [10] * 6  # 9 outer + 1 facing the hole, per direction
    polygons, elements, axes = face_polygons(reference_grid(3, 3, 3), mask)
    assert polygons.shape == (60, 4, 3) and elements.shape == (60, 3) and axes.shape == (60,)
    x_minus = polygons[axes == 0][:9]  # the x- faces of the i = 0 layer lie on x = 0
    np.testing.assert_allclose(x_minus[..., 0], 0.0)


def reference_grid(nx, ny, nz):
    return np.stack(
        np.meshgrid(np.arange(nx + 1), np.arange(ny + 1), np.arange(nz + 1), indexing="ij")
    ).astype(float)


def test_plot_gel_3d_by_region_and_by_field(tmp_path):
    layout, times, positions, steps, p_u = walking_series()
    panels = [
        Gel3DPanel(positions[0], layout.mask, layout.region_ids, "initial"),
        Gel3DPanel(positions[-1], layout.mask, layout.region_ids, "final"),
    ]
    assert_png(plot_gel_3d(tmp_path / "regions.png", panels, categories=layout.region_names))
    panels = [Gel3DPanel(positions[-1], layout.mask, p_u[-1], "final")]
    assert_png(plot_gel_3d(tmp_path / "pu.png", panels, field_label="p_U", vmin=0, vmax=1))


# ---------------------------------------------------------------------------------------------
# Bad inputs


def test_bad_inputs_raise_clear_errors(tmp_path):
    layout, times, positions, steps, p_u = walking_series()
    with pytest.raises(GelbotsInputError, match="centroid_x shape"):
        WalkRun("bad", times, np.zeros(times.size - 1))
    with pytest.raises(GelbotsInputError, match="no runs"):
        plot_walk(tmp_path / "w.png", [])
    with pytest.raises(GelbotsInputError, match="no run has a completed cycle"):
        plot_strides(tmp_path / "s.png", {"a": []})
    with pytest.raises(GelbotsInputError, match="positions must have shape"):
        SideSnapshot(positions[0][:, :-1], layout)
    with pytest.raises(GelbotsInputError, match="shading must have"):
        SideSnapshot(positions[0], layout, shading=np.zeros((2, 2, 2)))
    with pytest.raises(GelbotsInputError, match="no snapshots"):
        plot_gait(tmp_path / "g.png", [])
    with pytest.raises(GelbotsInputError, match="cycle = 3"):
        gait_snapshots(times, positions, layout, steps, cycle=3)
    with pytest.raises(GelbotsInputError, match=r"\.png, \.pdf or \.svg"):
        plot_walk(tmp_path / "w.jpg", [WalkRun("a", times, times)])
    snapshots = animation_snapshots(times, positions, layout, steps)
    with pytest.raises(GelbotsInputError, match=r"\.gif or \.mp4"):
        write_animation(tmp_path / "a.avi", snapshots)
    with pytest.raises(GelbotsInputError, match="no frames"):
        write_animation(tmp_path / "a.gif", [])
    with pytest.raises(GelbotsInputError, match="F = "):
        animation_snapshots(times[:-1], positions, layout)
    with pytest.raises(GelbotsInputError, match="values must have"):
        Gel3DPanel(positions[0], layout.mask, np.zeros(3))
    with pytest.raises(GelbotsInputError, match="integers in"):
        plot_gel_3d(
            tmp_path / "c.png", [Gel3DPanel(positions[0], layout.mask, p_u[5])], categories=("L",)
        )
    assert list(tmp_path.iterdir()) == []
