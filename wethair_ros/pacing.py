"""Real-time pacing of the node's steps, and the counters of one diagnostics period. ROS-free.

``StepPacer`` turns the wall time since the last step into the next step's simulated time:
whole substeps of the nominal length ``1 / (rate_hz x substeps)``, as many as the real time
owed. DFTL's velocity carries a correction term that fits one substep length, and a length
that changed from step to step kept soaked hair moving. The remainder (under half a substep)
is owed to the next step; past ``max_step``, or past the substeps that fit in one period at
the measured cost, the step is ``behind``: the simulation falls behind the wall clock instead
of spiralling, and the node carries the hair with the head over the time it skips.

``RateWindow`` adds up one diagnostics period's steps and says whether they held the rate.
Both take the clock's readings as arguments: the tests drive them with a fake one.
"""

from dataclasses import dataclass
import math

COST_SMOOTHING = 0.3      # weight of the newest step in the averaged substep cost
RATE_TOLERANCE = 0.05     # fewer steps per second than (1 - this) * rate_hz is "not holding it"


@dataclass(frozen=True)
class StepPlan:
    """What the next step simulates: ``dt`` seconds in ``substeps``; ``behind`` the wall clock."""

    dt: float
    substeps: int
    behind: bool


class StepPacer:
    """The real time owed to the simulation, and what a substep costs on this machine."""

    def __init__(self, now):
        self.last_tick = now
        self.owed = 0.0                 # real time (s) not simulated yet, < 1 substep
        self.substep_seconds = None     # measured wall time of a substep (averaged)

    def plan(self, now, rate_hz, substeps_per_period, max_step):
        """The step to take at ``now`` (monotonic seconds) for these parameters."""
        wall, self.last_tick = now - self.last_tick, now
        nominal = 1.0 / (rate_hz * substeps_per_period)
        self.owed += max(wall, 0.0)
        substeps = max(1, round(self.owed / nominal))
        cap = min(max(1, math.floor(max_step / nominal + 1e-9)),
                  self.affordable_substeps(rate_hz))
        behind = substeps > cap
        if behind:
            substeps, self.owed = cap, cap * nominal
        self.owed -= substeps * nominal
        return StepPlan(substeps * nominal, substeps, behind)

    def affordable_substeps(self, rate_hz):
        """Substeps a step may take: as many as fit in one period at the measured cost.

        A machine that cannot simulate the real time owed would otherwise spend ``max_step``
        on every step and publish a few times a second; the time it cannot afford is carried
        rigidly with the head either way, so short steps lose no simulated time, and keep the
        messages coming (at least one substep a step). No bound before the cost is measured.
        """
        if self.substep_seconds is None:
            return math.inf
        return max(1, math.floor(1.0 / (rate_hz * self.substep_seconds)))

    def measured(self, seconds, substeps):
        """A step (simulation and publishing) took ``seconds`` of wall time in ``substeps``."""
        cost = seconds / substeps
        previous = self.substep_seconds
        self.substep_seconds = cost if previous is None else previous + COST_SMOOTHING * (
            cost - previous)


class RateWindow:
    """The steps of one diagnostics period, from ``t0`` (monotonic seconds)."""

    def __init__(self, t0):
        self.t0 = t0
        self.steps = 0
        self.step_ms = 0.0          # the simulator's, summed
        self.publish_ms = 0.0       # building and publishing the messages, summed
        self.simulated = 0.0        # seconds of simulated time
        self.substeps = 0

    def add_step(self, step_ms, simulated, substeps):
        """A step of the simulator."""
        self.steps += 1
        self.step_ms += step_ms
        self.simulated += simulated
        self.substeps += substeps

    def add_publish(self, ms):
        """The time the messages of a step took."""
        self.publish_ms += ms

    def summary(self, now):
        """The period's rates and means up to ``now``."""
        elapsed = max(now - self.t0, 1e-9)
        per_step = 1.0 / self.steps if self.steps else 0.0
        return {'elapsed_s': elapsed, 'steps_per_second': self.steps / elapsed,
                'step_ms': self.step_ms * per_step,
                'publish_ms': self.publish_ms * per_step,
                'sim_time_ratio': self.simulated / elapsed,
                'substeps_per_step': self.substeps * per_step}


def below_rate(summary, rate_hz):
    """A step longer than the period, or too few steps: the machine cannot hold ``rate_hz``."""
    return (summary['step_ms'] > 1e3 / rate_hz
            or summary['steps_per_second'] < (1.0 - RATE_TOLERANCE) * rate_hz)
