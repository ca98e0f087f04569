"""The plant tells the truth in the graph: the issue's 20 g / 250 Hz run and a diverging run.

With the old plant the 20 g run went 0.46 mm into the 0.25 mm clearance while the report said
"touchdowns after lift-off 0" (the log held two), "max coil current 3.934 A" (the current ADC's full
scale) and "saturation events 0" (the PID clips its own output); a divergence had no guard at all.
"""
import json
import re
import subprocess
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.ros

CLEARANCE_M = 2.5e-4    # thesis_compressor's backup clearance


def scenario(name: str, disturbances: dict, duration_s: float, expect: dict) -> dict:
    return {'scenario': {'name': name, 'profile': 'thesis_compressor', 'duration_s': duration_s, 'seed': 1,
                         'initial_state': 'resting', 'disturbances': disturbances, 'expect': expect}}


def run(tmp_path: Path, doc: dict, env: dict):
    path = tmp_path / f'{doc["scenario"]["name"]}.yaml'
    path.write_text(yaml.safe_dump(doc))
    run_dir = tmp_path / doc['scenario']['name']
    result_file = tmp_path / f'{doc["scenario"]["name"]}.json'
    proc = subprocess.run(['run_scenario', str(path), '--run-dir', str(run_dir), '--json', str(result_file),
                           '--timeout-s', '240'], env=env, capture_output=True, text=True, timeout=300)
    result = json.loads(result_file.read_text()) if result_file.exists() else {}
    return proc, result, (run_dir / 'plant_node.log').read_text(errors='replace')


def test_a_20_g_unbalance_at_250_hz_is_reported_as_it_happened(tmp_path, ros_env):
    masses = [{'plane': 'A', 'mass_kg': 20.0e-3, 'angle_deg': 30.0},
              {'plane': 'B', 'mass_kg': 250.0e-6, 'angle_deg': 200.0}]
    doc = scenario('twenty_grams', {'masses': masses,
                                    'speed': {'times_s': [0.0, 0.3, 0.8], 'speeds_hz': [0.0, 0.0, 250.0]}}, 1.0,
                   {'touchdown': True})
    proc, result, log = run(tmp_path, doc, ros_env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    summary = result['summary']
    logged = re.findall(r'step (\d+): rotor touched the backup bearing at (\w)', log)
    assert summary['touchdowns'] == len(logged) > 0
    assert [[int(k), plane] for k, plane in logged] == summary['touchdown_events']
    assert 0.0 < summary['max_penetration_m'] < 0.2 * CLEARANCE_M
    assert summary['saturation_events'] > 0 and summary['saturated_steps'] > 0
    assert summary['max_abs_current_while_spinning_a'] > 5.9          # the true current, at the 6 A limit
    assert summary['current_adc_clipped_steps'] > 0
    report = proc.stdout
    assert f'| touchdowns (every start of contact with a retainer) | {len(logged)} (' in report
    assert 'the current ADC clipped at 3.934 A' in report
    assert not summary['diverged']
    assert result['outcome'] == 'touched down'


def test_a_diverging_plant_ends_the_run_with_a_failure(tmp_path, ros_env):
    """500 g on plane A, spun up to 800 Hz: near 550 Hz its 150 kN push the rotor through the retainer to
    the magnet's poles (the 7009 pair's Hertz contact holds 200 g to 800 Hz, 126 kN, at 94 % of the clearance).
    plant_node publishes a diverged event, writes diverged into its summary and exits
    5; the outcome is 'diverged' (not a failed node), the runner exits non-zero unless the scenario expects
    it, and the report says why."""
    for expect, code in (({}, 1), ({'divergence': True}, 0)):
        disturbances = {'masses': [{'plane': 'A', 'mass_kg': 0.5, 'angle_deg': 0.0}],
                         'speed': {'times_s': [0.0, 0.05, 0.25], 'speeds_hz': [0.0, 0.0, 800.0]}}
        proc, result, log = run(tmp_path, scenario(f'diverging_{code}', disturbances, 0.3, expect), ros_env)
        assert proc.returncode == code, proc.stdout + proc.stderr
        assert result['outcome'] == 'diverged'
    assert result['exit_codes']['plant_node'] == 5
    summary = result['summary']
    assert summary['diverged'] and 'radial air gap' in summary['divergence_reason']
    assert 0.15 < summary['divergence_time_s'] < 0.25 and summary['steps'] < 0.25 * 12500
    assert 'the plant diverged, the run ends' in log
    assert "DIVERGED (the plant's guard ended the run)" in proc.stdout
