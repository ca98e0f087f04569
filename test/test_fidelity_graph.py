"""Every imperfection and a plant truth on (src/amb_plant/scenarios/all_imperfections.yaml): the graph run
(plant_node + controller_node as processes) is bit-identical to the in-process run of the same seed, and
only the plant's parameter file holds the truth.  The in-process run is checked on both paths: per step and the
compiled whole loop."""
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / 'src' / 'amb_plant' / 'scenarios' / 'all_imperfections.yaml'
TRACE_FIELDS = ('step', 'displacement_m', 'true_displacement_m', 'currents_a', 'command_a', 'angle_rad',
                'revolutions', 'speed_hz')


def run_in_process(compiled: bool) -> dict:
    from amb_balancing.closed_loop import run_closed_loop
    from amb_common.profiles import load_profile
    from amb_common.scenario import disturbances_from_mapping, load_scenario
    from amb_controller.core import ControllerCore
    from amb_plant.simulator import PlantSimulator
    sc = load_scenario(str(SCENARIO))
    profile = load_profile(sc.profile)
    plant = PlantSimulator(profile, disturbances_from_mapping(sc.disturbances, profile), seed=sc.seed,
                           initial_state=sc.initial_state, plant_parameters=sc.plant)
    record = run_closed_loop(plant, ControllerCore(profile), int(round(sc.duration_s * profile.control_rate_hz)),
                             compiled=compiled)
    return {key: getattr(record, key) for key in TRACE_FIELDS}


def test_graph_equals_in_process_with_every_imperfection_on(tmp_path, ros_env):
    doc = yaml.safe_load(SCENARIO.read_text())
    trace = tmp_path / 'trace.npz'
    doc['scenario']['plant']['trace_file'] = str(trace)
    path = tmp_path / 'all.yaml'
    path.write_text(yaml.safe_dump(doc))
    run_dir = tmp_path / 'run'
    proc = subprocess.run(['run_scenario', str(path), '--run-dir', str(run_dir), '--timeout-s', '240'],
                          env=ros_env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    graph = dict(np.load(trace))
    # graph == the per-step in-process path == the compiled whole loop (amb_balancing.compiled_loop)
    per_step, compiled = run_in_process(compiled=False), run_in_process(compiled=True)
    for key in TRACE_FIELDS:
        assert np.array_equal(graph[key], per_step[key]), key
        assert np.array_equal(graph[key], compiled[key]), key
    # nothing but the plant is handed the truth, the imperfections or the modes
    files = {p.name: p.read_text() for p in run_dir.glob('*.yaml')}
    plant_files = [n for n in files if 'plant' in n]
    assert plant_files and all('truth' in files[n] for n in plant_files)
    for name, text in files.items():
        if name not in plant_files:
            assert 'truth' not in text and 'imperfections' not in text and 'modes' not in text, name


# the suppression plug-ins and the excitation in the graph, every imperfection on, spun up faster (0.3 s) than the
# PID case above so that the plug-ins (active from 0.9 x 250 Hz) act for half the run
PLUGIN_CONTROLLERS = {
    'zorc+excitation': {'suppression': {'method': 'zorc'},
                        'excitation': {'channel': 'xb', 'amplitude_m': 1.0e-6, 'frequency_hz': [77.0, 301.0]}},
    'crc': {'suppression': {'method': 'crc', 'crc': {'gain': 0.1}}},
    'notch': {'suppression': {'method': 'notch'}},
    'lms': {'suppression': {'method': 'lms', 'lms': {'variant': 'eq17'}}},
}


def plugin_in_process(path: Path, compiled: bool) -> dict:
    from amb_balancing.closed_loop import run_closed_loop
    from amb_common.profiles import load_profile
    from amb_common.scenario import disturbances_from_mapping, load_scenario
    from amb_controller.core import ControllerCore
    from amb_controller.registry import own_parameters, plugin_registry
    from amb_plant.simulator import PlantSimulator
    sc = load_scenario(str(path))
    profile = load_profile(sc.profile)
    plant_params = {k: v for k, v in sc.plant.items() if k != 'trace_file'}
    plant = PlantSimulator(profile, disturbances_from_mapping(sc.disturbances, profile), seed=sc.seed,
                           initial_state=sc.initial_state, plant_parameters=plant_params)
    core = ControllerCore(profile)
    for defaults, build, enabled in plugin_registry():      # as controller_node._install_plugins
        if enabled(sc.controller):
            errors, commands = build(profile, own_parameters(defaults, sc.controller))
            core.error_plugins += list(errors)
            core.command_plugins += list(commands)
    record = run_closed_loop(plant, core, int(round(sc.duration_s * profile.control_rate_hz)), compiled=compiled)
    return {key: getattr(record, key) for key in TRACE_FIELDS + PULSE_FIELDS}


PULSE_FIELDS = ('pulse_count', 'last_pulse_step')


def run_three_ways(tmp_path, ros_env, doc, case, controller):
    """The scenario ``doc`` with ``controller``, 0.3 s of a run-up to 250 Hz: run as a graph (run_scenario, the
    plant's trace), then in-process per step and compiled.  Returns (scenario path, graph, per-step, compiled)."""
    sc = doc['scenario']
    sc['duration_s'] = 0.3
    sc['disturbances']['speed'] = {'times_s': [0.0, 0.08, 0.16], 'speeds_hz': [0.0, 0.0, 250.0]}
    sc['controller'] = controller
    trace = tmp_path / 'trace.npz'
    sc['plant']['trace_file'] = str(trace)
    path = tmp_path / f'{case}.yaml'
    path.write_text(yaml.safe_dump(doc))
    proc = subprocess.run(['run_scenario', str(path), '--run-dir', str(tmp_path / 'run'), '--timeout-s', '240'],
                          env=ros_env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return path, dict(np.load(trace)), plugin_in_process(path, compiled=False), plugin_in_process(path, compiled=True)


@pytest.mark.parametrize('case', list(PLUGIN_CONTROLLERS))
def test_graph_equals_both_in_process_paths_for_every_plugin(tmp_path, ros_env, case):
    doc = yaml.safe_load(SCENARIO.read_text())
    sc = doc['scenario']
    path, graph, per_step, compiled = run_three_ways(tmp_path, ros_env, doc, case, PLUGIN_CONTROLLERS[case])
    for key in TRACE_FIELDS:
        assert np.array_equal(graph[key], per_step[key]), key
        assert np.array_equal(graph[key], compiled[key]), key
    sc['controller'] = {}
    path.write_text(yaml.safe_dump(doc))
    bare = plugin_in_process(path, compiled=True)
    assert not np.array_equal(bare['command_a'], compiled['command_a'])     # the plug-in acted


# the declared angle sensors with their jitter on (amb_common.angle_sensing), every imperfection on, under ZORC on the
# sensed angle and CRC on the set-speed timing
SENSORS = {
    'encoder+zorc': ({'kind': 'encoder', 'counts_per_rev': 360, 'speed_window_s': 0.004, 'edge_jitter_s': 2.0e-6},
                     {'suppression': {'method': 'zorc'}}),
    'keyphasor+zorc': ({'kind': 'keyphasor', 'pulse_angle_deg': 30.0, 'pulse_jitter_s': 3.0e-6,
                        'average_revolutions': 2, 'min_speed_hz': 20.0}, {'suppression': {'method': 'zorc'}}),
    'keyphasor+crc@set_speed': ({'kind': 'keyphasor', 'min_speed_hz': 20.0},
                                {'suppression': {'method': 'crc', 'timing': 'set_speed', 'set_speed_hz': 250.0,
                                                 'crc': {'gain': 0.1}}}),
}


@pytest.mark.parametrize('case', list(SENSORS))
def test_graph_equals_both_in_process_paths_with_the_angle_sensors_on(tmp_path, ros_env, case):
    """What the plant publishes (the sensor's reading) and what the controller decodes from it are the same in the
    graph, per step in-process and in the compiled loop, bit for bit, jitter draws included."""
    from amb_common.angle_sensing import AngleReader, angle_sensor_of
    from amb_common.profiles import load_profile, read_parameter_file
    sensor, controller = SENSORS[case]
    doc = yaml.safe_load(SCENARIO.read_text())
    sc = doc['scenario']
    base = load_profile(sc['profile'])
    rig = {k: v for k, v in read_parameter_file(base.source_path).items() if not k.startswith('angle_sensor.')}
    profile_doc = {'/**': {'ros__parameters': {**rig, **{f'angle_sensor.{k}': v for k, v in sensor.items()}}}}
    profile_path = tmp_path / 'sensed.yaml'
    profile_path.write_text(yaml.safe_dump(profile_doc))
    sc['profile'] = str(profile_path)
    path, graph, per_step, compiled = run_three_ways(tmp_path, ros_env, doc, case, controller)
    # the plant's reading, decoded as the controller decodes it (for an encoder the reading itself)
    reader = AngleReader(angle_sensor_of(load_profile(str(profile_path))))
    decoded = dict(zip(('angle_rad', 'revolutions', 'speed_hz'),
                       reader.record(graph['angle_rad'], graph['revolutions'], graph['speed_hz'], graph['step'],
                                     graph['pulse_count'], graph['last_pulse_step'])))
    graph.update(decoded)
    for key in TRACE_FIELDS + PULSE_FIELDS:
        assert np.array_equal(graph[key], per_step[key]), key
        assert np.array_equal(graph[key], compiled[key]), key
    assert graph['pulse_count'][-1] > 20              # the sensor's pulses were there and counted
