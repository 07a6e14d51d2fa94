"""``make demo``'s report of the node's log: the rate it held and what it warned about."""

from wethair_ros.tools.demo import summarise

LOG = '''\
[INFO] [1766556000.100000000] [wethair]: kernels ready in 1.3 s
[INFO] [1766556000.200000000] [wethair]: simulating 1000 strands x 12 particles at 60 Hz \
(1 substep a step) in frame 'world' on 2 kernel thread(s)
[WARN] [1766556002.200000000] [wethair]: 53.0 steps/s, below rate_hz 60 (a step takes 16.5 ms)
[WARN] [1766556003.000000000] [wethair]: head_pose rejected: quaternion of zero length
[WARN] [1766556012.200000000] [wethair]: 47.0 steps/s, below rate_hz 60 (a step takes 18.3 ms)
[INFO] [1766556020.300000000] [wethair]: 940 steps, 17.88 ms per step, 13328 particles
'''
SUMMARY = ('940 steps, 17.88 ms per step, 13328 particles (1328 refined), 0 inputs rejected, '
           '0 strand resets, simulated 15.6 s in 20.1 s (sim_time_ratio 0.78)')


def test_the_demo_reports_the_rate_held_against_the_rate_asked():
    lines = summarise(LOG, simulating=20.0)
    assert lines[0] == '940 steps, 17.88 ms per step, 13328 particles'
    assert lines[1] == '47 steps/s of the 60 Hz asked'


def test_the_demo_shows_the_last_warning_of_each_kind_in_order():
    lines = summarise(LOG, simulating=20.0)
    warned = [line for line in lines if line.startswith('the node warned')]
    assert warned == ['the node warned: head_pose rejected: quaternion of zero length',
                      'the node warned: 47.0 steps/s, below rate_hz 60 (a step takes 18.3 ms)']


def test_the_demo_reports_the_simulated_share_of_real_time():
    lines = summarise(LOG.replace(LOG.splitlines()[-1], f'[INFO] [1766556020.3] [wethair]: '
                                  f'{SUMMARY}'), simulating=20.0)
    assert lines[0] == SUMMARY
    assert lines[1].startswith('47 steps/s of the 60 Hz asked, 0.78 s simulated per s')


def test_a_node_that_said_nothing_is_reported_as_such():
    assert summarise('', simulating=20.0) == ['the node printed no summary']
