"""Baseline pipelines for the benchmark: the same physics step written two other ways.

Both run the simulator's step in its order (neighbours -> density -> cohesion -> saturation
-> DFTL substeps with strand separation -> fault guard -> adaptive sampling) on a clone of a
:class:`~wethair_ros.sim.simulator.HairSimulator`, so the benchmark can time them on the same
scene state as the real step (``python -m wethair_ros.bench``):

* :class:`NumpyPipeline`, what a careful Python user would write: array operations only, no
  Python loop per particle. DFTL, saturation and adaptive sampling are the kernels' own NumPy
  references (``*_reference``, ``SaturationPass.run_reference``, ``AdaptiveSampler(backend=
  'numpy')``). The neighbour search sorts the particles by cell and walks the 13 forward
  neighbour cells plus the own cell with array operations (each pair once), in chunks so that
  memory stays bounded; eq. 3 is accumulated with ``np.bincount``.
* :class:`NaivePipeline`, the paper's method taken literally and compiled with numba like the
  real one (``parallel=True``): a hash table of cells of size ``alpha * d0`` (a linked list
  per bucket, particles inserted in index order, never sorted), and per particle a query of its
  27 cells for eq. 3, again for cohesion (eqs. 1-2) and again every substep for strand
  separation, each particle summing its own terms (no pair symmetry, no sorted coordinates, no
  strand walk). DFTL, saturation and adaptive sampling are the real kernels, so the ratio to
  the real step measures the neighbour algorithm, not the compiler.

The density, cohesion and separation stages (``cohesion=True``) follow METHOD.md sections 2:
eq. 3 with ``h = alpha * d0`` (``density``, all neighbours and the self term;
``density_other``, other strands only); ``rho_cohesion = density / g`` with ``g`` the
kernel sum of the strand at rest (``density.isolated_kernel_sum``); eq. 1 between particles of
different strands, ``F_i += delta * S_mean * U_atten * rho_i * rho_j * C(r) * (x_j - x_i)/r``
with ``S_mean`` the pair's mean saturation and eq. 2's kernel in the 'shifted' reading
(``q = r - R + h/2``, zero for ``r <= R`` and for ``q >= h``); strand separation pushes two
particles of different strands closer than ``R = r_i + r_j`` apart by half the overlap each
(Jacobi, roots pinned), between predict and follow-the-leader of every substep. Both baselines
compute exactly these (tests compare them to the brute-force references); they are cost
models of the real passes, which may differ in detail.
"""

import math
import time

import numpy as np
from numba import njit, prange

from .sim import dftl
from .sim.adaptive import AdaptiveSampler
from .sim.density import isolated_kernel_sum, kernel_w
from .sim.simulator import HairSimulator

STAGES = ('neighbours', 'density', 'cohesion', 'saturation', 'dftl', 'adaptive')
# The hash of Teschner et al. 2003 (the paper's "hash table"); summed, as in neighbours.py.
PRIME_X = 73856093
PRIME_Y = 19349663
PRIME_Z = 83492791
# The 13 forward neighbour offsets: with the own cell, every pair of cells is visited once.
FORWARD_OFFSETS = tuple((dx, dy, dz) for dx in (-1, 0, 1) for dy in (-1, 0, 1)
                        for dz in (-1, 0, 1) if (dx, dy, dz) > (0, 0, 0))
PAIR_CHUNK = 1 << 21      # candidate pairs per NumPy chunk (about 16 MB per float64 array)


# ------------------------------------------------------------------------------------------
# Physics shared by both baselines
# ------------------------------------------------------------------------------------------

def cohesion_kernel(r, big_r, h):
    """Eq. 2, 'shifted' reading: ``32/h^9 (h - q)^3 q^3`` with ``q = r - R + h/2``, zero for
    ``r <= R`` and for ``q >= h`` (NumPy, arrays of distances)."""
    q = r - big_r + 0.5 * h
    inside = (r > big_r) & (q < h)
    return np.where(inside, 32.0 / h ** 9 * (h - q) ** 3 * q ** 3, 0.0)


def cohesion_support(big_r, h):
    """Distance past which the shifted kernel is zero: ``R + h/2``."""
    return big_r + 0.5 * h


class CohesionConstants:
    """What eqs. 1-3 and the separation need, from the simulator's parameters and state."""

    def __init__(self, sim):
        p, st = sim.params, sim.state
        self.h_density = p['density.alpha'] * st.d0
        self.enabled = bool(p['cohesion.enabled'])
        self.strength = p['cohesion.delta'] * p['cohesion.u_atten']
        self.h_cohesion = p['cohesion.h']
        self.big_r = 2.0 * p['groom.hair_radius']       # R = r_a + r_b, equal radii
        self.support = cohesion_support(self.big_r, self.h_cohesion)
        self.separate = bool(p['collision.strands'])
        self.isolated = isolated_kernel_sum(st.rest_local, st.strand_offset, st.strand_count,
                                            self.h_density)


def clone_simulator(sim):
    """A new simulator with ``sim``'s parameters, groom and current state (a deep copy)."""
    twin = HairSimulator(sim.params, groom=sim.groom)
    for name, value in vars(sim.state).items():
        if isinstance(value, np.ndarray):
            getattr(twin.state, name)[...] = value
    twin.head.position = sim.head.position.copy()
    twin.head.quaternion = sim.head.quaternion.copy()
    twin.head.target_position = sim.head.target_position.copy()
    twin.head.target_quaternion = sim.head.target_quaternion.copy()
    twin.wetness_target = sim.wetness_target
    twin.water.stiffness_scale[:] = sim.water.stiffness_scale
    twin.water.damping_scale[:] = sim.water.damping_scale
    twin.water._drip_pending[:] = sim.water._drip_pending
    twin.sampler.was_refined[:] = sim.sampler.was_refined
    twin.steps, twin.sim_time = sim.steps, sim.sim_time
    return twin


class BaselinePipeline:
    """One simulation step in the simulator's order; subclasses supply the passes."""

    name = ''

    def __init__(self, sim, cohesion=True):
        self.sim = clone_simulator(sim)
        self.with_cohesion = bool(cohesion)
        self.constants = CohesionConstants(self.sim)
        n = self.sim.state.n
        self.rho_cohesion = np.zeros(n)
        self._stiffness = np.empty(n)
        self._damping = np.empty(n)
        self.stage_ms = dict.fromkeys(STAGES, 0.0)
        self.step_ms = 0.0

    def set_head_pose(self, position, quaternion):
        """Pose the head reaches at the end of the next step."""
        self.sim.set_head_pose(position, quaternion)

    @property
    def output(self):
        """The last step's ``HairOutput``."""
        return self.sim.output

    def step(self, dt):
        """Advance by ``dt`` seconds; ``stage_ms`` and ``step_ms`` time the passes."""
        t_start = time.perf_counter()
        sim, st = self.sim, self.sim.state
        st.x_prev[:] = st.x
        if self.with_cohesion:
            self._timed('neighbours', self.neighbours)
            self._timed('density', self.density)
            self._timed('cohesion', self.cohesion)
        self._timed('saturation', self.saturation, dt)
        self._timed('dftl', self.dynamics, dt)
        self.guard()
        self._timed('adaptive', self.refine)
        self.step_ms = (time.perf_counter() - t_start) * 1e3
        sim.steps += 1
        sim.sim_time += dt

    def _timed(self, stage, fn, *args):
        t0 = time.perf_counter()
        fn(*args)
        self.stage_ms[stage] = (time.perf_counter() - t0) * 1e3

    def _material(self):
        """Stiffness and damping of this step (wet hair stiffer and more damped)."""
        sim = self.sim
        np.multiply(sim._stiffness_profile, sim.water.stiffness_scale, out=self._stiffness)
        np.minimum(self._stiffness, 0.999, out=self._stiffness)
        np.multiply(sim.water.damping_scale, sim.params['dynamics.damping'], out=self._damping)

    def dynamics(self, dt):
        """DFTL substeps, with strand separation between predict and follow-the-leader."""
        sim, p, st = self.sim, self.sim.params, self.sim.state
        substeps = p['substeps']
        h = dt / substeps
        self._material()
        for poses in sim.head.substep_poses(substeps):
            self.substep(poses, h)

    # Subclasses: neighbours, density, cohesion, saturation, substep, guard, refine.


# ------------------------------------------------------------------------------------------
# NumPy baseline
# ------------------------------------------------------------------------------------------

class NumpyGrid:
    """Particles sorted by cell (NumPy), with the candidate pairs of neighbouring cells."""

    def __init__(self, x, cell_size):
        n = x.shape[0]
        cells = np.floor(x / cell_size).astype(np.int64)
        cells -= cells.min(axis=0) - 1           # a free layer of cells on every side
        dims = cells.max(axis=0) + 2
        self.strides = np.array([dims[1] * dims[2], dims[2], 1], dtype=np.int64)
        key = cells @ self.strides
        self.order = np.argsort(key, kind='stable')
        self.sorted_key = key[self.order]
        self.sorted_x = x[self.order]
        self.n = n

    def candidate_pairs(self, chunk=PAIR_CHUNK):
        """Yield ``(a, b)`` sorted indices of every pair of particles in neighbouring cells,
        each pair once, in chunks of about ``chunk`` pairs."""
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


class NumpyPipeline(BaselinePipeline):
    """The step with array operations only (see the module docstring)."""

    name = 'numpy'

    def __init__(self, sim, cohesion=True):
        super().__init__(sim, cohesion)
        st = self.sim.state
        self.sampler = AdaptiveSampler(st.n, st.n_strands, self.sim.sampler.max_per_segment,
                                       self.sim.sampler.budget, backend='numpy')
        self.sampler.was_refined[:] = self.sim.sampler.was_refined
        self.m = int(st.strand_count[0])
        if not np.all(st.strand_count == self.m):
            raise ValueError('the NumPy DFTL reference needs strands of equal length')
        self.grid = None
        self.pairs = (np.zeros(0, dtype=np.int64),) * 2   # other-strand pairs (i, j) near

    def neighbours(self):
        """Sort the particles by cell of size ``alpha * d0``."""
        self.grid = NumpyGrid(self.sim.state.x, self.constants.h_density)

    def density(self):
        """Eq. 3 over the candidate pairs; keeps the close other-strand pairs for eqs. 1-2."""
        st, c, grid = self.sim.state, self.constants, self.grid
        n, order = st.n, grid.order
        mass, strand = st.mass[order], st.strand[order]
        sx = grid.sorted_x
        rho = mass.copy()                        # the self term, m_i W(0)
        rho_other = np.zeros(n)
        near_a, near_b = [], []
        reach2 = max(c.support, c.big_r) ** 2
        for a, b in grid.candidate_pairs():
            d = sx[b] - sx[a]
            r2 = np.einsum('ij,ij->i', d, d)
            w = kernel_w(r2, c.h_density)
            other = strand[a] != strand[b]
            rho += np.bincount(a, w * mass[b], n) + np.bincount(b, w * mass[a], n)
            wo = np.where(other, w, 0.0)
            rho_other += np.bincount(a, wo * mass[b], n) + np.bincount(b, wo * mass[a], n)
            close = other & (r2 < reach2)
            near_a.append(order[a[close]])
            near_b.append(order[b[close]])
        st.density[order] = rho
        st.density_other[order] = rho_other
        np.divide(st.density, c.isolated, out=self.rho_cohesion)
        if near_a:
            self.pairs = (np.concatenate(near_a), np.concatenate(near_b))

    def cohesion(self):
        """Eq. 1 on the kept pairs, symmetric (``F_ji = -F_ij``), into ``state.force``."""
        st, c = self.sim.state, self.constants
        st.force[:] = 0.0
        i, j = self.pairs
        if not c.enabled or i.size == 0:
            return
        d = st.x[j] - st.x[i]
        r = np.sqrt(np.einsum('ij,ij->i', d, d))
        s_mean = 0.5 * (st.saturation[i] + st.saturation[j])
        f = (c.strength * s_mean * self.rho_cohesion[i] * self.rho_cohesion[j]
             * cohesion_kernel(r, c.big_r, c.h_cohesion))
        with np.errstate(invalid='ignore', divide='ignore'):
            pull = d * np.where(r > 0.0, f / r, 0.0)[:, None]
        n = st.n
        for k in range(3):
            st.force[:, k] += np.bincount(i, pull[:, k], n) - np.bincount(j, pull[:, k], n)

    def saturation(self, dt):
        """The saturation pass's NumPy reference."""
        sim = self.sim
        sim.water.run_reference(sim.state, sim.wetness_target, dt, sim._rates)

    def separate(self, p):
        """Push kept pairs of different strands closer than ``R`` apart (Jacobi, roots fixed)."""
        st, c = self.sim.state, self.constants
        i, j = self.pairs
        if i.size == 0:
            return
        d = p[j] - p[i]
        r = np.sqrt(np.einsum('ij,ij->i', d, d))
        overlap = np.where((r < c.big_r) & (r > 1e-12), 0.5 * (c.big_r - r), 0.0)
        push = d * np.divide(overlap, r, out=np.zeros_like(r), where=r > 1e-12)[:, None]
        movable = ~st.is_root
        n = st.n
        for k in range(3):
            p[:, k] += (np.bincount(j, push[:, k], n) - np.bincount(i, push[:, k], n)) * movable

    def substep(self, poses, h):
        """One DFTL substep with the kernels' NumPy references."""
        rot_prev, trans_prev, rot, trans = poses
        sim, p, st, m = self.sim, self.sim.params, self.sim.state, self.m
        pred, _ = dftl.predict_reference(st.x, st.v, st.force, st.mass, st.rest_local,
                                         self._stiffness, self._damping, m, rot, trans, h,
                                         p['dynamics.gravity'])
        if self.with_cohesion and self.constants.separate:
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
        bad = ~ok.reshape(-1, m).all(axis=1)
        if bad.any():
            rows = np.repeat(bad, m)
            st.x[rows] = sim.head.to_world(st.rest_local[rows])
            st.v[rows] = 0.0
        sim.strand_resets += int(bad.sum())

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
    c = math.floor(v * inv_cell)
    if not (c > -1e15 and c < 1e15):
        c = 1e15
    return np.int64(c)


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
def naive_cohesion(x, saturation, rho_cohesion, strand, inv_cell, mask, head, link, cell,
                   strength, big_r, h, force):
    """Eq. 1 per particle over its own 27-cell query (each particle sums its own force)."""
    c_scale = 32.0 / h ** 9
    for i in prange(x.shape[0]):
        ci0 = _naive_cell(x[i, 0], inv_cell)
        ci1 = _naive_cell(x[i, 1], inv_cell)
        ci2 = _naive_cell(x[i, 2], inv_cell)
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                for dz in range(-1, 2):
                    qx, qy, qz = ci0 + dx, ci1 + dy, ci2 + dz
                    j = head[_naive_hash(qx, qy, qz, mask)]
                    while j >= 0:
                        if (cell[j, 0] == qx and cell[j, 1] == qy and cell[j, 2] == qz
                                and strand[j] != strand[i]):
                            ex = x[j, 0] - x[i, 0]
                            ey = x[j, 1] - x[i, 1]
                            ez = x[j, 2] - x[i, 2]
                            r = math.sqrt(ex * ex + ey * ey + ez * ez)
                            q = r - big_r + 0.5 * h
                            if r > big_r and q < h:
                                c = c_scale * (h - q) ** 3 * q ** 3
                                s_mean = 0.5 * (saturation[i] + saturation[j])
                                f = strength * s_mean * rho_cohesion[i] * rho_cohesion[j] * c / r
                                f0 += f * ex
                                f1 += f * ey
                                f2 += f * ez
                        j = link[j]
        force[i, 0] = f0
        force[i, 1] = f1
        force[i, 2] = f2


@njit(cache=True, parallel=True)
def naive_separate(p, is_root, strand, inv_cell, mask, head, link, cell, big_r, shift):
    """Strand separation per particle over its 27-cell query (the table of the step)."""
    for i in prange(p.shape[0]):
        shift[i, 0] = 0.0
        shift[i, 1] = 0.0
        shift[i, 2] = 0.0
        if is_root[i]:
            continue
        ci0 = _naive_cell(p[i, 0], inv_cell)
        ci1 = _naive_cell(p[i, 1], inv_cell)
        ci2 = _naive_cell(p[i, 2], inv_cell)
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                for dz in range(-1, 2):
                    qx, qy, qz = ci0 + dx, ci1 + dy, ci2 + dz
                    j = head[_naive_hash(qx, qy, qz, mask)]
                    while j >= 0:
                        if (cell[j, 0] == qx and cell[j, 1] == qy and cell[j, 2] == qz
                                and strand[j] != strand[i]):
                            ex = p[j, 0] - p[i, 0]
                            ey = p[j, 1] - p[i, 1]
                            ez = p[j, 2] - p[i, 2]
                            r = math.sqrt(ex * ex + ey * ey + ez * ez)
                            if r < big_r and r > 1e-12:
                                k = 0.5 * (big_r - r) / r
                                shift[i, 0] -= k * ex
                                shift[i, 1] -= k * ey
                                shift[i, 2] -= k * ez
                        j = link[j]
    for i in prange(p.shape[0]):
        for k in range(3):
            p[i, k] += shift[i, k]


class NaivePipeline(BaselinePipeline):
    """The paper's per-particle hash-table queries compiled with numba (module docstring)."""

    name = 'naive_numba'

    def __init__(self, sim, cohesion=True):
        super().__init__(sim, cohesion)
        n = self.sim.state.n
        size = 1 << max(1, int(2 * n - 1).bit_length())     # power of two >= 2 n
        self.mask = size - 1
        self.head = np.full(size, -1, dtype=np.int64)
        self.link = np.full(n, -1, dtype=np.int64)
        self.cell = np.zeros((n, 3), dtype=np.int64)
        self.shift = np.zeros((n, 3))
        self.inv_cell = 1.0 / self.constants.h_density

    def neighbours(self):
        """Fill the hash table with the particles at the start of the step."""
        naive_insert(self.sim.state.x, self.inv_cell, self.mask, self.head, self.link,
                     self.cell)

    def density(self):
        """Eq. 3, one 27-cell query per particle."""
        st, c = self.sim.state, self.constants
        naive_density(st.x, st.mass, st.strand, self.inv_cell, self.mask, self.head, self.link,
                      self.cell, c.h_density, st.density, st.density_other)
        np.divide(st.density, c.isolated, out=self.rho_cohesion)

    def cohesion(self):
        """Eq. 1, another 27-cell query per particle."""
        st, c = self.sim.state, self.constants
        if not c.enabled:
            st.force[:] = 0.0
            return
        naive_cohesion(st.x, st.saturation, self.rho_cohesion, st.strand, self.inv_cell,
                       self.mask, self.head, self.link, self.cell, c.strength, c.big_r,
                       c.h_cohesion, st.force)

    def saturation(self, dt):
        """The real saturation kernel."""
        sim = self.sim
        sim.water.run(sim.state, sim.wetness_target, dt, sim._rates)

    def substep(self, poses, h):
        """One DFTL substep with the real kernels, plus the naive strand separation."""
        rot_prev, trans_prev, rot, trans = poses
        sim, p, st = self.sim, self.sim.params, self.sim.state
        dftl.predict(st.x, st.v, st.p, st.force, st.mass, st.rest_local, self._stiffness,
                     self._damping, st.strand_offset, st.strand_count, rot, trans, h,
                     p['dynamics.gravity'])
        if self.with_cohesion and self.constants.separate:
            naive_separate(st.p, st.is_root, st.strand, self.inv_cell, self.mask, self.head,
                           self.link, self.cell, self.constants.big_r, self.shift)
        dftl.follow_the_leader(st.x, st.p, st.correction, st.contact, st.rest_length,
                               st.strand_offset, st.strand_count, rot, trans,
                               sim._collision_axes, sim._collide)
        dftl.update_velocities(st.x, st.v, st.p, st.correction, st.contact, st.strand_offset,
                               st.strand_count, rot, trans, rot_prev, trans_prev,
                               sim._collision_axes, h, p['dynamics.s_damp'], p['head.friction'])

    def guard(self):
        """The real fault guard."""
        self.sim._guard()

    def refine(self):
        """The real adaptive sampler."""
        self.sim._refine()


BASELINES = {NumpyPipeline.name: NumpyPipeline, NaivePipeline.name: NaivePipeline}


def make_baseline(name, sim, cohesion=True):
    """Baseline pipeline ``name`` (a key of ``BASELINES``) on a clone of ``sim``."""
    return BASELINES[name](sim, cohesion)
