#!/usr/bin/env python3
"""Lock-step rates from one run, side by side:

* the graph: plant_node + controller_node (PID) as separate processes (run_scenario, no recorder);
* the transport's ceiling: a raw rclpy ping-pong with the same messages and QoS (bench_pingpong.py),
  waiting on an rcl wait set as the nodes do (ros_common.LockStepSpinner), and with an executor;
* the in-process simulation (same core classes, no ROS) — goal ≥ 125,000 steps/s (10 × real time).

    python bench/bench_lockstep.py [--graph-steps 6000] [--inprocess-steps 200000] [--repeats 3] [--json F]
    python bench/bench_lockstep.py --variants msg,raw,raw+wake --repeats 5 --inprocess-steps 0

The machine is shared: the ceiling is measured right before each graph run and the ratio is taken per
pair; the median and the spread (min..max) over the repeats are reported.  ``--variants`` runs the graph
once per repeat for each named variant of the node shells' transport (``AMB_GRAPH_VARIANT``, '+'-joined
features: ``raw`` CDR bytes, ``wake`` the controller sleeps on amb/displacement only, ``events`` rclpy's
EventsExecutor; ``msg`` is none of them); the first is the one the JSON's top-level keys report.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from amb_common import cli

ROOT = Path(__file__).resolve().parent.parent


def in_process_rate(steps: int) -> float:
    from amb_balancing.closed_loop import run_closed_loop
    from amb_controller.core import ControllerCore
    from amb_common.profiles import load_profile
    from amb_common.scenario import disturbances_from_mapping, load_scenario
    from amb_plant.simulator import PlantSimulator

    scenario = load_scenario(str(ROOT / 'src/amb_plant/scenarios/default.yaml'))
    profile = load_profile(scenario.profile)
    disturbances = scenario.disturbances

    def fresh():
        return (PlantSimulator(profile, disturbances_from_mapping(disturbances, profile)), ControllerCore(profile))

    run_closed_loop(*fresh(), 2000, record=False)       # compile / load the kernels
    plant, controller = fresh()
    start = time.perf_counter()
    run_closed_loop(plant, controller, steps, record=False)
    return steps / (time.perf_counter() - start)


def graph_rate(steps: int, env: dict, variant: str | None = None) -> tuple[float, float]:
    """(steps/s, CPU µs per step of plant_node + controller_node, every thread of each: rclpy, Fast DDS)."""
    with tempfile.TemporaryDirectory() as tmp:
        scenario = yaml.safe_load((ROOT / 'src/amb_plant/scenarios/default.yaml').read_text())
        scenario['scenario']['duration_s'] = steps / 12500.0
        scenario['scenario']['plant'] = {'publish_truth': False}   # the ping-pong's three topics
        path = Path(tmp) / 'bench.yaml'
        path.write_text(yaml.safe_dump(scenario))
        result = Path(tmp) / 'result.json'
        if variant is not None:
            env = dict(env, AMB_GRAPH_VARIANT='' if variant == 'msg' else variant.replace('+', ','))
        subprocess.run(['run_scenario', str(path), '--run-dir', str(Path(tmp) / 'run'), '--json', str(result)],
                       env=env, check=True, stdout=subprocess.DEVNULL)
        summary = json.loads(result.read_text())['summary']
        log = (Path(tmp) / 'run' / 'controller_node.log').read_text()
        controller_us = float(log.rsplit(' us of CPU per step', 1)[0].rsplit(' ', 1)[1])
        return summary['steps_per_s'], 1e6 * summary['cpu_time_s'] / summary['steps'] + controller_us


def pingpong_rates(steps: int, env: dict, variants: str = 'waitset,executor') -> dict[str, float]:
    """steps/s of bench_pingpong's variants that wait the way a node can: executor and wait set; and
    ``<variant>_cpu_us``, the CPU µs per step of its two processes."""
    proc = subprocess.run([sys.executable, str(ROOT / 'bench/bench_pingpong.py'), '--variants', variants,
                           '-n', str(steps)], env=env, capture_output=True, text=True)
    rates = {}
    for line in proc.stdout.splitlines():
        fields = line.split()
        if len(fields) >= 5 and fields[0] in ('waitset', 'executor') and fields[4].isdigit():
            rates[fields[0]] = float(fields[4])
            rates[f'{fields[0]}_cpu_us'] = float(fields[9]) + float(fields[10])
    return rates


def spread(values: list[float]) -> dict:
    return {'median': statistics.median(values), 'min': min(values), 'max': max(values), 'runs': values}


@cli.command('bench_lockstep')
def main() -> int:
    parser = cli.ArgumentParser(prog='bench_lockstep', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--graph-steps', type=int, default=6000)
    parser.add_argument('--pingpong-steps', type=int, default=5000)
    parser.add_argument('--inprocess-steps', type=int, default=200000, help='0: skip the in-process figure')
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--variants', default=None,
                        help="comma list of graph variants ('msg', 'raw', 'raw+wake', 'events', ...); "
                             'default: the node shells as they are')
    parser.add_argument('--executor-pingpong', action='store_true',
                        help='also time the ping-pong with SingleThreadedExecutor.spin_once (every repeat)')
    parser.add_argument('--json', type=Path, default=None, help='write the figures here')
    args = parser.parse_args()
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(150, 199)), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.pop('AMB_GRAPH_VARIANT', None)
    variants = [v.strip() for v in args.variants.split(',')] if args.variants else [None]
    names = ['nodes' if v is None else v for v in variants]
    inproc = in_process_rate(args.inprocess_steps) if args.inprocess_steps > 0 else None
    ceilings, executors, ceiling_cpus = [], [], []
    cpus: dict[str, list[float]] = {n: [] for n in names}
    graphs: dict[str, list[float]] = {n: [] for n in names}
    ratios: dict[str, list[float]] = {n: [] for n in names}
    for repeat in range(args.repeats):
        for name, variant in zip(names, variants):
            # the ceiling right before each graph run: the other engineers' load changes within minutes
            rates = pingpong_rates(args.pingpong_steps, env,
                                   'waitset,executor' if args.executor_pingpong else 'waitset')
            ceiling = rates.get('waitset', float('nan'))
            ceilings.append(ceiling)
            ceiling_cpus.append(rates.get('waitset_cpu_us', float('nan')))
            if 'executor' in rates:
                executors.append(rates['executor'])
            graph, cpu = graph_rate(args.graph_steps, env, variant)
            graphs[name].append(graph)
            cpus[name].append(cpu)
            ratios[name].append(graph / ceiling)
            print(f'repeat {repeat + 1}/{args.repeats}: ceiling {ceiling:,.0f}, {name} {graph:,.0f} steps/s '
                  f'({graph / ceiling:.2f}); CPU per step {ceiling_cpus[-1]:.0f} / {cpu:.0f} us, load '
                  f'{os.getloadavg()[0]:.1f}', flush=True)
    ceiling = statistics.median(ceilings)
    print('| measurement (median over repeats, min..max) | steps/s | vs ceiling (per repeat) |')
    print('| --- | --- | --- |')
    print(f'| raw rclpy ping-pong, same messages and QoS, rcl wait set (the ceiling) | {ceiling:,.0f} '
          f'({min(ceilings):,.0f}..{max(ceilings):,.0f}) | 1.00 |')
    if executors:
        ex = statistics.median(executors)
        print(f'| raw rclpy ping-pong, SingleThreadedExecutor.spin_once | {ex:,.0f} | {ex / ceiling:.2f} |')
    for name in names:
        g, r = spread(graphs[name]), spread(ratios[name])
        print(f'| lock-step graph, plant_node + controller_node (PID), {name} | {g["median"]:,.0f} '
              f'({g["min"]:,.0f}..{g["max"]:,.0f}) | {r["median"]:.2f} ({r["min"]:.2f}..{r["max"]:.2f}) '
              f'(goal >= 0.80) |')
    print('\nCPU per step, both processes with all their threads (median, min..max; less sensitive to the load):')
    c = spread(ceiling_cpus)
    print(f'  ceiling ping-pong: {c["median"]:.0f} us ({c["min"]:.0f}..{c["max"]:.0f})')
    for name in names:
        c = spread(cpus[name])
        print(f'  graph, {name}: {c["median"]:.0f} us ({c["min"]:.0f}..{c["max"]:.0f})')
    if inproc is not None:
        print(f'| in-process closed loop, same core classes | {inproc:,.0f} | {inproc / 12500.0:.1f} x real time '
              f'(goal >= 10 x: 125,000) |')
    if args.json is not None:
        first = names[0]
        result = {'graph_steps_per_s': statistics.median(graphs[first]), 'ceiling_steps_per_s': ceiling,
                  'ratio': statistics.median(ratios[first]), 'goal_ratio': 0.8,
                  'goal_met': statistics.median(ratios[first]) >= 0.8, 'repeats': args.repeats,
                  'ceiling': spread(ceilings), 'load_average': os.getloadavg(),
                  'ceiling_cpu_us_per_step': spread(ceiling_cpus),
                  'variants': {n: {'graph_steps_per_s': spread(graphs[n]), 'ratio': spread(ratios[n]),
                                   'cpu_us_per_step': spread(cpus[n])} for n in names},
                  'in_process_steps_per_s': inproc}
        cli.write_json(args.json, result)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
