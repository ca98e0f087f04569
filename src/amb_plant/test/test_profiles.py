"""Profile and scenario validation: every shipped file loads; each kind of bad value is refused with a
message naming the parameter."""
import glob
import math
import os

import pytest
import yaml

from amb_common.profiles import (ProfileError, load_profile, profile_directory, profile_from_parameters,
                                profile_to_parameters, read_parameter_file)
from amb_common.scenario import disturbances_from_parameters, disturbances_to_parameters, load_scenario

HERE = os.path.dirname(os.path.abspath(__file__))
SCENARIOS = sorted(glob.glob(os.path.join(HERE, os.pardir, 'scenarios', '*.yaml')))


@pytest.mark.parametrize('path', sorted(glob.glob(os.path.join(profile_directory(), '*.yaml'))))
def test_every_shipped_profile_loads(path):
    profile = load_profile(path)
    assert profile.name == os.path.basename(path)[:-5]
    assert profile_from_parameters(profile_to_parameters(profile), source=path) == profile


def test_the_four_rigs_of_the_documents_have_profiles():
    """One profile per rig of the four documents, each with its document's table values."""
    names = {os.path.basename(p)[:-5] for p in glob.glob(os.path.join(profile_directory(), '*.yaml'))}
    assert {'thesis_compressor', 'molecular_pump', 'flywheel', 'axial_bearing'} <= names
    thesis = load_profile('thesis_compressor')                      # thesis Table 2.2
    assert (thesis.mass_kg, thesis.position_stiffness_n_per_m, thesis.current_stiffness_n_per_a) == (3.9, 2.38e5, 67.0)
    pump = load_profile('molecular_pump')                           # seed 002 Table 2
    assert (pump.mass_kg, pump.inertia_radial_kgm2, pump.inertia_polar_kgm2) == (10.709, 0.0795, 0.0558)
    assert (pump.extra['seed002.l_ma_m'], pump.extra['seed002.l_mb_m'], pump.extra['seed002.l_sa_m'],
            pump.extra['seed002.l_sb_m']) == (0.01433, 0.10593, 0.01597, 0.12793)
    assert (pump.extra['seed002.k_ia_n_per_a'], pump.extra['seed002.k_ib_n_per_a']) == (163.0, 37.0)
    flywheel = load_profile('flywheel')                             # seed 001 Table 1
    assert (flywheel.mass_kg, flywheel.current_stiffness_n_per_a, flywheel.position_stiffness_n_per_m) == (
        1.69, 104.6, 149198.0)
    axial = load_profile('axial_bearing')                           # seed 003 Table 1 (the axial DOF)
    assert (axial.mass_kg, axial.axial_position_stiffness_n_per_m, axial.axial_current_stiffness_n_per_a) == (
        4.5, 4.21e6, 1579.0)


def test_thesis_table_2_2_values():
    p = load_profile('thesis_compressor')
    assert (p.mass_kg, p.bearing_a_m, p.sensor_a_m, p.correction_plane_a_m) == (3.9, 0.08, 0.12, 0.14)
    assert (p.position_stiffness_n_per_m, p.current_stiffness_n_per_a, p.control_rate_hz) == (2.38e5, 67.0, 12500.0)
    assert (p.displacement_counts_per_m, p.current_counts_per_a, p.current_limit_a) == (6.5534e6, 8329.4, 6.0)


def base():
    return profile_to_parameters(load_profile('thesis_compressor'))


@pytest.mark.parametrize('name, value, problem', [
    ('mass_kg', None, 'is missing'),
    ('mass_kg', -3.9, 'must be a finite number > 0'),
    ('mass_kg', 'heavy', 'must be a number'),
    ('control_rate_hz', math.inf, 'must be a finite number > 0'),
    ('current_stiffness_n_per_a', math.nan, 'must be a finite number > 0'),
    ('contact_friction', -1.0, 'must be a finite number >= 0'),
    ('backup_hertz_constant_n_per_m1_5', 0.0, 'must be a finite number > 0'),
    ('backup_restitution', 1.2, 'must be in (0, 1]'),
    ('adc_bits', 12.5, 'must be a whole number'),
    ('adc_bits', 64, 'must be between 2 and 32'),
    ('gravity_direction', [0.0, -2.0, 0.0], 'must be a unit vector'),
    ('gravity_direction', [0.0, -1.0], 'must be a list of 3 numbers'),
    ('inertia_polar_kgm2', 1.0, 'impossible for a rigid body'),
    ('rated_speed_hz', 7000.0, 'below the Nyquist rate'),
    ('amplifier_bandwidth_hz', 1e6, 'implausibly above the control rate'),
    ('pid.kp', None, 'is missing'),
    ('pid.kd', -1.0, 'must be a finite number >= 0'),
    ('profile_name', '', 'must be a non-empty string'),
])
def test_each_bad_value_is_refused_naming_the_parameter(name, value, problem):
    params = base()
    if value is None:
        params.pop(name)
    else:
        params[name] = value
    with pytest.raises(ProfileError) as error:
        profile_from_parameters(params)
    assert error.value.parameter == name
    assert f"'{name}'" in str(error.value) and problem in str(error.value)


def test_parameter_file_errors_name_the_file(tmp_path):
    with pytest.raises(ProfileError, match='no such file'):
        read_parameter_file(str(tmp_path / 'absent.yaml'))
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**: {ros__parameters: [unclosed')
    with pytest.raises(ProfileError, match='not valid YAML'):
        read_parameter_file(str(bad))
    flat = tmp_path / 'flat.yaml'
    flat.write_text('mass_kg: 3.0\n')
    with pytest.raises(ProfileError, match='ros__parameters'):
        read_parameter_file(str(flat))
    with pytest.raises(ProfileError, match='unknown profile'):
        load_profile('no_such_rig')


def test_exponent_floats_read_as_ros_does(tmp_path):
    path = tmp_path / 'p.yaml'
    params = base()
    nested = {k: v for k, v in params.items() if '.' not in k}
    nested['pid'] = {k.split('.')[1]: v for k, v in params.items() if k.startswith('pid.')}
    nested['axial_pid'] = {k.split('.')[1]: v for k, v in params.items() if k.startswith('axial_pid.')}
    text = yaml.safe_dump({'/**': {'ros__parameters': nested}}).replace('238000.0', '2.38e5')
    assert '2.38e5' in text
    path.write_text(text)
    assert load_profile(str(path)).position_stiffness_n_per_m == 2.38e5


@pytest.mark.parametrize('path', SCENARIOS)
def test_shipped_scenarios_validate(path):
    scenario = load_scenario(path)
    profile = load_profile(scenario.profile)
    flat = disturbances_to_parameters(scenario.disturbances)
    d = disturbances_from_parameters(flat, profile)
    assert d.speed.max_speed_hz > 0


@pytest.mark.parametrize('edit, named', [
    (lambda s: s.pop('duration_s'), 'scenario.duration_s'),
    (lambda s: s.update(duration_s=-1.0), 'scenario.duration_s'),
    (lambda s: s.update(initial_state='floating'), 'scenario.initial_state'),
    (lambda s: s.update(colour='red'), 'scenario.colour'),
    (lambda s: s['disturbances']['masses'].append({'plane': 'C', 'mass_kg': 1e-4, 'angle_deg': 0}),
     'disturbances.masses[2].plane'),
    (lambda s: s['disturbances']['runout'].append({'plane': 'A', 'order': 0, 'amplitude_m': 1e-6}),
     'disturbances.runout[6].order'),
    (lambda s: s['disturbances']['speed'].update(times_s=[0.0, 0.3, 0.2]), 'disturbances.speed.times_s'),
    (lambda s: s['disturbances']['speed'].update(speeds_hz=[0.0, -5.0, 250.0]), 'disturbances.speed.speeds_hz'),
])
def test_bad_scenarios_are_refused_naming_the_key(tmp_path, edit, named):
    from amb_common.profiles import load_yaml
    document = load_yaml(os.path.join(HERE, os.pardir, 'scenarios', 'default.yaml'))
    edit(document['scenario'])
    path = tmp_path / 's.yaml'
    path.write_text(yaml.safe_dump(document))
    with pytest.raises(ProfileError) as error:
        load_scenario(str(path))
    assert error.value.parameter == named, str(error.value)
