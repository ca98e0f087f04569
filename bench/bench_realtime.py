"""What real-time mode sustains on this machine: plant_node paced by the wall clock, controller_node answering.

For each control rate, one ``run_scenario`` run with ``plant: {realtime: true}`` (rotor centred, no gravity,
so the physics stays quiet whatever the deadlines do) and the plant's counters: deadline misses (no command
for step k by the end of its period), late commands, loop overruns (the plant itself a period behind).
A rate is sustained when the miss rate stays within the scenario default of 1 % (amb_common.scenario).

    python bench/bench_realtime.py [--rates 250,500,1000,2000,5000,12500] [--steps 2000]
"""
from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

from amb_common import cli


def realtime_run(rate_hz: float, steps: int, env: dict) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        rig = {'control_rate_hz': rate_hz, 'rated_speed_hz': min(400.0, 0.2 * rate_hz)}
        doc = {'scenario': {'name': f'realtime_{rate_hz:g}', 'profile': 'thesis_compressor',
                            'duration_s': steps / rate_hz, 'seed': 0, 'initial_state': 'centred',
                            'plant': {'realtime': True, 'gravity_m_s2': 0.0, **rig}, 'controller': dict(rig)}}
        path = Path(tmp) / 'rt.yaml'
        path.write_text(yaml.safe_dump(doc))
        result = Path(tmp) / 'result.json'
        subprocess.run(['run_scenario', str(path), '--run-dir', str(Path(tmp) / 'run'), '--json', str(result)],
                       env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=600)
        return json.loads(result.read_text())


@cli.command('bench_realtime')
def main() -> int:
    parser = cli.ArgumentParser(prog='bench_realtime', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--rates', default='250,500,1000,2000,5000,12500', help='control rates [Hz]')
    parser.add_argument('--steps', type=int, default=2000, help='steps per run')
    args = parser.parse_args()
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(150, 199)), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    print(f'real-time mode, {args.steps} steps per rate (load average {os.getloadavg()[0]:.1f} on '
          f'{os.cpu_count()} cores)')
    print('| rate [Hz] | deadline misses | miss rate | late commands | overruns | outcome |')
    print('| --- | --- | --- | --- | --- | --- |')
    for rate in (float(r) for r in args.rates.split(',')):
        result = realtime_run(rate, args.steps, env)
        s = result['summary']
        print(f"| {rate:g} | {s.get('deadline_misses')} | {100 * (s.get('deadline_miss_rate') or 0):.2f} % | "
              f"{s.get('late_commands')} | {s.get('realtime_overruns')} | {result['outcome']} |", flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
