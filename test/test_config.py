"""The simulator's typed configuration: one table, validated values, grouped, immutable."""

import dataclasses

import pytest

from wethair_ros import parameters
from wethair_ros.sim.config import SIM_PARAMETERS, SimConfig
from wethair_ros.sim.simulator import HairSimulator


def test_groups_follow_the_names_and_values_are_typed():
    config = SimConfig.from_flat({'dynamics.gravity': 3, 'groom.file_offset': [0, 0, 0.02]})
    assert config.dynamics.gravity == 3.0 and type(config.dynamics.gravity) is float
    assert config.groom.file_offset == (0.0, 0.0, 0.02)
    assert config.substeps == 1 and config.interactions == 'volume' and config.collision.packing
    defaults = SimConfig()
    for param in SIM_PARAMETERS:        # every parameter of the table, at its default
        group, _, name = param.name.rpartition('.')
        value = getattr(getattr(defaults, group) if group else defaults, name)
        assert value == (tuple(param.default) if isinstance(param.default, tuple)
                         else param.default)


def test_flat_round_trip_and_replace_validates():
    config = SimConfig.from_flat({'cohesion.h': 0.02, 'interactions': 'volume'})
    assert SimConfig.from_flat(config.flat()) == config
    changed = config.replace({'cohesion.h': 0.03})
    assert changed.cohesion.h == 0.03 and config.cohesion.h == 0.02      # a new config
    with pytest.raises(ValueError, match="'cohesion.h' = -1.0 is out of range"):
        config.replace({'cohesion.h': -1.0})


def test_a_config_cannot_change():
    config = SimConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.substeps = 3
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.dynamics.gravity = 0.0


@pytest.mark.parametrize('name', ['rerun.mode', 'frame_id', 'rate_hz', 'dynamics.gravty'])
def test_the_simulator_refuses_what_is_not_its_parameter(name):
    """The node's own parameters are the node's: the simulator names what it does not know."""
    with pytest.raises(ValueError, match=f"unknown parameter '{name}'"):
        HairSimulator({'groom.strands': 4, 'groom.particles_per_strand': 4, name: 1})


def test_the_node_table_is_the_simulator_table_and_its_own():
    sim_names = {p.name for p in SIM_PARAMETERS}
    node_names = {p.name for p in parameters.PARAMETERS}
    assert sim_names < node_names and 'rerun.mode' in node_names - sim_names
    values = parameters.defaults()
    assert set(parameters.simulator_values(values)) == sim_names
