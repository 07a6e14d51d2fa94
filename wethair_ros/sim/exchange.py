"""Water exchange across strands: touching particles of different strands share water.

Water exchange (``WaterExchange.run``, the brief's ``exchange_across_strands``): touching
particles of different strands (closer than ``contact * R``) swap water, ``q_ij = k_ij c_ij
(S_j - S_i)`` with ``c_ij = C_i C_j / (C_i + C_j)`` (``C`` the water capacities: what moves
``k_ij = 1`` of the way to a common saturation). ``k_ij = min(1 - exp(-rate dt), 1 / max(n_i,
n_j))`` with ``n`` the contact counts: an isolated pair relaxes as ``exp(-rate t)`` whatever
``dt``; the cap keeps every new ``S_i`` a convex combination of old saturations, so ``S`` stays
in [0, 1] for any rate. What i loses j gains, exactly: total water is conserved to round-off.
One grid traversal lists the pairs within ``contact * R`` plus a skin, in the head frame; the
list is kept while no particle has moved half the skin from where it was listed there (hair at
rest lists once), and counts and fluxes go over the pairs of it that touch.

Water crosses strands slowly (``wetness.diffusion_across`` = 0.05/s: a time constant of 20 s),
so the simulator gathers steps into one exchange (``exchange_time``): at least every
``MAX_PERIOD`` and before an isolated pair would move ``MAX_FRACTION`` of the way to a common
saturation. One exchange of ``T`` is the same update as with ``dt = T`` (an isolated pair still
relaxes as ``exp(-rate t)``) and conserves water the same way; its contact list is made once
per exchange instead of once a step, which on a shaking head was the saturation stage's cost.
"""

import math

import numpy as np
from numba import njit, prange

from .neighbours import ContactList, SLICES

CONTACT = 1.5             # water exchange between particles closer than CONTACT * R
SKIN = 1.0                # its contact list reaches SKIN * R further, reused while it holds
MAX_PERIOD = 0.1          # s: one exchange at least this often (contacts 0.1 s old at most)
MAX_FRACTION = 0.05       # and before an isolated pair moves 5 % of the way to one saturation


def exchange_period(rate):
    """Simulated seconds gathered into one water exchange at ``rate`` (1/s, > 0)."""
    return min(MAX_PERIOD, -math.log1p(-MAX_FRACTION) / rate)


def exchange_time(state, dt, rate):
    """Seconds of water exchange due after a step of ``dt``: 0 until a period has gathered.

    ``state.exchange_owed`` keeps the gathered time (a snapshot keeps it too); with no rate or
    no water nothing is owed, so time spent dry is never exchanged later.
    """
    if not (rate > 0.0 and state.saturation.max() > 0.0):
        state.exchange_owed = 0.0
        return 0.0
    state.exchange_owed += dt
    if state.exchange_owed < exchange_period(rate) * (1.0 - 1e-9):   # 6 x (1/60) < 0.1
        return 0.0
    owed, state.exchange_owed = state.exchange_owed, 0.0
    return owed


@njit(cache=True, nogil=True, inline='always')
def _touching(x, radius, contact, i, j):
    """Particles ``i, j`` closer than ``contact (r_i + r_j)``."""
    dx = x[i, 0] - x[j, 0]
    dy = x[i, 1] - x[j, 1]
    dz = x[i, 2] - x[j, 2]
    limit = contact * radius[i] + contact * radius[j]
    return dx * dx + dy * dy + dz * dz < limit * limit


@njit(cache=True, nogil=True, parallel=True, inline='always')
def _sum_slices(acc, n, out):
    """``out[i] = sum_s acc[s, i]`` for ``i < n``, in slice order."""
    for i in prange(n):
        total = acc[0, i]
        for s in range(1, acc.shape[0]):
            total += acc[s, i]
        out[i] = total


@njit(cache=True, nogil=True, parallel=True)
def exchange_from_pairs(entries, first, second, found, x, radius, contact, saturation,
                        water_capacity, n, k_rate, counts, water_in, counts_acc, water_acc):
    """``water_in[i] = sum_j k_ij c_ij (S_j - S_i)`` over the touching pairs of a ``ContactList``.

    The listed pairs of ``x`` closer than ``contact R_ij`` touch (the list reaches further).
    Counts the contacts of every particle, then adds each pair's ``q = k_ij c_ij (S_j - S_i)``
    to i and subtracts it from j: exactly what one gains the other loses. The list holds sorted
    positions; ``entries`` maps them to particle ids. Slice ``s`` of ``SLICES`` takes the
    list's chunks ``s, s + SLICES, ...`` into its rows of ``counts_acc`` and ``water_acc``
    (SLICES, N), summed in slice order: the same to the bit on any number of threads. Returns
    the number of touching pairs.
    """
    slices = counts_acc.shape[0]
    per = first.size // found.size
    for s in prange(slices):
        acc = counts_acc[s]
        acc[:n] = 0
        for c in range(s, found.size, slices):
            for t in range(c * per, c * per + found[c]):
                i = entries[first[t]]
                j = entries[second[t]]
                if _touching(x, radius, contact, i, j):
                    acc[i] += 1
                    acc[j] += 1
    _sum_slices(counts_acc, n, counts)
    # A second walk over the same pairs: k_ij needs both ends' counts, complete only now.
    for s in prange(slices):
        acc = water_acc[s]
        acc[:n] = 0.0
        for c in range(s, found.size, slices):
            for t in range(c * per, c * per + found[c]):
                i = entries[first[t]]
                j = entries[second[t]]
                if not _touching(x, radius, contact, i, j):
                    continue
                cap_sum = water_capacity[i] + water_capacity[j]
                if cap_sum <= 0.0:
                    continue
                k_pair = min(k_rate, 1.0 / max(counts[i], counts[j]))
                c_pair = water_capacity[i] * water_capacity[j] / cap_sum
                q = k_pair * c_pair * (saturation[j] - saturation[i])
                acc[i] += q
                acc[j] -= q
    _sum_slices(water_acc, n, water_in)
    return counts[:n].sum() // 2


@njit(cache=True, nogil=True)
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
        big_r = 2.0 * float(state.radius.max())
        self.skin = SKIN * big_r
        self.reach = self.contact * big_r + self.skin
        self.contacts_list = ContactList(n, self.reach, big_r)
        self.listed_skin = 0.0        # the skin of the last list
        self.counts = np.zeros(n, dtype=np.int64)
        self.water_in = np.zeros(n)
        self.counts_acc = np.zeros((SLICES, n), dtype=np.int64)   # per-slice sums
        self.water_acc = np.zeros((SLICES, n))

    def run(self, state, dt, rate, water_capacity=None, frame=None):
        """Exchange water for ``dt`` seconds at ``rate`` (1/s), updating ``state.saturation``.

        ``water_capacity`` (N,) is the water a particle holds at S = 1 (default:
        ``state.mass_dry``; pass ``SaturationPass.water_capacity`` to share its water
        balance). ``frame``: the head pose ``(rot, trans)``, with which the last contact list
        is kept while it holds.
        """
        if not rate > 0.0:
            return
        n = state.n
        cap = state.mass_dry if water_capacity is None else water_capacity
        k_rate = 1.0 - math.exp(-rate * dt)
        cl = self.contacts_list
        drift = math.inf if frame is None else cl.drift(state.x, n, frame)
        if not drift < 0.49 * self.listed_skin:
            # A skin only for hair that moved less than it since the last list: on a moving
            # head a list of the touching pairs alone is cheaper, and as exact.
            self.listed_skin = self.skin if drift < 2.0 * self.skin else 0.0
            cl.build(state.x, state, self.contact, self.listed_skin, frame)
        if exchange_from_pairs(cl.grid.entries, cl.first, cl.second, cl.found, state.x,
                               state.radius, self.contact, state.saturation, cap, n, k_rate,
                               self.counts, self.water_in, self.counts_acc,
                               self.water_acc) > 0:
            _apply_water(state.saturation, cap, self.water_in, n)
