"""The simulator's configuration: its parameters, declared once, and a typed view of them.

``SIM_PARAMETERS`` is the table of everything ``HairSimulator`` reads (name, default, range or
choices, unit, whether it may change while running). The node's table
(``wethair_ros.parameters``) adds its own loop, output and Rerun parameters to it; the ROS
parameter declarations, ``config/wethair.yaml`` and the README's table are generated from that.
``SimConfig`` is the simulator's typed, immutable view of one validated set of values, grouped
as the names are: ``config.dynamics.gravity`` is parameter ``dynamics.gravity``.
"""

from dataclasses import dataclass, field, fields, make_dataclass
from typing import Any, Optional, Sequence, Tuple


@dataclass(frozen=True)
class Param:
    """One parameter: name, default, allowed values and what it means."""

    name: str
    default: Any
    description: str
    range: Optional[Tuple[float, float]] = None   # inclusive numeric range
    choices: Optional[Sequence[str]] = None       # allowed strings
    read_only: bool = False                       # cannot change while running
    unit: str = ''

    @property
    def type_name(self) -> str:
        """The ROS type of the parameter, from its default."""
        return {bool: 'bool', int: 'int', float: 'double', str: 'string',
                tuple: 'double[]'}[type(self.default)]

    def coerce(self, value):
        """``value`` (already checked) as the table's type.

        An int for a double becomes a float, a sequence for a double array a list of floats.
        """
        if isinstance(self.default, tuple):
            return [float(v) for v in value]
        return float(value) if isinstance(self.default, float) else value

    def check(self, value) -> Optional[str]:
        """Return None when ``value`` is allowed, else the reason it is not."""
        if isinstance(self.default, tuple):
            return self._check_array(value)
        expected = type(self.default)
        if expected is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not expected:
            return (f"parameter '{self.name}' must be of type {self.type_name}, "
                    f"got {type(value).__name__} {value!r}")
        if self.range is not None:
            lo, hi = self.range
            if not (lo <= value <= hi):   # also False for NaN
                return (f"parameter '{self.name}' = {value!r} is out of range "
                        f"[{lo}, {hi}]{(' ' + self.unit) if self.unit else ''}")
        if self.choices is not None and value not in self.choices:
            return (f"parameter '{self.name}' = {value!r} is not one of "
                    f"{', '.join(self.choices)}")
        return None

    def _check_array(self, value) -> Optional[str]:
        n = len(self.default)
        if isinstance(value, (str, bytes, bool)) or not hasattr(value, '__len__'):
            return (f"parameter '{self.name}' must be of type {self.type_name} (a list of {n} "
                    f"numbers), got {type(value).__name__} {value!r}")
        values = list(value)
        if len(values) != n or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                       for v in values):
            return (f"parameter '{self.name}' must be a list of {n} numbers, got "
                    f"{values!r}")
        lo, hi = self.range
        if not all(lo <= v <= hi for v in values):   # also False for NaN
            return (f"parameter '{self.name}' = {values!r} has a value out of range "
                    f"[{lo}, {hi}]{(' ' + self.unit) if self.unit else ''}")
        return None


@dataclass(frozen=True)
class WordOrIntParam(Param):
    """A parameter that is one of ``words`` or an integer in ``range``, as ``threads`` is.

    YAML and ROS give either type (the node declares every parameter with dynamic typing),
    so the default's type does not decide: a word of ``words`` or an int in ``range`` is
    allowed, and so is a string of digits (a quoted number), which becomes the int.
    """

    words: Sequence[str] = ()

    @property
    def type_name(self) -> str:
        """What it takes, e.g. 'auto or int' (shown where the others show their ROS type)."""
        return ' or '.join([*self.words, 'int'])

    def coerce(self, value):
        """A word as it is, an integer (or a string of digits) as an int."""
        return value if self._is_word(value) else self._integer(value)

    def check(self, value) -> Optional[str]:
        """Return None when ``value`` is a word or an integer in range, else the reason."""
        if self._is_word(value):
            return None
        number, (lo, hi) = self._integer(value), self.range
        if number is not None and lo <= number <= hi:
            return None
        return (f"parameter '{self.name}' = {value!r} must be {' or '.join(self.words)} or an "
                f'integer from {lo} to {hi}')

    def _is_word(self, value) -> bool:
        return isinstance(value, str) and value in self.words

    @staticmethod
    def _integer(value) -> Optional[int]:
        """``value`` as an int if it is an integer or a string of digits, else None (bools too)."""
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, str) and value.strip().isdecimal():
            return int(value)
        return None


AUTO = 'auto'   # threads: chosen by measuring the steps (``threads.ThreadTuner``)
P = Param
SIM_PARAMETERS = (
    P('substeps', 1, 'DFTL substeps per period 1/rate_hz: a step simulates the real time since '
      'the last one in whole substeps of 1/(rate_hz x substeps)', (1, 32)),
    WordOrIntParam(
        'threads', AUTO, 'threads of the simulation kernels. auto: the node times its steps on '
        'each count (1 to 4; on more cores 1, 2, 4, ... and all), keeps the fastest, the '
        'fewest within 5 %, and times them again every 15 s and when the step cost moves by a '
        'quarter (load on shared cores came or went; the physics is the same on any count). '
        'A number: that many (0 = all numba has, one per core); fewer leave cores to the rest '
        'of the robot',
        (0, 1024), words=(AUTO,)),
    # --- groom -----------------------------------------------------------------------------
    P('groom.kind', 'scalp', 'two_strands (paper figs. 3-4), scalp (Fibonacci cap), file (.hair, '
      'or USD by its extension), usd, or bundle (a disc of roots under the head, hanging free: '
      'figure 5)', choices=('two_strands', 'scalp', 'file', 'usd', 'bundle'),
      read_only=True),
    P('groom.file', '', "groom file: Cem Yuksel .hair, or USD (.usd/.usda/.usdc) BasisCurves",
      read_only=True),
    P('groom.file_fit', 'head', 'head: scale and move the groom so its roots lie on the head; '
      'none: as given, with file_scale, file_up_axis and file_offset', choices=('head', 'none'),
      read_only=True),
    P('groom.file_scale', 0.01, 'metres per unit of a .hair file (0.01: centimetres), with '
      'file_fit none', (1e-6, 1e3), read_only=True),
    P('groom.file_offset', (0.0, 0.0, 0.0), 'x, y, z added to the groom after scaling, with '
      'file_fit none', (-100.0, 100.0), read_only=True, unit='m'),
    P('groom.file_up_axis', '+z', 'up axis of a .hair file (turned to REP-103 Z up; USD '
      'files carry their own)', choices=('+x', '-x', '+y', '-y', '+z', '-z'), read_only=True),
    P('groom.segment_length', 0.008, 'file grooms: particle spacing along a strand, so short '
      'strands get few particles (3 at least) and long ones many (256 at most); 0: '
      'particles_per_strand each', (0.0, 0.5), read_only=True, unit='m'),
    P('groom.strands', 1000, 'guide strands on the scalp cap (file: at most this many)',
      (1, 100000), read_only=True),
    P('groom.particles_per_strand', 12, 'guide particles per strand (root included; file grooms: '
      'with segment_length 0)', (3, 256), read_only=True),
    P('groom.length', 0.25, 'strand length', (0.005, 5.0), read_only=True, unit='m'),
    P('groom.cap_angle_deg', 110.0, 'roots cover the cap up to this polar angle from the crown',
      (1.0, 180.0), read_only=True, unit='deg'),
    P('groom.curl_radius', 0.0, 'helix radius of curly hair (0 = straight)', (0.0, 0.1),
      read_only=True, unit='m'),
    P('groom.curl_turns', 3.0, 'helix turns along a curly strand', (0.0, 50.0), read_only=True),
    P('groom.seed', 7, 'random seed of the groom (jitter of roots and lengths)', (0, 2**31 - 1),
      read_only=True),
    P('groom.bundle_radius', 0.02, "radius of the disc of roots of groom.kind 'bundle'",
      (0.001, 1.0), read_only=True, unit='m'),
    P('groom.hair_radius', 0.001, 'particle radius r (collision and cohesion R = r_a + r_b)',
      (1e-5, 0.05), read_only=True, unit='m'),
    # --- head ------------------------------------------------------------------------------
    P('head.radius', 0.1, 'head sphere radius (ellipsoid: the z semi-axis)', (0.01, 2.0),
      read_only=True, unit='m'),
    P('head.scale_x', 1.0, 'ellipsoid x semi-axis as a multiple of head.radius', (0.2, 5.0),
      read_only=True),
    P('head.scale_y', 1.0, 'ellipsoid y semi-axis as a multiple of head.radius', (0.2, 5.0),
      read_only=True),
    P('head.friction', 0.3, 'fraction of tangential motion removed on head contact', (0.0, 1.0)),
    # --- dynamics (DFTL) -------------------------------------------------------------------
    P('dynamics.gravity', 9.81, 'gravity along -z of frame_id', (0.0, 100.0), unit='m/s^2'),
    P('dynamics.s_damp', 0.9, 'DFTL velocity correction s_damp', (0.0, 1.0)),
    P('dynamics.damping', 1.0, 'velocity damping rate (dry)', (0.0, 100.0), unit='1/s'),
    P('dynamics.internal_friction', 30.0, "rate at which a particle's velocity relative to its "
      'leader decays (damps bends, not the swing)', (0.0, 1e4), unit='1/s'),
    P('dynamics.stiffness_root', 0.6, 'bending stiffness toward the rest shape at the root '
      '(fraction per 1/60 s)', (0.0, 1.0)),
    P('dynamics.stiffness_tip', 0.02, 'bending stiffness at the tip', (0.0, 1.0)),
    P('dynamics.stiffness_exponent', 1.5, 'shape of the root-to-tip stiffness profile',
      (0.1, 10.0)),
    P('dynamics.max_speed', 50.0, 'a particle faster than this resets its strand (fault guard)',
      (0.1, 1e4), unit='m/s'),
    # --- density, cohesion -----------------------------------------------------------------
    P('interactions', 'volume', 'hair-hair terms (eqs. 1 and 3 between strands) by exact pair '
      'sums, or from a splatted volume (linear in the hair; density a few % off, the pull of '
      'eq. 1 about 0.8 of the sum; docs/physics.md)', choices=('pairs', 'volume')),
    P('density.alpha', 4.0, 'density support alpha * d0 (eq. 3)', (0.5, 16.0)),
    P('cohesion.enabled', True, 'cohesion between wet strands (eq. 1)'),
    P('cohesion.delta', 0.08, 'adhesion coefficient delta (eq. 1)', (0.0, 10.0)),
    P('cohesion.u_atten', 0.6, 'U_atten: scale of cohesion for hair in water (eq. 1)',
      (0.0, 1e6)),
    P('cohesion.kernel', 'shifted', 'reading of the kernel C(r) of eq. 2',
      choices=('shifted', 'remapped', 'literal')),
    P('cohesion.h', 0.016, 'kernel radius h of eq. 2', (1e-4, 1.0), unit='m'),
    P('cohesion.rho_max', 2.0, "eq. 1's density at most this multiple of the particle's mass "
      '(without a cap dense clumps pull ever harder and blow up)', (1.0, 100.0)),
    P('cohesion.s_mean', 'pair', 'S_mean of eq. 1: pair mean or global mean saturation',
      choices=('pair', 'global')),
    P('cohesion.drag', 20.0, 'liquid-bridge drag: rate at which the relative motion of wet '
      'neighbouring strands decays', (0.0, 1e4), unit='1/s'),
    P('collision.strands', True, 'keep particles of different strands at least R apart'),
    P('collision.packing', True, 'volume path: strands kept apart by the volume alone (a push '
      'where the other strands are denser than where the pull ends) instead of the minimum '
      'distance and bridges\' drag over contact lists: linear in the hair, but strands in a '
      'clump come closer than R (docs/physics.md)'),
    # --- wetness (saturation transport) -----------------------------------------------------
    P('wetness.initial', 0.0, 'initial wetness target (0 dry .. 1 soaked)', (0.0, 1.0)),
    P('wetness.tip_exponent', 1.0, 'saturation profile root->tip: S = target * s^exponent '
      '(fig. 1b)', (0.0, 10.0)),
    P('wetness.absorption_rate', 1.0, 'rate saturation approaches the target', (0.0, 100.0),
      unit='1/s'),
    P('wetness.drying_rate', 0.02, 'evaporation rate', (0.0, 100.0), unit='1/s'),
    P('wetness.diffusion_along', 0.5, 'diffusion along a strand', (0.0, 100.0), unit='1/s'),
    P('wetness.diffusion_across', 0.05, 'diffusion between touching strands', (0.0, 100.0),
      unit='1/s'),
    P('wetness.gravity_flow', 0.2, 'flow toward the tip per unit of downward slope',
      (0.0, 100.0), unit='1/s'),
    P('wetness.capacity', 0.95, 'tip saturation above which water drips', (0.0, 1.0)),
    P('wetness.mass_gain', 1.0, 'mass = m_dry * (1 + mass_gain * S)', (0.0, 10.0)),
    P('wetness.stiffness_gain', 0.5, 'stiffness *= 1 + stiffness_gain * S', (0.0, 10.0)),
    P('wetness.damping_gain', 1.0, 'damping *= 1 + damping_gain * S', (0.0, 10.0)),
    # --- adaptive sampling -----------------------------------------------------------------
    P('adaptive.enabled', True, 'Bezier refinement of bending wet strands (paper II.2)'),
    P('adaptive.angle_deg', 10.0, 'bend angle that switches refinement on', (0.0, 180.0),
      unit='deg'),
    P('adaptive.hysteresis_deg', 2.0, 'refinement switches off below angle_deg - this',
      (0.0, 90.0), unit='deg'),
    P('adaptive.max_per_segment', 4, 'refined particles per guide segment at most', (1, 32)),
    P('adaptive.budget', 65536, 'refined particles in total at most', (0, 10_000_000),
      read_only=True),
    # --- render strands --------------------------------------------------------------------
    P('render.strands_per_guide', 10, 'render strands drawn around each guide, interpolated '
      'from the nearest guides and gathered into clumps when wet (0 = none)', (0, 64),
      read_only=True),
    P('render.gather', 0.85, 'pull of a soaked render strand toward its clump guide at the '
      'tip (0 = interpolated only, 1 = onto the guide)', (0.0, 1.0)),
)
del P

SIM_BY_NAME = {p.name: p for p in SIM_PARAMETERS}


def defaults(table=SIM_PARAMETERS) -> dict:
    """All parameters of ``table`` at their defaults, as a flat ``{name: value}`` dict."""
    return {p.name: p.coerce(p.default) for p in table}


def validate(values: dict, by_name=None) -> dict:
    """Check a flat dict of overrides; return the full dict or raise ``ValueError``.

    ``by_name``: the table to check against (default: the simulator's).
    """
    by_name = SIM_BY_NAME if by_name is None else by_name
    merged = defaults(by_name.values())
    for name, value in values.items():
        if name not in by_name:
            raise ValueError(f"unknown parameter '{name}'")
        param = by_name[name]
        reason = param.check(value)
        if reason is not None:
            raise ValueError(reason)
        merged[name] = param.coerce(value)
    return merged


def _typed(param):
    """The Python type and frozen default of a parameter's field in ``SimConfig``."""
    value = param.coerce(param.default)
    return (tuple, tuple(value)) if isinstance(value, list) else (type(value), value)


def _make_config_classes():
    """``SimConfig`` and its groups from the table: one frozen dataclass per name prefix."""
    groups, top = {}, []
    for param in SIM_PARAMETERS:
        group, _, name = param.name.rpartition('.')
        kind, default = _typed(param)
        (groups.setdefault(group, []) if group else top).append(
            (name, kind, field(default=default)))
    classes = {group: make_dataclass(f'{group.title()}Config', entries, frozen=True)
               for group, entries in groups.items()}
    entries = top + [(group, cls, field(default_factory=cls)) for group, cls in classes.items()]
    return make_dataclass('SimConfig', entries, frozen=True, namespace={
        '__doc__': 'The simulator\'s parameters, typed and immutable (see the module).',
        'from_flat': classmethod(_from_flat), 'flat': _flat, 'replace': _replace})


def _from_flat(cls, values=None):
    """A config from a flat dict of overrides (validated; ``ValueError`` says what is wrong)."""
    flat = validate(values or {})
    groups = {}
    top = {}
    for name, value in flat.items():
        group, _, key = name.rpartition('.')
        value = tuple(value) if isinstance(value, list) else value
        (groups.setdefault(group, {}) if group else top)[key] = value
    kinds = {f.name: f.type for f in fields(cls)}
    return cls(**top, **{group: kinds[group](**values) for group, values in groups.items()})


def _flat(self):
    """The values as a flat ``{name: value}`` dict (arrays as lists, as the table coerces)."""
    out = {}
    for f in fields(self):
        value = getattr(self, f.name)
        if hasattr(value, '__dataclass_fields__'):
            for g in fields(value):
                item = getattr(value, g.name)
                out[f'{f.name}.{g.name}'] = list(item) if isinstance(item, tuple) else item
        else:
            out[f.name] = value
    return out


def _replace(self, changes):
    """A new config with ``changes`` (a flat dict) applied, validated."""
    return type(self).from_flat({**self.flat(), **changes})


SimConfig = _make_config_classes()
