"""What real-time mode sustains on this machine: plant_node paced by the wall clock, controller_node answering.

For each control rate, ``--repeats`` runs of ``run_scenario`` with ``plant: {realtime: true}`` (rotor centred, no
gravity, so the physics stays quiet whatever the deadlines do), both nodes tracing every step
(``realtime_trace_file``, amb_common.realtime: CLOCK_MONOTONIC stamps of the plant's publish, the controller's
take, the command's publish, the plant's take, the deadline) and the controller without GC (``realtime_no_gc``).
Per run: deadline misses (no command for step k by the end of its period), late commands, loop overruns (the plant
a whole period behind); p50 / p99 / p99.9 / max of the round trip (plant publish to plant take) and of the
deadline slack (deadline minus plant take; negative: late), and where the round trip goes (the controller's
wake-up, its compute, the return); the 1-minute load average over the run (os.getloadavg; the machine may be
shared: the figures are stated beside it).  Then the highest rate whose every repeat holds <= ``--max-miss``
misses, by bisection between the highest grid rate that holds and the lowest that does not.

    python bench/bench_realtime.py [--rates 500,1000,2000] [--steps 2000] [--repeats 5] [--json F] [--plot F.png]
"""
from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from amb_common import cli, realtime
from amb_common.reporting import write_json

PERCENTILES = (0.1, 1.0, 50.0, 99.0, 99.9)     # the low ones for the slack (its bad tail is the low end)


def _quantiles(values: np.ndarray) -> dict:
    values = values[np.isfinite(values)]
    if not len(values):
        return {'n': 0}
    p01, p1, p50, p99, p999 = np.percentile(values, PERCENTILES)
    return {'min': float(values.min()), 'p0.1': float(p01), 'p1': float(p1), 'p50': float(p50), 'p99': float(p99),
            'p99.9': float(p999), 'max': float(values.max()), 'n': len(values)}


def realtime_run(rate_hz: float, steps: int, env: dict, priority: int = 0, gc_off: bool = True) -> dict:
    """One traced run at ``rate_hz``: the plant's counters, the latency figures, the load, the round trips."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        rig = {'control_rate_hz': rate_hz, 'rated_speed_hz': min(400.0, 0.2 * rate_hz)}
        plant_trace, controller_trace = tmp / 'plant_times.npz', tmp / 'controller_times.npz'
        doc = {'scenario': {'name': f'realtime_{rate_hz:g}', 'profile': 'thesis_compressor',
                            'duration_s': steps / rate_hz, 'seed': 0, 'initial_state': 'centred',
                            'plant': {'realtime': True, 'gravity_m_s2': 0.0, 'realtime_trace_file': str(plant_trace),
                                      'realtime_priority': priority, **rig},
                            'controller': {'realtime_no_gc': gc_off, 'realtime_trace_file': str(controller_trace),
                                           'realtime_priority': priority, **rig}}}
        path = tmp / 'rt.yaml'
        path.write_text(yaml.safe_dump(doc))
        result = tmp / 'result.json'
        t0 = time.monotonic()
        proc = subprocess.run(['run_scenario', str(path), '--run-dir', str(tmp / 'run'), '--json', str(result)],
                              env=env, capture_output=True, text=True, timeout=900)
        load = os.getloadavg()[0]
        if not result.exists() or not plant_trace.exists():
            # the run did not get going (a rate the profile refuses, a start-up failure): it does not hold
            lines = (proc.stderr or proc.stdout).strip().splitlines()
            return {'rate_hz': rate_hz, 'steps': steps, 'outcome': f'failed (exit {proc.returncode})',
                    'error': lines[-1] if lines else '', 'deadline_misses': None, 'miss_rate': None,
                    'late_commands': None, 'overruns': None, 'load_1min': load, 'wall_s': time.monotonic() - t0,
                    '_round_trip_s': np.array([])}
        document = json.loads(result.read_text())
        s = document['summary']
        with np.load(plant_trace) as p:
            plant = {k: p[k] for k in p.files}
        controller = None
        if controller_trace.exists():
            with np.load(controller_trace) as c:
                controller = {k: c[k] for k in c.files}
        spans = realtime.latency_figures(realtime.join_traces(plant, controller))
    return {'rate_hz': rate_hz, 'steps': steps, 'outcome': document['outcome'],
            'deadline_misses': s.get('deadline_misses'), 'miss_rate': s.get('deadline_miss_rate'),
            'late_commands': s.get('late_commands'), 'overruns': s.get('realtime_overruns'),
            'load_1min': load, 'wall_s': time.monotonic() - t0,
            **{name: _quantiles(values) for name, values in spans.items()},
            '_round_trip_s': spans['round_trip_s']}


def holds(runs: list[dict], max_miss: float) -> bool:
    return all(r['miss_rate'] is not None and r['miss_rate'] <= max_miss and r['outcome'] != 'tripped' for r in runs)


def spread(runs: list[dict], key: str) -> dict:
    values = [r[key] for r in runs if r[key] is not None]
    return {'min': min(values), 'median': float(np.median(values)), 'max': max(values)} if values else {}


def plot_histograms(path: str, by_rate: dict[float, list[dict]]) -> None:
    plt = cli.pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for rate, runs in sorted(by_rate.items()):
        pooled = np.concatenate([r['_round_trip_s'] for r in runs]) * 1e6
        pooled = pooled[np.isfinite(pooled)]
        if len(pooled):
            bins = np.logspace(np.log10(max(pooled.min(), 1.0)), np.log10(pooled.max() * 1.01), 60)
            _, _, patches = ax.hist(pooled, bins=bins, histtype='step', label=f'{rate:g} Hz (period '
                                    f'{1e6 / rate:.0f} us, dotted)')
            ax.axvline(1e6 / rate, linestyle=':', linewidth=0.8, color=patches[0].get_edgecolor())
    ax.set_xscale('log')
    ax.set_yscale('log')
    ax.set_xlabel('round trip, plant publish to plant take [us]')
    ax.set_ylabel('steps')
    ax.set_title(f'real-time round trip (load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)')
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def _us(q: dict, key: str) -> str:
    return '-' if q.get(key) is None else f'{q[key] * 1e6:.0f}'


@cli.command('bench_realtime')
def main(argv=None) -> int:
    parser = cli.ArgumentParser(prog='bench_realtime', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--rates', default='500,1000,2000', help='control rates of the grid [Hz]')
    parser.add_argument('--steps', type=int, default=2000, help='steps per run')
    parser.add_argument('--repeats', type=int, default=5, help='runs per grid rate')
    parser.add_argument('--max-miss', type=float, default=0.01, help='a rate holds when every repeat misses <= this')
    parser.add_argument('--bisect', type=int, default=3, help='bisection probes between the grid rates (1 run each)')
    parser.add_argument('--priority', type=int, default=0, help='realtime_priority of both nodes (SCHED_FIFO; 0 off)')
    parser.add_argument('--controller-gc', action='store_true', help='leave the controller its GC (a comparison)')
    parser.add_argument('--min-rate', type=float, default=250.0,
                        help='the bisection\'s lower end when no grid rate holds [Hz]')
    parser.add_argument('--json', help='write the figures here')
    parser.add_argument('--plot', help='write the round-trip histogram here (.png)')
    args = parser.parse_args(argv)
    if args.steps < 10 or args.repeats < 1:
        parser.error('--steps must be >= 10 and --repeats >= 1')
    rates = sorted(float(r) for r in args.rates.split(','))
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(150, 199)), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    load_before = os.getloadavg()
    print(f'real-time mode, {args.steps} steps per run, {args.repeats} repeats (load average {load_before[0]:.1f} '
          f'on {os.cpu_count()} cores before)')
    print('| rate [Hz] | run | misses | miss rate | late | overruns | round trip p50/p99/p99.9/max [us] | '
          'slack p50/p1/p0.1/min [us] | controller wake p50/p99 [us] | compute p99 | return p99 | plant lateness '
          'p50/p99 [us] | load |')
    print('| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |')
    by_rate: dict[float, list[dict]] = {}

    def measure(rate: float, label: str) -> dict:
        r = realtime_run(rate, args.steps, env, priority=args.priority, gc_off=not args.controller_gc)
        by_rate.setdefault(rate, []).append(r)
        if r['miss_rate'] is None:
            print(f"| {rate:g} | {label} | {r['outcome']}: {r.get('error', '')} | | | | | | | | | | "
                  f"{r['load_1min']:.1f} |", flush=True)
            return r
        rt, sl, wake, late = r['round_trip_s'], r['slack_s'], r['controller_wake_s'], r['plant_lateness_s']
        print(f"| {rate:g} | {label} | {r['deadline_misses']} | {100 * (r['miss_rate'] or 0):.2f} % | "
              f"{r['late_commands']} | {r['overruns']} | {_us(rt, 'p50')}/{_us(rt, 'p99')}/{_us(rt, 'p99.9')}/"
              f"{_us(rt, 'max')} | {_us(sl, 'p50')}/{_us(sl, 'p1')}/{_us(sl, 'p0.1')}/{_us(sl, 'min')} | "
              f"{_us(wake, 'p50')}/{_us(wake, 'p99')} | {_us(r['controller_compute_s'], 'p99')} | "
              f"{_us(r['command_return_s'], 'p99')} | {_us(late, 'p50')}/{_us(late, 'p99')} | "
              f"{r['load_1min']:.1f} |", flush=True)
        return r

    for rate in rates:
        for i in range(args.repeats):
            measure(rate, str(i + 1))
    held = [rate for rate in rates if holds(by_rate[rate], args.max_miss)]
    failed = [rate for rate in rates if rate not in held]
    low = max(held) if held else None
    high = min((rate for rate in failed if low is None or rate > low), default=None)
    probes = []
    if low is None and args.bisect > 0 and args.min_rate < rates[0]:     # nothing held: does the bottom?
        ok = holds([measure(args.min_rate, 'bisect')], args.max_miss)
        probes.append({'rate_hz': args.min_rate, 'holds': ok})
        low = args.min_rate if ok else None
    if low is not None and high is not None:
        for _ in range(args.bisect):
            mid = float(round(0.5 * (low + high)))
            if mid in (low, high):
                break
            ok = holds([measure(mid, 'bisect')], args.max_miss)
            probes.append({'rate_hz': mid, 'holds': ok})
            low, high = (mid, high) if ok else (low, mid)
    summary = {
        'load_average_before': list(load_before), 'load_average_after': list(os.getloadavg()),
        'cpu_count': os.cpu_count(), 'steps': args.steps, 'repeats': args.repeats, 'max_miss_rate': args.max_miss,
        'absolute_sleep': realtime.ABSOLUTE_SLEEP, 'priority': args.priority, 'controller_gc': args.controller_gc,
        'highest_rate_holding_hz': low, 'lowest_rate_failing_hz': high, 'bisection': probes,
        'rates': [{'rate_hz': rate, 'holds': holds(runs, args.max_miss),
                   'miss_rate': spread(runs, 'miss_rate'), 'late_commands': spread(runs, 'late_commands'),
                   'overruns': spread(runs, 'overruns'), 'load_1min': spread(runs, 'load_1min'),
                   'runs': [{k: v for k, v in r.items() if not k.startswith('_')} for r in runs]}
                  for rate, runs in sorted(by_rate.items())]}
    for row in summary['rates']:
        m = row['miss_rate']
        if not m:
            print(f"{row['rate_hz']:g} Hz: no run completed")
            continue
        print(f"{row['rate_hz']:g} Hz: miss rate {100 * m['min']:.2f}..{100 * m['max']:.2f} % "
              f"(median {100 * m['median']:.2f} %) over {len(row['runs'])} runs, holds: {row['holds']}")
    print(f'highest rate holding <= {100 * args.max_miss:g} % misses: {low} Hz (lowest failing: {high} Hz); '
          f'load average {summary["load_average_after"][0]:.1f} after')
    if args.json:
        write_json(args.json, summary)
    if args.plot:
        plot_histograms(args.plot, by_rate)
    return 0


if __name__ == '__main__':
    sys.exit(main())
