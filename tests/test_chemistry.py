"""Fuel and gradients (docs/chemistry.md): the solution box against analytic diffusion and
conduction, its balances, and the chemistry stimulus coupled to a gel."""

import math
from dataclasses import replace

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_config import CUBE, assert_file_refused, assert_one_error_line, cli, write

from gelbots import batch, engine, integrators, lattice, solution
from gelbots.errors import GelbotsInputError
from gelbots.io import load_checkpoint, save_checkpoint
from gelbots.physics import chemistry as chem
from gelbots.physics import flory_huggins
from gelbots.physics.material import GelMaterial
from gelbots.protocol import Protocol, ProtocolStep
from gelbots.run import lockstep
from gelbots.run.loop import advance_to, enter_world, protocol_phases
from gelbots.run.sinks import state_from_arrays, state_to_arrays
from gelbots.stimuli import chemistry

NEO = GelMaterial(phi0=0.1, c0=1e-3, n=math.inf)
NUMERICS = engine.Numerics(dt=0.5, dt_max=8.0, chunk_steps=512)
NO_FLUX = math.inf


def _line_box(n, length, axis):
    """n cells of length/n along ``axis``, one cell across the others."""
    spacing = np.ones(3)
    spacing[axis] = length / n
    shape = [1, 1, 1]
    shape[axis] = n
    return solution.SolutionBox(jnp.zeros(3), jnp.asarray(spacing), tuple(shape))


def _faces(values, resistances):
    return solution.FaceConditions(jnp.asarray(values, float), jnp.asarray(resistances, float))


# ---------------------------------------------------------------------------------------------
# the solution box alone


@pytest.mark.parametrize(
    "axis", [0, pytest.param(1, marks=pytest.mark.slow), pytest.param(2, marks=pytest.mark.slow)]
)
def test_step_diffuses_as_the_cosine_series(axis):
    """A step c = 1 on the left half of a closed box of length L relaxes as
    c = 1/2 + sum_n 2/(n pi) sin(n pi/2) cos(n pi x/L) exp(-D n^2 pi^2 t/L^2), to 1e-3."""
    n, length, diffusivity, dt, steps = 400, 20.0, 1.0, 0.01, 2000
    box = _line_box(n, length, axis)
    faces = _faces(np.zeros(6), np.full(6, NO_FLUX))
    x = np.asarray(box.centres()[axis]).ravel()
    start = jnp.asarray((x < length / 2).astype(float)).reshape(box.shape)
    solver = solution.box_solver(box, faces, diffusivity)

    @jax.jit
    def run(c):
        def body(c, _):
            return solution.implicit_step(solver, c, dt)[1], None

        return jax.lax.scan(body, c, None, length=steps)[0]

    c = np.asarray(run(start)).ravel()
    t = dt * steps
    modes = np.arange(1, 4000)[:, None]
    series = 0.5 + np.sum(
        2.0
        / (modes * np.pi)
        * np.sin(modes * np.pi / 2)
        * np.cos(modes * np.pi * x / length)
        * np.exp(-diffusivity * modes**2 * np.pi**2 * t / length**2),
        axis=0,
    )
    error = np.max(np.abs(c - series))
    assert error < 1e-3
    assert np.ptp(c) > 0.5  # far from uniform: the comparison can fail


def test_steady_conduction_with_a_uniform_source_is_the_parabola():
    """-alpha theta'' = q in a slab held at theta = 0 on both faces: theta = q x (L - x)/(2 alpha)
    to 1e-4 of its peak (one backward-Euler step of dt = 1e12 is the steady solve)."""
    n, length, alpha, q = 200, 20.0, 50.0, 3.0
    box = _line_box(n, length, 0)
    faces = _faces(np.zeros(6), [0.0, 0.0, NO_FLUX, NO_FLUX, NO_FLUX, NO_FLUX])
    solver = solution.box_solver(box, faces, alpha)
    theta, _, balance = jax.jit(solution.implicit_step)(
        solver, jnp.zeros(box.shape), 1e12, source=q
    )
    x = np.asarray(box.centres()[0]).ravel()
    parabola = q * x * (length - x) / (2 * alpha)
    assert np.max(np.abs(np.asarray(theta).ravel() - parabola)) / parabola.max() < 1e-4
    # at steady state all the heat made leaves through the faces
    assert float(balance.inflow) == pytest.approx(-float(balance.produced), rel=1e-10)


def test_one_step_balances_with_mixed_faces_and_fields():
    """Content change = inflow - consumed + produced to 1e-10 with random capacity,
    conductivity, sink and source and every kind of face (fixed, transfer, no flux)."""
    keys = jax.random.split(jax.random.PRNGKey(0), 5)
    box = solution.SolutionBox(jnp.array([-1.0, 2.0, 0.5]), jnp.array([0.7, 1.1, 0.9]), (12, 10, 9))
    faces = _faces([1.0, 0.3, 0.0, 2.0, 0.5, 0.0], [0.0, 0.2, NO_FLUX, 5.0, 0.0, NO_FLUX])
    conductivity = jax.random.uniform(keys[0], box.shape, minval=0.5, maxval=5.0)
    capacity = jax.random.uniform(keys[1], box.shape, minval=0.3, maxval=1.0)
    sink = jax.random.uniform(keys[2], box.shape, maxval=2.0)
    source = jax.random.uniform(keys[3], box.shape)
    content = jax.random.uniform(keys[4], box.shape)
    solver = solution.box_solver(box, faces, 5.0)
    u, new, balance = jax.jit(solution.implicit_step)(
        solver,
        content,
        0.3,
        conductivity=conductivity,
        capacity=capacity,
        sink=sink,
        source=source,
    )
    volume = float(box.cell_volume)
    change = volume * float(jnp.sum(new - content))
    moved = float(balance.inflow - balance.consumed + balance.produced)
    assert abs(change - moved) <= 1e-10 * volume * float(jnp.sum(new))
    # the conservative content is the solved one to the solver's tolerance
    np.testing.assert_allclose(np.asarray(new), np.asarray(capacity * u), rtol=0, atol=1e-8)
    assert min(abs(float(balance.inflow)), float(balance.consumed)) > 1.0  # all terms act


def test_step_derivative_is_that_of_the_solved_system():
    """Forward- and reverse-mode derivatives of a conjugate-gradient step with respect to the
    sink against central differences (reverse mode through the solve: not through a loop)."""
    keys = jax.random.split(jax.random.PRNGKey(2), 2)
    box = solution.SolutionBox(jnp.zeros(3), jnp.ones(3), (6, 5, 4))
    faces = _faces([1.0] * 6, [0.0] * 6)
    solver = solution.box_solver(box, faces, 7.0)
    conductivity = jax.random.uniform(keys[0], box.shape, minval=2.0, maxval=7.0)
    content = jax.random.uniform(keys[1], box.shape)

    def consumed(rate):
        _, _, balance = solution.implicit_step(
            solver, content, 1.0, conductivity=conductivity, capacity=0.9, sink=rate, tol=1e-12
        )
        return balance.consumed

    value, derivative = jax.jit(lambda r: jax.jvp(consumed, (r,), (1.0,)))(0.3)
    consumed = jax.jit(consumed)
    h = 1e-5
    central = (consumed(0.3 + h) - consumed(0.3 - h)) / (2 * h)
    assert float(derivative) == pytest.approx(float(central), rel=1e-7)
    assert float(jax.grad(consumed)(0.3)) == pytest.approx(float(derivative), rel=1e-10)
    assert float(value) > 0.0 and float(derivative) > 0.0


def test_a_field_washed_out_to_tiny_values_scales_linearly():
    """A supply switched off washes the reagent out towards 0 (faces held at 0): the step of
    1e-250 c is 1e-250 times the step of c (conjugate gradients on the scaled system; unscaled,
    their products underflowed and gave 0/0 = NaN after ~2000 τ0 of washing)."""
    keys = jax.random.split(jax.random.PRNGKey(1), 2)
    box = solution.SolutionBox(jnp.zeros(3), jnp.ones(3), (6, 5, 4))
    faces = _faces([0.0] * 6, [0.0, 0.0] + [NO_FLUX] * 4)
    solver = solution.box_solver(box, faces, 7.0)
    conductivity = jax.random.uniform(keys[0], box.shape, minval=2.0, maxval=7.0)
    content = jax.random.uniform(keys[1], box.shape)
    step = jax.jit(
        lambda c: solution.implicit_step(
            solver, c, 1.0, conductivity=conductivity, capacity=0.9, sink=0.1, guess=c / 0.9
        )[0]
    )
    tiny = 1e-250
    np.testing.assert_allclose(np.asarray(step(tiny * content)) / tiny, step(content), rtol=1e-7)


def test_cell_weights_spread_and_gather_conservatively():
    box = solution.SolutionBox(jnp.zeros(3), jnp.array([1.0, 2.0, 0.5]), (5, 4, 6))
    points = jnp.array([[0.1, 2.5, 4.9, 3.0], [0.2, 4.0, 7.9, 1.0], [0.05, 1.3, 2.9, 1.5]])
    weights = solution.cell_weights(box, points)
    _, weight = weights.corners(box)
    np.testing.assert_allclose(np.asarray(weight.sum(axis=0)), 1.0, rtol=0, atol=1e-15)
    amounts = jnp.array([[1.0, 2.0, 3.0, 4.0], [0.5, 0.0, 0.0, 0.0]])
    spread = solution.spread(box, weights, amounts)
    totals = np.asarray(jnp.sum(spread, axis=(1, 2, 3)) * box.cell_volume)
    np.testing.assert_allclose(totals, [10.0, 0.5], rtol=1e-14)
    # a linear field is read back exactly at points inside the centres' hull
    linear = 2.0 * box.centres()[0] - box.centres()[1] + 0.5 * box.centres()[2]
    inside = points[:, jnp.array([1, 3])]
    read = solution.gather(solution.cell_weights(box, inside), jnp.stack([linear, -linear]))
    expected = 2.0 * inside[0] - inside[1] + 0.5 * inside[2]
    np.testing.assert_allclose(np.asarray(read[1]), -np.asarray(expected), rtol=1e-13)
    read = read[0]
    np.testing.assert_allclose(np.asarray(read), np.asarray(expected), rtol=1e-13)
    # the window read is the read of the 8 clipped corners, points past every edge included
    far = jnp.array([[-3.0, 0.1, 9.0, 4.9], [1.0, 12.0, -1.0, 7.9], [0.2, 2.9, 5.0, -0.4]])
    weights = solution.cell_weights(box, far)
    index, weight = weights.corners(box)
    cells = jnp.sin(jnp.arange(5 * 4 * 6.0)).reshape(1, 5, 4, 6)
    corners_read = jnp.sum(weight * cells.reshape(-1)[index], axis=0)
    np.testing.assert_allclose(
        np.asarray(solution.gather(weights, cells)[0]), np.asarray(corners_read), rtol=1e-14
    )


# ---------------------------------------------------------------------------------------------
# physics


def test_arrhenius_factor_and_local_temperature():
    e_a, t_ref = 50e3, 25.0
    factor = float(chem.arrhenius_factor(10.0, t_ref, e_a))
    k = lambda t_c: math.exp(-e_a / (8.314462618 * (t_c + 273.15)))  # noqa: E731
    assert factor == pytest.approx(k(35.0) / k(25.0), rel=1e-13)
    environment = {"temperature": jnp.array([20.0, 30.0]), chem.HEATING: jnp.array([0.0, 4.0])}
    chi = np.asarray(flory_huggins.chi_zero(environment))
    np.testing.assert_allclose(chi, np.asarray(flory_huggins.chi0(jnp.array([20.0, 34.0]))))


# ---------------------------------------------------------------------------------------------
# coupled to a gel


def _world(rate=0.0, heat_rise=0.0, release=None, feed=None, max_interval=None):
    world = lattice.make_world(lattice.box((3, 3, 3), NEO), temperature=25.0)
    box = solution.SolutionBox(jnp.full(3, -4.5), jnp.full(3, 1.5), (8, 8, 8))
    stimulus = chemistry.chemistry_stimulus(
        box,
        world,
        reagent_faces=chemistry.face_conditions([(1.0, 0.0)] * 6),
        heat_faces=chemistry.face_conditions([(0.0, 0.0)] * 4 + [(0.0, 2.0), (0.0, NO_FLUX)]),
        rate=rate,
        heat_rise=heat_rise,
        thermal_diffusivity=50.0,
        release=release,
        feed=feed,
        signal_decay=0.1,
        interval=0.5,
        max_interval=max_interval,
    )
    return world, world.with_stimulus(chemistry.CHEMISTRY, stimulus)


@pytest.mark.slow
def test_reaction_off_gives_exactly_the_numbers_without_chemistry():
    plain, with_box = _world()
    a = advance_to(plain, engine.init_state(plain, NUMERICS), 20.0, NUMERICS)
    b = advance_to(with_box, engine.init_state(with_box, NUMERICS), 20.0, NUMERICS)
    assert int(a.steps) == int(b.steps) > 10
    for x, y in zip(a.positions + a.velocities, b.positions + b.velocities, strict=True):
        assert bool(jnp.array_equal(x, y))
    obs = engine.observe(with_box, b)["gels"][0]
    assert np.all(obs[chem.HEATING] == 0.0)
    # the reagent is not carried by the solvent the gel takes up: a swelling gel dilutes it
    # a little until diffusion refills it (docs/chemistry.md)
    assert np.max(np.abs(obs[chem.REAGENT] - 1.0)) < 1e-2


@pytest.mark.slow
@pytest.mark.parametrize("integrator", ["explicit", "implicit"])
def test_reacting_gel_balances_reagent_and_heat(integrator):
    """Over a run of a reacting, heating, signalling, fed gel, by either integrator: reagent
    in + fed = change in content + reacted, heat released + heat in = change in stored heat,
    and signal released + in = change + decayed, each to 1e-10 relative."""
    plain, _ = _world()
    feed = {plain.region_names[0]: 0.3}
    _, world = _world(rate=0.5, heat_rise=20.0, release=[jnp.ones((3, 3, 3))], feed=feed)
    numerics = replace(NUMERICS, integrator=integrator)
    start = engine.init_state(world, numerics)
    end = advance_to(world, start, 20.0, numerics)
    stimulus = world.stimuli[chemistry.CHEMISTRY]
    totals = chemistry.state_totals(end.stimulus_state[chemistry.CHEMISTRY])
    before = chemistry.contents(stimulus, start.stimulus_state[chemistry.CHEMISTRY])
    after = chemistry.contents(stimulus, end.stimulus_state[chemistry.CHEMISTRY])
    assert totals["reagent_reacted"] > 100.0 and totals["time"] <= 20.0
    # the box's last step within its present interval (and an attempt) of the end
    assert totals["time"] >= 20.0 - totals["interval"] - NUMERICS.dt_max
    # 27 elements fed 0.3 each per tau0 from the box's first step (t = 0.5) on
    assert totals["reagent_fed"] == pytest.approx(27 * 0.3 * totals["time"], rel=1e-12)
    reagent_error = after["reagent"] - before["reagent"] - totals["reagent_in"]
    reagent_error -= totals["reagent_fed"]
    assert abs(reagent_error + totals["reagent_reacted"]) < 1e-10 * after["reagent"]
    heat_error = after["heat"] - before["heat"] - totals["heat_in"] - totals["heat_released"]
    assert abs(heat_error) < 1e-10 * totals["heat_released"]
    assert totals["heat_released"] == pytest.approx(20.0 * totals["reagent_reacted"], rel=1e-12)
    signal_error = (
        after["signal"]
        - before["signal"]
        - totals["signal_in"]
        - totals["signal_released"]
        + totals["signal_decayed"]
    )
    assert totals["signal_released"] > 10.0 and totals["signal_decayed"] > 1.0
    assert abs(signal_error) < 1e-10 * totals["signal_released"]
    obs = engine.observe(world, end)["gels"][0]
    assert obs[chem.HEATING].min() > 0.0 and obs[chem.REAGENT].max() < 1.0


@pytest.mark.slow
def test_box_state_resumes_bit_for_bit_from_a_checkpoint(tmp_path):
    """The box (reagent, heat, signal, totals) goes through a checkpoint file exactly, and
    a run continued from the restored state is bit-identical to the uninterrupted one."""
    _, world = _world(rate=0.5, heat_rise=20.0, release=[jnp.ones((3, 3, 3))])
    start = engine.init_state(world, NUMERICS)
    middle = advance_to(world, start, 7.3, NUMERICS)
    path = save_checkpoint(tmp_path / "c.h5", state_to_arrays(middle))
    restored = state_from_arrays(start, load_checkpoint(path)[0])
    for a, b in zip(jax.tree.leaves(middle), jax.tree.leaves(restored), strict=True):
        assert bool(jnp.array_equal(a, b))
    one = advance_to(world, middle, 12.0, NUMERICS)
    two = advance_to(world, restored, 12.0, NUMERICS)
    for a, b in zip(jax.tree.leaves(one), jax.tree.leaves(two), strict=True):
        assert bool(jnp.array_equal(a, b))


# ---------------------------------------------------------------------------------------------
# the [chemistry] table: bad input is one error line, exit 2

BOX = "[chemistry]\nlower = [-2, -2, -2]\nupper = [4, 4, 4]\ncells = [6, 6, 6]\n"
#: a key of CUBE's protocol step: it holds the reagent at 0.5 on the box's x- face
STEP_FEEDS_X = 'reagent = { "x-" = 0.5 }\n'

BAD_CHEMISTRY = [
    ("negative rate", BOX + "rate = -1\n", ["chemistry.rate", "greater than or equal to 0"]),
    (
        "negative diffusivity",
        BOX + "diffusivity = -7\n",
        ["chemistry.diffusivity", "greater than 0"],
    ),
    (
        "upper below lower",
        BOX.replace("lower = [-2, -2, -2]", "lower = [-2, 5, -2]"),
        ["chemistry", "upper[1]", "must exceed"],
    ),
    ("bad face", BOX + 'faces."x-" = { heat = "cold" }\n', ["chemistry.faces.x-.heat"]),
    ("unknown face", BOX + 'faces."w+" = { heat = "bath" }\n', ["chemistry.faces"]),
    (
        "unknown catalyst region",
        BOX + "catalyst = { arm = 0.5 }\n",
        ["chemistry.catalyst", "unknown region 'arm'"],
    ),
    (
        "step feeds a no-flux face",
        STEP_FEEDS_X + BOX + 'faces."x-" = { reagent = "no_flux" }\n',
        ["protocol.steps.0.reagent.x-", "no_flux"],
    ),
    (
        "step feeds without a box",
        STEP_FEEDS_X,
        ["protocol.steps.0.reagent.x-", "no [chemistry] table"],
    ),
    (
        "negative supply",
        STEP_FEEDS_X.replace("0.5", "-0.5") + BOX,
        ["protocol.steps.0.reagent.x-", "greater than or equal to 0"],
    ),
    (
        "unknown feed region",
        BOX + "feed = { arm = 0.5 }\n",
        ["chemistry.feed", "unknown region 'arm'"],
    ),
    (
        "step feeds an unknown region",
        "feed = { arm = 0.5 }\n" + BOX,
        ["protocol.steps.0.feed.arm", "unknown region 'arm'"],
    ),
    (
        "step feeds a region without a box",
        "feed = { cube = 0.5 }\n",
        ["protocol.steps.0.feed.cube", "no [chemistry] table"],
    ),
    (
        "negative feed",
        "feed = { cube = -0.5 }\n" + BOX,
        ["protocol.steps.0.feed.cube", "greater than or equal to 0"],
    ),
    (
        "longest interval below the shortest",
        BOX + "interval = 2.0\nmax_interval = 1.0\n",
        ["chemistry", "max_interval = 1.0 must be at least interval = 2.0"],
    ),
    (
        "zero change tolerance",
        BOX + "change_tol = 0\n",
        ["chemistry.change_tol", "greater than 0"],
    ),
]


@pytest.mark.parametrize("command", ["validate", "run"])
@pytest.mark.parametrize("case, text, words", BAD_CHEMISTRY, ids=[b[0] for b in BAD_CHEMISTRY])
def test_bad_chemistry_is_one_line_exit_2(tmp_path, capsys, command, case, text, words):
    assert_file_refused(command, write(tmp_path, CUBE + text), tmp_path, capsys, words)


# found when the world is built (the gels' positions): the line has no file prefix under run
BAD_GEOMETRY = [
    (
        "gel outside the box",
        BOX.replace("upper = [4, 4, 4]", "upper = [1, 4, 4]"),
        ["chemistry", "gel 'cube'", "outside the box"],
    ),
    (
        "grid too coarse",
        BOX.replace("cells = [6, 6, 6]", "cells = [2, 2, 2]"),
        ["chemistry", "too coarse", "2 cells"],
    ),
]


@pytest.mark.parametrize("command", ["validate", "run"])
@pytest.mark.parametrize("case, text, words", BAD_GEOMETRY, ids=[b[0] for b in BAD_GEOMETRY])
def test_bad_box_geometry_is_one_line_exit_2(tmp_path, capsys, command, case, text, words):
    path = write(tmp_path, CUBE + text)
    argv = [command, str(path)]
    if command == "run":
        argv += ["--out", str(tmp_path / "run"), "--quiet"]
    code, out, err = cli(argv, capsys)
    assert_one_error_line(code, out, err, "error: ", words)


@pytest.mark.slow
def test_batched_box_equals_individual_runs():
    """Two reacting gels of other rates run batched (jax.vmap, the box interval's branch a
    select) as they run alone, to 1e-9 (with the solves converged to 1e-8: batched, the
    products round differently, and a solve stopped at the default 1e-4 passes that on, to
    ~3e-6 of the largest theta and 2e-10 Delta0 in the positions)."""
    _, template = _world(rate=0.5, heat_rise=20.0)
    stimulus = replace(template.stimuli[chemistry.CHEMISTRY], tol=1e-8)
    template = template.with_stimulus(chemistry.CHEMISTRY, stimulus)
    worlds = [
        template.with_stimulus(chemistry.CHEMISTRY, replace(stimulus, rate=jnp.asarray(rate)))
        for rate in (0.2, 0.8)
    ]
    result = batch.simulate_batch(template, worlds, 10.0, NUMERICS)
    assert not result.failed.any()
    heating = []
    for i, world in enumerate(worlds):
        alone = advance_to(world, engine.init_state(world, NUMERICS), 10.0, NUMERICS)
        together = result.state(i)
        for a, b in zip(jax.tree.leaves(alone), jax.tree.leaves(together), strict=True):
            np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-9, atol=1e-12)
        heating.append(float(together.stimulus_state[chemistry.CHEMISTRY][1].max()))
    assert heating[1] > 2.0 * heating[0] > 0.0  # the members really differ


def test_box_advances_only_before_an_attempt_that_is_due():
    """engine.advance_shared_states: an inactive attempt, or one before the box's interval has
    passed, leaves the box state as it is; an active due one steps it to the attempt's start."""
    _, world = _world(rate=0.5, heat_rise=20.0)
    state = engine.init_state(world, NUMERICS)
    positions, before = state.positions, state.stimulus_state
    box_before = before[chemistry.CHEMISTRY]
    clock = chemistry.CLOCK

    def advanced(t, dt, accepted):
        return engine.advance_shared_states(world, before, positions, t, dt, jnp.asarray(accepted))[
            chemistry.CHEMISTRY
        ]

    for t, accepted in ((0.3, True), (0.6, False)):  # interval 0.5: not due; rejected
        after = advanced(t, 0.3, accepted)
        for a, b in zip(jax.tree.leaves(after), jax.tree.leaves(box_before), strict=True):
            assert bool(jnp.array_equal(a, b))
    stepped = advanced(0.6, 0.3, True)
    assert float(stepped[4][clock]) == pytest.approx(0.6)
    assert float(chemistry.state_totals(stepped)["reagent_reacted"]) > 0.0
    assert not bool(jnp.array_equal(stepped[0], box_before[0]))


def test_box_steps_every_interval_of_steps_whose_sum_rounds_short():
    """Five steps of 0.2 tau0 add up to 0.9999999999999999: the box of interval 1 steps at the
    start of the sixth attempt (and the eleventh), not a step later."""
    _, world = _world(rate=0.5)
    fixed = {"interval": jnp.asarray(1.0), "max_interval": jnp.asarray(1.0)}
    stimulus = replace(world.stimuli[chemistry.CHEMISTRY], **fixed)  # a fixed interval of 1
    world = world.with_stimulus(chemistry.CHEMISTRY, stimulus)
    clocks = []
    for steps in (5, 6, 11):
        numerics = engine.Numerics(
            dt=0.2, dt_max=0.2, chunk_steps=steps, grow_after=10**9, integrator="explicit"
        )
        end = integrators.run_chunk(world, engine.init_state(world, numerics), 1e9, numerics)
        assert int(end.steps) == steps
        clocks.append(chemistry.state_totals(end.stimulus_state[chemistry.CHEMISTRY])["time"])
    assert clocks[0] == 0.0
    assert clocks[1] == pytest.approx(1.0) and clocks[2] == pytest.approx(2.0)


def test_a_switch_steps_the_box_before_the_state_is_re_evaluated():
    """At a protocol step's switch (run.loop.enter_world: a zero-length evaluation) the box is
    stepped over the time since its last step, due or not (its interval restarted), not its
    clock reset, so the re-evaluated velocities are those of the stepped box; entered again
    at the same time, it is not stepped twice."""
    _, world = _world(rate=0.5, heat_rise=20.0)
    state = engine.init_state(world, NUMERICS)
    assert chemistry.state_totals(state.stimulus_state[chemistry.CHEMISTRY])["time"] == 0.0
    later = replace(state, t=jnp.asarray(0.3))  # interval 0.5: not due, but a switch
    entered = enter_world(world, later, NUMERICS)
    totals = chemistry.state_totals(entered.stimulus_state[chemistry.CHEMISTRY])
    assert totals["time"] == pytest.approx(0.3)
    assert totals["reagent_reacted"] > 0.0 and totals["heat_released"] > 0.0
    assert totals["interval"] == pytest.approx(0.5)  # the shortest again
    again = enter_world(world, entered, NUMERICS)
    np.testing.assert_array_equal(
        np.asarray(again.stimulus_state[chemistry.CHEMISTRY][0]),
        np.asarray(entered.stimulus_state[chemistry.CHEMISTRY][0]),
    )


def test_a_quiet_box_steps_less_often_up_to_its_longest_interval():
    """With max_interval set, the interval doubles while the reads change by far less than
    change_tol per box step, up to max_interval; a change above it brings it down, to the
    shortest at most (Chemistry.next_interval); unset, the interval is fixed."""
    _, world = _world()
    stimulus = world.stimuli[chemistry.CHEMISTRY]
    assert float(stimulus.max_interval) == float(stimulus.interval) == 0.5
    assert float(stimulus.change_tol) == 0.01 and not stimulus.adaptive
    _, quiet = _world(max_interval=3.0)
    adaptive = quiet.stimuli[chemistry.CHEMISTRY]
    assert adaptive.adaptive
    step = adaptive.next_interval
    assert float(step(0.5, 0.5, 0.0)) == 1.0  # no change: doubled
    assert float(step(2.0, 2.0, 1e-6)) == 3.0  # capped
    assert float(step(1.0, 1.0, 0.005)) == pytest.approx(2.0)  # half of change_tol 0.01
    assert float(step(1.0, 1.0, 0.015)) == pytest.approx(1.0 / 1.5)  # over it: shorter
    assert float(step(3.0, 3.0, 1.0)) == 0.5  # far over: the shortest
    assert float(stimulus.next_interval(0.5, 0.5, 0.0)) == 0.5  # fixed

    # a gel at rest in a bath with the reaction off: nothing changes, the box steps at
    # t = 0.5, 1.5, 3.5, 6.5 (intervals 0.5, 1, 2, 3)
    state = engine.init_state(quiet, NUMERICS)
    box = state.stimulus_state
    clocks = []
    for t in np.arange(0.25, 8.0, 0.25):
        box = engine.advance_shared_states(
            quiet, box, state.positions, jnp.asarray(t), jnp.asarray(0.25), jnp.asarray(True)
        )
        clocks.append(chemistry.state_totals(box[chemistry.CHEMISTRY])["time"])
    assert sorted(set(clocks)) == pytest.approx([0.0, 0.5, 1.5, 3.5, 6.5])


def test_lockstep_runs_worlds_with_a_solution_box_on_their_own():
    """Batched, the box would be solved at every mechanical step instead of every interval:
    run.lockstep groups two worlds with a box apart, two plain ones together."""
    stacks = lockstep._Stacks()
    (plain, boxed), (plain_again, boxed_again) = _world(), _world()
    assert stacks.key(plain) == stacks.key(plain_again)
    assert stacks.key(boxed) != stacks.key(boxed_again)
    assert not chemistry.Chemistry.lockstep_batches


# ---------------------------------------------------------------------------------------------
# protocol steps switch the reagent held on box faces (a fuel supply)


def test_protocol_steps_switch_the_reagent_held_on_faces_and_fed_to_regions():
    _, world = _world()
    (region,) = world.region_names
    start = dict.fromkeys(world.region_names, 25.0)
    steps = (
        ProtocolStep("feed", start, 1.0, reagent={"x-": 0.25}, feed={region: 0.5}),
        ProtocolStep("wash", {}, 1.0, reagent={"x+": 0.0}),
        ProtocolStep("starve", {}, 1.0, feed={region: 0.0}),
    )
    phases = protocol_phases(world, Protocol(tuple(world.region_names), initial=steps), None)
    boxes = [p.world.stimuli[chemistry.CHEMISTRY] for p in phases.phases]
    held = [np.asarray(box.reagent.faces.value).tolist() for box in boxes]
    assert held[0] == [0.25, 1.0, 1.0, 1.0, 1.0, 1.0]
    assert held[1] == held[2] == [0.25, 0.0, 1.0, 1.0, 1.0, 1.0]
    assert [float(box.feed[0]) for box in boxes] == [0.5, 0.5, 0.0]
    with pytest.raises(GelbotsInputError, match="feed: unknown region 'arm'"):
        boxes[0].with_feed({"arm": 1.0})
    plain, _ = _world()
    with pytest.raises(GelbotsInputError, match="no chemistry stimulus"):
        protocol_phases(plain, Protocol(tuple(plain.region_names), initial=steps), None)
    with pytest.raises(GelbotsInputError, match="'w\\+' is not a face"):
        ProtocolStep("feed", start, 1.0, reagent={"w+": 1.0})


def test_gelbot_with_explicit_steps_needs_a_plate_gap(tmp_path, capsys):
    """The gap rule needs the walking gait's temperatures (a fuel-driven bot gives the gap)."""
    steps = CUBE.split("[protocol]")[1].replace("{ cube = 15 }", "{ L = 15, M = 15, R = 15 }")
    text = '[scenario]\nkind = "gelbot"\n[protocol]' + steps
    assert_file_refused("validate", write(tmp_path, text), tmp_path, capsys, ["plates.gap"])
