"""Strict scenario input: every nested key and every value range (amb_common.scenario docstring).

Each refusal below was accepted by the schema before (unknown nested keys passed silently, ``plant:``
took any name, a negative mass was an unbalance): the tests fail on that code.
"""
import copy
import re

import pytest

from amb_common.node_parameters import PLANT_DEFAULTS, check_node_parameters, node_defaults
from amb_common.profiles import ProfileError
from amb_common.scenario import scenario_from_mapping

BASE = {'scenario': {
    'name': 'schema', 'profile': 'thesis_compressor', 'duration_s': 0.5, 'seed': 1, 'initial_state': 'resting',
    'disturbances': {'masses': [{'plane': 'A', 'mass_kg': 3e-4, 'angle_deg': 30.0}],
                     'runout': [{'plane': 'B', 'order': 3, 'amplitude_m': 1e-6, 'phase_deg': 10.0}],
                     'speed': {'times_s': [0.0, 0.2], 'speeds_hz': [0.0, 100.0]}},
    'plant': {'sensor_noise_m': 2e-8}, 'controller': {'suppression': {'method': 'zorc'}},
    'report': {'settle_within_s': 0.2},
}}


def load(change):
    doc = copy.deepcopy(BASE)
    change(doc['scenario'])
    return scenario_from_mapping(doc, source='test.yaml')


def test_the_base_document_loads():
    scenario = load(lambda s: None)
    assert scenario.plant == {'sensor_noise_m': 2e-8}
    assert scenario.controller == {'suppression.method': 'zorc'}


@pytest.mark.parametrize('change, name, suggestion', [
    # the four
    (lambda s: s['disturbances'].update(masss=[]), 'disturbances.masss', 'masses'),
    (lambda s: s['disturbances']['masses'][0].update(angel_deg=5.0), 'disturbances.masses[0].angel_deg', 'angle_deg'),
    (lambda s: s['report'].update(settle_tol_m=1e-6), 'scenario.report.settle_tol_m', 'settle_tolerance_m'),
    (lambda s: s.update(plant={'realtim': True}), 'scenario.plant.realtim', 'realtime'),
    # and the other levels
    (lambda s: s['disturbances']['runout'][0].update(phse_deg=1.0), 'disturbances.runout[0].phse_deg', 'phase_deg'),
    (lambda s: s['disturbances']['speed'].update(speed_hz=[0.0]), 'disturbances.speed.speed_hz', 'speeds_hz'),
    (lambda s: s.update(controller={'suppression': {'methd': 'zorc'}}), 'scenario.controller.suppression.methd',
     'suppression.method'),
    (lambda s: s.update(controller={'stale_timout_s': 1.0}), 'scenario.controller.stale_timout_s', 'stale_timeout_s'),
    (lambda s: s.update(expct={}), 'scenario.expct', 'expect'),
    (lambda s: s.update(expect={'touchdwn': True}), 'scenario.expect.touchdwn', 'touchdown'),
    (lambda s: s.update(extra_nodes=[{'package': 'amb_controller', 'executable': 'speed_estimator_node',
                                      'parameter': {}}]), 'scenario.extra_nodes[0].parameter', 'parameters'),
    # the plant's prefixed families (truth, imperfections, modes): passed unchecked until the plant started
    (lambda s: s.update(plant={'truth': {'masss_kg': 1.0}}), 'scenario.plant.truth.masss_kg', 'truth.mass_kg'),
    (lambda s: s.update(plant={'imperfections': {'sensor': {'noise_rms': 1e-6}}}),
     'scenario.plant.imperfections.sensor.noise_rms', 'imperfections.sensor.noise_rms_m'),
    (lambda s: s.update(plant={'imperfections': {'amplifer': {'inductance_h': 1e-3}}}),
     'scenario.plant.imperfections.amplifer.inductance_h', 'imperfections.amplifier.inductance_h'),
    (lambda s: s.update(plant={'modes': {'frequncies_hz': [900.0]}}), 'scenario.plant.modes.frequncies_hz',
     'modes.frequencies_hz'),
])
def test_an_unknown_key_is_refused_with_the_nearest_valid_one(change, name, suggestion):
    with pytest.raises(ProfileError, match=rf"parameter '{re.escape(name)}' in test.yaml: unknown .*did you mean "
                                           rf"'{suggestion}'") as refused:
        load(change)
    assert refused.value.parameter == name


@pytest.mark.parametrize('change, name, problem', [
    (lambda s: s['disturbances']['masses'][0].update(mass_kg=-1e-3), 'disturbances.masses[0].mass_kg', '>= 0'),
    (lambda s: s['disturbances']['masses'][0].update(radius_m=0.0), 'disturbances.masses[0].radius_m', '> 0'),
    (lambda s: s['disturbances']['runout'][0].update(amplitude_m=-1e-6), 'disturbances.runout[0].amplitude_m',
     '>= 0'),
    (lambda s: s['report'].update(settle_within_s=0.0), 'scenario.report.settle_within_s', '> 0'),
    (lambda s: s['report'].update(settle_tolerance_m=-1.0), 'scenario.report.settle_tolerance_m', '> 0'),
    (lambda s: s.update(plant={'seed': 'abc'}), 'scenario.plant.seed', 'type int'),
    (lambda s: s.update(plant={'realtime': 'yes'}), 'scenario.plant.realtime', 'type bool'),
    (lambda s: s.update(plant={'trip_after_periods': 0}), 'scenario.plant.trip_after_periods', 'Min: 1'),
    (lambda s: s.update(plant={'sensor_noise_m': -1e-6}), 'scenario.plant.sensor_noise_m', '>= 0'),
    (lambda s: s.update(controller={'control_rate_hz': 0.0}), 'scenario.controller.control_rate_hz', '> 0'),
    (lambda s: s.update(name=''), 'scenario.name', 'non-empty'),
    (lambda s: s.update(extra_nodes=[{'package': 'amb_controller'}]), 'scenario.extra_nodes[0].executable',
     'non-empty'),
    (lambda s: s['disturbances'].update(masses={'plane': 'A'}), 'disturbances.masses', 'must be a list'),
])
def test_a_value_out_of_its_range_is_refused_naming_it(change, name, problem):
    with pytest.raises(ProfileError, match=rf"parameter '{re.escape(name)}'.*{problem}"):
        load(change)


def test_the_report_tolerance_is_the_plants():
    """report.settle_tolerance_m used to be documented and ignored (the plant judged settling at its own
    5 um); now it is plant_node's settle_tolerance_m, and a second, different value is refused."""
    scenario = load(lambda s: s['report'].update(settle_tolerance_m=2e-6))
    assert scenario.plant['settle_tolerance_m'] == 2e-6
    with pytest.raises(ProfileError, match='scenario.plant.settle_tolerance_m'):
        load(lambda s: (s['report'].update(settle_tolerance_m=2e-6), s['plant'].update(settle_tolerance_m=3e-6)))


def test_node_tables_cover_what_the_nodes_declare():
    """Every plant_node parameter the runner or a tool sets is declared (so none is refused by mistake)."""
    for name in ('duration_s', 'seed', 'initial_state', 'summary_file', 'trace_file', 'recorder_window_steps',
                 'displacement_subscribers', 'command_timeout_s', 'realtime', 'publish_truth'):
        assert name in PLANT_DEFAULTS
    check_node_parameters({'unbalance.masses_kg': [1e-3], 'speed.speeds_hz': [0.0], 'axial_force_n': 1.0,
                           'gravity_m_s2': 0.0, 'pid.kp': 1e4}, 'plant_node')
    assert {'suppression.zorc.gain', 'cross_feedback.enabled', 'excitation.channel', 'speed_source'} <= set(
        node_defaults('controller_node'))


def test_the_plant_families_tables_are_the_plants():
    """The scenario schema and amb_plant read one key table per family (amb_common.node_parameters)."""
    from amb_common.node_parameters import PLANT_FAMILY_KEYS, check_node_parameters
    for prefix, keys in PLANT_FAMILY_KEYS.items():
        check_node_parameters({prefix + key: 1.0 for key in keys}, 'plant_node')     # names only: all accepted
