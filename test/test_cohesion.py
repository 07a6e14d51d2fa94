"""Eqs. 1-2 (cohesion), the minimum distance between strands, water exchange across them.

Timings at 1000 strands x 32 particles: ``PYTHONPATH=. python test/test_cohesion.py``.
"""

import math
import time

import numba
import numpy as np
import pytest

from references import (cohesion_reference, exchange_across_strands_reference,
                        separate_strands_reference)
from wethair_ros.sim.cohesion import (KERNELS, Q0, U_ATTEN, CohesionPass, cohesion_kernel,
                                      kernel_c, kernel_support)
from wethair_ros.sim.exchange import CONTACT, exchange_period, exchange_time, WaterExchange
from wethair_ros.sim.separation import SKIN, StrandSeparation
from wethair_ros.sim.density import DensityPass
from wethair_ros.sim.neighbours import CHUNKS
from wethair_ros.sim.model import HairModel
from wethair_ros.sim.state import HairState
from wethair_ros.sim.transforms import quat_from_axis_angle, quat_to_matrix

R, H = 0.002, 0.016          # two 1 mm hairs; kernel radius (cohesion.h)


def make_state(x, strand_count, radius=0.001, mass=1e-4):
    """A HairState whose rest shape and current positions are ``x``."""
    counts = np.asarray(strand_count, dtype=np.int32)
    offsets = np.concatenate(([0], np.cumsum(counts)[:-1])).astype(np.int32)
    st = HairState(HairModel(np.asarray(x, dtype=np.float64), offsets, counts, radius, mass))
    st.x[:] = st.rest_local
    return st


def random_cloud(seed, n_strands=40, m=12, spread=0.03, step=0.003):
    """Random-walk strands in a small box: many pairs within the kernel support."""
    rng = np.random.default_rng(seed)
    roots = rng.uniform(-spread / 2, spread / 2, (n_strands, 1, 3))
    steps = rng.normal(0.0, step, (n_strands, m, 3))
    steps[:, 0] = 0.0
    st = make_state((roots + np.cumsum(steps, axis=1)).reshape(-1, 3), [m] * n_strands)
    st.saturation[:] = rng.uniform(0.0, 1.0, st.n)
    st.mass[:] = rng.uniform(1e-4, 2e-4, st.n)
    st.update_inverse_mass()
    st.radius[:] = rng.uniform(0.0008, 0.0012, st.n)
    return st, rng


def two_strands(gap=0.006, m=32, length=0.25):
    """Two parallel straight strands ``gap`` apart along x (the paper's fig. 3 scene)."""
    z = -np.linspace(0.0, length, m)
    rest = np.concatenate([np.column_stack([np.full(m, sx), np.zeros(m), z])
                           for sx in (-gap / 2, gap / 2)])
    return make_state(rest, [m, m])


# --- eq. 2 ----------------------------------------------------------------------------------
def printed_kernel(r, big_r, h):
    """Eq. 2 exactly as printed in the paper."""
    q = (r + h / 2 - big_r) * big_r / h
    return 32 / h ** 9 * (h - q) ** 3 * q ** 3 if big_r < r <= h else 0.0


@pytest.mark.parametrize('big_r, h', [(R, H), (0.03, 1.0)])
def test_literal_reading_is_the_printed_formula(big_r, h):
    for r in np.linspace(0.0, 1.2 * h, 997):
        expected = printed_kernel(r, big_r, h)
        assert kernel_c(KERNELS['literal'], r, big_r, h) == pytest.approx(expected, rel=1e-12)
        assert cohesion_kernel(r, big_r, h, 'literal') == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize('reading', ['shifted', 'remapped'])
@pytest.mark.parametrize('big_r, h', [(R, H), (0.03, 1.0)])
def test_default_readings_zero_continuous_and_attractive(reading, big_r, h):
    code = KERNELS[reading]
    end = kernel_support(code, big_r, h)
    peak = 0.5 / h ** 3                             # Akinci's maximum, 32/h^3 * (1/2)^6
    c = [kernel_c(code, r, big_r, h) for r in np.linspace(0.0, big_r, 50)]
    assert max(c) == 0.0                            # overlapping hairs: no adhesion
    c = [kernel_c(code, r, big_r, h) for r in np.linspace(end, 2 * h, 50)]
    assert max(c) == 0.0                            # too far apart
    inside = np.linspace(big_r, end, 2002)[1:-1]
    c = np.array([kernel_c(code, r, big_r, h) for r in inside])
    assert np.all(c > 0.0)                          # C > 0: eq. 1 pulls i toward j
    assert c.max() == pytest.approx(peak, rel=1e-4)
    for eps in (1e-4, 1e-6, 1e-8):                  # continuous at both ends: C -> 0 ...
        e = eps * (end - big_r)
        assert kernel_c(code, big_r + e, big_r, h) < 100 * eps * peak
        assert kernel_c(code, end - e, big_r, h) < 100 * eps * peak
    # ... and rising in proportion to r - R just beyond contact (the paper's wording)
    c1, c2 = (kernel_c(code, big_r + e, big_r, h) for e in (1e-5 * h, 2e-5 * h))
    assert c2 / c1 == pytest.approx(2.0, rel=1e-3)
    np.testing.assert_allclose(cohesion_kernel(inside, big_r, h, reading), c, rtol=1e-12)


def test_shifted_reading_is_akinci_moved_to_contact():
    r = np.linspace(R, R + H, 500)
    akinci = cohesion_kernel(r - R + Q0 * H, 0.0, H, 'akinci') * np.pi   # drop Akinci's pi
    shifted = cohesion_kernel(r, R, H, 'shifted')
    np.testing.assert_allclose(shifted[1:], np.maximum(akinci[1:], 0.0), rtol=1e-9, atol=1e-6)
    assert kernel_support(KERNELS['shifted'], R, H) == pytest.approx(R + (1 - Q0) * H)
    assert cohesion_kernel(Q0 * H, 0.0, H, 'akinci') == pytest.approx(0.0, abs=1e-9)


def test_peak_readings_jump_at_contact():
    """Why they are not the default: C leaps from 0 to its maximum 1/(2 h^3) at r = R."""
    for reading in ('shifted_peak', 'remapped_peak'):
        assert kernel_c(KERNELS[reading], R, R, H) == 0.0
        assert kernel_c(KERNELS[reading], R * (1 + 1e-12), R, H) == pytest.approx(0.5 / H ** 3)


def test_numba_and_numpy_kernels_agree():
    r = np.linspace(0.0, 0.02, 1001)
    for reading, code in KERNELS.items():
        c = np.array([kernel_c(code, v, R, H) for v in r])
        np.testing.assert_allclose(c, cohesion_kernel(r, R, H, reading), rtol=1e-12,
                                   atol=1e-12 / H ** 3)


# --- eq. 1 ----------------------------------------------------------------------------------
def cohesion_of(st, reading='shifted', s_mean='pair', u_atten=U_ATTEN, delta=0.08):
    """Total cohesion force per particle, and the density pass that fed it."""
    dp = DensityPass(st, 4 * st.d0)
    dp.run(st)
    cp = CohesionPass(st, H, reading, delta, u_atten, s_mean)
    return cp.forces(st, dp.rho_cohesion), dp


def test_two_soaked_strands_attract_comparably_to_gravity():
    """At U_atten = 5 (the module docstring's numbers; the default is weaker)."""
    st = two_strands()
    st.saturation[:] = 1.0
    for wet_mass in (1e-4, 2e-4):        # dry mass, and with wetness.mass_gain = 1 at S = 1
        st.mass[:] = wet_mass
        st.update_inverse_mass()
        force, _ = cohesion_of(st, u_atten=5.0)
        accel = force / st.mass[:, None]
        middle = slice(8, 24)
        assert np.all(accel[middle, 0] > 0.0)           # strand at -x pulled toward +x
        assert np.all(accel[32:][middle, 0] < 0.0)      # and the other toward -x
        a = accel[middle, 0].mean()
        assert 1.0 < a < 20.0, a                        # comparable to gravity
        np.testing.assert_allclose(accel[:, 1], 0.0, atol=1e-12)     # nothing along y
        np.testing.assert_allclose(accel[middle, 2], 0.0, atol=1e-9 * a)  # nor z mid-strand


@pytest.mark.parametrize('reading', list(KERNELS))
@pytest.mark.parametrize('s_mean', ['pair', 'global'])
def test_forces_cancel_and_match_brute_force(reading, s_mean):
    st, _ = random_cloud(11)
    force, dp = cohesion_of(st, reading, s_mean)
    assert np.abs(force).max() > 0.0
    scale = np.abs(force).sum()
    np.testing.assert_allclose(force.sum(axis=0), 0.0, atol=1e-12 * scale)   # F_ji = -F_ij
    ref = cohesion_reference(st.x, dp.rho_cohesion, st.saturation, st.strand, st.radius, H,
                             reading, 0.08, U_ATTEN, s_mean)
    np.testing.assert_allclose(force, ref, rtol=0.0, atol=1e-9 * np.abs(ref).max())


def test_dry_hair_feels_no_cohesion():
    st, _ = random_cloud(12)
    st.saturation[:] = 0.0
    for s_mean in ('pair', 'global'):
        force, _ = cohesion_of(st, s_mean=s_mean)
        assert np.all(force == 0.0)


def test_dry_pairs_stay_dry_beside_wet_ones():
    """Pair mean: a dry particle far from wet ones gets exactly nothing."""
    st = two_strands(m=16)
    st.saturation[:] = 0.0
    st.saturation[12:16] = 1.0                      # the tip of strand 0 is wet
    force, _ = cohesion_of(st)
    assert np.all(force[:8] == 0.0) and np.all(force[16:24] == 0.0)
    assert np.abs(force[28:32]).max() > 0.0         # wet tip pulls the other strand's tip


def test_a_non_finite_particle_pulls_nobody():
    """A NaN particle (in a small table it shares buckets with real ones) adds nothing."""
    st, _ = random_cloud(13, n_strands=6, m=4)
    st.x[1] = (1e6, 0.0, 0.0)                       # far away: pulls nobody
    far, _ = cohesion_of(st)
    st.x[1] = np.nan
    nan, _ = cohesion_of(st)
    others = np.arange(st.n) != 1
    assert np.all(np.isfinite(nan[others])) and np.abs(far[others]).max() > 0.0
    np.testing.assert_allclose(nan[others], far[others], rtol=0.0,
                               atol=1e-12 * np.abs(far).max())


def test_same_strand_pairs_give_no_force():
    """A single strand curled into a tight helix (its particles 2-10 mm apart, across turns)."""
    t = np.linspace(0.0, 6 * np.pi, 60)
    helix = np.column_stack([0.004 * np.cos(t), 0.004 * np.sin(t), -0.0008 * t])
    st = make_state(helix, [60])
    st.saturation[:] = 1.0
    force, _ = cohesion_of(st)
    assert np.all(force == 0.0)


# --- minimum distance -----------------------------------------------------------------------
def overlapping_strands(seed, n_strands=30, m=6):
    """Short strands crammed into a 1 cm box, plus a far-away group that is already fine."""
    rng = np.random.default_rng(seed)
    roots = rng.uniform(-0.005, 0.005, (n_strands, 1, 3))
    steps = rng.normal(0.0, 0.002, (n_strands, m, 3))
    steps[:, 0] = 0.0
    crammed = (roots + np.cumsum(steps, axis=1)).reshape(-1, 3)
    far = np.array([1.0, 0.0, 0.0]) + np.arange(2 * m)[:, None] * [0.0, 0.0, -0.003]
    far[m:, 0] += 0.0021                                     # 2.1 mm from the first: clear
    st = make_state(np.concatenate([crammed, far]), [m] * (n_strands + 2))
    st.mass[:] = rng.uniform(1e-4, 3e-4, st.n)
    st.update_inverse_mass()
    return st


def closest_other_strand(p, st):
    d = np.linalg.norm(p[:, None] - p[None, :], axis=2)
    gap = d - (st.radius[:, None] + st.radius[None, :])
    gap[st.strand[:, None] == st.strand[None, :]] = np.inf
    gap[st.is_root[:, None] & st.is_root[None, :]] = np.inf   # two roots cannot move
    return gap


def test_separation_leaves_no_pair_closer_than_r():
    st = overlapping_strands(21)
    p = st.x.copy()
    assert closest_other_strand(p, st).min() < -0.001        # deep overlaps to start with
    sep = StrandSeparation(st)
    left = sep.run(p, st, iterations=3000)   # a jammed cluster: Jacobi is slow here
    assert left == 0
    assert closest_other_strand(p, st).min() > -1e-6 * R
    np.testing.assert_array_equal(p[st.is_root], st.x[st.is_root])   # roots are pinned
    far = slice(st.n - 12, st.n)
    np.testing.assert_array_equal(p[far], st.x[far])         # already far enough: untouched


def test_separation_moves_nothing_when_all_are_apart():
    st = two_strands(gap=0.0021, m=10)
    p = st.x.copy()
    assert StrandSeparation(st).run(p, st) == 0
    np.testing.assert_array_equal(p, st.x)


def test_separation_of_one_pair_is_mass_weighted():
    st = two_strands(gap=0.001, m=3)                        # 1 mm apart, R = 2 mm
    st.mass[:] = [1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 3e-4]
    st.update_inverse_mass()
    p = st.x.copy()
    StrandSeparation(st).run(p, st, iterations=1)
    moved = p - st.x
    assert np.linalg.norm(p[5] - p[2]) == pytest.approx(R, rel=1e-12)   # tips: one pass
    np.testing.assert_allclose(st.mass[2] * moved[2] + st.mass[5] * moved[5], 0.0,
                               atol=1e-18)                                # centre stays
    assert moved[2, 0] == pytest.approx(-3 * moved[5, 0])    # lighter one moves 3x more


def test_separation_matches_brute_force():
    st = overlapping_strands(22)
    p = st.x.copy()
    StrandSeparation(st).run(p, st, iterations=5)
    inv_mass = np.where(st.is_root, 0.0, 1.0 / st.mass)
    ref = separate_strands_reference(st.x, st.strand, st.radius, inv_mass, 5)
    np.testing.assert_allclose(p, ref, rtol=0.0, atol=1e-9 * R)


def shrink_contact_list(owner, per_chunk):
    """Give ``owner``'s contact list room for only ``per_chunk`` pairs a chunk."""
    cl = owner.contacts_list
    cl.first = np.zeros(per_chunk * CHUNKS, dtype=np.int32)
    cl.second = np.zeros(per_chunk * CHUNKS, dtype=np.int32)


def test_separation_contact_list_grows_to_fit_and_gives_the_same_result():
    st = overlapping_strands(23)
    roomy, tight = StrandSeparation(st), StrandSeparation(st)
    shrink_contact_list(tight, 1)
    p, q = st.x.copy(), st.x.copy()
    assert roomy.run(p, st, iterations=5) == tight.run(q, st, iterations=5)
    assert tight.contacts_list.first.size > CHUNKS            # it grew
    assert tight.contacts_list.found.min() >= 0
    np.testing.assert_array_equal(p, q)


def test_separation_rebuilds_its_contact_list_after_large_moves():
    """Deep overlaps move particles by more than half the skin: the list must be remade."""
    st = overlapping_strands(24)
    sep = StrandSeparation(st)
    p = st.x.copy()
    sep.run(p, st, iterations=40)
    assert sep.list_builds > 1
    inv_mass = np.where(st.is_root, 0.0, 1.0 / st.mass)
    ref = separate_strands_reference(st.x, st.strand, st.radius, inv_mass, 40)
    np.testing.assert_allclose(p, ref, rtol=0.0, atol=1e-9 * R)


def test_separation_reuses_its_list_on_hair_carried_with_the_head_and_not_past_the_skin():
    """A list holds while every particle is within half the skin of where it was listed, in
    the head frame: hair carried rigidly with the head keeps it; one particle moved further
    makes a new one. Either way the result is the brute-force one."""
    st = overlapping_strands(25)
    sep = StrandSeparation(st)
    inv_mass = np.where(st.is_root, 0.0, 1.0 / st.mass)
    sep.run(st.x.copy(), st, iterations=1, frame=(np.eye(3), np.zeros(3)))   # listed at x
    assert (sep.list_builds, sep.list_reuses) == (1, 0)
    rot = quat_to_matrix(quat_from_axis_angle([0.3, 1.0, -0.2], math.radians(40.0)))
    trans = np.array([0.2, -0.1, 0.05])
    carried = st.x @ rot.T + trans
    p = carried.copy()
    sep.run(p, st, iterations=5, frame=(rot, trans))
    assert sep.list_reuses == 1
    ref = separate_strands_reference(carried, st.strand, st.radius, inv_mass, 5)
    np.testing.assert_allclose(p, ref, rtol=0.0, atol=1e-9 * R)

    sep.run(st.x.copy(), st, iterations=1, frame=(np.eye(3), np.zeros(3)))   # listed at x
    builds, reuses = sep.list_builds, sep.list_reuses
    moved = carried.copy()
    tip = st.strand_offset[0] + st.strand_count[0] - 1
    moved[tip] += rot @ [0.6 * sep.skin, 0.0, 0.0]          # past half the skin, head frame
    p = moved.copy()
    sep.run(p, st, iterations=5, frame=(rot, trans))
    assert sep.list_reuses == reuses and sep.list_builds > builds
    ref = separate_strands_reference(moved, st.strand, st.radius, inv_mass, 5)
    np.testing.assert_allclose(p, ref, rtol=0.0, atol=1e-9 * R)


# --- the liquid bridges' drag over the contact list (interactions = volume) -----------------
def bridged(gap=0.003, m=4, saturation=1.0):
    """Two strands ``gap`` apart (within the contact list's reach), tips moved apart."""
    st = two_strands(gap=gap, m=m, length=0.006 * (m - 1))
    st.saturation[:] = saturation
    p = st.x.copy()
    tips = st.strand_offset + st.strand_count - 1
    p[tips[0], 1] += 0.001                               # opposite displacements along y
    p[tips[1], 1] -= 0.001
    return st, p, tips


@pytest.mark.parametrize('rate', [0.1, 1.0, 100.0])
def test_bridge_drag_shrinks_a_pair_s_relative_motion_and_never_reverses_it(rate):
    st, p, tips = bridged()
    relative = p[tips[0]] - p[tips[1]]
    mean = 0.5 * (p[tips[0]] + p[tips[1]])
    StrandSeparation(st).run(p, st, iterations=0, drag=rate, pull=np.zeros_like(p))
    after = p[tips[0]] - p[tips[1]]
    # One pair: the relative displacement shrinks by 1 / (1 + 2 c), c = rate (1 - r^2/reach^2),
    # r where the tips are (3 mm across, 2 mm apart along y).
    reach = R + SKIN * R                                     # R = r_a + r_b
    c = rate * (1.0 - (0.003 ** 2 + 0.002 ** 2) / reach ** 2)
    np.testing.assert_allclose(after[1], relative[1] / (1.0 + 2.0 * c), rtol=1e-9)
    np.testing.assert_allclose(0.5 * (p[tips[0]] + p[tips[1]]), mean, atol=1e-15)
    assert after[1] > 0.0                                    # damped, not reversed


def test_bridge_drag_leaves_a_common_motion_dry_strands_and_the_pull_alone():
    st, p, tips = bridged()
    p += [0.0, 0.0, 0.002]                                   # all move together as well
    pull = np.zeros_like(p)
    pull[tips] = p[tips] - st.x[tips] - [0.0, 0.0, 0.002]    # the tips' move was eq. 1's
    q = p.copy()
    StrandSeparation(st).run(q, st, iterations=0, drag=10.0, pull=pull)
    np.testing.assert_allclose(q, p, rtol=0.0, atol=1e-15)
    st_dry, p_dry, _ = bridged(saturation=0.0)
    q = p_dry.copy()
    StrandSeparation(st_dry).run(q, st_dry, iterations=0, drag=10.0, pull=np.zeros_like(q))
    np.testing.assert_array_equal(q, p_dry)
    # Beyond the list's reach nothing holds a bridge.
    st_far, p_far, _ = bridged(gap=R + SKIN * R + 1e-4)
    q = p_far.copy()
    StrandSeparation(st_far).run(q, st_far, iterations=0, drag=10.0, pull=np.zeros_like(q))
    np.testing.assert_array_equal(q, p_far)


def test_coincident_particles_are_split():
    st = two_strands(gap=0.0, m=3)                          # the strands coincide
    p = st.x.copy()
    StrandSeparation(st).run(p, st, iterations=20)
    assert np.linalg.norm(p[1:3] - p[4:6], axis=1).min() >= R * (1 - 1e-6)


# --- water exchange -------------------------------------------------------------------------
def test_exchange_conserves_water_and_bounds_saturation():
    st, rng = random_cloud(31, n_strands=60, spread=0.02)
    capacity = rng.uniform(0.5e-4, 2e-4, st.n)
    ex = WaterExchange(st)
    for rate, dt in ((0.05, 1 / 60), (5.0, 1 / 60), (1e4, 1.0)):   # gentle to absurd
        water = capacity @ st.saturation
        ex.run(st, dt, rate, capacity)
        assert capacity @ st.saturation == pytest.approx(water, rel=1e-12)
        assert st.saturation.min() >= 0.0 and st.saturation.max() <= 1.0
    assert np.any(ex.counts > 2)                             # many simultaneous contacts


def test_exchange_matches_brute_force():
    st, rng = random_cloud(32, n_strands=60, spread=0.02)
    s0 = st.saturation.copy()
    ref = exchange_across_strands_reference(st.x, s0, st.mass_dry, st.strand, st.radius, 2.0,
                                            1 / 60)
    WaterExchange(st).run(st, 1 / 60, 2.0)
    np.testing.assert_allclose(st.saturation, ref, rtol=0.0, atol=1e-9)
    assert np.abs(st.saturation - s0).max() > 1e-3           # something did flow


def test_exchange_is_the_same_on_any_thread_count():
    """Each slice of the contact list adds into its own rows, summed in slice order: one and
    two threads move the same water to the bit, and the pairs counted are the touching ones."""
    st, rng = random_cloud(33, n_strands=60, spread=0.02)
    s0 = st.saturation.copy()
    caller = numba.get_num_threads()
    results = []
    try:
        for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(threads)
            st.saturation[:] = s0
            ex = WaterExchange(st)
            ex.run(st, 1 / 60, 2.0)
            results.append((st.saturation.copy(), ex.counts.copy()))
    finally:
        numba.set_num_threads(caller)
    np.testing.assert_array_equal(results[0][0], results[1][0])
    np.testing.assert_array_equal(results[0][1], results[1][1])
    d = np.linalg.norm(st.x[:, None] - st.x[None], axis=2)
    touching = ((d < CONTACT * (st.radius[:, None] + st.radius[None]))
                & (st.strand[:, None] != st.strand[None]))
    np.testing.assert_array_equal(results[0][1], touching.sum(axis=1))
    assert np.abs(results[0][0] - s0).max() > 1e-3           # something did flow


def test_exchange_keeps_its_list_on_hair_held_still_in_the_head_frame():
    """Hair that has not moved lists its touching pairs with a skin, then keeps the list when
    carried with the head; a particle moved past half the skin makes a new list. The water
    that flows is the brute-force exchange of the positions every time."""
    st, rng = random_cloud(34, n_strands=60, spread=0.02)
    ex = WaterExchange(st)
    cl = ex.contacts_list
    rot = quat_to_matrix(quat_from_axis_angle([1.0, 0.2, 0.5], math.radians(30.0)))
    trans = np.array([-0.1, 0.3, 0.2])
    still = (np.eye(3), np.zeros(3))
    carried = st.x @ rot.T + trans

    def exchange(x, frame):
        s0 = st.saturation.copy()
        st.x[:] = x
        ref = exchange_across_strands_reference(x, s0, st.mass_dry, st.strand, st.radius, 2.0,
                                                1 / 60)
        ex.run(st, 1 / 60, 2.0, frame=frame)
        np.testing.assert_allclose(st.saturation, ref, rtol=0.0, atol=1e-12)
        assert np.abs(st.saturation - s0).max() > 1e-4         # water did flow
        st.saturation[:] = rng.uniform(size=st.n)             # fresh water for the next one

    x0 = st.x.copy()
    exchange(x0, still)
    assert cl.builds == 1 and ex.listed_skin == 0.0          # first list: nothing known yet
    exchange(x0, still)
    assert cl.builds == 2 and ex.listed_skin == ex.skin      # held still: listed with a skin
    exchange(carried, (rot, trans))
    assert cl.builds == 2                                    # carried with the head: kept
    moved = carried.copy()
    moved[5] += rot @ [0.0, 0.6 * ex.skin, 0.0]             # past half the skin
    exchange(moved, (rot, trans))
    assert cl.builds == 3


def test_exchange_contact_list_grows_to_fit_and_gives_the_same_water():
    st, rng = random_cloud(33, n_strands=60, spread=0.02)
    s0 = st.saturation.copy()
    roomy, tight = WaterExchange(st), WaterExchange(st)
    shrink_contact_list(tight, 1)
    roomy.run(st, 1 / 60, 2.0)
    s_roomy = st.saturation.copy()
    st.saturation[:] = s0
    tight.run(st, 1 / 60, 2.0)
    assert tight.contacts_list.first.size > CHUNKS            # it grew
    np.testing.assert_array_equal(st.saturation, s_roomy)
    assert np.abs(s_roomy - s0).max() > 1e-3


def test_exchange_rate_does_not_depend_on_dt():
    """Two touching particles: the saturation difference decays as exp(-rate t)."""
    results = []
    for steps in (1, 4, 60):
        st = two_strands(gap=0.0025, m=2)                    # only the tips are not roots
        st.saturation[:] = [0.0, 0.9, 0.0, 0.1]
        ex = WaterExchange(st)
        for _ in range(steps):
            ex.run(st, 1.0 / steps, 0.7)
        results.append(st.saturation[[1, 3]].copy())
        assert st.saturation[1] - st.saturation[3] == pytest.approx(0.8 * math.exp(-0.7))
    np.testing.assert_allclose(results[0], results[2], rtol=1e-12)


def test_exchange_gathers_steps_and_moves_the_water_of_every_step():
    """The simulator's schedule (``exchange_time``): steps of 1/60 s at 0.05/s are gathered
    into one exchange of 0.1 s; over 3 s the same water crosses as when exchanging every step,
    and none is owed while the hair is dry or the rate is 0."""
    st, rng = random_cloud(35, n_strands=60, spread=0.02)
    s0 = st.saturation.copy()
    every_step = WaterExchange(st)
    for _ in range(180):
        every_step.run(st, 1 / 60, 0.05)
    s_every = st.saturation.copy()
    st.saturation[:] = s0
    gathered = WaterExchange(st)
    due = [exchange_time(st, 1 / 60, 0.05) for _ in range(12)]
    assert due[:5] == [0.0] * 5 and due[5] == pytest.approx(0.1) and due[11] == pytest.approx(0.1)
    st.saturation[:] = s0
    st.exchange_owed = 0.0
    for _ in range(180):
        t = exchange_time(st, 1 / 60, 0.05)
        if t > 0.0:
            gathered.run(st, t, 0.05)
    assert gathered.contacts_list.builds == 30               # one list per exchange
    moved = np.abs(s_every - s0)
    assert moved.max() > 1e-3                                # water did cross
    np.testing.assert_allclose(st.saturation - s0, s_every - s0, rtol=0.0,
                               atol=0.01 * moved.max())   # measured 0.7 %
    assert exchange_time(st, 1 / 60, 0.0) == 0.0 and st.exchange_owed == 0.0
    st.saturation[:] = 0.0
    assert exchange_time(st, 1 / 60, 0.05) == 0.0 and st.exchange_owed == 0.0
    assert exchange_period(1e4) < 1 / 60                     # a fast rate: every step


def test_no_exchange_within_a_strand_or_between_far_strands():
    st = two_strands(gap=0.01, m=5)
    st.saturation[:] = np.linspace(0.0, 1.0, 10)
    before = st.saturation.copy()
    WaterExchange(st).run(st, 1 / 60, 50.0)
    np.testing.assert_array_equal(st.saturation, before)


# --- the full scalp -------------------------------------------------------------------------
def scalp_state():
    """1000 strands x 32 particles combed over a 0.1 m head (the default groom)."""
    from wethair_ros.sim.groom import scalp_cap
    g = scalp_cap(1000, 32, 0.25, 0.1)
    st = HairState(HairModel(g.rest_local, g.strand_offset, g.strand_count, 0.001, 1e-4))
    st.x[:] = st.rest_local
    st.saturation[:] = st.arc
    st.mass[:] = st.mass_dry * (1.0 + st.saturation)
    st.update_inverse_mass()
    return st


@pytest.mark.slow
def test_scalp_forces_cancel_and_separation_converges():
    st = scalp_state()
    dp = DensityPass(st, 4 * st.d0)
    dp.run(st)
    cp = CohesionPass(st)
    force = cp.forces(st, dp.rho_cohesion)
    assert np.abs(force.sum(axis=0)).max() < 1e-12 * np.abs(force).sum()
    accel = np.linalg.norm(force / st.mass[:, None], axis=1)
    assert 0.5 < np.median(accel[st.saturation > 0.5]) < 20.0
    p = st.x.copy()
    assert StrandSeparation(st).run(p, st, iterations=60) == 0


def benchmark(repeats=60):
    """Milliseconds per call at 1000 x 32 (best of ``repeats``)."""
    st = scalp_state()
    dp = DensityPass(st, 4 * st.d0)
    cp = CohesionPass(st)
    sep = StrandSeparation(st)
    ex = WaterExchange(st)
    p = st.x.copy()

    def separation():
        p[:] = st.x
        sep.run(p, st)

    jobs = {'grid build (density grid)': lambda: dp.grid.build(st.x, st.n),
            'density (incl. build)': lambda: dp.run(st),
            'cohesion (incl. build)': lambda: cp.forces(st, dp.rho_cohesion),
            'separation, 4 iterations': separation,
            'water exchange': lambda: ex.run(st, 1 / 60, 0.05)}
    for name, job in jobs.items():
        job()
        best = min(_timed(job) for _ in range(repeats))
        print(f'{name:28s} {best * 1e3:7.2f} ms')


def _timed(job):
    t0 = time.perf_counter()
    job()
    return time.perf_counter() - t0


if __name__ == '__main__':
    benchmark()
