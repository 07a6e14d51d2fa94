"""Render strands: rooted on the scalp, following the guides and the head, gathered when wet."""

import contextlib

import numba
import numpy as np
import pytest
from builtin_interfaces.msg import Time
from rclpy.serialization import deserialize_message, serialize_message
from visualization_msgs.msg import Marker, MarkerArray

from wethair_ros.messages import build_marker_array_reference, build_marker_array_serialized
from wethair_ros.sim import groom as grooms
from wethair_ros.sim.render_strands import (build_render_strands_reference, ROOT_SPREAD,
                                            RenderStrands)
from wethair_ros.sim.simulator import HairSimulator
from wethair_ros.sim.transforms import quat_from_axis_angle, quat_to_matrix

DT = 1.0 / 60.0
# The build is float32: a point within a few roundings of coordinates of ~0.3 m (an ulp is
# 3e-8 m) of the float64 reference. Half a micrometre, a hundredth of a hair's width.
POSITION_ATOL = 5e-7
SATURATION_ATOL = 1e-6
SCENE = {'groom.strands': 60, 'groom.particles_per_strand': 12, 'render.strands_per_guide': 6}


def sim_of(**params):
    return HairSimulator({**SCENE, **{k.replace('__', '.'): v for k, v in params.items()}})


def shake(sim, steps, amplitude=0.6, frequency=1.5):
    """Turn the head about z and tilt it, as a person shaking their head."""
    for k in range(steps):
        t = (sim.steps + 1) * DT
        angle = amplitude * np.sin(2 * np.pi * frequency * t)
        q = quat_from_axis_angle(np.array([0.3, 0.0, 1.0]), angle)
        sim.set_head_pose(np.array([0.0, 0.0, 0.02 * np.sin(2 * np.pi * t)]), q)
        sim.step(DT)


def spread(render, guide_positions_at, points):
    """Mean distance of render points ``points`` (index k along each strand) to their guide's,
    in ``render``'s last build."""
    out = render.output
    dists = []
    for k in points:
        has = out.curve_count > k
        pos = out.positions[out.curve_offset[has] + k]
        dists.append(np.linalg.norm(pos - guide_positions_at(render.guides[has, 0], k),
                                    axis=1).mean())
    return np.array(dists)


def guide_points(sim):
    st = sim.state
    return lambda guides, k: st.x[st.strand_offset[guides] + k]


def test_off_builds_nothing():
    sim = sim_of(render__strands_per_guide=0)
    sim.step(DT)
    assert sim.render is None and sim.render_output is None and sim.render_ms == 0.0
    assert sim.stats()['render_ms'] == 0.0


def test_built_when_read_for_the_state_they_are_read_in(monkeypatch):
    """Steps nobody draws build no render strands; a read after a step, a reset or carrying
    the hair builds them once, for the state as it is then."""
    sim = sim_of(wetness__initial=1.0)
    builds = []
    build = sim.render.build
    monkeypatch.setattr(sim.render, 'build', lambda *a: (builds.append(1), build(*a))[1])
    shake(sim, 3)
    assert builds == []
    out = sim.render_output
    assert builds == [1] and sim.render_output is out and builds == [1]   # once a state
    np.testing.assert_allclose(out.positions[out.curve_offset],
                               sim.head.to_world(sim.render.root_local), atol=POSITION_ATOL)
    sim.carry_to([0.1, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose(sim.render_output.positions[out.curve_offset],
                               sim.head.to_world(sim.render.root_local), atol=POSITION_ATOL)
    assert builds == [1, 1] and sim.stats()['render_ms'] > 0.0


def test_layout_counts_and_lengths():
    sim = sim_of()
    out = sim.render_output
    assert out.n_strands == 60 * 6
    np.testing.assert_array_equal(np.bincount(out.guide, minlength=60), 6)
    # up to 10 % shorter than the guides, in whole segments; stored one after the other
    assert out.curve_count.max() <= 12 and out.curve_count.min() >= 12 - 2
    np.testing.assert_array_equal(out.curve_offset[1:], np.cumsum(out.curve_count)[:-1])
    assert out.count == out.curve_count.sum() == out.positions.shape[0]
    np.testing.assert_array_equal(out.curve_index, np.arange(out.count))
    # float32, what the consumers draw; rows of x, y, z
    assert out.positions.dtype == out.saturation.dtype == np.float32
    assert out.positions.shape == (out.count, 3) and out.saturation.shape == (out.count,)
    assert out.positions.flags.c_contiguous


def test_roots_on_the_scalp_around_their_guide_and_following_the_head():
    sim = sim_of()
    render, st = sim.render, sim.state
    axes = sim.head.semi_axes + sim.params['groom.hair_radius']
    # On the collision ellipsoid, where the guide roots are.
    np.testing.assert_allclose(np.linalg.norm(render.root_local / axes, axis=1), 1.0,
                               rtol=0, atol=1e-12)
    roots = st.rest_local[st.strand_offset]
    nearest = np.sort(np.linalg.norm(roots[:, None] - roots[None], axis=2), axis=1)[:, 1]
    own = render.guides[:, 0]
    from_own = np.linalg.norm(render.root_local - roots[own], axis=1)
    assert np.all(from_own <= 1.05 * ROOT_SPREAD * nearest[own])
    assert np.median(from_own) > 0.2 * np.median(nearest)          # spread, not on the guide
    for _ in range(3):
        shake(sim, 10)
        out = sim.render_output                  # built on this read, for the moved state
        np.testing.assert_allclose(out.positions[out.curve_offset],
                                   sim.head.to_world(render.root_local), rtol=0,
                                   atol=POSITION_ATOL)
    assert sim.head.quaternion[3] < 0.9999                         # the head really turned


def test_kernel_equals_the_numpy_reference_on_a_moving_wet_head():
    sim = sim_of(wetness__initial=1.0)
    shake(sim, 40)
    st, render = sim.state, sim.render
    ref_pos, ref_sat = build_render_strands_reference(
        render, st.x, st.saturation, st.strand_offset, st.strand_count, sim.head.matrix(),
        sim.head.position, sim._collision_axes, True, sim.params['render.gather'])
    np.testing.assert_allclose(sim.render_output.positions, ref_pos, rtol=0,
                               atol=POSITION_ATOL)
    np.testing.assert_allclose(sim.render_output.saturation, ref_sat, rtol=0,
                               atol=SATURATION_ATOL)
    assert ref_sat.max() > 0.5


def test_kernel_equals_the_numpy_reference_with_guides_of_unequal_lengths():
    """Guides of 6 .. 16 particles: points past a guide's tip read that tip."""
    g = grooms.scalp_cap(80, 16, 0.25, 0.1)
    rng = np.random.default_rng(5)
    counts = rng.integers(6, 17, size=80).astype(np.int32)
    keep = np.concatenate([np.arange(o, o + c) for o, c in zip(g.strand_offset, counts)])
    offsets = (np.cumsum(counts) - counts).astype(np.int32)
    axes = np.full(3, 0.101)
    render = RenderStrands(g.rest_local[keep], offsets, counts, 7, scalp_axes=axes)
    q = quat_from_axis_angle(np.array([0.2, 1.0, 0.3]), 0.7)
    rot, trans = quat_to_matrix(q), np.array([0.01, -0.02, 0.03])
    x = g.rest_local[keep] @ rot.T + trans + 0.01 * rng.standard_normal((keep.size, 3))
    saturation = rng.uniform(size=keep.size)
    for collide in (True, False):
        out = render.build(x, saturation, offsets, counts, rot, trans, axes, collide, 0.85)
        ref_pos, ref_sat = build_render_strands_reference(
            render, x, saturation, offsets, counts, rot, trans, axes, collide, 0.85)
        np.testing.assert_allclose(out.positions, ref_pos, rtol=0, atol=POSITION_ATOL)
        np.testing.assert_allclose(out.saturation, ref_sat, rtol=0, atol=SATURATION_ATOL)


@pytest.mark.parametrize('n_guides, per_guide', [(1, 1), (1, 3), (2, 5), (80, 1), (80, 9)])
def test_kernel_equals_the_numpy_reference_for_any_number_of_strands(n_guides, per_guide):
    """Fewer render strands than the build's chunks, about one a chunk, and many."""
    g = grooms.two_strands(particles=9) if n_guides <= 2 else grooms.scalp_cap(80, 16, 0.25, 0.1)
    particles = g.strand_offset[n_guides - 1] + g.strand_count[n_guides - 1]
    offsets, counts = g.strand_offset[:n_guides], g.strand_count[:n_guides]
    render = RenderStrands(g.rest_local[:particles], offsets, counts, per_guide, seed=3)
    assert render.n_strands == n_guides * per_guide
    rng = np.random.default_rng(n_guides + per_guide)
    rot = quat_to_matrix(quat_from_axis_angle(np.array([1.0, 0.2, 0.4]), 0.5))
    trans = np.array([0.02, 0.01, -0.03])
    x = g.rest_local[:particles] @ rot.T + trans + 0.01 * rng.standard_normal((particles, 3))
    saturation = rng.uniform(size=particles)
    axes = np.full(3, 0.101)
    # The buffers with guard points after them: a strand's points past its end may land on
    # the next strand's, never past the last strand.
    out, guard = render.output, render.points
    positions = np.full((out.count + guard, 3), 7.0, dtype=np.float32)
    saturation_out = np.full(out.count + guard, 7.0, dtype=np.float32)
    out.positions, out.saturation = positions[:out.count], saturation_out[:out.count]
    out = render.build(x, saturation, offsets, counts, rot, trans, axes, True, 0.85)
    ref_pos, ref_sat = build_render_strands_reference(
        render, x, saturation, offsets, counts, rot, trans, axes, True, 0.85)
    np.testing.assert_allclose(out.positions, ref_pos, rtol=0, atol=POSITION_ATOL)
    np.testing.assert_allclose(out.saturation, ref_sat, rtol=0, atol=SATURATION_ATOL)
    assert np.all(positions[out.count:] == 7.0) and np.all(saturation_out[out.count:] == 7.0)


def test_render_strands_follow_their_guides():
    """Each point stays within the reach of its three guides' points at the same index."""
    sim = sim_of()
    shake(sim, 60)
    render, st = sim.render, sim.state
    out = sim.render_output
    for r in range(0, render.n_strands, 7):
        pts = out.positions[out.curve_offset[r]:out.curve_offset[r] + out.curve_count[r]]
        k = np.arange(len(pts))
        g = st.x[st.strand_offset[render.guides[r]][:, None] + k[None]]       # (3, c, 3)
        reach = np.linalg.norm(g - pts[None], axis=2).min(axis=0)
        bound = (np.linalg.norm(g - g.mean(axis=0), axis=2).max(axis=0)
                 + np.linalg.norm(render.offset[r]) + np.linalg.norm(render.jitter[r]))
        assert np.all(reach <= bound + POSITION_ATOL)


def test_dry_spread_between_guides_soaked_gathered_tips_tighter_than_roots():
    """One moved state, rebuilt dry and soaked: wet strands gather onto their guide, most at
    the tips; dry ones keep their spread from root to tip."""
    sim = sim_of()
    shake(sim, 30)
    st, render = sim.state, sim.render
    at = guide_points(sim)
    tip, mid, near_root = 9, 6, 2        # particle indices (12 per guide, some strands shorter)

    def rebuild(s):
        saturation = np.full(st.n, s)
        render.build(st.x, saturation, st.strand_offset, st.strand_count, sim.head.matrix(),
                     sim.head.position, sim._collision_axes, True, sim.params['render.gather'])
        return spread(render, at, [near_root, mid, tip])

    dry, soaked = rebuild(0.0), rebuild(1.0)
    assert dry[2] > 0.8 * dry[0] > 0.0               # dry: spread from root to tip
    assert soaked[2] < 0.4 * dry[2]                  # soaked: gathered onto the guides
    assert soaked[2] / dry[2] < soaked[0] / dry[0]   # the tips tighter than the roots
    assert soaked[1] / dry[1] < soaked[0] / dry[0]


def test_soaked_hair_after_motion_is_gathered_into_wisps_dry_hair_is_not():
    """The real simulation, dry against soaked, under the same head motion."""
    runs = {}
    for wetness in (0.0, 1.0):
        sim = sim_of(wetness__initial=wetness)
        shake(sim, 90)
        assert sim.render_output is sim.render.output      # the read builds them
        runs[wetness] = spread(sim.render, guide_points(sim), [2, 10])
    dry, wet = runs[0.0], runs[1.0]
    assert wet[1] < 0.5 * dry[1]
    assert wet[1] / wet[0] < 0.7                     # tighter at the tips than near the roots


def test_no_render_point_inside_the_head():
    sim = sim_of(wetness__initial=1.0)
    for _ in range(4):
        shake(sim, 15, amplitude=1.2)
        local = (sim.render_output.positions - sim.head.position) @ sim.head.matrix()
        level = np.linalg.norm(local / sim._collision_axes, axis=1)
        assert level.min() >= 1.0 - 1e-6        # on it, to float32 roundings


def test_deterministic_for_a_seed_and_a_thread_count():
    def run(seed, threads):
        sim = sim_of(groom__seed=seed, threads=threads, wetness__initial=0.7)
        shake(sim, 20)
        return sim.render_output.positions.copy(), sim.render.root_local

    a, roots = run(3, 1)
    np.testing.assert_array_equal(a, run(3, 1)[0])
    if numba.config.NUMBA_NUM_THREADS > 1:
        np.testing.assert_array_equal(a, run(3, 2)[0])
    assert np.abs(roots - run(4, 1)[1]).max() > 1e-3      # another seed, other hairs


def test_finite_always_and_no_allocation_per_step():
    sim = sim_of(wetness__initial=1.0)
    out = sim.render_output
    buffers = [a.__array_interface__['data'][0] for a in (out.positions, out.saturation)]
    rng = np.random.default_rng(0)
    for _ in range(20):              # violent poses: jumps, flips
        q = rng.standard_normal(4)
        sim.set_head_pose(rng.uniform(-0.3, 0.3, 3), q / np.linalg.norm(q))
        sim.step(DT)
        assert np.isfinite(sim.render_output.positions).all()
        assert np.isfinite(sim.render_output.saturation).all()
    sim.reset()
    assert sim.render_output is out
    assert [a.__array_interface__['data'][0] for a in (out.positions, out.saturation)] \
        == buffers


def test_grooms_without_a_plane_of_roots():
    """Two strands (roots on a line) and one strand: spread across the strand instead."""
    g = grooms.two_strands(particles=9)
    render = RenderStrands(g.rest_local, g.strand_offset, g.strand_count, 5, seed=1)
    roots = g.rest_local[g.strand_offset]
    across = render.root_local - roots[render.guides[:, 0]]
    assert np.abs(across[:, 2]).max() < 1e-12          # horizontal: across the strands
    assert np.linalg.norm(across, axis=1).max() > 1e-4
    np.testing.assert_allclose(render.weights.sum(axis=1), 1.0)
    one = RenderStrands(g.rest_local[:9], g.strand_offset[:1], g.strand_count[:1], 4)
    assert np.all(one.guides == 0) and np.isfinite(one.offset).all()
    sim = HairSimulator({'groom.kind': 'two_strands', 'render.strands_per_guide': 3,
                         'wetness.initial': 1.0})
    sim.step(DT)
    assert sim.render_output.n_strands == 6 and np.isfinite(sim.render_output.positions).all()


def test_bundle_groom_hangs_free_below_the_head_and_renders():
    g = grooms.bundle(120, 16, 0.2, 0.1, disc_radius=0.02, hair_radius=0.001, seed=2)
    roots = g.rest_local[g.strand_offset]
    assert np.allclose(roots[:, 2], roots[0, 2]) and roots[0, 2] < -0.101      # under the head
    assert np.linalg.norm(roots[:, :2], axis=1).max() <= 0.02
    strands = g.rest_local.reshape(120, 16, 3)
    assert np.all(np.diff(strands[:, :, 2], axis=1) < 0)                        # hanging down
    assert np.all(np.linalg.norm(g.rest_local, axis=1) > 0.101)                # outside it
    sim = HairSimulator({'groom.kind': 'bundle', 'groom.strands': 120,
                         'groom.particles_per_strand': 16, 'render.strands_per_guide': 4,
                         'wetness.initial': 1.0})
    shake(sim, 30)
    assert np.isfinite(sim.state.x).all() and sim.strand_resets == 0
    render_roots = sim.render.root_local
    assert np.abs(render_roots[:, 2] - roots[0, 2]).max() < 1e-9               # in the disc


def test_render_markers_are_the_reference_line_lists():
    sim = sim_of(wetness__initial=1.0)
    shake(sim, 10)
    out = sim.render_output
    stamp = Time(sec=3, nanosec=5)
    data = build_marker_array_serialized(out, stamp, 'world', max_strands=150)
    msg = deserialize_message(data, MarkerArray)
    reference = build_marker_array_reference(out, stamp, 'world', max_strands=150)
    assert msg == deserialize_message(serialize_message(reference), MarkerArray)
    assert all(m.type == Marker.LINE_LIST and m.ns == 'strands' for m in msg.markers)
    drawn = (np.arange(150) * out.n_strands) // 150
    assert sum(len(m.points) for m in msg.markers) == 2 * (out.curve_count[drawn] - 1).sum()


@pytest.mark.parametrize('per_guide', [1, 20])
def test_set_up_is_bounded_by_the_neighbourhood(per_guide):
    """Every render strand interpolates its clump guide and guides next to it."""
    sim = sim_of(render__strands_per_guide=per_guide)
    st, render = sim.state, sim.render
    roots = st.rest_local[st.strand_offset]
    np.testing.assert_allclose(render.weights.sum(axis=1), 1.0)
    assert render.weights.min() >= 0.0
    nearest = np.sort(np.linalg.norm(roots[:, None] - roots[None], axis=2), axis=1)[:, 1]
    span = np.linalg.norm(roots[render.guides] - roots[render.guides[:, :1]], axis=2).max()
    assert span < 2.0 * nearest.max()       # neighbours, not guides across the head
    # the clump guide is the nearest guide root to the render root
    d = np.linalg.norm(render.root_local[:, None] - roots[None], axis=2)
    np.testing.assert_array_equal(render.guides[:, 0], d.argmin(axis=1))


@pytest.mark.parametrize('max_strands, max_render', [(60, 1000), (20, 1000), (60, 100)])
def test_rerun_logs_the_render_strands_of_the_logged_guides(tmp_path, max_strands, max_render):
    from test_rerun_log import column, glue_strips, read_recording, rerun_verify
    from wethair_ros.rerun_log import pick_strands, RerunLogger
    sim = sim_of(wetness__initial=1.0)
    shake(sim, 10)
    out = sim.render_output
    path = tmp_path / 'render.rrd'
    logger = RerunLogger('file', path=str(path), decimation=1, max_strands=max_strands,
                         max_render_strands=max_render)
    args = (1, DT, None, sim.head.position, sim.head.quaternion, sim.output, sim.stats())
    assert logger.log_frame(*args, out)
    assert logger.log_frame(*args)                              # no render strands: none
    logger.close()
    assert rerun_verify(path).returncode == 0
    guides = pick_strands(60, max_strands)
    strands = np.flatnonzero(np.isin(out.guide, guides))
    strands = strands[pick_strands(strands.size, max_render)]
    strips = column(read_recording(path)['/world/hair/render_strands']['temporal'],
                    'LineStrips3D:strips')
    assert len(strips) == 1
    wanted = np.concatenate([np.arange(o, o + c) for o, c in
                             zip(out.curve_offset[strands], out.curve_count[strands])])
    np.testing.assert_array_equal(glue_strips(strips[0]),
                                  out.positions[wanted].astype(np.float32))


@contextlib.contextmanager
def node_and_probe(domain, params):
    """The node in its own process (ready) and a probe node here; both stopped after."""
    from ros_helpers import NodeProcess, Probe
    proc = NodeProcess(domain, params)
    probe = Probe(domain)
    try:
        proc.wait_ready()
        yield proc, probe
    finally:
        probe.close()
        assert proc.stop() == 0, proc.output()


@pytest.mark.ros
def test_the_node_publishes_render_markers_only_when_asked():
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import PointCloud2
    from wethair_ros.interface import diagnostic_values
    params = {'groom.strands': 40, 'groom.particles_per_strand': 10, 'rerun.mode': 'none',
              'render.strands_per_guide': 5, 'render.markers_decimation': 2,
              'render.markers_max_strands': 150, 'wetness.initial': 1.0}
    with node_and_probe(77, params) as (proc, probe):
        got, diag = [], []
        probe.node.create_subscription(MarkerArray, '/hair/render_markers', got.append, 1)
        probe.node.create_subscription(DiagnosticArray, '/diagnostics', diag.append, 10)
        assert probe.spin_until(lambda: len(got) >= 3 and diag, 30.0), proc.output()
        msg = got[-1]
        assert [m.ns for m in msg.markers] == ['strands', 'strands']     # 150 = 100 + 50
        assert all(m.type == Marker.LINE_LIST for m in msg.markers)
        xyz = np.array([(p.x, p.y, p.z) for m in msg.markers for p in m.points])
        assert len(xyz) >= 150 * 2 * 8 and np.isfinite(xyz).all()
        assert np.linalg.norm(xyz, axis=1).min() > 0.1                    # outside the head
        assert diagnostic_values(diag[-1].status[0])['render_ms'] > 0.0
    with node_and_probe(77, {**params, 'render.markers_decimation': 0}) as (proc, probe):
        got, clouds, diag = [], [], []
        probe.node.create_subscription(MarkerArray, '/hair/render_markers', got.append, 1)
        probe.node.create_subscription(PointCloud2, '/hair/points', clouds.append, 1)
        probe.node.create_subscription(DiagnosticArray, '/diagnostics', diag.append, 10)
        assert probe.spin_until(lambda: len(clouds) >= 10 and diag, 30.0), proc.output()
        assert got == []
        # Nobody draws them (no render markers, no recording): never built.
        assert diagnostic_values(diag[-1].status[0])['render_ms'] == 0.0
