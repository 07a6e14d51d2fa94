"""Tests of the hair/points and hair/markers builders (in-process, no DDS)."""

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import PointCloud2, PointField
from visualization_msgs.msg import Marker, MarkerArray

from wethair_ros import messages as M
from wethair_ros.sim.output import HairOutput

STAMP = Time(sec=1234, nanosec=567890)
HEAD = M.HeadShape(position=(0.01, -0.02, 0.03), orientation=(0.0, 0.0, 0.3, 0.9),
                   semi_axes=(0.11, 0.12, 0.1))


def make_output(n_strands=30, guides=8, refined_corners=((2, 3), (5, 2)), seed=0,
                short_strands=True):
    """A HairOutput as the simulator lays it out, built by hand.

    Strand s hangs from a root on a circle; at each (corner, samples) of ``refined_corners``
    the corner guide is left out of the curve and ``samples`` refined particles between its
    neighbours replace it. Points are ordered strand by strand along the curve (the skipped
    corner guide stays in the points, right before its Bezier samples). Saturation rises from
    root to tip. With ``short_strands`` strand 1 has one guide and strand 2 none.
    """
    rng = np.random.default_rng(seed)
    positions, saturation, strand, refined, curve_index = [], [], [], [], []
    curve_offset, curve_count = [], []
    corners = dict(refined_corners)
    for s in range(n_strands):
        n = guides
        if short_strands and s in (1, 2):
            n = 2 - s          # strand 1: one guide, strand 2: none
        angle = 2.0 * math.pi * s / n_strands
        root = np.array([0.1 * math.cos(angle), 0.1 * math.sin(angle), 0.0])
        guide = root + np.outer(np.arange(n) * 0.008, [0.0, 0.0, -1.0])
        guide += rng.normal(scale=0.002, size=guide.shape)
        curve_offset.append(len(curve_index))
        start = len(curve_index)
        for i in range(n):
            positions.append(guide[i])
            saturation.append(i / max(n - 1, 1))
            strand.append(s)
            refined.append(0)
            if i in corners and 0 < i < n - 1:
                for t in np.linspace(0.0, 1.0, corners[i] + 2)[1:-1]:
                    curve_index.append(len(positions))
                    positions.append((1 - t) * guide[i - 1] + t * guide[i + 1])
                    saturation.append(i / max(n - 1, 1))
                    strand.append(s)
                    refined.append(1)
            else:
                curve_index.append(len(positions) - 1)
        curve_count.append(len(curve_index) - start)
    k = len(positions)
    return HairOutput(
        positions=np.array(positions, dtype=np.float64).reshape(k, 3),
        velocity=np.zeros((k, 3)),
        saturation=np.array(saturation, dtype=np.float64),
        density=rng.uniform(0.0, 5.0, k),
        strand=np.array(strand, dtype=np.uint32),
        refined=np.array(refined, dtype=np.uint8),
        curve_index=np.array(curve_index, dtype=np.int32),
        curve_offset=np.array(curve_offset, dtype=np.int32),
        curve_count=np.array(curve_count, dtype=np.int32))


def with_non_finite(output):
    """A copy of ``output`` with NaN and inf in a few positions, saturations and densities."""
    out = HairOutput(**{name: getattr(output, name).copy()
                        for name in output.__dataclass_fields__})
    out.positions[3, 1] = np.nan
    out.positions[17, 2] = np.inf
    out.saturation[25] = np.nan
    out.density[40] = -np.inf
    return out


# --- hair/points -------------------------------------------------------------------------

def test_point_cloud_layout():
    out = make_output()
    msg = M.build_point_cloud(out, STAMP, 'world')
    fields = [(f.name, f.offset, f.datatype, f.count) for f in msg.fields]
    assert fields == [('x', 0, PointField.FLOAT32, 1), ('y', 4, PointField.FLOAT32, 1),
                      ('z', 8, PointField.FLOAT32, 1),
                      ('saturation', 12, PointField.FLOAT32, 1),
                      ('density', 16, PointField.FLOAT32, 1),
                      ('strand', 20, PointField.UINT32, 1),
                      ('refined', 24, PointField.UINT8, 1), ('rgb', 28, PointField.FLOAT32, 1)]
    for f in msg.fields:     # natural alignment of every field
        assert f.offset % (1 if f.datatype == PointField.UINT8 else 4) == 0
    assert msg.point_step == 32
    assert msg.height == 1
    assert msg.width == out.count == int(np.count_nonzero(out.refined == 0)) + out.refined_count
    assert out.refined_count == 28 * 5      # 2 corners with 3 + 2 samples on 28 long strands
    assert msg.row_step == 32 * msg.width == len(msg.data)
    assert not msg.is_bigendian and msg.is_dense
    assert msg.header.frame_id == 'world' and msg.header.stamp == STAMP
    raw = np.frombuffer(msg.data, np.uint8).reshape(-1, 32)
    assert not raw[:, 25:28].any(), 'padding after refined must be zero'
    # Survives the publish conversion unchanged.
    assert deserialize_message(serialize_message(msg), PointCloud2) == msg


def test_decode_round_trip_equals_input():
    out = make_output()
    cloud = M.decode_point_cloud(M.build_point_cloud(out, STAMP, 'world'))
    assert cloud.shape == (out.count,) and cloud.dtype == M.POINT_DTYPE
    for axis, name in enumerate('xyz'):
        np.testing.assert_array_equal(cloud[name], out.positions[:, axis].astype(np.float32))
    np.testing.assert_array_equal(cloud['saturation'], out.saturation.astype(np.float32))
    np.testing.assert_array_equal(cloud['density'], out.density.astype(np.float32))
    np.testing.assert_array_equal(cloud['strand'], out.strand)
    np.testing.assert_array_equal(cloud['refined'], out.refined)
    np.testing.assert_allclose(cloud['x'], out.positions[:, 0], rtol=1e-7, atol=1e-9)


def test_decode_handles_row_padding_and_big_endian():
    points = np.array([(1.5, 7), (-2.25, 9), (3.0, 11), (4.0, 13)],
                      dtype=[('a', '>f8'), ('b', '>u2')])
    rows = np.zeros((2, 30), np.uint8)      # 2 points of 10 bytes + 10 bytes row padding
    rows[:, :20] = points.view(np.uint8).reshape(2, 20)
    msg = PointCloud2(height=2, width=2, is_bigendian=True, point_step=10, row_step=30,
                      fields=[PointField(name='a', offset=0, datatype=PointField.FLOAT64,
                                         count=1),
                              PointField(name='b', offset=8, datatype=PointField.UINT16,
                                         count=1)])
    msg.data = rows.tobytes()
    cloud = M.decode_point_cloud(msg)
    np.testing.assert_array_equal(cloud['a'], [1.5, -2.25, 3.0, 4.0])
    np.testing.assert_array_equal(cloud['b'], [7, 9, 11, 13])


def rgb_bytes(rgb_float):
    bits = np.asarray(rgb_float, dtype=np.float32).view(np.uint32)
    return (bits >> 24) & 255, (bits >> 16) & 255, (bits >> 8) & 255, bits & 255


def test_rgb_packing_dry_brown_to_wet_dark_blue():
    out = make_output(n_strands=1, refined_corners=(), short_strands=False)
    out.saturation[:] = np.linspace(0.0, 1.0, out.count)
    out.saturation[0], out.saturation[-1] = -0.5, 1.5      # clipped to dry and soaked
    cloud = M.decode_point_cloud(M.build_point_cloud(out, STAMP, 'world'))
    top, r, g, b = (c.astype(int) for c in rgb_bytes(cloud['rgb']))
    assert np.all(top == 0), 'rgb is 0x00RRGGBB'
    assert np.all(np.isfinite(cloud['rgb']))
    for i, colour in ((0, M.DRY_RGB), (-1, M.WET_RGB)):
        assert np.abs(np.array([r[i], g[i], b[i]]) - 255 * np.array(colour)).max() <= 0.5001
    assert r[0] > g[0] > b[0], 'dry hair is brown'
    assert b[-1] > r[-1] and r[-1] + g[-1] + b[-1] < 0.6 * (r[0] + g[0] + b[0]), \
        'wet hair is darker and bluish'
    # Wetter is monotonically darker and bluer.
    assert np.all(np.diff(r) <= 0) and np.all(np.diff(g) <= 0) and np.all(np.diff(b) >= 0)


def test_point_cloud_drops_non_finite_rows():
    good = make_output()
    out = with_non_finite(good)
    out.positions[50, 0] = 1e39                         # finite in float64, inf in float32
    msg = M.build_point_cloud(out, STAMP, 'world')
    dropped = [3, 17, 25, 40, 50]
    assert msg.width == out.count - len(dropped) and msg.is_dense
    assert msg.row_step == 32 * msg.width == len(msg.data)
    cloud = M.decode_point_cloud(msg)
    for name in ('x', 'y', 'z', 'saturation', 'density', 'rgb'):
        assert np.all(np.isfinite(cloud[name])), name
    keep = np.setdiff1d(np.arange(out.count), dropped)
    np.testing.assert_array_equal(cloud['z'], out.positions[keep, 2].astype(np.float32))
    np.testing.assert_array_equal(cloud['strand'], out.strand[keep])


def non_finite_variants():
    """Outputs with NaN / inf (and float32 overflow) in every column the builders read."""
    good = make_output()
    out = with_non_finite(good)
    out.positions[50, 0] = 1e39                 # finite in float64, inf in float32
    out.density[60] = -1e39
    out.saturation[70] = np.inf                 # a non-finite saturation drops the point
    soaked = with_non_finite(good)
    soaked.saturation[:] = np.linspace(-0.5, 1.5, good.count)    # clipped colours
    soaked.positions[good.curve_index[good.curve_offset[5]:good.curve_offset[6]]] = np.nan
    all_bad = with_non_finite(good)
    all_bad.positions[:] = np.nan
    return [good, out, soaked, all_bad]


@pytest.mark.parametrize('variant', range(4))
def test_point_cloud_equals_numpy_reference(variant):
    out = non_finite_variants()[variant]
    fast = M.build_point_cloud(out, STAMP, 'world')
    with np.errstate(invalid='ignore'):
        reference = M.build_point_cloud_reference(out, STAMP, 'world')
    assert bytes(fast.data) == bytes(reference.data)
    assert fast == reference
    assert fast.width == len(fast.data) // 32 <= out.count
    assert (fast.width == out.count) == (variant == 0)
    assert deserialize_message(serialize_message(fast), PointCloud2) == fast


def test_point_cloud_equals_numpy_reference_at_full_size():
    out = make_output(n_strands=1000, guides=32, refined_corners=((10, 4), (20, 4)), seed=3,
                      short_strands=False)
    out.saturation[:] = np.random.default_rng(4).uniform(-0.2, 1.2, out.count)
    fast = M.build_point_cloud(out, STAMP, 'world')
    assert fast.width == out.count
    assert bytes(fast.data) == bytes(M.build_point_cloud_reference(out, STAMP, 'world').data)


def test_empty_point_cloud():
    out = make_output(n_strands=3, guides=0, refined_corners=(), short_strands=False)
    msg = M.build_point_cloud(out, STAMP, 'world')
    assert msg.width == 0 and len(msg.data) == 0 and msg.row_step == 0
    assert M.decode_point_cloud(msg).shape == (0,)


# --- hair/markers ------------------------------------------------------------------------

def masked_equal(fast, reference, padding):
    """Fast and reference CDR bytes agree everywhere but padding (unset in Fast CDR)."""
    assert len(fast) == len(reference)
    mask = np.ones(len(fast), dtype=bool)
    for offset, length in padding:
        mask[offset:offset + length] = False
    fast_bytes = np.frombuffer(fast, np.uint8)
    assert not fast_bytes[~mask].any(), 'our padding is zero'
    differ = np.nonzero((fast_bytes != np.frombuffer(reference, np.uint8)) & mask)[0]
    assert differ.size == 0, f'bytes differ at {differ[:10]}'


def ids(msg):
    return [(m.ns, m.id, m.type, m.action) for m in msg.markers]


CASES = [
    dict(head=HEAD, max_strands=1000, previous_count=None, strands_per_marker=100),
    dict(head=HEAD, max_strands=1000, previous_count=50, strands_per_marker=7),
    dict(head=None, max_strands=11, previous_count=None, strands_per_marker=4),
    dict(head=HEAD, max_strands=0, previous_count=3, strands_per_marker=5),
    dict(head=HEAD, max_strands=1000, previous_count=50, strands_per_marker=6, lifetime=1.25),
]


@pytest.mark.parametrize('case', CASES)
@pytest.mark.parametrize('non_finite', [False, True])
def test_fast_marker_array_identical_to_reference(case, non_finite):
    out = make_output(n_strands=23)
    if non_finite:
        out = with_non_finite(out)
    reference = M.build_marker_array_reference(out, STAMP, 'map', **case)
    padding = []
    fast = M._marker_array_cdr(out, STAMP, 'map', case['head'], case['max_strands'],
                               case['previous_count'], case['strands_per_marker'],
                               M.LINE_WIDTH, padding, lifetime=case.get('lifetime', 0.0))
    assert fast == M.build_marker_array_serialized(out, STAMP, 'map', **case)
    masked_equal(fast, serialize_message(reference), padding)
    obj = M.build_marker_array(out, STAMP, 'map', **case)
    masked_equal(fast, serialize_message(obj), padding)
    assert deserialize_message(fast, MarkerArray) == obj


def test_fast_marker_array_identical_at_full_size():
    out = make_output(n_strands=1000, guides=32, refined_corners=((10, 4), (20, 4)), seed=3,
                      short_strands=False)
    assert out.count == 40000
    padding = []
    fast = M._marker_array_cdr(out, STAMP, 'world', HEAD, 1000, None, M.STRANDS_PER_MARKER,
                               M.LINE_WIDTH, padding)
    reference = M.build_marker_array_reference(out, STAMP, 'world', head=HEAD)
    masked_equal(fast, serialize_message(reference), padding)


MARKER_CASES = CASES + [
    dict(head=HEAD, max_strands=17, previous_count=None, strands_per_marker=1),
]


@pytest.mark.parametrize('case', MARKER_CASES)
@pytest.mark.parametrize('variant', range(4))
def test_numba_marker_bytes_equal_numpy_path(case, variant):
    out = non_finite_variants()[variant]
    args = (out, STAMP, 'map', case['head'], case['max_strands'], case['previous_count'],
            case['strands_per_marker'], M.LINE_WIDTH)
    padding, numpy_padding = [], []
    lifetime = case.get('lifetime', 0.0)
    fast = M._marker_array_cdr(*args, padding, lifetime=lifetime)
    assert fast == M._marker_array_cdr_numpy(*args, numpy_padding, lifetime=lifetime)
    assert padding == numpy_padding
    assert fast == M.build_marker_array_serialized(out, STAMP, 'map', **case)
    masked_equal(fast, serialize_message(M.build_marker_array_reference(out, STAMP, 'map',
                                                                        **case)), padding)


def with_floats(output, dtype):
    """A copy of ``output`` with its positions and saturation of ``dtype``."""
    fields = {name: getattr(output, name).copy() for name in output.__dataclass_fields__}
    fields['positions'] = fields['positions'].astype(dtype)
    fields['saturation'] = fields['saturation'].astype(dtype)
    return HairOutput(**fields)


@pytest.mark.parametrize('case', CASES[:3])
@pytest.mark.parametrize('non_finite', [False, True])
def test_float32_strands_make_the_markers_of_their_float64_values(case, non_finite):
    """Render strands are float32: the same bytes as the same values in float64, by the
    reference and the NumPy path too, saturations at the palette's rounding points included."""
    out = make_output(n_strands=23)
    out.saturation[:] = (np.arange(out.count) % 256 + 0.5) / 255.0     # level boundaries
    if non_finite:
        out = with_non_finite(out)
    narrow = with_floats(out, np.float32)
    wide = with_floats(narrow, np.float64)             # the float32 values, exactly
    assert np.shares_memory(M._float_array(narrow.positions), narrow.positions)   # no copy
    args = (case['head'], case['max_strands'], case['previous_count'],
            case['strands_per_marker'], M.LINE_WIDTH)
    padding = []
    fast = M._marker_array_cdr(narrow, STAMP, 'map', *args, padding)
    assert fast == M._marker_array_cdr(wide, STAMP, 'map', *args)
    assert fast == M._marker_array_cdr_numpy(narrow, STAMP, 'map', *args)
    masked_equal(fast, serialize_message(M.build_marker_array_reference(narrow, STAMP, 'map',
                                                                        **case)), padding)


def test_reused_stream_buffer_leaves_nothing_stale():
    big = make_output(n_strands=200, guides=16, seed=5)
    small = with_non_finite(make_output(n_strands=9, seed=6))
    for out in (big, small, big, small):
        fast = M.build_marker_array_serialized(out, STAMP, 'world', head=HEAD, previous_count=99)
        assert fast == M._marker_array_cdr_numpy(out, STAMP, 'world', HEAD, 1000, 99,
                                                 M.STRANDS_PER_MARKER, M.LINE_WIDTH)


@pytest.mark.parametrize('in_place', [True, False])
def test_marker_bytes_written_in_place_or_copied_out(in_place, monkeypatch):
    """The stream is written into a new bytes object (C API) or into scratch and copied."""
    if not in_place:
        monkeypatch.setattr(M, '_BYTES_API', None)
    elif M._BYTES_API is None:
        pytest.skip('no CPython C API through ctypes')
    for out in (make_output(n_strands=60, seed=7), with_non_finite(make_output(seed=8))):
        fast = M.build_marker_array_serialized(out, STAMP, 'world', head=HEAD, previous_count=9)
        assert type(fast) is bytes
        expected = M._marker_array_cdr_numpy(out, STAMP, 'world', HEAD, 1000, 9,
                                             M.STRANDS_PER_MARKER, M.LINE_WIDTH)
        assert fast == expected and hash(fast) == hash(expected)
        assert deserialize_message(fast, MarkerArray) == M.build_marker_array(
            out, STAMP, 'world', head=HEAD, previous_count=9)


@pytest.mark.parametrize('field, index, value', [('curve_index', 4, 10 ** 6),
                                                 ('curve_index', 7, -1),
                                                 ('curve_offset', 3, 10 ** 6)])
@pytest.mark.parametrize('non_finite', [False, True])
def test_bad_curve_indices_raise(field, index, value, non_finite):
    out = make_output(n_strands=12)
    if non_finite:
        out = with_non_finite(out)
    getattr(out, field)[index] = value
    with pytest.raises(IndexError):
        M.build_marker_array_serialized(out, STAMP, 'world', head=HEAD)


def test_marker_content_follows_the_curves():
    out = make_output(n_strands=12)
    msg = M.build_marker_array_reference(out, STAMP, 'world', head=HEAD, strands_per_marker=5)
    head, strands = msg.markers[0], msg.markers[1:]
    assert (head.ns, head.id, head.type) == ('head', 0, Marker.SPHERE)
    assert [head.scale.x, head.scale.y, head.scale.z] == pytest.approx([0.22, 0.24, 0.2])
    q = np.array([head.pose.orientation.x, head.pose.orientation.y, head.pose.orientation.z,
                  head.pose.orientation.w])
    np.testing.assert_allclose(q, np.array(HEAD.orientation) / np.linalg.norm(HEAD.orientation))
    assert [head.pose.position.x, head.pose.position.y, head.pose.position.z] == \
        list(HEAD.position)
    assert len(strands) == 3
    for k, marker in enumerate(strands):
        assert (marker.ns, marker.id, marker.type) == ('strands', k, Marker.LINE_LIST)
        assert marker.scale.x == M.LINE_WIDTH and marker.color.a == 1.0
        assert len(marker.points) % 2 == 0 and len(marker.colors) == len(marker.points)
        # The segments are exactly the consecutive curve vertices of strands 5k .. 5k+4.
        expected = []
        for s in range(5 * k, min(5 * k + 5, 12)):
            curve = out.curve_index[out.curve_offset[s]:out.curve_offset[s] + out.curve_count[s]]
            for a, b in zip(curve[:-1], curve[1:]):
                expected += [out.positions[a], out.positions[b]]
        got = np.array([[p.x, p.y, p.z] for p in marker.points]).reshape(-1, 3)
        np.testing.assert_array_equal(got, np.array(expected).reshape(-1, 3))
    # Saturation rises to the tip: along strand 0 the colour goes from brown to blue.
    colours = strands[0].colors[:2 * (out.curve_count[0] - 1)]
    assert colours[0].r > colours[0].b and colours[-1].b > colours[-1].r


def test_marker_ids_stable_between_frames():
    first = make_output(n_strands=40, seed=1)
    # Next frame: moved strands and a different refinement (other curve lengths).
    second = make_output(n_strands=40, seed=2, refined_corners=((1, 4), (3, 1), (6, 2)))
    second.positions += 0.01
    a = M.build_marker_array(first, STAMP, 'world', head=HEAD, strands_per_marker=8)
    b = M.build_marker_array(second, STAMP, 'world', head=HEAD, strands_per_marker=8,
                             previous_count=M.marker_count(40, 1000, 8, head=True))
    assert ids(a) == ids(b) == [('head', 0, Marker.SPHERE, Marker.ADD)] + [
        ('strands', k, Marker.LINE_LIST, Marker.ADD) for k in range(5)]
    assert [len(m.points) for m in a.markers] != [len(m.points) for m in b.markers]


def test_delete_all_exactly_when_the_count_shrinks():
    out = make_output(n_strands=40)

    def build(max_strands, previous_count):
        return M.build_marker_array(out, STAMP, 'world', head=HEAD, max_strands=max_strands,
                                    previous_count=previous_count, strands_per_marker=10)
    count_all = M.marker_count(40, 40, 10)
    count_few = M.marker_count(40, 15, 10)
    assert (count_all, count_few) == (5, 3)
    for max_strands, previous, delete_all in [(40, None, False), (40, count_all, False),
                                              (15, count_all, True), (15, count_few, False),
                                              (40, count_few, False), (0, count_all, True)]:
        msg = build(max_strands, previous)
        actions = [m.action for m in msg.markers]
        assert actions.count(Marker.DELETEALL) == delete_all
        if delete_all:
            # Scoped to the strands: RViz then deletes only that namespace's markers.
            assert actions[0] == Marker.DELETEALL and msg.markers[0].ns == 'strands'
        assert actions.count(Marker.ADD) == M.marker_count(40, max_strands, 10)


def test_strand_markers_expire_unless_refreshed_and_the_head_stays():
    """A reader that misses the DELETEALL (one message kept) still drops stale strands."""
    out = make_output(n_strands=40)
    msg = M.build_marker_array(out, STAMP, 'world', head=HEAD, strands_per_marker=10,
                               lifetime=0.4)
    life = {(m.ns, m.id): m.lifetime.sec + 1e-9 * m.lifetime.nanosec for m in msg.markers}
    assert life.pop(('head', 0)) == 0.0                       # the head never expires
    assert life and all(v == pytest.approx(0.4) for v in life.values())


def test_drawn_strands_evenly_picked():
    picked = M.drawn_strands(1000, 300)
    assert len(picked) == len(set(picked.tolist())) == 300
    assert picked[0] == 0 and picked[-1] >= 990
    assert np.ptp(np.diff(picked)) <= 1
    np.testing.assert_array_equal(M.drawn_strands(5, 1000), np.arange(5))


def test_markers_never_carry_non_finite_values():
    out = with_non_finite(make_output())
    msg = deserialize_message(M.build_marker_array_serialized(out, STAMP, 'world', head=HEAD),
                              MarkerArray)
    values = [c for m in msg.markers for p in m.points for c in (p.x, p.y, p.z)]
    values += [c for m in msg.markers for p in m.colors for c in (p.r, p.g, p.b, p.a)]
    assert values and all(math.isfinite(v) for v in values)
    clean = deserialize_message(M.build_marker_array_serialized(make_output(), STAMP, 'world',
                                                                head=HEAD), MarkerArray)
    dropped = sum(len(m.points) for m in clean.markers) - \
        sum(len(m.points) for m in msg.markers)
    assert dropped == 2 * 4, 'two segments touch each of the two non-finite vertices'


def benchmark(repeats=30):
    """Print build times at the typical scene: 1000 strands x 32 guides + 8000 refined."""
    import time

    out = make_output(n_strands=1000, guides=32, refined_corners=((10, 4), (20, 4)), seed=3,
                      short_strands=False)
    vertices = 2 * int(np.maximum(out.curve_count - 1, 0).sum())
    print(f'{out.count} points ({out.refined_count} refined), {vertices} LINE_LIST vertices')
    obj = M.build_marker_array(out, STAMP, 'world', head=HEAD)
    cases = [
        ('build_point_cloud', lambda: M.build_point_cloud(out, STAMP, 'world'), repeats),
        ('build_point_cloud_reference (NumPy)',
         lambda: M.build_point_cloud_reference(out, STAMP, 'world'), repeats),
        ('build_marker_array_serialized',
         lambda: M.build_marker_array_serialized(out, STAMP, 'world', head=HEAD), repeats),
        ('_marker_array_cdr_numpy (NumPy)',
         lambda: M._marker_array_cdr_numpy(out, STAMP, 'world', HEAD, 1000, None,
                                           M.STRANDS_PER_MARKER, M.LINE_WIDTH), repeats),
        ('build_marker_array (object)',
         lambda: M.build_marker_array(out, STAMP, 'world', head=HEAD), 5),
        ('build_marker_array_reference',
         lambda: M.build_marker_array_reference(out, STAMP, 'world', head=HEAD), 3),
        ('serialize_message(MarkerArray object)', lambda: serialize_message(obj), 3),
    ]
    for name, build, n in cases:
        times = []
        for _ in range(n + 1):
            start = time.perf_counter()
            build()
            times.append(1e3 * (time.perf_counter() - start))
        times = times[1:]       # the first call warms caches and the allocator
        print(f'{name:40s} min {min(times):8.2f} ms   median {np.median(times):8.2f} ms')


if __name__ == '__main__':
    benchmark()
