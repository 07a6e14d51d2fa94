"""Child processes of the demo, the benchmark, the soak and the tests: stop them as Ctrl-C does."""

import signal
import subprocess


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
