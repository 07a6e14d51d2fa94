"""Real-time pacing without a node: the substeps the real time needs, caps, the rate window."""

import pytest

from wethair_ros.pacing import below_rate, RateWindow, StepPacer


def test_a_step_takes_whole_substeps_of_the_real_time_up_to_max_step():
    pacer, t, plans = StepPacer(0.0), 0.0, []
    for wall in (1 / 30, 0.05, 0.2, 1.0):        # 30 Hz x 2 substeps: 1/60 s each
        t += wall
        plans.append(pacer.plan(t, rate_hz=30.0, substeps_per_period=2, max_step=0.25))
    assert [(p.substeps, p.behind) for p in plans] == [(2, False), (3, False), (12, False),
                                                       (15, True)]
    assert all(p.dt == pytest.approx(p.substeps / 60) for p in plans)


def test_the_remainder_under_half_a_substep_is_owed_to_the_next_step():
    pacer = StepPacer(0.0)
    first = pacer.plan(0.024, 60.0, 1, 0.1)       # 1.44 substeps of 1/60 s
    second = pacer.plan(0.048, 60.0, 1, 0.1)      # 0.44 owed + 1.44 = 1.88
    assert (first.substeps, second.substeps) == (1, 2)
    assert pacer.owed == pytest.approx(0.048 - 3 / 60)


def test_a_machine_too_slow_takes_the_substeps_that_fit_a_period():
    """Substeps of 20 ms at 30 Hz (33 ms a period): one a step once that cost is known."""
    pacer, t, taken = StepPacer(0.0), 0.0, []
    for _ in range(4):
        t += 0.1
        plan = pacer.plan(t, 30.0, 2, 0.1)
        taken.append((plan.substeps, plan.behind))
        pacer.measured(0.020 * plan.substeps, plan.substeps)
    assert taken == [(6, False), (1, True), (1, True), (1, True)]
    assert pacer.affordable_substeps(30.0) == 1
    assert pacer.affordable_substeps(5.0) == 10   # a longer period affords more


def test_the_substep_cost_is_smoothed():
    pacer = StepPacer(0.0)
    pacer.measured(0.010, 1)
    pacer.measured(0.030, 1)
    assert pacer.substep_seconds == pytest.approx(0.010 + 0.3 * 0.020)


def test_a_rate_window_says_what_its_period_held():
    window = RateWindow(10.0)
    for _ in range(50):
        window.add_step(step_ms=8.0, simulated=1 / 60, substeps=1)
        window.add_publish(2.0)
    summary = window.summary(11.0)
    assert summary['steps_per_second'] == pytest.approx(50.0)
    assert summary['step_ms'] == pytest.approx(8.0) and summary['publish_ms'] == 2.0
    assert summary['sim_time_ratio'] == pytest.approx(50 / 60)
    assert summary['substeps_per_step'] == 1.0
    assert below_rate(summary, 60.0)              # 50 of 60 steps/s
    assert not below_rate(summary, 50.0)
    assert below_rate({**summary, 'step_ms': 25.0}, 50.0)    # a step longer than 20 ms


def test_an_empty_window_reports_zeros():
    summary = RateWindow(0.0).summary(1.0)
    assert summary['steps_per_second'] == 0.0 and summary['step_ms'] == 0.0
    assert summary['substeps_per_step'] == 0.0
