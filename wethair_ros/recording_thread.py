"""The Rerun recording written on a thread of its own, so that the step does not wait for it.

A frame costs milliseconds of Python in the Rerun SDK (its arrays turned into Arrow batches),
every ``rerun.decimation``-th step: on the step's thread that made every such step late. Here
the step hands over a copy of the frame (the simulator's outputs are views valid until the
next step) and goes on; the thread logs it while the next step's kernels run without the GIL.
One frame at a time: a frame due while the last one is still being logged waits for it, so a
recording keeps every frame it was given (the wait is counted in ``waited_s``). ROS-free.
"""

import copy
import dataclasses
import threading
import time

import numpy as np


def copied(output):
    """A copy of a ``HairOutput`` or ``RenderOutput`` (dataclasses of arrays), or None."""
    if output is None:
        return None
    return dataclasses.replace(output, **{f.name: np.array(getattr(output, f.name))
                                          for f in dataclasses.fields(output)})


class RecordingThread:
    """``RerunLogger.log_frame`` from the step's thread, written by a thread of this class."""

    def __init__(self, logger):
        self.logger = logger
        self.waited_s = 0.0            # the step's time spent waiting for the last frame
        self._frame = None
        self._ready = threading.Condition()
        self._busy = False
        self._closing = False
        self._thread = None
        if logger.active:
            self._thread = threading.Thread(target=self._run, name='wethair_recording',
                                            daemon=True)
            self._thread.start()

    def log_frame(self, step, sim_time, ros_time_ns, head_position, head_quaternion, output,
                  stats=None, render=None):
        """Count the step; on a due one hand a copy of the frame to the thread. True if due."""
        if self._thread is None or not self.logger.frame_due():
            return False
        frame = (int(step), float(sim_time), ros_time_ns, np.array(head_position, dtype=float),
                 np.array(head_quaternion, dtype=float), copied(output),
                 copy.deepcopy(stats), copied(render))
        with self._ready:
            t0 = time.perf_counter()
            while self._busy and self._thread.is_alive():
                self._ready.wait(0.5)
            self.waited_s += time.perf_counter() - t0
            self._frame, self._busy = frame, True
            self._ready.notify_all()
        return True

    def _run(self):
        while True:
            with self._ready:
                while self._frame is None and not self._closing:
                    self._ready.wait()
                frame, self._frame = self._frame, None
            if frame is None:
                return              # closing, nothing left
            self.logger.write_frame(*frame)
            with self._ready:
                self._busy = False
                self._ready.notify_all()

    def flush(self, timeout_s=5.0):
        """Wait until the frame in hand is logged; False if it was not in ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        with self._ready:
            while self._busy and self._thread is not None and self._thread.is_alive():
                left = deadline - time.monotonic()
                if left <= 0.0:
                    return False
                self._ready.wait(left)
        return True

    def close(self, timeout_s=5.0):
        """Log the frame in hand, stop the thread, then close the recording."""
        if self._thread is not None:
            self.flush(timeout_s)
            with self._ready:
                self._closing = True
                self._ready.notify_all()
            self._thread.join(timeout_s)
        self.logger.close()
