"""Child processes of the demo, benchmark, soak and tests: environment, CPU, a Ctrl-C stop."""

import os
import pathlib
import signal
import subprocess
import tempfile

REPO = pathlib.Path(__file__).resolve().parents[2]    # so children import this checkout


def child_env(domain_id, log_dir=None, keep_user_domain=False):
    """Environment of a node or player process: DDS on this host only, unbuffered output.

    ``ROS_DOMAIN_ID`` becomes ``domain_id`` (with ``keep_user_domain`` only where the user has
    not set one, as the demo does), ROS logs go to ``log_dir`` (default: a new temporary
    directory unless ``ROS_LOG_DIR`` is set) and this checkout comes first on ``PYTHONPATH``.
    """
    env = dict(os.environ)
    if keep_user_domain:
        env.setdefault('ROS_DOMAIN_ID', str(domain_id))
        env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    else:
        env['ROS_DOMAIN_ID'] = str(domain_id)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    env['PYTHONPATH'] = str(REPO) + os.pathsep + env.get('PYTHONPATH', '')
    if log_dir is not None:
        env['ROS_LOG_DIR'] = str(log_dir)
    else:
        env.setdefault('ROS_LOG_DIR', tempfile.mkdtemp(prefix='wethair_log_'))
    return env


def stop_process(proc, timeout, sig=signal.SIGINT):
    """Send ``sig`` (unless ``proc`` has exited), wait ``timeout`` s, then kill.

    Returns the exit code, or None when the process had to be killed.
    """
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return None


def cpu_seconds(pid):
    """User + system CPU seconds of process ``pid`` so far (Linux ``/proc``); NaN elsewhere."""
    try:
        fields = pathlib.Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    except (OSError, IndexError, ValueError):
        return float('nan')
