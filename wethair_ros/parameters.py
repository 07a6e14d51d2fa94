"""Every parameter of the node, declared once: the simulator's and the node's own.

This table is the single source for the ROS parameter declarations (``node.py``),
``config/wethair.yaml`` and the README's parameter table (a test keeps them in agreement). The
simulator's part is ``wethair_ros.sim.config.SIM_PARAMETERS`` (the node maps those values onto
a ``SimConfig``); the node adds its loop, outputs and Rerun recording. It imports no ROS.
"""

from .sim.config import Param, SIM_BY_NAME, SIM_PARAMETERS
from .sim.config import defaults as _defaults, validate as _validate

P = Param
NODE_LOOP = (
    # --- node loop -------------------------------------------------------------------------
    P('rate_hz', 60.0, 'simulation steps per second (wall clock)', (1.0, 1000.0), unit='Hz'),
    P('max_step', 0.1, 'simulated time per step at most: beyond it (a machine that cannot hold '
      'rate_hz) the hair is carried with the head and the simulation falls behind the wall '
      'clock', (0.001, 10.0), unit='s'),
    P('frame_id', 'world', 'frame of every published message and of the head pose'),
)
NODE_OUTPUTS = (
    # --- published messages and head poses --------------------------------------------------
    P('points.decimation', 1, 'publish hair/points every n-th step (0 = never)', (0, 1000)),
    P('markers.decimation', 2, 'publish hair/markers every n-th step (0 = never)', (0, 1000)),
    P('markers.max_strands', 1000, 'strands drawn in hair/markers (evenly picked)', (0, 100000)),
    P('diagnostics.period', 1.0, 'seconds between /diagnostics messages', (0.1, 60.0), unit='s'),
    P('pose.teleport_distance', 0.5,
      'a head jump larger than this resets the strands at the new pose', (0.0, 100.0), unit='m'),
    P('pose.max_future', 1.0,
      'poses stamped further than this in the future are rejected', (0.0, 3600.0), unit='s'),
    P('pose.check_frame', True,
      'reject poses whose header.frame_id is set and differs from frame_id'),
    # --- render markers --------------------------------------------------------------------
    P('render.markers_decimation', 0, 'publish hair/render_markers every n-th step (0 = never)',
      (0, 1000)),
    P('render.markers_max_strands', 2000, 'render strands drawn in hair/render_markers (evenly '
      'picked)', (0, 1000000)),
    # --- rerun -----------------------------------------------------------------------------
    P('rerun.mode', 'file', 'file, spawn, connect, serve or none',
      choices=('file', 'spawn', 'connect', 'serve', 'none'), read_only=True),
    P('rerun.path', 'wethair.rrd', "recording file for rerun.mode 'file'", read_only=True),
    P('rerun.url', 'rerun+http://127.0.0.1:9876/proxy', "viewer for rerun.mode 'connect'",
      read_only=True),
    P('rerun.bind', '127.0.0.1', "address for rerun.mode 'serve'", read_only=True),
    P('rerun.decimation', 12, 'log every n-th step (12: 5 frames per second at 60 Hz)', (1, 1000)),
    P('rerun.max_strands', 200, 'strands logged per frame (evenly picked)', (0, 100000)),
    P('rerun.max_render_strands', 1000, 'render strands logged per frame, of the logged '
      "strands' (evenly picked)", (0, 1000000)),
)
del P

PARAMETERS = NODE_LOOP + SIM_PARAMETERS + NODE_OUTPUTS
BY_NAME = {p.name: p for p in PARAMETERS}
assert len(BY_NAME) == len(PARAMETERS), 'a parameter declared twice'


def defaults() -> dict:
    """All parameters at their defaults, as a flat ``{name: value}`` dict."""
    return _defaults(PARAMETERS)


def validate(values: dict) -> dict:
    """Check a flat dict of overrides; return the full dict or raise ``ValueError``."""
    return _validate(values, BY_NAME)


def simulator_values(values: dict) -> dict:
    """The simulator's parameters among a flat dict of the node's (for ``SimConfig``)."""
    return {name: value for name, value in values.items() if name in SIM_BY_NAME}
