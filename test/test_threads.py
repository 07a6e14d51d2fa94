"""``threads: auto``: the tuner's choices on a fake clock and fake step costs, the parameter.

No real code is timed: a ``FakeMachine`` says what a step costs on each thread count, and its
clock moves by the step's time (at least a 60 Hz period, as the node's steps do).
"""

import numba
import pytest

from wethair_ros.sim import threads as threads_module
from wethair_ros.sim.config import SIM_BY_NAME, SimConfig
from wethair_ros.sim.simulator import HairSimulator
from wethair_ros.sim.threads import (block_order, candidate_counts, prefer_fewer,
                                     RECHECK_PERIOD_S, ThreadTuner)

MS = 1e-3
PERIOD = 1.0 / 60.0


class FakeMachine:
    """Step costs per thread count (seconds per substep), changeable; its clock is the steps'."""

    def __init__(self, costs, substeps=None):
        self.costs = dict(costs)
        self.substeps = substeps or {}      # thread count -> substeps of its steps (default 1)
        self.now = 0.0
        self.used = []                      # thread count of every step
        self.spikes = {}                    # step index -> seconds of that step instead

    def clock(self):
        return self.now

    def run(self, tuner, steps):
        """``steps`` steps as the node takes them: ask, step, record."""
        for _ in range(steps):
            threads = tuner.threads_for_next_step()
            substeps = self.substeps.get(threads, 1)
            seconds = self.spikes.get(len(self.used), self.costs[threads] * substeps)
            self.now += max(seconds, PERIOD)
            tuner.record(threads, seconds, substeps)
            self.used.append(threads)

    def run_for(self, tuner, seconds):
        """Steps until ``seconds`` more of the fake clock have passed."""
        end = self.now + seconds
        while self.now < end:
            self.run(tuner, 1)


def tuned(costs, max_threads=2, substeps=None, **kwargs):
    """A machine and a tuner on its clock, after the first exploration."""
    machine = FakeMachine(costs, substeps)
    tuner = ThreadTuner(max_threads, clock=machine.clock, **kwargs)
    machine.run(tuner, 200)
    assert tuner.chosen is not None and not tuner.exploring
    return machine, tuner


# --- the first choice -------------------------------------------------------------------------
def test_one_thread_when_one_is_faster():
    machine, tuner = tuned({1: 9.8 * MS, 2: 14.1 * MS})
    assert tuner.chosen == 1 and tuner.threads_for_next_step() == 1
    assert tuner.costs == pytest.approx({1: 9.8 * MS, 2: 14.1 * MS})
    assert tuner.describe() == 'auto: 1 of 2 threads (1: 9.8 ms, 2: 14.1 ms per substep)'
    assert set(machine.used[:60]) == {1, 2}             # both were tried
    assert set(machine.used[-50:]) == {1}               # then only the chosen one


def test_two_threads_when_two_are_faster_by_more_than_the_margin():
    _, tuner = tuned({1: 10.0 * MS, 2: 9.0 * MS})        # 11 % faster
    assert tuner.chosen == 2 and tuner.threads_for_next_step() == 2


def test_a_tie_within_the_margin_takes_fewer_threads():
    _, tuner = tuned({1: 10.0 * MS, 2: 9.7 * MS})        # 3 % faster: inside 5 %
    assert tuner.chosen == 1


def test_every_count_is_tried_on_a_few_cores_and_the_fewest_of_the_fast_ones_wins():
    costs = {1: 20.0 * MS, 2: 11.0 * MS, 3: 10.0 * MS, 4: 10.3 * MS}
    machine, tuner = tuned(costs, max_threads=4)
    assert set(machine.used[:100]) == {1, 2, 3, 4}
    assert tuner.chosen == 3          # 2 is 10 % slower than 3; 4 ties with 3 but uses more


def test_cost_is_compared_per_substep():
    """A count on which the node takes 3 substeps a step is not slower for its longer steps."""
    machine, tuner = tuned({1: 9.0 * MS, 2: 14.0 * MS}, substeps={1: 3, 2: 1})
    assert tuner.chosen == 1          # 27 ms steps of 3 substeps beat 14 ms steps of 1


def test_one_huge_step_does_not_decide():
    machine = FakeMachine({1: 10.0 * MS, 2: 12.0 * MS})
    tuner = ThreadTuner(2, clock=machine.clock)
    while tuner.threads_for_next_step() != 1:           # into the first block of 1 thread
        machine.run(tuner, 1)
    machine.spikes[len(machine.used) + 1] = 2.0         # its second step takes 2 s
    machine.run(tuner, 200)
    assert tuner.chosen == 1 and tuner.costs[1] == pytest.approx(10.0 * MS)
    machine.spikes[len(machine.used) + 2] = 2.0         # nor while it holds: no drift seen
    machine.run(tuner, 2 * tuner.block_steps)
    assert not tuner.exploring and tuner.explorations == 1


def test_warm_up_steps_are_not_measured():
    """The first steps (memory touched, kernels loaded) are slow on any count."""
    machine = FakeMachine({1: 10.0 * MS, 2: 12.0 * MS})
    for k in range(3):
        machine.spikes[k] = 0.5
    tuner = ThreadTuner(2, clock=machine.clock, warm_up_steps=3)
    machine.run(tuner, 3)
    assert machine.used == [2, 2, 2]                    # the simulator's own start: all
    machine.run(tuner, 200)
    assert tuner.chosen == 1 and tuner.costs[2] == pytest.approx(12.0 * MS)


# --- one thread only ----------------------------------------------------------------------
def test_one_thread_available_never_explores():
    machine = FakeMachine({1: 10.0 * MS})
    tuner = ThreadTuner(1, clock=machine.clock)
    assert tuner.chosen == 1 and not tuner.exploring
    machine.run_for(tuner, 3 * RECHECK_PERIOD_S)
    machine.costs[1] = 50.0 * MS                        # drift: nothing to change to
    machine.run(tuner, 100)
    assert set(machine.used) == {1} and not tuner.exploring
    assert tuner.explorations == 0 and tuner.costs == {}
    assert tuner.diagnostics['threads.auto'] == 'single'
    assert tuner.describe() == 'auto: 1 thread (the only one)'


# --- checking again ---------------------------------------------------------------------------
def test_re_checks_after_the_period_and_follows_load_that_comes_and_goes():
    """Costs that swap by less than the drift trigger are found by the periodic re-check."""
    idle = {1: 10.0 * MS, 2: 9.0 * MS}
    busy = {1: 9.5 * MS, 2: 10.5 * MS}                  # 2 threads: +17 %, under the drift
    machine, tuner = tuned(idle, recheck_period=15.0)
    assert tuner.chosen == 2 and tuner.explorations == 1
    machine.costs = dict(busy)                          # load arrives
    machine.run_for(tuner, 10.0)
    assert tuner.chosen == 2 and tuner.explorations == 1       # not before the period
    machine.run_for(tuner, 10.0)
    assert tuner.chosen == 1 and tuner.switches == 1
    assert tuner.explorations == 2 and tuner.last_reason == 'period'
    machine.costs = dict(idle)                          # the load leaves
    machine.run_for(tuner, 20.0)
    assert tuner.chosen == 2 and tuner.switches == 2


def test_re_checks_at_once_when_the_cost_drifts():
    machine, tuner = tuned({1: 10.0 * MS, 2: 14.0 * MS}, recheck_period=15.0)
    machine.run_for(tuner, 5.0)                         # held well past the hold-off
    assert tuner.chosen == 1 and tuner.explorations == 1
    machine.costs = {1: 20.0 * MS, 2: 12.0 * MS}        # a busy process shares our core
    start, changed_at = len(machine.used), machine.now
    machine.run(tuner, tuner.block_steps)               # a block's median sees the change
    assert tuner.exploring and tuner.last_reason == 'drift'
    while tuner.exploring:
        machine.run(tuner, 1)
    assert tuner.chosen == 2 and tuner.switches == 1
    # The change, then a re-check of 2 rounds of 2 blocks: well under a second, not 10 s.
    assert len(machine.used) - start <= 5 * tuner.block_steps
    assert machine.now - changed_at < 1.0


def test_a_re_check_switches_only_for_more_than_the_margin():
    machine, tuner = tuned({1: 10.0 * MS, 2: 9.0 * MS})
    assert tuner.chosen == 2
    machine.costs = {1: 9.7 * MS, 2: 10.0 * MS}         # 1 now 3 % faster: not enough
    machine.run_for(tuner, 4 * RECHECK_PERIOD_S)
    assert tuner.chosen == 2 and tuner.switches == 0 and tuner.explorations >= 4


def test_equal_costs_never_thrash():
    """Noisy equal costs for ten minutes: re-checks keep the count they hold."""
    machine, tuner = tuned({1: 10.0 * MS, 2: 10.0 * MS})
    assert tuner.chosen == 1
    noise = [1.0, 1.03, 0.98, 1.01, 0.97, 1.02, 0.99]
    for k in range(600 * 60):
        if k % 11 == 0:
            machine.costs = {n: 10.0 * MS * noise[(k // 11 + n) % len(noise)] for n in (1, 2)}
        machine.run(tuner, 1)
    assert tuner.chosen == 1 and tuner.switches == 0
    assert tuner.explorations > 600 / RECHECK_PERIOD_S / 2   # it did look again


def test_drift_after_a_re_check_that_keeps_the_count_sets_a_new_reference():
    """A machine that got slower for good: one re-check, then it holds (no re-check loop)."""
    machine, tuner = tuned({1: 10.0 * MS, 2: 14.0 * MS}, recheck_period=15.0)
    machine.run_for(tuner, 3.0)
    machine.costs = {1: 15.0 * MS, 2: 21.0 * MS}        # everything 50 % slower
    machine.run_for(tuner, 10.0)
    assert tuner.chosen == 1 and tuner.switches == 0 and tuner.explorations == 2


def test_a_load_that_keeps_changing_is_re_checked_less_and_less_often():
    """Bursts every second: drift re-checks back off to one a period, not one a burst."""
    machine, tuner = tuned({1: 10.0 * MS, 2: 14.0 * MS}, recheck_period=15.0)
    calm, burst = {1: 10.0 * MS, 2: 14.0 * MS}, {1: 16.0 * MS, 2: 20.0 * MS}
    start, first_step = tuner.explorations, len(machine.used)
    for second in range(120):
        machine.costs = burst if second % 2 else calm
        machine.run_for(tuner, 1.0)
    assert tuner.chosen == 1 and tuner.switches == 0
    rechecks = tuner.explorations - start
    # 2, 4, 8 s waits, then each 15 s; a re-check that its probe ends (the other count 40 %
    # slower in calm) is 3 steps and starts the waits again sooner: a few more of them.
    assert 120 / 15 <= rechecks <= 120 / 15 + 10
    used = machine.used[first_step:]
    assert used.count(2) < 0.02 * len(used)


def test_exploration_overhead_is_small():
    """Over a long run few steps go to the count not chosen (the first exploration included)."""
    machine, tuner = tuned({1: 10.0 * MS, 2: 16.0 * MS})
    machine.run_for(tuner, 300.0)
    assert tuner.chosen == 1
    assert machine.used.count(2) / len(machine.used) < 0.03


# --- the pieces -----------------------------------------------------------------------------
def test_candidate_counts_and_block_order():
    assert candidate_counts(1) == [1]
    assert candidate_counts(2) == [1, 2]
    assert candidate_counts(4) == [1, 2, 3, 4]
    assert candidate_counts(6) == [1, 2, 4, 6]
    assert candidate_counts(16) == [1, 2, 4, 8, 16]
    # Each round reversed: every count as often early as late; the first one opens it.
    assert block_order([1, 2], 3, first=2) == [2, 1, 1, 2, 2, 1]
    assert block_order([1, 2, 3], 2, first=3) == [3, 1, 2, 2, 1, 3]
    assert prefer_fewer({1: 10.4, 2: 10.0, 4: 9.0}, 0.05) == 4
    assert prefer_fewer({1: 9.4, 2: 10.0, 4: 9.0}, 0.05) == 1


def test_diagnostics_and_description_while_exploring_and_checking():
    machine = FakeMachine({1: 10.0 * MS, 2: 14.0 * MS})
    tuner = ThreadTuner(2, clock=machine.clock)
    assert tuner.chosen is None and tuner.exploring
    assert tuner.describe() == 'auto: trying 1, 2 of 2 threads'
    assert tuner.diagnostics['threads.auto'] == 'exploring'
    assert tuner.diagnostics['threads.chosen'] == 0
    machine.run(tuner, 200)
    values = tuner.diagnostics
    assert values['threads.auto'] == 'holding' and values['threads.chosen'] == 1
    assert values['threads.ms_per_substep.1'] == pytest.approx(10.0)
    assert values['threads.ms_per_substep.2'] == pytest.approx(14.0)
    assert values['threads.explorations'] == 1 and values['threads.switches'] == 0
    while not tuner.exploring:                          # to the periodic re-check
        machine.run(tuner, 1)
    assert tuner.chosen == 1 and tuner.diagnostics['threads.auto'] == 'checking'
    assert tuner.describe().endswith('per substep; checking again (period))')


def test_unusable_steps_are_not_measured():
    machine, tuner = tuned({1: 10.0 * MS, 2: 14.0 * MS})
    before = tuner.diagnostics
    for seconds, substeps in ((float('nan'), 1), (-1.0, 1), (0.01, 0), (float('inf'), 1)):
        tuner.record(1, seconds, substeps)
    assert tuner.diagnostics == before
    with pytest.raises(ValueError, match='max_threads must be at least 1'):
        ThreadTuner(0)


# --- the parameter ----------------------------------------------------------------------------
@pytest.mark.parametrize('value, expected', [('auto', 'auto'), (0, 0), (1, 1), (64, 64),
                                             ('2', 2)])
def test_threads_takes_auto_or_an_integer(value, expected):
    param = SIM_BY_NAME['threads']
    assert param.default == 'auto' and param.check(value) is None
    assert param.coerce(value) == expected and type(param.coerce(value)) is type(expected)
    assert SimConfig.from_flat({'threads': value}).threads == expected


@pytest.mark.parametrize('value', ['fast', 'Auto', '', '-1', '²', -1, 2000, 2.0, True, None,
                                   [2]])
def test_threads_refuses_anything_else_saying_what_it_takes(value):
    reason = SIM_BY_NAME['threads'].check(value)
    assert reason == (f"parameter 'threads' = {value!r} must be auto or an integer from 0 "
                      'to 1024')
    with pytest.raises(ValueError, match='must be auto or an integer'):
        SimConfig.from_flat({'threads': value})


def test_the_simulator_runs_auto_on_all_threads_and_keeps_a_count_set_between_steps():
    """The owner's count holds through other parameters' changes, not the threads parameter's."""
    small = {'groom.kind': 'two_strands', 'groom.particles_per_strand': 6,
             'render.strands_per_guide': 0}
    available = numba.config.NUMBA_NUM_THREADS
    sim = HairSimulator(small)
    assert sim.threads == available
    sim.threads = 1
    sim.step(PERIOD)
    sim.update_params({'dynamics.gravity': 5.0})        # another parameter: the count holds
    assert sim.threads == 1
    sim.update_params({'threads': 'auto'})              # the same value: still holds
    assert sim.threads == 1
    sim.update_params({'threads': 1})
    sim.update_params({'threads': 'auto'})              # the parameter itself changed: all
    assert sim.threads == available
    sim.update_params({'threads': 0})
    assert sim.threads == available
    assert HairSimulator({**small, 'threads': '1'}).threads == 1


def test_a_re_check_stops_at_its_probe_when_the_other_count_is_far_slower():
    """Beside a busy core (two threads 3x as slow) a re-check costs a few steps, no more."""
    machine, tuner = tuned({1: 10.0 * MS, 2: 30.0 * MS}, recheck_period=5.0)
    first_step, start = len(machine.used), tuner.explorations
    machine.run_for(tuner, 60.0)
    used = machine.used[first_step:]
    rechecks = tuner.explorations - start
    assert tuner.chosen == 1 and rechecks >= 60 / 5 - 1
    assert used.count(2) <= rechecks * threads_module.PROBE_STEPS


def test_a_probe_that_comes_close_leads_to_a_full_re_check_and_a_switch():
    machine, tuner = tuned({1: 10.0 * MS, 2: 14.0 * MS}, recheck_period=5.0)
    machine.costs = {1: 10.0 * MS, 2: 7.0 * MS}      # the other process stopped
    machine.run_for(tuner, 12.0)
    assert tuner.chosen == 2 and tuner.switches == 1
