"""The ``main`` both executables share, in the shape of ros2/demos' talker.

``rclpy.init``, the node, ``rclpy.spin``; then ``destroy_node`` and ``rclpy.try_shutdown``
however the spin ended. SIGINT and SIGTERM are rclpy's: its handlers shut the context down, so
``rclpy.spin`` returns. Before ``rclpy.init`` nothing is open, and a signal ends the process
at once (exit 0).
"""

import functools
import os
import signal

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import NotInitializedException
from rclpy.executors import ExternalShutdownException
import rclpy.logging
from rclpy.signals import get_current_signal_handlers_options, SignalHandlerOptions

# rclpy's handler wakes the executor before it shuts the context down; an executor that looks in
# between sleeps on, and an idle node (use_sim_time, no /clock) would never wake up again.
WAKE_PERIOD_S = 0.25


def _on_signal(logger, signum, frame):
    """SIGINT or SIGTERM, as Python sees it.

    Once rclpy's handlers are installed they shut the context down and chain to this one, which
    then only says so: nothing is raised, so no KeyboardInterrupt lands halfway through the
    start-up or through closing a recording. Before that, nothing is open yet: exit 0 at once
    (an exception would be dropped inside numba's compiler, which runs ctypes callbacks).
    """
    name = signal.Signals(signum).name
    if get_current_signal_handlers_options() != SignalHandlerOptions.NO:
        logger.info(f'stopping: {name}')
        return
    logger.info(f'stopping during start-up: {name}')
    os._exit(0)


def main_logger(node_name):
    """The logger of ``main``: not the node's, whose /rosout publisher dies with the context."""
    return rclpy.logging.get_logger(f'{node_name}.main')


def exit_on_signal(node_name):
    """From now on SIGINT and SIGTERM end the process with 0, until ``rclpy.init``."""
    handler = functools.partial(_on_signal, main_logger(node_name))
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, handler)


def spin(node, executor):
    """``executor`` runs ``node``'s callbacks until its context shuts down.

    ``spin_once`` in a loop, as ``rclpy.spin`` does, but with a timeout: rclpy's
    EventsExecutor (7.1) fires no steady-clock timer under its own ``spin()`` and does not
    return from it on a signal, while ``spin_once`` does both.
    """
    executor.add_node(node)
    try:
        while node.context.ok():
            executor.spin_once(timeout_sec=WAKE_PERIOD_S)
    finally:
        executor.remove_node(node)
        executor.shutdown()


def run_node(make_node, make_executor, node_name, args=None, config_errors=()):
    """Spin ``make_node()`` with ``make_executor()`` until a signal; return the exit status.

    0 however it stops (a signal at any moment, or the node shutting its context down); 1 when
    the node stopped on an error it logged (``node.step_failed``); 2 with one FATAL line when
    ``make_node`` raises one of ``config_errors``.
    """
    exit_on_signal(node_name)
    rclpy.init(args=args)
    node = None
    status = 0
    try:
        node = make_node()
        node.create_timer(WAKE_PERIOD_S, lambda: None,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        spin(node, make_executor())
    except ExternalShutdownException:
        pass        # a signal (raised by a SingleThreadedExecutor; a MultiThreaded one returns)
    except config_errors as e:
        main_logger(node_name).fatal(f'cannot start: {e}')
        status = 2
    except (RuntimeError, NotInitializedException):
        # A signal while the node was being built, or while the executor built its wait set
        # (ros2/rclpy#398): rclpy refuses the rest on the shut-down context. Still a stop.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
            if getattr(node, 'step_failed', False):
                status = 1      # the node stopped itself on an error it logged
        rclpy.try_shutdown()
    return status
