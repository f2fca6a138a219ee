"""Config files: every value checked against one declaration; errors name file, node and parameter."""
import pathlib

import pytest
import yaml

from lcbf_core.params import SECTIONS, ConfigError, load_config

CONFIG = pathlib.Path(__file__).resolve().parents[3] / 'config'


@pytest.mark.parametrize('name', ['uav3d_sim.yaml', 'planar_sim.yaml'])
def test_shipped_configs_load(name):
    config = load_config(CONFIG / name)
    assert set(config) == set(SECTIONS)
    assert pathlib.Path(config['map_server']['map_file']).is_file()


def test_a_bare_section_loads_as_the_one_keyed_for_any_namespace(tmp_path):
    """The shipped files key their sections /**/<node>, which reaches namespaced nodes too (docs/nodes.md); a
    user's file with bare keys (the root namespace only) loads the same."""
    sections = yaml.safe_load((CONFIG / 'planar_sim.yaml').read_text())
    assert all(name.startswith('/**/') for name in sections)
    path = tmp_path / 'bare.yaml'
    path.write_text(yaml.safe_dump({name[len('/**/'):]: body for name, body in sections.items()}))
    bare, config = load_config(path), load_config(CONFIG / 'planar_sim.yaml')
    assert all(config[name] == bare[name] for name in ('safety_filter', 'planner', 'lcbf_sim'))
    assert config['map_server']['map_file'].endswith('maps/planar_cluttered.yaml')   # relative to the file
    both = tmp_path / 'both.yaml'
    both.write_text(yaml.safe_dump({'planner': {}, '/**/planner': {}}))
    with pytest.raises(ConfigError, match=r'both planner and /\*\*/planner'):
        load_config(both)


def write(tmp_path, node, params):
    path = tmp_path / 'c.yaml'
    path.write_text(yaml.safe_dump({node: {'ros__parameters': params}}))
    return path


@pytest.mark.parametrize('node, params, message', [
    ('safety_filter', {'b': -1.0}, 'safety_filter: b: -1.0 is outside'),
    ('safety_filter', {'b': 'big'}, 'safety_filter: b: expected a number'),
    ('safety_filter', {'qp_solver': 'osqp'}, 'qp_solver: expected one of'),
    ('safety_filter', {'bee': 1.0}, "unknown parameter 'bee'"),
    ('planner', {'seed': 1.5}, 'seed: expected an integer'),
    ('sim_plant', {'start': [1.0]}, 'start: expected 2 or 3 numbers'),
    ('sim_plant', {'noise': float('nan')}, 'noise: expected a finite number'),
])
def test_bad_values_are_refused(tmp_path, node, params, message):
    path = write(tmp_path, node, params)
    with pytest.raises(ConfigError, match=message) as err:
        load_config(path)
    assert str(path) in str(err.value)


def test_missing_sections_take_defaults(tmp_path):
    config = load_config(write(tmp_path, 'planner', {'grid_cell': 0.2}))
    assert config['planner']['grid_cell'] == 0.2
    assert config['safety_filter']['b'] == 1.5
