"""What ``ros2 run wethair_ros wethair_node`` does, done by hand: colcon build the package into
a temporary workspace, find it through ament_index_python, run the installed executable with the
installed config, receive its messages, stop it with SIGINT and expect exit code 0."""

import os
import pathlib
import shutil
import signal
import subprocess
import sys
import time

import pytest
from sensor_msgs.msg import PointCloud2

from ros_helpers import Probe, REPO
from wethair_ros import parameters
from wethair_ros.tools.processes import child_env

pytestmark = pytest.mark.ros
DOMAIN = 72


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    ws = tmp_path_factory.mktemp('ws')
    src = ws / 'src' / 'wethair_ros'
    src.parent.mkdir()
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(
        '.venv', '.git', 'build', 'install', 'log', '*.rrd', '__pycache__', '*.egg-info'))
    colcon = pathlib.Path(sys.executable).parent / 'colcon'
    env = dict(os.environ, COLCON_LOG_PATH=str(ws / 'log'))
    result = subprocess.run([str(colcon), 'build', '--base-paths', 'src'], cwd=ws, env=env,
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    return ws


def package_paths(ws):
    """(prefix, share) of wethair_ros as ament_index_python finds it."""
    env = dict(os.environ)
    venv_prefix = str(pathlib.Path(sys.executable).parent.parent)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join([str(ws / 'install' / 'wethair_ros'),
                                                venv_prefix])
    code = ('from ament_index_python.packages import get_package_prefix, '
            'get_package_share_directory as share;'
            "print(get_package_prefix('wethair_ros')); print(share('wethair_ros'))")
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         check=True, cwd=str(ws)).stdout.split()
    return pathlib.Path(out[0]), pathlib.Path(out[1]), env


def test_colcon_build_is_an_ament_package(workspace):
    prefix, share, _ = package_paths(workspace)
    assert prefix == workspace / 'install' / 'wethair_ros'
    assert (share / 'package.xml').is_file()
    assert (share / 'config' / 'wethair.yaml').is_file()
    assert (share / 'config' / 'two_strands.yaml').is_file()
    for exe in ('wethair_node', 'wethair_pose_player'):
        assert os.access(prefix / 'lib' / 'wethair_ros' / exe, os.X_OK)


def test_installed_package_is_the_runtime_without_the_tools(workspace):
    site = next((workspace / 'install' / 'wethair_ros' / 'lib').glob('python3*/site-packages'))
    assert (site / 'wethair_ros' / 'node.py').is_file()
    assert (site / 'wethair_ros' / 'sim' / 'simulator.py').is_file()
    assert not (site / 'wethair_ros' / 'tools').exists()


def test_installed_node_runs_publishes_and_stops_cleanly(workspace, tmp_path):
    prefix, share, env = package_paths(workspace)
    env.update(child_env(DOMAIN))
    # What `source install/setup.bash` does for Python: the installed copy, not the checkout.
    site = next((workspace / 'install' / 'wethair_ros' / 'lib').glob('python3*/site-packages'))
    env['PYTHONPATH'] = str(site)
    exe = prefix / 'lib' / 'wethair_ros' / 'wethair_node'
    log = open(tmp_path / 'node.log', 'w+')
    proc = subprocess.Popen([str(exe), '--ros-args', '--params-file',
                             str(share / 'config' / 'wethair.yaml'),
                             '-p', f'rerun.path:={tmp_path / "run.rrd"}'],
                            env=env, stdout=log, stderr=subprocess.STDOUT, cwd=str(tmp_path))
    probe = Probe(DOMAIN)
    try:
        got = []
        probe.node.create_subscription(PointCloud2, '/hair/points', got.append, 1)
        # The install is a new path: numba's cache is cold and the node compiles every kernel
        # before it opens anything (on a 2-core AMD EPYC of family 23 under the test suite's
        # load, more than 180 s; about 50 s on a family 26).
        assert probe.spin_until(lambda: len(got) >= 3, timeout=600.0), \
            (tmp_path / 'node.log').read_text()
        defaults = parameters.defaults()   # the shipped wethair.yaml sets every default
        assert got[-1].width >= defaults['groom.strands'] * defaults['groom.particles_per_strand']
    finally:
        probe.close()
        time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        code = proc.wait(60)
    text = (tmp_path / 'node.log').read_text()
    assert code == 0, text
    assert 'steps' in text                 # the shutdown summary was printed
    assert str(site) in subprocess.run(
        [sys.executable, '-c', 'import wethair_ros; print(wethair_ros.__file__)'], env=env,
        capture_output=True, text=True, cwd=str(tmp_path)).stdout
    verify = subprocess.run([str(pathlib.Path(sys.executable).parent / 'rerun'), 'rrd',
                             'verify', str(tmp_path / 'run.rrd')], capture_output=True,
                            text=True)
    assert verify.returncode == 0, verify.stdout + verify.stderr
