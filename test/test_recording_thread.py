"""The recording's own thread: every due frame is written, as it was when the step handed it."""

import threading
import time

import numpy as np

from wethair_ros.recording_thread import copied, RecordingThread
from wethair_ros.sim.output import HairOutput


class SlowLogger:
    """A RerunLogger's side the thread uses: decimation, a slow write, close."""

    active = True

    def __init__(self, decimation, write_s=0.0):
        self.decimation, self.write_s = decimation, write_s
        self.calls, self.written, self.closed = 0, [], False
        self.writers = set()

    def frame_due(self):
        self.calls += 1
        return (self.calls - 1) % self.decimation == 0

    def write_frame(self, step, sim_time, ros_time_ns, position, quaternion, output, stats,
                    render):
        self.writers.add(threading.current_thread().name)
        time.sleep(self.write_s)
        self.written.append((step, output.positions.copy(), stats['step_ms']))

    def close(self):
        self.closed = True


def output(value):
    n = 4
    return HairOutput(positions=np.full((n, 3), float(value)), velocity=np.zeros((n, 3)),
                      saturation=np.zeros(n), density=np.zeros(n),
                      strand=np.zeros(n, dtype=np.uint32), refined=np.zeros(n, dtype=np.uint8),
                      curve_index=np.arange(n, dtype=np.int32),
                      curve_offset=np.zeros(1, dtype=np.int32),
                      curve_count=np.full(1, n, dtype=np.int32))


def test_every_due_frame_is_written_off_the_step_thread_as_it_was_handed_over():
    logger = SlowLogger(decimation=3, write_s=0.01)
    recording = RecordingThread(logger)
    out = output(0.0)
    for step in range(30):
        out.positions[:] = step            # the simulator overwrites its views every step
        recording.log_frame(step, step / 60, None, np.zeros(3), [0, 0, 0, 1], out,
                            {'step_ms': float(step), 'stage_ms': {}}, None)
    recording.close()
    assert [w[0] for w in logger.written] == list(range(0, 30, 3))
    for step, positions, step_ms in logger.written:
        assert np.all(positions == step) and step_ms == step
    assert logger.writers == {'wethair_recording'}
    assert logger.closed
    assert recording.waited_s > 0.0        # 10 ms writes, steps back to back: it waited


def test_a_step_does_not_wait_for_a_frame_that_is_being_written():
    logger = SlowLogger(decimation=1, write_s=0.2)
    recording = RecordingThread(logger)
    t0 = time.perf_counter()
    recording.log_frame(0, 0.0, None, np.zeros(3), [0, 0, 0, 1], output(1.0),
                        {'step_ms': 0.0}, None)
    assert time.perf_counter() - t0 < 0.1
    assert recording.flush(5.0) and len(logger.written) == 1
    recording.close()


def test_a_copy_owns_its_arrays():
    out = output(2.0)
    dup = copied(out)
    out.positions[:] = 7.0
    assert np.all(dup.positions == 2.0) and dup.positions is not out.positions
    assert copied(None) is None
