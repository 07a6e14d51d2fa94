"""Eq. 3 from a volume: ``interactions = volume`` (docs/method.md §5).

The pair pass (``density.py``) costs particles x neighbours, which grows with the square of the
hair per area. Here the other-strand part of eq. 3 comes from a grid instead:

1. every particle splats its mass once into the 27 cells around it with quadratic B-spline
   weights ``w_c(x)`` (separable, a partition of unity, cell-centred nodes);
2. every particle gathers the field with the same weights, ``G_i = sum_c w_c(x_i) M_c``, so
   particle ``j`` contributes ``m_j K(x_i, x_j)``, ``K = sum_c w_c(x_i) w_c(x_j)``;
3. its own strand's share of ``G_i`` is taken out exactly (``K`` of the strand's particles
   within ``+-stencil_window`` indices, which covers the support of ``K`` along a strand), and
   ``density_other = C (G_i - own_i)`` with ``C = (8 pi / 15) h^3 / cell^3``: ``K`` integrates
   to ``cell^3`` over space and ``W`` of eq. 3 to ``8 pi h^3 / 15``, so the estimate equals
   eq. 3 in expectation for hair spread evenly in 3D (the normalisation is analytic, no
   calibration run);
4. ``density`` = the own strand's eq. 3, exact: the pair sum over the strand's particles
   within ``+-own_window = ceil(h / shortest rest segment)`` indices and within ``h`` (all of
   them on a strand that does not fold back within ``h``), plus ``density_other``.

The grid is dense, anchored in the head frame (positions are taken to the head frame before
the splat: the estimate moves with the head instead of sliding across cells, which would
change it by a few per cent per half cell), a lattice over the box the hair can reach (roots'
box plus the longest strand, plus 2 cells). Each build works in the box of cells the hair
occupies, and memory is held for the largest such box so far, at most ``MAX_CELLS`` values,
bounded however far a particle flies. A particle outside the box, or not finite, splats and
gathers nothing (its ``density_other`` is 0, its own-strand term still exact), so it cannot
poison others.

Race-free and deterministic: the splat cuts the particles, in index order, into a fixed
number of runs (``SPLAT_PARTS``, not the threads in use), each adding into a copy of the field
of its own, and sums the copies in a fixed order; the gather and the own-strand terms are per
particle. Threads do not change a bit of the result.

Cells of 0.6 h (``CELL_FACTOR``) are where the analytic normalisation comes closest to the
pair sum on hair, which is lines and sheets rather than an even 3D fill: coarser and finer
cells are further off, and the estimate costs a fraction of the pair pass with its hash
(``docs/experiments/measure_volume.py``; the numbers are in docs/physics.md and
docs/design.md).
"""

import math

import numpy as np
from numba import njit, prange

from .density import check_reference, DensityPass
from .neighbours import CHUNKS, chunk_range, FASTMATH, SLICES

CELL_FACTOR = 0.6            # cell = CELL_FACTOR * h, chosen by measurement (module docstring)
MAX_CELLS = 1 << 22          # the occupied box holds at most this many values (32 MiB)
MARGIN_CELLS = 2
# The splat's runs of particles, each into a copy of the field: one a kernel thread of the
# process (``neighbours.SLICES``, not the threads in use: the same field to the bit whatever
# numba.set_num_threads says), at most 4, because each copy is memory.
SPLAT_PARTS = min(SLICES, 4)


@njit(cache=True, nogil=True, parallel=True)
def locate(x, n, rot, trans, origin, inv_cell, dims, base, weights, inside, chunk_lo, chunk_hi):
    """Lattice stencil of every particle: lowest cell ``base``, 3 x 3 weights, per-chunk box.

    ``local = (x - trans) rot`` (rot maps head to world); ``u = (local - origin) / cell``; the
    nearest node is cell ``floor(u)``, the stencil the cells around it. Outside the lattice or
    not finite: ``inside`` False, base 0, weights 0. ``weights`` is entries 3..5 of
    ``VolumeGrid.padded`` (see ``axis_overlap``): the zeros around them are the buffer's from
    its allocation. ``chunk_lo``, ``chunk_hi``
    (chunks, 3): the lowest and highest ``base`` of the inside particles of each chunk, for
    ``box_of_chunks``, so the occupied box needs no pass of its own over the particles.
    """
    chunks = chunk_lo.shape[0]
    for chunk in prange(chunks):
        k0, k1 = chunk_range(chunk, n, chunks)
        lo0, lo1, lo2 = dims[0], dims[1], dims[2]
        hi0 = hi1 = hi2 = np.int64(-1)
        for i in range(k0, k1):
            ok = True
            for a in range(3):
                local = ((x[i, 0] - trans[0]) * rot[0, a] + (x[i, 1] - trans[1]) * rot[1, a]
                         + (x[i, 2] - trans[2]) * rot[2, a])
                u = (local - origin[a]) * inv_cell
                if u >= 1.0 and u < dims[a] - 1.0:          # False for NaN
                    c = math.floor(u)
                    f = u - c - 0.5
                    base[i, a] = np.int64(c) - 1
                    weights[i, a, 0] = 0.5 * (0.5 - f) ** 2
                    weights[i, a, 1] = 0.75 - f * f
                    weights[i, a, 2] = 0.5 * (0.5 + f) ** 2
                else:
                    ok = False
            inside[i] = ok
            if ok:
                lo0, hi0 = min(lo0, base[i, 0]), max(hi0, base[i, 0])
                lo1, hi1 = min(lo1, base[i, 1]), max(hi1, base[i, 1])
                lo2, hi2 = min(lo2, base[i, 2]), max(hi2, base[i, 2])
            else:
                _leave_out(i, base, weights)
        chunk_lo[chunk, 0], chunk_lo[chunk, 1], chunk_lo[chunk, 2] = lo0, lo1, lo2
        chunk_hi[chunk, 0], chunk_hi[chunk, 1], chunk_hi[chunk, 2] = hi0, hi1, hi2


@njit(cache=True, nogil=True, inline='always')
def _leave_out(i, base, weights):
    """Particle ``i`` splats and gathers nothing: base 0, weights 0 (``inside`` is False)."""
    for a in range(3):
        base[i, a] = 0
        for c in range(3):
            weights[i, a, c] = 0.0


@njit(cache=True, nogil=True)
def box_of_chunks(chunk_lo, chunk_hi, dims, first, size):
    """The box of cells the located stencils touch (``first``, ``size``) from ``locate``'s chunks.

    A stencil covers its base cell and the 2 after it; inside the lattice by ``locate``'s
    test. No particle inside: a box of 3 cells a side at the lattice's corner.
    """
    for a in range(3):
        lo = dims[a]
        hi = np.int64(-1)
        for c in range(chunk_lo.shape[0]):
            lo = min(lo, chunk_lo[c, a])
            hi = max(hi, chunk_hi[c, a])
        if hi < lo:
            lo = np.int64(0)
            hi = np.int64(0)
        first[a] = lo
        size[a] = min(dims[a], hi + 3) - lo


@njit(cache=True, nogil=True)
def leave_out_unheld(n, base, weights, inside, first, size):
    """Leave out the stencils a clipped box (``VolumeGrid._clip_box``) does not hold.

    ``inside`` False, weights 0. Rare: only when the hair spreads past ``MAX_CELLS``.
    """
    for i in range(n):
        if not inside[i]:
            continue
        held = True
        for a in range(3):
            held = held and first[a] <= base[i, a] <= first[a] + size[a] - 3
        if not held:
            inside[i] = False
            _leave_out(i, base, weights)


@njit(cache=True, nogil=True, parallel=True)
def into_box(n, base, inside, first):
    """Bases of the inside particles counted from the box's first cell ``first``."""
    f0, f1, f2 = first[0], first[1], first[2]
    for chunk in prange(CHUNKS):
        k0, k1 = chunk_range(chunk, n, CHUNKS)
        for i in range(k0, k1):
            if inside[i]:
                base[i, 0] -= f0
                base[i, 1] -= f1
                base[i, 2] -= f2


@njit(cache=True, nogil=True, inline='always', fastmath=FASTMATH)
def _splat_particle(values, base, weights, i, ny, nz, two, field):
    """Particle ``i``'s row of ``values`` into the 27 cells of its stencil."""
    channels = 2 if two else 1
    w = weights[i]
    v = values[i, 0]
    u = values[i, 1] if two else 0.0
    v0, v1, v2 = w[2, 0] * v, w[2, 1] * v, w[2, 2] * v
    u0, u1, u2 = w[2, 0] * u, w[2, 1] * u, w[2, 2] * u
    corner = (base[i, 0] * ny + base[i, 1]) * nz + base[i, 2]
    for a in range(3):
        wa = w[0, a]
        for b in range(3):
            wab = wa * w[1, b]
            row = (corner + (a * ny + b) * nz) * channels
            field[row] += wab * v0
            field[row + channels] += wab * v1
            field[row + 2 * channels] += wab * v2
            if two:
                field[row + 1] += wab * u0
                field[row + 1 + channels] += wab * u1
                field[row + 1 + 2 * channels] += wab * u2


@njit(cache=True, nogil=True, parallel=True, fastmath=FASTMATH)
def splat(values, base, weights, n, inside, dims, scratch, field):
    """Each inside particle's row of ``values`` (N, 1 or 2) into ``field`` (nx * ny * nz * C).

    The particles in index order are cut into ``1 + scratch.size // field.size`` runs: run 0
    adds into ``field``, run ``p`` into the ``p``-th ``field.size`` values of ``scratch``, each
    zeroed first by the thread that fills it; then ``field`` gets the copies added in run
    order. In index order a run reads its particles' rows in sequence and writes the cells of
    consecutive particles of a strand next to each other. Particles sorted by x column and
    added in two phases over slabs of columns need no copies but read their rows out of
    order, which misses the caches on large grooms (docs/physics.md).
    """
    ny, nz = dims[1], dims[2]
    two = values.shape[1] == 2
    size = field.size
    parts = 1 + scratch.size // size if size > 0 else 1
    for p in prange(parts):
        copy = field if p == 0 else scratch[(p - 1) * size:p * size]
        copy[:] = 0.0
        k0, k1 = chunk_range(p, n, parts)
        for i in range(k0, k1):
            if inside[i]:
                _splat_particle(values, base, weights, i, ny, nz, two, copy)
    if parts > 1:
        for chunk in prange(CHUNKS):
            c0, c1 = chunk_range(chunk, size, CHUNKS)
            for c in range(c0, c1):
                total = field[c]
                for p in range(parts - 1):
                    total += scratch[p * size + c]
                field[c] = total


@njit(cache=True, nogil=True, inline='always')
def spline_slopes(weights, i, a):
    """Slopes (per unit cell) of particle ``i``'s weights on axis ``a``.

    For the quadratic B-spline ``w = (0.5 (0.5 - f)^2, 0.75 - f^2, 0.5 (0.5 + f)^2)``, ``f =
    w_2 - w_0``.
    """
    f = weights[i, a, 2] - weights[i, a, 0]
    return f - 0.5, -2.0 * f, 0.5 + f


@njit(cache=True, nogil=True, inline='always')
def axis_overlap(w0, w1, w2, b, base, padded, j, a):
    """On axis ``a``: ``sum_c w_c(x_i) w_c(x_j)``, given i's weights ``w`` and base ``b``.

    Branch-free: ``padded[j, a]`` holds ``j``'s weights at 3..5 between zeros, and the cell
    offset is clamped to +-3, where the stencils no longer meet. The caller holds i's
    weights in locals: read from the arrays, they were reloaded for every ``j`` (the stores
    of the pair loop may alias them), which slowed the density's gather.
    """
    o = np.uint64(3 - min(3, max(-3, base[j, a] - b)))
    return (w0 * padded[j, a, o] + w1 * padded[j, a, o + np.uint64(1)]
            + w2 * padded[j, a, o + np.uint64(2)])


@njit(cache=True, nogil=True, inline='always')
def axis_overlap_pair(base, weights, padded, i, j, a):
    """``axis_overlap`` and the slopes of ``(i, j)`` and ``(j, i)``: ``(value, slope_i, slope_j)``.

    The value is symmetric; ``slope_j`` sums ``j``'s slopes against ``i``'s weights, read from
    ``padded[i]`` at the opposite offset. One call serves both particles of a pair.
    """
    d = min(3, max(-3, base[j, a] - base[i, a]))
    o = np.uint64(3 - d)
    p0 = padded[j, a, o]
    p1 = padded[j, a, o + np.uint64(1)]
    p2 = padded[j, a, o + np.uint64(2)]
    r = np.uint64(3 + d)
    q0 = padded[i, a, r]
    q1 = padded[i, a, r + np.uint64(1)]
    q2 = padded[i, a, r + np.uint64(2)]
    d0, d1, d2 = spline_slopes(weights, i, a)
    e0, e1, e2 = spline_slopes(weights, j, a)
    return (weights[i, a, 0] * p0 + weights[i, a, 1] * p1 + weights[i, a, 2] * p2,
            d0 * p0 + d1 * p1 + d2 * p2, e0 * q0 + e1 * q1 + e2 * q2)


@njit(cache=True, nogil=True, parallel=True)
def gather(x, mass, strand_offset, strand_count, base, weights, padded, inside, field, dims,
           scale, h, own_window, grid_window, density, density_other):
    """Per particle: the gathered field less its own strand's share, plus eq. 3 of the strand.

    One strand per iteration, so the pairs of a strand (each evaluated once, added to both)
    stay in memory that iteration owns: ``density`` collects the strand's eq. 3 and
    ``density_other`` its share of the field before the last loop turns them into the fields.
    Pairs whose stencils do not meet (bases over 2 cells apart on an axis) are skipped: most of
    the window's far end on a straight strand.
    """
    inv_h2 = 1.0 / (h * h)
    ny, nz = dims[1], dims[2]
    for s in prange(strand_offset.size):
        first = strand_offset[s]
        end = first + strand_count[s]
        for i in range(first, end):
            density[i] = 0.0
            density_other[i] = 0.0
        for i in range(first, end):
            # K(x_i, x_j) = prod over the axes of axis_overlap; K(x_i, x_i) = prod sum w^2.
            bx, by, bz = base[i, 0], base[i, 1], base[i, 2]
            x0, x1, x2 = weights[i, 0, 0], weights[i, 0, 1], weights[i, 0, 2]
            y0, y1, y2 = weights[i, 1, 0], weights[i, 1, 1], weights[i, 1, 2]
            z0, z1, z2 = weights[i, 2, 0], weights[i, 2, 1], weights[i, 2, 2]
            m_i = mass[i]
            own = m_i * ((x0 * x0 + x1 * x1 + x2 * x2) * (y0 * y0 + y1 * y1 + y2 * y2)
                         * (z0 * z0 + z1 * z1 + z2 * z2))
            for j in range(np.uint64(i + 1), np.uint64(min(end, i + grid_window + 1))):
                if (abs(base[j, 0] - bx) > 2 or abs(base[j, 1] - by) > 2
                        or abs(base[j, 2] - bz) > 2):
                    continue                         # the stencils do not meet
                k = (axis_overlap(x0, x1, x2, bx, base, padded, j, 0)
                     * axis_overlap(y0, y1, y2, by, base, padded, j, 1)
                     * axis_overlap(z0, z1, z2, bz, base, padded, j, 2))
                own += mass[j] * k
                density_other[j] += m_i * k
            density_other[i] += own
            rho = mass[i]                            # W(0) = 1
            for j in range(np.uint64(i + 1), np.uint64(min(end, i + own_window + 1))):
                dx = x[j, 0] - x[i, 0]
                dy = x[j, 1] - x[i, 1]
                dz = x[j, 2] - x[i, 2]
                f = 1.0 - (dx * dx + dy * dy + dz * dz) * inv_h2
                w = f if f > 0.0 else 0.0            # NaN distance: 0
                rho += mass[j] * w
                density[j] += mass[i] * w
            density[i] += rho
        for i in range(first, end):
            g = 0.0
            if inside[i]:
                w = weights[i]
                corner = (base[i, 0] * ny + base[i, 1]) * nz + base[i, 2]
                for a in range(3):
                    for b in range(3):
                        row = corner + (a * ny + b) * nz
                        g += w[0, a] * w[1, b] * (w[2, 0] * field[row] + w[2, 1]
                                                  * field[row + 1] + w[2, 2] * field[row + 2])
            other = scale * (g - density_other[i])
            if not other > 0.0:                      # rounding below 0; outside the box
                other = 0.0
            density_other[i] = other
            density[i] += other


class VolumeGrid:
    """A dense head-frame lattice and each particle's stencil; ``build`` locates, ``splat`` fills.

    The lattice covers the box the hair can reach (cells of ``cell_factor * h``); each
    ``build`` works in the sub-box of cells the particles occupy, so a step zeroes, fills and
    touches only the memory of the hair's current extent, and memory is held for that box
    alone (at most ``MAX_CELLS`` values: beyond, the box is clipped, ``clipped_builds``).
    ``channels`` values per cell. Stands where ``DensityPass`` has its spatial hash: the
    simulator builds it as the neighbour stage.
    """

    def __init__(self, state, cell_factor=CELL_FACTOR, channels=1):
        n = state.n
        self.cell_factor = float(cell_factor)
        self.channels = int(channels)
        if self.channels not in (1, 2):
            raise ValueError(f'a volume grid holds 1 or 2 channels, not {channels}')
        self.base = np.zeros((n, 3), dtype=np.int64)
        # Each axis's 3 weights between zeros, for the overlap of two stencils
        # (``axis_overlap``); ``weights`` is a view of entries 3..5, so ``locate`` writes them
        # once (a separate array meant writing them twice on every build).
        self.padded = np.zeros((n, 3, 9))
        self.weights = self.padded[:, :, 3:6]
        self.inside = np.zeros(n, dtype=np.bool_)
        self.splat_parts = SPLAT_PARTS
        self.rot = np.eye(3)
        self.trans = np.zeros(3)
        self.box_first = np.zeros(3, dtype=np.int64)
        self.box_dims = np.ones(3, dtype=np.int64)
        self._chunk_lo = np.zeros((CHUNKS, 3), dtype=np.int64)
        self._chunk_hi = np.zeros((CHUNKS, 3), dtype=np.int64)
        roots = state.rest_local[state.strand_offset]
        self.reach = float(max(state.rest_length[o + 1:o + c].sum()
                               for o, c in zip(state.strand_offset, state.strand_count)))
        self.lo = roots.min(axis=0) - self.reach
        self.hi = roots.max(axis=0) + self.reach
        segments = state.rest_length[state.rest_length > 0]
        self._shortest = float(segments.min()) if segments.size else 1.0
        self._longest_strand = int(state.strand_count.max())
        self.stencil_window = 0
        self.cell_size = 0.0
        self.clipped_builds = 0       # builds whose occupied box exceeded MAX_CELLS values
        self.x = None
        self.n = 0

    def set_cell_size(self, h):
        """Cells of ``cell_factor * h`` over the reachable box (a lattice of indices only).

        Memory is held for the box the hair occupies, not the reachable one (``_reserve``).
        """
        cell = self.cell_factor * float(h)
        extent = self.hi - self.lo + 2 * MARGIN_CELLS * cell
        centre = 0.5 * (self.lo + self.hi)
        self.dims = np.ceil(extent / cell).astype(np.int64)
        self.origin = centre - 0.5 * self.dims * cell
        self.cell_size = cell
        self.inv_cell = 1.0 / cell
        # Particles of one strand whose stencils can meet: K's support is 3 sqrt(3) cells.
        self.stencil_window = self.strand_window(3.0 * math.sqrt(3.0) * cell)
        self._buffer = np.zeros(0)
        self._scratch = np.zeros(0)
        self._set_box(np.zeros(3, dtype=np.int64), np.ones(3, dtype=np.int64))

    def _reserve(self, dims):
        """Room for a box of ``dims`` cells; grows (allocates) only past the largest so far."""
        cells = int(np.prod(dims))
        if cells * self.channels > self._buffer.size:
            room = min(max(cells + cells // 4, 1024), MAX_CELLS // self.channels)
            self._buffer = np.zeros(room * self.channels)
            self._scratch = np.zeros((self.splat_parts - 1) * room * self.channels)

    def _clip_box(self):
        """Shrink the occupied box about its centre to ``MAX_CELLS`` values (rare).

        Hair spread over more than that (far-flung particles, a very long groom blown out)
        keeps the cells nearest the middle of its extent; particles beyond them get no
        volume terms (``inside`` False). Counted in ``clipped_builds``.
        """
        first = self.box_first.astype(np.float64)
        size = self.box_dims.astype(np.float64)
        while np.prod(np.floor(size)) * self.channels > MAX_CELLS:
            axis = int(np.argmax(size))
            first[axis] += 0.05 * size[axis]
            size[axis] *= 0.9
        self.box_first[:] = np.floor(first)
        self.box_dims[:] = np.floor(size)
        self.clipped_builds += 1

    def strand_window(self, length):
        """Particles along a strand within ``length`` of one another, at most (rest shape)."""
        return min(self._longest_strand, math.ceil(length / self._shortest))

    def _set_box(self, first, dims):
        self.box_first[:] = first
        self.box_dims[:] = dims
        size = int(np.prod(self.box_dims)) * self.channels
        self.field = self._buffer[:size]
        self.scratch = self._scratch[:(self.splat_parts - 1) * size]

    def set_frame(self, rot, trans):
        """Head pose (rotation head -> world, position): the grid moves with it."""
        self.rot[:] = rot
        self.trans[:] = trans

    def build(self, x, n=None):
        """Stencils of the first ``n`` rows of ``x`` in the box they occupy, counted from it.

        Allocates only when the hair occupies a larger box than ever before (``_reserve``).
        """
        n = x.shape[0] if n is None else int(n)
        locate(x, n, self.rot, self.trans, self.origin, self.inv_cell, self.dims, self.base,
               self.weights, self.inside, self._chunk_lo, self._chunk_hi)
        box_of_chunks(self._chunk_lo, self._chunk_hi, self.dims, self.box_first,
                      self.box_dims)
        if int(np.prod(self.box_dims)) * self.channels > MAX_CELLS:
            self._clip_box()
            leave_out_unheld(n, self.base, self.weights, self.inside,
                             self.box_first, self.box_dims)
        self._reserve(self.box_dims)
        self._set_box(self.box_first, self.box_dims)
        into_box(n, self.base, self.inside, self.box_first)
        self.x = x
        self.n = n

    def splat(self, values):
        """Rows of ``values`` (N, channels) of the built particles into ``field``."""
        splat(values, self.base, self.weights, self.n, self.inside, self.box_dims,
              self.scratch, self.field)


class VolumePass(DensityPass):
    """Eq. 3 with the other-strand part from ``VolumeGrid``; the same fields as ``DensityPass``.

    ``rho_cohesion`` divides by the rest-shape sum of this same estimate, so it is ``m`` at
    rest as with the pair pass.
    """

    method = 'volume'   # interactions

    def __init__(self, state, h, reference='rest', cell_factor=CELL_FACTOR):
        self.state = state
        self.reference = check_reference(reference)
        self.grid = VolumeGrid(state, cell_factor)
        self.rho_cohesion = state.rho_cohesion   # the state's (read by the next step's eq. 1)
        self.kernel_sum = np.zeros(state.n)
        self.mass_column = np.zeros((state.n, 1))   # the splat's one channel
        self.set_support(state, h)

    def set_support(self, state, h):
        """Support ``h``: the scale and windows, then the grid and rest-shape normalisation."""
        cell = self.grid.cell_factor * float(h)
        self.scale = 8.0 * math.pi / 15.0 * float(h) ** 3 / cell ** 3
        self.own_window = self.grid.strand_window(float(h))
        rot, trans = self.grid.rot.copy(), self.grid.trans.copy()
        self.grid.set_frame(np.eye(3), np.zeros(3))          # the rest shape is head frame
        super().set_support(state, h)
        self.grid.set_frame(rot, trans)

    def _evaluate(self, n, mass, strand, grid, density, density_other):
        st = self.state
        self.mass_column[:n, 0] = mass[:n]
        grid.splat(self.mass_column)
        gather(grid.x, mass, st.strand_offset, st.strand_count, grid.base, grid.weights,
               grid.padded, grid.inside, grid.field, grid.box_dims, self.scale, self.h,
               self.own_window, grid.stencil_window, density, density_other)

    def run(self, state, grid=None):
        """Locate ``state.x`` in the grid (unless ``grid`` is built on it) and evaluate."""
        grid = self.grid if grid is None else grid
        if grid is not self.grid or grid.x is not state.x:
            self.grid.build(state.x, state.n)
        self._evaluate(state.n, state.mass, state.strand, self.grid, state.density,
                       state.density_other)
        np.divide(state.density, self.kernel_sum, out=self.rho_cohesion)


def relative_error(estimate, exact, floor=0.01):
    """``|estimate / exact - 1|`` where ``exact`` exceeds ``floor`` x its median."""
    keep = exact > floor * np.median(exact[exact > 0]) if np.any(exact > 0) else exact > 0
    return np.abs(estimate[keep] / exact[keep] - 1.0)


def refinement_agreement(exact, estimate, strand_offset, strand_count):
    """Share of consecutive guides where ``rho_i < rho_{i+1}`` is decided alike."""
    nxt = np.ones(exact.size, dtype=bool)
    nxt[strand_offset + strand_count - 1] = False            # the last has no next
    i = np.nonzero(nxt)[0]
    return float(np.mean((exact[i] < exact[i + 1]) == (estimate[i] < estimate[i + 1])))


def compare(density, other, density_est, other_est, strand_offset, strand_count):
    """Median and p95 relative errors of both fields and the refinement agreement."""
    e_rho = relative_error(density_est, density)
    e_other = relative_error(other_est, other)
    return {'density_median': float(np.median(e_rho)),
            'density_p95': float(np.percentile(e_rho, 95)),
            'other_median': float(np.median(e_other)),
            'other_p95': float(np.percentile(e_other, 95)),
            'refine_alike': refinement_agreement(other, other_est, strand_offset,
                                                 strand_count)}
