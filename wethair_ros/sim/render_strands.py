"""Render strands: many drawn hairs that follow the simulated guides, and gather when wet.

Real-time hair systems simulate a few guide strands and draw many more strands interpolated
from them (TressFX follow hairs, HairWorks, Unity's strand interpolation). Here every guide
gets ``per_guide`` render strands; they are an output of the simulator's state (guide
positions, guide saturation, head pose), never fed back: no collision, no forces, no physics.

Set up once, in the head frame, from the groom's rest shape (seeded, so the same every run):

* a root in a disc of radius ``ROOT_SPREAD`` x (distance to the nearest other guide root)
  around the own guide's root, in the plane of the neighbouring roots (the scalp's tangent
  plane; for a lone guide, or guide roots on a line, the plane across the strand), then,
  when the guide roots lie on the head's collision ellipsoid (the scalp), moved onto it;
* the 3 guide roots nearest to that root (the nearest one is the strand's *clump guide*) and
  the strand's barycentric weights over their triangle (negative ones clamped to 0; a
  degenerate triangle gets inverse-distance weights);
* ``offset``: the root minus the weighted guide roots, so the render root sits exactly where it
  was drawn; ``jitter``: a small random vector that grows from nothing at the root to its full
  length at the tip (dry hair is not perfectly combed); a length up to ``LENGTH_JITTER`` short
  of the guides', in whole segments.

Per step (:func:`build_render_strands`, numba, parallel over chunks of render strands, into
float32 buffers allocated once), point ``k`` of a render strand, with ``u = k / (P - 1)`` (root
0, tip 1) and ``x_i[k]``, ``S_i[k]`` particle ``k`` of its guide ``i`` and that particle's
saturation::

    base     = sum_i w_i x_i[k] + R offset + u R jitter       (R, t: the head pose)
    S        = sum_i w_i S_i[k]
    pull     = clamp(g S (2 - S) u (2 - u), 0, 1)      g = ``render.gather``
    point    = base + pull (x_0[k] - base)

Dry (S = 0) the strands are interpolated between the guides and fill the space between them;
wet they are pulled onto their clump guide ``x_0``, more toward the tips than at the roots
(roots never move: u = 0), keeping ``1 - g`` of their spread at a soaked tip, so a clump keeps
a thickness. Points that end inside the head's collision ellipsoid are pushed out onto it
along the ray from the head centre (grooms that collide with the head only). ``P`` is the
guides' largest particle count; render strand ``r`` has ``curve_count[r] <= P`` points, stored
one strand after the other.

The build computes and stores in float32, the precision RViz and Rerun draw at: half the bytes
of float64 and twice the SIMD lanes; a point is within a few float32 roundings (well under a
micrometre on a head) of the float64 formulas above (:func:`build_render_strands_reference`).
"""

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

ROOT_SPREAD = 0.5        # render roots within this x the nearest-guide distance of their guide
NEIGHBOURS = 8           # guide roots considered around each guide (candidates for the 3)
LENGTH_JITTER = 0.1      # render strands are 0 .. 10 % shorter than their guides
FASTMATH = {'reassoc', 'contract', 'arcp', 'nsz'}   # not nnan / ninf: output finite
TIP_JITTER = 0.25        # tip offset, x the nearest-guide distance (standard deviation)
LONE_SPACING = 0.004     # m: the "nearest-guide distance" of a groom with a single guide
CHUNKS = 64              # the build's chunks of render strands, each by one thread, in order


@dataclass
class RenderOutput:
    """Render strands after a step: views into fixed buffers, valid until the next step.

    The curve fields make it a strand set the marker and Rerun builders read like the guides'
    ``HairOutput``: render strand ``r`` is points ``curve_offset[r] ..`` ``+ curve_count[r]``.
    """

    positions: np.ndarray      # (R * P, 3) float32, strand by strand, root to tip
    saturation: np.ndarray     # (R * P,) float32, interpolated from the guides
    guide: np.ndarray          # (R,) int32, the clump guide of each render strand
    curve_index: np.ndarray    # (R * P,) int32, 0 .. R * P - 1
    curve_offset: np.ndarray   # (R,) int32
    curve_count: np.ndarray    # (R,) int32, all P

    @property
    def count(self):
        """Number of render strand points."""
        return self.positions.shape[0]

    @property
    def n_strands(self):
        """Number of render strands."""
        return self.guide.shape[0]


@njit(cache=True, nogil=True, parallel=True)
def nearest_roots(roots, k, out_index, out_dist):
    """For every root, the indices and distances of its ``k`` nearest other roots, nearest first.

    Brute force (once per groom): 1,000 guides take about a millisecond. Rows with fewer than
    ``k`` other roots end in index -1 at distance inf.
    """
    n = roots.shape[0]
    for a in prange(n):
        for j in range(k):
            out_index[a, j] = -1
            out_dist[a, j] = np.inf
        for b in range(n):
            if b == a:
                continue
            dx = roots[b, 0] - roots[a, 0]
            dy = roots[b, 1] - roots[a, 1]
            dz = roots[b, 2] - roots[a, 2]
            d = np.sqrt(dx * dx + dy * dy + dz * dz)
            if d >= out_dist[a, k - 1]:
                continue
            j = k - 1
            while j > 0 and out_dist[a, j - 1] > d:     # insertion into the sorted row
                out_dist[a, j] = out_dist[a, j - 1]
                out_index[a, j] = out_index[a, j - 1]
                j -= 1
            out_dist[a, j] = d
            out_index[a, j] = b


def _tangent_planes(roots, first_dirs, neighbours):
    """Two unit vectors per guide spanning the plane its render roots are spread in.

    The plane of the guide's root and its neighbouring roots (least squares: the normal is the
    direction of least spread), or, where those roots lie on a line or there are none, the
    plane across the strand's first segment.
    """
    n = roots.shape[0]
    e1 = np.empty((n, 3))
    e2 = np.empty((n, 3))
    for s in range(n):
        nb = neighbours[s][neighbours[s] >= 0]
        normal = first_dirs[s]
        if nb.size >= 2:
            pts = np.vstack([roots[s], roots[nb]])
            eigval, eigvec = np.linalg.eigh(np.cov((pts - pts.mean(axis=0)).T))
            if eigval[1] > 1e-3 * eigval[2]:               # not a line: a real plane
                normal = eigvec[:, 0]
        helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0., 1., 0.])
        u = np.cross(normal, helper)
        u /= np.linalg.norm(u)
        e1[s], e2[s] = u, np.cross(normal, u)
    return e1, e2


def _weights(point, corners):
    """Barycentric weights of ``point`` over the triangle ``corners`` (3, 3), clamped >= 0.

    A degenerate triangle (or fewer than three real corners, marked by NaN rows) gets
    inverse-distance weights instead. The weights sum to 1.
    """
    real = ~np.isnan(corners[:, 0])
    if real.all():
        a, b, c = corners
        v0, v1, v2 = b - a, c - a, point - a
        d00, d01, d11 = v0 @ v0, v0 @ v1, v1 @ v1
        det = d00 * d11 - d01 * d01
        if det > 1e-6 * d00 * d11:
            d20, d21 = v2 @ v0, v2 @ v1
            wb = (d11 * d20 - d01 * d21) / det
            wc = (d00 * d21 - d01 * d20) / det
            w = np.maximum(np.array([1.0 - wb - wc, wb, wc]), 0.0)
            return w / w.sum()
    dist = np.linalg.norm(corners[real] - point, axis=1)
    w = np.zeros(3)
    w[real] = 1.0 / (dist + 1e-6) ** 2
    return w / w.sum()


class RenderStrands:
    """``per_guide`` render strands per guide: set up once, rebuilt by :meth:`build`."""

    def __init__(self, rest_local, strand_offset, strand_count, per_guide, seed=7,
                 scalp_axes=None):
        if per_guide < 1:
            raise ValueError(f'render strands per guide must be >= 1, got {per_guide}')
        rest_local = np.ascontiguousarray(rest_local, dtype=np.float64)
        offsets = np.asarray(strand_offset, dtype=np.int64)
        counts = np.asarray(strand_count, dtype=np.int64)
        n_guides = offsets.shape[0]
        rng = np.random.default_rng(seed)
        roots = rest_local[offsets]
        first = rest_local[offsets + 1] - roots
        first /= np.maximum(np.linalg.norm(first, axis=1, keepdims=True), 1e-12)

        k = max(1, min(NEIGHBOURS, n_guides - 1))
        neighbours = np.full((n_guides, k), -1, dtype=np.int64)
        dist = np.full((n_guides, k), np.inf)
        if n_guides > 1:
            nearest_roots(roots, k, neighbours, dist)
        spacing = dist[:, 0] if n_guides > 1 else np.full(1, LONE_SPACING)
        e1, e2 = _tangent_planes(roots, first, neighbours)

        n = n_guides * per_guide
        own = np.repeat(np.arange(n_guides), per_guide)
        radius = ROOT_SPREAD * spacing[own] * np.sqrt(rng.uniform(size=n))
        angle = rng.uniform(0.0, 2.0 * np.pi, size=n)
        render_roots = roots[own] + radius[:, None] * (np.cos(angle)[:, None] * e1[own]
                                                       + np.sin(angle)[:, None] * e2[own])
        if scalp_axes is not None and np.allclose(
                np.linalg.norm(roots / scalp_axes, axis=1), 1.0, rtol=0.0, atol=1e-6):
            # Guide roots on the scalp ellipsoid: render roots onto it too, as the guides'.
            render_roots /= np.linalg.norm(render_roots / scalp_axes, axis=1)[:, None]
        self.guides = np.empty((n, 3), dtype=np.int32)
        self.weights = np.empty((n, 3))
        padded = np.vstack([roots, np.full((1, 3), np.nan)])   # index -1: no such guide
        for r in range(n):
            s = own[r]
            candidates = np.concatenate(([s], neighbours[s][neighbours[s] >= 0]))
            d = np.linalg.norm(roots[candidates] - render_roots[r], axis=1)
            three = candidates[np.argsort(d, kind='stable')[:3]]
            ids = np.full(3, -1, dtype=np.int64)
            ids[:three.size] = three
            self.weights[r] = _weights(render_roots[r], padded[ids])
            self.guides[r] = np.where(ids >= 0, ids, ids[0])    # unused corners: weight 0
        self.offset = render_roots - np.einsum('rk,rkj->rj', self.weights, roots[self.guides])
        self.jitter = TIP_JITTER * spacing[own][:, None] * rng.standard_normal((n, 3))
        self.root_local = render_roots
        self.points = p = int(counts.max())
        # Length jitter in whole segments: a strand ends up to LENGTH_JITTER short of its
        # guides' tip (its points are the guides' first ones; nothing to resample).
        drop = np.floor(LENGTH_JITTER * (p - 1) * rng.uniform(size=n) + 0.5).astype(np.int32)
        count = np.maximum(p - drop, 2).astype(np.int32)
        first = (np.cumsum(count) - count).astype(np.int32)
        total = int(count.sum())
        u = np.arange(p) / (p - 1)
        self._along = u.astype(np.float32)                  # u of point k
        self._taper = (u * (2.0 - u)).astype(np.float32)    # u (2 - u): the pull's profile
        self._guides_t = self._guide_scratch(rest_local.shape[0])
        self.output = RenderOutput(
            positions=np.zeros((total, 3), dtype=np.float32),
            saturation=np.zeros(total, dtype=np.float32),
            guide=self.guides[:, 0].copy(), curve_index=np.arange(total, dtype=np.int32),
            curve_offset=first, curve_count=count)

    @classmethod
    def for_state(cls, state, per_guide, seed=7, scalp_axes=None):
        """Render strands of a :class:`~wethair_ros.sim.state.HairState`'s groom."""
        return cls(state.rest_local, state.strand_offset, state.strand_count, per_guide, seed,
                   scalp_axes)

    @property
    def n_strands(self):
        """Number of render strands."""
        return self.guides.shape[0]

    @staticmethod
    def _guide_scratch(particles):
        """Rows x, y, z (from the head centre) and saturation of the guide particles."""
        return np.empty((4, particles), dtype=np.float32)

    def build(self, x, saturation, strand_offset, strand_count, rotation, translation,
              collision_axes, collide, gather):
        """Rebuild every render strand from the guides' positions and saturation."""
        out = self.output
        if self._guides_t.shape[1] != x.shape[0]:   # another particle count: not at a step
            self._guides_t = self._guide_scratch(x.shape[0])
        build_render_strands(x, saturation, strand_offset, strand_count, self.guides,
                             self.weights, self.offset, self.jitter, out.curve_offset,
                             out.curve_count, self._along, self._taper,
                             np.ascontiguousarray(rotation, dtype=np.float64),
                             np.ascontiguousarray(translation, dtype=np.float64),
                             np.ascontiguousarray(collision_axes, dtype=np.float64),
                             bool(collide), float(gather), self._guides_t, out.positions,
                             out.saturation)
        return out


@njit(cache=True, nogil=True, inline='always')
def _render_point(xs, ys, zs, saturation, a0, a1, a2, w0, w1, w2, ox, oy, oz, pull_gain,
                  quadric, centre, limit, out_flat, out_sat, j):
    """Point ``j`` of a render strand, from the guides' particles ``a0, a1, a2``, in float32.

    ``xs, ys, zs`` are the guides' coordinates from the head centre ``centre``, ``o`` the
    strand's offsets at this point, ``pull_gain`` gather x u (2 - u). The point is pulled,
    then pushed out of the head when ``d^T Q d`` is below 1 and ``limit`` (0: never);
    ``quadric`` is ``Q`` as (xx, 2 xy, 2 xz, yy, 2 yz, zz). Branch free and on unsigned indices
    (no wraparound tests), so the loop over a strand's points vectorises; ``out_flat`` is the
    positions flattened.
    """
    cx = xs[a0]
    cy = ys[a0]
    cz = zs[a0]
    bx = ox + w0 * cx + w1 * xs[a1] + w2 * xs[a2]
    by = oy + w0 * cy + w1 * ys[a1] + w2 * ys[a2]
    bz = oz + w0 * cz + w1 * zs[a1] + w2 * zs[a2]
    s = w0 * saturation[a0] + w1 * saturation[a1] + w2 * saturation[a2]
    pull = min(max(pull_gain * s * (np.float32(2.0) - s), np.float32(0.0)), np.float32(1.0))
    dx = bx + pull * (cx - bx)
    dy = by + pull * (cy - by)
    dz = bz + pull * (cz - bz)
    qxx, qxy, qxz, qyy, qyz, qzz = quadric
    inside = dx * (qxx * dx + qxy * dy + qxz * dz) + dy * (qyy * dy + qyz * dz) + qzz * dz * dz
    tiny = np.float32(1e-18)
    push = (inside > tiny) & (inside < limit)       # onto the ellipsoid, along the ray
    scale = np.float32(1.0) / np.sqrt(max(inside, tiny)) if push else np.float32(1.0)
    i = np.uint64(3) * j
    out_flat[i] = centre[0] + dx * scale
    out_flat[i + np.uint64(1)] = centre[1] + dy * scale
    out_flat[i + np.uint64(2)] = centre[2] + dz * scale
    out_sat[j] = s


@njit(cache=True, nogil=True, inline='always')
def _quadric_entry(rot, axes, a, b):
    """Entry ``(a, b)`` of ``Q = R diag(1 / axes^2) R^T``, doubled off the diagonal, float32."""
    entry = 0.0
    for c in range(3):
        entry += rot[a, c] * rot[b, c] / (axes[c] * axes[c])
    return np.float32(entry if a == b else 2.0 * entry)


@njit(cache=True, nogil=True, parallel=True, fastmath=FASTMATH)
def build_render_strands(x, saturation, strand_offset, strand_count, guides, weights, offset,
                         jitter, out_offset, out_count, along, taper, rot, trans, axes,
                         collide, gather, guides_t, out_pos, out_sat):
    """Render strand points from the guides (formulas in the module docstring), in float32.

    Point ``k`` reads particle ``k`` of each guide (``min(k, count - 1)``: a shorter guide
    ends at its tip), so there is no resampling along the strands: three weighted sums per
    point, the pull, and the head test ``d^T Q d < 1`` (``d`` from the head centre, ``Q = R
    diag(1 / axes^2) R^T``). ``guides_t`` (4, particles) is scratch: the guide positions from
    the head centre and the saturation, transposed, so a strand reads each contiguously. Up to
    the shortest of its three guides a strand needs no clamping (all of it when the guides
    have equal counts). ``along`` and ``taper`` hold ``u`` and ``u (2 - u)`` of each point.
    """
    for i in prange(x.shape[0]):
        guides_t[0, i] = x[i, 0] - trans[0]
        guides_t[1, i] = x[i, 1] - trans[1]
        guides_t[2, i] = x[i, 2] - trans[2]
        guides_t[3, i] = saturation[i]
    out_flat = out_pos.reshape(-1)
    xs = guides_t[0]
    ys = guides_t[1]
    zs = guides_t[2]
    ss = guides_t[3]
    quadric = (_quadric_entry(rot, axes, 0, 0), _quadric_entry(rot, axes, 0, 1),
               _quadric_entry(rot, axes, 0, 2), _quadric_entry(rot, axes, 1, 1),
               _quadric_entry(rot, axes, 1, 2), _quadric_entry(rot, axes, 2, 2))
    centre = (np.float32(trans[0]), np.float32(trans[1]), np.float32(trans[2]))
    limit = np.float32(1.0 if collide else 0.0)
    pull_gain = np.float32(gather)
    points = np.uint64(along.shape[0])
    n = guides.shape[0]
    for c in prange(CHUNKS):
        lo, hi = c * n // CHUNKS, (c + 1) * n // CHUNKS
        if lo == hi:
            continue
        chunk_end = np.uint64(out_offset[hi - 1] + out_count[hi - 1])
        for r in range(lo, hi):
            # The head-frame offsets in the world: rotated by the head, once per strand.
            ox = rot[0, 0] * offset[r, 0] + rot[0, 1] * offset[r, 1] + rot[0, 2] * offset[r, 2]
            oy = rot[1, 0] * offset[r, 0] + rot[1, 1] * offset[r, 1] + rot[1, 2] * offset[r, 2]
            oz = rot[2, 0] * offset[r, 0] + rot[2, 1] * offset[r, 1] + rot[2, 2] * offset[r, 2]
            jx = rot[0, 0] * jitter[r, 0] + rot[0, 1] * jitter[r, 1] + rot[0, 2] * jitter[r, 2]
            jy = rot[1, 0] * jitter[r, 0] + rot[1, 1] * jitter[r, 1] + rot[1, 2] * jitter[r, 2]
            jz = rot[2, 0] * jitter[r, 0] + rot[2, 1] * jitter[r, 1] + rot[2, 2] * jitter[r, 2]
            ox, oy, oz = np.float32(ox), np.float32(oy), np.float32(oz)
            jx, jy, jz = np.float32(jx), np.float32(jy), np.float32(jz)
            g0, g1, g2 = guides[r, 0], guides[r, 1], guides[r, 2]
            w0 = np.float32(weights[r, 0])
            w1 = np.float32(weights[r, 1])
            w2 = np.float32(weights[r, 2])
            s0 = np.uint64(strand_offset[g0])
            s1 = np.uint64(strand_offset[g1])
            s2 = np.uint64(strand_offset[g2])
            e0 = np.uint64(strand_count[g0] - 1)
            e1 = np.uint64(strand_count[g1] - 1)
            e2 = np.uint64(strand_count[g2] - 1)
            first = np.uint64(out_offset[r])
            count = np.uint64(out_count[r])
            plain = min(e0, min(e1, e2)) + np.uint64(1)
            # All P points where they fit in the chunk: those past the strand's end land on the
            # next strands' first points, which those strands (later in this chunk) overwrite.
            # So the vector loop has no scalar remainder, and no chunk writes into another
            # (strands are stored in order: the next one starts at first + count).
            reach = min(plain, min(points, chunk_end - first))
            for k in range(reach):                  # no guide has ended yet
                u = along[k]
                _render_point(xs, ys, zs, ss, s0 + k, s1 + k, s2 + k, w0, w1, w2, ox + u * jx,
                              oy + u * jy, oz + u * jz, pull_gain * taper[k], quadric, centre,
                              limit, out_flat, out_sat, first + k)
            for k in range(min(reach, count), count):   # a guide has ended: its tip
                u = along[k]
                _render_point(xs, ys, zs, ss, s0 + min(k, e0), s1 + min(k, e1), s2 + min(k, e2),
                              w0, w1, w2, ox + u * jx, oy + u * jy, oz + u * jz,
                              pull_gain * taper[k], quadric, centre, limit, out_flat, out_sat,
                              first + k)


def build_render_strands_reference(render, x, saturation, strand_offset, strand_count,
                                   rotation, translation, collision_axes, collide, gather):
    """:func:`build_render_strands` in plain NumPy, for the tests: ``(positions, saturation)``."""
    out = render.output
    n, p = render.n_strands, render.points
    strand = np.repeat(np.arange(n), out.curve_count)
    k = np.arange(out.count) - np.repeat(out.curve_offset, out.curve_count)
    u = (k / (p - 1))[:, None]
    rot = np.asarray(rotation, dtype=np.float64)
    guides = render.guides[strand]                                     # (K, 3)
    index = (np.asarray(strand_offset)[guides]
             + np.minimum(k[:, None], np.asarray(strand_count)[guides] - 1))
    w = render.weights[strand]
    base = (np.einsum('ki,kij->kj', w, x[index]) + render.offset[strand] @ rot.T
            + u * (render.jitter[strand] @ rot.T))
    s = np.einsum('ki,ki->k', w, saturation[index])
    pull = np.clip(gather * s * (2.0 - s) * u[:, 0] * (2.0 - u[:, 0]), 0.0, 1.0)[:, None]
    q = base + pull * (x[index[:, 0]] - base)
    if collide:
        d = q - translation
        inside = np.sum((d @ rot / collision_axes) ** 2, axis=1)
        push = (inside > 1e-18) & (inside < 1.0)
        q[push] = translation + d[push] / np.sqrt(inside[push])[:, None]
    return q, s
