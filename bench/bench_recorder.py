"""Benchmark: recorder_node sustained write rate (zero loss) and `analyze` read throughput.

Run (after `make setup`)::

    source env.sh && python bench/bench_recorder.py [--steps 20000] [--window 2000]

1. Starts recorder_node and the fake plant of test/test_recorder_graph.py (5 per-step topics,
   reliable KEEP_ALL) on a private ROS domain; reports the publisher's rate, the recorder's
   sustained write rate (messages / span of receive times in the bag) and whether every step
   arrived (zero loss). Done once with the flow-control window and once without (full speed).
2. On the recorded bag: ``analyze_bag`` throughput (messages/s) next to a bare rosbags
   ``AnyReader`` read (raw iteration, and iteration + ``deserialize``) of the same bag.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from amb_common import cli

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'src' / 'amb_balancing'))
FAKE_PLANT = ROOT / 'test' / 'test_recorder_graph.py'
STEP_TOPICS = ('amb/rotor_angle', 'amb/displacement', 'amb/coil_currents', 'amb/true_displacement',
               'amb/current_command')


def record(steps: int, window: int, tmp: Path, env: dict) -> dict:
    from amb_common import bag_io

    bag = tmp / f'rec_w{window}'
    rec = subprocess.Popen(['recorder_node', '--ros-args', '-p', f'output_dir:={bag}'], env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                           start_new_session=True)
    pub = subprocess.run([sys.executable, str(FAKE_PLANT), 'publish', str(steps), str(window)],
                         env=env, capture_output=True, text=True, timeout=600)
    lines = pub.stdout.strip().splitlines()
    stats = json.loads(lines[-1]) if lines and lines[-1].startswith('{') else {}
    rec.send_signal(signal.SIGINT)
    log, _ = rec.communicate(timeout=60)
    if pub.returncode != 0:
        return {'window': window, 'steps': steps, 'failed': stats.get('failed_at_step', '?'),
                'error': stats.get('error', pub.stderr[-300:]),
                'publisher_msgs_per_s': stats.get('msgs_per_s', float('nan'))}
    d = bag_io.read_bag(bag, progress=False)
    complete = all(len(d[t]) == steps and np.array_equal(d[t]['step'], np.arange(steps))
                   for t in STEP_TOPICS)
    lt = np.concatenate([d[t].log_time_ns for t in STEP_TOPICS])
    span = (lt.max() - lt.min()) * 1e-9
    n = sum(len(d[t]) for t in STEP_TOPICS)
    return {'window': window, 'steps': steps, 'publisher_msgs_per_s': stats['msgs_per_s'],
            'recorder_msgs_per_s': n / span, 'recorded': n, 'expected': steps * len(STEP_TOPICS),
            'zero_loss': bool(complete) and 'STEP GAP' not in log, 'recorder_rc': rec.returncode,
            'bag': str(bag)}


def read_speed(bag: Path, repeats: int = 3) -> dict:
    from rosbags.highlevel import AnyReader

    from amb_common import bag_io
    from amb_balancing.analyze import analyze_bag

    ts = bag_io.amb_typestore()
    best = {'raw': 1e9, 'deser': 1e9, 'read_bag': 1e9, 'analyze': 1e9}
    n = 0
    for _ in range(repeats):
        t0 = time.perf_counter()
        with AnyReader([bag], default_typestore=ts) as r:
            n = sum(1 for _ in r.messages())
        best['raw'] = min(best['raw'], time.perf_counter() - t0)
        t0 = time.perf_counter()
        with AnyReader([bag], default_typestore=ts) as r:
            for c, _, raw in r.messages():
                r.deserialize(raw, c.msgtype)
        best['deser'] = min(best['deser'], time.perf_counter() - t0)
        t0 = time.perf_counter()
        bag_io.read_bag(bag, progress=False)
        best['read_bag'] = min(best['read_bag'], time.perf_counter() - t0)
        t0 = time.perf_counter()
        analyze_bag(bag, harmonics=(1, 3, 5, 7), progress=False)
        best['analyze'] = min(best['analyze'], time.perf_counter() - t0)
    return {'messages': n, **{f'{k}_msgs_per_s': n / v for k, v in best.items()}}


@cli.command('bench_recorder')
def main() -> int:
    ap = cli.ArgumentParser(prog='bench_recorder', description=__doc__.split('\n')[0])
    ap.add_argument('--steps', type=int, default=20000)
    ap.add_argument('--window', type=int, default=2000)
    a = ap.parse_args()
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(150, 230)),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    with tempfile.TemporaryDirectory(prefix='bench_recorder_') as td:
        tmp = Path(td)
        runs = [record(a.steps, a.window, tmp, env), record(a.steps, 0, tmp, env)]
        print('\n## recorder_node (5 per-step topics, reliable KEEP_ALL)\n')
        print('| flow-control window [steps] | publisher [msg/s] | recorder sustained [msg/s] | '
              'recorded / expected | zero loss |')
        print('|---|---|---|---|---|')
        for r in runs:
            if 'failed' in r:
                print(f"| {r['window'] or 'off'} | {r['publisher_msgs_per_s']:,.0f} (until step "
                      f"{r['failed']}) | - | publish failed: {r['error'][:60]} | n/a |")
                continue
            print(f"| {r['window'] or 'off'} | {r['publisher_msgs_per_s']:,.0f} | "
                  f"{r['recorder_msgs_per_s']:,.0f} | {r['recorded']}/{r['expected']} | "
                  f"{'yes' if r['zero_loss'] else 'NO'} |")
        sp = read_speed(Path(runs[0]['bag']))
        print(f"\n## reading the recorded bag ({sp['messages']} messages, best of 3)\n")
        print('| reader | msg/s | × bare AnyReader raw |')
        print('|---|---|---|')
        base = sp['raw_msgs_per_s']
        for k, lab in (('raw', 'AnyReader.messages() raw (bare read)'),
                       ('deser', 'AnyReader + deserialize() every message'),
                       ('read_bag', 'bag_io.read_bag (numpy CDR decode)'),
                       ('analyze', 'analyze_bag (read + harmonics 1,3,5,7 + RMS/orbits)')):
            v = sp[f'{k}_msgs_per_s']
            print(f'| {lab} | {v:,.0f} | {v / base:.2f} |')
        print(json.dumps({'recorder': runs, 'read': sp}), file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
