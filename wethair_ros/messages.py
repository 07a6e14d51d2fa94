"""Fast builders of the node's output messages: ``hair/points`` and ``hair/markers``.

Both read a :class:`~wethair_ros.sim.output.HairOutput` and never loop over particles in Python.

``hair/points`` (``sensor_msgs/PointCloud2``): one 32-byte little-endian point per particle,
guides and refined, in the order of the output::

    offset  0 x, 4 y, 8 z, 12 saturation, 16 density   float32
    offset 20 strand uint32, 24 refined uint8 (25..27 zero padding), 28 rgb float32

``rgb`` is the 0x00RRGGBB integer of the saturation colour reinterpreted as float32, as RViz's
"RGB8" colour transformer expects (the top byte is 0, so it is never NaN). The points are
written column by column straight into the message's ``array('B')`` through a NumPy view: one
allocation, no copy.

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
  DELETEALL marker (ns ``''``) comes first, so RViz drops the stale ids before the new ones.

Non-finite input is never published (``is_dense`` is True): points with a non-finite
position, saturation or density (or beyond float32 range) are dropped from the cloud (its
``width`` then is below ``output.count``); line segments with a non-finite end are dropped;
a non-finite saturation colours as dry. The finite case costs one reduction.

Speed (1000 strands x 32 guides + 8000 refined, 74k LINE_LIST vertices): a Python ``Point``
costs about 1 us to make, and rclpy converts every Point again through Python attribute
access when a message object is published (about 80 ms for this MarkerArray). So the node
publishes ``hair/markers`` as bytes: :func:`build_marker_array_serialized` writes the CDR
stream with NumPy (about 1.2 ms; the exact bytes ``rclpy.serialization.serialize_message``
makes, with the padding zeroed), and ``Publisher.publish`` accepts ``bytes``.
:func:`build_marker_array` makes the equal message object about 10x faster than the obvious
:func:`build_marker_array_reference` (30 ms against 340 ms), for callers that need an object
(tests, tools); it is still far too slow to publish every frame.

Stamps are ``builtin_interfaces/Time`` (e.g. ``node.get_clock().now().to_msg()``).
"""

import array
import math
import struct
import threading
from collections import deque
from itertools import repeat
from typing import NamedTuple, Sequence

import numpy as np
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
PACKED_RGB = (_RGB8[:, 0] << 16) | (_RGB8[:, 1] << 8) | _RGB8[:, 2]   # (256,) 0x00RRGGBB


def saturation_level(saturation):
    """Palette index 0 .. 255 of each saturation (clipped to [0, 1]; NaN -> 0, dry)."""
    level = np.fmax(saturation, 0.0)          # fmax, unlike clip, maps NaN to 0
    np.fmin(level, 1.0, out=level)
    level *= PALETTE_LEVELS - 1.0
    level += 0.5
    return level.astype(np.intp)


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


def build_point_cloud(output, stamp, frame_id):
    """PointCloud2 of every particle of ``output`` (layout in the module docstring).

    ``stamp`` is a ``builtin_interfaces/Time``. Rows with a non-finite value are dropped.
    """
    n = output.count
    # The points are written straight into the message's array('B'): one allocation, no
    # copy (fresh memory costs a page fault per 4 kB, which dominates a copy of 1.3 MB).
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
        data.frombytes(memoryview(words).cast('B'))
    del words              # release the buffer export, so the array stays resizable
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

    def getvalue(self):
        return b''.join(self.parts)


def _write_marker(cdr, sec, nanosec, frame_id, ns, marker_id, marker_type, action,
                  pose=_IDENTITY_POSE, scale=(0.0, 0.0, 0.0), color=(0.0, 0.0, 0.0, 0.0),
                  points=None, colors=None):
    """One visualization_msgs/Marker, fields in message order; unset fields are defaults."""
    cdr.pack('<iI', 4, sec, nanosec)                   # header.stamp
    cdr.string(frame_id)
    cdr.string(ns)
    cdr.pack('<3i', 4, marker_id, marker_type, action)
    cdr.pack('<10d', 8, *pose, *scale)                 # pose (position, orientation), scale
    cdr.pack('<4f', 4, *color)
    cdr.pack('<iI?', 4, 0, 0, False)                   # lifetime, frame_locked
    empty = np.empty((0, 3))
    cdr.array(empty if points is None else points, 8)  # geometry_msgs/Point[]: 3 float64
    cdr.array(empty if colors is None else colors, 4)  # std_msgs/ColorRGBA[]: 4 float32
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


def _marker_array_cdr(output, stamp, frame_id, head, max_strands, previous_count,
                      strands_per_marker, line_width, padding=None):
    ends, bounds = _line_list(output, max_strands, strands_per_marker)
    xyz, rgba, _ = _line_vertices(output, ends, reuse=True)
    count = len(bounds) - 1 + (head is not None)
    sec, nanosec = int(stamp.sec), int(stamp.nanosec)
    cdr = _CdrWriter(padding)
    delete_all = previous_count is not None and count < previous_count
    cdr.pack('<I', 4, count + delete_all)
    if delete_all:
        _write_marker(cdr, sec, nanosec, frame_id, '', 0, Marker.ARROW, Marker.DELETEALL)
    if head is not None:
        position, orientation, diameters = _head_pose(head)
        _write_marker(cdr, sec, nanosec, frame_id, 'head', 0, Marker.SPHERE, Marker.ADD,
                      (*position, *orientation), diameters, HEAD_RGBA)
    for k in range(len(bounds) - 1):
        lo, hi = bounds[k], bounds[k + 1]
        _write_marker(cdr, sec, nanosec, frame_id, 'strands', k, Marker.LINE_LIST, Marker.ADD,
                      _IDENTITY_POSE, (line_width, 0.0, 0.0), (1.0, 1.0, 1.0, 1.0),
                      xyz[lo:hi], rgba[lo:hi])
    return cdr.getvalue()


def build_marker_array_serialized(output, stamp, frame_id, head=None, max_strands=1000,
                                  previous_count=None, strands_per_marker=STRANDS_PER_MARKER,
                                  line_width=LINE_WIDTH):
    """The hair/markers MarkerArray as serialised CDR bytes, for ``Publisher.publish(bytes)``.

    Byte for byte ``serialize_message`` of :func:`build_marker_array_reference` with the same
    arguments (except that padding bytes are zero here, where Fast CDR leaves them unset).
    ``head`` is a :class:`HeadShape` or None (no head marker). ``previous_count`` is the
    :func:`marker_count` of the previous call (None: never prepend DELETEALL).
    """
    return _marker_array_cdr(output, stamp, frame_id, head, max_strands, previous_count,
                             strands_per_marker, line_width)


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
            points=None, colors=None):
    marker = Marker(header=header, ns=ns, id=marker_id, type=marker_type, action=action)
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
        markers.append(_marker(Header(stamp=stamp, frame_id=frame_id), '', 0, Marker.ARROW,
                               Marker.DELETEALL))
    if head is not None:
        markers.append(_head_marker(Header(stamp=stamp, frame_id=frame_id), head))
    return markers


def build_marker_array(output, stamp, frame_id, head=None, max_strands=1000,
                       previous_count=None, strands_per_marker=STRANDS_PER_MARKER,
                       line_width=LINE_WIDTH):
    """The hair/markers MarkerArray as a message object (arguments as the serialised form).

    Equal to :func:`build_marker_array_reference`, about 10x faster. Vertices of equal colour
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
                               (1.0, 1.0, 1.0, 1.0), points[lo:hi], colors[lo:hi]))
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
                                 line_width=LINE_WIDTH):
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
                               (1.0, 1.0, 1.0, 1.0), points, colors))
    return MarkerArray(markers=markers)
