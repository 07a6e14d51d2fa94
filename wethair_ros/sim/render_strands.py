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

Per step (:func:`build_render_strands`, numba, parallel over render strands, into buffers
allocated once), point ``k`` of a render strand, with ``u = k / (P - 1)`` (root 0, tip 1) and
``x_i[k]``, ``S_i[k]`` particle ``k`` of its guide ``i`` and that particle's saturation::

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


@dataclass
class RenderOutput:
    """Render strands after a step: views into fixed buffers, valid until the next step.

    The curve fields make it a strand set the marker and Rerun builders read like the guides'
    ``HairOutput``: render strand ``r`` is points ``curve_offset[r] ..`` ``+ curve_count[r]``.
    """

    positions: np.ndarray      # (R * P, 3) float64, strand by strand, root to tip
    saturation: np.ndarray     # (R * P,) float64, interpolated from the guides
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


@njit(cache=True, parallel=True)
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
        self._xs = np.empty((3, rest_local.shape[0]))     # scratch: the guides, transposed
        self.output = RenderOutput(
            positions=np.zeros((total, 3)), saturation=np.zeros(total),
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

    def build(self, x, saturation, strand_offset, strand_count, rotation, translation,
              collision_axes, collide, gather):
        """Rebuild every render strand from the guides' positions and saturation."""
        out = self.output
        if self._xs.shape[1] != x.shape[0]:         # another particle count: not at a step
            self._xs = np.empty((3, x.shape[0]))
        build_render_strands(x, saturation, strand_offset, strand_count, self.guides,
                             self.weights, self.offset, self.jitter, out.curve_offset,
                             out.curve_count, np.ascontiguousarray(rotation, dtype=np.float64),
                             np.ascontiguousarray(translation, dtype=np.float64),
                             np.ascontiguousarray(collision_axes, dtype=np.float64),
                             bool(collide), float(gather), self.points, self._xs,
                             out.positions, out.saturation)
        return out


@njit(cache=True, inline='always')
def _render_point(xs, ys, zs, saturation, a0, a1, a2, w0, w1, w2, ox, oy, oz, u, gather, rot,
                  trans, ia0, ia1, ia2, limit, out_flat, out_sat, j):
    """Point ``j`` of a render strand, from the guides' particles ``a0, a1, a2``.

    The particles weighted, plus the offsets ``o``, pulled, and pushed out of the head when
    inside it and below ``limit`` (0: never).

    Branch free and on unsigned indices (no wraparound tests), so the loop over a strand's
    points vectorises: ``xs, ys, zs`` are the guides' coordinates, ``out_flat``
    the positions flattened.
    """
    cx = xs[a0]
    cy = ys[a0]
    cz = zs[a0]
    bx = ox + w0 * cx + w1 * xs[a1] + w2 * xs[a2]
    by = oy + w0 * cy + w1 * ys[a1] + w2 * ys[a2]
    bz = oz + w0 * cz + w1 * zs[a1] + w2 * zs[a2]
    s = w0 * saturation[a0] + w1 * saturation[a1] + w2 * saturation[a2]
    pull = min(max(gather * s * (2.0 - s) * u * (2.0 - u), 0.0), 1.0)
    qx = bx + pull * (cx - bx)
    qy = by + pull * (cy - by)
    qz = bz + pull * (cz - bz)
    dx = qx - trans[0]
    dy = qy - trans[1]
    dz = qz - trans[2]
    # Head frame R^T (q - t), scaled by the semi-axes: inside when below 1.
    lx = (rot[0, 0] * dx + rot[1, 0] * dy + rot[2, 0] * dz) * ia0
    ly = (rot[0, 1] * dx + rot[1, 1] * dy + rot[2, 1] * dz) * ia1
    lz = (rot[0, 2] * dx + rot[1, 2] * dy + rot[2, 2] * dz) * ia2
    inside = lx * lx + ly * ly + lz * lz
    scale = 1.0 / np.sqrt(max(inside, 1e-18))
    push = (inside > 1e-18) & (inside < limit)      # onto the ellipsoid, along the ray
    i = np.uint64(3) * j
    out_flat[i] = trans[0] + dx * scale if push else qx
    out_flat[i + np.uint64(1)] = trans[1] + dy * scale if push else qy
    out_flat[i + np.uint64(2)] = trans[2] + dz * scale if push else qz
    out_sat[j] = s


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def build_render_strands(x, saturation, strand_offset, strand_count, guides, weights, offset,
                         jitter, out_offset, out_count, rot, trans, axes, collide, gather,
                         points, xs, out_pos, out_sat):
    """Render strand points from the guides (formulas in the module docstring).

    Point ``k`` reads particle ``k`` of each guide (``min(k, count - 1)``: a shorter guide
    ends at its tip), so there is no resampling along the strands: three weighted sums per
    point, the pull, and the head test. ``xs`` (3, particles) is scratch: the guide positions
    transposed, so a strand reads each coordinate contiguously. Up to the shortest of its
    three guides a strand needs no clamping (all of it when the guides have equal counts).
    """
    for i in prange(x.shape[0]):
        xs[0, i] = x[i, 0]
        xs[1, i] = x[i, 1]
        xs[2, i] = x[i, 2]
    out_flat = out_pos.reshape(-1)
    X = xs[0]
    Y = xs[1]
    Z = xs[2]
    ia0 = 1.0 / axes[0]
    ia1 = 1.0 / axes[1]
    ia2 = 1.0 / axes[2]
    limit = 1.0 if collide else 0.0
    step = 1.0 / (points - 1)
    for r in prange(guides.shape[0]):
        # The head-frame offsets in the world: rotated by the head, once per strand.
        ox = rot[0, 0] * offset[r, 0] + rot[0, 1] * offset[r, 1] + rot[0, 2] * offset[r, 2]
        oy = rot[1, 0] * offset[r, 0] + rot[1, 1] * offset[r, 1] + rot[1, 2] * offset[r, 2]
        oz = rot[2, 0] * offset[r, 0] + rot[2, 1] * offset[r, 1] + rot[2, 2] * offset[r, 2]
        jx = rot[0, 0] * jitter[r, 0] + rot[0, 1] * jitter[r, 1] + rot[0, 2] * jitter[r, 2]
        jy = rot[1, 0] * jitter[r, 0] + rot[1, 1] * jitter[r, 1] + rot[1, 2] * jitter[r, 2]
        jz = rot[2, 0] * jitter[r, 0] + rot[2, 1] * jitter[r, 1] + rot[2, 2] * jitter[r, 2]
        g0, g1, g2 = guides[r, 0], guides[r, 1], guides[r, 2]
        w0, w1, w2 = weights[r, 0], weights[r, 1], weights[r, 2]
        s0 = np.uint64(strand_offset[g0])
        s1 = np.uint64(strand_offset[g1])
        s2 = np.uint64(strand_offset[g2])
        e0 = np.uint64(strand_count[g0] - 1)
        e1 = np.uint64(strand_count[g1] - 1)
        e2 = np.uint64(strand_count[g2] - 1)
        first = np.uint64(out_offset[r])
        count = np.uint64(out_count[r])
        plain = min(count, min(e0, min(e1, e2)) + np.uint64(1))
        u = 0.0
        for k in range(plain):                      # no guide has ended yet
            _render_point(X, Y, Z, saturation, s0 + k, s1 + k, s2 + k, w0, w1, w2, ox + u * jx,
                          oy + u * jy, oz + u * jz, u, gather, rot, trans, ia0, ia1, ia2,
                          limit, out_flat, out_sat, first + k)
            u += step
        for k in range(plain, count):               # a guide has ended: its tip
            u = k * step
            _render_point(X, Y, Z, saturation, s0 + min(k, e0), s1 + min(k, e1), s2 + min(k, e2),
                          w0, w1, w2, ox + u * jx, oy + u * jy, oz + u * jz, u, gather, rot,
                          trans, ia0, ia1, ia2, limit, out_flat, out_sat, first + k)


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
