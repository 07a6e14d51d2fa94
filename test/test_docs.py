"""The README, the shipped YAML files and the code agree."""

import pathlib

import pytest
import rclpy
import yaml

from wethair_ros import interface, parameters
from wethair_ros.tools import gen_config, gen_readme_tables

REPO = pathlib.Path(__file__).resolve().parent.parent
CONFIGS = sorted((REPO / 'config').glob('*.yaml'))


def test_readme_tables_match_the_code():
    text = (REPO / 'README.md').read_text()
    assert gen_readme_tables.render(text) == text, \
        'README tables are stale: run python -m wethair_ros.tools.gen_readme_tables'


def test_default_config_lists_every_parameter_at_its_default():
    text = (REPO / 'config' / 'wethair.yaml').read_text()
    assert text == gen_config.render(), 'run python -m wethair_ros.tools.gen_config'
    values = yaml.safe_load(text)['/**']['ros__parameters']
    assert values == parameters.defaults()


@pytest.mark.parametrize('path', CONFIGS, ids=[p.name for p in CONFIGS])
def test_shipped_yaml_loads_into_the_node(path):
    from wethair_ros.node import WetHairNode
    values = yaml.safe_load(path.read_text())['/**']['ros__parameters']
    unknown = set(values) - set(parameters.BY_NAME)
    assert not unknown, f'{path.name}: unknown parameters {unknown}'
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=74)
    try:
        node = WetHairNode(context=context, cli_args=[
            '--ros-args', '--params-file', str(path), '-p', 'rerun.mode:=none',
            '-p', 'groom.strands:=20'])
        try:
            for name, value in values.items():
                if name in ('rerun.mode', 'groom.strands'):
                    continue
                assert node.config[name] == value, name
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def endpoints(node):
    """``{(kind as in the table, resolved name): (type, QoS profile)}`` of what ``node`` made."""
    found = {}
    for kind, entities in (('publication', node.publishers),
                           ('subscription', node.subscriptions)):
        found.update({(kind, e.topic_name): (e.msg_type, e.qos_profile) for e in entities})
    found.update({('service', node.resolve_service_name(e.srv_name)): (e.srv_type, e.qos_profile)
                  for e in node.services})
    return found


def expected(node, kinds):
    """The same for the table's endpoints of ``kinds`` (table kind -> entity kind)."""
    wanted = {}
    for e in interface.ENDPOINTS:
        if e.kind in kinds:
            resolve = node.resolve_service_name if e.kind == 'service' else node.resolve_topic_name
            wanted[(kinds[e.kind], resolve(e.name))] = (e.type_class(), e.qos.profile())
    return wanted


def test_the_node_and_the_player_create_the_endpoints_of_the_one_table():
    from rclpy.qos import qos_profile_sensor_data, qos_profile_services_default
    from wethair_ros.node import WetHairNode
    from wethair_ros.pose_player import PosePlayer
    # A QoS named after an rclpy profile is that profile.
    assert interface.SENSOR_DATA.profile() == qos_profile_sensor_data
    assert interface.SERVICES.profile() == qos_profile_services_default
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=74)
    try:
        node = WetHairNode(context=context, cli_args=[
            '--ros-args', '-r', '__ns:=/robot1', '-p', 'rerun.mode:=none',
            '-p', 'groom.strands:=20'])
        player = PosePlayer(context=context)
        try:
            created = endpoints(node)
            wanted = expected(node, {kind: kind for kind in ('publication', 'subscription',
                                                             'service')})
            assert len(wanted) == len(interface.ENDPOINTS)
            assert {k: created.get(k) for k in wanted} == wanted
            # The player publishes what the node subscribes to, alike.
            created = endpoints(player)
            wanted = expected(player, {'subscription': 'publication'})
            assert {k: created.get(k) for k in wanted} == wanted
        finally:
            player.destroy_node()
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_ci_runs_exactly_the_readme_test_command():
    readme = (REPO / 'README.md').read_text()
    ci = (REPO / '.ci' / 'run').read_text()
    assert '\nmake test\n' in readme
    assert '\nmake demo\n' in readme
    assert 'make test' in ci
