"""The solution box: a fixed regular grid of cells around the gels (finite volumes), its
boundary faces, and the backward-Euler step of a diffusing, reacting scalar on it.

A scalar u (a concentration in the solvent, or a temperature rise) with a storage capacity s
per cell (its content per unit volume is c = s u) obeys in every cell i of volume V

    dc_i/dt = -(1/V) sum_faces F_f - k_i u_i + q_i

with the flux out through a face between cells i and j F_f = K_f A_f (u_i - u_j) / h_f, the
face conductivity the harmonic mean K_f = 2 K_i K_j / (K_i + K_j) (flux continuity across a
jump of K), A_f the face area, h_f the distance between the centres. A box face lets through

    F_b = A_f (u_i - u_b) / (h/(2 K_i) + R)                             (solution eq. 1)

(half a cell of conduction in series with a transfer resistance R to the outside value u_b):
R = 0 holds u_b on the face (a reservoir, or a bath at fixed temperature), R = inf is no flux,
and 0 < R < inf a heat-transfer coefficient 1/R to a bath.

One step of dt by backward Euler (unconditionally stable, so the step of the gel mechanics is
used whatever the diffusivities; for heat, whose diffusion time over the box is far below the
gel's time scales, it tends to the quasi-static solution of MODEL §10.4):

    (s_i^new/dt + k_i) u_i^new + (1/V) sum_faces F_f(u^new) = c_i^old/dt + q_i      (solution eq. 2)

The operator is symmetric positive definite. For a uniform conductivity, capacity and sink
(heat) it is inverted exactly by fast diagonalisation (:class:`BoxSolver`: the
eigenbases of the three 1-D operators, every face kind included); otherwise (the reagent and
signal, whose conductivity, capacity and sink change inside the gels) it is solved
matrix-free by conjugate gradients (:func:`gelbots.krylov.pcg`, started from the last
values) preconditioned by that exact inverse for a reference conductivity (the free
diffusivity, the largest) and the box's largest diagonal, applied in single precision
(:data:`PRECONDITIONER_DTYPE`). The new content is then computed from the fluxes, sink and
source at the solution,
so that what crosses the faces, what the sink removes and what the source adds balance the
change of content to round-off (content_new - content_old = inflow - consumed + produced,
tested to 1e-10 relative) whatever the solver's residual, which only sets how implicit the
step is.

Coupling to the gel elements (:func:`cell_weights`): an element's amount (polymer, catalyst) is
spread onto the 8 cells around its centre with trilinear weights, and the element reads the
cell values back with the same weights (:class:`CellWeights`: a scatter of 8 corners per
element for the spread, one gather of a 2 x 2 x 2 window per element for the read); both are
conservative (weights sum to 1, cells past the box edge fold onto the edge cell).

Units: lengths in Delta0, time in tau0, conductivities in Delta0^2/tau0 (times capacity).
Faces in the order x-, x+, y-, y+, z-, z+.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import jax
import jax.numpy as jnp

from gelbots import krylov

#: Face names in the order of every per-face array.
FACES = ("x-", "x+", "y-", "y+", "z-", "z+")


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class SolutionBox:
    """The grid: cell-centred, ``shape`` cells between ``lower`` and ``lower + shape*spacing``.

    Attributes
    ----------
    lower : array (3,)
        Lower corner, Delta0 (lab frame).
    spacing : array (3,)
        Cell size along x, y, z, Delta0.
    shape : (int, int, int)
        Cells along x, y, z (static).
    """

    lower: jax.Array
    spacing: jax.Array
    shape: tuple[int, int, int] = field(metadata={"static": True})

    @property
    def cell_volume(self):
        """Volume of a cell, Delta0^3."""
        return jnp.prod(self.spacing)

    def centres(self) -> jax.Array:
        """Cell centres, shape (3, nx, ny, nz), Delta0."""
        axes = [
            self.lower[a] + (jnp.arange(n) + 0.5) * self.spacing[a]
            for a, n in enumerate(self.shape)
        ]
        return jnp.stack(jnp.meshgrid(*axes, indexing="ij"))


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class FaceConditions:
    """Per box face: the outside value and the transfer resistance of solution eq. 1.

    Attributes
    ----------
    value : array (6,)
        u_b (ignored where no flux).
    resistance : array (6,)
        R: 0 = fixed value, inf = no flux, else 1/(transfer coefficient), tau0/Delta0
        (per unit capacity).
    """

    value: jax.Array
    resistance: jax.Array


def _face_slices(axis: int, side: int):
    index = [slice(None)] * 3
    index[axis] = 0 if side == 0 else -1
    return tuple(index)


def _pad(array, axis: int, before: int, after: int):
    widths = [(0, 0)] * 3
    widths[axis] = (before, after)
    return jnp.pad(array, widths)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Stencil:
    """The face couplings of solution eq. 2 for one conductivity field.

    Attributes
    ----------
    interior : tuple of 3 arrays
        K_f / h^2 of the faces between neighbours along x, y, z (shape one less along that
        axis; scalars for a uniform K), 1/tau0 x capacity.
    boundary : tuple of 6 arrays
        g / h of the cells on each box face (solution eq. 1; scalars for a uniform K), same
        units.
    """

    interior: tuple
    boundary: tuple


def stencil(box: SolutionBox, conductivity, faces: FaceConditions) -> Stencil:
    """The :class:`Stencil` of a conductivity field K (nx, ny, nz), K > 0, or of a uniform K
    (a scalar: the couplings are scalars, broadcast where they are used)."""
    uniform = jnp.ndim(conductivity) == 0
    interior, boundary = [], []
    for axis in range(3):
        h = box.spacing[axis]
        if uniform:
            k_lo = k_hi = conductivity
        else:
            k_lo = jax.lax.slice_in_dim(conductivity, 0, -1, axis=axis)
            k_hi = jax.lax.slice_in_dim(conductivity, 1, None, axis=axis)
        interior.append(2.0 * k_lo * k_hi / (k_lo + k_hi) / (h * h))
        for side in range(2):
            k = conductivity if uniform else conductivity[_face_slices(axis, side)]
            g = 1.0 / (h / (2.0 * k) + faces.resistance[2 * axis + side])
            boundary.append(g / h)
    return Stencil(tuple(interior), tuple(boundary))


def diffusion_operator(couplings: Stencil, u):
    """(1/V) sum of the fluxes out of every cell for the values u (outside values taken as 0).

    Parameters
    ----------
    couplings : Stencil
    u : array (nx, ny, nz)

    Returns
    -------
    array (nx, ny, nz)
        Rate of loss of content per unit volume (symmetric positive semi-definite in u).
    """
    out = jnp.zeros_like(u)
    for axis in range(3):
        flux = couplings.interior[axis] * jnp.diff(u, axis=axis)  # from cell i+1 into i
        out = out - _pad(flux, axis, 0, 1) + _pad(flux, axis, 1, 0)
        for side in range(2):
            index = _face_slices(axis, side)
            out = out.at[index].add(couplings.boundary[2 * axis + side] * u[index])
    return out


def _boundary_source(couplings: Stencil, faces: FaceConditions, shape):
    """The outside values' part of the right-hand side of solution eq. 2 (per unit volume)."""
    source = jnp.zeros(shape)
    for f in range(6):
        index = _face_slices(*divmod(f, 2))
        source = source.at[index].add(couplings.boundary[f] * faces.value[f])
    return source


def boundary_inflow(box: SolutionBox, couplings: Stencil, faces: FaceConditions, u):
    """What enters through each box face per unit time at the values u, shape (6,)
    (content x Delta0^3 / tau0; negative: leaves)."""
    rates = []
    for f in range(6):
        u_face = u[_face_slices(*divmod(f, 2))]
        rates.append(box.cell_volume * jnp.sum(couplings.boundary[f] * (faces.value[f] - u_face)))
    return jnp.stack(rates)


# ---------------------------------------------------------------------------------------------
# Fast diagonalisation: the constant-coefficient operator inverted exactly


def _axis_eigenbasis(n: int, spacing, conductivity, resistance_lower, resistance_upper):
    """Eigenvalues (n,) and orthonormal eigenvectors (n, n) (columns) of the 1-D operator of
    solution eq. 2 along one axis for a uniform conductivity: couplings K/h^2 between
    neighbours and g/h of solution eq. 1 on the two end cells, 1/tau0 x capacity."""
    coupling = conductivity / (spacing * spacing)
    ends = [
        1.0 / (spacing / (2.0 * conductivity) + resistance) / spacing
        for resistance in (resistance_lower, resistance_upper)
    ]
    inner = jnp.arange(n - 1)
    matrix = jnp.zeros((n, n))
    matrix = matrix.at[inner, inner].add(coupling).at[inner + 1, inner + 1].add(coupling)
    matrix = matrix.at[inner, inner + 1].add(-coupling).at[inner + 1, inner].add(-coupling)
    matrix = matrix.at[0, 0].add(ends[0]).at[n - 1, n - 1].add(ends[1])
    return jnp.linalg.eigh(matrix)


def _along(matrix, u, axis: int):
    """``matrix`` (n, n) applied along ``axis`` of u (nx, ny, nz)."""
    if axis == 1:
        # the matrix times each u[i]: a batch of products, where the einsum of the other axes
        # makes XLA transpose the result (on the CPU 1.5x slower)
        return jnp.matmul(matrix, u)
    return jnp.einsum(("ia,ajk->ijk", None, "ka,ija->ijk")[axis], matrix, u)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class BoxSolver:
    """The box, its faces and the exact inverse of solution eq. 2's operator for a uniform
    reference conductivity (build with :func:`box_solver`).

    The operator of a uniform conductivity K and diagonal ``shift`` (s/dt + k) is the
    Kronecker sum of three 1-D operators, diagonal in the tensor product of their eigenbases
    (fast diagonalisation: Lynch, Rice & Thomas, Numer. Math. 6, 185 (1964)), so

        A^-1 r = (Q_x Q_y Q_z) [ (Q_x Q_y Q_z)^T r / (lambda_x + lambda_y + lambda_z + shift) ]

    exactly, for every face kind (fixed value, transfer, no flux); six dense (n, n) products
    along the axes. Building costs an (n, n) eigendecomposition per axis: build once outside
    a time loop where the faces and K stay.

    Attributes
    ----------
    box : SolutionBox
    faces : FaceConditions
    conductivity : array ()
        The reference K (> 0), Delta0^2/tau0 x capacity.
    eigenvalues : tuple of 3 arrays (n_axis,)
        Of the 1-D operators, 1/tau0 x capacity.
    eigenvectors : tuple of 3 arrays (n_axis, n_axis)
        Orthonormal, as columns.
    transposed_eigenvectors : tuple of 3 arrays (n_axis, n_axis)
        Their transposes, stored: a transpose inside the solve would be folded by XLA into
        a product that runs ~4x slower on the CPU than one of stored matrices.
    """

    box: SolutionBox
    faces: FaceConditions
    conductivity: jax.Array
    eigenvalues: tuple
    eigenvectors: tuple
    transposed_eigenvectors: tuple

    def with_face_values(self, value) -> BoxSolver:
        """The solver with new outside values (6,) on the faces; the resistances, and so the
        eigenbases, unchanged."""
        return replace(self, faces=FaceConditions(jnp.asarray(value, float), self.faces.resistance))

    def inverse(self, r, shift, dtype=None):
        """A^-1 r for the reference conductivity and a uniform diagonal ``shift`` (> 0),
        computed in ``dtype`` (default: that of r; float32 halves the cost of a
        preconditioner) and returned in the dtype of r."""
        dtype = r.dtype if dtype is None else dtype
        values = [jnp.asarray(v, dtype) for v in self.eigenvalues]
        total = values[0][:, None, None] + values[1][None, :, None] + values[2][None, None, :]
        u = r.astype(dtype)
        for axis, vectors in enumerate(self.transposed_eigenvectors):
            u = _along(vectors.astype(dtype), u, axis)
        u = u / (total + jnp.asarray(shift, dtype))
        for axis, vectors in enumerate(self.eigenvectors):
            u = _along(vectors.astype(dtype), u, axis)
        return u.astype(r.dtype)


#: Precision of the conjugate-gradient preconditioner (the exact inverse of the reference
#: operator): single precision costs about half, and the iteration converges to the same
#: relative residual in the same number of steps (the residual is that of the double
#: precision operator).
PRECONDITIONER_DTYPE = jnp.float32


def box_solver(box: SolutionBox, faces: FaceConditions, conductivity) -> BoxSolver:
    """The :class:`BoxSolver` of a box and its faces for the reference conductivity K (> 0)."""
    conductivity = jnp.asarray(conductivity, dtype=float)
    bases = [
        _axis_eigenbasis(
            n, box.spacing[axis], conductivity, *faces.resistance[2 * axis : 2 * axis + 2]
        )
        for axis, n in enumerate(box.shape)
    ]
    return BoxSolver(
        box,
        faces,
        conductivity,
        tuple(values for values, _ in bases),
        tuple(vectors for _, vectors in bases),
        tuple(jnp.array(vectors.T) for _, vectors in bases),
    )


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class StepBalance:
    """What one step moved, in content x Delta0^3 (scalars).

    Attributes
    ----------
    inflow : scalar
        Entered through the box faces.
    consumed : scalar
        Removed by the sink term k u.
    produced : scalar
        Added by the source q.
    """

    inflow: jax.Array
    consumed: jax.Array
    produced: jax.Array


def implicit_step(
    solver: BoxSolver,
    content,
    dt,
    *,
    conductivity=None,
    capacity=1.0,
    sink=0.0,
    source=0.0,
    guess=None,
    tol: float = 1e-10,
    maxiter: int = 100,
):
    """One backward-Euler step of solution eq. 2.

    With the solver's uniform conductivity and a uniform capacity and sink (scalars) the step
    is one exact solve (:meth:`BoxSolver.inverse`); otherwise conjugate gradients, started
    from ``guess``, preconditioned by that exact inverse with the largest diagonal of the box
    (for a conductivity at most the reference, spectrally close to the operator: a few
    iterations), in :data:`PRECONDITIONER_DTYPE`.

    Parameters
    ----------
    solver : BoxSolver
        The box, its faces and the reference conductivity (:func:`box_solver`).
    content : array (nx, ny, nz)
        c at the old time (per unit volume).
    dt : scalar
        Step, tau0 (> 0).
    conductivity : array (nx, ny, nz), optional
        K per cell at the new time (> 0; best at most the solver's); default: the solver's
        everywhere.
    capacity : array (nx, ny, nz) or scalar
        s per cell at the new time (> 0): content = s u.
    sink : array (nx, ny, nz) or scalar
        k per cell (>= 0, 1/tau0 x capacity): removes k u per unit volume.
    source : array (nx, ny, nz) or scalar
        q per cell (content per unit volume and tau0).
    guess : array (nx, ny, nz), optional
        Start of the iteration (default: content / capacity).
    tol : float
        Relative residual of conjugate gradients (||A u - b|| <= tol ||b||).
    maxiter : int
        Most iterations.

    Returns
    -------
    u : array (nx, ny, nz)
        Values at the new time (the solution of eq. 2 to ``tol``).
    content : array (nx, ny, nz)
        c at the new time from the fluxes, sink and source at ``u``: s u up to ``dt`` times
        the solver's residual, and conservative to round-off.
    balance : StepBalance
    """
    box, faces = solver.box, solver.faces
    exact = conductivity is None and jnp.ndim(capacity) == 0 and jnp.ndim(sink) == 0
    if conductivity is None:
        conductivity = solver.conductivity
    capacity = jnp.broadcast_to(jnp.asarray(capacity, dtype=float), box.shape)
    sink = jnp.broadcast_to(jnp.asarray(sink, dtype=float), box.shape)
    source = jnp.broadcast_to(jnp.asarray(source, dtype=float), box.shape)
    couplings = stencil(box, conductivity, faces)
    diagonal_local = capacity / dt + sink
    shift = jnp.max(diagonal_local)
    rhs = content / dt + source + _boundary_source(couplings, faces, box.shape)
    if exact:
        u = solver.inverse(rhs, shift)
    else:

        def operator(v):
            return diagonal_local * v + diffusion_operator(couplings, v)

        start = content / capacity if guess is None else guess
        # solved for u / scale: a field washed out towards 0 (a switched-off supply) would
        # otherwise underflow in the products of the iteration and give 0/0
        largest = jnp.max(jnp.abs(rhs))
        scale = jnp.where(largest > 0.0, largest, 1.0)

        def solve(matrix, b):
            return krylov.pcg(
                matrix,
                b,
                start / scale,
                lambda r: solver.inverse(r, shift, PRECONDITIONER_DTYPE),
                tol=tol,
                maxiter=maxiter,
            ).x

        # differentiated as the solution of the linear system (its tangent solved in turn),
        # not through the iterations
        u = scale * jax.lax.custom_linear_solve(operator, rhs / scale, solve, symmetric=True)
    # the content from the fluxes at u (conservative whatever the solver's residual)
    rate = source - sink * u - diffusion_operator(couplings, u)
    new_content = content + dt * (rate + _boundary_source(couplings, faces, box.shape))
    volume = box.cell_volume
    balance = StepBalance(
        inflow=dt * jnp.sum(boundary_inflow(box, couplings, faces, u)),
        consumed=dt * volume * jnp.sum(sink * u),
        produced=dt * volume * jnp.sum(source),
    )
    return u, new_content, balance


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class CellWeights:
    """Where points sit among the cell centres of a box: the trilinear (conservative) coupling
    of points and cells, shared by :func:`spread` and :func:`gather` (build with
    :func:`cell_weights`).

    Attributes
    ----------
    lower : int array (3, ...)
        Per axis, the cell whose centre is the last at or below each point (-1 below the
        first centre; a point past an edge centre folds its weight onto the edge cell).
    fraction : array (3, ...)
        Per axis, the point's place between that centre and the next, in [0, 1).
    """

    lower: jax.Array
    fraction: jax.Array

    def corners(self, box: SolutionBox):
        """Flat (C-order) index (8, ...) of the 8 cells around each point (clipped into the
        box) and their weights (8, ...), summing to 1."""
        strides = (box.shape[1] * box.shape[2], box.shape[2], 1)
        indices, weights = [], []
        for corner in range(8):
            flat, w = 0, 1.0
            for a, n in enumerate(box.shape):
                bit = (corner >> a) & 1
                w = w * (self.fraction[a] if bit else 1.0 - self.fraction[a])
                flat = flat + strides[a] * jnp.clip(self.lower[a] + bit, 0, n - 1)
            indices.append(flat)
            weights.append(w)
        return jnp.stack(indices), jnp.stack(weights)


def cell_weights(box: SolutionBox, points) -> CellWeights:
    """The cells around each point and their trilinear weights.

    Parameters
    ----------
    box : SolutionBox
    points : array (3, ...)
        Points in the lab frame, Delta0.

    Returns
    -------
    CellWeights
    """
    extra = (1,) * (points.ndim - 1)
    lower = box.lower.reshape((3, *extra))
    spacing = box.spacing.reshape((3, *extra))
    xi = (points - lower) / spacing - 0.5
    base = jnp.floor(xi)
    return CellWeights(base.astype(jnp.int32), xi - base)


def spread(box: SolutionBox, weights: CellWeights, amounts):
    """Amounts at points spread onto the cells, per unit volume (the transpose of
    :func:`gather`).

    Parameters
    ----------
    box : SolutionBox
    weights : CellWeights
        Of the points (:func:`cell_weights`).
    amounts : array (k, ...)
        k amounts per point (content x Delta0^3).

    Returns
    -------
    array (k, nx, ny, nz)
    """
    index, weight = weights.corners(box)
    cells = jnp.zeros(box.shape[0] * box.shape[1] * box.shape[2])
    flat = index.ravel()  # corner by corner: neighbouring updates hit neighbouring cells
    # one scalar scatter per amount: on the CPU ~2.5x faster than one scatter of k-vectors
    grids = [cells.at[flat].add((weight * amount[None]).ravel()) for amount in amounts]
    return jnp.stack(grids).reshape((len(grids), *box.shape)) / box.cell_volume


def gather(weights: CellWeights, values):
    """Cell values read at the points with their weights.

    Each point reads the 2 x 2 x 2 block of cells around it as one window of the cells
    padded by a copy of the edge cells (one gather per point: on the CPU a gather per cell
    read costs several times more), which is what the clipped :meth:`CellWeights.corners`
    read.

    Parameters
    ----------
    weights : CellWeights
        Of the points (:func:`cell_weights`).
    values : array (k, nx, ny, nz)
        k cell fields.

    Returns
    -------
    array (k, ...)
    """
    k = values.shape[0]
    padded = jnp.pad(jnp.moveaxis(values, 0, -1), ((1, 1), (1, 1), (1, 1), (0, 0)), mode="edge")
    # the window's first cell among the padded cells (points past an edge read the edge
    # cell: clipped, as a negative start would count from the end)
    shape = jnp.asarray(values.shape[1:]).reshape(3, 1)
    starts = jnp.clip(weights.lower.reshape(3, -1) + 1, 0, shape)
    zero = jnp.zeros((), starts.dtype)
    windows = jax.vmap(
        lambda s: jax.lax.dynamic_slice(padded, (s[0], s[1], s[2], zero), (2, 2, 2, k)),
        in_axes=1,
    )(starts)
    fraction = weights.fraction.reshape(3, -1)
    hats = [jnp.stack([1.0 - f, f]) for f in fraction]  # (2, points) per axis
    read = jnp.einsum("pabck,ap,bp,cp->kp", windows, *hats)
    return read.reshape((k, *weights.lower.shape[1:]))


__all__ = [
    "FACES",
    "PRECONDITIONER_DTYPE",
    "BoxSolver",
    "CellWeights",
    "FaceConditions",
    "SolutionBox",
    "StepBalance",
    "Stencil",
    "boundary_inflow",
    "box_solver",
    "cell_weights",
    "diffusion_operator",
    "gather",
    "implicit_step",
    "spread",
    "stencil",
]
