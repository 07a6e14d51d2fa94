"""Cohesion between wet strands: eqs. 1-2.

Eq. 1, between particles i, j of *different* strands::

    F_ij = -delta * S_mean * U_atten * rho_i * rho_j * C(|x_i - x_j|) * (x_i - x_j) / |x_i - x_j|

Sign: with ``C >= 0`` the force on i points along ``-(x_i - x_j)``, toward j: attraction, as
printed (the Akinci 2013 cohesion force has the same form). ``F_ji = -F_ij``; each particle
sums its own pair terms, computed with bitwise-identical operands from both sides, so the
forces cancel to round-off.

How it moves the hair (``CohesionPass.attract``, every substep, on the predicted positions,
before the minimum distance): one implicit (backward Euler, diagonal) step, ``dx_i = w_i dt^2
F_i / (1 + dt^2 K_i)`` with ``K_i = sum_j k_ij (w_i + w_j)``, ``k_ij = |F_ij| / (r - R)`` and
``w = 1 / m`` (roots 0), plus the drag of the liquid bridges on the wet neighbours' relative
displacement (summed in the same loop, ``_shifted_pull``). An explicit force computed once a
step and held over the substeps made soaked hair ring forever (it adds energy every step, and
at p99 moved a particle 1.3 R in a substep into the minimum-distance projection).

* ``rho``: eq. 3's raw density is dominated by the particle's own strand (5.25 m for a straight
  strand at alpha = 4), so eq. 1 uses ``density.DensityPass.rho_cohesion = density / g``: eq.
  3 divided by the dimensionless kernel sum ``g`` of the groom at rest. Every particle starts
  at ``rho = m`` (kg) and ``rho`` grows in proportion as hair gathers beyond its rest spacing
  (clumps pull harder). The alternative ``reference='isolated'`` (own strand only: ``rho = m``
  for a lone strand) makes a dense scalp start at ``rho ~ 20 m``, i.e. ~400x the cohesion of
  two strands (see ``density``).
* ``S_mean``: ``pair`` (default, Lin 2014): the mean of S_i and S_j, so a dry pair feels
  nothing and cohesion appears where the water is; ``global``: the mean saturation of all
  particles (the paper's wording, "the mean saturation of hair particles").
* ``U_atten``: the paper's damping coefficient for hair under water; here the overall scale,
  in N m^3 / kg^2 (with ``rho`` in kg and ``C`` in 1/m^3 the force is in N). ``U_atten = 5``
  gives two soaked strands 6 mm apart (R = 2 mm, h = 16 mm, delta = 0.08, 32 particles over
  0.25 m) a pull toward each other of 6.8 m/s^2 at m = 1e-4 kg and 13.6 m/s^2 at the soaked
  mass 2e-4 kg (``wetness.mass_gain = 1``): comparable to gravity; the force is linear in
  ``U_atten`` (the default ``U_ATTEN`` is below).

Eq. 2's kernel ``C(r)``, ``R = r_a + r_b``; ``u = q / h``, ``a(u) = (1 - u)^3 u^3`` and the
printed normalisation ``32 / h^9`` (no pi), i.e. ``32 / h^3 * a(q / h)``:

* ``literal``: as printed, ``q = (r + h/2 - R) R / h`` for ``R < r <= h``. ``q`` only spans
  ``(R/2, 3R/2 - R^2/h]``, so ``C`` is small, grows all the way to ``h`` and then jumps to 0:
  the strongest pull sits at the cutoff. Kept for comparison.
* ``shifted`` (default): Akinci 2013's full kernel ``A(q) = a(u)`` for ``u > 1/2``, ``2 a(u) -
  1/64`` for ``u <= 1/2``, moved so that its zero ``q0 = 0.2729 h`` sits at ``R``: ``q = r - R
  + q0``, support ``R < r < R + (1 - q0/h) h``. Zero below ``R`` (overlap, no adhesion), then
  the pull grows in proportion to ``r - R`` (the paper's wording), peaks at ``R + (1/2 - q0/h)
  h`` (5.6 mm for R = 2 mm, h = 16 mm) and falls smoothly to 0 at the cutoff (13.6 mm).
  Continuous at both ends, attractive in between. Akinci's repulsive core (``u < q0/h``) is
  replaced by the hard minimum distance of ``StrandSeparation``.
* ``remapped``: the same ``A(q)`` with ``[R, h]`` mapped linearly onto ``[q0, h]``; continuous
  at both ends too, support ending at ``h``.
* ``shifted_peak``, ``remapped_peak``: the readings with ``q(R) = h/2`` (docs/method.md §2). They
  put Akinci's *peak* at ``R``: ``C`` jumps from 0 to its maximum ``1 / (2 h^3)`` at contact,
  which is exactly where the minimum distance holds particles, so the force flickers between
  0 and its maximum. Available, not recommended.

Two paths (``interactions``): ``CohesionPass`` sums eq. 1 over the pairs, term by term (the
reference); ``VolumeCohesionPass`` takes it from a splatted volume, linear in the hair, as the
gradient of the other strands' wet hair (``volume_cohesion``; docs/physics.md).

Eq. 3 (``density``) visits each pair once, from the particle first in the grid's sorted order,
and adds the term to both particles, into one accumulator row per slice (``neighbours.SLICES``)
so that threads never write the same memory. Eq. 1 evaluates each pair from both sides, every
particle summing its own terms (see ``cohesion_pass`` for why).
"""

import math

import numpy as np
from numba import njit, prange

from .neighbours import FASTMATH, SpatialHash, chunk_range, gather_sorted, sorted_cell_runs
from .volume import axis_overlap_pair, VolumeGrid

LITERAL, SHIFTED, REMAPPED, SHIFTED_PEAK, REMAPPED_PEAK = range(5)
KERNELS = {'literal': LITERAL, 'shifted': SHIFTED, 'remapped': REMAPPED,
           'shifted_peak': SHIFTED_PEAK, 'remapped_peak': REMAPPED_PEAK}
S_MEAN = ('pair', 'global')
# Zero of Akinci's kernel in units of h: 2 (1-u)^3 u^3 = 1/64, i.e. (1-u) u = 2^(-7/3).
Q0 = 0.5 * (1.0 - math.sqrt(1.0 - 4.0 * 2.0 ** (-7.0 / 3.0)))
SLABS = 2                 # z slabs per cell of the cohesion grid: 17 % fewer candidates
U_ATTEN = 0.6             # default U_atten (see the module docstring)
DELTA = 0.08              # the paper's adhesion coefficient


# --- eq. 2 --------------------------------------------------------------------------------
@njit(cache=True, nogil=True, inline='always')
def _cube_bump(u):
    """``(1 - u)^3 u^3``."""
    t = (1.0 - u) * u
    return t * t * t


@njit(cache=True, nogil=True, inline='always')
def _akinci(u, norm):
    """Akinci 2013's cohesion kernel at ``u = q / h``, times ``norm = 32 / h^3``.

    That is the paper's ``32 / h^9`` after taking ``h^6`` out of the polynomial (no pi).
    """
    if u <= 0.0 or u >= 1.0:
        return 0.0
    a = _cube_bump(u)
    if u <= 0.5:
        a = 2.0 * a - 1.0 / 64.0
    return norm * a


@njit(cache=True, nogil=True, inline='always')
def _kernel(code, r, big_r, h, inv_h, norm):
    """``kernel_c`` with ``1 / h`` and ``32 / h^3`` precomputed."""
    if not r > big_r:
        return 0.0                            # overlapping hairs: no adhesion
    if code == SHIFTED:
        return max(_akinci((r - big_r) * inv_h + Q0, norm), 0.0)
    if code == LITERAL:
        if r > h:
            return 0.0
        return norm * _cube_bump((r + 0.5 * h - big_r) * big_r * inv_h * inv_h)
    if code == REMAPPED:
        if r > h:
            return 0.0
        return max(_akinci(Q0 + (r - big_r) * (1.0 - Q0) / (h - big_r), norm), 0.0)
    if code == SHIFTED_PEAK:
        u = (r - big_r) * inv_h + 0.5
        return norm * _cube_bump(u) if u < 1.0 else 0.0
    if r > h:                                 # REMAPPED_PEAK
        return 0.0
    return norm * _cube_bump(0.5 + 0.5 * (r - big_r) / (h - big_r))


@njit(cache=True, nogil=True)
def kernel_c(code, r, big_r, h):
    """Eq. 2's ``C(r)`` in the reading ``code`` (see the module docstring), >= 0."""
    return _kernel(code, r, big_r, h, 1.0 / h, 32.0 / (h * h * h))


def kernel_support(code, big_r, h):
    """Distance beyond which ``C`` is 0."""
    if code == SHIFTED:
        return big_r + (1.0 - Q0) * h
    if code == SHIFTED_PEAK:
        return big_r + 0.5 * h
    return h


def cohesion_kernel(r, big_r, h, reading='shifted'):
    """Eq. 2 in NumPy for arrays ``r`` (and ``big_r``).

    ``reading`` is one of ``KERNELS`` or ``'akinci'`` (Akinci 2013 itself, with its ``1/pi``
    and repulsive core, for plots).
    """
    r = np.asarray(r, dtype=np.float64)
    big_r = np.broadcast_to(np.asarray(big_r, dtype=np.float64), r.shape)

    def bump(q):
        u = q / h
        return np.where((u > 0.0) & (u < 1.0), ((1.0 - u) * u) ** 3, 0.0)

    def akinci(q):
        u = q / h
        a = np.where(u <= 0.5, 2.0 * bump(q) - 1.0 / 64.0, bump(q))
        return np.where((u > 0.0) & (u < 1.0), 32.0 / h ** 3 * a, 0.0)

    beyond = r > big_r
    with np.errstate(divide='ignore', invalid='ignore'):
        if reading == 'akinci':
            return akinci(r) / np.pi
        if reading == 'literal':
            c = 32.0 / h ** 3 * bump((r + 0.5 * h - big_r) * big_r / h) * (r <= h)
        elif reading == 'shifted':
            c = np.maximum(akinci(r - big_r + Q0 * h), 0.0)
        elif reading == 'remapped':
            q = Q0 * h + (r - big_r) * (1.0 - Q0) * h / (h - big_r)
            c = np.maximum(akinci(q), 0.0) * (r <= h)
        elif reading == 'shifted_peak':
            c = 32.0 / h ** 3 * bump(r - big_r + 0.5 * h)
        elif reading == 'remapped_peak':
            c = 32.0 / h ** 3 * bump(0.5 * h + (r - big_r) * 0.5 * h / (h - big_r)) * (r <= h)
        else:
            raise ValueError(f"unknown kernel reading '{reading}'")
    return np.where(beyond, c, 0.0)


# --- eq. 1 --------------------------------------------------------------------------------
@njit(cache=True, nogil=True, fastmath=FASTMATH, error_model='numpy')
def _shifted_pull(xi, yi, zi, ri, si, rhoi, wi, strand_i, ui, vi, wwi, lo, hi, runs, sx, sy, sz,
                  s_strand, s_radius, s_sat, s_rho, s_w, su, sv, sw, inv_h, norm, scale,
                  s_global, inv_support2, rate_dt):
    """Eq. 1 with the ``shifted`` kernel on one particle, and the drag of its liquid bridges.

    Returns ``(F_x, F_y, F_z, K, G_x, G_y, G_z, C)``: ``F = sum_j F_ij``, ``K = sum_j k_ij
    (w_i + w_j)`` with ``k_ij = |F_ij| / (r - R)`` the secant stiffness of the pair's pull
    toward contact (finite: the shifted kernel grows in proportion to ``r - R``), ``G = sum_j
    c_ij (u_j - u_i)`` and ``C = sum_j c_ij`` with ``c_ij = rate_dt S (1 - r^2 / support^2)``
    the bridges' drag on the displacements ``u`` (this substep's so far). The particle's own
    values are passed as scalars. Branch-free so that it vectorises (every candidate is
    evaluated, a mask selects: a NaN partner adds nothing). Not inlined at the numba level:
    that would drop the fast-math flags and the vectorisation.
    """
    pair_mean = s_global < 0.0
    fx = fy = fz = stiff = gx = gy = gz = c_sum = 0.0
    for t in range(runs):
        for kk in range(np.uint64(lo[t]), np.uint64(hi[t])):
            dx = xi - sx[kk]
            dy = yi - sy[kk]
            dz = zi - sz[kk]
            r2 = dx * dx + dy * dy + dz * dz
            r = math.sqrt(r2)
            big_r = ri + s_radius[kk]
            u = (r - big_r) * inv_h + Q0
            b = (1.0 - u) * u
            a = b * b * b
            a = 2.0 * a - 1.0 / 64.0 if u <= 0.5 else a
            s = 0.5 * (si + s_sat[kk]) if pair_mean else s_global
            other = s_strand[kk] != strand_i
            pull = (r > big_r) & (u < 1.0) & (a > 0.0) & other
            magnitude = scale * s * (rhoi * s_rho[kk]) * (norm * a)
            f = -magnitude / r
            fx += f * dx if pull else 0.0
            fy += f * dy if pull else 0.0
            fz += f * dz if pull else 0.0
            stiff += magnitude / (r - big_r) * (wi + s_w[kk]) if pull else 0.0
            w = 1.0 - r2 * inv_support2
            near = (w > 0.0) & other
            c = rate_dt * s * w
            gx += c * (su[kk] - ui) if near else 0.0
            gy += c * (sv[kk] - vi) if near else 0.0
            gz += c * (sw[kk] - wwi) if near else 0.0
            c_sum += c if near else 0.0
    return fx, fy, fz, stiff, gx, gy, gz, c_sum


@njit(cache=True, nogil=True, error_model='numpy')
def _any_pull(k, lo, hi, runs, sx, sy, sz, s_strand, s_radius, s_sat, s_rho, s_w, su, sv, sw,
              code, h, support2, scale, s_global, rate_dt):
    """``_shifted_pull`` in any reading of eq. 2, for sorted particle ``k`` (scalar)."""
    inv_h = 1.0 / h
    norm = 32.0 * inv_h * inv_h * inv_h
    fx = fy = fz = stiff = gx = gy = gz = c_sum = 0.0
    for t in range(runs):
        for kk in range(lo[t], hi[t]):
            dx = sx[k] - sx[kk]
            dy = sy[k] - sy[kk]
            dz = sz[k] - sz[kk]
            r2 = dx * dx + dy * dy + dz * dz
            if not r2 < support2 or s_strand[kk] == s_strand[k]:
                continue                          # too far, or own strand: no cohesion
            s = 0.5 * (s_sat[k] + s_sat[kk]) if s_global < 0.0 else s_global
            c = rate_dt * s * (1.0 - r2 / support2)
            gx += c * (su[kk] - su[k])
            gy += c * (sv[kk] - sv[k])
            gz += c * (sw[kk] - sw[k])
            c_sum += c
            r = math.sqrt(r2)
            big_r = s_radius[k] + s_radius[kk]
            magnitude = scale * s * (s_rho[k] * s_rho[kk]) * _kernel(code, r, big_r, h, inv_h,
                                                                     norm)
            if not magnitude > 0.0:
                continue
            f = -magnitude / r
            fx += f * dx
            fy += f * dy
            fz += f * dz
            stiff += magnitude / (r - big_r) * (s_w[k] + s_w[kk])
    return fx, fy, fz, stiff, gx, gy, gz, c_sum


@njit(cache=True, nogil=True, parallel=True, error_model='numpy')
def cohesion_pass(n, cell_start, entries, sx, sy, sz, inv_cell, inv_slab, slabs, mask,
                  lo_runs, hi_runs, s_strand, s_radius, s_sat, s_rho, s_w, code, h, support,
                  scale, s_global, dt, su, sv, sw, drag, out):
    """Eq. 1 per particle over particles of other strands, as a force or as a displacement.

    ``dt == 0``: ``out[i] = F_i = sum_j F_ij`` (N). ``dt > 0``: ``out[i]`` is the displacement
    of one implicit (backward Euler, diagonal) step of length ``dt`` under those forces,
    ``w_i dt^2 F_i / (1 + dt^2 K_i)`` with ``K_i = sum_j k_ij (w_i + w_j)`` (see
    ``_shifted_pull``): a weak pull (``dt^2 K_i << 1``) moves the particle exactly as eq. 1's
    force would, ``dt^2 F_i / m_i``; a stiff one at most closes the gap to contact, shared by
    inverse mass, so the pull can never throw a particle past its partners. Roots (``w = 0``)
    do not move. Then the drag of the liquid bridges (``drag`` in 1/s, within ``support``):
    the displacement moves toward the neighbours' by ``G / (1 + C)`` (see ``_shifted_pull``),
    summed in the same loop over the candidates.

    Sorted-order inputs ``s_*``, ``out`` (N, 3) by particle id; ``support`` bounds the
    kernel's support for every pair (<= the cell size); ``scale = delta * U_atten``;
    ``s_global < 0`` selects the pair mean of the saturations, else it is ``S_mean``. A dry
    pair (``S_mean = 0``) gives exactly 0. Every particle sums its own terms, so chunks never
    write the same memory. ``F_ij`` and ``F_ji`` come from the same operands (``rho_i rho_j``
    and ``S_i + S_j`` commute exactly), so the forces cancel to round-off. Evaluating each
    pair once and adding it to both particles was no faster: the grid's runs hold ~10
    particles, too few for the pair-once loop to vectorise well, and the evaluation from both
    sides needs no accumulator rows.
    """
    inv_h = 1.0 / h
    norm = 32.0 * inv_h * inv_h * inv_h
    support2 = support * support
    dt2 = dt * dt
    rate_dt = drag * dt
    chunks = lo_runs.shape[0]
    for c in prange(chunks):
        k0, k1 = chunk_range(c, n, chunks)
        lo = lo_runs[c]
        hi = hi_runs[c]
        runs = 0
        last = (np.int64(0), np.int64(0), np.int64(0))
        for k in range(k0, k1):
            runs, last = sorted_cell_runs(k, k0, sx, sy, sz, inv_cell, inv_slab, slabs,
                                          cell_start, mask, lo, hi, runs, last)
            if code == SHIFTED:
                fx, fy, fz, stiff, gx, gy, gz, c_sum = _shifted_pull(
                    sx[k], sy[k], sz[k], s_radius[k], s_sat[k], s_rho[k], s_w[k], s_strand[k],
                    su[k], sv[k], sw[k], lo, hi, runs, sx, sy, sz, s_strand, s_radius, s_sat,
                    s_rho, s_w, su, sv, sw, inv_h, norm, scale, s_global, 1.0 / support2,
                    rate_dt)
            else:
                fx, fy, fz, stiff, gx, gy, gz, c_sum = _any_pull(
                    k, lo, hi, runs, sx, sy, sz, s_strand, s_radius, s_sat, s_rho, s_w, su, sv,
                    sw, code, h, support2, scale, s_global, rate_dt)
            if dt > 0.0:
                move = s_w[k] * dt2 / (1.0 + dt2 * stiff)
                fx *= move
                fy *= move
                fz *= move
                if s_w[k] > 0.0:
                    fx += gx / (1.0 + c_sum)
                    fy += gy / (1.0 + c_sum)
                    fz += gz / (1.0 + c_sum)
            i = entries[k]
            out[i, 0] = fx
            out[i, 1] = fy
            out[i, 2] = fz


class _Eq1:
    """Eq. 1's parameters and the two ways the simulator uses it (both paths share them)."""

    def __init__(self, state, h, kernel, delta, u_atten, s_mean):
        self.delta_p = np.zeros((state.n, 3))   # the displacement of ``attract``
        self.drag = 0.0
        self.h = self.kernel = self.code = self.delta = self.u_atten = self.s_mean = None
        self.configure(state, h, kernel, delta, u_atten, s_mean)

    def configure(self, state, h=None, kernel=None, delta=None, u_atten=None, s_mean=None):
        """Change parameters (``None`` keeps the current value)."""
        if kernel is not None:
            if kernel not in KERNELS:
                raise ValueError(f"unknown kernel reading '{kernel}'")
            self.kernel = kernel
            self.code = KERNELS[kernel]
        if s_mean is not None:
            if s_mean not in S_MEAN:
                raise ValueError(f"s_mean must be one of {S_MEAN}")
            self.s_mean = s_mean
        self.h = float(h) if h is not None else self.h
        self.delta = float(delta) if delta is not None else self.delta
        self.u_atten = float(u_atten) if u_atten is not None else self.u_atten
        self.big_r = 2.0 * float(state.radius.max())
        self.support = kernel_support(self.code, self.big_r, self.h)
        self._set_support()

    def forces(self, state, rho, out=None, frame=None):
        """Eq. 1's total force on every particle, (N, 3), into ``out`` (default: a new array).

        ``rho`` is the density of eq. 1 (``DensityPass.rho_cohesion``, capped); ``frame`` the
        head pose (rotation head -> world, position) where the path needs it. The simulator
        moves particles with ``attract``; the forces are for tests and diagnostics (never into
        ``state.force``, which the prediction would add to the next step).
        """
        out = np.zeros((state.n, 3)) if out is None else out
        self._evaluate(state.x, state, rho, 0.0, out, frame)
        return out

    push = 0.0   # the packing pressure's largest move a substep (m): the volume path's alone

    def set_packing(self, on):
        """``collision.packing``: the packing pressure on (the volume path) or off."""
        if on and self.method != 'volume':
            raise ValueError('the packing pressure needs the volume (interactions: volume)')
        self.push = PACKING_PUSH * self.big_r if on else 0.0

    def attract(self, p, state, rho, dt, drag=0.0, frame=None, pull=True):
        """Move the predicted positions ``p`` (N, 3) by one implicit step of eq. 1 of ``dt``.

        Evaluated on ``p`` every substep, after the prediction and before the minimum
        distance: the pull of the positions it acts on, never a stale force (a force computed
        once a step and held over the substeps adds energy every step), and never a move past
        contact (see ``cohesion_pass``). ``drag``: the liquid bridges' rate (1/s), summed with
        the pull where ``drags`` (the pair path). ``frame``: as in ``forces``. ``pull=False``:
        no eq. 1, only the packing pressure (``push``, which acts on dry hair too).
        """
        self.drag = float(drag)
        if self._evaluate(p, state, rho, dt, self.delta_p, frame, pull):
            p[:state.n] += self.delta_p[:state.n]   # in place, no allocation

    def _evaluate(self, x, state, rho, dt, out, frame, pull=True):
        """Eq. 1 on ``x`` into ``out`` (see ``_pull``); False, ``out`` zeroed, if it is 0.

        ``S_mean = -1`` selects the pair mean of the saturations.
        """
        s_global = float(state.saturation[:state.n].mean()) if self.s_mean == 'global' else -1.0
        scale = self.delta * self.u_atten if pull else 0.0
        if (s_global == 0.0 or scale == 0.0) and not (dt > 0.0 and self.push > 0.0):
            out[:state.n] = 0.0
            return False
        self._pull(x, state, rho, dt, out, frame, s_global, scale)
        return True


class CohesionPass(_Eq1):
    """Eq. 1 by exact pair sums (``interactions = pairs``): the paper's equation term by term."""

    method = 'pairs'    # interactions
    drags = True        # attract's pair loop also sums the liquid bridges' drag

    def __init__(self, state, h=0.016, kernel='shifted', delta=DELTA, u_atten=U_ATTEN,
                 s_mean='pair'):
        n = state.n
        self.moved = np.zeros((n, 3))     # displacement in the substep so far (drag)
        self.grid = SpatialHash(n, 1.0, slabs=SLABS)
        self.s_strand = np.zeros(n, dtype=np.int32)
        self.s_radius = np.zeros(n)
        self.s_sat = np.zeros(n)
        self.s_rho = np.zeros(n)
        self.s_w = np.zeros(n)
        self.su = np.zeros(n)
        self.sv = np.zeros(n)
        self.sw = np.zeros(n)
        super().__init__(state, h, kernel, delta, u_atten, s_mean)

    def _set_support(self):
        self.grid.set_cell_size(self.support)

    def _pull(self, x, state, rho, dt, out, frame, s_global, scale):
        n = state.n
        g = self.grid
        g.build(x, n)
        gather_sorted(g.entries, n, state.strand, self.s_strand)
        gather_sorted(g.entries, n, state.radius, self.s_radius)
        gather_sorted(g.entries, n, state.saturation, self.s_sat)
        gather_sorted(g.entries, n, rho, self.s_rho)
        gather_sorted(g.entries, n, state.inv_mass, self.s_w)
        drag = self.drag if dt > 0.0 else 0.0
        np.subtract(x[:n], state.x[:n], out=self.moved[:n])   # 0 for the forces (x is state.x)
        gather_sorted(g.entries, n, self.moved[:, 0], self.su)
        gather_sorted(g.entries, n, self.moved[:, 1], self.sv)
        gather_sorted(g.entries, n, self.moved[:, 2], self.sw)
        cohesion_pass(n, g.cell_start, g.entries, g.sx, g.sy, g.sz, g.inv_cell, g.inv_slab,
                      g.slabs, g.mask, g.lo, g.hi, self.s_strand, self.s_radius, self.s_sat,
                      self.s_rho, self.s_w, self.code, self.h, self.support, scale, s_global,
                      dt, self.su, self.sv, self.sw, drag, out)


# --- eq. 1 from a volume (interactions = volume) --------------------------------------------
# Channels of the cohesion volume: eq. 1's rho and S rho. (The liquid bridges' drag acts over
# the contact list of the minimum distance on this path: ``separation.bridge_drag``.)
RHO, SAT_RHO = range(2)
VOLUME_CHANNELS = 2
VOLUME_CELL = 0.45        # cells of VOLUME_CELL x eq. 1's support, chosen by measurement
# The pull fades to 0 where the other strands' hair reaches this fraction of close packing
# (the pair kernel's pull is 0 at contact); 1.0 and 0.5 left soaked hair moving
# (docs/physics.md).
PACKED_FRACTION = 0.25
# collision.packing: past that density a particle moves at most this many R a substep down the
# gradient; 0.5 kept dense soaked hair moving on a still head (docs/physics.md).
PACKING_PUSH = 0.1


@njit(cache=True, nogil=True, parallel=True)
def fill_channels(n, rho, saturation, values):
    """Each particle's row of the cohesion volume (see ``RHO, SAT_RHO``)."""
    for i in prange(n):
        values[i, RHO] = rho[i]
        values[i, SAT_RHO] = saturation[i] * rho[i]


@njit(cache=True, nogil=True, inline='always')
def _slope(f, c):
    """Slope of weight ``c`` of a quadratic B-spline stencil with ``f = w_2 - w_0``."""
    return f - 0.5 if c == 0 else (-2.0 * f if c == 1 else 0.5 + f)


@njit(cache=True, nogil=True, inline='always', fastmath=FASTMATH)
def _gather_gradients(base, weights, field, i, ny, nz):
    """``A`` and ``grad A``, ``grad B`` (per unit cell) at particle ``i`` from ``field``.

    The field holds ``RHO, SAT_RHO`` interleaved, cells x slowest; each z row of the stencil
    is 6 contiguous values, weighted with the z weights and slopes first (written out: the
    loop form with tuples of slopes was much slower, docs/physics.md).
    """
    w = weights[i]
    fx = w[0, 2] - w[0, 0]
    fy = w[1, 2] - w[1, 0]
    fz = w[2, 2] - w[2, 0]
    wz0, wz1, wz2 = w[2, 0], w[2, 1], w[2, 2]
    dz0, dz1, dz2 = fz - 0.5, -2.0 * fz, 0.5 + fz
    a0 = ax = ay = az = bx = by = bz = 0.0
    corner = ((base[i, 0] * ny + base[i, 1]) * nz + base[i, 2]) * VOLUME_CHANNELS
    for p in range(3):
        wp = w[0, p]
        dp = _slope(fx, p)
        for q in range(3):
            wq = w[1, q]
            dq = _slope(fy, q)
            row = corner + (p * ny + q) * nz * VOLUME_CHANNELS
            f = field[row:row + 3 * VOLUME_CHANNELS]
            a_0, a_1, a_2 = f[RHO], f[VOLUME_CHANNELS + RHO], f[2 * VOLUME_CHANNELS + RHO]
            b_0, b_1, b_2 = (f[SAT_RHO], f[VOLUME_CHANNELS + SAT_RHO],
                             f[2 * VOLUME_CHANNELS + SAT_RHO])
            za = wz0 * a_0 + wz1 * a_1 + wz2 * a_2
            zda = dz0 * a_0 + dz1 * a_1 + dz2 * a_2
            zb = wz0 * b_0 + wz1 * b_1 + wz2 * b_2
            zdb = dz0 * b_0 + dz1 * b_1 + dz2 * b_2
            wpq = wp * wq
            a0 += wpq * za
            ax += dp * wq * za
            ay += wp * dq * za
            az += wpq * zda
            bx += dp * wq * zb
            by += wp * dq * zb
            bz += wpq * zdb
    return a0, ax, ay, az, bx, by, bz


@njit(cache=True, nogil=True, inline='always')
def _add_share(own, i, k, gx, gy, gz, values, j):
    """``own[i] += (K, grad K) q_j``: ``A, grad A`` from ``RHO``, ``grad B`` from ``SAT_RHO``."""
    v = values[j, RHO]
    own[i, 0] += k * v
    own[i, 1] += gx * v
    own[i, 2] += gy * v
    own[i, 3] += gz * v
    v = values[j, SAT_RHO]
    own[i, 4] += gx * v
    own[i, 5] += gy * v
    own[i, 6] += gz * v


@njit(cache=True, nogil=True, inline='always', fastmath=FASTMATH)
def _own_strand_share(first, end, base, weights, padded, inside, values, window, own):
    """The own strand's share of ``_gather_gradients`` for particles ``first..end-1``, exactly.

    ``own[i]`` = ``A, grad A, grad B`` of the particles of i's strand within ``window``
    indices whose stencils meet i's (``sum_j K_ij q_j`` and its slopes, ``q`` the ``RHO`` and
    ``SAT_RHO`` channels of ``values``). In index order: the neighbours' stencils lie next to
    each other in memory (inside the cell-ordered gather they were cache misses). Each pair
    is evaluated once for both particles (``axis_overlap_pair``: ``K`` is symmetric, the
    slopes are each particle's own), into rows that only this strand writes.
    """
    for i in range(first, end):
        for c in range(7):
            own[i, c] = 0.0
    for i in range(first, end):
        if not inside[i]:
            continue
        kx, sx, _ = axis_overlap_pair(base, weights, padded, i, i, 0)
        ky, sy, _ = axis_overlap_pair(base, weights, padded, i, i, 1)
        kz, sz, _ = axis_overlap_pair(base, weights, padded, i, i, 2)
        _add_share(own, i, kx * ky * kz, sx * ky * kz, kx * sy * kz, kx * ky * sz, values, i)
        cx, cy, cz = base[i, 0], base[i, 1], base[i, 2]
        for j in range(i + 1, min(end, i + window + 1)):
            if (abs(base[j, 0] - cx) > 2 or abs(base[j, 1] - cy) > 2
                    or abs(base[j, 2] - cz) > 2 or not inside[j]):
                continue                  # the stencils do not meet
            kx, sx, tx = axis_overlap_pair(base, weights, padded, i, j, 0)
            ky, sy, ty = axis_overlap_pair(base, weights, padded, i, j, 1)
            kz, sz, tz = axis_overlap_pair(base, weights, padded, i, j, 2)
            k = kx * ky * kz
            _add_share(own, i, k, sx * ky * kz, kx * sy * kz, kx * ky * sz, values, j)
            _add_share(own, j, k, tx * ky * kz, kx * ty * kz, kx * ky * tz, values, i)


@njit(cache=True, nogil=True, parallel=True, fastmath=FASTMATH, error_model='numpy')
def volume_cohesion(strand_offset, strand_count, base, weights, padded, inside, field, dims,
                    values, saturation, inv_cell, strength, s_global, packed, secant,
                    inv_mass, dt, window, push, own, out):
    """Eq. 1 from the splatted volume, per particle, as a force or as a displacement.

    With the pair mean of the saturations, eq. 1's sum over other strands is ``F_i = k rho_i /
    2 (S_i grad A + grad B)``, ``A`` and ``B`` the volume of other strands' ``rho`` and ``S
    rho`` (``s_global >= 0``: ``k rho_i S grad A``), ``k = strength``, faded to 0 as ``A /
    rho_i`` (the other strands' hair around i in units of the stencil overlap ``K``) reaches
    ``packed``. The field is gathered with the stencil's weights and their slopes; the
    particle's own strand's share is taken out exactly (``_own_strand_share`` writes ``own``
    for the strand first), as in the density's gather. ``dt == 0``: ``out[i] = F_i``. ``dt >
    0``: the implicit diagonal step of ``cohesion_pass`` with a secant stiffness ``K_i = 2 w_i
    |F_i| / secant`` (the volume cannot see the gap to contact; it is taken as ``secant = R``,
    so a pull moves a particle at most ``R / 2`` a substep), and with ``push > 0`` the packing
    pressure: a particle whose other strands' hair exceeds ``packed`` by the fraction ``e``
    moves ``push min(e, 1)`` down its gradient (``collision.packing``: the minimum distance
    from the volume, without contacts).
    Outside the volume: nothing. Strand by strand, in index order: the own share and the
    gather of a strand in one iteration (the time of two passes, one parallel region fewer
    to wait on), and a strand's next particle reads cells next to its last (in the grid's
    cell order the rows were cache misses).
    """
    dt2 = dt * dt
    ny, nz = dims[1], dims[2]
    for s in prange(strand_offset.size):
        first = strand_offset[s]
        end = first + strand_count[s]
        _own_strand_share(first, end, base, weights, padded, inside, values, window, own)
        for i in range(first, end):
            if not inside[i]:
                out[i, 0] = 0.0
                out[i, 1] = 0.0
                out[i, 2] = 0.0
                continue
            a0, ax, ay, az, bx, by, bz = _gather_gradients(base, weights, field, i, ny, nz)
            a0 -= own[i, 0]                   # the own strand's share, exactly
            ax -= own[i, 1]
            ay -= own[i, 2]
            az -= own[i, 3]
            bx -= own[i, 4]
            by -= own[i, 5]
            bz -= own[i, 6]
            rho_i = values[i, RHO]
            s_i = saturation[i]
            # The pull fades as the other strands around i approach close packing (where the
            # pair kernel's pull is 0: at contact); ``a0 / rho_i`` counts them in units of K.
            fade = 1.0 - a0 / (rho_i * packed) if rho_i > 0.0 else 0.0
            fade = min(1.0, max(0.0, fade))
            half = strength * fade * inv_cell          # slopes per unit cell -> per metre
            if s_global >= 0.0:
                half *= rho_i * s_global
                fx = half * ax
                fy = half * ay
                fz = half * az
            else:
                half *= 0.5 * rho_i
                fx = half * (s_i * ax + bx)
                fy = half * (s_i * ay + by)
                fz = half * (s_i * az + bz)
            if dt > 0.0:
                w_i = inv_mass[i]
                stiff = 2.0 * w_i * math.sqrt(fx * fx + fy * fy + fz * fz) / secant
                move = w_i * dt2 / (1.0 + dt2 * stiff)
                fx *= move
                fy *= move
                fz *= move
                excess = a0 / (rho_i * packed) - 1.0 if push > 0.0 and rho_i > 0.0 else 0.0
                if excess > 0.0 and w_i > 0.0:
                    slope = math.sqrt(ax * ax + ay * ay + az * az)
                    if slope > 0.0:
                        away = push * min(excess, 1.0) / slope
                        fx -= away * ax
                        fy -= away * ay
                        fz -= away * az
            out[i, 0] = fx
            out[i, 1] = fy
            out[i, 2] = fz


def gradient_strength(reading, big_r, h, cell):
    """``k`` of ``volume_cohesion``: eq. 1's pair sum and the volume's gradient agree.

    For other strands' ``rho`` varying linearly in space (``rho(y) = rho_0 + g . y`` per
    unit volume), the pair sum ``sum_j rho_j C(r) n_ij`` is ``g (4 pi / 3) int r^3 C dr``, and
    the gathered gradient is ``cell^3 g`` (the stencil overlap integrates to ``cell^3``).
    Per unit of ``delta U_atten``.
    """
    r = np.linspace(big_r, kernel_support(KERNELS[reading], big_r, h), 4001)
    c = cohesion_kernel(r, big_r, h, reading)
    return 4.0 * math.pi / 3.0 * np.trapezoid(r ** 3 * c, r) / cell ** 3


class VolumeCohesionPass(_Eq1):
    """Eq. 1 from a splatted volume (``interactions = volume``): linear in the particles.

    Every substep the particles splat eq. 1's ``rho`` and ``S rho`` into a head-frame volume
    of cells ``VOLUME_CELL`` x the kernel's support (``volume.VolumeGrid``), and each gathers
    the pull up the gradient of the other strands' wet hair (``volume_cohesion``). The reading
    of eq. 2 sets the strength (``gradient_strength``); the shape of the pull is the volume's.
    The liquid bridges' drag is not here (``drags``): on this path it acts between touching
    strands, over the contact list of the minimum distance (``StrandSeparation.run``'s
    ``drag``).
    """

    method = 'volume'   # interactions
    drags = False       # the drag acts over the minimum distance's contacts

    def __init__(self, state, h=0.016, kernel='shifted', delta=DELTA, u_atten=U_ATTEN,
                 s_mean='pair', cell_factor=VOLUME_CELL):
        self.grid = VolumeGrid(state, cell_factor, channels=VOLUME_CHANNELS)
        self.values = np.zeros((state.n, VOLUME_CHANNELS))
        self.own = np.zeros((state.n, 8))   # _own_strand_share (7 used; 8: one cache line)
        self.d0 = state.d0
        super().__init__(state, h, kernel, delta, u_atten, s_mean)

    def _set_support(self):
        self.grid.set_cell_size(self.support)
        cell = self.grid.cell_size
        self.strength_per_scale = gradient_strength(self.kernel, self.big_r, self.h, cell)
        # Close packing: strands R apart on a hexagonal lattice, particles d0 apart along
        # them, 2 / (sqrt(3) R^2 d0) per volume, each K-sum of cell^3 per unit density.
        self.packed = PACKED_FRACTION * 2.0 * cell ** 3 / (math.sqrt(3.0) * self.big_r ** 2
                                                           * self.d0)

    def _pull(self, x, state, rho, dt, out, frame, s_global, scale):
        n = state.n
        g = self.grid
        if frame is not None:
            g.set_frame(*frame)
        g.build(x, n)
        fill_channels(n, rho, state.saturation, self.values)
        g.splat(self.values)
        volume_cohesion(state.strand_offset, state.strand_count, g.base, g.weights, g.padded,
                        g.inside, g.field, g.box_dims, self.values, state.saturation,
                        g.inv_cell, scale * self.strength_per_scale, s_global, self.packed,
                        self.big_r, state.inv_mass, dt, g.stencil_window, self.push, self.own,
                        out)
