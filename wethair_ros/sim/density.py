"""Density of the porous hair particles, eq. 3 of the paper.

``rho(x_i) = sum_j m_j W(x_j - x_i, h)``, ``W(r, h) = 1 - |r|^2 / h^2`` for ``|r| <= h`` (else
0), with support ``h = alpha * d0``. The sum runs over all particles within ``h``, the particle
itself included (its term is ``m_i W(0) = m_i``), so an isolated particle has ``rho = m_i``.

Two fields are filled in one pass:

* ``density``: eq. 3 as printed, all neighbours. ``W`` is not normalised and with ``alpha = 4``
  a particle has about 8 neighbours on its own strand, so this is dominated by the strand's own
  sampling (a lone straight strand at rest has ``rho = 5.25 m``).
* ``density_other``: the same sum over particles of *other* strands only (no self term), the
  part that measures how much hair is around (docs/method.md §2; used by the refinement test).

Each pair ``i, j`` is evaluated once and ``W`` (symmetric) added to both sums.

And, for eq. 1, ``rho_cohesion = density / g``: eq. 3 divided by a dimensionless kernel sum
``g_i = sum_j W(rest_j - rest_i, h)`` of the rest shape, so ``rho_cohesion`` is a mass (kg, as
eq. 3's density is) equal to ``m_i`` in the reference configuration and growing in proportion
as hair gathers around the particle. ``reference`` picks the configuration:

* ``rest`` (default): the whole groom at rest, all strands. Every particle starts at ``rho =
  m`` whatever the groom, so eq. 1 has the same strength on a dense scalp as on two strands,
  and clumping (hair gathered beyond its rest spacing) strengthens it.
* ``isolated``: the particle's own strand alone (5.25 on a straight strand at alpha = 4, less
  at roots and tips): ``rho = m`` for a lone strand, ``2 m`` for two strands side by side,
  about 20 m on the 1000-strand scalp at rest. Eq. 1 goes with ``rho^2``, so cohesion on a
  dense groom is some 400 times that of two strands (mean pull ~1000 m/s^2 on the scalp at
  ``u_atten = 1``), which is why it is not the default.
"""

import numpy as np
from numba import njit, prange

from .neighbours import (FASTMATH, SLICES, SpatialHash, chunk_range, gather_sorted,
                         pair_run_start, sorted_forward_runs, sum_slices)

SLABS = 4   # z slabs per cell of the density grid: 25 % fewer candidates than 27 cubes
REFERENCES = ('rest', 'isolated')


@njit(cache=True, nogil=True, parallel=True, fastmath=FASTMATH)
def density_kernel(n, cell_start, entries, sx, sy, sz, inv_cell, inv_slab, slabs, mask, h,
                   sorted_mass, sorted_strand, lo_runs, hi_runs, acc, acc_other):
    """Eq. 3 for the first ``n`` particles of a built grid (cell size >= ``h``), self terms aside.

    Mass and strand are given in the grid's sorted order. Each pair is evaluated once, from
    one side of its half shell (``forward_cell_runs``), and its term ``W`` is added to both
    particles: into row ``c`` of ``acc`` (all neighbours) and ``acc_other`` (other strands)
    for slice ``c``, so slices never write the same memory. ``sum_slices`` adds the rows up.
    """
    inv_h2 = 1.0 / (h * h)
    slices = acc.shape[0]
    for c in prange(slices):
        rho_acc = acc[c]
        other_acc = acc_other[c]
        rho_acc[:n] = 0.0
        other_acc[:n] = 0.0
        lo = lo_runs[c]
        hi = hi_runs[c]
        for chunk in range(c, lo_runs.shape[0], slices):
            k0, k1 = chunk_range(chunk, n, lo_runs.shape[0])
            runs = 0
            last = (np.int64(0), np.int64(0), np.int64(0))
            for k in range(k0, k1):
                xi = sx[k]
                yi = sy[k]
                zi = sz[k]
                runs, last = sorted_forward_runs(k, k0, sx, sy, sz, inv_cell, inv_slab, slabs,
                                                 cell_start, mask, lo, hi, runs, last)
                si = sorted_strand[k]
                mi = sorted_mass[k]
                rho = 0.0
                rho_other = 0.0
                for t in range(abs(runs)):
                    start = pair_run_start(lo[t], hi[t], k, runs)
                    for kk in range(np.uint64(start), np.uint64(max(hi[t], start))):
                        dx = sx[kk] - xi
                        dy = sy[kk] - yi
                        dz = sz[kk] - zi
                        f = 1.0 - (dx * dx + dy * dy + dz * dz) * inv_h2
                        w = f if f > 0.0 else 0.0          # NaN distance: 0
                        w_other = w if sorted_strand[kk] != si else 0.0
                        rho += sorted_mass[kk] * w
                        rho_other += sorted_mass[kk] * w_other
                        rho_acc[kk] += mi * w
                        other_acc[kk] += mi * w_other
                rho_acc[k] += rho
                other_acc[k] += rho_other


def kernel_w(r2, h):
    """Eq. 3's ``W`` of squared distances ``r2`` (NumPy)."""
    return np.where(r2 <= h * h, 1.0 - r2 / (h * h), 0.0)


def capped_rho(rho_cohesion, mass, rho_max, out):
    """Eq. 1's ``rho`` into ``out``: ``rho_cohesion`` capped at ``rho_max`` masses.

    ``rho`` grows as hair gathers, and uncapped that feedback lets a dense clump pull ever
    harder until it blows up (1,000 strands: 90x the mass).
    """
    np.multiply(mass, rho_max, out=out)
    np.minimum(rho_cohesion, out, out=out)
    return out


def isolated_kernel_sum(rest, strand_offset, strand_count, h):
    """Eq. 3 of each lone strand at rest, per unit mass.

    ``g_i = sum_j W(rest_j - rest_i, h)`` over particle ``i``'s own strand in its rest shape,
    the self term 1 included.
    """
    g = np.zeros(rest.shape[0])
    for o, c in zip(strand_offset, strand_count):
        p = rest[o:o + c]
        r2 = ((p[:, None, :] - p[None, :, :]) ** 2).sum(axis=2)
        g[o:o + c] = kernel_w(r2, h).sum(axis=1)
    return g


def check_reference(reference):
    """``reference`` if it is one of ``REFERENCES``, else ``ValueError``."""
    if reference not in REFERENCES:
        raise ValueError(f'reference must be one of {REFERENCES}')
    return reference


class DensityPass:
    """Eq. 3 every step.

    Fills ``state.density``, ``state.density_other`` and ``rho_cohesion`` (the density eq. 1
    uses, see the module docstring). All buffers are allocated here, none in ``run``.
    """

    method = 'pairs'    # interactions

    def __init__(self, state, h, reference='rest'):
        self.reference = check_reference(reference)
        self.grid = SpatialHash(state.n, h, slabs=SLABS)
        self.rho_cohesion = state.rho_cohesion   # the state's (read by the next step's eq. 1)
        self.sorted_mass = np.zeros(state.n)
        self.sorted_strand = np.zeros(state.n, dtype=np.int32)
        self.kernel_sum = np.zeros(state.n)     # g: rest-shape kernel sum, dimensionless
        self.acc = np.zeros((SLICES, state.n))  # per-slice pair sums (see density_kernel)
        self.acc_other = np.zeros((SLICES, state.n))
        self.no_self = np.zeros(state.n)        # density_other has no self term
        self.set_support(state, h)

    def set_support(self, state, h):
        """Change the support ``h = alpha * d0`` (recomputes the rest-shape normalisation)."""
        self.h = float(h)
        self.grid.set_cell_size(self.h)     # the cell equals the support
        if self.reference == 'isolated':
            self.kernel_sum[:] = isolated_kernel_sum(state.rest_local, state.strand_offset,
                                                     state.strand_count, self.h)
        else:
            self.grid.build(state.rest_local, state.n)
            self._evaluate(state.n, np.ones(state.n), state.strand, self.grid,
                           self.kernel_sum, np.zeros(state.n))

    def _evaluate(self, n, mass, strand, grid, density, density_other):
        gather_sorted(grid.entries, n, mass, self.sorted_mass)
        gather_sorted(grid.entries, n, strand, self.sorted_strand)
        density_kernel(n, grid.cell_start, grid.entries, grid.sx, grid.sy, grid.sz,
                       grid.inv_cell, grid.inv_slab, grid.slabs, grid.mask, self.h,
                       self.sorted_mass, self.sorted_strand, grid.lo, grid.hi, self.acc,
                       self.acc_other)
        sum_slices(n, grid.entries, self.acc, density, self.sorted_mass)   # + m_i W(0)
        sum_slices(n, grid.entries, self.acc_other, density_other, self.no_self)

    def run(self, state, grid=None):
        """Build the grid on ``state.x`` and evaluate eq. 3.

        A ``grid`` already built on ``state.x`` with a cell size >= h may be passed instead.
        """
        if grid is None:
            grid = self.grid
            grid.build(state.x, state.n)
        elif grid.cell_size < self.h:
            raise ValueError('grid cells must be at least the density support')
        self._evaluate(state.n, state.mass, state.strand, grid, state.density,
                       state.density_other)
        np.divide(state.density, self.kernel_sum, out=self.rho_cohesion)
