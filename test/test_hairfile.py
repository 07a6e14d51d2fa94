"""Cem Yuksel .hair files: format, round trip, corrupt files, arc-length resampling."""

import struct

import numpy as np
import pytest

from wethair_ros import parameters
from wethair_ros.sim.config import SimConfig
from wethair_ros.sim.groom import file_groom
from wethair_ros.sim.hairfile import (HairFileError, read_hair, read_hair_arrays, resample_strand,
                                      write_hair)
from wethair_ros.sim.placement import up_rotation


def generated_groom(n_strands=40, seed=3):
    """Curly strands of different point counts, root first, in metres."""
    rng = np.random.default_rng(seed)
    strands = []
    for s in range(n_strands):
        n = int(rng.integers(2, 60))
        u = np.linspace(0.0, 1.0, n)
        root = rng.normal(size=3)
        root = 0.1 * root / np.linalg.norm(root)
        helix = np.stack((0.01 * np.cos(12 * u), 0.01 * np.sin(12 * u), -0.25 * u), axis=1)
        strands.append(root + helix)
    return strands


def spec_file(path, strands, flags, default_segments=0, thickness=None, transparency=None,
              color=None, info=b'spec'):
    """A .hair file written with ``struct`` straight from the published layout."""
    points = np.concatenate(strands).astype('<f4')
    header = struct.pack('<4sIIIIff3f88s', b'HAIR', len(strands), len(points), flags,
                         default_segments, 0.5, 0.25, 0.1, 0.2, 0.3, info)
    assert len(header) == 128
    body = b''
    if flags & 1:
        body += np.array([len(s) - 1 for s in strands], dtype='<u2').tobytes()
    body += points.tobytes()
    for array in (thickness, transparency, color):
        if array is not None:
            body += np.asarray(array, dtype='<f4').tobytes()
    path.write_bytes(header + body)
    return path


def test_round_trip_keeps_strands_and_points(tmp_path):
    strands = generated_groom()
    thickness = [np.linspace(1e-4, 2e-5, len(s)) for s in strands]
    path = tmp_path / 'groom.hair'
    write_hair(path, strands, info='generated groom', thickness=thickness)
    back, back_thickness = read_hair(path, return_thickness=True)
    assert len(back) == len(strands)
    for a, b, ta, tb in zip(strands, back, thickness, back_thickness):
        assert b.shape == a.shape and b.dtype == np.float64
        # Stored as float32: exactly the float32 rounding of what was written.
        np.testing.assert_array_equal(b, a.astype(np.float32))
        np.testing.assert_allclose(tb, ta, rtol=1e-6)
    assert read_hair_arrays(path)['info'] == 'generated groom'


def test_round_trip_with_a_scale_is_the_identity(tmp_path):
    strands = generated_groom(5)
    path = tmp_path / 'cm.hair'
    write_hair(path, strands, scale=0.01)          # file in centimetres
    raw = read_hair(path)
    np.testing.assert_allclose(raw[0], strands[0] * 100.0, rtol=1e-6)
    back = read_hair(path, scale=0.01)
    for a, b in zip(strands, back):
        np.testing.assert_allclose(b, a, rtol=1e-6, atol=1e-9)


def test_reads_a_file_written_from_the_spec(tmp_path):
    # No segments array: every strand has the default 3 segments (4 points). All the
    # optional arrays present, so each offset of the layout is exercised.
    strands = [np.arange(12.0).reshape(4, 3) + 100.0 * s for s in range(3)]
    n = 12
    thickness = np.linspace(1.0, 2.0, n)
    transparency = np.linspace(0.0, 0.5, n)
    color = np.linspace(0.0, 1.0, 3 * n)
    path = spec_file(tmp_path / 'spec.hair', strands, flags=2 | 4 | 8 | 16, default_segments=3,
                     thickness=thickness, transparency=transparency, color=color)
    arrays = read_hair_arrays(path)
    np.testing.assert_array_equal(arrays['segments'], [3, 3, 3])
    np.testing.assert_array_equal(arrays['points'], np.concatenate(strands))
    np.testing.assert_allclose(arrays['thickness'], thickness, rtol=1e-7)
    np.testing.assert_allclose(arrays['transparency'], transparency, rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(arrays['color'], color.reshape(n, 3), rtol=1e-7, atol=1e-8)
    assert arrays['info'] == 'spec'
    # Without a thickness array every point gets the header's default thickness.
    path = spec_file(tmp_path / 'plain.hair', strands, flags=1 | 2)
    _, thickness = read_hair(path, return_thickness=True)
    assert all(np.all(t == 0.5) for t in thickness)


def corrupt(tmp_path, name, mutate):
    path = tmp_path / name
    write_hair(path, generated_groom(6))
    data = bytearray(path.read_bytes())
    mutate(data)
    path.write_bytes(bytes(data))
    return path


@pytest.mark.parametrize('name, mutate, words', [
    ('truncated.hair', lambda d: d.__delitem__(slice(-7, None)), 'truncated'),
    ('tiny.hair', lambda d: d.__delitem__(slice(50, None)), 'truncated'),
    ('magic.hair', lambda d: d.__setitem__(slice(0, 4), b'HAIX'), 'bad magic'),
    ('count.hair', lambda d: d.__setitem__(slice(8, 12), struct.pack('<I', 7)), 'needs'),
    ('trailing.hair', lambda d: d.extend(b'\0' * 12), 'trailing'),
    ('zero.hair', lambda d: d.__setitem__(slice(4, 8), struct.pack('<I', 0)), 'zero strands'),
    ('nopoints.hair', lambda d: d.__setitem__(slice(12, 16), struct.pack('<I', 1)),
     'no points'),
])
def test_corrupt_headers_are_named(tmp_path, name, mutate, words):
    path = corrupt(tmp_path, name, mutate)
    with pytest.raises(HairFileError, match=words) as info:
        read_hair(path)
    assert str(path) in str(info.value)
    assert isinstance(info.value, ValueError)


def test_segment_counts_that_disagree_with_the_point_count(tmp_path):
    strands = [np.zeros((3, 3)) + [0, 0, -i] for i in range(3)] + [np.eye(3)]
    path = tmp_path / 'segments.hair'
    write_hair(path, strands)
    data = bytearray(path.read_bytes())
    data[128:130] = struct.pack('<H', 1)   # first strand claims 2 points, the size still fits
    path.write_bytes(bytes(data))
    with pytest.raises(HairFileError, match='add up to 11 points, the header says 12'):
        read_hair(path)


def test_a_one_point_strand_is_refused(tmp_path):
    strands = [np.arange(6.0).reshape(2, 3), np.arange(6.0).reshape(2, 3)]
    path = spec_file(tmp_path / 'short.hair', strands, flags=1 | 2)
    data = bytearray(path.read_bytes())
    data[128:132] = struct.pack('<HH', 0, 2)   # 1 + 3 points: the total still matches
    path.write_bytes(bytes(data))
    with pytest.raises(HairFileError, match='strand 0 has 1 point') as info:
        read_hair(path)
    assert 'short.hair' in str(info.value)


def test_nan_points_are_named(tmp_path):
    strands = generated_groom(4)
    strands[2] = strands[2].copy()
    strands[2][1, 0] = np.nan
    path = spec_file(tmp_path / 'nan.hair', strands, flags=1 | 2)
    with pytest.raises(HairFileError, match='non-finite point.*strand 2') as info:
        read_hair(path)
    assert 'nan.hair' in str(info.value)


def test_missing_file_is_a_hair_file_error(tmp_path):
    with pytest.raises(HairFileError, match='cannot read'):
        read_hair(tmp_path / 'absent.hair')


def test_resampling_a_circular_arc():
    radius, sweep = 0.05, 1.5 * np.pi
    theta = np.linspace(0.0, sweep, 2001) ** 1.5 / sweep ** 0.5   # uneven input spacing
    arc = radius * np.stack((np.cos(theta), np.sin(theta), np.zeros_like(theta)), axis=1)
    m = 25
    out = resample_strand(arc, m)
    assert out.shape == (m, 3)
    np.testing.assert_array_equal(out[0], arc[0])
    np.testing.assert_array_equal(out[-1], arc[-1])
    # On the circle (up to the chord error of the dense input), at equal angular steps.
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), radius, rtol=1e-5)
    angles = np.unwrap(np.arctan2(out[:, 1], out[:, 0]))
    np.testing.assert_allclose(np.diff(angles), sweep / (m - 1), rtol=1e-4)
    # Total length: chords of equal steps, close to the true arc length r * sweep.
    length = np.linalg.norm(np.diff(out, axis=0), axis=1).sum()
    chord = (m - 1) * 2 * radius * np.sin(sweep / (m - 1) / 2)
    np.testing.assert_allclose(length, chord, rtol=1e-5)
    assert abs(length - radius * sweep) < 0.005 * radius * sweep


def test_resampling_a_straight_line_gives_equal_segments():
    line = np.array([[0, 0, 0], [0.01, 0, 0], [0.01, 0, 0], [0.1, 0, 0], [0.3, 0, 0.0]])
    out = resample_strand(line, 7)   # repeated point and very uneven spacing in the input
    np.testing.assert_allclose(np.diff(out[:, 0]), 0.05, rtol=1e-12)
    with pytest.raises(ValueError):
        resample_strand(np.zeros((4, 3)), 5)
    with pytest.raises(ValueError):
        resample_strand(line, 1)


def file_params(path, **overrides):
    """Parameters of a file groom placed as given (fit none) on a head too small to touch it."""
    return SimConfig.from_flat({'groom.kind': 'file', 'groom.file': str(path),
                                'groom.file_fit': 'none', 'groom.file_scale': 1.0,
                                'groom.segment_length': 0.0, 'head.radius': 0.01, **overrides})


def test_file_groom_layout_units_offset_and_axes(tmp_path):
    strands = generated_groom(30)
    path = tmp_path / 'groom.hair'
    write_hair(path, strands, scale=0.01)          # centimetres in the file
    m = 8
    groom = file_groom(file_params(path, **{'groom.file_scale': 0.01,
                                            'groom.file_offset': [0.0, 0.0, 0.02],
                                            'groom.particles_per_strand': m}))
    rest, offset, count = groom.rest_local, groom.strand_offset, groom.strand_count
    assert rest.shape == (30 * m, 3)
    np.testing.assert_array_equal(offset, np.arange(30) * m)
    np.testing.assert_array_equal(count, m)
    assert offset.dtype == np.int32 and count.dtype == np.int32
    roots = np.array([s[0] for s in strands]) + [0.0, 0.0, 0.02]
    np.testing.assert_allclose(rest[offset], roots, atol=1e-8)
    # Resampled points lie on the original polylines: never longer, nearly as long.
    resampled = np.linalg.norm(np.diff(rest.reshape(30, m, 3), axis=1), axis=2).sum(axis=1)
    original = np.array([np.linalg.norm(np.diff(s, axis=0), axis=1).sum() for s in strands])
    assert np.all(resampled <= original * (1 + 1e-6))
    assert np.all(resampled >= 0.9 * original)
    assert groom.placement.fit == 'none' and groom.placement.pushed_out == 0

    groom = file_groom(file_params(path, **{'groom.strands': 7}))
    assert groom.n_strands == 7
    assert len(np.unique(groom.rest_local[groom.strand_offset], axis=0)) == 7   # distinct


# Where each file axis goes, for every up axis: up becomes +z, and the turn is proper.
UP_CASES = {'+z': ('x', 'y', 'z'), '-z': ('x', '-y', '-z'), '+y': ('y', 'z', 'x'),
            '-y': ('-y', '-z', 'x'), '+x': ('z', 'x', 'y'), '-x': ('-z', 'x', '-y')}


@pytest.mark.parametrize('up', sorted(UP_CASES))
def test_every_up_axis_turns_the_file_up_to_z(tmp_path, up):
    """File axes x, y, z as three strands from the origin; where each one points after."""
    axes = np.eye(3)
    write_hair(tmp_path / 'axes.hair', [np.array([[0.0, 0.0, 0.0], a]) for a in axes])
    groom = file_groom(file_params(tmp_path / 'axes.hair', **{
        'groom.file_up_axis': up, 'groom.particles_per_strand': 3,
        'groom.file_offset': [0.0, 0.0, 1.0]}))
    tips = groom.rest_local[groom.strand_offset + 2] - [0.0, 0.0, 1.0]
    for tip, name in zip(tips, UP_CASES[up]):
        expected = (-1.0 if name[0] == '-' else 1.0) * np.eye(3)['xyz'.index(name[-1])]
        np.testing.assert_allclose(tip, expected, atol=1e-12)
    file_up = np.eye(3)['xyz'.index(up[1])] * (1.0 if up[0] == '+' else -1.0)
    np.testing.assert_allclose(up_rotation(up) @ file_up, [0.0, 0.0, 1.0])
    assert np.linalg.det(up_rotation(up)) == pytest.approx(1.0)


def test_a_bad_up_axis_is_refused_naming_the_choices():
    with pytest.raises(ValueError, match=r"'groom.file_up_axis' = 'y' is not one of \+x, -x"):
        parameters.validate({'groom.file_up_axis': 'y'})
