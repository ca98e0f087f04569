"""Foundation in the graph: plant and controller as separate processes over topics, lock-step exact.

One scenario (lift-off at standstill, fast spin-up to 250 Hz with unbalance, runout and sensor noise)
runs twice in the graph and once in-process; every trace field (displacements, currents, commands, step,
angle, revolutions, speed) must be bit-identical between the three runs.
"""
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

pytestmark = pytest.mark.ros

SCENARIO = {
    'scenario': {
        'name': 'foundation_test',
        'profile': 'thesis_compressor',
        'duration_s': 0.6,
        'seed': 7,
        'initial_state': 'resting',
        'disturbances': {
            'masses': [{'plane': 'A', 'mass_kg': 300.0e-6, 'angle_deg': 30.0},
                       {'plane': 'B', 'mass_kg': 250.0e-6, 'angle_deg': 200.0}],
            'runout': [{'plane': 'A', 'order': 1, 'amplitude_m': 2.0e-6, 'phase_deg': 40.0},
                       {'plane': 'B', 'order': 3, 'amplitude_m': 1.0e-6, 'phase_deg': 100.0}],
            'speed': {'times_s': [0.0, 0.25, 0.45], 'speeds_hz': [0.0, 0.0, 250.0]},
        },
        'plant': {'sensor_noise_m': 2.0e-8},
    }
}


# everything plant_node's trace_file holds: the samples it published and the command it applied, per step
TRACE_FIELDS = ('step', 'displacement_m', 'true_displacement_m', 'currents_a', 'command_a', 'angle_rad',
                'revolutions', 'speed_hz', 'pulse_count', 'last_pulse_step', 'true_speed_hz')


def run_graph(tmp_path: Path, name: str, env: dict) -> tuple[dict, dict]:
    scenario = json.loads(json.dumps(SCENARIO))
    trace = tmp_path / f'{name}.npz'
    scenario['scenario']['plant']['trace_file'] = str(trace)
    path = tmp_path / f'{name}.yaml'
    path.write_text(yaml.safe_dump(scenario))
    result_file = tmp_path / f'{name}.json'
    proc = subprocess.run(['run_scenario', str(path), '--run-dir', str(tmp_path / name), '--json', str(result_file),
                           '--timeout-s', '240'], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert 'lift-off from backup bearing' in proc.stdout     # the report
    return json.loads(result_file.read_text()), dict(np.load(trace))


def run_in_process(compiled: bool = True) -> dict:
    from amb_balancing.closed_loop import run_closed_loop
    from amb_controller.core import ControllerCore
    from amb_common.profiles import load_profile
    from amb_common.scenario import disturbances_from_mapping
    from amb_plant.simulator import PlantSimulator
    sc = SCENARIO['scenario']
    profile = load_profile(sc['profile']).replace(**sc['plant'])
    plant = PlantSimulator(profile, disturbances_from_mapping(sc['disturbances'], profile), seed=sc['seed'])
    record = run_closed_loop(plant, ControllerCore(profile), int(round(sc['duration_s'] * profile.control_rate_hz)),
                             compiled=compiled)
    return {key: getattr(record, key) for key in TRACE_FIELDS}


@pytest.fixture(scope='module')
def graph_runs(tmp_path_factory, install_dir):
    import os
    from amb_common.run_claim import claim_free_domain
    with claim_free_domain('test_graph_foundation') as lock:
        env = dict(os.environ, ROS_DOMAIN_ID=str(lock.domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
        tmp = tmp_path_factory.mktemp('graph')
        first = run_graph(tmp, 'first', env)
        second = run_graph(tmp, 'second', env)
    return first, second


def test_rotor_lifts_off_settles_and_stays_levitated_at_250_hz(graph_runs):
    (result, trace), _ = graph_runs
    summary = result['summary']
    assert result['exit_codes'] == {'plant_node': 0, 'controller_node': 0}
    assert summary['steps'] == 7500 and not summary['interrupted']
    assert summary['liftoff_time_s'] is not None and summary['liftoff_time_s'] < 0.05
    rate = 12500.0
    measured = trace['displacement_m'][:, :4]
    standstill = measured[: int(0.25 * rate)]
    outside = np.flatnonzero(np.max(np.abs(standstill), axis=1) > 5e-6)
    settle_s = (outside[-1] + 1) / rate
    assert settle_s <= 0.2, f'settled only after {settle_s:.3f} s'
    assert summary['settle_time_s'] == pytest.approx(settle_s)
    # levitated through the spin-up and at 250 Hz: no touchdown, far from the 250 um backup clearance
    assert summary['touchdowns_after_liftoff'] == 0
    assert trace['speed_hz'][-1] == pytest.approx(250.0)
    true_after = trace['true_displacement_m'][int(0.25 * rate):, :4]
    assert np.max(np.abs(true_after)) < 50e-6
    at_speed = trace['true_displacement_m'][int(0.45 * rate):, :4]
    assert np.max(np.abs(at_speed)) > 1e-6        # the unbalance is really there: the rotor orbits


def test_graph_equals_in_process_and_repeats_exactly(graph_runs):
    (_, first), (_, second) = graph_runs
    reference = run_in_process()                         # the compiled whole loop
    per_step = run_in_process(compiled=False)
    assert set(first) == set(TRACE_FIELDS)               # a new trace field must be added here
    for key in TRACE_FIELDS:
        assert first[key].shape == reference[key].shape, key
        assert np.array_equal(first[key], reference[key]), key
        assert np.array_equal(first[key], per_step[key]), key
        assert np.array_equal(first[key], second[key]), key
    assert np.array_equal(first['step'], np.arange(7500))
    assert np.ptp(first['revolutions']) > 0 and np.ptp(first['speed_hz']) > 0    # the rotor did spin up


def _realtime_run(tmp_path, env, name, rate_hz=1000.0, expect=None):
    scenario = json.loads(json.dumps(SCENARIO))
    scenario['scenario'].update(duration_s=0.3, initial_state='centred')
    scenario['scenario']['disturbances']['speed'] = {'times_s': [0.0], 'speeds_hz': [0.0]}
    slow = {'control_rate_hz': rate_hz, 'rated_speed_hz': 400.0}
    scenario['scenario']['plant'] = {'realtime': True, 'gravity_m_s2': 0.0, **slow}
    scenario['scenario']['controller'] = dict(slow)
    if expect is not None:
        scenario['scenario']['expect'] = expect
    path = tmp_path / f'{name}.yaml'
    path.write_text(yaml.safe_dump(scenario))
    result_file = tmp_path / f'{name}.json'
    proc = subprocess.run(['run_scenario', str(path), '--run-dir', str(tmp_path / name), '--json', str(result_file)],
                          env=env, capture_output=True, text=True, timeout=120)
    return proc, json.loads(result_file.read_text())


def test_realtime_paced_mode_runs_at_wall_clock_pace(tmp_path, ros_env):
    """Hardware-like mode: steps paced by the wall clock, the latest command held; deadline misses, late
    commands and overruns counted and reported, and the exit code follows the outcome."""
    proc, result = _realtime_run(tmp_path, ros_env, 'rt')     # 1 kHz: a rate Python can pace (if unloaded)
    summary = result['summary']
    assert summary['steps'] == 300
    assert summary['wall_time_s'] >= 0.3 * 0.98          # paced, not free-running
    assert summary['realtime_overruns'] is not None and summary['realtime_overruns'] >= 0
    misses = summary['deadline_misses']
    assert 0 <= misses < 300 and summary['deadline_miss_rate'] == pytest.approx(misses / 300)
    assert summary['late_commands'] >= 0
    assert f'real-time deadlines missed (no command by the end of its step) | {misses} of 300' in proc.stdout
    # the verdict on this (shared, loaded) machine may go either way; the exit code must follow it
    if summary['deadline_miss_rate'] > 0.01:
        assert result['outcome'] == 'deadline missed'
    assert proc.returncode == (0 if result['outcome'] == 'levitated' else 1), proc.stdout + proc.stderr
    assert proc.stdout.rstrip().splitlines()[-1].startswith(f"outcome: {result['outcome']} (")


def test_realtime_run_fails_when_commands_miss_their_deadlines(tmp_path, ros_env):
    """12.5 kHz paced by Python and DDS: most commands come late, so the run fails with 'deadline missed'
    (exit 1)."""
    proc, result = _realtime_run(tmp_path, ros_env, 'rt_fast', rate_hz=12500.0)
    summary = result['summary']
    assert summary['deadline_miss_rate'] > 0.01, summary
    assert result['outcome'] == 'deadline missed' and not result['expected'] and result['exit_code'] == 1
    assert proc.returncode == 1, proc.stdout + proc.stderr
    last = proc.stdout.rstrip().splitlines()[-1]
    assert last.startswith('outcome: deadline missed (') and 'steps without their command by the deadline' in last
