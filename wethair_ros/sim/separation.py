"""The minimum distance between strands (no reading of eq. 2 repels at short range).

The minimum distance (``StrandSeparation.run``, the brief's ``separate_strands``): no
reading repels at short range, so particles of different strands closer than ``R`` are pushed
apart on the predicted positions, before the follow-the-leader pass. Jacobi iterations with
averaging: each particle moves by the mean of its pair corrections, a pair's correction split
by inverse mass (roots have none), so a pair alone is resolved in one iteration and the pair's
mass centre stays put. The pairs within ``R + skin`` are listed once per ``run``
(``ContactList``) and the iterations go over the list, remade only when a particle has moved
more than half the skin (so it stays exact).

On the volume path (``interactions = volume``) the same list also carries the liquid bridges'
drag between touching wet strands (``bridge_drag``): computed from the displacements the list
was made on and added after the iterations, so that its moves (up to 14 mm on a shaking head)
do not outrun the skin and the pairs are listed once for both.
"""

import math

import numpy as np
from numba import njit, prange

from .neighbours import (CHUNKS, ContactList, SLICES, carried_with_head, chunk_range,
                         gather_sorted)

SLOP = 1e-6               # separation: overlaps below SLOP * R count as resolved
SKIN = 1.5                # separation: contact list radius R + SKIN * R, reused while valid
# Liquid bridges over the contact list: c_ij per (rate dt), chosen by the rest table of
# docs/physics.md.
BRIDGE_GAIN = 8.0


# Rows of the separation's working array, one row (one cache line) per sorted particle: the
# partner of a listed pair can be anywhere in the sorted order, and one line per partner is
# one cache miss, where separate arrays cost one per array.
X, Y, Z, RADIUS, W = range(5)
# Columns of the per-slice sums of one Jacobi iteration.
DX, DY, DZ, COUNT, DEEP = range(5)


@njit(cache=True, nogil=True)
def _pack_rows(sx, sy, sz, s_radius, s_w, n, rows, listed):
    """Fill ``rows`` (N, 8) from the sorted coordinates; ``listed`` (N, 3) keeps a copy."""
    for k in range(n):
        rows[k, X] = sx[k]
        rows[k, Y] = sy[k]
        rows[k, Z] = sz[k]
        rows[k, RADIUS] = s_radius[k]
        rows[k, W] = s_w[k]
        listed[k, 0] = sx[k]
        listed[k, 1] = sy[k]
        listed[k, 2] = sz[k]


@njit(cache=True, nogil=True, parallel=True)
def separation_from_pairs(rows, entries, first, second, found, n, sums):
    """One Jacobi iteration of the minimum distance over a contact list (see ``ContactList``).

    Works in the list's sorted order, on ``rows`` (see ``X .. W``). Slice ``c`` (chunks ``c,
    c + slices, ...`` of the list) sums into ``sums[c]`` (N, 5) the pair corrections ``w_i /
    (w_i + w_j) * (R_ij - r) * (p_i - p_j) / r`` of the listed pairs closer than ``R_ij``
    (``DX, DY, DZ``), their number (``COUNT``) and the number deeper than ``SLOP * R_ij``
    (``DEEP``), each pair evaluated once for both of its particles. A particle moves by the
    mean of its corrections (``_apply_mean``): Jacobi with averaging.
    """
    slices = sums.shape[0]
    chunks = found.size
    per = first.size // chunks
    for c in prange(slices):
        acc = sums[c]
        acc[:n] = 0.0
        for chunk in range(c, chunks, slices):
            for t in range(chunk * per, chunk * per + found[chunk]):
                i = first[t]
                j = second[t]
                dx = rows[i, X] - rows[j, X]
                dy = rows[i, Y] - rows[j, Y]
                dz = rows[i, Z] - rows[j, Z]
                r2 = dx * dx + dy * dy + dz * dz
                big_r = rows[i, RADIUS] + rows[j, RADIUS]
                if not r2 < big_r * big_r:
                    continue
                w_sum = rows[i, W] + rows[j, W]
                if w_sum == 0.0:
                    continue                      # two roots: nothing can move
                r = math.sqrt(r2)
                if r > 1e-9 * big_r:
                    length = (big_r - r) / r
                else:                             # coincident: split along x by particle id
                    dx = 1.0 if entries[i] < entries[j] else -1.0
                    dy = 0.0
                    dz = 0.0
                    length = big_r
                share_i = rows[i, W] / w_sum * length
                share_j = rows[j, W] / w_sum * length
                deep = 1.0 if r2 < (1.0 - SLOP) * (1.0 - SLOP) * big_r * big_r else 0.0
                acc[i, DX] += share_i * dx
                acc[i, DY] += share_i * dy
                acc[i, DZ] += share_i * dz
                acc[i, COUNT] += 1.0
                acc[i, DEEP] += deep
                acc[j, DX] -= share_j * dx
                acc[j, DY] -= share_j * dy
                acc[j, DZ] -= share_j * dz
                acc[j, COUNT] += 1.0
                acc[j, DEEP] += deep


@njit(cache=True, nogil=True, parallel=True)
def _apply_mean(rows, sums, n, listed, deep_chunk, chunk_drift2):
    """``p += delta / count`` on ``rows`` if any overlap is deeper than ``SLOP * R``.

    Returns how many particles have such an overlap (0: nothing is moved; per chunk in
    ``deep_chunk``); the largest move since ``listed`` (squared) of each chunk goes to
    ``chunk_drift2``.
    """
    chunks = chunk_drift2.size
    for c in prange(chunks):
        k0, k1 = chunk_range(c, n, chunks)
        moved = 0
        for k in range(k0, k1):
            deep = 0.0
            for s in range(sums.shape[0]):
                deep += sums[s, k, DEEP]
            moved += deep > 0.0
        deep_chunk[c] = moved
    moved = deep_chunk.sum()
    if moved == 0:
        return 0
    for c in prange(chunks):
        k0, k1 = chunk_range(c, n, chunks)
        drift2 = 0.0
        for k in range(k0, k1):
            dx = 0.0
            dy = 0.0
            dz = 0.0
            count = 0.0
            for s in range(sums.shape[0]):
                dx += sums[s, k, DX]
                dy += sums[s, k, DY]
                dz += sums[s, k, DZ]
                count += sums[s, k, COUNT]
            if count > 0.0:
                rows[k, X] += dx / count
                rows[k, Y] += dy / count
                rows[k, Z] += dz / count
            d2 = ((rows[k, X] - listed[k, 0]) ** 2 + (rows[k, Y] - listed[k, 1]) ** 2
                  + (rows[k, Z] - listed[k, 2]) ** 2)
            drift2 = max(drift2, d2)
        chunk_drift2[c] = drift2
    return moved


@njit(cache=True, nogil=True, parallel=True)
def bridge_drag(rows, start, wet, first, second, found, n, skin, rate, sums, move):
    """The liquid bridges' drag over a contact list: wet touching strands move together.

    In the list's sorted order: ``u = rows[:, X:Z + 1] - start`` is each particle's
    displacement in the substep so far (``start``: where it began, plus eq. 1's pull, which the
    drag leaves alone), ``wet`` its ``sqrt(S)``. A listed pair of distance ``r`` holds a bridge
    ``c_ij = rate q_i q_j (1 - r^2 / (R_ij + skin)^2)`` (``q = wet``: dry strands hold none),
    and every particle's displacement moves toward its neighbours' by ``sum_j c_ij (u_j - u_i)
    / (1 + 2 sum_j c_ij)``: a Jacobi step of the implicit drag, halved so that a pair never
    overshoots (its relative displacement shrinks by ``1 / (1 + 2 c)``) whatever the rate. It
    damps relative motion and leaves a common motion alone. Roots do not move. The moves go to
    ``move`` (N, 3, sorted order; ``rows`` is left as it is), per-slice sums to ``sums``
    (``DX .. COUNT``), as in ``separation_from_pairs``.
    """
    slices = sums.shape[0]
    chunks = found.size
    per = first.size // chunks
    for c in prange(slices):
        acc = sums[c]
        acc[:n] = 0.0
        for chunk in range(c, chunks, slices):
            for t in range(chunk * per, chunk * per + found[chunk]):
                i = first[t]
                j = second[t]
                bridge = wet[i] * wet[j]
                if bridge == 0.0:
                    continue
                dx = rows[i, X] - rows[j, X]
                dy = rows[i, Y] - rows[j, Y]
                dz = rows[i, Z] - rows[j, Z]
                reach = rows[i, RADIUS] + rows[j, RADIUS] + skin
                fade = 1.0 - (dx * dx + dy * dy + dz * dz) / (reach * reach)
                if not fade > 0.0:
                    continue
                cij = rate * bridge * fade
                for a in range(3):
                    du = (rows[j, a] - start[j, a]) - (rows[i, a] - start[i, a])
                    acc[i, a] += cij * du
                    acc[j, a] -= cij * du
                acc[i, COUNT] += cij
                acc[j, COUNT] += cij
    for k in prange(n):
        for a in range(3):
            move[k, a] = 0.0
        if rows[k, W] > 0.0:
            total = 0.0
            for c in range(slices):
                total += sums[c, k, COUNT]
            if total > 0.0:
                for a in range(3):
                    pull = 0.0
                    for c in range(slices):
                        pull += sums[c, k, a]
                    move[k, a] = pull / (1.0 + 2.0 * total)


@njit(cache=True, nogil=True, parallel=True)
def _add_move(rows, move, n):
    """``rows[:, X:Z + 1] += move``: the bridges' drag after the minimum distance."""
    for k in prange(n):
        rows[k, X] += move[k, 0]
        rows[k, Y] += move[k, 1]
        rows[k, Z] += move[k, 2]


@njit(cache=True, nogil=True, parallel=True)
def _gather_start(entries, n, x, pull, saturation, start, wet):
    """Sorted copies of ``x + pull`` (``bridge_drag``'s ``start``) and of ``sqrt(S)``."""
    for k in prange(n):
        i = entries[k]
        start[k, 0] = x[i, 0] + pull[i, 0]
        start[k, 1] = x[i, 1] + pull[i, 1]
        start[k, 2] = x[i, 2] + pull[i, 2]
        wet[k] = math.sqrt(max(saturation[i], 0.0))


@njit(cache=True, nogil=True, parallel=True)
def _repack_rows(p, entries, n, s_radius, s_w, local, rot, trans, rows, listed):
    """Rows from ``p`` in an earlier list's sorted order, for reusing that list.

    ``listed`` becomes the list's head-frame positions ``local`` carried with the head to
    ``rot, trans``, so that the iterations' drift check goes on from there.
    """
    for k in prange(n):
        i = entries[k]
        for a in range(3):
            rows[k, a] = p[i, a]
            listed[k, a] = carried_with_head(local, k, rot, trans, a)
        rows[k, RADIUS] = s_radius[k]
        rows[k, W] = s_w[k]


@njit(cache=True, nogil=True)
def _scatter_rows(rows, entries, n, p):
    """``p[entries[k]] = rows[k, X:Z + 1]``: the sorted coordinates back into ``p`` (N, 3)."""
    for k in range(n):
        i = entries[k]
        p[i, 0] = rows[k, X]
        p[i, 1] = rows[k, Y]
        p[i, 2] = rows[k, Z]


class StrandSeparation:
    """Keep particles of different strands at least ``R = r_a + r_b`` apart.

    Applied to the predicted positions, before follow-the-leader. The pairs within ``R + SKIN
    * R_max`` are listed once per ``run`` and the Jacobi iterations go over that list, on the
    list grid's sorted copy of the positions (written back into ``p`` at the end). The list
    stays exact while no particle has moved more than half the skin since it was made (a pair
    left out was at least ``R + skin`` apart); after a larger move it is rebuilt. The skin is
    wide enough that on a shaking wet scalp one list serves a whole ``run`` (a rebuild costs
    several iterations, docs/physics.md).
    """

    def __init__(self, state, iterations=4):
        n = state.n
        self.iterations = int(iterations)
        self.reach = 2.0 * float(state.radius.max())     # the largest R
        self.skin = SKIN * self.reach
        self.contacts_list = ContactList(n, self.reach + self.skin, self.reach)
        self.s_w = np.zeros(n)
        self.rows = np.zeros((n, 8))      # sorted working copy (see X .. W; 8 for alignment)
        self.sums = np.zeros((SLICES, n, 5))   # per-slice sums of an iteration (DX .. DEEP)
        self.chunk_deep = np.zeros(CHUNKS, dtype=np.int64)
        self.chunk_drift2 = np.zeros(CHUNKS)
        self.listed = np.zeros((n, 3))    # sorted positions when the list was made
        self.start = np.zeros((n, 3))     # sorted substep start positions (bridges' drag)
        self.s_wet = np.zeros(n)
        self.move = np.zeros((n, 3))      # sorted moves of the bridges' drag
        self._no_pull = np.zeros((n, 3))
        self.list_reuses = 0          # runs that reused the last list (the hair held still)

    def run(self, p, state, iterations=None, drag=0.0, pull=None, frame=None):
        """Project ``p`` (N, 3) in place; return how many particles still overlap.

        The count is of particles closer than ``(1 - SLOP) R`` to another strand at the start
        of the last iteration (0: converged, the iterations stopped early). ``drag > 0``: the
        liquid bridges' drag (``bridge_drag`` of rate ``drag``, dimensionless: per substep)
        over the same list, on the displacement of ``p`` as it comes from ``state.x`` less
        ``pull`` (N, 3; eq. 1's move this substep, not damped), added after the iterations and
        followed by one more. ``frame``: the head pose ``(rot, trans)`` of ``p``; with it the
        last list is reused while no particle has moved more than half the skin from where it
        was listed, in the head frame (hair at rest on a moving head keeps its list).
        """
        n = state.n
        iterations = self.iterations if iterations is None else int(iterations)
        if iterations <= 0 and not drag > 0.0:
            return 0
        cl = self.contacts_list
        g = cl.grid
        if not self._reuse(p, state, frame):
            self._list(p, state, frame)
        if drag > 0.0:
            _gather_start(g.entries, n, state.x, self._no_pull if pull is None else pull,
                          state.saturation, self.start, self.s_wet)
            bridge_drag(self.rows, self.start, self.s_wet, cl.first, cl.second, cl.found, n,
                        self.skin, drag, self.sums, self.move)
        moved = self._project(p, state, iterations, frame)
        if drag > 0.0:
            _add_move(self.rows, self.move, n)
            if iterations > 0:
                # The overlaps the drag made between listed pairs, on the same list: a pair it
                # brought within R from beyond the list waits for the next substep's list.
                moved = self._project(p, state, 1, frame)
        _scatter_rows(self.rows, g.entries, n, p)
        return moved

    def _project(self, p, state, iterations, frame):
        """Jacobi iterations on the rows; the list is remade when it may miss a pair."""
        n = state.n
        cl = self.contacts_list
        moved = 0
        listed = True
        for it in range(iterations):
            if not listed:
                _scatter_rows(self.rows, cl.grid.entries, n, p)
                self._list(p, state, frame)
                listed = True
            separation_from_pairs(self.rows, cl.grid.entries, cl.first, cl.second, cl.found,
                                  n, self.sums)
            moved = _apply_mean(self.rows, self.sums, n, self.listed, self.chunk_deep,
                                self.chunk_drift2)
            if moved == 0:
                break
            # Two particles: together under one skin.
            listed = self.chunk_drift2.max() < (0.49 * self.skin) ** 2
        return moved

    @property
    def list_builds(self):
        """Contact lists made so far (for tests and diagnostics)."""
        return self.contacts_list.builds

    def _list(self, p, state, frame=None):
        """The contact list of ``p`` and the sorted working rows."""
        n = state.n
        cl = self.contacts_list
        g = cl.grid
        cl.build(p, state, 1.0, self.skin, frame)
        gather_sorted(g.entries, n, state.inv_mass, self.s_w)
        _pack_rows(g.sx, g.sy, g.sz, cl.s_radius, self.s_w, n, self.rows, self.listed)

    def _reuse(self, p, state, frame):
        """Pack the rows from ``p`` in the last list's order if that list still holds.

        It holds while every particle is within half the skin of where it was listed, in the
        head frame (``ContactList.drift``). False without a frame.
        """
        if frame is None:
            return False
        n = state.n
        cl = self.contacts_list
        if not cl.drift(p, n, frame) < 0.49 * self.skin:
            return False
        gather_sorted(cl.grid.entries, n, state.inv_mass, self.s_w)
        _repack_rows(p, cl.grid.entries, n, cl.s_radius, self.s_w, cl.listed_local, frame[0],
                     frame[1], self.rows, self.listed)
        self.list_reuses += 1
        return True
