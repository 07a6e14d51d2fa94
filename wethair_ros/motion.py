"""Head motions and wetness schedules as functions of time (pure, no ROS).

A motion is a callable ``t -> (position (3,), quaternion (x, y, z, w))`` with ``t`` in seconds
since the motion started. Frames follow REP-103: x forward, y left, z up, so a nod is a pitch
about y and a shake a yaw about z. Every motion starts at the base ``position`` with the identity
orientation at ``t = 0`` (except a replayed file, which starts at its first row), so switching
motions does not teleport the head.

A wetness schedule is a callable ``t -> wetness in [0, 1]``, or ``None`` when there is nothing
to command (``kind='none'``).
"""

import math

import numpy as np

from .sim.transforms import IDENTITY, quat_from_axis_angle, quat_normalize, quat_slerp

MOTIONS = ('still', 'nod', 'shake', 'circle', 'walk', 'file')
WETNESS_SCHEDULES = ('none', 'dry', 'wet', 'cycle')

AXIS_Y = np.array([0.0, 1.0, 0.0])
AXIS_Z = np.array([0.0, 0.0, 1.0])


class MotionFileError(ValueError):
    """A motion CSV that cannot be replayed; the message names the file and the line."""


def _base_position(position):
    p = np.asarray(position, dtype=np.float64).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"parameter 'position' must be 3 finite numbers, got {position!r}")
    return p


def _check_number(name, value, minimum=None):
    value = float(value)
    if not math.isfinite(value) or (minimum is not None and value < minimum):
        bound = '' if minimum is None else f' and >= {minimum}'
        raise ValueError(f"parameter '{name}' must be finite{bound}, got {value!r}")
    return value


def still(position=(0.0, 0.0, 0.0)):
    """The head at rest at ``position``."""
    base = _base_position(position)
    return lambda t: (base.copy(), IDENTITY.copy())


def _oscillation(axis, amplitude_deg, frequency_hz, position):
    base = _base_position(position)
    amplitude = math.radians(_check_number('amplitude_deg', amplitude_deg))
    omega = 2.0 * math.pi * _check_number('frequency_hz', frequency_hz, 0.0)

    def motion(t):
        return base.copy(), quat_from_axis_angle(axis, amplitude * math.sin(omega * t))
    return motion


def nod(amplitude_deg=20.0, frequency_hz=1.0, position=(0.0, 0.0, 0.0)):
    """Pitch about y: ``angle(t) = amplitude * sin(2 pi f t)`` (positive tips the face down)."""
    return _oscillation(AXIS_Y, amplitude_deg, frequency_hz, position)


def shake(amplitude_deg=20.0, frequency_hz=1.0, position=(0.0, 0.0, 0.0)):
    """Yaw about z ("no"): ``angle(t) = amplitude * sin(2 pi f t)``."""
    return _oscillation(AXIS_Z, amplitude_deg, frequency_hz, position)


def circle(radius=0.1, frequency_hz=1.0, position=(0.0, 0.0, 0.0)):
    """The head translates on a horizontal circle, ``frequency_hz`` turns per second.

    The circle passes through ``position`` at ``t = 0`` (its centre is ``radius`` behind, along
    -x). The orientation stays fixed: a pure translation isolates the centripetal swing.
    """
    base = _base_position(position)
    radius = _check_number('radius', radius, 0.0)
    omega = 2.0 * math.pi * _check_number('frequency_hz', frequency_hz, 0.0)
    centre = base - np.array([radius, 0.0, 0.0])

    def motion(t):
        phase = omega * t
        offset = np.array([radius * math.cos(phase), radius * math.sin(phase), 0.0])
        return centre + offset, IDENTITY.copy()
    return motion


def walk(speed=0.5, frequency_hz=1.0, bob=0.02, sway=0.01, position=(0.0, 0.0, 0.0)):
    """Walking forward along +x at ``speed`` m/s, ``frequency_hz`` strides (two steps) per second.

    The head bobs up and down ``bob`` metres once per step (twice per stride) and sways
    sideways ``sway`` metres once per stride. The motion is periodic up to the forward
    translation ``speed / frequency_hz`` per stride.
    """
    base = _base_position(position)
    speed = _check_number('speed', speed)
    omega = 2.0 * math.pi * _check_number('frequency_hz', frequency_hz, 0.0)
    bob = _check_number('bob', bob, 0.0)
    sway = _check_number('sway', sway, 0.0)

    def motion(t):
        phase = omega * t
        offset = np.array([speed * t, sway * math.sin(phase), bob * math.sin(2.0 * phase)])
        return base + offset, IDENTITY.copy()
    return motion


def _parse_row(path, lineno, line):
    fields = [f.strip() for f in line.split(',')]
    if len(fields) != 8:
        raise MotionFileError(f"motion file '{path}', line {lineno}: expected 8 values "
                              f"t,x,y,z,qx,qy,qz,qw, got {len(fields)}: {line!r}")
    try:
        row = [float(f) for f in fields]
    except ValueError:
        raise MotionFileError(f"motion file '{path}', line {lineno}: not a number in "
                              f"{line!r}") from None
    if not all(math.isfinite(v) for v in row):
        raise MotionFileError(f"motion file '{path}', line {lineno}: non-finite value in "
                              f"{line!r}")
    if math.sqrt(sum(v * v for v in row[4:])) < 1e-9:
        raise MotionFileError(f"motion file '{path}', line {lineno}: zero quaternion")
    return row


def read_motion_csv(path):
    """Rows of a CSV ``t,x,y,z,qx,qy,qz,qw`` as ``(times (n,), positions (n,3), quats (n,4))``.

    One optional header line (the first non-blank line, if it is not numeric); blank lines
    and lines starting with ``#`` are skipped; times must increase strictly. Quaternions are
    normalised. Raises ``MotionFileError`` naming the file and the line.
    """
    try:
        with open(path, encoding='utf-8') as f:
            lines = f.read().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise MotionFileError(f"motion file '{path}': cannot read: {e}") from None
    rows = []
    header_allowed = True
    for lineno, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line or line.startswith('#'):
            continue
        if header_allowed and not _looks_numeric(line):
            header_allowed = False
            continue
        header_allowed = False
        row = _parse_row(path, lineno, line)
        if rows and row[0] <= rows[-1][1][0]:
            raise MotionFileError(f"motion file '{path}', line {lineno}: time {row[0]!r} does "
                                  f"not increase (previous {rows[-1][1][0]!r})")
        rows.append((lineno, row))
    if not rows:
        raise MotionFileError(f"motion file '{path}': no data rows (expected t,x,y,z,qx,qy,qz,qw)")
    data = np.array([row for _, row in rows], dtype=np.float64)
    return data[:, 0], data[:, 1:4], quat_normalize(data[:, 4:8])


def _looks_numeric(line):
    try:
        float(line.split(',')[0])
    except ValueError:
        return False
    return True


def from_file(path, loop=True):
    """Replay a CSV recorded pose track (see ``read_motion_csv``).

    Time 0 is the first row. Between rows the position is interpolated linearly and the
    orientation by slerp. After the last row the track starts over (``loop=True``; the head
    jumps back unless the last row equals the first) or holds the last pose.
    """
    times, positions, quats = read_motion_csv(path)
    times = times - times[0]
    duration = times[-1]

    def motion(t):
        if len(times) == 1:
            return positions[0].copy(), quats[0].copy()
        tau = math.fmod(t, duration) if loop else t
        if tau < 0.0:
            tau = tau + duration if loop else 0.0
        tau = min(tau, duration)
        i = int(np.clip(np.searchsorted(times, tau, side='right') - 1, 0, len(times) - 2))
        u = (tau - times[i]) / (times[i + 1] - times[i])
        position = (1.0 - u) * positions[i] + u * positions[i + 1]
        return position, quat_slerp(quats[i], quats[i + 1], u)
    return motion


def make_motion(kind, amplitude_deg=20.0, frequency_hz=1.0, radius=0.1, speed=0.5,
                position=(0.0, 0.0, 0.0), path='', loop=True):
    """Motion ``kind`` (one of ``MOTIONS``) with the parameters it uses; others are ignored.

    ``amplitude_deg`` (nod, shake), ``frequency_hz`` (nod, shake: oscillations; circle: turns;
    walk: strides per second), ``radius`` (circle, m), ``speed`` (walk, m/s), ``position``
    (base, m; not used by 'file'), ``path`` and ``loop`` (file). Raises ``ValueError`` naming
    the bad parameter (``MotionFileError`` for a bad file).
    """
    if kind == 'still':
        return still(position)
    if kind == 'nod':
        return nod(amplitude_deg, frequency_hz, position)
    if kind == 'shake':
        return shake(amplitude_deg, frequency_hz, position)
    if kind == 'circle':
        return circle(radius, frequency_hz, position)
    if kind == 'walk':
        return walk(speed, frequency_hz, position=position)
    if kind == 'file':
        if not path:
            raise ValueError("motion 'file' needs a CSV path (parameter 'motion_file')")
        return from_file(path, loop)
    raise ValueError(f"parameter 'motion' = {kind!r} is not one of {', '.join(MOTIONS)}")


def make_wetness_schedule(kind, period=40.0, fractions=(0.25, 0.25, 0.25, 0.25)):
    """Wetness command over time: ``t -> value in [0, 1]``, or ``None`` for ``kind='none'``.

    'dry' is always 0, 'wet' always 1. 'cycle' repeats every ``period`` seconds: dry, a linear
    wetting ramp 0 -> 1, hold wet, a linear drying ramp 1 -> 0, lasting ``fractions`` of the
    period each (normalised to sum 1). Continuous, starts dry at ``t = 0``.
    """
    if kind == 'none':
        return lambda t: None
    if kind == 'dry':
        return lambda t: 0.0
    if kind == 'wet':
        return lambda t: 1.0
    if kind != 'cycle':
        raise ValueError(f"parameter 'wetness_schedule' = {kind!r} is not one of "
                         f"{', '.join(WETNESS_SCHEDULES)}")
    period = _check_number('wetness_period', period, 0.0)
    if period <= 0.0:
        raise ValueError(f"parameter 'wetness_period' must be > 0, got {period!r}")
    fractions = np.asarray(fractions, dtype=np.float64)
    if fractions.shape != (4,) or np.any(fractions < 0) or not np.all(np.isfinite(fractions)) \
            or fractions.sum() <= 0:
        raise ValueError(f"wetness cycle fractions must be 4 non-negative numbers, "
                         f"got {fractions!r}")
    # Phase boundaries: end of dry, end of wetting, end of hold (end of drying = period).
    dry_end, wet_end, hold_end = np.cumsum(fractions / fractions.sum() * period)[:3]

    def schedule(t):
        phase = math.fmod(max(float(t), 0.0), period)
        if phase < dry_end:
            return 0.0
        if phase < wet_end:
            return float((phase - dry_end) / (wet_end - dry_end))
        if phase < hold_end:
            return 1.0
        return float(np.clip((period - phase) / max(period - hold_end, 1e-12), 0.0, 1.0))
    return schedule
