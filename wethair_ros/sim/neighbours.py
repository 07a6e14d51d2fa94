"""Spatial hash grid: the paper's "hash table" that gathers only nearby particles (II.1).

Space is cut into cubes of side ``cell_size``; the integer coordinates of a cube are hashed
with three large primes into a table of fixed size ``T`` (the next power of two >= 2 *
capacity), so memory stays bounded however far particles spread (a stray particle 1e6 m away
is one more occupied bucket). ``build`` is a counting sort of the particles by bucket:
``entries[cell_start[b]:cell_start[b + 1]]`` are the particles of bucket ``b``, contiguous,
and ``sx, sy, sz`` hold their coordinates in that order, so a neighbour loop reads memory in
runs and vectorises (loop over ``np.uint64`` indices: with signed ones numba's negative-index
wrap-around keeps LLVM from vectorising, 4x slower).

Two cells can share a bucket (a hash collision). A query visits the buckets of the 27 cells
around a particle, each bucket once even when two of those cells land in the same bucket, and
the caller's distance test drops the particles of the foreign cell. So every neighbour within
``cell_size`` is found exactly once.

Kernels elsewhere iterate neighbours like this (``k`` runs over the sorted order, so
consecutive particles usually share a cell and reuse the bucket list)::

    count = gather_buckets(cx, cy, cz, cell_start, mask, buckets)
    for t in range(count):
        b = buckets[t]
        for kk in range(np.uint64(cell_start[b]), np.uint64(cell_start[b + 1])):
            j = entries[kk]   # candidate at (sx[kk], sy[kk], sz[kk]); test the distance
"""

import numpy as np
from numba import njit, prange

# Hash primes of Teschner et al. 2003 ("Optimized spatial hashing for collision detection"),
# summed rather than XOR-ed: XOR of small multiples collides often (859 cells of a scalp at
# 32 mm gave 138 shared buckets in a table of 65536), the sum keeps nearby cells apart.
PRIME_X = 73856093
PRIME_Y = 19349663
PRIME_Z = 83492791
# Cell coordinates beyond this (and NaN) are clamped: float -> int must stay defined.
CELL_LIMIT = 1e15
# Parallel kernels split the sorted particles into this many contiguous chunks; each chunk
# owns one row of bucket scratch and caches the bucket list of its current cell.
CHUNKS = 64
# Fast-math without 'nnan'/'ninf': sums may be reassociated (vectorised), but a NaN distance
# still compares false, so a NaN particle cannot poison its neighbours.
FASTMATH = {'reassoc', 'contract', 'arcp', 'nsz'}


def next_power_of_two(n):
    """Smallest power of two >= ``n`` (and >= 1)."""
    return 1 << max(0, int(n) - 1).bit_length()


@njit(cache=True)
def cell_coord(v, inv_cell):
    """Integer cell coordinate of the scalar coordinate ``v``; far, infinite or NaN values
    fall into the last cell instead of overflowing."""
    c = np.floor(v * inv_cell)
    if not (c > -CELL_LIMIT and c < CELL_LIMIT):
        c = CELL_LIMIT
    return np.int64(c)


@njit(cache=True)
def hash_cell(cx, cy, cz, mask):
    """Bucket of cell ``(cx, cy, cz)``; int64 products wrap, the mask keeps the low bits."""
    return (cx * PRIME_X + cy * PRIME_Y + cz * PRIME_Z) & mask


@njit(cache=True)
def gather_buckets(cx, cy, cz, cell_start, mask, out):
    """Write the distinct non-empty buckets of the 27 cells around ``(cx, cy, cz)`` into
    ``out`` (length >= 27); return how many."""
    count = 0
    for dx in range(-1, 2):
        for dy in range(-1, 2):
            for dz in range(-1, 2):
                b = hash_cell(cx + dx, cy + dy, cz + dz, mask)
                if cell_start[b] == cell_start[b + 1]:
                    continue
                seen = False
                for t in range(count):   # two of the 27 cells may share a bucket
                    if out[t] == b:
                        seen = True
                        break
                if not seen:
                    out[count] = b
                    count += 1
    return count


@njit(cache=True)
def chunk_range(c, n, chunks):
    """Sorted indices ``[k0, k1)`` of chunk ``c`` of ``chunks``."""
    return c * n // chunks, (c + 1) * n // chunks


@njit(cache=True)
def _build(x, n, inv_cell, mask, cell_start, entries, bucket, sx, sy, sz):
    cell_start[:] = 0
    for i in range(n):
        b = hash_cell(cell_coord(x[i, 0], inv_cell), cell_coord(x[i, 1], inv_cell),
                      cell_coord(x[i, 2], inv_cell), mask)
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


@njit(cache=True)
def sorted_cell(sx, sy, sz, k, inv_cell):
    """Cell coordinates of sorted particle ``k``."""
    return (cell_coord(sx[k], inv_cell), cell_coord(sy[k], inv_cell),
            cell_coord(sz[k], inv_cell))


@njit(cache=True, parallel=True)
def _count_pairs(n, cell_start, entries, sx, sy, sz, inv_cell, mask, radius, scratch, counts):
    """Per particle, the number of others within ``radius`` (<= cell size)."""
    r2max = radius * radius
    chunks = scratch.shape[0]
    for c in prange(chunks):
        k0, k1 = chunk_range(c, n, chunks)
        buckets = scratch[c]
        count = 0
        last = (np.int64(0), np.int64(0), np.int64(0))
        for k in range(k0, k1):
            cell = sorted_cell(sx, sy, sz, k, inv_cell)
            if k == k0 or cell != last:
                count = gather_buckets(cell[0], cell[1], cell[2], cell_start, mask, buckets)
                last = cell
            found = 0
            for t in range(count):
                b = buckets[t]
                for kk in range(cell_start[b], cell_start[b + 1]):
                    dx = sx[kk] - sx[k]
                    dy = sy[kk] - sy[k]
                    dz = sz[kk] - sz[k]
                    if kk != k and dx * dx + dy * dy + dz * dz <= r2max:
                        found += 1
            counts[entries[k]] = found


@njit(cache=True, parallel=True)
def _list_pairs(n, cell_start, entries, sx, sy, sz, inv_cell, mask, radius, scratch, start,
                others):
    """Fill ``others[start[i]:start[i + 1]]`` with the neighbours of ``i``."""
    r2max = radius * radius
    chunks = scratch.shape[0]
    for c in prange(chunks):
        k0, k1 = chunk_range(c, n, chunks)
        buckets = scratch[c]
        for k in range(k0, k1):
            cx, cy, cz = sorted_cell(sx, sy, sz, k, inv_cell)
            count = gather_buckets(cx, cy, cz, cell_start, mask, buckets)
            i = entries[k]
            w = start[i]
            for t in range(count):
                b = buckets[t]
                for kk in range(cell_start[b], cell_start[b + 1]):
                    dx = sx[kk] - sx[k]
                    dy = sy[kk] - sy[k]
                    dz = sz[kk] - sz[k]
                    if kk != k and dx * dx + dy * dy + dz * dz <= r2max:
                        others[w] = entries[kk]
                        w += 1


class SpatialHash:
    """Fixed-size hash grid over at most ``capacity`` particles; rebuilt every step."""

    def __init__(self, capacity, cell_size):
        if not cell_size > 0.0:
            raise ValueError(f'cell_size must be positive, got {cell_size}')
        self.capacity = int(capacity)
        self.table_size = next_power_of_two(max(2 * self.capacity, 2))
        self.mask = self.table_size - 1
        self.cell_size = float(cell_size)
        self.inv_cell = 1.0 / self.cell_size
        self.cell_start = np.zeros(self.table_size + 1, dtype=np.int32)
        self.entries = np.zeros(self.capacity, dtype=np.int32)    # particle ids by bucket
        self.bucket = np.zeros(self.capacity, dtype=np.int32)     # bucket of each particle
        self.sx = np.zeros(self.capacity)                         # x[entries, 0]
        self.sy = np.zeros(self.capacity)                         # x[entries, 1]
        self.sz = np.zeros(self.capacity)                         # x[entries, 2]
        self.scratch = np.zeros((CHUNKS, 27), dtype=np.int64)     # bucket lists per chunk
        self.n = 0

    def build(self, x, n=None):
        """Sort the first ``n`` rows of ``x`` (N, 3) into the table (no allocation)."""
        n = x.shape[0] if n is None else int(n)
        if n > self.capacity:
            raise ValueError(f'{n} particles exceed the capacity {self.capacity}')
        _build(x, n, self.inv_cell, self.mask, self.cell_start, self.entries, self.bucket,
               self.sx, self.sy, self.sz)
        self.n = n

    def query_pairs(self, radius):
        """All pairs ``(i, j)``, ``i < j``, closer than ``radius`` (<= cell size), as a sorted
        (M, 2) array. Allocates: for tests and tools, not for the step."""
        if radius > self.cell_size:
            raise ValueError('radius must not exceed the cell size')
        n = self.n
        counts = np.zeros(n, dtype=np.int64)
        _count_pairs(n, self.cell_start, self.entries, self.sx, self.sy, self.sz, self.inv_cell,
                     self.mask, float(radius), self.scratch, counts)
        start = np.concatenate(([0], np.cumsum(counts)))
        others = np.empty(start[-1], dtype=np.int64)
        _list_pairs(n, self.cell_start, self.entries, self.sx, self.sy, self.sz, self.inv_cell,
                    self.mask, float(radius), self.scratch, start, others)
        first = np.repeat(np.arange(n), counts)
        pairs = np.column_stack([first, others])
        pairs = pairs[pairs[:, 0] < pairs[:, 1]]
        return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


def neighbours_reference(x, radius):
    """Brute force O(N^2): all pairs ``(i, j)``, ``i < j``, with ``|x_i - x_j| <= radius``, as a
    sorted (M, 2) array."""
    x = np.asarray(x, dtype=np.float64)
    d2 = ((x[:, None, :] - x[None, :, :]) ** 2).sum(axis=2)
    i, j = np.nonzero(np.triu(d2 <= radius * radius, k=1))
    return np.column_stack([i, j]).astype(np.int64)
