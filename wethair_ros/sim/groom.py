"""Grooms: the rest shape of every strand, in the head frame.

A groom is ``(rest_local, strand_offset, strand_count)``: particle positions in the head frame,
root first, strand by strand. Four sources: the paper's two-strand scene (figs. 3 and 4), a
scalp cap of strands rooted on a Fibonacci lattice, a bundle hanging free from a disc of roots
under the head (the scene of figure 5), and groom files: Cem Yuksel's ``.hair`` (``hairfile``)
and USD ``BasisCurves`` (``usdfile``), put on the head by ``placement``.
"""

import math
from dataclasses import dataclass
import os
from typing import Optional

import numpy as np

from . import placement as placing


@dataclass
class Groom:
    """Rest shape of all strands in the head frame."""

    rest_local: np.ndarray      # (N, 3)
    strand_offset: np.ndarray   # (S,) int32
    strand_count: np.ndarray    # (S,) int32
    collide_with_head: bool = True
    placement: Optional[placing.Placement] = None   # file grooms: how they were put on the head

    @property
    def n_strands(self):
        """Number of strands."""
        return len(self.strand_count)


def uniform_layout(n_strands, m):
    """Offsets and counts of ``n_strands`` strands of ``m`` particles each."""
    counts = np.full(n_strands, m, dtype=np.int32)
    offsets = (np.arange(n_strands, dtype=np.int32) * m).astype(np.int32)
    return offsets, counts


def two_strands(particles=9, length=0.25, gap=0.006, root_height=0.0):
    """The paper's scene of figs. 3 and 4: two parallel strands hanging from a bar.

    The roots sit ``gap`` apart on the x axis of the head frame; there is no head to collide
    with (the paper's scene has none), so ``collide_with_head`` is False.
    """
    z = root_height - np.linspace(0.0, length, particles)
    strands = [np.column_stack([np.full(particles, sx), np.zeros(particles), z])
               for sx in (-gap / 2, gap / 2)]
    offsets, counts = uniform_layout(2, particles)
    return Groom(np.concatenate(strands), offsets, counts, collide_with_head=False)


def fibonacci_cap(n, cap_angle_deg):
    """``n`` unit vectors spread evenly over the cap within ``cap_angle_deg`` of +z."""
    cos_max = np.cos(np.radians(cap_angle_deg))
    k = np.arange(n) + 0.5
    cos_theta = 1.0 - k / n * (1.0 - cos_max)          # equal-area bands
    sin_theta = np.sqrt(np.maximum(0.0, 1.0 - cos_theta ** 2))
    phi = k * np.pi * (3.0 - np.sqrt(5.0))             # golden angle
    return np.column_stack([sin_theta * np.cos(phi), sin_theta * np.sin(phi), cos_theta])


def _norm(v):
    """Length of a 3-vector; bitwise ``np.linalg.norm(v)`` (``sqrt(v . v)``) without its overhead.

    The grooms grow point by point in Python, where ``np.linalg.norm``'s overhead per call was
    a large part of the node's start-up on a large scalp.
    """
    return math.sqrt(v.dot(v))


def _perpendicular_frame(d):
    """Two unit vectors orthogonal to unit vector ``d`` and to each other."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(d[2]) > 0.9 else np.array([0.0, 0.0, 1.0])
    u = np.cross(d, helper)
    u /= _norm(u)
    return u, np.cross(d, u)


def _grow_strand(root, normal, semi_axes, length, m, rng, lift=0.35, droop_per_m=12.0):
    """Grow one strand from ``root`` along the scalp and down.

    It leaves the scalp at a small angle (``lift``), is combed down the head, pulled toward -z
    and kept outside the head ellipsoid (the rest shape must not start in collision).
    """
    seg = length / (m - 1)
    down = np.array([0.0, 0.0, -1.0])
    comb = down - np.dot(down, normal) * normal          # down the head, along the scalp
    if _norm(comb) < 1e-6:                      # at the crown: comb outward
        comb = np.array([normal[0], normal[1], 0.0]) + 1e-3 * rng.standard_normal(3)
        comb[2] = 0.0
    comb /= _norm(comb)
    d = lift * normal + comb + 0.1 * rng.standard_normal(3)
    d /= _norm(d)
    droop = droop_per_m * seg
    pts = np.empty((m, 3))
    pts[0] = root
    for i in range(1, m):
        d = d + droop * down
        d /= _norm(d)
        q = pts[i - 1] + seg * d
        for _ in range(50):               # slide along the head instead of into it
            s = _norm(q / semi_axes)
            if s >= 1.0:
                break
            d = q / s - pts[i - 1]
            d /= _norm(d)
            q = pts[i - 1] + seg * d
        # Leave a small gap so that the rest shape is not in contact everywhere.
        q = q * max(1.0, 1.002 / max(_norm(q / semi_axes), 1e-12))
        d = (q - pts[i - 1]) / _norm(q - pts[i - 1])
        pts[i] = pts[i - 1] + seg * d
        pts[i] = pts[i] / min(1.0, _norm(pts[i] / semi_axes))
    return pts


def _add_curl(pts, radius, turns):
    """Wind a helix of ``radius`` around the strand's centreline (root stays put)."""
    m = len(pts)
    out = pts.copy()
    t = np.linspace(0.0, 1.0, m)
    for i in range(1, m):
        d = pts[min(i + 1, m - 1)] - pts[i - 1]
        d /= _norm(d)
        u, w = _perpendicular_frame(d)
        phi = 2.0 * np.pi * turns * t[i]
        ramp = min(1.0, 4.0 * t[i])           # grow the curl in, so the root is not kinked
        out[i] = pts[i] + ramp * radius * (np.cos(phi) * u + np.sin(phi) * w - u)
    return out


def scalp_cap(n_strands, particles, length, head_radius, scale_x=1.0, scale_y=1.0,
              cap_angle_deg=110.0, hair_radius=0.001, curl_radius=0.0, curl_turns=3.0, seed=7):
    """Strands rooted on an ellipsoidal cap (Fibonacci lattice), combed down, seeded."""
    rng = np.random.default_rng(seed)
    semi = head_radius * np.array([scale_x, scale_y, 1.0])
    collide = semi + hair_radius                     # the surface hair particles touch
    dirs = fibonacci_cap(n_strands, cap_angle_deg)
    strands = []
    for dvec in dirs:
        root = dvec / _norm(dvec / collide)     # on the collision surface
        normal = root / collide ** 2
        normal /= _norm(normal)
        strand_len = length * (1.0 + 0.05 * rng.uniform(-1.0, 1.0))
        pts = _grow_strand(root, normal, collide * (1.0 + 1e-6), strand_len, particles, rng)
        if curl_radius > 0.0:
            pts = _add_curl(pts, curl_radius, curl_turns)
        strands.append(pts)
    offsets, counts = uniform_layout(n_strands, particles)
    return Groom(np.concatenate(strands), offsets, counts, collide_with_head=True)


def bundle(n_strands, particles, length, head_radius, disc_radius=0.02, hair_radius=0.001,
           seed=7):
    """Strands hanging straight down from a disc of roots just under the head (a tassel).

    Roots on a sunflower lattice (even spacing) over a horizontal disc of ``disc_radius``
    touching the bottom of the head's collision sphere, so every strand hangs free below the
    head; seeded jitter of a few degrees in direction and +-5 % in length.
    """
    rng = np.random.default_rng(seed)
    k = np.arange(n_strands) + 0.5
    r = disc_radius * np.sqrt(k / n_strands)
    phi = k * np.pi * (3.0 - np.sqrt(5.0))
    z0 = -(head_radius + hair_radius) * 1.002
    strands = []
    for i in range(n_strands):
        d = np.array([0.0, 0.0, -1.0]) + 0.03 * rng.standard_normal(3) * np.array([1, 1, 0])
        d /= _norm(d)
        seg = length * (1.0 + 0.05 * rng.uniform(-1.0, 1.0)) / (particles - 1)
        root = np.array([r[i] * np.cos(phi[i]), r[i] * np.sin(phi[i]), z0])
        strands.append(root + seg * np.arange(particles)[:, None] * d)
    offsets, counts = uniform_layout(n_strands, particles)
    return Groom(np.concatenate(strands), offsets, counts, collide_with_head=True)


def from_config(config):
    """The groom a ``SimConfig`` names (``config.groom.kind`` and the rest of ``groom.*``)."""
    g, head = config.groom, config.head
    m = g.particles_per_strand
    if g.kind == 'two_strands':
        return two_strands(particles=m, length=g.length)
    if g.kind == 'scalp':
        return scalp_cap(g.strands, m, g.length, head.radius, head.scale_x, head.scale_y,
                         g.cap_angle_deg, g.hair_radius, g.curl_radius, g.curl_turns, g.seed)
    if g.kind == 'bundle':
        return bundle(g.strands, m, g.length, head.radius, g.bundle_radius, g.hair_radius,
                      g.seed)
    if is_file(config):
        return file_groom(config)
    raise ValueError(f"unknown groom.kind '{g.kind}'")


def is_file(config):
    """Whether the groom comes from ``groom.file``."""
    return config.groom.kind in ('file', 'usd')


def is_usd(config):
    """Whether the groom is read from a USD file (kind ``usd``, or ``file`` named .usd*)."""
    g = config.groom
    return g.kind == 'usd' or (g.kind == 'file' and g.file.lower().endswith(USD_EXTENSIONS))


USD_EXTENSIONS = ('.usd', '.usda', '.usdc', '.usdz')


def file_groom(config):
    """The groom of ``groom.file`` (.hair or USD), placed on the head and resampled.

    A .hair file's units and up axis are ``groom.file_scale`` and ``groom.file_up_axis``; a
    USD stage carries its own (``metersPerUnit``, ``upAxis``). Then ``groom.file_fit``
    (``placement.place``), at most ``groom.strands`` strands evenly picked, and every strand
    resampled by ``groom.segment_length`` (0: ``groom.particles_per_strand`` each).
    """
    g, head = config.groom, config.head
    if is_usd(config):
        from .usdfile import read_usd_curves
        strands, scale, up_axis = read_usd_curves(g.file)
    else:
        from .hairfile import read_hair
        strands, scale, up_axis = read_hair(g.file), g.file_scale, g.file_up_axis
    axes = head.radius * np.array([head.scale_x, head.scale_y, 1.0])
    placed, placement = placing.place(strands, axes, g.hair_radius, fit=g.file_fit, scale=scale,
                                      offset=g.file_offset, up_axis=up_axis)
    groom = sampled_groom(placed, g.file, g.strands, g.segment_length, g.particles_per_strand,
                          placement)
    is_root = np.zeros(len(groom.rest_local), dtype=bool)
    is_root[groom.strand_offset] = True
    placement.pushed_out = placing.push_out(groom.rest_local, is_root, axes + g.hair_radius)
    return groom


def sampled_groom(strands, path, max_strands, segment_length, particles, placement=None):
    """A ``Groom`` of ``strands`` (metres, head frame), at most ``max_strands`` evenly picked.

    Each strand is resampled by arc length to particles ``segment_length`` apart (3 to 256),
    or to ``particles`` when ``segment_length`` is 0. Strands of zero length are dropped; if
    none is left, ``ValueError`` names ``path``.
    """
    from .hairfile import resample_strand
    if len(strands) > max_strands:
        # Truncation (not rounding) keeps the picks distinct: they are >= 1 apart.
        picks = np.linspace(0, len(strands) - 1, max(int(max_strands), 1)).astype(int)
        strands = [strands[i] for i in picks]
    resampled = []
    for s in strands:
        length = placing.strand_length(s)
        if length > 0.0:
            m = placing.particle_count(length, segment_length) if segment_length > 0 else particles
            resampled.append(resample_strand(s, m))
    if not resampled:
        raise ValueError(f"groom file '{os.fspath(path)}': every strand has zero length")
    counts = np.array([len(s) for s in resampled], dtype=np.int32)
    offsets = (np.cumsum(counts) - counts).astype(np.int32)
    return Groom(np.concatenate(resampled), offsets, counts, collide_with_head=True,
                 placement=placement)
