"""The node with your own groom: start-up log lines, the warning, a failed start's recording."""

import numpy as np
import pytest
from rclpy.parameter import Parameter

from groom_files import fringe_groom, straight_groom, straight_strands
from wethair_ros import node as node_module
from wethair_ros.sim.hairfile import write_hair
from wethair_ros.sim.usdfile import write_usd_curves

pytestmark = pytest.mark.ros
CONTEXT_DOMAIN = 94


def start(context, **params):
    values = {'rerun.mode': 'none', 'markers.decimation': 0, **params}
    return node_module.WetHairNode(context=context, parameter_overrides=[
        Parameter(k, value=v) for k, v in values.items()])


def test_a_file_groom_logs_its_size_fit_and_distance_to_the_head(context, capfd, tmp_path):
    path = fringe_groom(tmp_path / 'fringe.hair')
    node = start(context, **{'groom.kind': 'file', 'groom.file': str(path),
                             'groom.file_up_axis': '+x'})
    try:
        err = capfd.readouterr().err
        assert f"groom '{path}': 100 strands" in err and 'per strand), strands' in err
        assert 'groom placement: fit head: the roots fit a head of radius 93 file units' in err
        assert 'roots to the head surface' in err and 'median' in err and 'worst' in err
        assert 'from the head surface: check' not in err            # on the head: no warning
        assert 'simulating 100 strands (3 to' in err                # sampled by length
    finally:
        node.destroy_node()


def test_a_groom_far_from_the_head_is_warned_about(context, capfd, tmp_path):
    """The issue's case: a millimetre file at the default scale 0.01, placed as given."""
    path = fringe_groom(tmp_path / 'fringe.hair')
    node = start(context, **{'groom.kind': 'file', 'groom.file': str(path),
                             'groom.file_fit': 'none', 'groom.file_up_axis': '+x'})
    try:
        err = capfd.readouterr().err
        assert 'fit none; scale 0.01 m per unit' in err
        assert ('100 of 100 roots are more than 3 hair radii (3.0 mm) from the head surface'
                in err)
    finally:
        node.destroy_node()


def test_a_usd_groom_starts_the_node(context, capfd, tmp_path):
    path = tmp_path / 'straight.usda'
    write_usd_curves(path, [s[:, [1, 2, 0]] for s in straight_strands(60)],
                     meters_per_unit=0.005, up_axis='Y')
    node = start(context, **{'groom.kind': 'usd', 'groom.file': str(path)})
    try:
        node._tick()
        assert np.isfinite(node.sim.state.x).all()
        err = capfd.readouterr().err
        assert 'up +y' in err and 'simulating 60 strands' in err
    finally:
        node.destroy_node()


@pytest.mark.parametrize('case', ['corrupt_file', 'no_head_in_the_roots', 'missing_usd',
                                  'bad_parameter'])
def test_a_failed_start_leaves_an_existing_recording_untouched(context, tmp_path, case):
    recording = tmp_path / 'wethair.rrd'
    recording.write_bytes(b'25 MB of an earlier recording')
    bad = tmp_path / {'corrupt_file': 'corrupt.hair', 'no_head_in_the_roots': 'flat.hair',
                      'missing_usd': 'missing.usdc', 'bad_parameter': 'good.hair'}[case]
    if case in ('corrupt_file', 'bad_parameter'):
        straight_groom(bad, 20)
    if case == 'corrupt_file':
        bad.write_bytes(b'JUNK' + bad.read_bytes()[4:])
    elif case == 'no_head_in_the_roots':     # all roots on one plane
        write_hair(bad, [[[x, y, 0.0], [x, y, -1.0]] for x in range(3) for y in range(3)])
    params = {'groom.kind': 'file', 'groom.file': str(bad), 'rerun.mode': 'file',
              'rerun.path': str(recording)}
    if case == 'bad_parameter':
        params['adaptive.budget'] = -5
    with pytest.raises(node_module.ConfigError,
                       match='adaptive.budget' if case == 'bad_parameter' else "'groom.file'"):
        start(context, **params)
    assert recording.read_bytes() == b'25 MB of an earlier recording'
    assert {p.name for p in tmp_path.iterdir()} <= {recording.name, bad.name}   # no .part
