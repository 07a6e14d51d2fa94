"""Adaptive Bezier sampling of bending wet strands (paper II.2, eq. 4).

A guide particle ``i`` that is neither root nor tip becomes a *refined corner* when all three
conditions of the paper hold:

1. its bend angle, the angle between segments ``(i-1, i)`` and ``(i, i+1)``, is at least
   ``angle_deg``;
2. its density is lower than the next particle's: ``density_other[i] < density_other[i+1]``.
   ``density_other`` is eq. 3 summed over particles of *other* strands only: the own-strand
   terms of eq. 3 measure the sampling, not the clumping (docs/method.md section 2). A
   particle with essentially no other-strand neighbours (``density_other[i] <=
   density_eps``) is the sparsest possible and also passes; without this an isolated bent
   wet strand, whose ``density_other`` is 0 everywhere, would never refine, against the
   paper's figures 4 and 5;
3. it is wet: ``saturation[i] > 0``.

Curve (eq. 4, with the printed typo ``2t(1+t)`` corrected to ``2t(1-t)``):
``B(t) = (1-t)^2 P0 + 2t(1-t) P1 + t^2 P2``. To keep the strand C1 the curve of corner ``i``
runs between the segment midpoints ``M0 = (P_{i-1}+P_i)/2`` and ``M1 = (P_i+P_{i+1})/2`` with
the guide ``P_i`` as control point; its tangents at ``M0`` and ``M1`` lie along the guide
segments, so pieces join the straight guide segments (or the next corner's curve, which starts
at the same midpoint) without a kink. The Bezier particles of corner ``i`` sit at
``t = j/(k+1)``, ``j = 1..k``; the midpoints ``M0``, ``M1`` are refined particles too (shared by
two adjacent refined corners, emitted once). In terms of guides,
``B(t) = (1-t)^2/2 P_{i-1} + (1 - (1-t)^2/2 - t^2/2) P_i + t^2/2 P_{i+1}``; refined particles
carry velocity, saturation and density interpolated with the same weights.

Distance bound: with ``Pi(t)`` the control polygon ``M0 -> P_i -> M1`` walked at twice the
speed, ``B(t) - Pi(t) = t^2 (M0 - 2 P_i + M1)`` for ``t <= 1/2`` (mirrored above), so every
point of the curve is within ``|M0 - 2 P_i + M1| / 4 = |P_i - B(1/2)| =
|P_{i-1} - 2 P_i + P_{i+1}| / 8`` of the guide polyline (``corner_deviation_bound``).

Particles per corner: ``k = clamp(ceil(angle / angle_per_particle_deg) - 1, 1,
max_per_segment)``. The curve's tangent turns by the full bend angle between ``M0`` and ``M1``;
``k`` samples cut it into ``k + 1`` chords, so each turn of the refined polyline is about
``angle / (k+1)``. With ``angle_per_particle_deg`` defaulting to ``angle_deg``, the refined
strand has no turn sharper than the angle that triggers refinement (unless capped by
``max_per_segment``).

Hysteresis: a corner refined in the previous call stays refined while its angle is at least
``angle_deg - hysteresis_deg``. Conditions 2 and 3 are not hysteretic: a corner that becomes
denser than its successor or dries out loses its refinement in that call. The state is the
refinement actually produced (after the budget), one boolean per guide, kept between calls.

Budget: at most ``budget`` refined particles in total. When more are wanted, corners are
taken in order of decreasing bend angle (ties: lower guide index first) until the first one
that does not fit; the accepted corners are therefore exactly the sharpest ones. The cost of a
corner is its ``k`` plus the midpoints it adds that no sharper accepted corner already added.
``wanted``/``refused`` count refined particles, ``wanted_corners``/``refused_corners`` corners.

Output layout (``HairOutput``): points are guides plus refined particles, strand by strand,
root to tip. Guide ``i`` owns a block: at a refined corner ``[samples with t < 1/2, guide,
samples with t >= 1/2]``, else ``[guide]``; then the midpoint of segment ``(i, i+1)`` when
corner ``i`` or ``i+1`` is refined. ``curve_index`` is the same sequence without the guides of
refined corners. With refinement off the output is exactly the guide strands.
"""

import math

import numpy as np
from numba import njit, prange

from .output import HairOutput

DEG = 180.0 / math.pi


# ------------------------------------------------------------------------------------------
# Geometry shared by kernels, reference and tests
# ------------------------------------------------------------------------------------------

def bezier_weights(t):
    """Weights of ``P_{i-1}, P_i, P_{i+1}`` for the midpoint Bezier of eq. 4 at ``t``."""
    w_prev = 0.5 * (1.0 - t) ** 2
    w_next = 0.5 * t ** 2
    return w_prev, 1.0 - w_prev - w_next, w_next


def bezier_point(p_prev, p_cur, p_next, t):
    """Point of the corner curve at ``t`` (eq. 4 with control points M0, P_i, M1)."""
    w_prev, w_cur, w_next = bezier_weights(np.asarray(t, dtype=np.float64)[..., None])
    return w_prev * p_prev + w_cur * p_cur + w_next * p_next


def corner_deviation_bound(p_prev, p_cur, p_next):
    """Largest distance of the corner curve from the guide polyline: |P0 - 2 P1 + P2| / 8."""
    return np.linalg.norm(p_prev - 2.0 * p_cur + p_next, axis=-1) / 8.0


def max_turn_angle(output):
    """Largest angle (degrees) between consecutive segments of the output curves."""
    points = output.positions[output.curve_index]
    n_strands = output.curve_count.shape[0]
    owner = np.repeat(np.arange(n_strands), output.curve_count)
    seg = points[1:] - points[:-1]
    same = owner[1:] == owner[:-1]
    length = np.linalg.norm(seg, axis=1)
    valid = same & (length > 1e-15)
    a, b = seg[:-1], seg[1:]
    both = valid[:-1] & valid[1:]
    if not np.any(both):
        return 0.0
    cross = np.linalg.norm(np.cross(a[both], b[both]), axis=1)
    dot = np.einsum('ij,ij->i', a[both], b[both])
    return float(np.max(np.arctan2(cross, dot)) * DEG)


# ------------------------------------------------------------------------------------------
# Numba kernels
# ------------------------------------------------------------------------------------------

@njit(cache=True, nogil=True)
def _corner_particles(angle, step, kmax):
    """Bezier particles for a corner bent by ``angle`` degrees (at least 1, at most kmax)."""
    if step <= 0.0:
        return kmax
    k = int(math.ceil(angle / step)) - 1
    return min(max(k, 1), kmax)


@njit(cache=True, nogil=True, inline='always')
def _bent_past(cross, dot, cos_limit, sin_limit):
    """``atan2(cross, dot) >= limit`` for a limit in [0, 180] degrees, without atan2.

    ``cross >= 0`` and ``dot`` are the corner's ``|a x b|`` and ``a . b``: the direction
    ``(dot, cross)`` lies at or past the limit's ``(cos, sin)`` when their cross product is
    not negative.
    """
    return cos_limit * cross - sin_limit * dot >= 0.0


@njit(cache=True, nogil=True, parallel=True)
def _want_kernel(x, saturation, density_other, strand_offset, strand_count, was_refined,
                 angle_on, angle_off, step, kmax, density_eps, enabled, angle, want_k):
    """Wanted Bezier particles of every guide (the three conditions) and their bend angles.

    The angle (degrees) is computed only where a corner wants particles, for their number
    and the budget's order; elsewhere it is 0 (the bend tests compare directions instead:
    atan2 for every guide was most of this kernel's time).
    """
    on = math.radians(min(max(angle_on, 0.0), 180.0))
    off = math.radians(min(max(angle_off, 0.0), 180.0))
    cos_on, sin_on, cos_off, sin_off = math.cos(on), math.sin(on), math.cos(off), math.sin(off)
    for s in prange(strand_offset.shape[0]):
        o = strand_offset[s]
        c = strand_count[s]
        angle[o] = 0.0
        want_k[o] = 0
        angle[o + c - 1] = 0.0
        want_k[o + c - 1] = 0
        for i in range(o + 1, o + c - 1):
            angle[i] = 0.0
            want_k[i] = 0
            sparse = (density_other[i] < density_other[i + 1]
                      or density_other[i] <= density_eps)
            if not (enabled and sparse and saturation[i] > 0.0):
                continue
            ax = x[i, 0] - x[i - 1, 0]
            ay = x[i, 1] - x[i - 1, 1]
            az = x[i, 2] - x[i - 1, 2]
            bx = x[i + 1, 0] - x[i, 0]
            by = x[i + 1, 1] - x[i, 1]
            bz = x[i + 1, 2] - x[i, 2]
            cx = ay * bz - az * by
            cy = az * bx - ax * bz
            cz = ax * by - ay * bx
            cross = math.sqrt(cx * cx + cy * cy + cz * cz)
            dot = ax * bx + ay * by + az * bz
            if (_bent_past(cross, dot, cos_on, sin_on)
                    or (was_refined[i] and _bent_past(cross, dot, cos_off, sin_off))):
                theta = math.atan2(cross, dot) * DEG
                angle[i] = theta
                want_k[i] = _corner_particles(theta, step, kmax)


@njit(cache=True, nogil=True)
def _count_refined(k, strand_offset, strand_count):
    """Refined particles of corners ``k``: their samples plus the distinct midpoints."""
    total = 0
    for s in range(strand_offset.shape[0]):
        o = strand_offset[s]
        c = strand_count[s]
        for i in range(o, o + c - 1):
            total += k[i]
            if k[i] > 0 or k[i + 1] > 0:
                total += 1
    return total


@njit(cache=True, nogil=True)
def _sorts_before(a, b, angle):
    """Sharper first, then lower index: a strict total order of corners."""
    return angle[a] > angle[b] or (angle[a] == angle[b] and a < b)


@njit(cache=True, nogil=True)
def _sift_down(order, root, end, angle):
    """Restore the heap below ``root`` (the heap's top is the corner that sorts last)."""
    while True:
        child = 2 * root + 1
        if child > end:
            return
        if child + 1 <= end and _sorts_before(order[child], order[child + 1], angle):
            child += 1
        if _sorts_before(order[root], order[child], angle):
            order[root], order[child] = order[child], order[root]
            root = child
        else:
            return


@njit(cache=True, nogil=True)
def _heap_sort(order, m, angle):
    """Sort ``order[:m]`` sharpest first, in place (no allocation)."""
    for start in range((m - 2) // 2, -1, -1):
        _sift_down(order, start, m - 1, angle)
    for end in range(m - 1, 0, -1):
        order[0], order[end] = order[end], order[0]
        _sift_down(order, 0, end - 1, angle)


@njit(cache=True, nogil=True)
def _select_kernel(angle, want_k, strand_offset, strand_count, budget, order, accept_k):
    """Accept the sharpest wanted corners that fit the budget; return (wanted, produced)."""
    wanted = _count_refined(want_k, strand_offset, strand_count)
    n = want_k.shape[0]
    if wanted <= budget:
        for i in range(n):
            accept_k[i] = want_k[i]
        return wanted, wanted
    m = 0
    for i in range(n):
        accept_k[i] = 0
        if want_k[i] > 0:
            order[m] = i
            m += 1
    _heap_sort(order, m, angle)
    remaining = budget
    for r in range(m):
        i = order[r]
        cost = want_k[i]
        if accept_k[i - 1] == 0:   # midpoint of (i-1, i) not yet added by corner i-1
            cost += 1
        if accept_k[i + 1] == 0:
            cost += 1
        if cost > remaining:
            break
        accept_k[i] = want_k[i]
        remaining -= cost
    return wanted, budget - remaining


@njit(cache=True, nogil=True)
def _layout_kernel(accept_k, strand_offset, strand_count, block_start, curve_start,
                   curve_offset, curve_count):
    """Exclusive prefix sums of the per-guide blocks in the points and the curve arrays."""
    point = 0
    vertex = 0
    for s in range(strand_offset.shape[0]):
        o = strand_offset[s]
        c = strand_count[s]
        curve_offset[s] = vertex
        for i in range(o, o + c):
            block_start[i] = point
            curve_start[i] = vertex
            k = accept_k[i]
            mid = 1 if (i < o + c - 1 and (k > 0 or accept_k[i + 1] > 0)) else 0
            point += 1 + k + mid
            vertex += (1 if k == 0 else k) + mid
        curve_count[s] = vertex - curve_offset[s]
    return point, vertex


@njit(cache=True, nogil=True)
def _write_point(dst, x, v, sat, rho, i0, i1, i2, w0, w1, w2, strand, refined, out_x, out_v,
                 out_s, out_rho, out_strand, out_refined):
    """Blend three guides into output particle ``dst`` of ``strand`` (``refined``: 1 or 0)."""
    for d in range(3):
        out_x[dst, d] = w0 * x[i0, d] + w1 * x[i1, d] + w2 * x[i2, d]
        out_v[dst, d] = w0 * v[i0, d] + w1 * v[i1, d] + w2 * v[i2, d]
    out_s[dst] = w0 * sat[i0] + w1 * sat[i1] + w2 * sat[i2]
    out_rho[dst] = w0 * rho[i0] + w1 * rho[i1] + w2 * rho[i2]
    out_strand[dst] = strand
    out_refined[dst] = refined


@njit(cache=True, nogil=True, parallel=True)
def _fill_kernel(x, v, sat, rho, strand_offset, strand_count, accept_k, block_start,
                 curve_start, out_x, out_v, out_s, out_rho, out_strand, out_refined,
                 curve_index, was_refined):
    """Write guides, Bezier samples and midpoints in strand order (layout in the docstring)."""
    for s in prange(strand_offset.shape[0]):
        o = strand_offset[s]
        c = strand_count[s]
        for i in range(o, o + c):
            p = block_start[i]
            q = curve_start[i]
            k = accept_k[i]
            was_refined[i] = k > 0
            if k == 0:
                _write_point(p, x, v, sat, rho, i, i, i, 1.0, 0.0, 0.0, s, 0,
                             out_x, out_v, out_s, out_rho, out_strand, out_refined)
                curve_index[q] = p
                p += 1
                q += 1
            else:
                before = k // 2   # samples with t < 1/2 come before the guide
                for j in range(1, k + 1):
                    if j == before + 1:
                        _write_point(p, x, v, sat, rho, i, i, i, 1.0, 0.0, 0.0, s, 0,
                                     out_x, out_v, out_s, out_rho, out_strand, out_refined)
                        p += 1
                    t = j / (k + 1.0)
                    w_prev = 0.5 * (1.0 - t) ** 2
                    w_next = 0.5 * t ** 2
                    _write_point(p, x, v, sat, rho, i - 1, i, i + 1,
                                 w_prev, 1.0 - w_prev - w_next, w_next, s, 1,
                                 out_x, out_v, out_s, out_rho, out_strand, out_refined)
                    curve_index[q] = p
                    p += 1
                    q += 1
            if i < o + c - 1 and (k > 0 or accept_k[i + 1] > 0):
                _write_point(p, x, v, sat, rho, i, i + 1, i, 0.5, 0.5, 0.0, s, 1,
                             out_x, out_v, out_s, out_rho, out_strand, out_refined)
                curve_index[q] = p


# ------------------------------------------------------------------------------------------
# NumPy reference (for tests)
# ------------------------------------------------------------------------------------------

def _interior_mask(n, strand_offset, strand_count):
    interior = np.ones(n, dtype=np.bool_)
    interior[strand_offset] = False
    interior[strand_offset + strand_count - 1] = False
    return interior


def reference_want(x, saturation, density_other, strand_offset, strand_count, was_refined,
                   angle_on, angle_off, step, kmax, density_eps, enabled):
    """Reference of ``_want_kernel``: (angle degrees, wanted particles per guide).

    The angle where a corner wants particles, 0 elsewhere, as the kernel gives it.
    """
    n = x.shape[0]
    interior = _interior_mask(n, strand_offset, strand_count)
    a = np.zeros((n, 3))
    b = np.zeros((n, 3))
    a[1:-1] = x[1:-1] - x[:-2]
    b[1:-1] = x[2:] - x[1:-1]
    cross = np.cross(a, b)
    norm = np.sqrt(cross[:, 0] ** 2 + cross[:, 1] ** 2 + cross[:, 2] ** 2)
    dot = a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]
    angle = np.where(interior, np.arctan2(norm, dot) * DEG, 0.0)
    nxt = np.append(density_other[1:], 0.0)
    bent = (angle >= angle_on) | (was_refined & (angle >= angle_off))
    sparse = (density_other < nxt) | (density_other <= density_eps)
    want = interior & bent & sparse & (saturation > 0.0) & bool(enabled)
    if step <= 0.0:
        k = np.full(n, kmax)
    else:
        k = np.clip(np.ceil(angle / step).astype(np.int64) - 1, 1, kmax)
    return np.where(want, angle, 0.0), np.where(want, k, 0).astype(np.int32)


def _midpoints(k, strand_offset, strand_count):
    """Per guide: 1 when the midpoint of segment (i, i+1) exists."""
    nxt = np.append(k[1:], 0)
    mid = (k > 0) | (nxt > 0)
    mid[strand_offset + strand_count - 1] = False
    return mid.astype(np.int64)


def reference_select(angle, want_k, strand_offset, strand_count, budget):
    """Reference of ``_select_kernel``: (accepted particles per guide, wanted, produced)."""
    wanted = int(want_k.sum() + _midpoints(want_k, strand_offset, strand_count).sum())
    if wanted <= budget:
        return want_k.copy(), wanted, wanted
    cand = np.flatnonzero(want_k > 0)
    order = cand[np.lexsort((cand, -angle[cand]))]
    rank = np.full(want_k.shape[0], np.iinfo(np.int64).max)
    rank[order] = np.arange(order.shape[0])
    # A midpoint is paid for by the first (sharpest) of the two corners that share it.
    new_left = rank[order - 1] > rank[order]
    new_right = rank[order + 1] > rank[order]
    cost = np.cumsum(want_k[order] + new_left + new_right)
    taken = order[cost <= budget]
    accept = np.zeros_like(want_k)
    accept[taken] = want_k[taken]
    produced = int(cost[taken.shape[0] - 1]) if taken.shape[0] else 0
    return accept, wanted, produced


def reference_fill(x, v, sat, rho, strand_offset, strand_count, accept_k):
    """Reference of ``_layout_kernel`` + ``_fill_kernel``: a dict of output arrays."""
    n = x.shape[0]
    k = accept_k.astype(np.int64)
    mid = _midpoints(k, strand_offset, strand_count)
    start = np.concatenate(([0], np.cumsum(1 + k + mid)))
    total = int(start[-1])
    guide_strand = np.repeat(np.arange(strand_offset.shape[0]), strand_count)
    fields = (x, v, sat, rho)
    out = [np.zeros((total,) + f.shape[1:]) for f in fields]
    strand = np.zeros(total, dtype=np.uint32)
    refined = np.zeros(total, dtype=np.uint8)

    def put(dst, i0, i1, i2, w0, w1, w2):
        for o, f in zip(out, fields):
            shape = (-1,) + (1,) * (f.ndim - 1)
            o[dst] = (w0.reshape(shape) * f[i0] + w1.reshape(shape) * f[i1]
                      + w2.reshape(shape) * f[i2])

    # Guides sit after the samples with t < 1/2 of their own block.
    idx = np.arange(n)
    guide_at = start[:-1] + k // 2
    one, zero = np.ones(n), np.zeros(n)
    put(guide_at, idx, idx, idx, one, zero, zero)
    strand[guide_at] = guide_strand
    # Bezier samples t = j/(k+1), j = 1..k.
    corner = np.repeat(idx, k)
    j = np.arange(corner.shape[0]) - np.repeat(np.cumsum(k) - k, k) + 1
    kc = k[corner]
    t = j / (kc + 1.0)
    w_prev = 0.5 * (1.0 - t) ** 2
    w_next = 0.5 * t ** 2
    sample_at = start[corner] + j - 1 + (j > kc // 2)
    put(sample_at, corner - 1, corner, corner + 1, w_prev, 1.0 - w_prev - w_next, w_next)
    strand[sample_at] = guide_strand[corner]
    refined[sample_at] = 1
    # Midpoints of segments (i, i+1), last slot of block i.
    seg = np.flatnonzero(mid)
    mid_at = start[seg + 1] - 1
    half = np.full(seg.shape[0], 0.5)
    put(mid_at, seg, seg + 1, seg, half, half, np.zeros(seg.shape[0]))
    strand[mid_at] = guide_strand[seg]
    refined[mid_at] = 1

    keep = np.ones(total, dtype=np.bool_)
    keep[guide_at[k > 0]] = False
    curve_index = np.flatnonzero(keep).astype(np.int32)
    curve_count = np.add.reduceat(keep.astype(np.int64), start[strand_offset])
    curve_offset = np.concatenate(([0], np.cumsum(curve_count)[:-1]))
    return dict(positions=out[0], velocity=out[1], saturation=out[2], density=out[3],
                strand=strand, refined=refined, curve_index=curve_index,
                curve_offset=curve_offset.astype(np.int32),
                curve_count=curve_count.astype(np.int32))


# ------------------------------------------------------------------------------------------
# The sampler
# ------------------------------------------------------------------------------------------

class AdaptiveSampler:
    """Adaptive Bezier refinement with fixed-capacity output buffers.

    ``backend='numba'`` runs the kernels, ``'numpy'`` the reference (same results, for tests).
    After ``run``: ``wanted``/``refused`` refined particles, ``wanted_corners``/
    ``refused_corners``, ``angle`` (bend angle per guide, degrees), ``accept_k`` (Bezier
    samples per guide, 0 = not refined) and ``was_refined`` (hysteresis state: pass the
    state's ``HairState.was_refined`` so that it carries over with the state).
    """

    def __init__(self, n_guides, n_strands, max_per_segment=4, budget=65536,
                 density_eps=1e-12, backend='numba', was_refined=None):
        if backend not in ('numba', 'numpy'):
            raise ValueError(f"backend must be 'numba' or 'numpy', got {backend!r}")
        self.n_guides = int(n_guides)
        self.n_strands = int(n_strands)
        self.max_per_segment = int(max_per_segment)
        self.budget = int(budget)
        self.density_eps = float(density_eps)
        self.backend = backend
        n, cap = self.n_guides, self.n_guides + self.budget
        # Output buffers: guides + at most `budget` refined particles.
        self.positions = np.zeros((cap, 3))
        self.velocity = np.zeros((cap, 3))
        self.saturation = np.zeros(cap)
        self.density = np.zeros(cap)
        self.strand = np.zeros(cap, dtype=np.uint32)
        self.refined = np.zeros(cap, dtype=np.uint8)
        self.curve_index = np.zeros(cap, dtype=np.int32)
        self.curve_offset = np.zeros(self.n_strands, dtype=np.int32)
        self.curve_count = np.zeros(self.n_strands, dtype=np.int32)
        # Per-guide state and scratch.
        self.was_refined = was_refined if was_refined is not None else np.zeros(
            n, dtype=np.bool_)
        self.angle = np.zeros(n)
        self.want_k = np.zeros(n, dtype=np.int32)
        self.accept_k = np.zeros(n, dtype=np.int32)
        self.order = np.zeros(n, dtype=np.int64)
        self.block_start = np.zeros(n + 1, dtype=np.int64)
        self.curve_start = np.zeros(n + 1, dtype=np.int64)
        self.wanted = 0
        self.refused = 0
        self.wanted_corners = 0
        self.refused_corners = 0

    def reset(self):
        """Forget the hysteresis state (e.g. after a strand reset)."""
        self.was_refined[:] = False

    def run(self, x, v, saturation, density_other, strand_offset, strand_count,
            angle_deg=10.0, hysteresis_deg=2.0, max_per_segment=None, enabled=True,
            density=None, angle_per_particle_deg=None):
        """Refine the guide strands; return a ``HairOutput`` of views into the buffers.

        ``density`` (eq. 3 over all neighbours) is what the output carries and interpolates;
        when omitted, ``density_other`` is used. ``max_per_segment`` defaults to the
        constructor's value, ``angle_per_particle_deg`` to ``angle_deg``.
        """
        if x.shape[0] != self.n_guides or len(strand_count) != self.n_strands:
            raise ValueError('guide or strand count differs from the sampler capacity')
        kmax = self.max_per_segment if max_per_segment is None else int(max_per_segment)
        step = float(angle_deg if angle_per_particle_deg is None else angle_per_particle_deg)
        rho = density_other if density is None else density
        args = (np.ascontiguousarray(x, dtype=np.float64),
                np.ascontiguousarray(v, dtype=np.float64),
                np.ascontiguousarray(saturation, dtype=np.float64),
                np.ascontiguousarray(density_other, dtype=np.float64),
                np.ascontiguousarray(rho, dtype=np.float64),
                np.ascontiguousarray(strand_offset, dtype=np.int32),
                np.ascontiguousarray(strand_count, dtype=np.int32))
        angle_on = float(angle_deg)
        angle_off = float(angle_deg) - float(hysteresis_deg)
        if self.backend == 'numba':
            total, vertices = self._run_numba(*args, angle_on, angle_off, step, kmax,
                                              bool(enabled))
        else:
            total, vertices = self._run_numpy(*args, angle_on, angle_off, step, kmax,
                                              bool(enabled))
        self.wanted_corners = int(np.count_nonzero(self.want_k))
        self.refused_corners = self.wanted_corners - int(np.count_nonzero(self.accept_k))
        return HairOutput(self.positions[:total], self.velocity[:total],
                          self.saturation[:total], self.density[:total],
                          self.strand[:total], self.refined[:total],
                          self.curve_index[:vertices], self.curve_offset, self.curve_count)

    def _run_numba(self, x, v, sat, rho_other, rho, offset, count, angle_on, angle_off, step,
                   kmax, enabled):
        _want_kernel(x, sat, rho_other, offset, count, self.was_refined, angle_on, angle_off,
                     step, kmax, self.density_eps, enabled, self.angle, self.want_k)
        wanted, produced = _select_kernel(self.angle, self.want_k, offset, count, self.budget,
                                          self.order, self.accept_k)
        self.wanted, self.refused = int(wanted), int(wanted - produced)
        total, vertices = _layout_kernel(self.accept_k, offset, count, self.block_start,
                                         self.curve_start, self.curve_offset,
                                         self.curve_count)
        _fill_kernel(x, v, sat, rho, offset, count, self.accept_k, self.block_start,
                     self.curve_start, self.positions, self.velocity, self.saturation,
                     self.density, self.strand, self.refined, self.curve_index,
                     self.was_refined)
        return total, vertices

    def _run_numpy(self, x, v, sat, rho_other, rho, offset, count, angle_on, angle_off, step,
                   kmax, enabled):
        self.angle[:], self.want_k[:] = reference_want(
            x, sat, rho_other, offset, count, self.was_refined, angle_on, angle_off, step,
            kmax, self.density_eps, enabled)
        accept, wanted, produced = reference_select(self.angle, self.want_k, offset, count,
                                                    self.budget)
        self.accept_k[:] = accept
        self.wanted, self.refused = wanted, wanted - produced
        out = reference_fill(x, v, sat, rho, offset, count, self.accept_k)
        total, vertices = out['positions'].shape[0], out['curve_index'].shape[0]
        for name in ('positions', 'velocity', 'saturation', 'density', 'strand', 'refined',
                     'curve_index'):
            getattr(self, name)[:out[name].shape[0]] = out[name]
        self.curve_offset[:] = out['curve_offset']
        self.curve_count[:] = out['curve_count']
        self.was_refined[:] = self.accept_k > 0
        return total, vertices
