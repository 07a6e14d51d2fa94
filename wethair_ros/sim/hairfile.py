"""Cem Yuksel's ``.hair`` files (http://www.cemyuksel.com/research/hairmodels/).

Layout, little endian: a 128-byte header

====== ======== ===========================================================
offset type     field
====== ======== ===========================================================
0      char[4]  "HAIR"
4      uint32   number of strands S
8      uint32   total number of points P
12     uint32   flags: bit 0 segments, 1 points, 2 thickness, 3 transparency,
                4 colour array present
16     uint32   default segments per strand (used without a segments array)
20     float32  default thickness
24     float32  default transparency
28     float32  default colour (r, g, b)
40     char[88] file information (text)
====== ======== ===========================================================

then the arrays that the flags announce, in this order: uint16 segments per strand (S; a
strand has segments + 1 points), float32 xyz points (3P), float32 thickness (P), float32
transparency (P), float32 rgb colour (3P). The first point of a strand is its root.

Units: .hair files carry none; the published models are roughly centimetres. Readers take a
``scale`` (metres per file unit, e.g. 0.01 for centimetres) and writers divide by the same
``scale``, so a round trip with one scale is the identity (to float32 precision).
"""

import os

import numpy as np

MAGIC = b'HAIR'
HEADER_SIZE = 128
INFO_SIZE = 88
HAS_SEGMENTS, HAS_POINTS, HAS_THICKNESS, HAS_TRANSPARENCY, HAS_COLOR = 1, 2, 4, 8, 16

HEADER_DTYPE = np.dtype([
    ('magic', 'S4'), ('strands', '<u4'), ('points', '<u4'), ('flags', '<u4'),
    ('default_segments', '<u4'), ('default_thickness', '<f4'),
    ('default_transparency', '<f4'), ('default_color', '<f4', (3,)), ('info', 'S88'),
])
assert HEADER_DTYPE.itemsize == HEADER_SIZE


class HairFileError(ValueError):
    """A .hair file that cannot be loaded; the message names the file and the problem."""


def _header(path, data):
    if len(data) < HEADER_SIZE:
        raise HairFileError(f"hair file '{path}': truncated, {len(data)} bytes, the header "
                            f"alone needs {HEADER_SIZE}")
    header = np.frombuffer(data, dtype=HEADER_DTYPE, count=1)[0]
    if header['magic'] != MAGIC:
        raise HairFileError(f"hair file '{path}': bad magic {bytes(data[:4])!r}, "
                            f"expected {MAGIC!r}")
    if header['strands'] == 0:
        raise HairFileError(f"hair file '{path}': zero strands")
    if not header['flags'] & HAS_POINTS:
        raise HairFileError(f"hair file '{path}': flags 0x{int(header['flags']):x} announce "
                            f"no points array")
    return header


def _expected_size(n_strands, n_points, flags):
    size = HEADER_SIZE
    size += 2 * n_strands if flags & HAS_SEGMENTS else 0
    size += 12 * n_points                      # points are always there (checked)
    size += 4 * n_points if flags & HAS_THICKNESS else 0
    size += 4 * n_points if flags & HAS_TRANSPARENCY else 0
    size += 12 * n_points if flags & HAS_COLOR else 0
    return size


def read_hair_arrays(path):
    """Everything in a .hair file, checked, in file units.

    Returns a dict: ``segments`` (S,) int64, ``points`` (P,3) float64, ``thickness`` (P,)
    (the default thickness where the file has no array), ``transparency`` (P,) or None,
    ``color`` (P,3) or None, ``info`` str. Raises ``HairFileError``.
    """
    path = os.fspath(path)
    try:
        with open(path, 'rb') as f:
            data = f.read()
    except OSError as e:
        raise HairFileError(f"hair file '{path}': cannot read: {e}") from None
    header = _header(path, data)
    n_strands, n_points = int(header['strands']), int(header['points'])
    flags = int(header['flags'])
    expected = _expected_size(n_strands, n_points, flags)
    if len(data) != expected:
        what = 'truncated' if len(data) < expected else 'has trailing bytes'
        raise HairFileError(f"hair file '{path}': {what}: {len(data)} bytes, but the header "
                            f"({n_strands} strands, {n_points} points, flags 0x{flags:x}) "
                            f"needs {expected}")

    offset = HEADER_SIZE

    def take(dtype, count):
        nonlocal offset
        array = np.frombuffer(data, dtype=dtype, count=count, offset=offset)
        offset += array.nbytes
        return array

    if flags & HAS_SEGMENTS:
        segments = take('<u2', n_strands).astype(np.int64)
    else:
        segments = np.full(n_strands, int(header['default_segments']), dtype=np.int64)
    points = take('<f4', 3 * n_points).reshape(n_points, 3).astype(np.float64)
    if flags & HAS_THICKNESS:
        thickness = take('<f4', n_points).astype(np.float64)
    else:
        thickness = np.full(n_points, float(header['default_thickness']))
    transparency = take('<f4', n_points).astype(np.float64) if flags & HAS_TRANSPARENCY else None
    color = (take('<f4', 3 * n_points).reshape(n_points, 3).astype(np.float64)
             if flags & HAS_COLOR else None)

    short = np.flatnonzero(segments < 1)
    if short.size:
        raise HairFileError(f"hair file '{path}': strand {short[0]} has {segments[short[0]] + 1} "
                            f"point(s), at least 2 are needed ({short.size} such strands)")
    if int(np.sum(segments + 1)) != n_points:
        raise HairFileError(f"hair file '{path}': the strands' segment counts add up to "
                            f"{int(np.sum(segments + 1))} points, the header says {n_points}")
    bad = np.flatnonzero(~np.all(np.isfinite(points), axis=1))
    if bad.size:
        strand = int(np.searchsorted(np.cumsum(segments + 1), bad[0], side='right'))
        raise HairFileError(f"hair file '{path}': {bad.size} non-finite point(s) (NaN/inf), "
                            f"the first in strand {strand} (point {bad[0]})")
    if not np.all(np.isfinite(thickness)):
        raise HairFileError(f"hair file '{path}': non-finite thickness values")
    info = header['info'].split(b'\0', 1)[0].decode('utf-8', errors='replace')
    return {'segments': segments, 'points': points, 'thickness': thickness,
            'transparency': transparency, 'color': color, 'info': info}


def read_hair(path, scale=1.0, return_thickness=False):
    """Strands of a .hair file: a list of (n_i, 3) float64 arrays, root first.

    Points are in metres: file units times ``scale``. With ``return_thickness`` also a list
    of (n_i,) thickness arrays (times ``scale``). Raises ``HairFileError`` for a truncated or
    corrupt file.
    """
    arrays = read_hair_arrays(path)
    split = np.cumsum(arrays['segments'] + 1)[:-1]
    strands = np.split(arrays['points'] * scale, split)
    if return_thickness:
        return strands, np.split(arrays['thickness'] * scale, split)
    return strands


def write_hair(path, strands, info='', thickness=None, scale=1.0):
    """Write strands (a sequence of (n_i, 3) arrays, root first, metres) to a .hair file.

    Points are stored as ``points / scale`` in float32, with a segments array. ``thickness``
    (metres, divided by ``scale`` too) is None (default thickness 0, no array), a number (the
    default thickness, no array) or a sequence of per-point arrays shaped like ``strands``.
    ``info`` is stored as UTF-8, cut to 88 bytes. Raises ``ValueError`` for strands the format
    cannot hold (fewer than 2 or more than 65536 points, non-finite values).
    """
    strands = [np.asarray(s, dtype=np.float64) for s in strands]
    if not strands:
        raise ValueError('write_hair: no strands to write')
    for i, s in enumerate(strands):
        if s.ndim != 2 or s.shape[1] != 3 or not 2 <= s.shape[0] <= 65536:
            raise ValueError(f'write_hair: strand {i} has shape {s.shape}, needs (n, 3) with '
                             f'2 <= n <= 65536')
        if not np.all(np.isfinite(s)):
            raise ValueError(f'write_hair: strand {i} has non-finite points')
    segments = np.array([s.shape[0] - 1 for s in strands], dtype='<u2')
    points = (np.concatenate(strands) / scale).astype('<f4')
    flags = HAS_SEGMENTS | HAS_POINTS
    default_thickness = 0.0
    thickness_array = None
    if isinstance(thickness, (int, float, np.number)):
        default_thickness = float(thickness) / scale
    elif thickness is not None:
        thickness_array = (np.concatenate([np.asarray(t, dtype=np.float64).reshape(-1)
                                           for t in thickness]) / scale).astype('<f4')
        if thickness_array.shape[0] != points.shape[0]:
            raise ValueError(f'write_hair: {thickness_array.shape[0]} thickness values for '
                             f'{points.shape[0]} points')
        flags |= HAS_THICKNESS

    header = np.zeros(1, dtype=HEADER_DTYPE)
    header['magic'] = MAGIC
    header['strands'] = len(strands)
    header['points'] = points.shape[0]
    header['flags'] = flags
    header['default_segments'] = int(segments[0])
    header['default_thickness'] = default_thickness
    header['default_transparency'] = 0.0
    header['default_color'] = (1.0, 1.0, 1.0)
    header['info'] = info.encode('utf-8')[:INFO_SIZE]
    with open(path, 'wb') as f:
        f.write(header.tobytes())
        f.write(segments.tobytes())
        f.write(points.tobytes())
        if thickness_array is not None:
            f.write(thickness_array.tobytes())


def resample_strand(points, m):
    """``m`` points spaced uniformly by arc length along the polyline ``points`` (n, 3).

    The root (first point) and the tip (last point) are kept exactly; the new points lie on
    the polyline, so the resampled length never exceeds the original one. Repeated points
    are harmless. Raises ``ValueError`` for m < 2 or a strand of zero length.
    """
    points = np.asarray(points, dtype=np.float64)
    if m < 2:
        raise ValueError(f'resample_strand: m = {m}, needs at least 2 points')
    segment = np.linalg.norm(np.diff(points, axis=0), axis=1)
    keep = np.concatenate(([True], segment > 0.0))   # drop repeats so arc length increases
    points = points[keep]
    arc = np.concatenate(([0.0], np.cumsum(segment[segment > 0.0])))
    if points.shape[0] < 2:
        raise ValueError('resample_strand: the strand has zero length')
    target = np.linspace(0.0, arc[-1], m)
    out = np.empty((m, 3))
    for axis in range(3):
        out[:, axis] = np.interp(target, arc, points[:, axis])
    out[0], out[-1] = points[0], points[-1]
    return out
