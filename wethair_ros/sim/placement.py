"""Putting a groom from a file on the simulator's head: up axis, scale, fit, sampling.

A groom file (``.hair``, USD) holds strands in its own units, axes and place. The simulator
needs them in the head frame (REP-103: metres, x forward, y left, z up, the head's centre at
the origin), roots on the head's collision surface (the ellipsoid plus the hair radius) and
nothing inside the head. Steps, in this order:

1. ``up_axis``: a proper rotation that takes the file's up axis (``+x`` .. ``-z``) to +z
   (:func:`up_rotation`);
2. ``fit``: ``head`` fits an ellipsoid of the head's proportions to the roots (a least-squares
   sphere fit in coordinates divided by the head's axis ratios), then scales the groom
   uniformly and moves it so that this ellipsoid becomes the collision surface; each strand is
   then shifted along the ray from the centre so its root lies on the surface (the fit's
   residual). ``none`` takes the file as given: ``scale`` metres per file unit, then
   ``offset`` metres;
3. (``groom.sampled_groom``) every strand gets particles ``segment_length`` apart along its
   arc (at least 3, at most 256), or a fixed count;
4. :func:`push_out`: particles (not roots) inside the collision surface go onto it.

:class:`Placement` reports what was done and how far the roots were from the head, for the
node's start-up log and its warning. ROS-free.
"""

from dataclasses import dataclass

import numpy as np

UP_AXES = ('+x', '-x', '+y', '-y', '+z', '-z')
FITS = ('head', 'none')
MIN_PARTICLES, MAX_PARTICLES = 3, 256
WARN_HAIR_RADII = 3.0      # roots further than this many hair radii from the head: warn
# An (n x 3) cloud of roots is "flat" when its thinnest spread is below this fraction of the
# widest: no sphere is determined by it.
FLAT = 1e-3


def up_rotation(up_axis):
    """The rotation matrix that takes file axis ``up_axis`` ('+x' .. '-z') to +z.

    ``+a`` is a cyclic permutation (file a -> z, a+1 -> x, a+2 -> y), so ``+y`` takes a Y-up
    file facing +z to x forward, y left, z up; ``-a`` adds a half turn about x.
    """
    if up_axis not in UP_AXES:
        raise ValueError(f"up axis must be one of {', '.join(UP_AXES)}, got {up_axis!r}")
    a = 'xyz'.index(up_axis[1])
    rot = np.zeros((3, 3))
    for head_axis, file_axis in enumerate(((a + 1) % 3, (a + 2) % 3, a)):
        rot[head_axis, file_axis] = 1.0
    if up_axis[0] == '-':
        rot = np.diag([1.0, -1.0, -1.0]) @ rot
    return rot


def fit_sphere(points):
    """Centre and radius of the least-squares sphere through ``points`` (n, 3).

    Solves ``|p|^2 = 2 c.p + (r^2 - |c|^2)`` linearly (in coordinates centred on the mean, for
    conditioning). Raises ``ValueError`` when the points do not determine a sphere (fewer
    than 4, or all on one plane).
    """
    points = np.asarray(points, dtype=np.float64)
    if points.shape[0] < 4:
        raise ValueError(f'{points.shape[0]} root(s): a sphere needs at least 4')
    mean = points.mean(axis=0)
    q = points - mean
    spread = np.linalg.svd(q, compute_uv=False)
    if spread[0] == 0.0 or spread[2] < FLAT * spread[0]:
        raise ValueError('the roots lie on one plane (or line), so no head is determined '
                         'by them')
    a = np.column_stack([2.0 * q, np.ones(len(q))])
    sol = np.linalg.lstsq(a, np.einsum('ij,ij->i', q, q), rcond=None)[0]
    centre = sol[:3]
    radius = np.sqrt(sol[3] + centre.dot(centre))
    if not np.isfinite(radius) or radius <= 0.0:
        raise ValueError('the roots do not outline a sphere')
    return centre + mean, float(radius)


def surface_distance(points, axes):
    """Signed distance (m) of ``points`` to the ellipsoid of semi-axes ``axes``.

    Measured along the ray from its centre (exact for a sphere); positive outside.
    """
    points = np.asarray(points, dtype=np.float64)
    norm = np.linalg.norm(points, axis=1)
    scaled = np.linalg.norm(points / axes, axis=1)
    return np.where(scaled > 0.0, norm * (1.0 - 1.0 / np.maximum(scaled, 1e-300)), -axes.min())


def _onto_surface(points, axes):
    """``points`` moved along the ray from the centre onto the ellipsoid ``axes``."""
    scaled = np.linalg.norm(points / axes, axis=1, keepdims=True)
    return points / np.maximum(scaled, 1e-300)


@dataclass
class Placement:
    """What :func:`place` did to a file groom, and how well the roots met the head."""

    fit: str
    scale: float                 # metres per file unit applied
    offset: np.ndarray           # metres, added after scaling and rotation
    up_axis: str
    root_distance: np.ndarray    # signed distance of every root to the collision surface, m
    pushed_out: int              # non-root particles that were inside the head
    hair_radius: float
    fitted_radius: float = float('nan')   # the roots' sphere in file units (fit 'head')

    @property
    def off_head(self):
        """Roots further than ``WARN_HAIR_RADII`` hair radii from the head surface."""
        return int(np.count_nonzero(np.abs(self.root_distance)
                                    > WARN_HAIR_RADII * self.hair_radius))

    def describe(self):
        """One line: the fit applied and the roots' distance to the head (median and worst)."""
        d = np.abs(self.root_distance)
        off = ', '.join(f'{v:+.4f}' for v in self.offset)
        if self.fit == 'head':
            fit = (f'fit head: the roots fit a head of radius {self.fitted_radius:.4g} file '
                   'units')
            distance = 'roots to the head surface before each strand was moved onto it'
        else:
            fit, distance = 'fit none', 'roots to the head surface'
        return (f'{fit}; scale {self.scale:.4g} m per unit, up {self.up_axis}, offset ({off}) m;'
                f' {distance}: median {_length(np.median(d))}, worst {_length(d.max())};'
                f' {self.pushed_out} particle(s) moved out of the head')


def _length(metres):
    return f'{1e3 * metres:.1f} mm' if metres < 1.0 else f'{metres:.2f} m'


def place(strands, head_axes, hair_radius, fit='head', scale=1.0, offset=(0.0, 0.0, 0.0),
          up_axis='+z'):
    """Strands (a list of (n_i, 3) arrays in file units, root first) in the head frame.

    ``head_axes`` are the head ellipsoid's semi-axes (m); roots go on the collision surface
    ``head_axes + hair_radius``. Returns ``(strands in metres, Placement)``. Raises
    ``ValueError`` when ``fit='head'`` and the roots determine no head.
    """
    if fit not in FITS:
        raise ValueError(f"fit must be one of {', '.join(FITS)}, got {fit!r}")
    rot = up_rotation(up_axis)
    strands = [np.asarray(s, dtype=np.float64) @ rot.T for s in strands]
    axes = np.asarray(head_axes, dtype=np.float64) + hair_radius
    roots = np.array([s[0] for s in strands])
    fitted_radius = float('nan')
    if fit == 'head':
        ratio = axes / axes[2]
        try:
            centre, fitted_radius = fit_sphere(roots / ratio)
        except ValueError as e:
            raise ValueError(f'groom.file_fit head: {e}; place the groom with '
                             'groom.file_fit none, groom.file_scale and groom.file_offset') \
                from None
        scale = axes[2] / fitted_radius
        offset = -scale * centre * ratio
    offset = np.asarray(offset, dtype=np.float64).reshape(3)
    strands = [scale * s + offset for s in strands]
    roots = np.array([s[0] for s in strands])
    distance = surface_distance(roots, axes)
    if fit == 'head':      # the fit's residual: each strand slides so its root is on the head
        shift = _onto_surface(roots, axes) - roots
        strands = [s + d for s, d in zip(strands, shift)]
    return strands, Placement(fit, float(scale), offset, up_axis, distance, 0,
                              float(hair_radius), fitted_radius)


def push_out(points, is_root, axes):
    """Move particles (not roots) inside the ellipsoid ``axes`` onto it, in place; how many."""
    inside = (np.linalg.norm(points / axes, axis=1) < 1.0) & ~is_root
    points[inside] = _onto_surface(points[inside], axes) * (1.0 + 1e-9)
    return int(np.count_nonzero(inside))


def strand_length(points):
    """Arc length of the polyline ``points`` (n, 3)."""
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def particle_count(length, segment_length):
    """Particles for a strand of ``length`` m at ``segment_length`` spacing (3 .. 256)."""
    return int(min(MAX_PARTICLES, max(MIN_PARTICLES, round(length / segment_length) + 1)))
