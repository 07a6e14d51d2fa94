"""Water in hair particles: bounds, water balance, dt independence, dripping, gravity, mass."""

import numpy as np
import pytest

from wethair_ros.sim.saturation import SaturationPass, WetnessRates
from wethair_ros.sim.model import HairModel
from wethair_ros.sim.state import HairState

MASS_DRY = 1e-4
DEFAULT = WetnessRates.from_config()
NO_TRANSPORT = DEFAULT._replace(diffusion_along=0.0, gravity_flow=0.0)


def bent_strands(n_strands=12, m=16, length=0.25, seed=0):
    """Strands bent in the x-z plane: hanging arcs, hooks whose tips point up, a few flat."""
    rng = np.random.default_rng(seed)
    points = []
    for s in range(n_strands):
        t = np.linspace(0.0, 1.0, m - 1)
        start = rng.uniform(-0.5, 2.0)                  # angle from straight down
        bend = rng.uniform(-1.0, 4.0)                   # total turning along the strand
        angle = start + bend * t
        direction = np.stack([np.sin(angle), np.zeros_like(angle), -np.cos(angle)], axis=1)
        seg = length / (m - 1) * rng.uniform(0.8, 1.2, size=(m - 1, 1))
        p = np.vstack([np.zeros(3), np.cumsum(direction * seg, axis=0)])
        points.append(p + [0.0, 0.01 * s, 0.0])
    rest = np.concatenate(points)
    state = HairState(HairModel(rest, np.arange(n_strands) * m, np.full(n_strands, m), 0.001,
                                MASS_DRY))
    state.x[:] = rest
    return state


def straight_strand_state(directions, m=12, length=0.2):
    """One straight strand per direction (unit vector root -> tip), roots side by side."""
    rest = np.concatenate([np.outer(np.linspace(0.0, length, m), d) + [0.0, 0.05 * k, 0.0]
                           for k, d in enumerate(directions)])
    n = len(directions)
    state = HairState(HairModel(rest, np.arange(n) * m, np.full(n, m), 0.001, MASS_DRY))
    state.x[:] = rest
    return state


def balance_error(sp, state, stored0):
    """|absorbed - dripped - evaporated - change of stored water|."""
    return abs(sp.absorbed - sp.dripped - sp.evaporated - (sp.stored_water(state) - stored0))


def exchange_between_strands(state, sp, rate, dt, rng):
    """A conservative outside exchange, as cohesion's diffusion across strands would do."""
    n = state.n
    i = rng.integers(0, n, size=n // 4)
    j = rng.integers(0, n, size=n // 4)
    keep = state.strand[i] != state.strand[j]
    for a, b in zip(i[keep], j[keep]):
        cap_a, cap_b = sp.water_capacity[a], sp.water_capacity[b]
        flow = (1.0 - np.exp(-rate * dt)) * (state.saturation[a] - state.saturation[b]) \
            * min(cap_a, cap_b) / 2.0
        state.saturation[a] -= flow / cap_a
        state.saturation[b] += flow / cap_b


@pytest.mark.parametrize('dt', [1e-4, 1e-2, 0.1, 0.5])
def test_saturation_stays_in_unit_interval_under_extreme_rates(dt):
    state = bent_strands(seed=1)
    rng = np.random.default_rng(2)
    state.saturation[:] = rng.uniform(0.0, 1.0, state.n)
    sp = SaturationPass(state)
    stored0 = sp.stored_water(state)
    extreme = WetnessRates(1.0, 100.0, 100.0, 100.0, 100.0, 0.95, 1.0, 0.5, 1.0)
    transport_only = extreme._replace(absorption_rate=0.0, drying_rate=0.0, capacity=1.0)
    for rates in (extreme, transport_only, extreme._replace(drying_rate=0.0)):
        for target in (1.0, 0.0, 0.6, 1.0):
            for _ in range(5):
                sp.run(state, target, dt, rates)
                assert state.saturation.min() >= 0.0
                assert state.saturation.max() <= 1.0
    # The bounds come from the scheme, not from clipping: the guard moved only round-off.
    assert sp.clamped <= 1e-12 * sp.absorbed
    assert balance_error(sp, state, stored0) <= 1e-9 * sp.absorbed


def test_water_balance_over_1000_steps_with_outside_exchange():
    state = bent_strands(seed=3)
    sp = SaturationPass(state)
    rng = np.random.default_rng(4)
    stored0 = sp.stored_water(state)
    rates = DEFAULT._replace(gravity_flow=2.0, diffusion_along=1.0)
    rest = state.rest_local.copy()
    for step in range(1000):
        # The strands swing, so the gravity slopes change from step to step.
        phi = 0.8 * np.sin(step / 50.0)
        c, s = np.cos(phi), np.sin(phi)
        state.x[:, 0] = c * rest[:, 0] - s * rest[:, 2]
        state.x[:, 2] = s * rest[:, 0] + c * rest[:, 2]
        if step < 400:                             # soaked evenly: the tips drip
            target, rates = 1.0, rates._replace(drying_rate=0.02, tip_exponent=0.0)
        elif step < 700:
            target, rates = 0.3, rates._replace(drying_rate=0.3, tip_exponent=1.0)
        else:
            target, rates = 0.0, rates._replace(drying_rate=1.0)
        sp.run(state, target, 1.0 / 60.0, rates)
        exchange_between_strands(state, sp, 5.0, 1.0 / 60.0, rng)
    assert sp.absorbed > 0.0 and sp.dripped > 0.0 and sp.evaporated > 0.0
    scale = max(sp.absorbed, sp.dripped + sp.evaporated)
    assert balance_error(sp, state, stored0) <= 1e-6 * scale


def test_results_nearly_independent_of_dt():
    def wet_for_one_second(dt, rates):
        state = bent_strands(seed=5)
        sp = SaturationPass(state)
        for _ in range(int(round(1.0 / dt))):
            sp.run(state, 1.0, dt, rates)
        return state.saturation.copy(), sp

    for rates, tolerance in ((DEFAULT, 2e-5),
                             (DEFAULT._replace(diffusion_along=5.0, gravity_flow=3.0), 1e-3)):
        coarse, sp_coarse = wet_for_one_second(1.0 / 60.0, rates)
        fine, sp_fine = wet_for_one_second(1.0 / 240.0, rates)
        assert np.abs(coarse - fine).max() <= tolerance
        assert abs(sp_coarse.absorbed - sp_fine.absorbed) <= tolerance * sp_fine.absorbed


def test_dry_hair_stays_exactly_dry():
    state = bent_strands(seed=6)
    sp = SaturationPass(state)
    rates = DEFAULT._replace(gravity_flow=5.0, diffusion_along=5.0, drying_rate=1.0)
    for _ in range(200):
        sp.run(state, 0.0, 1.0 / 60.0, rates)
    assert np.all(state.saturation == 0.0)
    assert sp.absorbed == 0.0 and sp.dripped == 0.0 and sp.evaporated == 0.0 and sp.drips == 0
    assert np.array_equal(state.mass, state.mass_dry)
    assert np.all(sp.stiffness_scale == 1.0) and np.all(sp.damping_scale == 1.0)


def test_soaked_hair_is_wetter_at_the_tips_and_drips():
    state = straight_strand_state([(0.0, 0.0, -1.0), (0.6, 0.0, -0.8), (0.8, 0.0, -0.6)], m=16)
    sp = SaturationPass(state)
    for _ in range(3000):                          # five minutes under the shower
        sp.run(state, 1.0, 0.1, DEFAULT)
    tips = state.strand_offset + state.strand_count - 1
    roots = state.strand_offset
    assert np.allclose(state.saturation[tips], DEFAULT.capacity)
    assert np.all(state.saturation[roots] < state.saturation[tips])
    assert sp.drips > 0
    assert sp.dripped >= sp.drips * sp.drop_mass
    for s in range(state.n_strands):               # drier at the root, wetter along (fig. 1b)
        profile = state.saturation[state.strand_slice(s)]
        assert profile[: 8].mean() < profile[8:].mean()


def test_absorption_alone_reaches_the_fig1b_profile():
    state = bent_strands(seed=7)
    sp = SaturationPass(state)
    for exponent in (0.0, 1.0, 2.5):
        state.saturation[:] = 0.0
        rates = NO_TRANSPORT._replace(tip_exponent=exponent, drying_rate=0.0, capacity=1.0)
        for _ in range(40):
            sp.run(state, 0.8, 0.5, rates)
        assert np.allclose(state.saturation, 0.8 * state.arc ** exponent, atol=1e-6)


def test_absorption_and_drying_are_exact_exponentials_for_any_dt():
    state = bent_strands(n_strands=2, seed=8)
    a, e = 2.0, 0.5
    rates = NO_TRANSPORT._replace(tip_exponent=0.0, absorption_rate=a, drying_rate=e,
                                  capacity=1.0)
    s_eq = a * 0.9 / (a + e)
    for dt in (1e-3, 1.0 / 60.0, 0.25):
        state.saturation[:] = 0.1
        sp = SaturationPass(state)
        steps = int(round(1.0 / dt))
        for _ in range(steps):
            sp.run(state, 0.9, dt, rates)
        t = steps * dt
        expected = s_eq + (0.1 - s_eq) * np.exp(-(a + e) * t)
        assert np.allclose(state.saturation, expected, rtol=1e-12)
        # Above the target only drying acts, until S crosses the target inside a step.
        state.saturation[:] = 0.8
        for _ in range(steps):
            sp.run(state, 0.5, dt, rates)
        t_cross = np.log(0.8 / 0.5) / e
        s_eq = a * 0.5 / (a + e)
        expected = s_eq + (0.5 - s_eq) * np.exp(-(a + e) * (t - t_cross))
        assert np.allclose(state.saturation, expected, rtol=1e-12)
        s_eq = a * 0.9 / (a + e)


def test_gravity_moves_water_downhill_only():
    down, up, flat = (0.0, 0.0, -1.0), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)
    state = straight_strand_state([down, up, flat, (0.6, 0.0, -0.8)])
    state.saturation[:] = 0.5
    sp = SaturationPass(state)
    rates = NO_TRANSPORT._replace(absorption_rate=0.0, drying_rate=0.0, gravity_flow=1.0,
                                  capacity=1.0)

    def water_height(s):
        sl = state.strand_slice(s)
        water = state.saturation[sl] * sp.water_capacity[sl]
        return np.dot(water, state.x[sl, 2]) / water.sum()

    heights = [[water_height(s) for s in range(4)]]
    for _ in range(120):
        sp.run(state, 0.0, 1.0 / 60.0, rates)
        heights.append([water_height(s) for s in range(4)])
    heights = np.array(heights)
    for s in (0, 1, 3):                            # the water's centre only ever sinks
        assert np.all(np.diff(heights[:, s]) < 0.0)
    hanging, pointing_up = state.strand_slice(0), state.strand_slice(1)
    assert state.saturation[hanging][-1] > 0.5 > state.saturation[hanging][0]
    assert state.saturation[pointing_up][0] > 0.5 > state.saturation[pointing_up][-1]
    assert np.all(state.saturation[state.strand_slice(2)] == 0.5)   # flat: no flow
    assert sp.dripped == 0.0 and abs(sp.stored_water(state) - 0.5 * sp.water_capacity.sum()) \
        <= 1e-15


def test_mass_stiffness_and_damping_follow_saturation():
    state = bent_strands(seed=9)
    sp = SaturationPass(state)
    rates = DEFAULT._replace(mass_gain=2.0, stiffness_gain=0.7, damping_gain=1.5)
    for _ in range(120):
        sp.run(state, 1.0, 1.0 / 60.0, rates)
    s = state.saturation
    assert s.max() > 0.5
    assert np.allclose(state.mass, MASS_DRY * (1.0 + 2.0 * s), rtol=1e-15)
    assert np.allclose(sp.stiffness_scale, 1.0 + 0.7 * s, rtol=1e-15)
    assert np.allclose(sp.damping_scale, 1.0 + 1.5 * s, rtol=1e-15)
    wettest, driest = np.argmax(s), np.argmin(s)
    assert state.mass[wettest] > state.mass[driest]


def test_water_capacity_is_the_strand_length_share():
    state = bent_strands(seed=10)
    sp = SaturationPass(state, water_per_metre=0.02)
    total_length = state.rest_length.sum()
    assert np.isclose(sp.water_capacity.sum(), 0.02 * total_length, rtol=1e-12)
    roots = state.strand_offset
    assert np.allclose(sp.water_capacity[roots], 0.01 * state.rest_length[roots + 1])


def test_numba_matches_numpy_reference():
    states = [bent_strands(seed=11), bent_strands(seed=11)]
    rng = np.random.default_rng(12)
    start = rng.uniform(0.0, 1.0, states[0].n)
    passes = []
    for state in states:
        state.saturation[:] = start
        passes.append(SaturationPass(state, drop_mass=1e-6))
    fast = DEFAULT._replace(absorption_rate=3.0, drying_rate=0.7, diffusion_along=4.0,
                            gravity_flow=6.0, tip_exponent=1.7, mass_gain=1.3)
    schedule = [(0.9, 1.0 / 60.0, DEFAULT), (1.0, 0.05, fast._replace(drying_rate=0.0)),
                (0.2, 0.05, fast),
                (0.7, 0.3, fast._replace(tip_exponent=0.0)),
                (0.0, 1.0 / 30.0, fast)]
    for target, dt, rates in schedule:
        for _ in range(25):
            passes[0].run(states[0], target, dt, rates)
            passes[1].run_reference(states[1], target, dt, rates)
    a, b = states
    assert passes[0].drips > 0 and passes[0].drips == passes[1].drips
    assert np.allclose(a.saturation, b.saturation, rtol=0.0, atol=1e-9)
    assert np.allclose(a.mass, b.mass, rtol=1e-9, atol=0.0)
    assert np.allclose(passes[0].stiffness_scale, passes[1].stiffness_scale, atol=1e-9)
    assert np.allclose(passes[0].damping_scale, passes[1].damping_scale, atol=1e-9)
    for total in ('absorbed', 'dripped', 'evaporated'):
        assert np.isclose(getattr(passes[0], total), getattr(passes[1], total),
                          rtol=1e-9, atol=0.0)
