"""Walking metrics from plain numpy data: centroids, strides, slip, anchoring (docs/model.md §8).

Everything here works on numpy arrays, so it is independent of the engine and the scenarios:

* a gel layout: element mask (Nx, Ny, Nz) bool, region ids (Nx, Ny, Nz) int (index into the
  region names, e.g. ``("L", "M", "R")``); element (i, j, k) has the corner nodes
  (i+a, j+b, k+c), a, b, c in {0, 1} (:class:`GelLayout`);
* a time series: times (F,) in τ0 and node positions (F, 3, Nx+1, Ny+1, Nz+1) in Δ0, optionally
  per-node plate contact flags (F, Nx+1, Ny+1, Nz+1) bool;
* protocol step intervals (t_start, t_end, label, temperatures, cycle) (:class:`StepInterval`);
  cycle < 0 marks the initial (non-repeated) steps, cycles 0, 1, ... the repeated gait.

A step's *end state* is the last frame at or before its end time, its *start state* the last
frame at or before its start time. The stride of a cycle is the centroid x-displacement from the
start state of its first step to the end state of its last step (consecutive cycle ends, the
first cycle measured from the state before it).

Units: lengths in Δ0 (1 Δ0 = 40 µm in the report), times in τ0 (seconds via an optional
seconds-per-τ0 factor), temperatures in °C.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import NamedTuple

import numpy as np

from gelbots.errors import GelbotsInputError
from gelbots.units import MICRONS_PER_UNIT

_TIME_TOLERANCE = 1e-9  # relative tolerance when matching step times to frame times


def require(ok: bool, message: str) -> None:
    """GelbotsInputError(message) unless ``ok`` (also for the plotting modules)."""
    if not ok:
        raise GelbotsInputError(message)


# ---------------------------------------------------------------------------------------------
# Layout and protocol intervals


@dataclass(frozen=True, eq=False)
class GelLayout:
    """Shape and regions of one gel on a structured grid (validated on construction).

    Parameters
    ----------
    mask : bool array, shape (Nx, Ny, Nz)
        Active elements; at least one.
    region_ids : int array, shape (Nx, Ny, Nz)
        Region of every element, an index into ``region_names`` (ignored where inactive).
    region_names : sequence of str
        Distinct region names, e.g. ``("L", "M", "R")``.
    """

    mask: np.ndarray
    region_ids: np.ndarray
    region_names: tuple[str, ...]

    def __post_init__(self) -> None:
        mask = np.asarray(self.mask)
        ids = np.asarray(self.region_ids)
        names = tuple(self.region_names)
        require(mask.ndim == 3, f"mask must have shape (Nx, Ny, Nz); got {mask.shape}")
        require(mask.dtype == bool, f"mask must be a bool array; got dtype {mask.dtype}")
        require(bool(mask.any()), "mask has no active element")
        require(
            ids.shape == mask.shape,
            f"region_ids shape {ids.shape} must equal the mask shape {mask.shape}",
        )
        require(
            np.issubdtype(ids.dtype, np.integer),
            f"region_ids must be integers; got dtype {ids.dtype}",
        )
        require(len(names) > 0, "region_names is empty")
        require(len(set(names)) == len(names), f"region_names {names} are not distinct")
        active = ids[mask]
        require(
            bool(np.all((active >= 0) & (active < len(names)))),
            f"region_ids of active elements must be in [0, {len(names) - 1}] "
            f"(one per region name); got [{active.min()}, {active.max()}]",
        )
        object.__setattr__(self, "mask", mask)
        object.__setattr__(self, "region_ids", ids)
        object.__setattr__(self, "region_names", names)

    @property
    def shape(self) -> tuple[int, int, int]:
        """Grid size (Nx, Ny, Nz) in elements."""
        return tuple(int(n) for n in self.mask.shape)

    @property
    def node_shape(self) -> tuple[int, int, int]:
        """Node grid size (Nx+1, Ny+1, Nz+1)."""
        return tuple(n + 1 for n in self.shape)

    def region_masks(self) -> np.ndarray:
        """Active elements of each region, bool array (R, Nx, Ny, Nz) in name order."""
        codes = np.arange(len(self.region_names)).reshape(-1, 1, 1, 1)
        return self.mask[None] & (self.region_ids[None] == codes)

    def region_node_masks(self) -> np.ndarray:
        """Nodes that are corners of each region's active elements, bool (R, X, Y, Z).

        Nodes shared by two regions (blocks joined at a face) belong to both.
        """
        elements = self.region_masks()
        nodes = np.zeros((len(self.region_names), *self.node_shape), dtype=bool)
        nx, ny, nz = self.shape
        for a in (0, 1):
            for b in (0, 1):
                for c in (0, 1):
                    nodes[:, a : a + nx, b : b + ny, c : c + nz] |= elements
        return nodes


class StepInterval(NamedTuple):
    """One protocol step as run: its time interval, label, temperatures and cycle.

    Attributes
    ----------
    t_start, t_end : float
        Start and end time, τ0, t_start <= t_end.
    label : str
        Step name, e.g. ``"cool M"``.
    temperatures : mapping of str to float
        Temperature of every region during the step, °C.
    cycle : int
        Cycle index: < 0 for the initial steps, 0, 1, ... for the repeated gait.
    """

    t_start: float
    t_end: float
    label: str
    temperatures: Mapping[str, float]
    cycle: int


def as_step_intervals(steps: Iterable[Sequence]) -> tuple[StepInterval, ...]:
    """Validate protocol steps and return them as :class:`StepInterval` tuples.

    Parameters
    ----------
    steps : iterable of (t_start, t_end, label, temperatures, cycle)
        Steps in time order (tuples or :class:`StepInterval`); times in τ0; the steps must not
        overlap and each cycle's steps must be contiguous in the list.

    Returns
    -------
    tuple of StepInterval

    Raises
    ------
    GelbotsInputError
        On a malformed entry, t_end < t_start, overlapping steps, or a cycle split in two.
    """
    out = []
    for index, entry in enumerate(steps):
        require(
            len(entry) == 5,
            f"steps[{index}] must be (t_start, t_end, label, temperatures, cycle); got {entry!r}",
        )
        t_start, t_end, label, temperatures, cycle = entry
        step = StepInterval(
            float(t_start),
            float(t_end),
            str(label),
            MappingProxyType(dict(temperatures)),
            int(cycle),
        )
        require(
            math.isfinite(step.t_start) and math.isfinite(step.t_end),
            f"steps[{index}] ({step.label!r}): times must be finite",
        )
        require(
            step.t_end >= step.t_start,
            f"steps[{index}] ({step.label!r}): t_end = {step.t_end:g} < t_start = {step.t_start:g}",
        )
        if out:
            require(
                step.t_start >= out[-1].t_end - _time_tol(step.t_start),
                f"steps[{index}] ({step.label!r}) starts at {step.t_start:g} before the previous "
                f"step ends ({out[-1].t_end:g}); steps must be in time order",
            )
        out.append(step)
    seen: list[int] = []
    for step in out:
        if not seen or seen[-1] != step.cycle:
            require(
                step.cycle not in seen,
                f"the steps of cycle {step.cycle} are not contiguous in the step list",
            )
            seen.append(step.cycle)
    return tuple(out)


def _time_tol(t: float) -> float:
    return _TIME_TOLERANCE * max(1.0, abs(t))


# ---------------------------------------------------------------------------------------------
# Input checks for series


def _times(times) -> np.ndarray:
    t = np.asarray(times, dtype=float)
    require(t.ndim == 1, f"times must have shape (F,); got {t.shape}")
    require(t.size > 0, "times is empty: a series needs at least one frame")
    require(bool(np.all(np.isfinite(t))), "times must be finite")
    require(bool(np.all(np.diff(t) > 0)), "times must be strictly increasing")
    return t


def _positions(positions, layout: GelLayout, n_frames: int | None = None) -> np.ndarray:
    r = np.asarray(positions, dtype=float)
    expected = (3, *layout.node_shape)
    require(
        r.ndim in (4, 5) and r.shape[-4:] == expected,
        f"positions must have shape (3, X, Y, Z) or (F, 3, X, Y, Z) with (3, X, Y, Z) = "
        f"{expected}; got {r.shape}",
    )
    if n_frames is not None:
        require(
            r.ndim == 5 and r.shape[0] == n_frames,
            f"positions must have shape (F, 3, X, Y, Z) with F = {n_frames} frames; got {r.shape}",
        )
    return r


def _contact(flags, name: str, layout: GelLayout, n_frames: int) -> np.ndarray:
    c = np.asarray(flags)
    expected = (n_frames, *layout.node_shape)
    require(c.shape == expected, f"{name} must have shape (F, X, Y, Z) = {expected}; got {c.shape}")
    require(c.dtype == bool, f"{name} must be a bool array; got dtype {c.dtype}")
    return c


# ---------------------------------------------------------------------------------------------
# Centroids


def element_centres(positions) -> np.ndarray:
    """Element centres, the mean of the 8 corner nodes of every element.

    Parameters
    ----------
    positions : array, shape (..., 3, Nx+1, Ny+1, Nz+1)
        Node positions, Δ0 (leading axes, e.g. frames, are kept).

    Returns
    -------
    ndarray, shape (..., 3, Nx, Ny, Nz)
        Centre of every element (active or not), Δ0.
    """
    r = np.asarray(positions, dtype=float)
    require(
        r.ndim >= 4 and r.shape[-4] == 3 and min(r.shape[-3:]) >= 2,
        f"positions must have shape (..., 3, X, Y, Z) with X, Y, Z >= 2; got {r.shape}",
    )
    total = np.zeros((*r.shape[:-3], *(n - 1 for n in r.shape[-3:])))
    for a in (0, 1):
        for b in (0, 1):
            for c in (0, 1):
                total += r[
                    ..., a : r.shape[-3] - 1 + a, b : r.shape[-2] - 1 + b, c : r.shape[-1] - 1 + c
                ]
    return total / 8.0


def region_centroids(positions, layout: GelLayout) -> np.ndarray:
    """Centroid of every region: the mean of the centres of its active elements.

    Parameters
    ----------
    positions : array, shape (3, X, Y, Z) or (F, 3, X, Y, Z)
        Node positions, Δ0.
    layout : GelLayout
        Mask and regions of the gel.

    Returns
    -------
    ndarray, shape (R, 3) or (F, R, 3)
        Centroids in the order of ``layout.region_names``, Δ0; NaN for a region without
        active elements.
    """
    centres = element_centres(_positions(positions, layout))
    weights = layout.region_masks().astype(float)  # (R, Nx, Ny, Nz)
    counts = weights.sum(axis=(1, 2, 3))
    sums = np.einsum("...dijk,rijk->...rd", centres, weights)
    with np.errstate(invalid="ignore", divide="ignore"):
        return sums / counts[:, None]


def bot_centroid(positions, layout: GelLayout) -> np.ndarray:
    """Centroid of the whole gel: the mean of the centres of all active elements.

    Parameters
    ----------
    positions : array, shape (3, X, Y, Z) or (F, 3, X, Y, Z)
        Node positions, Δ0.
    layout : GelLayout
        Mask of the gel.

    Returns
    -------
    ndarray, shape (3,) or (F, 3)
        Centroid, Δ0 (every element weighs the same: its reference volume).
    """
    centres = element_centres(_positions(positions, layout))
    weights = layout.mask.astype(float)
    return np.einsum("...dijk,ijk->...d", centres, weights) / weights.sum()


# ---------------------------------------------------------------------------------------------
# Frames of steps and cycles


def frame_index_at(times, t: float) -> int:
    """Index of the last frame at or before time ``t`` (within a 1e-9 relative tolerance).

    Parameters
    ----------
    times : array, shape (F,)
        Frame times, τ0, strictly increasing.
    t : float
        Time, τ0, in [times[0], times[-1]] (up to the tolerance).

    Returns
    -------
    int

    Raises
    ------
    GelbotsInputError
        If ``t`` lies outside the recorded times.
    """
    times = _times(times)
    tol = _time_tol(t)
    require(
        times[0] - tol <= t <= times[-1] + tol,
        f"time {t:g} τ0 is outside the recorded times [{times[0]:g}, {times[-1]:g}] τ0",
    )
    return max(int(np.searchsorted(times, t + tol, side="right")) - 1, 0)


def step_frames(times, steps) -> np.ndarray:
    """Start and end frame of every step.

    Parameters
    ----------
    times : array, shape (F,)
        Frame times, τ0.
    steps : iterable of (t_start, t_end, label, temperatures, cycle)
        Protocol steps (see :func:`as_step_intervals`).

    Returns
    -------
    ndarray of int, shape (S, 2)
        ``[start_frame, end_frame]`` per step: the last frame at or before t_start / t_end.
    """
    steps = as_step_intervals(steps)
    out = np.zeros((len(steps), 2), dtype=int)
    for index, step in enumerate(steps):
        out[index] = frame_index_at(times, step.t_start), frame_index_at(times, step.t_end)
    return out


class Cycle(NamedTuple):
    """One cycle of the gait: its index, the indices of its steps, and its time interval (τ0)."""

    cycle: int
    first_step: int
    last_step: int
    t_start: float
    t_end: float


def cycles(steps) -> tuple[Cycle, ...]:
    """The cycles (cycle index >= 0) of a protocol, in order.

    Parameters
    ----------
    steps : iterable of (t_start, t_end, label, temperatures, cycle)
        Protocol steps.

    Returns
    -------
    tuple of Cycle
        One per distinct cycle index >= 0; ``first_step``/``last_step`` index ``steps``.
    """
    steps = as_step_intervals(steps)
    out: list[Cycle] = []
    for index, step in enumerate(steps):
        if step.cycle < 0:
            continue
        if out and out[-1].cycle == step.cycle:
            out[-1] = out[-1]._replace(last_step=index, t_end=step.t_end)
        else:
            out.append(Cycle(step.cycle, index, index, step.t_start, step.t_end))
    return tuple(out)


def cycle_durations(steps) -> np.ndarray:
    """Duration of every cycle, τ0, shape (C,) (multiply by seconds per τ0 for seconds)."""
    return np.array([c.t_end - c.t_start for c in cycles(steps)], dtype=float)


# ---------------------------------------------------------------------------------------------
# Displacements and strides


def _series_values(times, values, name: str) -> tuple[np.ndarray, np.ndarray]:
    t = _times(times)
    v = np.asarray(values, dtype=float)
    require(
        v.ndim >= 1 and v.shape[0] == t.size,
        f"{name} must have one row per frame, shape (F, ...) with F = {t.size}; got {v.shape}",
    )
    return t, v


def step_displacements(times, values, steps) -> np.ndarray:
    """Change of a per-frame quantity over every step (end state minus start state).

    Parameters
    ----------
    times : array, shape (F,)
        Frame times, τ0.
    values : array, shape (F, ...)
        E.g. the centroid x (F,) or the block centroids' x (F, R), Δ0.
    steps : iterable of (t_start, t_end, label, temperatures, cycle)
        Protocol steps.

    Returns
    -------
    ndarray, shape (S, ...)
    """
    t, v = _series_values(times, values, "values")
    frames = step_frames(t, steps)
    return v[frames[:, 1]] - v[frames[:, 0]]


def stride_per_cycle(times, centroid_x, steps) -> np.ndarray:
    """Stride of every cycle: the x-displacement of the centroid over the cycle.

    Parameters
    ----------
    times : array, shape (F,)
        Frame times, τ0.
    centroid_x : array, shape (F,)
        x of the bot centroid (or of one block's centroid) per frame, Δ0.
    steps : iterable of (t_start, t_end, label, temperatures, cycle)
        Protocol steps; cycles are the steps with cycle index >= 0.

    Returns
    -------
    ndarray, shape (C,)
        x at the end of cycle c minus x at its start (the end of the previous cycle, or for
        the first cycle the state just before it), Δ0. Empty if the protocol has no cycle.
    """
    t, x = _series_values(times, centroid_x, "centroid_x")
    require(x.ndim == 1, f"centroid_x must have shape (F,); got {x.shape}")
    out = np.zeros(0)
    gait = cycles(steps)
    if gait:
        ends = [frame_index_at(t, gait[0].t_start)]
        ends += [frame_index_at(t, c.t_end) for c in gait]
        out = np.diff(x[ends])
    return out


def mean_stride_cycles(n_cycles: int) -> tuple[int, ...]:
    """The cycles (1-based) that the mean stride averages: 2..C when there are C >= 2 cycles,
    else cycle 1 (none without cycles).

    Cycle 1 starts from the state after the initial steps (equilibrate, cool L), whose
    pre-stress differs slightly from the state every later cycle starts from; later cycles
    repeat to three digits (docs/walking.md). This is the one definition of the mean stride
    of the package (summary.json, figures, ``gelbots run``'s headline, the API).
    """
    require(n_cycles >= 0, f"n_cycles = {n_cycles!r} must be >= 0")
    return tuple(range(2, n_cycles + 1)) if n_cycles >= 2 else tuple(range(1, n_cycles + 1))


def mean_stride(strides) -> float:
    """Mean of the strides of :func:`mean_stride_cycles`, Δ0 (NaN without cycles).

    Parameters
    ----------
    strides : array, shape (C,)
        Stride of every cycle (:func:`stride_per_cycle`), Δ0.
    """
    s = np.asarray(strides, dtype=float).reshape(-1)
    used = [c - 1 for c in mean_stride_cycles(s.size)]
    return float(np.mean(s[used])) if used else math.nan


# ---------------------------------------------------------------------------------------------
# Contact: slip and anchoring


def contact_slip(times, positions, contact, layout: GelLayout, steps) -> np.ndarray:
    """Mean x-slip of each block's plate-contact nodes during every step.

    Between consecutive frames f, f+1 of a step, the contact set of a block is its nodes in
    contact at both frames; the step's slip is the sum over its frame pairs of the mean
    x-displacement of that set (pairs with an empty set add nothing). A block anchored by
    no-slip contact has slip 0; one that slides rigidly by d while touching has slip d.

    Parameters
    ----------
    times : array, shape (F,)
        Frame times, τ0.
    positions : array, shape (F, 3, X, Y, Z)
        Node positions, Δ0.
    contact : bool array, shape (F, X, Y, Z)
        Node in contact with a plate (e.g. ``on_bottom``, ``on_top`` or their ``|``).
    layout : GelLayout
        Mask and regions (blocks) of the gel.
    steps : iterable of (t_start, t_end, label, temperatures, cycle)
        Protocol steps.

    Returns
    -------
    ndarray, shape (S, R)
        Slip per step and block (order of ``layout.region_names``), Δ0; NaN where the block
        had no node in contact during the step.
    """
    t = _times(times)
    r = _positions(positions, layout, t.size)
    c = _contact(contact, "contact", layout, t.size)
    frames = step_frames(t, steps)
    nodes = layout.region_node_masks().astype(float)  # (R, X, Y, Z)
    touching = (c[:-1] & c[1:]).astype(float)  # (F-1, X, Y, Z)
    dx = np.diff(r[:, 0], axis=0)
    moved = np.einsum("fxyz,rxyz->fr", dx * touching, nodes)
    count = np.einsum("fxyz,rxyz->fr", touching, nodes)
    increments = np.divide(moved, count, out=np.zeros_like(moved), where=count > 0)
    zero = np.zeros((1, nodes.shape[0]))
    cum_slip = np.concatenate([zero, np.cumsum(increments, axis=0)])
    cum_count = np.concatenate([zero, np.cumsum(count, axis=0)])
    slip = cum_slip[frames[:, 1]] - cum_slip[frames[:, 0]]
    touched = cum_count[frames[:, 1]] - cum_count[frames[:, 0]] > 0
    return np.where(touched, slip, np.nan)


def plate_contacts(on_bottom, on_top, layout: GelLayout, frames) -> tuple[np.ndarray, np.ndarray]:
    """Which blocks touch the bottom and the top plate at given frames.

    Parameters
    ----------
    on_bottom, on_top : bool array, shape (F, X, Y, Z)
        Per-node contact with the bottom / top plate.
    layout : GelLayout
        Mask and regions (blocks) of the gel.
    frames : sequence of int, shape (N,)
        Frame indices, e.g. the step end frames (``step_frames(...)[:, 1]``).

    Returns
    -------
    touches_bottom, touches_top : bool ndarray, shape (N, R)
        Some node of the block is on the plate at that frame.
    """
    bottom = np.asarray(on_bottom)
    require(bottom.ndim == 4, f"on_bottom must have shape (F, X, Y, Z); got {bottom.shape}")
    bottom = _contact(bottom, "on_bottom", layout, bottom.shape[0])
    top = _contact(on_top, "on_top", layout, bottom.shape[0])
    index = np.asarray(frames, dtype=int).reshape(-1)
    require(
        bool(np.all((index >= 0) & (index < bottom.shape[0]))),
        f"frames must be in [0, {bottom.shape[0] - 1}]; got {index.tolist()}",
    )
    nodes = layout.region_node_masks()
    on = [np.any(flags[index][:, None] & nodes[None], axis=(2, 3, 4)) for flags in (bottom, top)]
    return on[0], on[1]


def plates_held(times, positions, layout: GelLayout, steps, bottom_z, top_z, tolerance=1e-6):
    """Whether the gel touches both plates in every frame from the first gait cycle on (the
    bot never lets go of the plates; the initial steps are not checked: the bot starts hot,
    free of the top plate).

    Parameters
    ----------
    times : array, shape (F,)
        Frame times, τ0.
    positions : array, shape (F, 3, X, Y, Z)
        Node positions, Δ0.
    layout : GelLayout
    steps : iterable of (t_start, t_end, label, temperatures, cycle)
    bottom_z, top_z : float
        Plate heights, Δ0.
    tolerance : float
        A node within this distance of a plate touches it, Δ0
        (:class:`gelbots.contact.Plates`).

    Returns
    -------
    bool
        True also when no frame lies in the cycles.
    """
    t = _times(times)
    z = _positions(positions, layout, t.size)[:, 2]
    starts = [step.t_start for step in as_step_intervals(steps) if step.cycle >= 0]
    if not starts:
        return True
    frames = t >= min(starts) - _time_tol(min(starts))
    nodes = np.asarray(layout.region_node_masks()).any(axis=0)
    z = z[frames][:, nodes]
    bottom = np.any(z <= bottom_z + tolerance, axis=1)
    top = np.any(z >= top_z - tolerance, axis=1)
    return bool(np.all(bottom & top))


def anchor_state(touches_bottom: bool, touches_top: bool) -> str:
    """Contact state of a block: "anchored" (both plates), "bottom", "top" or "free"."""
    if touches_bottom and touches_top:
        return "anchored"
    return "bottom" if touches_bottom else "top" if touches_top else "free"


# ---------------------------------------------------------------------------------------------
# Small helpers


def equilibrium_reached(speeds, tol: float) -> bool:
    """Whether a gel is at rest: every node speed is finite and below ``tol``.

    Parameters
    ----------
    speeds : array, any non-empty shape
        Node speeds |v| (or per-frame maxima), Δ0/τ0.
    tol : float
        Rest tolerance, Δ0/τ0, > 0 (docs/model.md §4.6 suggests 1e-6).

    Returns
    -------
    bool
    """
    require(tol > 0 and math.isfinite(tol), f"tol = {tol!r} must be a positive finite speed")
    v = np.abs(np.asarray(speeds, dtype=float))
    require(v.size > 0, "speeds is empty")
    return bool(np.all(np.isfinite(v)) and v.max() < tol)


def swelling_ratio(volumes, reference) -> np.ndarray:
    """Linear swelling ratio lambda = (V / V_ref)^(1/3) (the volume ratio is lambda**3).

    Parameters
    ----------
    volumes : array
        Volumes, Δ0³ (element or total volumes).
    reference : float or array broadcastable to ``volumes``
        Reference volumes, Δ0³, > 0 (e.g. the as-prepared volume, 1 per element).

    Returns
    -------
    ndarray
        lambda, dimensionless, shape of the broadcast inputs.
    """
    v = np.asarray(volumes, dtype=float)
    ref = np.asarray(reference, dtype=float)
    require(bool(np.all(ref > 0)), "reference volumes must be > 0")
    require(bool(np.all(v >= 0)), "volumes must be >= 0")
    return np.cbrt(v / ref)


# ---------------------------------------------------------------------------------------------
# Self-heating: what the heating theta(t) did


#: Behaviours of :func:`heating_behaviour`.
HEATING_BEHAVIOURS = ("settles", "oscillates", "runaway", "still rising", "still falling")


def heating_behaviour(times, theta, amplitude: float = 0.1, cycles: int = 2) -> dict:
    """Classify a heating history theta(t): it settles, oscillates, or runs away.

    The criterion (docs/chemistry.md). A *reversal* is a turn of theta by at least
    ``amplitude`` from its last extreme (a turning point detector with that hysteresis, so
    wiggles below it count for nothing); a full cycle is two reversals. Then, in order:

    * "oscillates": at least ``2 cycles`` reversals;
    * "settles": theta changed by less than ``amplitude`` over the last fifth of the run;
    * "runaway": still rising by ``amplitude`` or more over the last fifth, and not slower
      over its second half than over its first (no sign of an approach to a level);
    * "still rising" (slowing down: approaching a hotter level not reached within the run) or
      "still falling".

    Parameters
    ----------
    times : array (F,)
        Frame times, τ0, increasing, F >= 2.
    theta : array (F,)
        Heating (temperature rise above the bath), K.
    amplitude : float
        Smallest swing that counts, K (> 0).
    cycles : int
        Full cycles that make an oscillation (>= 1).

    Returns
    -------
    dict
        ``behaviour`` (one of :data:`HEATING_BEHAVIOURS`), ``reversals``, ``cycles`` (full
        ones), ``first_swing``, ``last_swing`` (K, the first and last
        complete swings from one turn to the next, 0 with fewer than two turns: a damped
        oscillation has a last swing below its first), ``period``
        (τ0, the mean time between successive maxima; None with fewer than two), ``final``,
        ``max`` (K) and ``drift`` (K, the change over the last fifth of the run).
    """
    t = np.asarray(times, dtype=float)
    y = np.asarray(theta, dtype=float)
    require(t.ndim == 1 and t.shape == y.shape and t.size >= 2, "times and theta: two or more")
    require(bool(np.all(np.isfinite(y))), "theta must be finite")
    require(amplitude > 0 and cycles >= 1, "amplitude must be > 0 and cycles >= 1")
    # turning points with hysteresis: the trend is set once theta has moved by amplitude;
    # then ext follows the running extreme and a move back by amplitude is a reversal
    direction, high, low, ext, turns = 0, 0, 0, 0, []
    for k in range(1, y.size):
        if direction == 0:
            high, low = (k if y[k] >= y[high] else high), (k if y[k] <= y[low] else low)
            if y[high] - y[low] >= amplitude:
                direction = 1 if high > low else -1
                ext = high if direction > 0 else low
        elif direction * (y[k] - y[ext]) > 0:
            ext = k
        elif direction * (y[ext] - y[k]) >= amplitude:
            turns.append(ext)
            direction, ext = -direction, k
    extremes = [*turns, ext]
    swings = np.abs(np.diff(y[turns]))  # complete swings, from one turn to the next
    # a turn is a maximum when theta fell from it to the next extreme
    maxima = [t[i] for n, i in enumerate(turns) if y[i] > y[extremes[n + 1]]]
    start = int(np.searchsorted(t, t[-1] - 0.2 * (t[-1] - t[0])))
    start = min(start, y.size - 2)
    drift = float(y[-1] - y[start])
    middle = (start + y.size - 1) // 2
    if len(turns) >= 2 * cycles:
        behaviour = "oscillates"
    elif abs(drift) < amplitude:
        behaviour = "settles"
    elif drift > 0:
        first = (y[middle] - y[start]) / max(t[middle] - t[start], 1e-300)
        second = (y[-1] - y[middle]) / max(t[-1] - t[middle], 1e-300)
        behaviour = "runaway" if second >= first else "still rising"
    else:
        behaviour = "still falling"
    return {
        "behaviour": behaviour,
        "reversals": len(turns),
        "cycles": len(turns) // 2,
        "first_swing": float(swings[0]) if swings.size else 0.0,
        "last_swing": float(swings[-1]) if swings.size else 0.0,
        "period": float(np.mean(np.diff(maxima))) if len(maxima) >= 2 else None,
        "final": float(y[-1]),
        "max": float(y.max()),
        "drift": drift,
    }


# ---------------------------------------------------------------------------------------------
# Summary


def _json_float(value) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


@dataclass(frozen=True)
class StepMetrics:
    """What happened during one protocol step (lengths Δ0, times τ0, temperatures °C).

    Attributes
    ----------
    label, cycle, t_start, t_end, temperatures
        As in :class:`StepInterval`.
    centroid_dx : float
        x-displacement of the bot centroid over the step.
    block_dx : mapping of str to float
        x-displacement of every block's centroid.
    slip : mapping of str to float or None
        Mean x-slip of every block's contact nodes (either plate; :func:`contact_slip`);
        None without contact (or without contact data).
    contact : mapping of str to str or None
        Block state at the end of the step: "anchored", "bottom", "top", "free"
        (:func:`anchor_state`); None without contact data.
    """

    label: str
    cycle: int
    t_start: float
    t_end: float
    temperatures: Mapping[str, float]
    centroid_dx: float
    block_dx: Mapping[str, float]
    slip: Mapping[str, float | None]
    contact: Mapping[str, str | None]

    def to_dict(self) -> dict:
        """JSON-friendly dict (floats, strings, None)."""
        return {
            "label": self.label,
            "cycle": self.cycle,
            "t_start": self.t_start,
            "t_end": self.t_end,
            "temperatures": {k: float(v) for k, v in self.temperatures.items()},
            "centroid_dx": _json_float(self.centroid_dx),
            "block_dx": {k: _json_float(v) for k, v in self.block_dx.items()},
            "slip": {k: None if v is None else _json_float(v) for k, v in self.slip.items()},
            "contact": dict(self.contact),
            "anchored": [k for k, v in self.contact.items() if v == "anchored"],
        }


@dataclass(frozen=True)
class WalkMetrics:
    """Summary of a walking run (lengths Δ0, times τ0).

    Attributes
    ----------
    region_names : tuple of str
        Blocks, e.g. ("L", "M", "R").
    strides : tuple of float
        Centroid stride of every cycle (:func:`stride_per_cycle`), Δ0.
    cycle_durations : tuple of float
        Duration of every cycle, τ0.
    initial_x, final_x : float
        Centroid x in the first and the last frame, Δ0.
    steps : tuple of StepMetrics
        Per-step displacements, slip and contact state.
    seconds_per_tau0 : float or None
        Time unit, s; None if unknown.
    microns_per_unit : float
        Length unit Δ0 in µm (40 in the report).
    """

    region_names: tuple[str, ...]
    strides: tuple[float, ...]
    cycle_durations: tuple[float, ...]
    initial_x: float
    final_x: float
    steps: tuple[StepMetrics, ...]
    seconds_per_tau0: float | None = None
    microns_per_unit: float = MICRONS_PER_UNIT

    @property
    def n_cycles(self) -> int:
        """Number of cycles."""
        return len(self.strides)

    @property
    def stride_mean_cycles(self) -> tuple[int, ...]:
        """The cycles (1-based) of the mean stride (:func:`mean_stride_cycles`)."""
        return mean_stride_cycles(self.n_cycles)

    def _used(self, values: Sequence[float]) -> np.ndarray:
        return np.asarray(values, dtype=float)[[c - 1 for c in self.stride_mean_cycles]]

    @property
    def stride_mean(self) -> float:
        """Mean stride per cycle over :attr:`stride_mean_cycles`, Δ0 (NaN without cycles)."""
        return mean_stride(self.strides)

    @property
    def stride_std(self) -> float:
        """Sample standard deviation of the strides of :attr:`stride_mean_cycles` (ddof = 1;
        0 for one cycle), Δ0 (NaN without cycles)."""
        used = self._used(self.strides)
        if used.size < 2:
            return 0.0 if used.size else math.nan
        return float(np.std(used, ddof=1))

    @property
    def cycle_time_mean(self) -> float:
        """Mean duration of the cycles of :attr:`stride_mean_cycles`, τ0 (NaN without)."""
        used = self._used(self.cycle_durations)
        return float(np.mean(used)) if used.size else math.nan

    @property
    def speed(self) -> float:
        """Mean walking speed over :attr:`stride_mean_cycles`: stride mean / cycle time mean,
        Δ0/τ0 (NaN without cycles)."""
        time = self.cycle_time_mean
        return self.stride_mean / time if time > 0 else math.nan

    def to_dict(self) -> dict:
        """JSON-friendly dict for summary.json (floats, lists, strings, None for unknowns)."""
        um = self.microns_per_unit
        seconds = self.seconds_per_tau0
        return {
            "region_names": list(self.region_names),
            "n_cycles": self.n_cycles,
            "length_unit_um": um,
            "seconds_per_tau0": seconds,
            "stride_per_cycle": [float(s) for s in self.strides],
            "stride_per_cycle_um": [float(s) * um for s in self.strides],
            "stride_mean": _json_float(self.stride_mean),
            "stride_mean_cycles": list(self.stride_mean_cycles),
            "stride_std": _json_float(self.stride_std),
            "stride_mean_um": _json_float(self.stride_mean * um),
            "cycle_time_tau0": [float(d) for d in self.cycle_durations],
            "cycle_time_s": None
            if seconds is None
            else [d * seconds for d in self.cycle_durations],
            "speed_per_tau0": _json_float(self.speed),
            "speed_um_per_s": None if seconds is None else _json_float(self.speed * um / seconds),
            "initial_x": float(self.initial_x),
            "final_x": float(self.final_x),
            "total_displacement": float(self.final_x - self.initial_x),
            "steps": [step.to_dict() for step in self.steps],
        }


#: Largest slip of a block's plate-contact nodes during one step that counts as anchored, Δ0
#: (the default bot slips by less than 0.05 per step; with friction 1e3 or 500 by 1-1.5).
ANCHOR_SLIP_LIMIT = 0.1


def anchor_slip_warning(metrics: WalkMetrics, limit: float = ANCHOR_SLIP_LIMIT) -> str | None:
    """One line when a block slid along a plate by more than ``limit`` during a step (its
    anchor did not hold: the stride is shortened by the slip), else None.

    Parameters
    ----------
    metrics : WalkMetrics
        With slip (from a run with plate-contact data).
    limit : float
        Largest |slip| per step, Δ0.
    """
    worst = max(
        (
            (abs(v), name, step)
            for step in metrics.steps
            for name, v in step.slip.items()
            if v is not None
        ),
        default=None,
        key=lambda item: item[0],
    )
    if worst is None or worst[0] <= limit:
        return None
    slip, name, step = worst
    where = "" if step.cycle < 0 else f" (cycle {step.cycle + 1})"
    return (
        f"block {name} slid {slip:.2f} Δ0 along a plate during step {step.label!r}{where} "
        f"(limit {limit:g} Δ0): the anchors do not hold and the stride is shortened; raise "
        "the plate friction"
    )


def walk_metrics(
    times,
    positions,
    layout: GelLayout,
    steps,
    on_bottom=None,
    on_top=None,
    seconds_per_tau0: float | None = None,
    microns_per_unit: float = MICRONS_PER_UNIT,
) -> WalkMetrics:
    """Strides, per-step displacements, slip and anchoring of a walking run.

    Parameters
    ----------
    times : array, shape (F,)
        Frame times, τ0, strictly increasing.
    positions : array, shape (F, 3, X, Y, Z)
        Node positions, Δ0.
    layout : GelLayout
        Mask and regions (blocks) of the gel.
    steps : iterable of (t_start, t_end, label, temperatures, cycle)
        Protocol steps in time order, inside [times[0], times[-1]].
    on_bottom, on_top : bool array, shape (F, X, Y, Z), optional
        Per-node plate contact; give both or neither (without them slip and contact are None).
    seconds_per_tau0 : float, optional
        Time unit, s, > 0.
    microns_per_unit : float
        Length unit Δ0 in µm, > 0.

    Returns
    -------
    WalkMetrics
    """
    t = _times(times)
    r = _positions(positions, layout, t.size)
    intervals = as_step_intervals(steps)
    require((on_bottom is None) == (on_top is None), "give both on_bottom and on_top, or neither")
    require(
        seconds_per_tau0 is None or (math.isfinite(seconds_per_tau0) and seconds_per_tau0 > 0),
        f"seconds_per_tau0 = {seconds_per_tau0!r} must be a positive number of seconds",
    )
    require(
        math.isfinite(microns_per_unit) and microns_per_unit > 0,
        f"microns_per_unit = {microns_per_unit!r} must be a positive length in µm",
    )
    names = layout.region_names
    centroid_x = bot_centroid(r, layout)[:, 0]
    blocks_x = region_centroids(r, layout)[:, :, 0]
    centroid_dx = step_displacements(t, centroid_x, intervals)
    block_dx = step_displacements(t, blocks_x, intervals)
    slip = np.full((len(intervals), len(names)), np.nan)
    states = [[None] * len(names) for _ in intervals]
    if on_bottom is not None:
        either = _contact(on_bottom, "on_bottom", layout, t.size) | _contact(
            on_top, "on_top", layout, t.size
        )
        slip = contact_slip(t, r, either, layout, intervals)
        bottom, top = plate_contacts(on_bottom, on_top, layout, step_frames(t, intervals)[:, 1])
        states = [list(map(anchor_state, b, u)) for b, u in zip(bottom, top)]
    step_metrics = tuple(
        StepMetrics(
            label=step.label,
            cycle=step.cycle,
            t_start=step.t_start,
            t_end=step.t_end,
            temperatures=step.temperatures,
            centroid_dx=float(centroid_dx[s]),
            block_dx=MappingProxyType(dict(zip(names, map(float, block_dx[s])))),
            slip=MappingProxyType(
                {n: None if math.isnan(v) else float(v) for n, v in zip(names, slip[s])}
            ),
            contact=MappingProxyType(dict(zip(names, states[s]))),
        )
        for s, step in enumerate(intervals)
    )
    return WalkMetrics(
        region_names=names,
        strides=tuple(float(s) for s in stride_per_cycle(t, centroid_x, intervals)),
        cycle_durations=tuple(float(d) for d in cycle_durations(intervals)),
        initial_x=float(centroid_x[0]),
        final_x=float(centroid_x[-1]),
        steps=step_metrics,
        seconds_per_tau0=seconds_per_tau0,
        microns_per_unit=microns_per_unit,
    )
