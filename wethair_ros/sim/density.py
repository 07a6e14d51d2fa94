"""Density of the porous hair particles, eq. 3 of the paper.

``rho(x_i) = sum_j m_j W(x_j - x_i, h)``, ``W(r, h) = 1 - |r|^2 / h^2`` for ``|r| <= h`` (else
0), with support ``h = alpha * d0``. The sum runs over all particles within ``h``, the particle
itself included (its term is ``m_i W(0) = m_i``), so an isolated particle has ``rho = m_i``.

Two fields are filled in one pass:

* ``density``: eq. 3 as printed, all neighbours. ``W`` is not normalised and with ``alpha = 4``
  a particle has about 8 neighbours on its own strand, so this is dominated by the strand's own
  sampling (a lone straight strand at rest has ``rho = 5.25 m``).
* ``density_other``: the same sum over particles of *other* strands only (no self term), the
  part that measures how much hair is around (METHOD.md §2; used by the refinement test).

And, for eq. 1, ``rho_cohesion = density / g`` where ``g_i`` is the kernel sum of particle
``i``'s own strand in its rest shape (``isolated_kernel_sum``, 5.25 on a straight strand, less
at roots and tips). So a particle of a lone strand at rest has ``rho_cohesion = m_i`` (a mass,
in kg, as eq. 3's density is), and it grows with the hair gathered around it: two strands side
by side give about twice that, a clump proportionally more.
"""

import numpy as np
from numba import njit, prange

from .neighbours import (FASTMATH, SpatialHash, chunk_range, gather_runs, gather_sorted,
                         grid_cell)

SLABS = 4   # z slabs per cell of the density grid: 25 % fewer candidates than 27 cubes


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def density_kernel(n, cell_start, entries, sx, sy, sz, inv_cell, inv_slab, slabs, mask, h,
                   sorted_mass, sorted_strand, lo_runs, hi_runs, density, density_other):
    """Eq. 3 for the first ``n`` particles of a built grid (cell size >= ``h``); mass and
    strand are given in the grid's sorted order. Each particle writes only its own entries of
    ``density`` and ``density_other``."""
    inv_h2 = 1.0 / (h * h)
    chunks = lo_runs.shape[0]
    for c in prange(chunks):
        k0, k1 = chunk_range(c, n, chunks)
        lo = lo_runs[c]
        hi = hi_runs[c]
        runs = 0
        last = (np.int64(0), np.int64(0), np.int64(0))
        for k in range(k0, k1):
            xi = sx[k]
            yi = sy[k]
            zi = sz[k]
            cell = grid_cell(xi, yi, zi, inv_cell, inv_slab)
            if k == k0 or cell != last:   # sorted order: runs of particles share a cell
                runs = gather_runs(cell[0], cell[1], cell[2], slabs, cell_start, mask, lo, hi)
                last = cell
            si = sorted_strand[k]
            rho = 0.0
            rho_other = 0.0
            for t in range(runs):
                for kk in range(np.uint64(lo[t]), np.uint64(hi[t])):
                    dx = sx[kk] - xi
                    dy = sy[kk] - yi
                    dz = sz[kk] - zi
                    f = 1.0 - (dx * dx + dy * dy + dz * dz) * inv_h2
                    w = sorted_mass[kk] * f if f > 0.0 else 0.0   # NaN distance: 0
                    rho += w
                    rho_other += w if sorted_strand[kk] != si else 0.0
            i = entries[k]
            density[i] = rho
            density_other[i] = rho_other


def kernel_w(r2, h):
    """Eq. 3's ``W`` of squared distances ``r2`` (NumPy)."""
    return np.where(r2 <= h * h, 1.0 - r2 / (h * h), 0.0)


def density_reference(x, mass, strand, h):
    """Brute force O(N^2) eq. 3: ``(density, density_other)`` (for tests, N <= a few 1000)."""
    x = np.asarray(x, dtype=np.float64)
    r2 = ((x[:, None, :] - x[None, :, :]) ** 2).sum(axis=2)
    w = kernel_w(r2, h) * mass[None, :]
    other = strand[:, None] != strand[None, :]
    return w.sum(axis=1), (w * other).sum(axis=1)


def isolated_kernel_sum(rest, strand_offset, strand_count, h):
    """``g_i = sum_j W(rest_j - rest_i, h)`` over particle ``i``'s own strand in its rest shape
    (self term 1 included): eq. 3 of a lone strand at rest, per unit mass."""
    g = np.zeros(rest.shape[0])
    for o, c in zip(strand_offset, strand_count):
        p = rest[o:o + c]
        r2 = ((p[:, None, :] - p[None, :, :]) ** 2).sum(axis=2)
        g[o:o + c] = kernel_w(r2, h).sum(axis=1)
    return g


class DensityPass:
    """Eq. 3 every step: fills ``state.density``, ``state.density_other`` and
    ``rho_cohesion`` (the density eq. 1 uses, see the module docstring)."""

    def __init__(self, state, h):
        self.grid = SpatialHash(state.n, h, slabs=SLABS)
        self.rho_cohesion = np.zeros(state.n)
        self.sorted_mass = np.zeros(state.n)
        self.sorted_strand = np.zeros(state.n, dtype=np.int32)
        self.set_support(state, h)

    def set_support(self, state, h):
        """Change the support ``h = alpha * d0`` (recomputes the rest-shape normalisation)."""
        self.h = float(h)
        self.grid.set_cell_size(self.h)     # the cell equals the support
        self.isolated = isolated_kernel_sum(state.rest_local, state.strand_offset,
                                            state.strand_count, self.h)

    def run(self, state, grid=None):
        """Build the grid on ``state.x`` (unless a grid built on it with a cell size >= h is
        given) and evaluate eq. 3."""
        if grid is None:
            grid = self.grid
            grid.build(state.x, state.n)
        elif grid.cell_size < self.h:
            raise ValueError('grid cells must be at least the density support')
        gather_sorted(grid.entries, state.n, state.mass, self.sorted_mass)
        gather_sorted(grid.entries, state.n, state.strand, self.sorted_strand)
        density_kernel(state.n, grid.cell_start, grid.entries, grid.sx, grid.sy, grid.sz,
                       grid.inv_cell, grid.inv_slab, grid.slabs, grid.mask, self.h,
                       self.sorted_mass, self.sorted_strand, grid.lo, grid.hi, state.density,
                       state.density_other)
        np.divide(state.density, self.isolated, out=self.rho_cohesion)
