"""Derivatives of the stride and the speed by forward-mode differentiation through the gait.

The differentiable path is the walking gait of :func:`gelbots.protocol.walking_gait` with
fixed step durations, integrated by the explicit step (:func:`gelbots.engine.step`) at a fixed
time step (no adaptive growth, no stability cap, no rest decisions: every step of the gait is
one ``lax.while_loop`` up to its end time, whose last Euler step lands on it, inside one
``lax.scan`` over the steps). At the start of
every gait step the velocities are re-evaluated in the new temperatures
(:func:`gelbots.engine.evaluate`), as the run path does. Its parameters, all continuous:

* ``cold``, ``hot``: the gait's temperatures, °C (the schedule values of every step);
* ``time_<step>`` (``time_cool_M``, ...): the duration of the gait's steps of that name, τ0
  (the step end times, and so every later step's start, move with them); a step of several
  events done together (``protocol.sequence``) lasts the longest of their durations.

Held fixed (set on the host from the design): the start positions, the plate gap and the
materials. :func:`walk` returns the stride of the last cycle (bot centroid x, Δ0, from the
end of the previous cycle) and the speed (that stride over the cycle's duration, µm/h);
:func:`jacobian` their derivatives by ``jax.jvp`` (forward mode: a few parameters, a long
loop, so a tangent rides along the time loop and no trajectory is stored; one pass per
parameter).
tests/test_design_gradient.py checks them against central finite differences.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from gelbots import engine, lattice
from gelbots.protocol import WALKING_STEP_NAMES, step_events, walking_gait
from gelbots.scenarios.gelbot import GelBotDesign, build_gelbot
from gelbots.stimuli.temperature import TEMPERATURE
from gelbots.units import MICRONS_PER_UNIT, TAU0_SECONDS

SECONDS_PER_HOUR = 3600.0


def centroid_weights(element_mask) -> np.ndarray:
    """Node weights w of the bot centroid, sum_n w_n x_n = the mean of the centres of the
    active elements (:func:`gelbots.analysis.bot_centroid`: every element centre is the mean
    of its 8 corners), shape (Nx+1, Ny+1, Nz+1)."""
    mask = np.asarray(element_mask, dtype=float)
    weights = np.zeros(tuple(n + 1 for n in mask.shape))
    for i in (0, 1):
        for j in (0, 1):
            for k in (0, 1):
                weights[i : i + mask.shape[0], j : j + mask.shape[1], k : k + mask.shape[2]] += mask
    return weights / (8.0 * mask.sum())


@dataclass(frozen=True)
class GaitPath:
    """The host-side set-up of a differentiable walk.

    Attributes
    ----------
    world : World
        The bot with its plates (its schedule is replaced per step).
    state : State
        The start state (positions of :func:`gelbots.scenarios.gelbot.build_gelbot`).
    numerics : Numerics
        Fixed time step.
    steps : tuple of (name, cycle, hot mask (2, R))
        Every step of the gait: its name, cycle (-1: initial) and which region is hot
        before (row 0) and during (row 1) it (1 hot, 0 cold).
    durations : mapping of str to float
        Default duration of every event ("equilibrate", "cool M", ...), τ0.
    weights : ndarray
        :func:`centroid_weights` of the bot.
    cold, hot : float
        The design's temperatures (the parameters' defaults), °C.
    """

    world: lattice.World
    state: engine.State
    numerics: engine.Numerics
    steps: tuple
    durations: Mapping[str, float]
    weights: np.ndarray
    cold: float
    hot: float


def gait_path(
    design: GelBotDesign,
    step_times: Mapping[str, float],
    step_time: float,
    cycles: int = 2,
    dt: float = 2.0,
    equilibrate_time: float | None = None,
    sequence: Sequence[str] | None = None,
) -> GaitPath:
    """Set up the differentiable walk of a design.

    Parameters
    ----------
    design : GelBotDesign
        The bot; its ``cold`` and ``hot`` are the parameters' defaults.
    step_times : mapping of str to float
        Durations of named steps (``"cool M"``, ...), τ0; the others last ``step_time``.
    step_time : float
        Duration of the other steps (and of "equilibrate"), τ0.
    cycles : int
        Gait cycles; the stride is that of the last one.
    dt : float
        The fixed time step, τ0 (stable for the soft gel at c0 v0 = 1e-3 up to about 4).
    equilibrate_time : float, optional
        Duration of the first step, τ0 (default ``step_time``).
    sequence : sequence of str, optional
        The cycle's steps (:func:`gelbots.protocol.check_sequence`); a step of several
        events lasts the longest of their durations.
    """
    gait = walking_gait(
        design.cold,
        design.hot,
        cycles=cycles,
        step_time=step_time,
        step_times=step_times,
        equilibrate_time=equilibrate_time,
        sequence=sequence,
    )
    numerics = engine.Numerics(dt=dt, dt_max=dt, growth=1.0, safety=None)
    world, _, info = build_gelbot(design)
    state = engine.init_state(world, numerics, positions=[info.initial_positions])
    span = design.hot - design.cold
    steps, durations = [], {}
    for placed in gait.steps():
        before = (np.asarray(placed.start_temperatures) - design.cold) / span
        during = (np.asarray(placed.temperatures) - design.cold) / span
        steps.append((placed.name, placed.cycle, np.stack([before, during])))
        for event in step_events(placed.name):
            own = step_times.get(event, step_time) if event in WALKING_STEP_NAMES else None
            durations.setdefault(event, float(placed.max_duration if own is None else own))
    weights = centroid_weights(info.gel.element_mask)
    return GaitPath(
        world, state, numerics, tuple(steps), durations, weights, design.cold, design.hot
    )


def parameter_name(step: str) -> str:
    """The parameter (and design variable) name of a step's duration: "cool M" -> "time_cool_M"."""
    return "time_" + step.replace(" ", "_")


def _step_world(path: GaitPath, hot_mask, cold, hot, t_start):
    schedule = path.world.temperature.schedule
    schedule = dataclasses.replace(
        schedule,
        times=jnp.stack([t_start - 1.0, t_start]),
        values=cold + (hot - cold) * jnp.asarray(hot_mask),
    )
    stimulus = dataclasses.replace(path.world.temperature, schedule=schedule)
    return path.world.with_stimulus(TEMPERATURE, stimulus)


def _advance(world, numerics, state, t_end):
    """The state at ``t_end``: re-evaluated in the step's world, then fixed-dt Euler steps."""
    fresh = engine.evaluate(world, numerics, state.positions, state, state.dt, state.t)
    state = dataclasses.replace(
        state,
        velocities=fresh.velocities,
        p_u=fresh.p_u,
        dt_stable=fresh.dt_stable,
        dt=jnp.asarray(numerics.dt, dtype=jnp.float64),
    )

    def running(s):
        return (s.status == 0) & (s.t < t_end)

    return jax.lax.while_loop(running, lambda s: engine.step(world, numerics, s, t_end), state)


def walk(path: GaitPath, parameters: Mapping[str, jax.Array]) -> dict[str, jax.Array]:
    """Stride and speed of the last gait cycle as functions of the parameters.

    The gait's steps run in one ``lax.scan`` (one compiled step body for all of them).

    Parameters
    ----------
    path : GaitPath
    parameters : mapping of str to scalar
        Any of ``cold``, ``hot`` (°C) and ``time_<step>`` (τ0); missing ones take the
        path's defaults.

    Returns
    -------
    dict
        ``stride`` (Δ0 per cycle), ``speed`` (µm/h), ``cycle_time`` (τ0) and ``failed``
        (1.0 when the time step failed: the values then mean nothing).
    """
    cold = jnp.asarray(parameters.get("cold", path.cold), dtype=jnp.float64)
    hot = jnp.asarray(parameters.get("hot", path.hot), dtype=jnp.float64)

    def duration(event: str) -> jax.Array:
        default = path.durations[event]
        return jnp.asarray(parameters.get(parameter_name(event), default), dtype=jnp.float64)

    durations = jnp.stack(  # a step of several events lasts the longest of them
        [jnp.max(jnp.stack([duration(e) for e in step_events(n)])) for n, _, _ in path.steps]
    )
    ends = jnp.cumsum(durations)
    starts = ends - durations
    masks = jnp.asarray(np.stack([mask for _, _, mask in path.steps]))
    weights = jnp.asarray(path.weights)

    def one_step(state, inputs):
        mask, t_start, t_end = inputs
        state = _advance(_step_world(path, mask, cold, hot, t_start), path.numerics, state, t_end)
        return state, jnp.sum(weights * state.positions[0][0])

    start = dataclasses.replace(path.state, t=jnp.asarray(0.0, dtype=jnp.float64))
    state, x_ends = jax.lax.scan(one_step, start, (masks, starts, ends))
    last = max(cycle for _, cycle, _ in path.steps)
    first = [cycle for _, cycle, _ in path.steps].index(last)  # first step of the last cycle
    stride = x_ends[-1] - x_ends[first - 1]
    cycle_time = ends[-1] - ends[first - 1]
    speed = stride / cycle_time * MICRONS_PER_UNIT / TAU0_SECONDS * SECONDS_PER_HOUR
    return {
        "stride": stride,
        "speed": speed,
        "cycle_time": cycle_time,
        "failed": (state.status != 0).astype(jnp.float64),
    }


def directional(path: GaitPath, names: Sequence[str]):
    """A compiled ``(point, tangent) -> (values, derivatives)`` of :func:`walk` by ``jax.jvp``.

    Parameters
    ----------
    path : GaitPath
    names : sequence of str
        The parameters, in the order of ``point`` and ``tangent`` (arrays of their length).

    Returns
    -------
    callable
        ``values``: the stacked (stride, speed, cycle_time, failed); ``derivatives``: the
        derivative of (stride, speed) along ``tangent``. One compilation serves every point
        and tangent (finite differences use its values at shifted points).
    """
    names = list(names)

    def outputs(vector):
        result = walk(path, dict(zip(names, vector, strict=True)))
        return jnp.stack([result[k] for k in ("stride", "speed", "cycle_time", "failed")])

    @jax.jit
    def linearized(point, tangent):
        values, derivatives = jax.jvp(outputs, (point,), (tangent,))
        return values, derivatives[:2]

    return linearized


def jacobian(path: GaitPath, parameters: Mapping[str, float]) -> tuple[dict, dict]:
    """Values and forward-mode derivatives of :func:`walk` at ``parameters`` (one
    :func:`directional` pass per parameter).

    Returns
    -------
    values : dict of str to float
        ``stride`` (Δ0), ``speed`` (µm/h), ``cycle_time`` (τ0), ``failed``.
    derivatives : dict of str to dict of str to float
        ``derivatives[output][parameter]``: d stride / d parameter (Δ0 per °C or per τ0) and
        d speed / d parameter (µm/h per °C or per τ0).
    """
    names = list(parameters)
    linearized = directional(path, names)
    point = jnp.asarray([parameters[n] for n in names], dtype=jnp.float64)
    derivatives: dict[str, dict[str, float]] = {"stride": {}, "speed": {}}
    for k, name in enumerate(names):
        values, tangent = linearized(point, jnp.zeros(len(names)).at[k].set(1.0))
        derivatives["stride"][name] = float(tangent[0])
        derivatives["speed"][name] = float(tangent[1])
    keys = ("stride", "speed", "cycle_time", "failed")
    return {key: float(v) for key, v in zip(keys, values, strict=True)}, derivatives


__all__ = [
    "GaitPath",
    "centroid_weights",
    "directional",
    "gait_path",
    "jacobian",
    "parameter_name",
    "walk",
]
