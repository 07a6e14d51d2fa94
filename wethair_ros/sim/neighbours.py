"""Spatial hash grid: the paper's "hash table" that gathers only nearby particles (II.1).

Space is cut into columns of side ``cell_size`` in x and y, and each column into slabs of
height ``cell_size / slabs`` in z. The integer coordinates ``(cx, cy, cz)`` of a cell are
hashed into a table of fixed size ``T`` (the next power of two >= 2 * capacity) as
``(cx * P1 + cy * P2 + cz) & (T - 1)`` with two large primes, so memory stays bounded however
far particles spread (a stray particle 1e6 m away is one more occupied bucket). The z
coordinate enters with factor 1, so the slabs of one column fill consecutive buckets.

``build`` is a counting sort of the particles by bucket: ``entries[cell_start[b]:cell_start[b
+ 1]]`` are the particles of bucket ``b``, contiguous, and ``sx, sy, sz`` hold their
coordinates in that order. Because consecutive buckets are consecutive in ``entries``, the
``2 * slabs + 1`` slabs of a column that a query needs are ONE contiguous run, and a query
within ``cell_size`` is at most 9 runs (``slabs = 1`` gives the classic 27 cells;
``point_runs`` with a radius of at most half the cell needs only 2 x 2 columns). Long runs
over sorted coordinates vectorise; loop over ``np.uint64`` indices, since with signed ones
numba's negative-index wrap-around keeps LLVM from vectorising.

Two cells can share a bucket (a hash collision): the distance test of the caller drops the
foreign cell's particles. Runs of one query must not share buckets, or a neighbour would be
found twice. The columns of a query are at most 2 apart in x and in y, so the offsets between
their buckets, ``(dx * P1 + dy * P2) mod T``, do not depend on where the query is: for tables
of ``DISJOINT_TABLE`` buckets and more they are all at least ``MAX_DISJOINT_RUN`` apart, and
runs that long or shorter never overlap (checked at import). Only smaller tables (a few hundred
particles) merge the runs of each query (sorted, overlaps joined), which was most of a
query's cost.

Kernels elsewhere iterate neighbours like this (``k`` runs over the sorted order, so runs of
consecutive particles share a cell and reuse the gathered runs, see ``sorted_cell_runs``)::

    m, last = sorted_cell_runs(k, k0, sx, sy, sz, inv_cell, inv_slab, slabs, cell_start,
                               mask, lo, hi, m, last)            # or point_runs(...)
    for t in range(m):
        for kk in range(np.uint64(lo[t]), np.uint64(hi[t])):
            j = entries[kk]   # candidate at (sx[kk], sy[kk], sz[kk]); test the distance

A pass that evaluates each pair once queries the half shell instead (``sorted_forward_runs``,
runs from ``pair_run_start``): 5 runs instead of 9.
"""

import math

import numba
import numpy as np
from numba import njit, prange

# Large primes for x and y (Teschner et al. 2003); summed, not XOR-ed: XOR of small multiples
# collides often (859 cells of a scalp at 32 mm shared 138 buckets of 65536), the sum keeps
# nearby columns apart (adjacent columns land thousands of buckets apart).
PRIME_X = 73856093
PRIME_Y = 19349663
# Cell coordinates beyond this (and NaN) are clamped: float -> int must stay defined.
CELL_LIMIT = 1e15
# Parallel kernels split the sorted particles into this many contiguous chunks; each chunk
# owns one row of run scratch and caches the runs of its current cell.
CHUNKS = 64
PAIRS_PER_PARTICLE = 32   # contact list capacity (pairs per particle, at least 256 a chunk)
MAX_RUNS = 18          # 9 columns, each split in two where its run wraps around the table
# Kernels that visit each pair once add to both particles, into one accumulator row per
# slice; slice c takes chunks c, c + SLICES, ... (interleaved, for balance). One a thread.
SLICES = max(1, min(CHUNKS, numba.config.NUMBA_NUM_THREADS))
# Fast-math without 'nnan'/'ninf': sums may be reassociated (vectorised), but a NaN distance
# still compares false, so a NaN particle cannot poison its neighbours.
FASTMATH = {'reassoc', 'contract', 'arcp', 'nsz'}


MAX_DISJOINT_RUN = 9   # buckets per column run (2 * slabs + 1 for slabs <= 4)


def smallest_disjoint_table(max_run=MAX_DISJOINT_RUN, max_bits=48):
    """Smallest table size from which no two columns of a query share a bucket.

    For every power of two ``T`` from there up to ``2 ** max_bits``, the bucket offset of any
    two columns at most 2 apart in x and y is at least ``max_run`` away from 0 modulo ``T``.
    """
    smallest = 1 << max_bits
    for bits in range(max_bits, 0, -1):
        table = 1 << bits
        offsets = [(dx * PRIME_X + dy * PRIME_Y) % table for dx in range(-2, 3)
                   for dy in range(-2, 3) if (dx, dy) != (0, 0)]
        if min(min(o, table - o) for o in offsets) < max_run:
            break
        smallest = table
    return smallest


DISJOINT_TABLE = smallest_disjoint_table()   # 1024 with the primes above


def next_power_of_two(n):
    """Smallest power of two >= ``n`` (and >= 1)."""
    return 1 << max(0, int(n) - 1).bit_length()


@njit(cache=True, nogil=True)
def cell_coord(v, inv_size):
    """Integer cell coordinate of the scalar coordinate ``v``.

    Far or infinite values are clamped to +-CELL_LIMIT (NaN to +CELL_LIMIT) instead of
    overflowing.
    """
    c = np.floor(v * inv_size)
    if c >= -CELL_LIMIT:
        return np.int64(min(c, CELL_LIMIT))
    if c < -CELL_LIMIT:
        return np.int64(-CELL_LIMIT)
    return np.int64(CELL_LIMIT)


@njit(cache=True, nogil=True)
def grid_cell(x, y, z, inv_cell, inv_slab):
    """Cell ``(cx, cy, cz)`` of a point: column in x, y, slab in z."""
    return cell_coord(x, inv_cell), cell_coord(y, inv_cell), cell_coord(z, inv_slab)


@njit(cache=True, nogil=True)
def hash_cell(cx, cy, cz, mask):
    """Bucket of cell ``(cx, cy, cz)``; int64 products wrap, the mask keeps the low bits."""
    return (cx * PRIME_X + cy * PRIME_Y + cz) & mask


@njit(cache=True, nogil=True, inline='always')
def _add_run(b0, length, cell_start, mask, lo, hi, m):
    """Append the entries of buckets ``b0 .. b0 + length - 1`` (mod T) as runs.

    Empty runs are dropped branch-free: whether a column is empty is unpredictable, and
    mispredicted branches made this many times slower.
    """
    table = mask + 1
    if length >= table:                       # the whole table (tiny tables only)
        lo[m] = 0
        hi[m] = cell_start[table]
        return m + 1
    end = b0 + length
    if end <= table:
        lo[m] = cell_start[b0]
        hi[m] = cell_start[end]
        return m + (hi[m] > lo[m])
    lo[m] = cell_start[b0]                    # wraps around the end of the table
    hi[m] = cell_start[table]
    m += hi[m] > lo[m]
    lo[m] = 0
    hi[m] = cell_start[end - table]
    return m + (hi[m] > 0)


@njit(cache=True, nogil=True, inline='always')
def _merge_runs(lo, hi, m):
    """Make runs disjoint, so that no bucket is visited twice; return their number.

    With no overlap (the rule) the runs stay as they are; else they are sorted by start and
    overlapping ones are joined.
    """
    overlap = False
    for a in range(m):
        for b in range(a + 1, m):
            overlap |= (lo[a] < hi[b]) & (lo[b] < hi[a])
    if not overlap:
        return m
    for a in range(1, m):                     # insertion sort by start (m <= MAX_RUNS)
        start, stop = lo[a], hi[a]
        b = a - 1
        while b >= 0 and lo[b] > start:
            lo[b + 1] = lo[b]
            hi[b + 1] = hi[b]
            b -= 1
        lo[b + 1] = start
        hi[b + 1] = stop
    out = 0
    for a in range(m):
        if out > 0 and lo[a] < hi[out - 1]:
            if hi[a] > hi[out - 1]:
                hi[out - 1] = hi[a]
        else:
            lo[out] = lo[a]
            hi[out] = hi[a]
            out += 1
    return out


@njit(cache=True, nogil=True, inline='always')
def box_runs(x0, x1, y0, y1, z0, z1, cell_start, mask, lo, hi):
    """Entry runs ``[lo[t], hi[t])`` holding every particle of a box of cells; return how many.

    The box is columns ``x0..x1`` x ``y0..y1`` (at most 3 x 3) and slabs ``z0..z1``: one run
    per column (two where it wraps around the table), disjoint.
    """
    m = 0
    for cx in range(x0, x1 + 1):
        for cy in range(y0, y1 + 1):
            m = _add_run(hash_cell(cx, cy, z0, mask), z1 - z0 + 1, cell_start, mask, lo, hi,
                         m)
    if mask >= DISJOINT_TABLE - 1 and z1 - z0 < MAX_DISJOINT_RUN:
        return m                              # disjoint by construction (module docstring)
    return _merge_runs(lo, hi, m)


@njit(cache=True, nogil=True, inline='always')
def cell_runs(cx, cy, cz, slabs, cell_start, mask, lo, hi):
    """Runs holding every particle within ``cell_size`` of any point of cell ``(cx, cy, cz)``.

    The 3 x 3 columns around it, slabs ``cz - slabs .. cz + slabs`` (27 cubes for ``slabs =
    1``). Depends on the cell only: compute once per run of particles in the same cell.
    """
    return box_runs(cx - 1, cx + 1, cy - 1, cy + 1, cz - slabs, cz + slabs, cell_start, mask,
                    lo, hi)


@njit(cache=True, nogil=True, inline='always')
def point_runs(x, y, z, radius, inv_cell, inv_slab, cell_start, mask, lo, hi):
    """Runs holding every particle within ``radius`` (<= cell size) of the point.

    The cells the box ``[p - radius, p + radius]`` touches: 2 x 2 columns when ``radius`` is
    at most half the cell.
    """
    return box_runs(cell_coord(x - radius, inv_cell), cell_coord(x + radius, inv_cell),
                    cell_coord(y - radius, inv_cell), cell_coord(y + radius, inv_cell),
                    cell_coord(z - radius, inv_slab), cell_coord(z + radius, inv_slab),
                    cell_start, mask, lo, hi)


@njit(cache=True, nogil=True, inline='always')
def sorted_cell_runs(k, k0, sx, sy, sz, inv_cell, inv_slab, slabs, cell_start, mask, lo, hi,
                     runs, last):
    """``cell_runs`` for sorted particle ``k``; returns ``(runs, cell)``.

    In the sorted order consecutive particles share a cell, so the runs in ``lo, hi`` of the
    previous particle (``runs`` of them, for cell ``last``) are kept unless ``k`` is the first
    of its chunk (``k0``) or in another cell.
    """
    cell = grid_cell(sx[k], sy[k], sz[k], inv_cell, inv_slab)
    if k == k0 or cell != last:
        runs = cell_runs(cell[0], cell[1], cell[2], slabs, cell_start, mask, lo, hi)
    return runs, cell


# The columns of a half shell besides the own one (``forward_cell_runs``).
FORWARD_COLUMNS = ((1, -1), (1, 0), (1, 1), (0, 1))


@njit(cache=True, nogil=True, inline='always')
def forward_cell_runs(cx, cy, cz, slabs, cell_start, mask, lo, hi):
    """Runs of the half shell of cell ``(cx, cy, cz)``: each neighbour pair from one side only.

    The own column from the own slab up and the four columns ``FORWARD_COLUMNS`` whole (13 of
    the 26 neighbour cells, the own cell first): for a pass that evaluates every pair once,
    the same pairs as ``cell_runs`` with ``max(lo, k + 1)`` in 5 runs instead of 9 (a run
    holds one or two particles at a contact list's reach; their setup and mispredicted loop
    exits cost more than the distance tests). Run 0 starts with the own cell: visit it from
    ``k + 1`` (``pair_run_start``). No bucket is visited twice only for tables of
    ``DISJOINT_TABLE`` and more; smaller ones give the whole ``cell_runs`` (returns the
    number of runs, negative for those: then every run starts after ``k``).
    """
    if mask < DISJOINT_TABLE - 1 or 2 * slabs + 1 > MAX_DISJOINT_RUN:
        return -cell_runs(cx, cy, cz, slabs, cell_start, mask, lo, hi)
    m = _add_run(hash_cell(cx, cy, cz, mask), slabs + 1, cell_start, mask, lo, hi, 0)
    for dx, dy in FORWARD_COLUMNS:
        m = _add_run(hash_cell(cx + dx, cy + dy, cz - slabs, mask), 2 * slabs + 1, cell_start,
                     mask, lo, hi, m)
    return m


@njit(cache=True, nogil=True, inline='always')
def sorted_forward_runs(k, k0, sx, sy, sz, inv_cell, inv_slab, slabs, cell_start, mask, lo, hi,
                        runs, last):
    """``forward_cell_runs`` of sorted particle ``k``, kept along a cell (``sorted_cell_runs``)."""
    cell = grid_cell(sx[k], sy[k], sz[k], inv_cell, inv_slab)
    if k == k0 or cell != last:
        runs = forward_cell_runs(cell[0], cell[1], cell[2], slabs, cell_start, mask, lo, hi)
    return runs, cell


@njit(cache=True, nogil=True, inline='always')
def pair_run_start(lo_t, hi_t, k, runs):
    """First sorted index of run ``[lo_t, hi_t)`` to pair with ``k`` (``forward_cell_runs``).

    After ``k`` in the run that holds it (its own cell), the whole run otherwise; with the
    whole ``cell_runs`` (``runs < 0``) after ``k`` in every run.
    """
    if runs < 0 or lo_t <= k < hi_t:
        return max(lo_t, k + 1)
    return lo_t


@njit(cache=True, nogil=True)
def chunk_range(c, n, chunks):
    """Sorted indices ``[k0, k1)`` of chunk ``c`` of ``chunks``."""
    return c * n // chunks, (c + 1) * n // chunks


@njit(cache=True, nogil=True, parallel=True)
def sum_slices(n, entries, acc, out, add):
    """``out[entries[k]] = add[k] + sum_c acc[c, k]``: per-slice sums back in id order."""
    for k in prange(n):
        total = add[k]
        for c in range(acc.shape[0]):
            total += acc[c, k]
        out[entries[k]] = total


@njit(cache=True, nogil=True)
def _build(x, n, inv_cell, inv_slab, mask, cell_start, entries, bucket, sx, sy, sz):
    cell_start[:] = 0
    for i in range(n):
        cx, cy, cz = grid_cell(x[i, 0], x[i, 1], x[i, 2], inv_cell, inv_slab)
        b = hash_cell(cx, cy, cz, mask)
        bucket[i] = b
        cell_start[b] += 1
    total = 0
    for b in range(mask + 1):            # cell_start[b] = end of bucket b
        total += cell_start[b]
        cell_start[b] = total
    cell_start[mask + 1] = total
    for i in range(n - 1, -1, -1):       # backwards, so each bucket lists its particles
        b = bucket[i]                    # in increasing index (strand) order
        cell_start[b] -= 1
        entries[cell_start[b]] = i
    for k in range(n):
        i = entries[k]
        sx[k] = x[i, 0]
        sy[k] = x[i, 1]
        sz[k] = x[i, 2]


@njit(cache=True, nogil=True)
def gather_sorted(entries, n, values, out):
    """``out[k] = values[entries[k]]``: a per-particle field in the grid's sorted order."""
    for k in range(n):
        out[k] = values[entries[k]]


@njit(cache=True, nogil=True, parallel=True)
def _neighbour_counts(n, cell_start, entries, sx, sy, sz, inv_cell, inv_slab, slabs, mask,
                      radius, lo_runs, hi_runs, start, others):
    """Per particle, count the others within ``radius`` (<= cell size) into ``start[i]``.

    When ``others`` is not empty, write their ids to ``others[start[i]:]`` instead.
    ``slabs = 0`` queries with ``point_runs``, else with ``cell_runs``.
    """
    r2max = radius * radius
    chunks = lo_runs.shape[0]
    for c in prange(chunks):
        k0, k1 = chunk_range(c, n, chunks)
        lo = lo_runs[c]
        hi = hi_runs[c]
        for k in range(k0, k1):
            if slabs > 0:
                cx, cy, cz = grid_cell(sx[k], sy[k], sz[k], inv_cell, inv_slab)
                m = cell_runs(cx, cy, cz, slabs, cell_start, mask, lo, hi)
            else:
                m = point_runs(sx[k], sy[k], sz[k], radius, inv_cell, inv_slab, cell_start,
                               mask, lo, hi)
            i = entries[k]
            found = 0
            for t in range(m):
                for kk in range(lo[t], hi[t]):
                    dx = sx[kk] - sx[k]
                    dy = sy[kk] - sy[k]
                    dz = sz[kk] - sz[k]
                    if kk != k and dx * dx + dy * dy + dz * dz <= r2max:
                        if others.size > 0:
                            others[start[i] + found] = entries[kk]
                        found += 1
            if others.size == 0:
                start[i] = found


class SpatialHash:
    """Fixed-size hash grid over at most ``capacity`` particles; rebuilt every step.

    Finds all neighbours within ``cell_size``. ``slabs`` (>= 1) cuts each column into that
    many slabs in z so a query scans ``(2 slabs + 1) / slabs`` cells of height instead of 3
    (4 slabs: 25 % fewer candidates than 27 cubes).
    """

    def __init__(self, capacity, cell_size, slabs=1):
        self.capacity = int(capacity)
        self.table_size = next_power_of_two(max(2 * self.capacity, 2))
        self.mask = self.table_size - 1
        self.slabs = int(slabs)
        if self.slabs < 1:
            raise ValueError('slabs must be >= 1')
        self.set_cell_size(cell_size)
        self.cell_start = np.zeros(self.table_size + 1, dtype=np.int32)
        self.entries = np.zeros(self.capacity, dtype=np.int32)    # particle ids by bucket
        self.bucket = np.zeros(self.capacity, dtype=np.int32)     # bucket of each particle
        self.sx = np.zeros(self.capacity)                         # x[entries, 0]
        self.sy = np.zeros(self.capacity)                         # x[entries, 1]
        self.sz = np.zeros(self.capacity)                         # x[entries, 2]
        self.lo = np.zeros((CHUNKS, MAX_RUNS), dtype=np.int64)    # run scratch per chunk
        self.hi = np.zeros((CHUNKS, MAX_RUNS), dtype=np.int64)
        self.n = 0

    def set_cell_size(self, cell_size):
        """Change the cell size (the largest query radius); takes effect at the next build."""
        if not cell_size > 0.0:
            raise ValueError(f'cell_size must be positive, got {cell_size}')
        self.cell_size = float(cell_size)
        self.inv_cell = 1.0 / self.cell_size
        self.inv_slab = self.slabs / self.cell_size

    def build(self, x, n=None):
        """Sort the first ``n`` rows of ``x`` (N, 3) into the table (no allocation)."""
        n = x.shape[0] if n is None else int(n)
        if n > self.capacity:
            raise ValueError(f'{n} particles exceed the capacity {self.capacity}')
        _build(x, n, self.inv_cell, self.inv_slab, self.mask, self.cell_start, self.entries,
               self.bucket, self.sx, self.sy, self.sz)
        self.n = n

    def _count_args(self, radius, per_point):
        if radius > self.cell_size:
            raise ValueError('radius must not exceed the cell size')
        return (self.n, self.cell_start, self.entries, self.sx, self.sy, self.sz,
                self.inv_cell, self.inv_slab, 0 if per_point else self.slabs, self.mask,
                float(radius), self.lo, self.hi)

    def neighbour_counts(self, radius, per_point=False):
        """Per built particle, the others within ``radius`` (<= cell size): (n,) int64.

        The work of a pair sum at that support is ``sum(counts) / 2`` pair terms. Allocates:
        for tests and tools, not for the step.
        """
        counts = np.zeros(self.n, dtype=np.int64)
        _neighbour_counts(*self._count_args(radius, per_point), counts,
                          np.zeros(0, dtype=np.int64))
        return counts

    def query_pairs(self, radius, per_point=False):
        """All pairs ``(i, j)``, ``i < j``, with ``|x_i - x_j| <= radius`` (<= cell size).

        A sorted (M, 2) array, found with ``cell_runs`` (or ``point_runs``). Allocates: for
        tests and tools, not for the step.
        """
        n = self.n
        args = self._count_args(radius, per_point)
        counts = self.neighbour_counts(radius, per_point)
        start = np.concatenate(([0], np.cumsum(counts)))
        others = np.full(max(start[-1], 1), -1, dtype=np.int64)
        _neighbour_counts(*args, start, others)
        first = np.repeat(np.arange(n), counts)
        pairs = np.column_stack([first, others[:start[-1]]])
        pairs = pairs[pairs[:, 0] < pairs[:, 1]]   # a neighbour found twice stays twice
        return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


@njit(cache=True, nogil=True, parallel=True)
def close_pairs(n, cell_start, entries, sx, sy, sz, inv_cell, inv_slab, slabs, mask, lo_runs,
                hi_runs, s_strand, s_radius, factor, skin, first, second, found):
    """Every pair of particles of different strands closer than ``factor * R_ij + skin``, once.

    The grid's cell size bounds that distance for all pairs; each is found from one side of
    its half shell (``forward_cell_runs``). Chunk ``c`` of the sorted order writes its pairs,
    as positions ``k, kk`` in the grid's sorted order (particle ids are ``entries[k]``), to
    ``first, second[c * per:(c + 1) * per]`` with ``per = first.size // chunks``; ``found[c]``
    is their number, or minus it when they did not fit (``ContactList`` then grows and lists
    again).
    """
    chunks = lo_runs.shape[0]
    per = first.size // chunks
    for c in prange(chunks):
        k0, k1 = chunk_range(c, n, chunks)
        lo = lo_runs[c]
        hi = hi_runs[c]
        base = c * per
        m = 0
        runs = 0
        last = (np.int64(0), np.int64(0), np.int64(0))
        for k in range(k0, k1):
            runs, last = sorted_forward_runs(k, k0, sx, sy, sz, inv_cell, inv_slab, slabs,
                                             cell_start, mask, lo, hi, runs, last)
            xk = sx[k]
            yk = sy[k]
            zk = sz[k]
            reach_k = factor * s_radius[k] + skin
            strand_k = s_strand[k]
            for t in range(abs(runs)):
                for kk in range(pair_run_start(lo[t], hi[t], k, runs), hi[t]):   # once
                    dx = xk - sx[kk]
                    dy = yk - sy[kk]
                    dz = zk - sz[kk]
                    limit = reach_k + factor * s_radius[kk]
                    if (dx * dx + dy * dy + dz * dz < limit * limit
                            and s_strand[kk] != strand_k):
                        if m < per:
                            first[base + m] = k
                            second[base + m] = kk
                        m += 1
        found[c] = m if m <= per else -m


@njit(cache=True, nogil=True, parallel=True)
def _to_head_frame(sx, sy, sz, n, rot, trans, local):
    """``local[k] = rot^T (s[k] - trans)``: sorted positions in the head frame."""
    for k in prange(n):
        for a in range(3):
            local[k, a] = ((sx[k] - trans[0]) * rot[0, a] + (sy[k] - trans[1]) * rot[1, a]
                           + (sz[k] - trans[2]) * rot[2, a])


@njit(cache=True, nogil=True, inline='always')
def carried_with_head(local, k, rot, trans, a):
    """Coordinate ``a`` of head-frame point ``local[k]`` with the head at ``rot, trans``."""
    return (trans[a] + rot[a, 0] * local[k, 0] + rot[a, 1] * local[k, 1]
            + rot[a, 2] * local[k, 2])


@njit(cache=True, nogil=True, parallel=True)
def _head_frame_drift2(x, entries, n, local, rot, trans, chunk_drift2):
    """Per chunk, the largest squared move of ``x[entries[k]]`` from its listed place.

    The listed place is ``local[k]`` carried with the head to ``rot, trans``.
    """
    chunks = chunk_drift2.size
    for c in prange(chunks):
        k0, k1 = chunk_range(c, n, chunks)
        drift2 = 0.0
        for k in range(k0, k1):
            i = entries[k]
            d2 = 0.0
            for a in range(3):
                d2 += (x[i, a] - carried_with_head(local, k, rot, trans, a)) ** 2
            drift2 = max(drift2, d2)
        chunk_drift2[c] = drift2


class ContactList:
    """Pairs of particles of different strands within a distance, from a grid built here.

    ``reach`` bounds every list's distance, ``big_r`` is the largest ``R_ij``. The pairs are
    positions in the grid's sorted order (``grid.entries`` maps them to particle ids; ``grid.sx,
    sy, sz`` hold the coordinates in that order), so that passes over the list read memory
    almost in sequence. It starts with room for ``PAIRS_PER_PARTICLE`` pairs a
    particle and grows when a chunk's pairs do not fit (the step allocates only while the hair
    gathers into denser clumps than ever before).

    Built with the head pose ``frame``, it keeps the listed positions in the head frame, and
    ``drift`` says how far particles have moved from them since: a pair left out was at least
    ``factor R_ij + skin`` apart there, and a rigid motion keeps distances, so while no
    particle has moved more than ``d`` the list holds every pair within ``factor R_ij + skin -
    2 d`` (hair at rest on a moving head keeps its list).
    """

    def __init__(self, n, reach, big_r):
        self.reach = float(reach)
        self.big_r = float(big_r)     # the largest R_ij = r_i + r_j (sizes the cells)
        self.grid = SpatialHash(n, self.reach)   # 27 cells of the reach, shared along a cell
        capacity = max(PAIRS_PER_PARTICLE * n, 256 * CHUNKS)
        self.first = np.zeros(capacity, dtype=np.int32)
        self.second = np.zeros(capacity, dtype=np.int32)
        self.found = np.zeros(CHUNKS, dtype=np.int64)
        self.s_strand = np.zeros(n, dtype=np.int32)
        self.s_radius = np.zeros(n)
        self.listed_local = np.zeros((n, 3))   # sorted listed positions in the head frame
        self.in_frame = False                  # built with a frame (``drift`` can tell)
        self._chunk_drift2 = np.zeros(CHUNKS)
        self.builds = 0               # lists made (for tests and diagnostics)

    def drift(self, x, n, frame):
        """The largest move of ``x`` (N, 3) from the listed positions, in the head frame.

        ``frame = (rot, trans)`` is the head pose of ``x``; infinite for a list built without
        a frame.
        """
        if not self.in_frame:
            return math.inf
        _head_frame_drift2(x, self.grid.entries, n, self.listed_local, frame[0], frame[1],
                           self._chunk_drift2)
        return math.sqrt(self._chunk_drift2.max())

    def build(self, x, state, factor, skin, frame=None):
        """Pairs closer than ``factor * R_ij + skin`` (<= ``reach``); returns their number.

        ``frame``: the head pose ``(rot, trans)`` of ``x``, for ``drift``.
        """
        n = state.n
        g = self.grid
        cell = min(self.reach, factor * self.big_r + skin)
        if cell != g.cell_size:
            g.set_cell_size(cell)     # cells of the reach asked for: fewer candidates
        g.build(x, n)
        self.builds += 1
        self.in_frame = frame is not None
        if self.in_frame:
            _to_head_frame(g.sx, g.sy, g.sz, n, frame[0], frame[1], self.listed_local)
        gather_sorted(g.entries, n, state.strand, self.s_strand)
        gather_sorted(g.entries, n, state.radius, self.s_radius)
        while True:
            close_pairs(n, g.cell_start, g.entries, g.sx, g.sy, g.sz, g.inv_cell, g.inv_slab,
                        g.slabs, g.mask, g.lo, g.hi, self.s_strand, self.s_radius, factor, skin,
                        self.first, self.second, self.found)
            most = -int(self.found.min())
            if most <= 0:
                return int(self.found.sum())
            per = most + most // 4               # a quarter more than the fullest chunk
            self.first = np.zeros(per * CHUNKS, dtype=np.int32)
            self.second = np.zeros(per * CHUNKS, dtype=np.int32)
