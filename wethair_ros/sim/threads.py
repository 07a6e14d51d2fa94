"""``threads: auto``: the kernels' thread count chosen by measuring the steps themselves.

A step runs about 25 parallel regions (OpenMP, passive wait). On cores shared with other
processes a region whose second thread the OS descheduled waits for it, so all threads can be
much slower than one beside a busy process (docs/design.md), while on an idle machine all
threads are faster. No fixed count is right for both, and the load of a robot changes while
it runs: ``ThreadTuner`` tries the counts on the steps themselves, keeps the fastest and
looks again now and then. The kernels' sums are the same to the bit on any
count, so changing it between steps changes no physics, only the speed.

The owner (the node) asks ``threads_for_next_step()`` before each step, runs the step on that
many threads and gives its wall time to ``record``. Imports no ROS.
"""

import collections
import math
import statistics
import time

BLOCK_STEPS = 6          # steps of one count in a row: a block (its median is one measurement)
ROUNDS = 3               # rounds of blocks, every count once a round, in the first exploration
RECHECK_ROUNDS = 2       # rounds of a re-check (2 x 2 blocks on 2 cores: 24 steps)
MARGIN = 0.05            # a count within this of the fastest ties with it
RECHECK_PERIOD_S = 15.0  # seconds of holding a count before it is checked again
DRIFT = 0.25             # the held count's cost changing by more than this: the load changed
DRIFT_HOLDOFF_S = 2.0    # seconds held at least before a drift re-checks (doubles if it recurs)
PROBE_STEPS = 3          # steps of each other count that a re-check tries first
PROBE_SLOWER = 0.25      # ... and stops there when all of them were slower by more than this
WARM_UP_STEPS = 3        # first steps not measured (memory touched, kernels loaded: slower)
EVERY_COUNT_UP_TO = 4    # up to this many threads every count is a candidate, beyond: powers of 2


def candidate_counts(max_threads):
    """The thread counts worth trying: every one up to 4, else 1, 2, 4, ... and the maximum.

    One and all are the two ends that matter on a shared machine; in between, on many cores,
    a doubling is the smallest step whose cost differs by more than the noise.
    """
    if max_threads <= EVERY_COUNT_UP_TO:
        return list(range(1, max_threads + 1))
    counts, n = [], 1
    while n < max_threads:
        counts.append(n)
        n *= 2
    return counts + [max_threads]


def block_order(counts, rounds, first):
    """The count of each block: every count once a round, each round the last one reversed.

    Reversed rounds (A B, B A, A B, ...) put every count as often early as late, so a machine
    that slowly gets faster or slower favours none of them. ``first`` opens the order, so a
    re-check starts on the count already running (and, in an even number of rounds, ends on
    it: two changes of count in a re-check on 2 cores).
    """
    order = [first] + [n for n in counts if n != first]
    blocks = []
    for r in range(rounds):
        blocks.extend(order if r % 2 == 0 else order[::-1])
    return blocks


def prefer_fewer(costs, margin):
    """The fewest threads whose cost is within ``margin`` of the lowest of ``costs``.

    Fewer threads leave cores to the rest of the robot, and a difference inside the margin is
    as likely noise as speed.
    """
    best = min(costs.values())
    return min(n for n, cost in costs.items() if cost <= best * (1.0 + margin))


class ThreadTuner:
    """Chooses the thread count of the next step from the measured cost of the steps taken.

    It explores (blocks of ``block_steps`` steps of each candidate count, interleaved over a
    few rounds), takes each count's median of block medians per substep, and holds the
    fastest, the fewest within ``margin``. It checks again every ``recheck_period`` seconds of
    ``clock`` and at once (after a hold-off) when the held count's cost drifts by more than
    ``drift``: the machine's load changed. A re-check switches only to a count faster by more
    than ``margin``, so equal costs never make it flip back and forth.

    ``chosen`` is None until the first exploration ends; through a re-check it stays the count
    held (``exploring`` says one runs). The drift is measured against the held count's first
    block after each decision (steady running, not the interleaved blocks), and a drift
    re-check that recurs waits twice as long each time, up to the period (back to the short
    wait after a period without one), so a load that keeps changing is looked at less and
    less often, down to once a period.
    """

    def __init__(self, max_threads, clock=time.monotonic, *, block_steps=BLOCK_STEPS,
                 rounds=ROUNDS, recheck_rounds=RECHECK_ROUNDS, margin=MARGIN,
                 recheck_period=RECHECK_PERIOD_S, drift=DRIFT, drift_holdoff=DRIFT_HOLDOFF_S,
                 warm_up_steps=WARM_UP_STEPS):
        """``max_threads``: the most the kernels may use (the simulator's ``threads`` at all)."""
        if int(max_threads) < 1:
            raise ValueError(f'max_threads must be at least 1, got {max_threads!r}')
        if block_steps < 3 or rounds < 1 or recheck_rounds < 1:
            raise ValueError('block_steps must be at least 3 (a median that outvotes one odd '
                             'step), rounds and recheck_rounds at least 1')
        self.max_threads = int(max_threads)
        self.counts = candidate_counts(self.max_threads)
        self._clock = clock
        self.block_steps, self.rounds, self.recheck_rounds = block_steps, rounds, recheck_rounds
        self.margin, self.recheck_period, self.drift = margin, recheck_period, drift
        self._base_holdoff = self._holdoff = drift_holdoff
        self._warm_up = warm_up_steps
        self.chosen = self.max_threads if self.max_threads == 1 else None
        self.costs = {}            # count -> seconds per substep, of the last exploration
        self.explorations = 0      # explorations finished (the first one and every re-check)
        self.switches = 0          # re-checks that changed the count
        self.last_reason = 'start' if self.max_threads > 1 else 'single'
        self._blocks = collections.deque()   # counts of the blocks still to run
        self._block = []                     # this block's costs so far
        self._medians = {}                   # count -> block medians of this exploration
        self._held = collections.deque(maxlen=block_steps)   # last costs of the held count
        self._reference = None               # the held count's cost when it was chosen
        self._held_since = None              # clock when the count was chosen
        self._probing = False                # a re-check's short first blocks are running
        self._probe_medians = {}
        self._probe_level = None             # the held count's cost when the probe began
        if self.max_threads > 1:
            self._explore(self.rounds, first=self.max_threads, reason='start')

    # --- the owner's calls --------------------------------------------------------------------
    def threads_for_next_step(self) -> int:
        """How many threads the next step runs on: the block's count, or the one held."""
        if self._warm_up > 0 and self.chosen is None:
            return self.max_threads          # the simulator's own start: all threads
        return self._blocks[0] if self._blocks else self.chosen

    def record(self, threads, seconds, substeps):
        """A step was taken on ``threads`` threads in ``seconds`` of wall time, ``substeps``.

        Costs are compared per substep: the node takes more substeps when it falls behind,
        and a longer step is not a slower thread count. A step of a count other than the one
        asked for, or an unusable time, is not measured.
        """
        if self.max_threads == 1:
            return
        if not (seconds > 0.0 and math.isfinite(seconds) and substeps >= 1):
            return
        if self._warm_up > 0 and self.chosen is None:
            self._warm_up -= 1
            return
        now, cost = self._clock(), seconds / substeps
        if self._blocks:
            self._record_exploring(threads, cost, now)
        else:
            self._record_held(threads, cost, now)

    # --- what it reports ----------------------------------------------------------------------
    @property
    def exploring(self) -> bool:
        """True while blocks of other counts are being measured (the first time or a re-check)."""
        return bool(self._blocks)

    def describe(self) -> str:
        """A line for logs, e.g. 'auto: 1 of 2 threads (1: 9.8 ms, 2: 14.1 ms per substep)'."""
        if self.max_threads == 1:
            return 'auto: 1 thread (the only one)'
        if self.chosen is None:
            tried = ', '.join(str(n) for n in self.counts)
            return f'auto: trying {tried} of {self.max_threads} threads'
        costs = ', '.join(f'{n}: {1e3 * cost:.1f} ms' for n, cost in sorted(self.costs.items()))
        checking = f'; checking again ({self.last_reason})' if self.exploring else ''
        return f'auto: {self.chosen} of {self.max_threads} threads ({costs} per substep{checking})'

    @property
    def diagnostics(self) -> dict:
        """Flat key/value pairs for /diagnostics: the state, the count held and what it saw.

        ``threads.auto`` is exploring (no count yet), checking (a re-check), holding or single
        (one thread only); ``threads.chosen`` 0 until a count is chosen; the costs are the last
        exploration's, in ms per substep.
        """
        if self.max_threads == 1:
            state = 'single'
        elif self.chosen is None:
            state = 'exploring'
        else:
            state = 'checking' if self.exploring else 'holding'
        values = {'threads.auto': state, 'threads.chosen': self.chosen or 0,
                  'threads.explorations': self.explorations, 'threads.switches': self.switches,
                  'threads.last_check': self.last_reason}
        values.update({f'threads.ms_per_substep.{n}': 1e3 * cost
                       for n, cost in sorted(self.costs.items())})
        return values

    # --- exploring ----------------------------------------------------------------------------
    def _explore(self, rounds, first, reason):
        """Queue blocks of every candidate count; the decision comes after the last one."""
        self._blocks.extend(block_order(self.counts, rounds, first))
        self._medians = {n: [] for n in self.counts}
        self._block = []
        self.last_reason = reason

    def _record_exploring(self, threads, cost, now):
        """One step of a block; a full block adds its median to its count's measurements.

        The first step after a change of count is measured like the others: it costs what the
        block's others do (docs/design.md), and the block's median outvotes it anyway.
        """
        if threads != self._blocks[0]:
            return
        self._block.append(cost)
        if len(self._block) < (PROBE_STEPS if self._probing else self.block_steps):
            return
        median = statistics.median(self._block)
        (self._probe_medians if self._probing else self._medians)[threads] = (
            median if self._probing else self._medians[threads] + [median])
        self._block = []
        self._blocks.popleft()
        if not self._blocks:
            if self._probing:
                self._end_probe(now)
            else:
                self._decide(now)

    def _probe(self, reason):
        """A re-check's first look: a short block of every other count.

        Beside a busy process the other count may cost several times the held one, and every
        step of a full re-check on it is lost: a probe that finds every other count slower by
        more than ``PROBE_SLOWER`` ends the re-check there.
        """
        self._probing = True
        self._probe_medians = {}
        self._probe_level = (statistics.median(self._held) if self._held
                             else self.costs.get(self.chosen))
        self._blocks.extend(n for n in self.counts if n != self.chosen)
        self._block = []
        self.last_reason = reason

    def _end_probe(self, now):
        """A full re-check if another count came close to the held one; else hold on."""
        self._probing = False
        level = self._probe_level
        if level is None or any(cost < level * (1.0 + PROBE_SLOWER)
                                for cost in self._probe_medians.values()):
            self._explore(self.recheck_rounds, first=self.chosen, reason=self.last_reason)
            return
        self.costs.update(self._probe_medians)
        self.explorations += 1
        self._hold(now)

    def _decide(self, now):
        """Each count's median of its block medians; hold the best, switching only for a margin.

        The first time: the fastest, the fewest threads within the margin. A re-check keeps
        the count held unless another is faster than it by more than the margin (then the
        fewest within the margin of the fastest such one): equal costs never switch.
        """
        costs = {n: statistics.median(m) for n, m in self._medians.items()}
        self.costs.update(costs)
        held = self.chosen
        if held is not None:
            costs = {n: cost for n, cost in costs.items()
                     if n == held or cost * (1.0 + self.margin) < costs[held]}
        choice = prefer_fewer(costs, self.margin)
        if held is not None and choice != held:
            self.switches += 1
        self.chosen = choice
        self.explorations += 1
        self._hold(now)

    # --- holding ------------------------------------------------------------------------------
    def _hold(self, now):
        """Start holding ``chosen``: its reference cost is that of its first block held."""
        self._held.clear()
        self._reference = None
        self._held_since = now

    def _record_held(self, threads, cost, now):
        """One step of the held count: re-check when the period is over or the cost drifted."""
        if threads == self.chosen:
            self._held.append(cost)
        if len(self._held) == self._held.maxlen:
            level = statistics.median(self._held)
            if self._reference is None:
                self._reference = level
            elif self._drifted(level) and now - self._held_since >= self._holdoff:
                # A load that keeps changing is looked at less and less often, down to once
                # a period: each re-check runs blocks of counts that may be slower.
                self._holdoff = min(2.0 * self._holdoff, self.recheck_period)
                self._probe('drift')
                return
        if now - self._held_since >= self.recheck_period:
            self._holdoff = self._base_holdoff
            self._probe('period')

    def _drifted(self, level):
        """True when the held count's cost moved by more than ``drift`` (either way)."""
        ratio = level / self._reference
        return ratio > 1.0 + self.drift or ratio < 1.0 / (1.0 + self.drift)
