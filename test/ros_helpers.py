"""Run the node under test in its own process and talk to it over DDS from this one."""

import pathlib
import signal
import subprocess
import sys
import tempfile
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor

from wethair_ros.tools.processes import child_env, stop_process

REPO = pathlib.Path(__file__).resolve().parent.parent


def ros_args(params):
    """``-p name:=value`` arguments for a dict of parameters."""
    args = []
    for name, value in params.items():
        if isinstance(value, bool):
            value = 'true' if value else 'false'
        args += ['-p', f'{name}:={value}']
    return args


class NodeProcess:
    """``python -m wethair_ros.node`` with parameters, namespace and a log file."""

    def __init__(self, domain_id, params=None, namespace=None, module='wethair_ros.node',
                 extra_args=()):
        self.log = tempfile.NamedTemporaryFile('w+', prefix='wethair_node_', suffix='.log',
                                               delete=False)
        cmd = [sys.executable, '-m', module, '--ros-args', *ros_args(params or {}),
               *extra_args]
        if namespace:
            cmd += ['-r', f'__ns:={namespace}']
        self.proc = subprocess.Popen(cmd, env=child_env(domain_id), stdout=self.log,
                                     stderr=subprocess.STDOUT, cwd=str(REPO))

    def output(self):
        """Everything the process printed so far."""
        return pathlib.Path(self.log.name).read_text()

    def wait_ready(self, timeout=120.0):
        """Wait until the node announces it is simulating (kernels compiled)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if 'simulating' in self.output():
                return
            if self.proc.poll() is not None:
                raise RuntimeError(f'node exited with {self.proc.returncode}:\n{self.output()}')
            time.sleep(0.1)
        raise TimeoutError(f'node not ready after {timeout} s:\n{self.output()}')

    def stop(self, sig=signal.SIGINT, timeout=30.0):
        """Send ``sig`` and return the exit code."""
        code = stop_process(self.proc, timeout, sig)
        if code is None:
            raise subprocess.TimeoutExpired(self.proc.args, timeout)
        return code


class Probe:
    """A test-side rclpy node with its own context, spun on demand."""

    def __init__(self, domain_id, name='probe'):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate, timeout=20.0):
        """Spin until ``predicate()`` is true; return whether it became true."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return predicate()

    def spin_for(self, seconds):
        """Spin for ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def call(self, client, request, timeout=20.0):
        """Call a service and wait for the response."""
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f'service {client.srv_name} not available')
        future = client.call_async(request)
        self.spin_until(future.done, timeout)
        return future.result()

    def close(self):
        """Destroy the node and shut the context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
