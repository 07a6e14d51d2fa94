"""Baseline pipelines for the benchmark: the simulator's step written two other ways.

Both compute the physics of ``HairSimulator.step``, in its order and with its stage names, on a
clone of a simulator, so that ``python -m wethair_ros.tools.bench`` times them on the same scene
state as the real step::

    fault guard -> cohesion (eqs. 1-2, with the density of the last step's end) -> saturation
    (water exchange across touching strands, then transport along strands, absorption,
    drying, drips) -> DFTL substeps (predict, strand separation, follow-the-leader + head,
    velocities) -> fault guard -> neighbours -> density (eq. 3) -> adaptive sampling

The passes follow the parameters as the simulator's do (``cohesion.enabled``,
``collision.strands``, ``wetness.diffusion_across``); the density is always computed.

* :class:`NumpyPipeline`: what a careful Python user would write, array operations only and no
  Python loop per particle. DFTL, saturation transport, fault guard and adaptive sampling are
  the NumPy references of the kernels (``dftl.*_reference``, ``SaturationPass.run_reference``,
  ``AdaptiveSampler(backend='numpy')``); eq. 2 is ``cohesion.cohesion_kernel``. The brute
  force O(N^2) references of the neighbour passes are not what a careful user runs on 32k
  particles, so the neighbours are found with a sorted grid (``NumpyGrid``: particles sorted by
  cell, the own and 13 forward neighbour cells searched with ``np.searchsorted``, each pair
  once, in bounded chunks): one grid of cell ``alpha * d0`` per step gives eq. 3 (summed with
  ``np.bincount``) and the list of close pairs of different strands that the next step's
  cohesion and water exchange use (the particles have not moved in between, exactly as in the
  simulator); the strand separation builds a grid of cell ``R`` on the predicted positions in
  each of its Jacobi iterations, as the real pass does.
* :class:`NaivePipeline`: the paper's method taken literally and compiled with numba like the
  real one (``@njit(parallel=True)``, ``prange`` over particles): ONE hash table of cells of
  size ``alpha * d0`` (a linked list per bucket, particles inserted in index order, never
  sorted), and for every particle and every neighbour pass a walk of its 27 cells over the
  full ``alpha * d0`` support: eq. 3, eq. 1 (each particle sums its own pair terms, no pair
  symmetry), the two passes of the water exchange, and every iteration of the strand
  separation (the table rebuilt on the predicted positions). No sorted coordinates, no
  pass-sized cells, no run caching. Saturation transport, DFTL, the fault guard and adaptive
  sampling are the real kernels, so the ratio to the real step measures the neighbour
  algorithm, not the compiler.

The physics is that of the real passes: eq. 3 with ``h = alpha * d0`` and ``rho_cohesion =
density / g`` (the ``DensityPass``'s rest-shape normalisation ``g``), eq. 1 with the parameters'
reading of eq. 2 and ``R = r_a + r_b`` per pair, the separation's inverse-mass Jacobi
iterations with averaging (stopping when no pair is deeper than ``SLOP * R``), the exchange's
capped pair rates. ``test/test_bench.py`` checks every pass against the brute-force references
and whole steps against the simulator (to 1e-9).
"""

import math
import time

import numpy as np
from numba import njit, prange

from ..sim import dftl
from ..sim.adaptive import AdaptiveSampler
from ..sim.cohesion import cohesion_kernel, kernel_c, KERNELS
from ..sim.density import capped_rho, kernel_w
from ..sim.exchange import CONTACT, exchange_time
from ..sim.separation import SLOP
from ..sim.simulator import HairSimulator, STAGES

# The hash of Teschner et al. 2003 (the paper's "hash table").
PRIME_X = 73856093
PRIME_Y = 19349663
PRIME_Z = 83492791
# The 13 forward neighbour offsets: with the own cell, every pair of cells is visited once.
FORWARD_OFFSETS = tuple((dx, dy, dz) for dx in (-1, 0, 1) for dy in (-1, 0, 1)
                        for dz in (-1, 0, 1) if (dx, dy, dz) > (0, 0, 0))
PAIR_CHUNK = 1 << 21      # candidate pairs per NumPy chunk (about 16 MB per float64 array)
CELL_CLAMP = 1 << 19      # NumPy grid: cell coordinates clamped, so that keys fit in int64


# ------------------------------------------------------------------------------------------
# What both baselines share
# ------------------------------------------------------------------------------------------

class Constants:
    """What eqs. 1-3, the separation and the exchange need, read from a simulator."""

    def __init__(self, sim):
        p, st = sim.params, sim.state
        self.h_density = sim.density_pass.h                      # alpha * d0
        self.kernel_sum = sim.density_pass.kernel_sum            # g of rho_cohesion
        self.strength = p['cohesion.delta'] * p['cohesion.u_atten']
        self.reading = p['cohesion.kernel']
        self.code = KERNELS[self.reading]
        self.h_cohesion = p['cohesion.h']
        self.s_mean = p['cohesion.s_mean']
        self.drag = p['cohesion.drag']
        self.big_r = 2.0 * float(st.radius.max())                # the largest R = r_a + r_b
        self.support = sim.cohesion.support                      # where C(r) ends
        self.iterations = sim.separation.iterations
        self.contact = CONTACT
        # Close pairs kept for cohesion and exchange (no farther than the density support).
        self.reach = min(max(self.support, self.contact * self.big_r), self.h_density)


def clone_simulator(sim):
    """A new simulator with ``sim``'s parameters, groom and current state (a deep copy)."""
    twin = HairSimulator(sim.config, groom=sim.groom)
    twin.restore(sim.snapshot())
    return twin


class BaselinePipeline:
    """One simulation step in the simulator's order; subclasses supply the passes.

    Subclasses define ``prepare`` (the neighbour structure on the current positions, without
    new densities), ``neighbours``, ``density``, ``attract(p, h, s_global)``, ``exchange(dt,
    rate)``, ``saturation(dt)``, ``substep(poses, h, separate)``, ``guard`` (returns the number
    of strands reset) and ``refine``.
    """

    name = ''

    def __init__(self, sim):
        self.sim = clone_simulator(sim)
        self.constants = Constants(self.sim)
        n = self.sim.state.n
        self.rho_cohesion = self.sim.density_pass.rho_cohesion.copy()
        self.rho = np.empty(n)         # eq. 1's rho: rho_cohesion capped, as the simulator does
        self._stiffness = np.empty(n)
        self._damping = np.empty(n)
        self._keep = np.empty(n)
        self._bend = np.empty(n)
        self.s_global = None         # eq. 1's S_mean of this step (None: no cohesion)
        self.stage_ms = dict.fromkeys(STAGES, 0.0)
        self.step_ms = 0.0

    @property
    def params(self):
        """The simulator's parameters."""
        return self.sim.params

    @property
    def state(self):
        """The pipeline's ``HairState``."""
        return self.sim.state

    @property
    def steps(self):
        """Steps taken (the clone's count included)."""
        return self.sim.steps

    def set_head_pose(self, position, quaternion):
        """Pose the head reaches at the end of the next step."""
        self.sim.set_head_pose(position, quaternion)

    @property
    def output(self):
        """The last step's ``HairOutput``."""
        return self.sim.output

    def step(self, dt):
        """Advance by ``dt`` seconds; ``stage_ms`` and ``step_ms`` time the stages."""
        if not (dt > 0.0 and np.isfinite(dt)):
            raise ValueError(f'dt must be positive and finite, got {dt}')
        t_start = time.perf_counter()
        sim, st = self.sim, self.sim.state
        if self.guard():
            self.prepare()          # strands moved since the neighbours were found
        st.x_prev[:] = st.x
        self._timed('cohesion', self._cohesion)
        self._timed('saturation', self._saturation, dt)
        self._timed('dftl', self.dynamics, dt)
        self.stage_ms['dftl'] -= self.stage_ms['cohesion']   # timed inside the substeps
        self.guard()
        self._timed('neighbours', self.neighbours)
        self._timed('density', self.density)
        self._timed('adaptive', self.refine)
        self.step_ms = (time.perf_counter() - t_start) * 1e3
        sim.steps += 1
        sim.sim_time += dt

    def _timed(self, stage, fn, *args):
        t0 = time.perf_counter()
        fn(*args)
        self.stage_ms[stage] = (time.perf_counter() - t0) * 1e3

    def _cohesion(self):
        """Eq. 1's rho and S_mean for the substeps, when it can be non-zero (as the simulator)."""
        st, c = self.sim.state, self.constants
        self.s_global = None
        if not (self.params['cohesion.enabled'] and st.saturation.max() > 0.0):
            return
        s_global = float(st.saturation.mean()) if c.s_mean == 'global' else -1.0
        if s_global == 0.0 or c.strength == 0.0:
            return
        self.capped_rho()
        self.s_global = s_global

    def _attract(self, p, h):
        """Eq. 1's implicit step on the predicted positions ``p``, timed as ``cohesion``."""
        if self.s_global is None:
            return
        t0 = time.perf_counter()
        self.attract(p, h, self.s_global)
        self.stage_ms['cohesion'] += (time.perf_counter() - t0) * 1e3

    def capped_rho(self):
        """Eq. 1's rho into ``self.rho``, capped as ``HairSimulator`` does (``capped_rho``).

        Without the cap the dense scenes parted from the real step by centimetres after one
        step.
        """
        return capped_rho(self.rho_cohesion, self.sim.state.mass,
                          self.params['cohesion.rho_max'], self.rho)

    def _saturation(self, dt):
        """Water exchange across touching strands, then the saturation pass."""
        rate = self.params['wetness.diffusion_across']
        exchange_dt = exchange_time(self.sim.state, dt, rate)   # the simulator's schedule
        if exchange_dt > 0.0:
            self.exchange(exchange_dt, rate)
        self.saturation(dt)

    def dynamics(self, dt):
        """DFTL substeps, with strand separation between predict and follow-the-leader."""
        sim, p = self.sim, self.sim.params
        substeps = p['substeps']
        # The NumPy reference takes the stiffness and damping, the kernels their factors.
        np.multiply(sim._stiffness_profile, sim.water.stiffness_scale, out=self._stiffness)
        np.minimum(self._stiffness, dftl.MAX_STIFFNESS, out=self._stiffness)
        np.multiply(sim.water.damping_scale, p['dynamics.damping'], out=self._damping)
        dftl.substep_factors(sim._stiffness_profile, sim.water.stiffness_scale,
                             sim.water.damping_scale, p['dynamics.damping'], dt / substeps,
                             self._keep, self._bend)
        self.stage_ms['cohesion'] = 0.0
        for poses in sim.head.substep_poses(substeps):
            self.substep(poses, dt / substeps, bool(p['collision.strands']))

    def inverse_mass(self):
        """Inverse masses of the separation (roots pinned: 0)."""
        st = self.sim.state
        return np.where(st.is_root, 0.0, 1.0 / st.mass)


# ------------------------------------------------------------------------------------------
# NumPy baseline
# ------------------------------------------------------------------------------------------

class NumpyGrid:
    """Particles sorted by cell (NumPy), with the candidate pairs of neighbouring cells."""

    def __init__(self, x, cell_size):
        n = x.shape[0]
        scaled = np.nan_to_num(x / cell_size, nan=0.0)
        cells = np.floor(np.clip(scaled, -CELL_CLAMP, CELL_CLAMP)).astype(np.int64)
        cells -= cells.min(axis=0) - 1           # a free layer of cells on every side
        dims = cells.max(axis=0) + 2
        self.strides = np.array([dims[1] * dims[2], dims[2], 1], dtype=np.int64)
        key = cells @ self.strides
        self.order = np.argsort(key, kind='stable')
        self.sorted_key = key[self.order]
        self.sorted_x = x[self.order]
        self.n = n

    def candidate_pairs(self, chunk=PAIR_CHUNK):
        """Yield ``(a, b)``: sorted indices of the pairs of particles in neighbouring cells.

        Every pair comes once, in chunks of about ``chunk`` pairs.
        """
        index = np.arange(self.n)
        skey = self.sorted_key
        for offset in ((0, 0, 0),) + FORWARD_OFFSETS:
            target = skey + int(np.dot(offset, self.strides))
            start = np.searchsorted(skey, target, side='left')
            end = np.searchsorted(skey, target, side='right')
            if offset == (0, 0, 0):
                start = index + 1                # own cell: only the later ones
            counts = np.maximum(end - start, 0)
            total = np.cumsum(counts)
            if not total.size or total[-1] == 0:
                continue
            cuts = np.searchsorted(total, np.arange(chunk, total[-1], chunk), side='left')
            bounds = np.concatenate(([0], cuts + 1, [self.n]))
            for a0, a1 in zip(bounds[:-1], bounds[1:]):
                c = counts[a0:a1]
                m = int(c.sum())
                if m == 0:
                    continue
                a = np.repeat(index[a0:a1], c)
                first = np.cumsum(c) - c
                b = np.repeat(start[a0:a1] - first, c) + np.arange(m)
                yield a, b


def _pair_sum(values, i, j, n):
    """Per particle: ``values`` summed over its pairs, with the opposite sign at ``j``."""
    return np.bincount(i, values, n) - np.bincount(j, values, n)


class NumpyPipeline(BaselinePipeline):
    """The step with array operations only (see the module docstring)."""

    name = 'numpy'

    def __init__(self, sim):
        super().__init__(sim)
        st = self.sim.state
        self.sampler = AdaptiveSampler(st.n, st.n_strands, self.sim.sampler.max_per_segment,
                                       self.sim.sampler.budget, backend='numpy',
                                       was_refined=st.was_refined)
        self.m = int(st.strand_count[0])
        if not np.all(st.strand_count == self.m):
            raise ValueError('the NumPy DFTL reference needs strands of equal length')
        self.grid = None
        empty = np.zeros(0, dtype=np.int64)
        self.pairs = (empty, empty)        # close pairs (i, j) of different strands
        self.prepare()

    def prepare(self):
        """Close pairs on the current positions (the densities stay as they are)."""
        self.neighbours()
        self._scan(with_density=False)

    def neighbours(self):
        """Sort the particles by cell of size ``alpha * d0``."""
        self.grid = NumpyGrid(self.sim.state.x, self.constants.h_density)

    def density(self):
        """Eq. 3 over the candidate pairs; keeps the close other-strand pairs for the rest."""
        self._scan(with_density=True)

    def _scan(self, with_density):
        st, c, grid = self.sim.state, self.constants, self.grid
        n, order = st.n, grid.order
        mass, strand = st.mass[order], st.strand[order]
        sx = grid.sorted_x
        rho = mass.copy()                        # the self term, m_i W(0)
        rho_other = np.zeros(n)
        near_a, near_b = [], []
        reach2 = c.reach ** 2
        for a, b in grid.candidate_pairs():
            d = sx[b] - sx[a]
            r2 = np.einsum('ij,ij->i', d, d)
            other = strand[a] != strand[b]
            if with_density:
                w = kernel_w(r2, c.h_density)
                rho += np.bincount(a, w * mass[b], n) + np.bincount(b, w * mass[a], n)
                wo = np.where(other, w, 0.0)
                rho_other += np.bincount(a, wo * mass[b], n) + np.bincount(b, wo * mass[a], n)
            close = other & (r2 < reach2)
            near_a.append(order[a[close]])
            near_b.append(order[b[close]])
        if with_density:
            st.density[order] = rho
            st.density_other[order] = rho_other
            np.divide(st.density, c.kernel_sum, out=self.rho_cohesion)
        if near_a:
            self.pairs = (np.concatenate(near_a), np.concatenate(near_b))
        else:
            self.pairs = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))

    def attract(self, p, h, s_global):
        """Eq. 1's implicit step of ``h`` on ``p`` in place, over the pairs within its support.

        As ``CohesionPass.attract``: ``w_i h^2 F_i / (1 + h^2 K_i)`` with ``K_i = sum_j k_ij
        (w_i + w_j)``, ``k_ij = |F_ij| / (r - R)``, plus the liquid-bridge drag ``sum_j c_ij
        (u_j - u_i) / (1 + sum_j c_ij)`` on the substep's displacements ``u = p - x``.
        """
        st, c = self.sim.state, self.constants
        n = st.n
        grid = NumpyGrid(p, c.support)
        w = self.inverse_mass()
        u = p - st.x
        force = np.zeros((n, 3))
        stiff = np.zeros(n)
        drag = np.zeros((n, 3))
        drag_sum = np.zeros(n)
        for a, b in grid.candidate_pairs():
            i, j = grid.order[a], grid.order[b]
            keep = st.strand[i] != st.strand[j]
            i, j = i[keep], j[keep]
            d = p[i] - p[j]
            r = np.sqrt(np.einsum('ij,ij->i', d, d))
            big_r = st.radius[i] + st.radius[j]
            s = 0.5 * (st.saturation[i] + st.saturation[j]) if s_global < 0.0 else s_global
            kernel = cohesion_kernel(r, big_r, c.h_cohesion, c.reading)
            magnitude = c.strength * s * self.rho[i] * self.rho[j] * kernel
            with np.errstate(invalid='ignore', divide='ignore'):
                f = np.where(kernel > 0.0, -magnitude / r, 0.0)
                k = np.where(kernel > 0.0, magnitude / (r - big_r), 0.0)
            for axis in range(3):
                force[:, axis] += _pair_sum(f * d[:, axis], i, j, n)
            stiff += np.bincount(i, k * w[j], n) + np.bincount(j, k * w[i], n)
            stiff += (np.bincount(i, k, n) + np.bincount(j, k, n)) * w
            if c.drag > 0.0:
                cd = c.drag * h * s * np.maximum(1.0 - r * r / (c.support * c.support), 0.0)
                for axis in range(3):
                    rel = u[j, axis] - u[i, axis]
                    drag[:, axis] += _pair_sum(cd * rel, i, j, n)
                drag_sum += np.bincount(i, cd, n) + np.bincount(j, cd, n)
        move = w * h * h / (1.0 + h * h * stiff)
        p += force * move[:, None]
        if c.drag > 0.0:
            p += np.where((w > 0.0)[:, None], drag / (1.0 + drag_sum)[:, None], 0.0)

    def exchange(self, dt, rate):
        """Water exchange between touching pairs (capped pair rates, conservative)."""
        st, c = self.sim.state, self.constants
        cap = self.sim.water.water_capacity
        i, j = self.pairs
        d = st.x[i] - st.x[j]
        touch_r = c.contact * (st.radius[i] + st.radius[j])
        touch = np.einsum('ij,ij->i', d, d) < touch_r * touch_r
        i, j = i[touch], j[touch]
        counts = np.bincount(i, minlength=st.n) + np.bincount(j, minlength=st.n)
        k_pair = np.minimum(1.0 - math.exp(-rate * dt),
                            1.0 / np.maximum(np.maximum(counts[i], counts[j]), 1))
        cap_sum = cap[i] + cap[j]
        with np.errstate(invalid='ignore', divide='ignore'):
            pair_cap = np.where(cap_sum > 0.0, cap[i] * cap[j] / cap_sum, 0.0)
            q = k_pair * pair_cap * (st.saturation[j] - st.saturation[i])   # into i
            water_in = _pair_sum(q, i, j, st.n)
            s = np.clip(st.saturation + water_in / cap, 0.0, 1.0)
        st.saturation[:] = np.where(cap > 0.0, s, st.saturation)

    def saturation(self, dt):
        """The saturation pass's NumPy reference."""
        sim = self.sim
        sim.water.run_reference(sim.state, sim.wetness_target, dt, sim._rates)

    def contact_pairs(self, p, inverse_mass):
        """Pairs ``(i, j)`` of different strands closer than ``R_ij`` on ``p`` (not pinned)."""
        st = self.sim.state
        grid = NumpyGrid(p, self.constants.big_r)
        found_i, found_j = [], []
        for a, b in grid.candidate_pairs():
            i, j = grid.order[a], grid.order[b]
            d = p[i] - p[j]
            big_r = st.radius[i] + st.radius[j]
            near = ((st.strand[i] != st.strand[j])
                    & (np.einsum('ij,ij->i', d, d) < big_r * big_r)
                    & (inverse_mass[i] + inverse_mass[j] > 0.0))
            found_i.append(i[near])
            found_j.append(j[near])
        if not found_i:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        return np.concatenate(found_i), np.concatenate(found_j)

    def separate(self, p):
        """Strand separation of ``p`` in place, as ``StrandSeparation.run`` does it.

        Jacobi iterations: each particle moves by the mean of its pair corrections, a pair's
        correction split by inverse mass (roots pinned); stops when no pair overlaps by more
        than ``SLOP * R``. Coincident particles are split along x by index.
        """
        st, c = self.sim.state, self.constants
        w = self.inverse_mass()
        for _ in range(c.iterations):
            i, j = self.contact_pairs(p, w)
            d = p[i] - p[j]
            r2 = np.einsum('ij,ij->i', d, d)
            big_r = st.radius[i] + st.radius[j]
            if not np.any(r2 < (1.0 - SLOP) * (1.0 - SLOP) * big_r * big_r):
                break
            r = np.sqrt(r2)
            coincident = ~(r > 1e-9 * big_r)
            d[coincident] = 0.0
            d[coincident, 0] = np.where(i[coincident] < j[coincident], 1.0, -1.0)
            with np.errstate(invalid='ignore', divide='ignore'):
                length = np.where(coincident, big_r, (big_r - r) / r)
            w_sum = w[i] + w[j]
            share_i = w[i] / w_sum * length
            share_j = w[j] / w_sum * length
            count = np.maximum(np.bincount(i, minlength=st.n) + np.bincount(j, minlength=st.n),
                               1)
            delta = np.empty_like(p)
            for k in range(3):
                delta[:, k] = (np.bincount(i, share_i * d[:, k], st.n)
                               - np.bincount(j, share_j * d[:, k], st.n)) / count
            p += delta

    def substep(self, poses, h, separate):
        """One DFTL substep with the kernels' NumPy references."""
        rot_prev, trans_prev, rot, trans = poses
        sim, p, st, m = self.sim, self.sim.params, self.sim.state, self.m
        pred, v = dftl.predict_reference(st.x, st.v, st.force, st.mass, st.rest_local,
                                         self._stiffness, self._damping, m, rot, trans, h,
                                         p['dynamics.gravity'], p['dynamics.internal_friction'])
        st.v[:] = v
        self._attract(pred, h)
        if separate:
            self.separate(pred)
        pred, corr, contact = dftl.follow_the_leader_reference(
            st.x, pred, st.rest_length, m, rot, trans, sim._collision_axes, sim._collide)
        x_new, v_new = dftl.update_velocities_reference(
            st.x, pred, corr, contact, m, rot, trans, rot_prev, trans_prev,
            sim._collision_axes, h, p['dynamics.s_damp'], p['head.friction'])
        st.p[:] = pred
        st.correction[:] = corr
        st.contact[:] = contact
        st.x[:] = x_new
        st.v[:] = v_new

    def guard(self):
        """The fault guard with array operations: broken strands back to rest."""
        sim, st, m = self.sim, self.sim.state, self.m
        speed2 = np.einsum('ij,ij->i', st.v, st.v)
        ok = np.isfinite(st.x).all(axis=1) & (speed2 <= sim.params['dynamics.max_speed'] ** 2)
        sim._bad[:] = ~ok.reshape(-1, m).all(axis=1)
        if sim._bad.any():
            rows = np.repeat(sim._bad, m)
            st.x[rows] = sim.head.to_world(st.rest_local[rows])
            st.v[rows] = 0.0
        np.isfinite(st.saturation, out=sim._finite)
        if not sim._finite.all():
            sim._reset_bad_water()       # the simulator's own NumPy code (rare path)
        bad = int(np.count_nonzero(sim._bad))
        sim.strand_resets += bad
        return bad

    def refine(self):
        """Adaptive sampling with the NumPy reference of the sampler."""
        sim, p, st = self.sim, self.sim.params, self.sim.state
        sim.output = self.sampler.run(
            st.x, st.v, st.saturation, st.density_other, st.strand_offset, st.strand_count,
            angle_deg=p['adaptive.angle_deg'], hysteresis_deg=p['adaptive.hysteresis_deg'],
            max_per_segment=p['adaptive.max_per_segment'], enabled=p['adaptive.enabled'],
            density=st.density)


# ------------------------------------------------------------------------------------------
# Naive numba baseline: the paper's hash table, queried per particle
# ------------------------------------------------------------------------------------------

@njit(cache=True)
def _naive_cell(v, inv_cell):
    """Integer cell coordinate of one coordinate (non-finite or far values clamped)."""
    c = math.floor(v * inv_cell) if math.isfinite(v) else 1e15
    return np.int64(min(max(c, -1e15), 1e15))


@njit(cache=True)
def _naive_hash(cx, cy, cz, mask):
    return (cx * PRIME_X + cy * PRIME_Y + cz * PRIME_Z) & mask


@njit(cache=True)
def naive_insert(x, inv_cell, mask, head, link, cell):
    """Insert every particle at the head of its bucket's linked list (no sorting)."""
    head[:] = -1
    for i in range(x.shape[0]):
        cx = _naive_cell(x[i, 0], inv_cell)
        cy = _naive_cell(x[i, 1], inv_cell)
        cz = _naive_cell(x[i, 2], inv_cell)
        cell[i, 0] = cx
        cell[i, 1] = cy
        cell[i, 2] = cz
        b = _naive_hash(cx, cy, cz, mask)
        link[i] = head[b]
        head[b] = i


@njit(cache=True, parallel=True)
def naive_density(x, mass, strand, inv_cell, mask, head, link, cell, h, density,
                  density_other):
    """Eq. 3 per particle: walk the 27 cells' lists, keep those of the queried cell."""
    inv_h2 = 1.0 / (h * h)
    for i in prange(x.shape[0]):
        ci0 = _naive_cell(x[i, 0], inv_cell)
        ci1 = _naive_cell(x[i, 1], inv_cell)
        ci2 = _naive_cell(x[i, 2], inv_cell)
        rho = 0.0
        rho_other = 0.0
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                for dz in range(-1, 2):
                    qx, qy, qz = ci0 + dx, ci1 + dy, ci2 + dz
                    j = head[_naive_hash(qx, qy, qz, mask)]
                    while j >= 0:
                        if cell[j, 0] == qx and cell[j, 1] == qy and cell[j, 2] == qz:
                            ex = x[j, 0] - x[i, 0]
                            ey = x[j, 1] - x[i, 1]
                            ez = x[j, 2] - x[i, 2]
                            f = 1.0 - (ex * ex + ey * ey + ez * ez) * inv_h2
                            if f > 0.0:
                                rho += mass[j] * f
                                if strand[j] != strand[i]:
                                    rho_other += mass[j] * f
                        j = link[j]
        density[i] = rho
        density_other[i] = rho_other


@njit(cache=True, parallel=True)
def naive_attraction(p, x, saturation, rho, w, strand, radius, inv_cell, mask, head, link,
                     cell, code, strength, h, support, s_global, dt, drag, delta):
    """Eq. 1's implicit step per particle over its own 27-cell query (see ``attract``)."""
    support2 = support * support
    for i in prange(p.shape[0]):
        ci0 = _naive_cell(p[i, 0], inv_cell)
        ci1 = _naive_cell(p[i, 1], inv_cell)
        ci2 = _naive_cell(p[i, 2], inv_cell)
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        stiff = 0.0
        g0 = 0.0
        g1 = 0.0
        g2 = 0.0
        c_sum = 0.0
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                for dz in range(-1, 2):
                    qx, qy, qz = ci0 + dx, ci1 + dy, ci2 + dz
                    j = head[_naive_hash(qx, qy, qz, mask)]
                    while j >= 0:
                        if (cell[j, 0] == qx and cell[j, 1] == qy and cell[j, 2] == qz
                                and strand[j] != strand[i]):
                            ex = p[i, 0] - p[j, 0]
                            ey = p[i, 1] - p[j, 1]
                            ez = p[i, 2] - p[j, 2]
                            r2 = ex * ex + ey * ey + ez * ez
                            r = math.sqrt(r2)
                            s = (0.5 * (saturation[i] + saturation[j]) if s_global < 0.0
                                 else s_global)
                            big_r = radius[i] + radius[j]
                            c = kernel_c(code, r, big_r, h)
                            if c > 0.0:
                                magnitude = strength * s * rho[i] * rho[j] * c
                                f0 -= magnitude / r * ex
                                f1 -= magnitude / r * ey
                                f2 -= magnitude / r * ez
                                stiff += magnitude / (r - big_r) * (w[i] + w[j])
                            if r2 < support2:
                                cd = drag * dt * s * (1.0 - r2 / support2)
                                g0 += cd * ((p[j, 0] - x[j, 0]) - (p[i, 0] - x[i, 0]))
                                g1 += cd * ((p[j, 1] - x[j, 1]) - (p[i, 1] - x[i, 1]))
                                g2 += cd * ((p[j, 2] - x[j, 2]) - (p[i, 2] - x[i, 2]))
                                c_sum += cd
                        j = link[j]
        move = w[i] * dt * dt / (1.0 + dt * dt * stiff)
        delta[i, 0] = f0 * move
        delta[i, 1] = f1 * move
        delta[i, 2] = f2 * move
        if drag > 0.0 and w[i] > 0.0:
            delta[i, 0] += g0 / (1.0 + c_sum)
            delta[i, 1] += g1 / (1.0 + c_sum)
            delta[i, 2] += g2 / (1.0 + c_sum)


@njit(cache=True, parallel=True)
def naive_contact_counts(x, strand, radius, contact, inv_cell, mask, head, link, cell,
                         counts):
    """Per particle, the particles of other strands closer than ``contact * R`` (27 cells)."""
    for i in prange(x.shape[0]):
        ci0 = _naive_cell(x[i, 0], inv_cell)
        ci1 = _naive_cell(x[i, 1], inv_cell)
        ci2 = _naive_cell(x[i, 2], inv_cell)
        found = 0
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                for dz in range(-1, 2):
                    qx, qy, qz = ci0 + dx, ci1 + dy, ci2 + dz
                    j = head[_naive_hash(qx, qy, qz, mask)]
                    while j >= 0:
                        if (cell[j, 0] == qx and cell[j, 1] == qy and cell[j, 2] == qz
                                and strand[j] != strand[i]):
                            ex = x[i, 0] - x[j, 0]
                            ey = x[i, 1] - x[j, 1]
                            ez = x[i, 2] - x[j, 2]
                            touch = contact * (radius[i] + radius[j])
                            if ex * ex + ey * ey + ez * ez < touch * touch:
                                found += 1
                        j = link[j]
        counts[i] = found


@njit(cache=True, parallel=True)
def naive_exchange_flux(x, strand, radius, saturation, capacity, counts, contact, k_rate,
                        inv_cell, mask, head, link, cell, water_in):
    """``water_in[i] = sum_j k_ij c_ij (S_j - S_i)`` over touching particles (27 cells)."""
    for i in prange(x.shape[0]):
        ci0 = _naive_cell(x[i, 0], inv_cell)
        ci1 = _naive_cell(x[i, 1], inv_cell)
        ci2 = _naive_cell(x[i, 2], inv_cell)
        q = 0.0
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                for dz in range(-1, 2):
                    qx, qy, qz = ci0 + dx, ci1 + dy, ci2 + dz
                    j = head[_naive_hash(qx, qy, qz, mask)]
                    while j >= 0:
                        if (cell[j, 0] == qx and cell[j, 1] == qy and cell[j, 2] == qz
                                and strand[j] != strand[i]):
                            ex = x[i, 0] - x[j, 0]
                            ey = x[i, 1] - x[j, 1]
                            ez = x[i, 2] - x[j, 2]
                            touch = contact * (radius[i] + radius[j])
                            cap_sum = capacity[i] + capacity[j]
                            if ex * ex + ey * ey + ez * ez < touch * touch and cap_sum > 0.0:
                                k_pair = min(k_rate, 1.0 / max(counts[i], counts[j]))
                                q += (k_pair * (capacity[i] * capacity[j] / cap_sum)
                                      * (saturation[j] - saturation[i]))
                        j = link[j]
        water_in[i] = q


@njit(cache=True, parallel=True)
def naive_separation_step(p, strand, radius, w, inv_cell, mask, head, link, cell, delta,
                          contacts):
    """One Jacobi iteration of the minimum distance per particle over its 27 cells.

    ``delta[i]``: the mean over other-strand particles j closer than ``R_ij`` of ``w_i / (w_i
    + w_j) (R_ij - r) (p_i - p_j) / r``; ``contacts[i]``: those deeper than ``SLOP * R_ij``.
    """
    for i in prange(p.shape[0]):
        ci0 = _naive_cell(p[i, 0], inv_cell)
        ci1 = _naive_cell(p[i, 1], inv_cell)
        ci2 = _naive_cell(p[i, 2], inv_cell)
        d0 = 0.0
        d1 = 0.0
        d2 = 0.0
        count = 0
        deep = 0
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                for dz in range(-1, 2):
                    qx, qy, qz = ci0 + dx, ci1 + dy, ci2 + dz
                    j = head[_naive_hash(qx, qy, qz, mask)]
                    while j >= 0:
                        if (cell[j, 0] == qx and cell[j, 1] == qy and cell[j, 2] == qz
                                and strand[j] != strand[i]):
                            ex = p[i, 0] - p[j, 0]
                            ey = p[i, 1] - p[j, 1]
                            ez = p[i, 2] - p[j, 2]
                            r2 = ex * ex + ey * ey + ez * ez
                            big_r = radius[i] + radius[j]
                            w_sum = w[i] + w[j]
                            if r2 < big_r * big_r and w_sum != 0.0:
                                r = math.sqrt(r2)
                                if r > 1e-9 * big_r:
                                    scale = w[i] / w_sum * (big_r - r) / r
                                else:                 # coincident: split along x by index
                                    ex = 1.0 if i < j else -1.0
                                    ey = 0.0
                                    ez = 0.0
                                    scale = w[i] / w_sum * big_r
                                d0 += scale * ex
                                d1 += scale * ey
                                d2 += scale * ez
                                count += 1
                                deep += r2 < (1.0 - SLOP) * (1.0 - SLOP) * big_r * big_r
                        j = link[j]
        if count > 0:
            d0 /= count
            d1 /= count
            d2 /= count
        delta[i, 0] = d0
        delta[i, 1] = d1
        delta[i, 2] = d2
        contacts[i] = deep


class NaiveHash:
    """The naive hash table: a linked list per bucket, cells of ``cell_size``."""

    def __init__(self, n, cell_size):
        size = 1 << max(1, int(2 * n - 1).bit_length())     # power of two >= 2 n
        self.mask = size - 1
        self.inv_cell = 1.0 / cell_size
        self.head = np.full(size, -1, dtype=np.int64)
        self.link = np.full(n, -1, dtype=np.int64)
        self.cell = np.zeros((n, 3), dtype=np.int64)

    def insert(self, x):
        """Fill the table with the points ``x`` (N, 3)."""
        naive_insert(x, self.inv_cell, self.mask, self.head, self.link, self.cell)

    def args(self):
        """``inv_cell, mask, head, link, cell`` for the kernels."""
        return self.inv_cell, self.mask, self.head, self.link, self.cell


class NaivePipeline(BaselinePipeline):
    """The paper's per-particle hash-table queries compiled with numba (module docstring)."""

    name = 'naive_numba'

    def __init__(self, sim):
        super().__init__(sim)
        n = self.sim.state.n
        self.table = NaiveHash(n, self.constants.h_density)      # on x: eqs. 1, 3, exchange
        self.table_p = NaiveHash(n, self.constants.h_density)    # on p: separation
        self.counts = np.zeros(n, dtype=np.int64)
        self.water_in = np.zeros(n)
        self.delta = np.zeros((n, 3))
        self.contacts = np.zeros(n, dtype=np.int64)
        self.prepare()

    def prepare(self):
        """The hash table on the current positions."""
        self.neighbours()

    def neighbours(self):
        """Fill the hash table with the particles at the end of the step."""
        self.table.insert(self.sim.state.x)

    def density(self):
        """Eq. 3, one 27-cell query per particle."""
        st, c = self.sim.state, self.constants
        naive_density(st.x, st.mass, st.strand, *self.table.args(), c.h_density, st.density,
                      st.density_other)
        np.divide(st.density, c.kernel_sum, out=self.rho_cohesion)

    def attract(self, p, h, s_global):
        """Eq. 1's implicit step on ``p``: the table rebuilt on ``p``, 27-cell queries."""
        st, c = self.sim.state, self.constants
        self.table_p.insert(p)
        naive_attraction(p, st.x, st.saturation, self.rho, self.inverse_mass(), st.strand,
                         st.radius, *self.table_p.args(), c.code, c.strength, c.h_cohesion,
                         c.support, s_global, h, c.drag, self.delta)
        p += self.delta

    def exchange(self, dt, rate):
        """Water exchange: two more 27-cell queries per particle."""
        st, c = self.sim.state, self.constants
        cap = self.sim.water.water_capacity
        naive_contact_counts(st.x, st.strand, st.radius, c.contact, *self.table.args(),
                             self.counts)
        naive_exchange_flux(st.x, st.strand, st.radius, st.saturation, cap, self.counts,
                            c.contact, 1.0 - math.exp(-rate * dt), *self.table.args(),
                            self.water_in)
        with np.errstate(invalid='ignore', divide='ignore'):
            s = np.clip(st.saturation + self.water_in / cap, 0.0, 1.0)
        st.saturation[:] = np.where(cap > 0.0, s, st.saturation)

    def separate(self, p):
        """Strand separation: per iteration, the table rebuilt on ``p`` and 27-cell queries."""
        st = self.sim.state
        w = self.inverse_mass()
        for _ in range(self.constants.iterations):
            self.table_p.insert(p)
            naive_separation_step(p, st.strand, st.radius, w, *self.table_p.args(), self.delta,
                                  self.contacts)
            if not self.contacts.any():
                break
            p += self.delta

    def saturation(self, dt):
        """The real saturation kernel."""
        sim = self.sim
        sim.water.run(sim.state, sim.wetness_target, dt, sim._rates)

    def substep(self, poses, h, separate):
        """One DFTL substep with the real kernels and the naive strand separation."""
        rot_prev, trans_prev, rot, trans = poses
        sim, p, st = self.sim, self.sim.params, self.sim.state
        dftl.predict(st.x, st.v, st.p, st.force, st.mass, st.rest_local, self._bend,
                     self._keep, dftl.internal_friction(p['dynamics.internal_friction'], h),
                     st.strand_offset, st.strand_count, rot, trans, h, p['dynamics.gravity'])
        self._attract(st.p, h)
        if separate:
            self.separate(st.p)
        dftl.follow_the_leader(st.x, st.p, st.correction, st.contact, st.rest_length,
                               st.strand_offset, st.strand_count, rot, trans,
                               sim._collision_axes, sim._collide)
        dftl.update_velocities(st.x, st.v, st.p, st.correction, st.contact, st.strand_offset,
                               st.strand_count, rot, trans, rot_prev, trans_prev,
                               sim._collision_axes, h, p['dynamics.s_damp'], p['head.friction'])

    def guard(self):
        """The real fault guard."""
        return self.sim._guard()

    def refine(self):
        """The real adaptive sampler."""
        self.sim._refine()


BASELINES = {NumpyPipeline.name: NumpyPipeline, NaivePipeline.name: NaivePipeline}


def make_baseline(name, sim):
    """Baseline pipeline ``name`` (a key of ``BASELINES``) on a clone of ``sim``."""
    return BASELINES[name](sim)
