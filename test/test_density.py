"""Eq. 3: density and other-strand density from the spatial hash."""

import itertools

import numpy as np
import pytest

from references import density_reference
from wethair_ros.sim.density import DensityPass, isolated_kernel_sum
from wethair_ros.sim.model import HairModel
from wethair_ros.sim.state import HairState


def make_state(x, strand_count, radius=0.001, mass=1e-4):
    """A HairState whose rest shape and current positions are ``x``."""
    counts = np.asarray(strand_count, dtype=np.int32)
    offsets = np.concatenate(([0], np.cumsum(counts)[:-1])).astype(np.int32)
    st = HairState(HairModel(np.asarray(x, dtype=np.float64), offsets, counts, radius, mass))
    st.x[:] = st.rest_local
    return st


def random_strands(rng, n_strands, m, spread, step):
    """Random walks of ``m`` particles from roots spread over a box of side ``spread``."""
    roots = rng.uniform(-spread / 2, spread / 2, (n_strands, 1, 3))
    steps = rng.normal(0.0, step, (n_strands, m, 3))
    steps[:, 0] = 0.0
    return (roots + np.cumsum(steps, axis=1)).reshape(-1, 3), [m] * n_strands


def test_isolated_particle_has_its_own_mass():
    st = make_state([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 5.0, 0.0]], [2, 1])
    st.mass[:] = [1e-4, 2e-4, 3e-4]
    DensityPass(st, 0.03).run(st)
    np.testing.assert_array_equal(st.density, st.mass)      # W(0) = 1, nothing else near
    np.testing.assert_array_equal(st.density_other, 0.0)


def test_regular_lattice_matches_the_analytic_sum():
    """Cubic lattice of spacing a, every x-row a strand, h = 2.5 a: interior particles have
    density m * sum over lattice points within h of (1 - r^2/h^2), and the other-strand part
    excludes the points of their own row."""
    a, h, side = 0.004, 0.01, 9
    idx = np.array(list(itertools.product(range(side), repeat=3)))
    idx = idx[np.lexsort((idx[:, 0], idx[:, 1], idx[:, 2]))]   # x fastest: strands are x rows
    st = make_state(idx * a, [side] * side * side)
    st.mass[:] = 2e-4
    DensityPass(st, h).run(st)
    offsets = np.array(list(itertools.product(range(-3, 4), repeat=3)))
    r2 = (offsets ** 2).sum(axis=1) * a * a
    w = np.where(r2 <= h * h, 1.0 - r2 / (h * h), 0.0)
    total = 2e-4 * w.sum()
    other = 2e-4 * w[(offsets[:, 1] != 0) | (offsets[:, 2] != 0)].sum()
    interior = np.all((idx >= 3) & (idx <= side - 4), axis=1)
    assert interior.sum() == 27
    np.testing.assert_allclose(st.density[interior], total, rtol=1e-12)
    np.testing.assert_allclose(st.density_other[interior], other, rtol=1e-12)
    # a corner sees one octant of the lattice
    corner = np.all(idx == 0, axis=1)
    octant = np.all(offsets >= 0, axis=1)
    np.testing.assert_allclose(st.density[corner], 2e-4 * w[octant].sum(), rtol=1e-12)


@pytest.mark.parametrize('cloud', ['uniform', 'clustered', 'outliers'])
def test_numba_matches_brute_force(cloud):
    rng = np.random.default_rng({'uniform': 1, 'clustered': 2, 'outliers': 3}[cloud])
    if cloud == 'uniform':
        x, counts = random_strands(rng, 60, 25, 0.12, 0.004)
    else:
        x, counts = random_strands(rng, 80, 20, 0.02, 0.002)
    x = np.array(x)
    if cloud == 'outliers':
        x[5] = (1e6, 0.0, 0.0)
        x[6] = (1e6, 0.0, 0.005)
        x[7] = (-3e5, 1e6, 2.0)
    st = make_state(x, counts)
    st.mass[:] = rng.uniform(1e-4, 2e-4, st.n)
    h = 0.016
    DensityPass(st, h).run(st)
    density, other = density_reference(st.x, st.mass, st.strand, h)
    np.testing.assert_allclose(st.density, density, rtol=1e-9, atol=0.0)
    np.testing.assert_allclose(st.density_other, other, rtol=1e-9, atol=1e-9 * st.mass.max())
    assert np.all(st.density >= st.mass * (1.0 - 1e-12))    # the self term is always there
    if cloud == 'outliers':
        np.testing.assert_allclose(st.density[[5, 6]], density[[5, 6]], rtol=1e-12)
        assert st.density[5] > st.mass[5]                   # the two strays see each other


def test_other_strand_density_ignores_own_strand():
    """One strand alone: all of its density is its own, none of it 'other'."""
    z = np.linspace(0.0, -0.25, 32)
    st = make_state(np.column_stack([np.zeros(32), np.zeros(32), z]), [32])
    DensityPass(st, 4 * st.d0).run(st)
    np.testing.assert_array_equal(st.density_other, 0.0)
    assert st.density[10] == pytest.approx(5.25 * st.mass[10], rel=1e-12)   # 1 + 2*2.125


def test_rho_for_cohesion_is_the_mass_at_rest_and_grows_when_hair_gathers():
    m = 20
    z = np.linspace(0.0, -0.2, m)
    rest = np.concatenate([np.column_stack([np.full(m, sx), np.zeros(m), z])
                           for sx in (-0.01, 0.01)])
    st = make_state(rest, [m, m])
    for reference in ('rest', 'isolated'):
        dp = DensityPass(st, 4 * st.d0, reference=reference)
        st.x[:] = rest
        dp.run(st)
        if reference == 'rest':
            np.testing.assert_allclose(dp.rho_cohesion, st.mass, rtol=1e-12)
        else:       # the other strand 2 cm away adds to a lone strand's density
            assert np.all(dp.rho_cohesion > st.mass)
        before = dp.rho_cohesion.copy()
        st.x[:m, 0] = -0.002                                # the strands come together
        st.x[m:, 0] = 0.002
        dp.run(st)
        assert np.all(dp.rho_cohesion > before)
    # the isolated normalisation of a straight strand: 5.25 inside, fewer at the ends
    g = isolated_kernel_sum(rest, st.strand_offset, st.strand_count, 4 * st.d0)
    assert g[10] == pytest.approx(5.25, rel=1e-12)
    assert g[0] == pytest.approx(1 + 0.9375 + 0.75 + 0.4375, rel=1e-12)


def test_density_scales_with_mass_and_support_can_change():
    rng = np.random.default_rng(9)
    x, counts = random_strands(rng, 30, 10, 0.03, 0.003)
    st = make_state(x, counts)
    dp = DensityPass(st, 0.01)
    dp.run(st)
    base = st.density.copy()
    st.mass *= 3.0
    dp.run(st)
    np.testing.assert_allclose(st.density, 3.0 * base, rtol=1e-12)
    dp.set_support(st, 0.02)
    dp.run(st)
    density, _ = density_reference(st.x, st.mass, st.strand, 0.02)
    np.testing.assert_allclose(st.density, density, rtol=1e-9)
