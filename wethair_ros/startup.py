"""What the node does before it opens anything, and the executor it spins. ROS, no node.

``configured_values`` reads the parameters a start will have, ``warm_up`` compiles (or loads)
the kernels of that configuration, ``make_executor`` is the executor ``main`` spins.
"""

import time

from builtin_interfaces.msg import Time as TimeMsg
import rclpy
import rclpy.logging
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from wethair_ros import parameters
from wethair_ros.messages import build_marker_array_serialized, build_point_cloud
from wethair_ros.sim import simulator, warm

NODE_NAME = 'wethair'


def configured_values(args=None):
    """The simulator's parameters as the node will read them, before it starts.

    From a throwaway context and node of the same name and arguments (parameter files,
    ``-p``, remaps, wildcards: rcl's own parsing), with rclpy's signal handlers left alone.
    Only what the command line sets; the rest are the table's defaults.
    """
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions
    context = Context()
    rclpy.init(args=args, context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        probe = Node(NODE_NAME, context=context, enable_rosout=False,
                     start_parameter_services=False)
        overrides = {name: p.value for name, p in probe._parameter_overrides.items()}
        probe.destroy_node()
    finally:
        context.try_shutdown()
    values = {}
    for name, value in overrides.items():
        param = parameters.BY_NAME.get(name)
        if param is not None and param.check(value) is None:
            values[name] = param.coerce(value)      # the node itself refuses a bad one
    return parameters.simulator_values(values)


def warm_up(values=None):
    """Compile (or load from numba's cache) the kernels the node runs, before it opens anything.

    The configured path's only (``sim/warm.py``; another compiles when a parameter switches
    to it), on two processes: seconds from the cache, longer on a cold one (the first start
    after an install), which the log announces. Then the messages' builders.
    """
    log = rclpy.logging.get_logger(NODE_NAME)
    path = warm.path_of(values)
    what = (f"interactions '{path['interactions']}'"
            + (' with packing' if path['collision.packing'] else ''))
    if warm.cache_is_warm(values):
        log.info(f'loading the numba kernels of {what} from the cache ...')
    else:
        log.info(f'compiling the numba kernels of {what}: the first start after an install, '
                 f'about {warm.cold_estimate_s():.0f} s on this machine (then cached) ...')
    t0 = time.monotonic()
    tiny = warm.warm_up_in_parallel(values)
    build_point_cloud(tiny.output, TimeMsg(), NODE_NAME)
    build_marker_array_serialized(tiny.output, TimeMsg(), NODE_NAME, max_strands=1)
    # Render strands are float32: the marker kernels of that type are others.
    build_marker_array_serialized(tiny.render_output, TimeMsg(), NODE_NAME, max_strands=1)
    log.info(f'kernels ready in {time.monotonic() - t0:.1f} s '
             f'(numba: {simulator.kernel_runtime()})')


def make_executor(context=None):
    """The node's executor: rclpy's EventsExecutor, else its SingleThreadedExecutor.

    The EventsExecutor waits and dispatches in C++ and takes the GIL only for the callbacks
    themselves: under a 1 kHz pose stream the Python executor's own work per message (its wait
    set, rebuilt in Python for every message) held the GIL the step needs between its kernels
    and took most of a core (docs/design.md). Experimental in Jazzy's rclpy (7.1); where it is
    missing, the Python executor.
    """
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)
