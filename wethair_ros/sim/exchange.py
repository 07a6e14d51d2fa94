"""Water exchange across strands: touching particles of different strands share water.

Water exchange (``WaterExchange.run``, the brief's ``exchange_across_strands``): touching
particles of different strands (closer than ``contact * R``) swap water, ``q_ij = k_ij c_ij
(S_j - S_i)`` with ``c_ij = C_i C_j / (C_i + C_j)`` (``C`` the water capacities: what moves
``k_ij = 1`` of the way to a common saturation). ``k_ij = min(1 - exp(-rate dt), 1 / max(n_i,
n_j))`` with ``n`` the contact counts: an isolated pair relaxes as ``exp(-rate t)`` whatever
``dt``; the cap keeps every new ``S_i`` a convex combination of old saturations, so ``S`` stays
in [0, 1] for any rate. What i loses j gains, exactly: total water is conserved to round-off.
One grid traversal lists the touching pairs; counts and fluxes then go over the list.

"""

import math

import numpy as np
from numba import njit, prange

from .neighbours import ContactList, SpatialHash, chunk_range, gather_sorted, point_runs
from .separation import POINT_CELL

CONTACT = 1.5             # water exchange between particles closer than CONTACT * R


@njit(cache=True, parallel=True)
def contact_counts(n, cell_start, entries, sx, sy, sz, inv_cell, inv_slab, mask, lo_runs,
                   hi_runs, reach, s_strand, s_radius, contact, counts):
    """``counts[k]`` (sorted order): particles of other strands closer than ``contact * R``."""
    chunks = lo_runs.shape[0]
    for c in prange(chunks):
        k0, k1 = chunk_range(c, n, chunks)
        lo = lo_runs[c]
        hi = hi_runs[c]
        for k in range(k0, k1):
            runs = point_runs(sx[k], sy[k], sz[k], reach, inv_cell, inv_slab, cell_start, mask,
                              lo, hi)
            found = 0
            for t in range(runs):
                for kk in range(np.uint64(lo[t]), np.uint64(hi[t])):
                    dx = sx[k] - sx[kk]
                    dy = sy[k] - sy[kk]
                    dz = sz[k] - sz[kk]
                    touch = contact * (s_radius[k] + s_radius[kk])
                    if (s_strand[kk] != s_strand[k]
                            and dx * dx + dy * dy + dz * dz < touch * touch):
                        found += 1
            counts[k] = found


@njit(cache=True, parallel=True)
def exchange_flux(n, cell_start, entries, sx, sy, sz, inv_cell, inv_slab, mask, lo_runs,
                  hi_runs, reach, s_strand, s_radius, s_sat, s_cap, counts, contact, k_rate,
                  water_in):
    """``water_in[i] = sum_j k_ij c_ij (S_j - S_i)`` over touching particles of other strands.

    In kg; the pair terms of i and j are exact negatives of each other.
    """
    chunks = lo_runs.shape[0]
    for c in prange(chunks):
        k0, k1 = chunk_range(c, n, chunks)
        lo = lo_runs[c]
        hi = hi_runs[c]
        for k in range(k0, k1):
            q = 0.0
            if counts[k] > 0:
                runs = point_runs(sx[k], sy[k], sz[k], reach, inv_cell, inv_slab, cell_start,
                                  mask, lo, hi)
                for t in range(runs):
                    for kk in range(np.uint64(lo[t]), np.uint64(hi[t])):
                        if s_strand[kk] == s_strand[k]:
                            continue
                        dx = sx[k] - sx[kk]
                        dy = sy[k] - sy[kk]
                        dz = sz[k] - sz[kk]
                        touch = contact * (s_radius[k] + s_radius[kk])
                        if not dx * dx + dy * dy + dz * dz < touch * touch:
                            continue
                        cap_sum = s_cap[k] + s_cap[kk]
                        if cap_sum <= 0.0:
                            continue
                        k_pair = min(k_rate, 1.0 / max(counts[k], counts[kk]))
                        q += k_pair * (s_cap[k] * s_cap[kk] / cap_sum) * (s_sat[kk] - s_sat[k])
            water_in[entries[k]] = q


@njit(cache=True)
def exchange_from_pairs(entries, first, second, found, saturation, water_capacity, n, k_rate,
                        counts, water_in):
    """``exchange_flux`` over a contact list of touching pairs (see ``ContactList``).

    Counts the contacts of every particle, then adds each pair's ``q = k_ij c_ij (S_j - S_i)``
    to i and subtracts it from j: exactly what one gains the other loses. The list holds sorted
    positions; ``entries`` maps them to particle ids. Returns the number of pairs.
    """
    counts[:n] = 0
    water_in[:n] = 0.0
    per = first.size // found.size
    pairs = 0
    for c in range(found.size):
        for t in range(c * per, c * per + found[c]):
            counts[entries[first[t]]] += 1
            counts[entries[second[t]]] += 1
            pairs += 1
    for c in range(found.size):
        for t in range(c * per, c * per + found[c]):
            i = entries[first[t]]
            j = entries[second[t]]
            cap_sum = water_capacity[i] + water_capacity[j]
            if cap_sum <= 0.0:
                continue
            k_pair = min(k_rate, 1.0 / max(counts[i], counts[j]))
            c_pair = water_capacity[i] * water_capacity[j] / cap_sum
            q = k_pair * c_pair * (saturation[j] - saturation[i])
            water_in[i] += q
            water_in[j] -= q
    return pairs


@njit(cache=True)
def _apply_water(saturation, water_capacity, water_in, n):
    for i in range(n):
        if water_capacity[i] > 0.0:
            s = saturation[i] + water_in[i] / water_capacity[i]
            saturation[i] = min(max(s, 0.0), 1.0)   # round-off only: S_new is convex


class WaterExchange:
    """Saturation diffusion between touching particles of different strands, conserving water.

    The rate is ``wetness.diffusion_across``.
    """

    def __init__(self, state, contact=CONTACT):
        n = state.n
        self.contact = float(contact)
        self.reach = 2.0 * self.contact * float(state.radius.max())
        self.contacts_list = ContactList(n, self.reach)
        self.grid = SpatialHash(n, POINT_CELL * self.reach)
        self.s_strand = np.zeros(n, dtype=np.int32)
        self.s_radius = np.zeros(n)
        self.s_sat = np.zeros(n)
        self.s_cap = np.zeros(n)
        self.counts = np.zeros(n, dtype=np.int64)
        self.water_in = np.zeros(n)

    def run(self, state, dt, rate, water_capacity=None):
        """Exchange water for ``dt`` seconds at ``rate`` (1/s), updating ``state.saturation``.

        ``water_capacity`` (N,) is the water a particle holds at S = 1 (default:
        ``state.mass_dry``; pass ``SaturationPass.water_capacity`` to share its water
        balance).
        """
        if not rate > 0.0:
            return
        n = state.n
        cap = state.mass_dry if water_capacity is None else water_capacity
        k_rate = 1.0 - math.exp(-rate * dt)
        cl = self.contacts_list
        if cl.build(state.x, state, self.contact, 0.0):
            if exchange_from_pairs(cl.grid.entries, cl.first, cl.second, cl.found,
                                   state.saturation, cap, n, k_rate, self.counts,
                                   self.water_in) > 0:
                _apply_water(state.saturation, cap, self.water_in, n)
            return
        g = self.grid               # too many contacts for the list: two passes on a grid
        g.build(state.x, n)
        gather_sorted(g.entries, n, state.strand, self.s_strand)
        gather_sorted(g.entries, n, state.radius, self.s_radius)
        gather_sorted(g.entries, n, state.saturation, self.s_sat)
        gather_sorted(g.entries, n, cap, self.s_cap)
        args = (n, g.cell_start, g.entries, g.sx, g.sy, g.sz, g.inv_cell, g.inv_slab, g.mask,
                g.lo, g.hi, self.reach, self.s_strand, self.s_radius)
        contact_counts(*args, self.contact, self.counts)
        exchange_flux(*args, self.s_sat, self.s_cap, self.counts, self.contact, k_rate,
                      self.water_in)
        _apply_water(state.saturation, cap, self.water_in, n)
