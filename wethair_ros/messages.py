"""Fast builders of the node's output messages: ``hair/points`` and ``hair/markers``.

Both read a :class:`~wethair_ros.sim.output.HairOutput` and never loop over particles in Python.

``hair/points`` (``sensor_msgs/PointCloud2``): one 32-byte little-endian point per particle,
guides and refined, in the order of the output::

    offset  0 x, 4 y, 8 z, 12 saturation, 16 density   float32
    offset 20 strand uint32, 24 refined uint8 (25..27 zero padding), 28 rgb float32

``rgb`` is the 0x00RRGGBB integer of the saturation colour reinterpreted as float32, as RViz's
"RGB8" colour transformer expects (the top byte is 0, so it is never NaN). One numba pass
writes the rows (and drops the non-finite ones) straight into the message's ``array('B')``:
one allocation, no copy. :func:`build_point_cloud_reference` is the same in plain NumPy.

``hair/markers`` (``visualization_msgs/MarkerArray``):

* ns ``'head'`` id 0: a SPHERE scaled to the head ellipsoid (diameters = 2 semi-axes) at the
  head pose.
* ns ``'strands'`` ids 0, 1, ...: LINE_LIST markers, marker ``k`` holding the drawn strands
  ``k * strands_per_marker .. (k + 1) * strands_per_marker - 1`` (drawn strands are picked
  evenly, ``(j * S) // n``), each strand as the segments of its curve polyline
  (``curve_index``), every vertex coloured by its saturation so wetness shows along a strand.
  Why LINE_LIST in chunks: RViz does per-marker work on every update (a TF lookup, a new
  selection handler, a BillboardLine with its own material and Ogre chain), so 1000 LINE_STRIP
  markers cost far more than 10 LINE_LISTs, while a LINE_LIST puts up to 8192 segments in one
  Ogre chain. The ids depend only on the number of strands and ``max_strands``, never on the
  geometry, so RViz updates its markers in place from frame to frame.
* When this call has fewer markers than ``previous_count`` (see :func:`marker_count`), a
  DELETEALL marker of ns ``'strands'`` comes first, so RViz drops the stale ids before the new
  ones (RViz, ``MarkerCommon::processMessage``: a DELETEALL with a namespace deletes only
  that namespace's markers). The strands markers carry ``lifetime`` (0: forever): a reader
  that missed the DELETEALL (the topic keeps one message) still drops stale strands once they
  are not refreshed.

Non-finite input is never published (``is_dense`` is True): points with a non-finite
position, saturation or density (or beyond float32 range) are dropped from the cloud (its
``width`` then is below ``output.count``); line segments with a non-finite end are dropped;
a non-finite saturation colours as dry. The finite case costs nothing extra: the kernels
check every value as they write it (the markers are laid out for all segments first and
laid out again from the counted finite ones only when a drawn vertex is not finite).

Speed. A message object needs a Python ``Point`` made per vertex, and rclpy converts every
Point again through Python attribute access when the object is published: far too slow for
tens of thousands of vertices every frame. So the node publishes ``hair/markers`` as bytes
(``Publisher.publish`` accepts ``bytes``): :func:`build_marker_array_serialized` lays out
the small CDR headers in Python (from the per-marker vertex counts) and a numba kernel
gathers every vertex (float64 xyz, float32 RGBA palette colour) straight to its final
offset, in the ``bytes`` object itself (made with ``PyBytes_FromStringAndSize(NULL, n)``
through ctypes; else in a reused buffer, then copied once). The exact bytes
``rclpy.serialization.serialize_message`` makes, padding zeroed;
:func:`_marker_array_cdr_numpy` is the former NumPy gather + join, kept as the reference.
The kernels write every value once, where the NumPy paths build temporaries and join them;
the build times are in docs/benchmark.md (Messages), the kernels against the NumPy paths in
docs/design.md. The marker kernel is mostly memory traffic (megabytes written); it stays
serial because a ``prange`` over the markers stalls whenever the other core is busy.
:func:`build_marker_array` makes the equal message object much faster than the obvious
:func:`build_marker_array_reference`, for callers that need an object (tests, tools); it is
far too slow to publish every frame. numba compiles the kernels once (seconds) and caches
them (``cache=True``).

Stamps are ``builtin_interfaces/Time`` (e.g. ``node.get_clock().now().to_msg()``).
"""

import array
import ctypes
import math
import struct
import threading
from collections import deque
from itertools import repeat
from typing import NamedTuple, Sequence

from builtin_interfaces.msg import Duration
import numpy as np
from numba import njit
from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

# --- saturation colour map ----------------------------------------------------------------

DRY_RGB = (0.50, 0.33, 0.17)     # medium brown hair
WET_RGB = (0.08, 0.12, 0.30)     # soaked: darker and bluish
# float32-exact, so a deserialised message compares equal to a built one
HEAD_RGBA = tuple(float(c) for c in np.array([0.87, 0.72, 0.60, 1.0], dtype=np.float32))
PALETTE_LEVELS = 256             # saturation is quantised to this many colours


def _palette():
    """RGBA float32 colours of the saturation levels 0 .. 255, linear from DRY_RGB to WET_RGB."""
    t = np.arange(PALETTE_LEVELS) / (PALETTE_LEVELS - 1.0)
    dry = np.array(DRY_RGB)
    rgb = dry + (np.array(WET_RGB) - dry) * t[:, None]
    return np.column_stack([rgb, np.ones(PALETTE_LEVELS)]).astype('<f4')


SATURATION_PALETTE = _palette()                  # (256, 4) float32 RGBA
_RGB8 = np.rint(SATURATION_PALETTE[:, :3].astype(np.float64) * 255.0).astype(np.uint32)
_PALETTE_WORDS = SATURATION_PALETTE.view('<u8')   # (256, 2): each RGBA as 2 uint64 words
PACKED_RGB = (_RGB8[:, 0] << 16) | (_RGB8[:, 1] << 8) | _RGB8[:, 2]   # (256,) 0x00RRGGBB


def saturation_level(saturation):
    """Palette index 0 .. 255 of each saturation (clipped to [0, 1]; non-finite -> 0, dry).

    In float64 whatever the input (float32 render strands too), as :func:`_level`.
    """
    level = np.fmax(saturation, 0.0, dtype=np.float64)   # fmax, unlike clip, maps NaN to 0
    level[level == np.inf] = 0.0              # +inf too is dry, as in _reference_colour
    np.fmin(level, 1.0, out=level)
    level *= PALETTE_LEVELS - 1.0
    level += 0.5
    return level.astype(np.intp)


@njit(cache=True, nogil=True)
def _level(saturation):
    """:func:`saturation_level` of one saturation (in float64, so the same result)."""
    level = saturation if saturation > 0.0 else 0.0      # NaN -> 0, like fmax
    if level > 1.0:
        level = 0.0 if level == math.inf else 1.0
    return int(level * (PALETTE_LEVELS - 1.0) + 0.5)


def _as(dtype, values):
    """``values`` as a C-contiguous array of ``dtype`` (no copy when it already is one).

    The numba kernels then see one type signature each, compiled (and cached) once.
    """
    return np.ascontiguousarray(values, dtype=dtype)


# --- hair/points -------------------------------------------------------------------------

POINT_STEP = 32
_ONE_BYTE = array.array('B', [0])
POINT_DTYPE = np.dtype({      # what decode_point_cloud returns for hair/points
    'names': ['x', 'y', 'z', 'saturation', 'density', 'strand', 'refined', 'rgb'],
    'formats': ['<f4', '<f4', '<f4', '<f4', '<f4', '<u4', 'u1', '<f4'],
    'offsets': [0, 4, 8, 12, 16, 20, 24, 28],
    'itemsize': POINT_STEP,
})
_POINT_FIELDS = (('x', 0, PointField.FLOAT32), ('y', 4, PointField.FLOAT32),
                 ('z', 8, PointField.FLOAT32), ('saturation', 12, PointField.FLOAT32),
                 ('density', 16, PointField.FLOAT32), ('strand', 20, PointField.UINT32),
                 ('refined', 24, PointField.UINT8), ('rgb', 28, PointField.FLOAT32))


def _fill_points(words, output):
    """Write the points of ``output`` into ``words`` (K, 8) little-endian float32 words."""
    with np.errstate(over='ignore'):      # beyond float32 range: inf, dropped by the caller
        words[:, 0:3] = output.positions
        words[:, 3] = output.saturation
        words[:, 4] = output.density
    ints = words.view('<u4')
    ints[:, 5] = output.strand
    ints[:, 6] = output.refined        # little endian: the uint8 at byte 24, zeros after it
    ints[:, 7] = np.take(PACKED_RGB, saturation_level(output.saturation))


@njit(cache=True, nogil=True)
def _point_rows(positions, saturation, density, strand, refined, packed_rgb, words, ints):
    """Fill the rows of ``words`` / ``ints`` (two views of one (K, 8) buffer); return rows.

    One pass: float64 -> float32, the palette level, the packed rgb and the finiteness
    check. Every point is written at the next free row, which only advances when its x, y,
    z, saturation and density are finite in float32, so a dropped point is overwritten by
    the next one (branch-free). Same values as :func:`_fill_points`.
    """
    j = 0
    for i in range(positions.shape[0]):
        x = np.float32(positions[i, 0])
        y = np.float32(positions[i, 1])
        z = np.float32(positions[i, 2])
        s = saturation[i]
        s32 = np.float32(s)
        d = np.float32(density[i])
        words[j, 0] = x
        words[j, 1] = y
        words[j, 2] = z
        words[j, 3] = s32
        words[j, 4] = d
        ints[j, 5] = strand[i]
        ints[j, 6] = refined[i]        # little endian: the uint8 at byte 24, zeros after it
        ints[j, 7] = packed_rgb[_level(s)]
        # v - v is 0 for a finite v and NaN for NaN or inf: the sum is 0 iff all are finite
        j += ((x - x) + (y - y) + (z - z) + (s32 - s32) + (d - d)) == 0.0
    return j


def _point_cloud_message(data, n, stamp, frame_id):
    """The PointCloud2 around ``data`` (an ``array('B')`` of ``n`` points, taken, not copied)."""
    msg = PointCloud2()
    msg.header = Header(stamp=stamp, frame_id=frame_id)
    msg.height = 1
    msg.width = n
    msg.fields = [PointField(name=name, offset=offset, datatype=datatype, count=1)
                  for name, offset, datatype in _POINT_FIELDS]
    msg.is_bigendian = False
    msg.point_step = POINT_STEP
    msg.row_step = POINT_STEP * n
    msg._data = data      # the generated setter would copy the 1.3 MB again (array('B', data))
    msg.is_dense = True
    return msg


def build_point_cloud(output, stamp, frame_id):
    """PointCloud2 of every particle of ``output`` (layout in the module docstring).

    ``stamp`` is a ``builtin_interfaces/Time``. Rows with a non-finite value are dropped.
    One numba pass writes the rows straight into the message's ``array('B')``; equal to
    :func:`build_point_cloud_reference`.
    """
    n = output.count
    # One allocation, no copy (fresh memory costs a page fault per 4 kB, which dominates a
    # copy of 1.4 MB).
    data = _ONE_BYTE * (n * POINT_STEP)
    words = np.frombuffer(data, dtype='<f4').reshape(n, POINT_STEP // 4)
    kept = _point_rows(_as('<f8', output.positions).reshape(n, 3), _as('<f8', output.saturation),
                       _as('<f8', output.density), _as('<u4', output.strand),
                       _as('u1', output.refined), PACKED_RGB, words, words.view('<u4'))
    del words              # release the buffer export, so the array stays resizable
    if kept < n:
        del data[kept * POINT_STEP:]
    return _point_cloud_message(data, kept, stamp, frame_id)


def build_point_cloud_reference(output, stamp, frame_id):
    """:func:`build_point_cloud` in plain NumPy, column by column (for tests and benchmarks)."""
    n = output.count
    data = _ONE_BYTE * (n * POINT_STEP)
    words = np.frombuffer(data, dtype='<f4').reshape(n, POINT_STEP // 4)
    _fill_points(words, output)
    # One contiguous reduction detects any NaN or inf (the integer columns read as float32
    # are small denormals, never NaN); a float32 overflow of the sum only costs the exact
    # row check.
    if n and not math.isfinite(np.add.reduce(words.reshape(-1))):
        words = words[np.isfinite(words[:, 0:5]).all(axis=1)]
        n = words.shape[0]
        data = array.array('B')
        if n:                  # (memoryview cannot cast a view with no rows)
            data.frombytes(memoryview(words).cast('B'))
    del words              # release the buffer export, so the array stays resizable
    return _point_cloud_message(data, n, stamp, frame_id)


_NUMPY_OF_DATATYPE = {PointField.INT8: 'i1', PointField.UINT8: 'u1', PointField.INT16: 'i2',
                      PointField.UINT16: 'u2', PointField.INT32: 'i4', PointField.UINT32: 'u4',
                      PointField.FLOAT32: 'f4', PointField.FLOAT64: 'f8'}


def decode_point_cloud(msg):
    """Structured array (height * width,) of any PointCloud2, one numpy field per PointField."""
    order = '>' if msg.is_bigendian else '<'
    formats = []
    for field in msg.fields:
        base = order + _NUMPY_OF_DATATYPE[field.datatype]
        formats.append(base if field.count == 1 else (base, (field.count,)))
    dtype = np.dtype({'names': [f.name for f in msg.fields], 'formats': formats,
                      'offsets': [f.offset for f in msg.fields], 'itemsize': msg.point_step})
    raw = np.frombuffer(msg.data, dtype=np.uint8)
    row_bytes = msg.width * msg.point_step
    rows = raw[:msg.height * msg.row_step].reshape(msg.height, msg.row_step)[:, :row_bytes]
    return np.ascontiguousarray(rows).view(dtype).reshape(-1).copy()


# --- hair/markers: layout shared by the fast and the reference builders --------------------

STRANDS_PER_MARKER = 100
LINE_WIDTH = 0.002      # m, LINE_LIST scale.x


class HeadShape(NamedTuple):
    """Head ellipsoid for the 'head' marker: centre, orientation (x, y, z, w), semi-axes."""

    position: Sequence[float] = (0.0, 0.0, 0.0)
    orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0)
    semi_axes: Sequence[float] = (0.1, 0.1, 0.1)


def drawn_strands(n_strands, max_strands):
    """Indices of the strands drawn: ``min(max_strands, n_strands)`` evenly picked ones."""
    n = min(int(max_strands), int(n_strands))
    return (np.arange(n, dtype=np.int64) * n_strands) // max(n, 1)


def strand_marker_count(n_strands, max_strands, strands_per_marker=STRANDS_PER_MARKER):
    """Number of 'strands' LINE_LIST markers."""
    n = min(int(max_strands), int(n_strands))
    return -(-n // int(strands_per_marker))


def marker_count(n_strands, max_strands, strands_per_marker=STRANDS_PER_MARKER, head=True):
    """Markers added by one call (DELETEALL not counted): pass it back as ``previous_count``."""
    return strand_marker_count(n_strands, max_strands, strands_per_marker) + (1 if head else 0)


def _head_pose(head):
    """Position, unit quaternion (x, y, z, w; identity if zero) and diameters of ``head``."""
    q = [float(c) for c in head.orientation]
    norm = math.sqrt(sum(c * c for c in q))
    q = [c / norm for c in q] if norm > 0.0 else [0.0, 0.0, 0.0, 1.0]
    return ([float(c) for c in head.position], q, [2.0 * float(a) for a in head.semi_axes])


def _line_list(output, max_strands, strands_per_marker):
    """Segment ends of the drawn strands, in marker order.

    Returns ``ends`` (2M,) indices into the output arrays (a0, b0, a1, b1, ...) and
    ``bounds`` (markers + 1,) so marker k holds ``ends[bounds[k]:bounds[k + 1]]``.
    """
    picked = drawn_strands(len(output.curve_count), max_strands)
    offset = output.curve_offset[picked].astype(np.intp)
    segments = np.maximum(output.curve_count[picked].astype(np.intp) - 1, 0)
    first = np.cumsum(segments) - segments          # first segment of each drawn strand
    total = int(first[-1] + segments[-1]) if len(picked) else 0
    # Position in curve_index of the first end of every segment: offset of its strand + its
    # number within the strand.
    start = np.repeat(offset - first, segments)
    start += np.arange(total)
    ends = np.zeros(0, dtype=np.intp)
    if total:           # rows (curve_index[i], curve_index[i + 1]) -> a0, b0, a1, b1, ...
        pairs = np.lib.stride_tricks.sliding_window_view(output.curve_index, 2)
        ends = np.take(pairs, start, axis=0).reshape(-1).astype(np.intp, copy=False)
    marker_start = np.arange(0, len(picked), strands_per_marker)
    per_marker = np.add.reduceat(segments, marker_start) if len(picked) else segments
    positions = output.positions
    if total and not math.isfinite(np.add.reduce(positions, axis=None)):
        finite = np.isfinite(positions).all(axis=1)
        keep = finite[ends[0::2]] & finite[ends[1::2]]
        marker_of_segment = np.repeat(np.arange(len(picked)) // strands_per_marker, segments)
        per_marker = np.bincount(marker_of_segment[keep], minlength=len(marker_start))
        ends = ends.reshape(-1, 2)[keep].reshape(-1)
    bounds = np.zeros(len(marker_start) + 1, dtype=np.intp)
    np.cumsum(2 * per_marker, out=bounds[1:])
    return ends, bounds


_scratch = threading.local()     # the reused gather buffers of _line_vertices


def _line_vertices(output, ends, reuse=False):
    """Positions (2M, 3) float64, RGBA (2M, 4) float32 and palette levels of the ends.

    With ``reuse`` the positions and colours go into per-thread buffers that only grow,
    valid until the next call in the thread: fresh megabytes cost a page fault per 4 kB.
    """
    m = len(ends)
    positions = output.positions.astype('<f8', copy=False)
    level = np.take(saturation_level(output.saturation), ends)    # raises on a bad index
    if not reuse:
        return np.take(positions, ends, axis=0), np.take(SATURATION_PALETTE, level, axis=0), level
    if getattr(_scratch, 'xyz', np.empty((0, 3))).shape[0] < m:
        capacity = m + m // 4 + 1024
        _scratch.xyz = np.empty((capacity, 3), dtype='<f8')
        _scratch.rgba = np.empty((capacity, 4), dtype='<f4')
    # mode='clip' (the indices are checked above): with mode='raise' numpy gathers into a
    # temporary first.
    xyz = np.take(positions, ends, axis=0, out=_scratch.xyz[:m], mode='clip')
    rgba = np.take(SATURATION_PALETTE, level, axis=0, out=_scratch.rgba[:m], mode='clip')
    return xyz, rgba, level


# --- hair/markers as CDR bytes (what the node publishes) ----------------------------------

_LITTLE_ENDIAN_CDR = b'\x00\x01\x00\x00'   # encapsulation header: plain CDR, little endian
_ZEROS = bytes(8)
_IDENTITY_POSE = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)


class _CdrWriter:
    """Plain (XCDR1) little-endian CDR, as Fast CDR writes it.

    Every primitive is aligned to its size, counted from the end of the 4-byte encapsulation
    header; the padding is zero.
    """

    def __init__(self, padding=None):
        self.parts = [_LITTLE_ENDIAN_CDR]
        self.pos = 0
        self.padding = padding     # list collecting (offset, length) of padding, or None
        self.blocks = []           # body offsets of the reserved blocks (see block())
        self.block_sizes = []

    def align(self, alignment):
        pad = -self.pos % alignment
        if pad:
            if self.padding is not None:
                self.padding.append((self.pos + 4, pad))
            self.parts.append(_ZEROS[:pad])
            self.pos += pad

    def pack(self, fmt, alignment, *values):
        self.align(alignment)
        data = struct.pack(fmt, *values)
        self.parts.append(data)
        self.pos += len(data)

    def string(self, text):
        data = text.encode() + b'\x00'
        self.pack('<I', 4, len(data))
        self.parts.append(data)
        self.pos += len(data)

    def array(self, values, alignment):
        """A sequence of fixed-size elements: the count, then the raw little-endian values."""
        self.pack('<I', 4, len(values))
        if len(values):
            self.align(alignment)
            self.parts.append(memoryview(values).cast('B'))
            self.pos += values.nbytes

    def block(self, count, itemsize, alignment):
        """Like :meth:`array` for ``count`` elements of ``itemsize`` bytes, written later.

        Reserves the bytes and appends their offset in the CDR body (counted from the end of
        the encapsulation header, like :attr:`pos`; -1 when empty) to :attr:`blocks`.
        """
        self.pack('<I', 4, count)
        if not count:
            self.blocks.append(-1)
            return
        self.align(alignment)
        self.blocks.append(self.pos)
        self.block_sizes.append(count * itemsize)
        self.parts.append(None)
        self.pos += count * itemsize

    def raw(self, data, padding):
        """Append ``data`` written at a 4-aligned offset, with its ``padding`` runs."""
        assert self.pos % 4 == 0
        if self.padding is not None:
            self.padding.extend((self.pos + 4 + offset, length) for offset, length in padding)
        self.parts.append(data)
        self.pos += len(data)

    def getvalue(self):
        return b''.join(self.parts)

    def chunks(self):
        """``(offset, bytes)`` of the runs of written bytes around the reserved blocks.

        Offsets count from the start of the stream (the encapsulation header is at 0 .. 3).
        """
        chunks, run, start, offset = [], [], 0, 0
        sizes = iter(self.block_sizes)
        for part in self.parts:
            if part is None:
                chunks.append((start, b''.join(run)))
                offset += next(sizes)
                run, start = [], offset
            else:
                run.append(part)
                offset += len(part)
        chunks.append((start, b''.join(run)))
        return chunks


def _write_marker(cdr, sec, nanosec, frame_id, ns, marker_id, marker_type, action,
                  pose=_IDENTITY_POSE, scale=(0.0, 0.0, 0.0), color=(0.0, 0.0, 0.0, 0.0),
                  points=None, colors=None, lifetime=(0, 0)):
    """One visualization_msgs/Marker, fields in message order; unset fields are defaults."""
    cdr.pack('<iI', 4, sec, nanosec)                   # header.stamp
    cdr.string(frame_id)
    cdr.string(ns)
    cdr.pack('<3i', 4, marker_id, marker_type, action)
    cdr.pack('<10d', 8, *pose, *scale)                 # pose (position, orientation), scale
    cdr.pack('<4f', 4, *color)
    cdr.pack('<iI?', 4, *lifetime, False)              # lifetime, frame_locked
    if isinstance(points, int):                        # reserved: filled in afterwards
        cdr.block(points, 24, 8)                       # geometry_msgs/Point[]: 3 float64
        cdr.block(points, 16, 4)                       # std_msgs/ColorRGBA[]: 4 float32
    else:
        empty = np.empty((0, 3))
        cdr.array(empty if points is None else points, 8)
        cdr.array(empty if colors is None else colors, 4)
    cdr.raw(*_MARKER_TAIL)                             # the default fields after colors


def _write_marker_tail(cdr):
    """The fields after ``colors``, all defaults; no field is 8-aligned."""
    cdr.string('')                                     # texture_resource
    cdr.pack('<iI', 4, 0, 0)                           # texture.header.stamp
    cdr.string('')                                     # texture.header.frame_id
    cdr.string('')                                     # texture.format
    cdr.pack('<I', 4, 0)                               # texture.data
    cdr.pack('<I', 4, 0)                               # uv_coordinates
    cdr.string('')                                     # text
    cdr.string('')                                     # mesh_resource
    cdr.string('')                                     # mesh_file.filename
    cdr.pack('<I', 4, 0)                               # mesh_file.data
    cdr.pack('<?', 1, False)                           # mesh_use_embedded_materials


def _marker_tail():
    """Bytes and padding runs (relative) of :func:`_write_marker_tail` at a 4-aligned offset.

    ``colors`` always ends 4-aligned and the tail's alignments are at most 4, so these bytes
    are the same wherever a marker starts.
    """
    padding = []
    cdr = _CdrWriter(padding)
    _write_marker_tail(cdr)
    return cdr.getvalue()[len(_LITTLE_ENDIAN_CDR):], tuple(
        (offset - len(_LITTLE_ENDIAN_CDR), length) for offset, length in padding)


_MARKER_TAIL = _marker_tail()


def _duration(seconds):
    """``builtin_interfaces/Duration`` (sec, nanosec) of ``seconds`` >= 0."""
    nanoseconds = int(round(max(float(seconds), 0.0) * 1e9))
    return nanoseconds // 10**9, nanoseconds % 10**9


def _write_markers(cdr, stamp, frame_id, head, previous_count, line_width, vertices,
                   lifetime=0.0):
    """The MarkerArray: DELETEALL if the count shrinks, the head, a LINE_LIST per vertices[k].

    ``vertices[k]`` is the ``(points, colors)`` of strands marker ``k`` for
    :func:`_write_marker`: two arrays, or a vertex count and None to reserve the blocks.
    """
    count = len(vertices) + (head is not None)
    sec, nanosec = int(stamp.sec), int(stamp.nanosec)
    delete_all = previous_count is not None and count < previous_count
    cdr.pack('<I', 4, count + delete_all)
    if delete_all:
        _write_marker(cdr, sec, nanosec, frame_id, 'strands', 0, Marker.ARROW, Marker.DELETEALL)
    if head is not None:
        position, orientation, diameters = _head_pose(head)
        _write_marker(cdr, sec, nanosec, frame_id, 'head', 0, Marker.SPHERE, Marker.ADD,
                      (*position, *orientation), diameters, HEAD_RGBA)
    life = _duration(lifetime)
    for k, (points, colors) in enumerate(vertices):
        _write_marker(cdr, sec, nanosec, frame_id, 'strands', k, Marker.LINE_LIST, Marker.ADD,
                      _IDENTITY_POSE, (line_width, 0.0, 0.0), (1.0, 1.0, 1.0, 1.0),
                      points, colors, life)


def _marker_array_cdr_numpy(output, stamp, frame_id, head, max_strands, previous_count,
                            strands_per_marker, line_width, padding=None, lifetime=0.0):
    """The CDR bytes with NumPy gathers and a join (the reference of the numba path)."""
    ends, bounds = _line_list(output, max_strands, strands_per_marker)
    xyz, rgba, _ = _line_vertices(output, ends, reuse=True)
    cdr = _CdrWriter(padding)
    _write_markers(cdr, stamp, frame_id, head, previous_count, line_width,
                   [(xyz[lo:hi], rgba[lo:hi]) for lo, hi in zip(bounds[:-1], bounds[1:])],
                   lifetime)
    return cdr.getvalue()


@njit(cache=True, nogil=True)
def _finite_row(positions, i):
    return (math.isfinite(positions[i, 0]) and math.isfinite(positions[i, 1])
            and math.isfinite(positions[i, 2]))


@njit(cache=True, nogil=True)
def _count_segments(positions, n_points, curve_index, curve_offset, curve_count, picked,
                    strands_per_marker, per_marker):
    """Add the finite segments of drawn strand ``j`` to ``per_marker[j // strands_per_marker]``.

    Returns False if a curve or one of its indices is out of range (nothing is read there).
    """
    for j in range(picked.shape[0]):
        s = picked[j]
        o = curve_offset[s]
        c = curve_count[s]
        if c < 2:
            continue
        if o < 0 or o + c > curve_index.shape[0]:
            return False
        kept = 0
        for p in range(o, o + c - 1):
            a = curve_index[p]
            b = curve_index[p + 1]
            if a < 0 or a >= n_points or b < 0 or b >= n_points:
                return False
            if _finite_row(positions, a) and _finite_row(positions, b):
                kept += 1
        per_marker[j // strands_per_marker] += kept
    return True


_FILLED, _OUT_OF_RANGE, _NOT_FINITE = 0, 1, 2     # results of _fill_line_vertices


@njit(cache=True, nogil=True)
def _fill_line_vertices(positions, n_points, saturation, palette, curve_index, curve_offset,
                        curve_count, picked, strands_per_marker, xyz_start, rgba_start,
                        xyz, rgba, expect_finite):
    """Write both ends of every finite segment straight to their place in the CDR stream.

    Marker ``k`` (drawn strands ``k * strands_per_marker ..``) has its points from
    ``xyz[xyz_start[k]]`` (3 float64 each) and its colours from ``rgba[rgba_start[k]]``
    (2 uint64 each: the float32 RGBA ``palette`` row of the saturation level, viewed as
    uint64); ``xyz`` and ``rgba`` view the same buffer. Each curve vertex is read, checked
    and coloured once. Returns ``_FILLED``, or stops and returns ``_OUT_OF_RANGE`` at a curve
    or an index out of range (never reading there) or, with ``expect_finite``,
    ``_NOT_FINITE`` at a segment with a non-finite end (else such segments are skipped).
    ``positions`` and ``saturation`` are float64, or float32 (render strands; widened exactly).

    Serial on purpose: a ``prange`` over the markers gains little on idle cores and is
    several times slower whenever another process holds a core (docs/design.md).
    """
    k = -1
    v = 0
    w = 0
    for j in range(picked.shape[0]):
        if j // strands_per_marker != k:
            k = j // strands_per_marker
            v = xyz_start[k]
            w = rgba_start[k]
        s = picked[j]
        o = curve_offset[s]
        c = curve_count[s]
        if c < 2:
            continue
        if o < 0 or o + c > curve_index.shape[0] or not 0 <= curve_index[o] < n_points:
            return _OUT_OF_RANGE
        a = curve_index[o]
        ax, ay, az = positions[a, 0], positions[a, 1], positions[a, 2]
        a_finite = math.isfinite(ax) and math.isfinite(ay) and math.isfinite(az)
        la = _level(saturation[a])
        for p in range(o + 1, o + c):
            b = curve_index[p]
            if b < 0 or b >= n_points:
                return _OUT_OF_RANGE
            bx, by, bz = positions[b, 0], positions[b, 1], positions[b, 2]
            b_finite = math.isfinite(bx) and math.isfinite(by) and math.isfinite(bz)
            lb = _level(saturation[b])
            if a_finite and b_finite:
                xyz[v] = ax
                xyz[v + 1] = ay
                xyz[v + 2] = az
                xyz[v + 3] = bx
                xyz[v + 4] = by
                xyz[v + 5] = bz
                rgba[w] = palette[la, 0]
                rgba[w + 1] = palette[la, 1]
                rgba[w + 2] = palette[lb, 0]
                rgba[w + 3] = palette[lb, 1]
                v += 6
                w += 4
            elif expect_finite:
                return _NOT_FINITE
            ax, ay, az, a_finite, la = bx, by, bz, b_finite, lb
    return _FILLED


def _narrow_or_wide(values, narrow, wide):
    """``values`` as ``narrow`` when they already are of that type, else as ``wide``."""
    return _as(narrow if np.asarray(values).dtype == np.dtype(narrow) else wide, values)


def _index_array(values):
    """Indices as int32 when they are int32 (the simulator's), else as int64."""
    return _narrow_or_wide(values, '<i4', '<i8')


def _float_array(values):
    """Floats as float32 when they are float32 (render strands: no copy), else as float64."""
    return _narrow_or_wide(values, '<f4', '<f8')


def _python_bytes_api():
    """Private ctypes prototypes of the C API that fills a new bytes object, or None.

    ``PyBytes_FromStringAndSize(NULL, size)`` makes a bytes object with uninitialised
    contents which the C API allows to be written until the object is shared (see
    ``PyBytes_AsString``); ``PyMemoryView_FromMemory`` exposes them writable to NumPy.
    """
    try:
        api = ctypes.pythonapi
        new = ctypes.PYFUNCTYPE(ctypes.py_object, ctypes.c_char_p, ctypes.c_ssize_t)(
            ('PyBytes_FromStringAndSize', api))
        address = ctypes.PYFUNCTYPE(ctypes.c_void_p, ctypes.py_object)(
            ('PyBytes_AsString', api))
        memory = ctypes.PYFUNCTYPE(ctypes.py_object, ctypes.c_void_p, ctypes.c_ssize_t,
                                   ctypes.c_int)(('PyMemoryView_FromMemory', api))
    except (AttributeError, OSError, TypeError):     # not CPython
        return None
    return new, address, memory


_BYTES_API = _python_bytes_api()
_PyBUF_WRITE = 0x200


def _new_stream(size):
    """``(result, stream)``: where to write a serialised message of ``size`` bytes.

    ``stream`` is a writable uint8 array of ``size`` bytes. With the C API, ``result`` is a
    new ``bytes`` object and ``stream`` its contents, so the message is written in place
    (saving a copy of megabytes); the caller must drop ``stream`` before ``result`` is
    shared. Otherwise ``result`` is None and ``stream`` a per-thread reused buffer (valid
    until the next call in the thread) for the caller to copy out.
    """
    if _BYTES_API is not None and size > 1:    # sizes 0 and 1 may be shared singletons
        new, address, memory = _BYTES_API
        result = new(None, size)
        stream = np.frombuffer(memory(address(result), size, _PyBUF_WRITE), dtype=np.uint8)
        return result, stream
    buffer = getattr(_scratch, 'stream', None)
    if buffer is None or buffer.shape[0] < size:
        # only grows: fresh megabytes cost a page fault per 4 kB
        buffer = _scratch.stream = np.empty(size + size // 4 + 4096, dtype=np.uint8)
    return None, buffer[:size]


def _marker_array_cdr(output, stamp, frame_id, head, max_strands, previous_count,
                      strands_per_marker, line_width, padding=None, lifetime=0.0):
    """The CDR bytes: small headers from Python, vertices by numba at their final offsets.

    ``padding`` (a list or None) collects the (offset, length) of every padding run. Equal
    to :func:`_marker_array_cdr_numpy`.
    """
    positions = _float_array(output.positions).reshape(-1, 3)
    saturation = _float_array(output.saturation)
    curve_index = _index_array(output.curve_index)
    curve_offset = _index_array(output.curve_offset)
    curve_count = _index_array(output.curve_count)
    spm = int(strands_per_marker)
    picked = drawn_strands(len(curve_count), max_strands)
    n_points = min(positions.shape[0], saturation.shape[0])
    curves = (positions, n_points, saturation, _PALETTE_WORDS, curve_index, curve_offset,
              curve_count, picked, spm)
    # Optimistic first: every segment drawn, so the per-marker counts come from curve_count
    # and the kernel is the only pass over the vertices. At a non-finite vertex it stops,
    # and the stream is laid out again from the counted finite segments.
    segments = np.maximum(np.take(curve_count, picked).astype(np.int64) - 1, 0)
    per_marker = np.add.reduceat(segments, np.arange(0, len(picked), spm)) \
        if len(picked) else segments
    status, result, padding_runs = _write_stream(curves, per_marker, stamp, frame_id, head,
                                                 previous_count, line_width, True, lifetime)
    if status == _NOT_FINITE:
        per_marker = np.zeros(len(per_marker), np.int64)
        if not _count_segments(positions, n_points, curve_index, curve_offset, curve_count,
                               picked, spm, per_marker):
            status = _OUT_OF_RANGE
        else:
            status, result, padding_runs = _write_stream(
                curves, per_marker, stamp, frame_id, head, previous_count, line_width, False,
                lifetime)
    if status == _OUT_OF_RANGE:
        raise IndexError('a strand curve or curve index is out of range')
    if padding is not None:
        padding.extend(padding_runs)
    return result


def _write_stream(curves, per_marker, stamp, frame_id, head, previous_count, line_width,
                  expect_finite, lifetime):
    """Lay out and write the CDR stream with ``per_marker`` segments per strands marker.

    Returns ``(status of _fill_line_vertices, bytes or None, padding runs)``.
    """
    padding = []
    cdr = _CdrWriter(padding)
    _write_markers(cdr, stamp, frame_id, head, previous_count, line_width,
                   [(2 * int(m), None) for m in per_marker], lifetime)
    # A body offset p (from the end of the 4-byte encapsulation header) is stream[4 + p].
    # The points blocks start at p = 0 mod 8, the colour blocks at p = 4 mod 8 (right after
    # the count following a points block of 24 bytes per vertex), so the float64 view
    # starts at stream[4] and the colour (2 uint64 per RGBA) view at stream[8]. They may
    # be unaligned in memory (numba then writes unaligned, fine on x86-64 and arm64).
    total = cdr.pos + 4
    result, stream = _new_stream(total)
    for offset, chunk in cdr.chunks():
        stream[offset:offset + len(chunk)] = np.frombuffer(chunk, np.uint8)
    status = _FILLED
    if cdr.block_sizes:
        blocks = np.array(cdr.blocks, dtype=np.int64).reshape(-1, 2)
        drawn = blocks[:, 0] >= 0                   # -1: an empty marker (nothing written)
        assert np.all(blocks[drawn, 0] % 8 == 0) and np.all(blocks[drawn, 1] % 8 == 4)
        words = (total - 8) // 8
        xyz = stream[4:4 + 8 * words].view('<f8')
        rgba = stream[8:8 + 8 * words].view('<u8')
        status = _fill_line_vertices(*curves, blocks[:, 0] // 8, (blocks[:, 1] - 4) // 8,
                                     xyz, rgba, expect_finite)
        del xyz, rgba
    if status != _FILLED:
        return status, None, padding
    if result is None:
        return status, stream.tobytes(), padding
    del stream               # nothing may write into result once it is returned
    return status, result, padding


def build_marker_array_serialized(output, stamp, frame_id, head=None, max_strands=1000,
                                  previous_count=None, strands_per_marker=STRANDS_PER_MARKER,
                                  line_width=LINE_WIDTH, lifetime=0.0):
    """The hair/markers MarkerArray as serialised CDR bytes, for ``Publisher.publish(bytes)``.

    Byte for byte ``serialize_message`` of :func:`build_marker_array_reference` with the same
    arguments (except that padding bytes are zero here, where Fast CDR leaves them unset).
    ``head`` is a :class:`HeadShape` or None (no head marker). ``previous_count`` is the
    :func:`marker_count` of the previous call (None: never prepend DELETEALL). ``lifetime``
    (s, 0: forever) is that of the strands markers.
    """
    return _marker_array_cdr(output, stamp, frame_id, head, max_strands, previous_count,
                             strands_per_marker, line_width, lifetime=lifetime)


# --- hair/markers as message objects ------------------------------------------------------

_consume = deque(maxlen=0).extend
_new = object.__new__
_CHECK_FIELDS = Point()._check_fields     # what the generated constructor would store
_SET_X, _SET_Y, _SET_Z = Point._x.__set__, Point._y.__set__, Point._z.__set__
_SET_CHECK = Point._check_fields.__set__


def _point_objects(xyz):
    """Point objects of the rows of ``xyz``, made at C speed.

    ``object.__new__`` plus slot writes, skipping the generated ``__init__`` and property
    setters, which do nothing else (they only assert types when ``ROS_PYTHON_CHECK_FIELDS``).
    """
    n = len(xyz)
    points = list(map(_new, repeat(Point, n)))
    x, y, z = xyz.T.tolist()
    _consume(map(_SET_X, points, x))
    _consume(map(_SET_Y, points, y))
    _consume(map(_SET_Z, points, z))
    _consume(map(_SET_CHECK, points, repeat(_CHECK_FIELDS, n)))
    return points


def _marker(header, ns, marker_id, marker_type, action, pose=None, scale=None, color=None,
            points=None, colors=None, lifetime=0.0):
    marker = Marker(header=header, ns=ns, id=marker_id, type=marker_type, action=action)
    if lifetime:
        sec, nanosec = _duration(lifetime)
        marker.lifetime = Duration(sec=sec, nanosec=nanosec)
    if pose is not None:
        marker.pose = pose
    if scale is not None:
        marker.scale = Vector3(x=scale[0], y=scale[1], z=scale[2])
    if color is not None:
        marker.color = ColorRGBA(r=color[0], g=color[1], b=color[2], a=color[3])
    if points is not None:
        marker.points = points
        marker.colors = colors
    return marker


def _head_marker(header, head):
    position, q, diameters = _head_pose(head)
    pose = Pose(position=Point(x=position[0], y=position[1], z=position[2]),
                orientation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]))
    return _marker(header, 'head', 0, Marker.SPHERE, Marker.ADD, pose, diameters, HEAD_RGBA)


def _leading_markers(stamp, frame_id, head, count, previous_count):
    """DELETEALL (when the count shrinks) and the head marker; each with its own Header."""
    markers = []
    if previous_count is not None and count < previous_count:
        markers.append(_marker(Header(stamp=stamp, frame_id=frame_id), 'strands', 0,
                               Marker.ARROW, Marker.DELETEALL))
    if head is not None:
        markers.append(_head_marker(Header(stamp=stamp, frame_id=frame_id), head))
    return markers


def build_marker_array(output, stamp, frame_id, head=None, max_strands=1000,
                       previous_count=None, strands_per_marker=STRANDS_PER_MARKER,
                       line_width=LINE_WIDTH, lifetime=0.0):
    """The hair/markers MarkerArray as a message object (arguments as the serialised form).

    Equal to :func:`build_marker_array_reference`, much faster. Vertices of equal colour
    share one ``ColorRGBA`` object: treat the colours as read-only.
    """
    ends, bounds = _line_list(output, max_strands, strands_per_marker)
    xyz, _, level = _line_vertices(output, ends)
    count = len(bounds) - 1 + (head is not None)
    markers = _leading_markers(stamp, frame_id, head, count, previous_count)
    palette = [ColorRGBA(r=r, g=g, b=b, a=a) for r, g, b, a in SATURATION_PALETTE.tolist()]
    points = _point_objects(xyz)
    colors = list(map(palette.__getitem__, level.tolist()))
    for k in range(len(bounds) - 1):
        lo, hi = bounds[k], bounds[k + 1]
        markers.append(_marker(Header(stamp=stamp, frame_id=frame_id), 'strands', k,
                               Marker.LINE_LIST, Marker.ADD, None, (line_width, 0.0, 0.0),
                               (1.0, 1.0, 1.0, 1.0), points[lo:hi], colors[lo:hi], lifetime))
    return MarkerArray(markers=markers)


def _reference_colour(saturation):
    """The colour of one saturation, computed directly (the palette's formula)."""
    s = float(saturation)
    level = int(min(max(s, 0.0), 1.0) * (PALETTE_LEVELS - 1.0) + 0.5) if math.isfinite(s) else 0
    t = level / (PALETTE_LEVELS - 1.0)
    r, g, b = (dry + (wet - dry) * t for dry, wet in zip(DRY_RGB, WET_RGB))
    return ColorRGBA(r=r, g=g, b=b, a=1.0)


def build_marker_array_reference(output, stamp, frame_id, head=None, max_strands=1000,
                                 previous_count=None, strands_per_marker=STRANDS_PER_MARKER,
                                 line_width=LINE_WIDTH, lifetime=0.0):
    """The obvious slow MarkerArray: Python loops, one Point and ColorRGBA per vertex.

    For tests and the benchmark: defines what the fast builders must produce.
    """
    n_strands = len(output.curve_count)
    n_drawn = min(int(max_strands), n_strands)
    n_markers = strand_marker_count(n_strands, max_strands, strands_per_marker)
    markers = _leading_markers(stamp, frame_id, head, n_markers + (head is not None),
                               previous_count)
    positions = output.positions.tolist()
    for k in range(n_markers):
        points, colors = [], []
        for j in range(k * strands_per_marker, min((k + 1) * strands_per_marker, n_drawn)):
            s = j * n_strands // n_drawn
            start = int(output.curve_offset[s])
            curve = output.curve_index[start:start + int(output.curve_count[s])].tolist()
            for a, b in zip(curve[:-1], curve[1:]):
                if not all(math.isfinite(c) for c in positions[a] + positions[b]):
                    continue
                for v in (a, b):
                    x, y, z = positions[v]
                    points.append(Point(x=x, y=y, z=z))
                    colors.append(_reference_colour(output.saturation[v]))
        markers.append(_marker(Header(stamp=stamp, frame_id=frame_id), 'strands', k,
                               Marker.LINE_LIST, Marker.ADD, None, (line_width, 0.0, 0.0),
                               (1.0, 1.0, 1.0, 1.0), points, colors, lifetime))
    return MarkerArray(markers=markers)
