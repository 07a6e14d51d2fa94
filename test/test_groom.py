"""Grooms: the paper's two strands, the scalp cap, and groom files put on the head."""

import numpy as np
import pytest

from groom_files import fringe_groom, fringe_strands, straight_groom, straight_strands
from wethair_ros.sim import groom as grooms
from wethair_ros.sim.config import SimConfig
from wethair_ros.sim.hairfile import HairFileError, write_hair
from wethair_ros.sim.placement import fit_sphere, surface_distance
from wethair_ros.sim.simulator import HairSimulator

HAIR_RADIUS = 0.001


def test_two_strand_scene_is_the_papers():
    g = grooms.two_strands()
    assert g.n_strands == 2 and list(g.strand_count) == [9, 9]
    a, b = g.rest_local[:9], g.rest_local[9:]
    np.testing.assert_allclose(np.linalg.norm(a - b, axis=1), 0.006)   # parallel, 6 mm apart
    assert np.all(np.diff(a[:, 2]) < 0)                                 # hanging down


@pytest.mark.parametrize('scale', [(1.0, 1.0), (0.85, 1.15)])
def test_scalp_roots_on_the_cap_and_strands_outside_the_head(scale):
    g = grooms.scalp_cap(300, 16, 0.25, 0.1, *scale, cap_angle_deg=110.0, hair_radius=0.001)
    axes = 0.1 * np.array([scale[0], scale[1], 1.0]) + 0.001
    r = np.linalg.norm(g.rest_local / axes, axis=1)
    np.testing.assert_allclose(r[g.strand_offset], 1.0, atol=1e-12)
    assert r.min() >= 1.0 - 1e-9
    roots = g.rest_local[g.strand_offset]
    polar = np.degrees(np.arccos(roots[:, 2] / np.linalg.norm(roots, axis=1)))
    assert polar.max() <= 110.0 + 1e-6 and polar.min() < 10.0
    seg = np.linalg.norm(np.diff(g.rest_local.reshape(300, 16, 3), axis=1), axis=2)
    lengths = seg.sum(axis=1)
    assert np.all(np.abs(lengths - 0.25) <= 0.05 * 0.25 + 1e-9)       # +-5 % seeded jitter


def test_curly_groom_is_curly():
    straight = grooms.scalp_cap(50, 32, 0.25, 0.1, seed=1)
    curly = grooms.scalp_cap(50, 32, 0.25, 0.1, curl_radius=0.01, curl_turns=4.0, seed=1)

    def turning(g):
        d = np.diff(g.rest_local.reshape(50, 32, 3), axis=1)
        d /= np.linalg.norm(d, axis=2, keepdims=True)
        return np.degrees(np.arccos(np.clip(np.sum(d[:, 1:] * d[:, :-1], axis=2), -1, 1))).sum()
    assert turning(curly) > 2.0 * turning(straight)


def test_hair_file_groom_round_trips_through_the_simulator(tmp_path):
    scalp = HairSimulator({'groom.strands': 40, 'groom.particles_per_strand': 12})
    st = scalp.state
    strands = [st.rest_local[st.strand_slice(s)] / 0.01 for s in range(st.n_strands)]  # cm
    path = tmp_path / 'scalp.hair'
    write_hair(path, strands, info='test groom')
    from_file = HairSimulator({'groom.kind': 'file', 'groom.file': str(path),
                               'groom.file_fit': 'none', 'groom.segment_length': 0.0,
                               'groom.particles_per_strand': 12})
    assert from_file.state.n_strands == 40
    np.testing.assert_allclose(from_file.state.rest_local, st.rest_local, atol=1e-6)


def test_truncated_hair_file_is_a_clear_error(tmp_path):
    path = tmp_path / 'cut.hair'
    write_hair(path, [np.column_stack([np.zeros(5), np.zeros(5), -np.arange(5.0)])])
    path.write_bytes(path.read_bytes()[:-7])
    with pytest.raises(HairFileError, match='cut.hair'):
        HairSimulator({'groom.kind': 'file', 'groom.file': str(path)})


def file_groom(path, **overrides):
    """The groom the simulator builds from ``path`` with the defaults of a file groom."""
    return grooms.from_config(SimConfig.from_flat(
        {'groom.kind': 'file', 'groom.file': str(path), **overrides}))


def assert_on_the_head(groom, semi_axes=(0.1, 0.1, 0.1), radii=3.0):
    """Roots within ``radii`` hair radii of the collision surface; nothing inside it."""
    axes = np.asarray(semi_axes) + HAIR_RADIUS
    roots = groom.rest_local[groom.strand_offset]
    assert np.abs(surface_distance(roots, axes)).max() <= radii * HAIR_RADIUS
    assert np.linalg.norm(groom.rest_local / axes, axis=1).min() >= 1.0 - 1e-9


@pytest.mark.parametrize('which, up', [('straight', '+z'), ('fringe', '+x')])
def test_a_real_looking_groom_lands_on_the_head_by_default(tmp_path, which, up):
    """Units, offset cap and up axis of the two published grooms: roots on the crown side."""
    write = {'straight': straight_groom, 'fringe': fringe_groom}[which]
    groom = file_groom(write(tmp_path / f'{which}.hair'), **{'groom.file_up_axis': up})
    assert_on_the_head(groom)
    roots = groom.rest_local[groom.strand_offset]
    assert roots[:, 2].mean() > 0.05            # up is up: the roots sit on top of the head
    assert groom.placement.fit == 'head' and groom.placement.off_head == 0
    # The fit found the file's own head: radius 20 units (straight) or 93 mm (fringe).
    assert groom.placement.fitted_radius == pytest.approx(
        {'straight': 20.0, 'fringe': 93.0}[which], rel=1e-3)


def test_fitting_scales_uniformly_so_strands_keep_their_shape(tmp_path):
    strands = straight_strands(200)
    groom = file_groom(straight_groom(tmp_path / 's.hair', 200), **{
        'groom.strands': 1000, 'groom.segment_length': 0.0, 'groom.particles_per_strand': 24})
    scale = 0.101 / 20.0                        # the head's collision radius / the file's
    assert groom.placement.scale == pytest.approx(scale, rel=1e-4)
    # Root to tip, the same vector as in the file, times the scale (z up: no turn).
    got = groom.rest_local[groom.strand_offset + 23] - groom.rest_local[groom.strand_offset]
    want = np.array([s[-1] - s[0] for s in strands]) * scale
    np.testing.assert_allclose(got, want, atol=3 * HAIR_RADIUS)


def test_an_ellipsoid_head_gets_the_roots_on_its_surface(tmp_path):
    groom = file_groom(fringe_groom(tmp_path / 'f.hair'), **{
        'groom.file_up_axis': '+x', 'head.scale_x': 1.2, 'head.scale_y': 0.85})
    assert_on_the_head(groom, semi_axes=0.1 * np.array([1.2, 0.85, 1.0]))


def test_short_strands_get_few_particles_and_long_ones_many(tmp_path):
    """The fringe's 1 cm strands are not bead-sticks: spacing ``groom.segment_length``."""
    groom = file_groom(fringe_groom(tmp_path / 'f.hair'), **{
        'groom.file_up_axis': '+x', 'groom.segment_length': 0.004})
    rest = groom.rest_local
    lengths, spacing = [], []
    for o, c in zip(groom.strand_offset, groom.strand_count):
        seg = np.linalg.norm(np.diff(rest[o:o + c], axis=0), axis=1)
        lengths.append(seg.sum())
        spacing.append(seg.mean())
    lengths, counts = np.array(lengths), groom.strand_count
    short, long_ = lengths < 0.015, lengths > 0.1
    assert short.any() and long_.any()
    assert counts[short].max() <= 4 and counts[long_].min() >= 25
    # Spacing near 4 mm wherever the strand is long enough for 3 particles at that spacing.
    assert np.all(np.abs(np.array(spacing)[lengths > 0.008] - 0.004) <= 0.0015)
    fixed = file_groom(tmp_path / 'f.hair', **{'groom.file_up_axis': '+x',
                                               'groom.segment_length': 0.0,
                                               'groom.particles_per_strand': 20})
    assert np.all(fixed.strand_count == 20)


def test_fit_none_uses_scale_offset_and_up_axis_as_given(tmp_path):
    path = fringe_groom(tmp_path / 'f.hair')
    strands = fringe_strands()
    offset = [-1.65, -0.02, 0.03]
    groom = file_groom(path, **{'groom.file_fit': 'none', 'groom.file_scale': 0.001,
                                'groom.file_offset': offset, 'groom.file_up_axis': '+x',
                                'head.radius': 0.01})
    file_roots = np.array([s[0] for s in strands]) * 0.001
    want = file_roots[:, [1, 2, 0]] + offset      # +x up: file (x, y, z) -> head (z, x, y)
    np.testing.assert_allclose(groom.rest_local[groom.strand_offset], want, atol=1e-6)


def test_a_groom_far_from_the_head_is_reported(tmp_path):
    """A millimetre file read as centimetres, as given: every root is metres off the head."""
    groom = file_groom(fringe_groom(tmp_path / 'f.hair'), **{'groom.file_fit': 'none'})
    assert groom.placement.off_head == groom.n_strands
    assert np.abs(groom.placement.root_distance).min() > 1.0
    assert 'fit none' in groom.placement.describe()


def test_roots_that_outline_no_head_are_a_clear_error(tmp_path):
    """Roots on one ring (one plane): no sphere, and the message says what to do instead."""
    ring = [np.array([[np.cos(a), np.sin(a), 0.0], [np.cos(a), np.sin(a), -1.0]])
            for a in np.linspace(0.0, 2.0 * np.pi, 30, endpoint=False)]
    write_hair(tmp_path / 'ring.hair', ring)
    with pytest.raises(ValueError, match='one plane.*groom.file_fit none'):
        file_groom(tmp_path / 'ring.hair')


def test_sphere_fit_recovers_centre_and_radius_of_a_cap():
    rng = np.random.default_rng(4)
    d = rng.normal(size=(50, 3))
    d[:, 2] = np.abs(d[:, 2]) + 0.5                  # a cap, not the whole sphere
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    centre, radius = fit_sphere([3.0, -1.0, 7.0] + 2.5 * d)
    np.testing.assert_allclose(centre, [3.0, -1.0, 7.0], atol=1e-9)
    assert radius == pytest.approx(2.5)
