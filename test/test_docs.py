"""The README, the shipped YAML files and the code agree."""

import pathlib

import pytest
import rclpy
import yaml

from wethair_ros import parameters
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
            node.close()
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_ci_runs_exactly_the_readme_test_command():
    readme = (REPO / 'README.md').read_text()
    ci = (REPO / '.ci' / 'run').read_text()
    assert '\nmake test\n' in readme
    assert '\nmake demo\n' in readme
    assert 'make test' in ci
