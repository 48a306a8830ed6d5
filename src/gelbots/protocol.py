"""Stimulus protocols: temperature schedules per region, and the walking gait (docs/model.md §8.2).

A :class:`Protocol` is a list of initial steps followed by a cycle of steps repeated N times.
Each :class:`ProtocolStep` sets the temperature of some regions (the others keep theirs), and the
intensity of some light sources (:mod:`gelbots.stimuli.light`; the others keep theirs), the
reagent held on some faces of the solution box and the reagent fed to some regions
(:mod:`gelbots.stimuli.chemistry`; the others keep theirs), for a fixed time or until the gel
comes to rest, optionally with a linear ramp from the previous temperatures (light and reagent
switch at the step's start). Two ways to run one:

* all steps of fixed duration (and one ramp time): :func:`temperature_schedule` gives the whole
  protocol as one :class:`gelbots.stimuli.schedule.TemperatureSchedule` (a JAX pytree,
  T_region(t) by :meth:`~gelbots.stimuli.schedule.TemperatureSchedule.region_temperatures`
  inside jitted code);
* step by step (any steps, until-rest ones included): :meth:`Protocol.steps` gives every
  :class:`ScheduledStep` with its temperatures resolved, :func:`step_schedule` its one-step
  schedule; :func:`gelbots.run.loop.protocol_phases` turns them into the phases of the run
  program, which stops an until-rest step at rest (after its ramp) or at its cap.

Units: temperatures in °C, times in τ0, speeds in Δ0/τ0.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field, fields
from numbers import Real
from types import MappingProxyType

from gelbots.errors import GelbotsInputError
from gelbots.solution import FACES
from gelbots.stimuli import schedule

INITIAL = -1  # cycle index of the initial (non-repeated) steps
#: Default time (tau0) an until-rest step runs before its first rest check (at least its ramp).
SETTLE_TIME = 1.0
#: Rest criterion (max node speed, Delta0/tau0) and cap (tau0) of every step of the walking gait
#: as the gel bot walks (``gelbots walk`` and ``[protocol] gait = "walking"``): the free end
#: block is dragged through the solvent with a relaxation time of about 5000 tau0, so shorter
#: steps or a looser tolerance do not reach the quasi-static stride (docs/walking.md).
WALKING_SPEED_TOL = 3e-5
WALKING_STEP_CAP = 20000.0
#: Interval of the walking gait's rest checks, tau0 (:class:`gelbots.run.loop.Phase`
#: ``rest_check_every``): a step ends at the first multiple of it (from the step start) where
#: the bot is at rest, so the strides do not depend on the frame interval.
WALKING_REST_CHECK = 250.0
T_MIN, T_MAX = 0.0, 100.0  # allowed temperatures, °C (liquid water)
_DEFAULT_SWAP = MappingProxyType({"L": "R", "R": "L"})


@dataclass(frozen=True)
class ProtocolStep:
    """One step of a protocol (validated on construction).

    Parameters
    ----------
    name : str
        Label, used in messages and reports.
    temperatures : mapping of str to float
        Target temperature (°C, in [0, 100]) per region name; regions not named keep their
        previous temperature.
    duration : float or None
        Fixed duration, τ0, > 0. Give it, or ``until_rest=True``.
    until_rest : bool
        Run until the maximum node speed drops below ``speed_tol`` (checked after the ramp), or
        for ``t_cap``, whichever comes first.
    speed_tol : float
        Rest criterion max |v| < speed_tol, Δ0/τ0, > 0 (docs/model.md §4.6 suggests 1e-6).
    t_cap : float or None
        Maximum duration of an until-rest step, τ0, > 0.
    ramp : float
        Duration of the linear ramp from the previous temperatures, τ0, in [0, duration]; 0 is
        a jump.
    light : mapping of str to float
        Intensity (>= 0, 1 = full) per light source name from the step's start on; sources
        not named keep their previous intensity (at first, their own).
    reagent : mapping of str to float
        Reagent (>= 0, in units of the bath) held on solution-box faces ("x-" ... "z+") from
        the step's start on (a switched supply; 0 washes with reagent-free solvent); faces not
        named keep their previous value (at first, the [chemistry] table's).
    feed : mapping of str to float
        Reagent (>= 0) fed to every element of the named regions, per Delta0^3 of undeformed
        element and τ0, from the step's start on (a supply aimed at the block); regions not
        named keep their previous feed (at first, the [chemistry] table's).
    """

    name: str
    temperatures: Mapping[str, float]
    duration: float | None = None
    until_rest: bool = False
    speed_tol: float = 1e-6
    t_cap: float | None = None
    ramp: float = 0.0
    light: Mapping[str, float] = field(default_factory=dict)
    reagent: Mapping[str, float] = field(default_factory=dict)
    feed: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise GelbotsInputError(f"step name = {self.name!r} must be a non-empty string")
        object.__setattr__(self, "temperatures", MappingProxyType(dict(self.temperatures)))
        object.__setattr__(self, "light", MappingProxyType(dict(self.light)))
        object.__setattr__(self, "reagent", MappingProxyType(dict(self.reagent)))
        object.__setattr__(self, "feed", MappingProxyType(dict(self.feed)))
        for face in self.reagent:
            self._require(face in FACES, "reagent", face, "is not a face " + ", ".join(FACES))
        non_negative = (
            ("reagent", "a concentration"),
            ("light", "an intensity"),
            ("feed", "a feed rate"),
        )
        for key, what in non_negative:
            for name, value in getattr(self, key).items():
                self._require(
                    _is_number(value) and value >= 0.0,
                    f"{key}[{name!r}]",
                    value,
                    f"must be {what} >= 0",
                )
        for region, value in self.temperatures.items():
            self._require(
                _is_number(value) and T_MIN <= value <= T_MAX,
                f"temperatures[{region!r}]",
                value,
                f"must be in [{T_MIN:g}, {T_MAX:g}] °C",
            )
        if self.until_rest:
            rule = "when until_rest=True"
            self._require(self.duration is None, "duration", self.duration, f"must be None {rule}")
            self._require(_positive(self.t_cap), "t_cap", self.t_cap, f"must be > 0 {rule}")
            self._require(
                _positive(self.speed_tol), "speed_tol", self.speed_tol, f"must be > 0 {rule}"
            )
        else:
            self._require(_positive(self.duration), "duration", self.duration, "must be > 0")
            self._require(self.t_cap is None, "t_cap", self.t_cap, "needs until_rest=True")
        self._require(
            _is_number(self.ramp) and 0.0 <= self.ramp <= self.max_duration,
            "ramp",
            self.ramp,
            f"must be in [0, {self.max_duration!r}] (the step's duration or cap)",
        )

    @property
    def max_duration(self) -> float:
        """The fixed duration, or the cap of an until-rest step, τ0."""
        return self.t_cap if self.until_rest else self.duration

    def _require(self, ok: bool, key: str, value, rule: str) -> None:
        if not ok:
            raise GelbotsInputError(f"step {self.name!r}: {key} = {value!r} {rule}")


@dataclass(frozen=True)
class ScheduledStep:
    """A protocol step at its place in the flattened schedule, temperatures resolved.

    Attributes
    ----------
    cycle : int
        Cycle index: INITIAL (−1) for the initial steps, then 0, 1, ...
    index : int
        Index of the step within its list (initial steps or the cycle).
    step : ProtocolStep
        The step as given (name, duration or cap, rest tolerance, ramp).
    regions : tuple of str
        Region names, the order of the temperature tuples.
    start_temperatures, temperatures : tuple of float
        Temperature of every region at the start of the step and its target, °C (regions the
        step does not name keep their previous temperature).
    light : mapping of str to float
        Intensity of every light source set by this step or an earlier one.
    reagent : mapping of str to float
        Reagent held on every box face set by this step or an earlier one.
    feed : mapping of str to float
        Reagent fed to every region set by this step or an earlier one.
    """

    cycle: int
    index: int
    step: ProtocolStep
    regions: tuple[str, ...]
    start_temperatures: tuple[float, ...]
    temperatures: tuple[float, ...]
    light: Mapping[str, float] = field(default_factory=dict)
    reagent: Mapping[str, float] = field(default_factory=dict)
    feed: Mapping[str, float] = field(default_factory=dict)

    @property
    def name(self) -> str:
        """The step's name."""
        return self.step.name

    @property
    def ramp(self) -> float:
        """Ramp duration, τ0; the rest check starts after it."""
        return self.step.ramp

    @property
    def max_duration(self) -> float:
        """The fixed duration, or the cap of an until-rest step, τ0."""
        return self.step.max_duration

    @property
    def until_rest(self) -> bool:
        """Whether the step ends when max node speed < :attr:`speed_tol` (after the ramp)."""
        return self.step.until_rest

    @property
    def speed_tol(self) -> float | None:
        """Rest tolerance, Δ0/τ0 (None for fixed-duration steps)."""
        return self.step.speed_tol if self.step.until_rest else None

    def target_temperatures(self) -> dict[str, float]:
        """The target temperature of every region, °C, by region name."""
        return dict(zip(self.regions, self.temperatures, strict=True))


@dataclass(frozen=True)
class Protocol:
    """Initial steps, then a cycle of steps repeated ``cycles`` times (validated).

    Parameters
    ----------
    regions : sequence of str
        Names of the regions (blocks) whose temperature the protocol sets.
    initial : sequence of ProtocolStep
        Steps run once at the start (e.g. equilibrate).
    cycle : sequence of ProtocolStep
        Steps of one cycle.
    cycles : int
        Number of repetitions of the cycle, >= 0.

    Notes
    -----
    The first step of the schedule must set every region and cannot ramp (there is no earlier
    temperature).
    """

    regions: tuple[str, ...]
    initial: tuple[ProtocolStep, ...] = ()
    cycle: tuple[ProtocolStep, ...] = ()
    cycles: int = 1

    def __post_init__(self) -> None:
        for name in ("regions", "initial", "cycle"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        self._validate_regions()
        if isinstance(self.cycles, bool) or not isinstance(self.cycles, int) or self.cycles < 0:
            raise GelbotsInputError(f"cycles = {self.cycles!r} must be an integer >= 0")
        if not self.initial and not (self.cycle and self.cycles):
            raise GelbotsInputError(
                "protocol has no steps: initial is empty and the cycle runs "
                f"{self.cycles} times with {len(self.cycle)} steps"
            )
        for where, steps in (("initial", self.initial), ("cycle", self.cycle)):
            for i, step in enumerate(steps):
                self._validate_step(f"{where} step {i} ({step.name!r})", step)
        first_label, first = next(self._labelled_steps())
        missing = [r for r in self.regions if r not in first.temperatures]
        if missing:
            raise GelbotsInputError(
                f"{first_label}: the first step must set every region; missing "
                + ", ".join(missing)
            )
        if first.ramp != 0.0:
            raise GelbotsInputError(
                f"{first_label}: ramp = {first.ramp!r} must be 0 in the first step "
                "(no earlier temperature to ramp from)"
            )

    def steps(self) -> Iterator[ScheduledStep]:
        """The flattened schedule: initial steps (cycle INITIAL), then each repetition of the
        cycle, with temperatures resolved (unnamed regions carried over)."""
        current: dict[str, float] = {}
        light: dict[str, float] = {}
        reagent: dict[str, float] = {}
        feed: dict[str, float] = {}
        for cycle, index, step in self._placed():
            start = tuple(current.get(r, step.temperatures.get(r)) for r in self.regions)
            current.update(step.temperatures)
            light.update(step.light)
            reagent.update(step.reagent)
            feed.update(step.feed)
            yield ScheduledStep(
                cycle=cycle,
                index=index,
                step=step,
                regions=self.regions,
                start_temperatures=start,
                temperatures=tuple(current[r] for r in self.regions),
                light=MappingProxyType(dict(light)),
                reagent=MappingProxyType(dict(reagent)),
                feed=MappingProxyType(dict(feed)),
            )

    def to_dict(self) -> dict:
        """JSON-friendly dict (regions, initial and cycle steps with every field, cycles)."""

        def step_dict(step: ProtocolStep) -> dict:
            return {f.name: getattr(step, f.name) for f in fields(step)} | {
                "temperatures": dict(step.temperatures),
                "light": dict(step.light),
                "reagent": dict(step.reagent),
                "feed": dict(step.feed),
            }

        return {
            "regions": list(self.regions),
            "initial": [step_dict(s) for s in self.initial],
            "cycle": [step_dict(s) for s in self.cycle],
            "cycles": self.cycles,
        }

    def mirrored(self, swap: Mapping[str, str] = _DEFAULT_SWAP) -> Protocol:
        """The same protocol with regions exchanged, e.g. L <-> R to reverse a gait.

        Parameters
        ----------
        swap : mapping of str to str
            A permutation of some region names (keys and values the same set). Step names
            have every whitespace-separated word equal to a key replaced too ("cool L" ->
            "cool R").

        Returns
        -------
        Protocol
        """
        swap = dict(swap)
        unknown = sorted(set(swap).union(swap.values()) - set(self.regions))
        if unknown:
            raise GelbotsInputError(
                f"swap names unknown region(s) {', '.join(unknown)}; regions are "
                + ", ".join(self.regions)
            )
        if sorted(swap) != sorted(swap.values()):
            raise GelbotsInputError(f"swap = {swap!r} must be a permutation (keys = values)")

        def mirror(step: ProtocolStep) -> ProtocolStep:
            return ProtocolStep(
                name=" ".join(swap.get(word, word) for word in step.name.split(" ")),
                temperatures={swap.get(r, r): v for r, v in step.temperatures.items()},
                light={swap.get(r, r): v for r, v in step.light.items()},
                reagent=step.reagent,
                feed={swap.get(r, r): v for r, v in step.feed.items()},
                duration=step.duration,
                until_rest=step.until_rest,
                speed_tol=step.speed_tol,
                t_cap=step.t_cap,
                ramp=step.ramp,
            )

        return Protocol(
            regions=self.regions,
            initial=tuple(mirror(s) for s in self.initial),
            cycle=tuple(mirror(s) for s in self.cycle),
            cycles=self.cycles,
        )

    def _placed(self) -> Iterator[tuple[int, int, ProtocolStep]]:
        """(cycle, index within its list, step) of every step of the flattened schedule."""
        for i, step in enumerate(self.initial):
            yield INITIAL, i, step
        for c in range(self.cycles):
            for i, step in enumerate(self.cycle):
                yield c, i, step

    def _labelled_steps(self) -> Iterator[tuple[str, ProtocolStep]]:
        for cycle, index, step in self._placed():
            where = "initial" if cycle == INITIAL else "cycle"
            yield f"{where} step {index} ({step.name!r})", step

    def _validate_regions(self) -> None:
        if not self.regions:
            raise GelbotsInputError("regions is empty; name at least one region")
        for r in self.regions:
            if not isinstance(r, str) or not r:
                raise GelbotsInputError(f"regions: {r!r} must be a non-empty string")
        if len(set(self.regions)) != len(self.regions):
            raise GelbotsInputError(f"regions = {self.regions!r} has duplicate names")

    def _validate_step(self, label: str, step: ProtocolStep) -> None:
        unknown = [r for r in step.temperatures if r not in self.regions]
        if unknown:
            raise GelbotsInputError(
                f"{label}: temperatures name unknown region(s) {', '.join(map(repr, unknown))}; "
                "regions are " + ", ".join(self.regions)
            )


def temperature_schedule(protocol: Protocol) -> schedule.TemperatureSchedule:
    """The whole schedule of a fixed-duration protocol as one temperature schedule.

    Parameters
    ----------
    protocol : Protocol
        Every step must have a fixed duration, and every step after the first the same ramp
        (a :class:`~gelbots.stimuli.schedule.TemperatureSchedule` has one ramp time).

    Returns
    -------
    TemperatureSchedule
        One row per scheduled step (``times`` = step starts, the first at t = 0; ``values`` =
        the targets, columns named by ``protocol.regions``), ramping from the previous step's
        targets; before t = 0 and after the end, the first and the last targets.
    """
    plans = list(protocol.steps())
    for plan in plans:
        if plan.until_rest:
            where = "initial" if plan.cycle == INITIAL else f"cycle {plan.cycle}"
            raise GelbotsInputError(
                f"{where} step {plan.index} ({plan.name!r}) runs until rest: a fixed table "
                "needs fixed durations; run it step by step (gelbots.run.loop.protocol_phases)"
            )
    ramps = sorted({plan.ramp for plan in plans[1:]})
    if len(ramps) > 1:
        raise GelbotsInputError(
            f"the steps ramp over {ramps} τ0: one schedule has one ramp time; run the steps "
            "one by one (gelbots.run.loop.protocol_phases)"
        )
    durations = [plan.max_duration for plan in plans]
    return schedule.piecewise(
        [sum(durations[:k]) for k in range(len(plans))],
        [plan.temperatures for plan in plans],
        ramp=ramps[0] if ramps else 0.0,
        region_names=protocol.regions,
    )


def step_schedule(placed: ScheduledStep, t_start: float) -> schedule.TemperatureSchedule:
    """The two-row schedule of one step started at ``t_start``.

    Parameters
    ----------
    placed : ScheduledStep
        The step (start temperatures, targets, ramp, region names).
    t_start : float
        Start time of the step, τ0.

    Returns
    -------
    TemperatureSchedule
        times (2,) = (t_start - max(ramp, 1), t_start), values (2, R) = (start temperatures,
        targets) with named columns, the step's ramp. The same shapes for every step, so that
        switching from one step's schedule to the next does not recompile a jitted step.
    """
    lead = max(placed.ramp, 1.0)
    return schedule.piecewise(
        [t_start - lead, t_start],
        [placed.start_temperatures, placed.temperatures],
        ramp=placed.ramp,
        region_names=placed.regions,
    )


#: The switching steps of the walking gait (temperature names; a light gait's "darken X" and
#: "light X", and a fuel gait's "starve X" and "feed X", are "cool X" and "heat X"), in cycle
#: order.
WALKING_STEP_NAMES = ("cool M", "cool R", "heat L", "heat M", "cool L", "heat R")
#: Separator of the events of one step of a walking sequence that are done together
#: ("cool R + heat L": R cooled and L heated at the same moment).
TOGETHER = " + "


def step_events(step: str) -> tuple[str, ...]:
    """The events of a walking-sequence step: "cool R + heat L" -> ("cool R", "heat L")."""
    return tuple(event.strip() for event in step.split("+"))


def _block_cold(event: str) -> tuple[str, bool]:
    action, block = event.split(" ")
    return block, action == "cool"


def check_sequence(sequence) -> tuple[str, ...]:
    """Validate the cycle of a walking gait given as steps of events, and normalise it.

    Every switching event of :data:`WALKING_STEP_NAMES` occurs exactly once; a step does one
    or more events together (``"cool R + heat L"``), never two of one block; and the bot
    keeps hold of the plates: in the repeating cycle, after every step one end block (L or R)
    is cold (the state at the cycle start is each block's state after its event).

    Parameters
    ----------
    sequence : sequence of str
        The steps of one cycle in order.

    Returns
    -------
    tuple of str
        The steps with their events joined by :data:`TOGETHER`.

    Raises
    ------
    GelbotsInputError
        Naming the problem.
    """
    if isinstance(sequence, str) or not sequence:
        raise GelbotsInputError(f"sequence = {sequence!r} must be a non-empty list of steps")
    steps = [step_events(step) if isinstance(step, str) else () for step in sequence]
    events = [event for step in steps for event in step]
    unknown = sorted(set(events) - set(WALKING_STEP_NAMES))
    if unknown or not all(steps):
        raise GelbotsInputError(
            f"sequence = {list(sequence)!r} names no event {', '.join(map(repr, unknown))}; "
            "events are " + ", ".join(WALKING_STEP_NAMES) + " (several in one step: "
            f"'cool R{TOGETHER}heat L')"
        )
    missing = [e for e in WALKING_STEP_NAMES if events.count(e) != 1]
    if missing:
        raise GelbotsInputError(
            f"sequence = {list(sequence)!r}: every event once; not so for {', '.join(missing)}"
        )
    cold = dict(_block_cold(event) for event in events)  # the state at the cycle start
    for step in steps:
        blocks = [_block_cold(event)[0] for event in step]
        if len(set(blocks)) != len(blocks):
            raise GelbotsInputError(
                f"sequence: step {TOGETHER.join(step)!r} switches one block twice"
            )
        cold.update(_block_cold(event) for event in step)
        if not (cold["L"] or cold["R"]):
            raise GelbotsInputError(
                f"sequence: after step {TOGETHER.join(step)!r} both end blocks are hot, so the "
                "bot lets go of the plates; cool one end block before heating the other"
            )
    return tuple(TOGETHER.join(step) for step in steps)


def sequence_parts(sequence) -> tuple[tuple[str, ...], frozenset[str]]:
    """A valid walking sequence as (the order of its events, starting with "cool M"; the events
    done together with the event before them), the inverse of :func:`joined_sequence`."""
    steps = [step_events(step) for step in sequence]
    events = [event for step in steps for event in step]
    joined = frozenset(event for step in steps for event in step[1:])
    start = events.index(WALKING_STEP_NAMES[0])
    return tuple(events[start:] + events[:start]), joined


def joined_sequence(order, joined) -> list[str]:
    """The steps of a cycle of events in ``order``, each event in ``joined`` done together
    with the event before it (the first event's predecessor is the cycle's last event)."""
    groups: list[list[str]] = []
    for event in order:
        if groups and event in joined:
            groups[-1].append(event)
        else:
            groups.append([event])
    if len(groups) > 1 and order[0] in joined:
        groups[0] = groups.pop() + groups[0]
    return [TOGETHER.join(group) for group in groups]


def walking_orders() -> tuple[tuple[str, ...], ...]:
    """Every order of the six events, one at a time, starting with "cool M", that keeps hold
    of the plates (:func:`check_sequence`); the report's order first."""
    from itertools import permutations

    orders = []
    for rest in permutations(WALKING_STEP_NAMES[1:]):
        order = (WALKING_STEP_NAMES[0], *rest)
        try:
            check_sequence(order)
        except GelbotsInputError:
            continue
        orders.append(order)
    return tuple(sorted(orders, key=lambda o: o != WALKING_STEP_NAMES))


def walking_gait(
    cold: float = 15.0,
    hot: float = 30.0,
    cycles: int = 3,
    step_time: float = 60.0,
    until_rest: bool = False,
    speed_tol: float = 1e-6,
    ramp: float = 0.0,
    equilibrate_time: float | None = None,
    driver: str = "temperature",
    temperature: float = 20.0,
    intensity: float = 1.0,
    feed_rate: float | Mapping[str, float] = 1.0,
    step_times: Mapping[str, float] | None = None,
    sequence: Sequence[str] | None = None,
) -> Protocol:
    """The report's 6-step walking gait for a three-block bot (docs/model.md §8.2).

    Initial steps: 0 "equilibrate" (L, M, R hot), 1 "cool L". Cycle (report steps 2, 3, 4, 5a,
    5b, 6): "cool M", "cool R", "heat L", "heat M", "cool L", "heat R"; the state after step 6
    equals the state after step 1, so the cycle repeats. Each step names only the block it
    switches. ``sequence`` reorders the cycle's events or does some together (one step
    "cool R + heat L"; :func:`check_sequence`).

    With ``driver = "light"`` the bot stays at ``temperature`` and light does the switching
    (a lit SP gel is a hot one): "heat X" = "light X" sets the light source named X to
    ``intensity``, "cool X" = "darken X" sets it to 0 (sources L, M, R aimed at the blocks,
    :class:`gelbots.stimuli.light.RegionPattern`).

    With ``driver = "fuel"`` the bath stays at ``temperature`` and the reaction's heat does the
    switching: "heat X" = "feed X" feeds reagent to block X at ``feed_rate``, "cool X" =
    "starve X" stops its feed (:meth:`gelbots.stimuli.chemistry.Chemistry.with_feed`; the
    world needs a chemistry stimulus with catalyst in the blocks).

    Parameters
    ----------
    cold, hot : float
        Swollen and collapsed temperatures, °C, cold < hot.
    cycles : int
        Number of cycles, >= 0.
    step_time : float
        Duration of each step, τ0; with ``until_rest`` the cap of each step (docs/model.md §8.2:
        about 50-100 τ0 for 4-element blocks).
    until_rest : bool
        Run each step until max node speed < ``speed_tol`` (Δ0/τ0), capped at ``step_time``.
    speed_tol : float
        Rest tolerance, Δ0/τ0.
    ramp : float
        Ramp time of every switch after the first step, τ0.
    equilibrate_time : float or None
        Duration (or cap) of step 0; None = ``step_time``.
    driver : {"temperature", "light", "fuel"}
        What switches the blocks.
    temperature : float
        The constant temperature of a light- or fuel-driven gait, °C.
    intensity : float
        The intensity of a lit block (light-driven gait), > 0.
    feed_rate : float or mapping of str to float
        The reagent fed to a fed block (fuel-driven gait), per Delta0^3 and τ0, > 0: one rate
        for every block, or one per block L, M, R.
    step_times : mapping of str to float, optional
        Duration (with ``until_rest`` the cap) of the switching steps of the given names
        (:data:`WALKING_STEP_NAMES`, e.g. ``{"cool M": 6000}``), τ0; the other steps take
        ``step_time``. A name stands for every step of that name (the initial "cool L" and
        the cycle's); a step of several events lasts the longest of their times.
    sequence : sequence of str, optional
        The cycle's steps, each one event of :data:`WALKING_STEP_NAMES` or several joined by
        :data:`TOGETHER`; default the report's six steps.

    Returns
    -------
    Protocol
        Regions ("L", "M", "R").
    """
    if not (_is_number(cold) and _is_number(hot) and cold < hot):
        raise GelbotsInputError(f"cold = {cold!r} must be < hot = {hot!r}")
    blocks = ("L", "M", "R")
    if isinstance(feed_rate, Mapping):
        if sorted(feed_rate) != sorted(blocks):
            raise GelbotsInputError(f"feed_rate = {dict(feed_rate)!r} must name L, M and R")
        feed_rates = dict(feed_rate)
    else:
        feed_rates = dict.fromkeys(blocks, feed_rate)
    # per driver that switches blocks: the step key, the word for cooling, the "hot" values
    switched = {
        "light": ("light", "darken", dict.fromkeys(blocks, intensity)),
        "fuel": ("feed", "starve", feed_rates),
    }
    if driver not in ("temperature", *switched):
        raise GelbotsInputError(f"driver = {driver!r} is not one of temperature, light, fuel")
    if driver in switched:
        key, cool_word, on_values = switched[driver]
        for block, value in on_values.items():
            if not (_is_number(value) and value > 0.0):
                name = "intensity" if driver == "light" else f"feed_rate[{block!r}]"
                raise GelbotsInputError(f"{name} = {value!r} must be > 0")
        words = {"cool": cool_word, "heat": key}
    else:
        key, words, on_values = None, {}, {}
    step_times = dict(step_times or {})
    unknown = sorted(set(step_times) - set(WALKING_STEP_NAMES))
    if unknown:
        raise GelbotsInputError(
            f"step_times names no step of the gait: {', '.join(unknown)}; steps are "
            + ", ".join(WALKING_STEP_NAMES)
        )
    if not all(_positive(t) for t in step_times.values()):
        raise GelbotsInputError(f"step_times = {step_times!r}: every duration must be > 0")
    cycle = check_sequence(WALKING_STEP_NAMES if sequence is None else sequence)

    def step(name: str, temperatures, time: float, step_ramp: float, blocks=None) -> ProtocolStep:
        """One step; ``blocks`` are the light intensities or feed rates it switches."""
        switches = {key: blocks} if blocks else {}
        if until_rest:
            return ProtocolStep(
                name,
                temperatures,
                until_rest=True,
                speed_tol=speed_tol,
                t_cap=time,
                ramp=step_ramp,
                **switches,
            )
        return ProtocolStep(name, temperatures, duration=time, ramp=step_ramp, **switches)

    def switch(events: str) -> ProtocolStep:
        """The step doing ``events`` ("cool R + heat L") together; it lasts as long as the
        longest of their step times."""
        switches = [event.split(" ") for event in step_events(events)]
        name = TOGETHER.join(f"{words.get(action, action)} {block}" for action, block in switches)
        time = max(step_times.get(f"{action} {block}", step_time) for action, block in switches)
        if words:
            values = {
                block: 0.0 if action == "cool" else on_values[block] for action, block in switches
            }
            return step(name, {}, time, 0.0, values)
        temperatures = {block: cold if action == "cool" else hot for action, block in switches}
        return step(name, temperatures, time, ramp)

    equilibrate = step_time if equilibrate_time is None else equilibrate_time
    if words:
        first = step(
            "equilibrate",
            dict.fromkeys(blocks, temperature),
            equilibrate,
            0.0,
            on_values,
        )
    else:
        first = step("equilibrate", {"L": hot, "M": hot, "R": hot}, equilibrate, 0.0)
    return Protocol(
        regions=("L", "M", "R"),
        initial=(first, switch("cool L")),
        cycle=tuple(switch(events) for events in cycle),
        cycles=cycles,
    )


def _is_number(value) -> bool:
    return isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(value)


def _positive(value) -> bool:
    return _is_number(value) and value > 0.0
