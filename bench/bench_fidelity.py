#!/usr/bin/env python3
"""Cost of the imperfections: the in-process closed loop (PID, thesis compressor at 250 Hz), ideal plant
versus every imperfection and a plant truth on (src/amb_plant/scenarios/all_imperfections.yaml), from
the same run, interleaved so that machine load hits both alike.  Goal: at most 1.5 × the ideal cost.

    python bench/bench_fidelity.py [--steps 50000] [--repeats 5] [--json out.json]
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from amb_common import cli

ROOT = Path(__file__).resolve().parent.parent
GOAL_RATIO = 1.5


def make_loop(all_on: bool):
    from amb_balancing.closed_loop import run_closed_loop
    from amb_common.profiles import load_profile
    from amb_common.scenario import disturbances_from_mapping, load_scenario
    from amb_controller.core import ControllerCore
    from amb_plant.simulator import PlantSimulator

    scenario = load_scenario(str(ROOT / 'src/amb_plant/scenarios/all_imperfections.yaml'))
    profile = load_profile(scenario.profile)
    disturbances = dict(scenario.disturbances, speed={'times_s': [0.0], 'speeds_hz': [250.0]})

    def run(steps: int) -> float:
        plant = PlantSimulator(profile, disturbances_from_mapping(disturbances, profile), seed=scenario.seed,
                               initial_state='centred', plant_parameters=scenario.plant if all_on else {})
        controller = ControllerCore(profile)
        start = time.perf_counter()
        # the per-step path, which the README's figures are of (bench_inprocess.py times the compiled loop)
        run_closed_loop(plant, controller, steps, record=False, compiled=False)
        return (time.perf_counter() - start) / steps
    return run


@cli.command('bench_fidelity')
def main(argv=None) -> int:
    parser = cli.ArgumentParser(prog='bench_fidelity', description=__doc__.split('\n')[0])
    parser.add_argument('--steps', type=cli.positive_int, default=50000)
    parser.add_argument('--repeats', type=cli.positive_int, default=5)
    parser.add_argument('--json', default=None)
    args = parser.parse_args(argv)
    if args.steps < 1000:
        parser.error(f'argument --steps: must be >= 1000, got {args.steps}')
    ideal, full = make_loop(False), make_loop(True)
    ideal(2000)
    full(2000)                 # compile / load the kernels, discretise once
    ideal_s, full_s = [], []
    for _ in range(args.repeats):
        ideal_s.append(ideal(args.steps))
        full_s.append(full(args.steps))
    best_ideal, best_full = min(ideal_s), min(full_s)
    ratio = best_full / best_ideal
    print(f'in-process closed loop, {args.steps} steps x {args.repeats} (best of each):')
    print(f'  ideal plant:            {best_ideal * 1e6:8.2f} us/step  ({1 / best_ideal:9.0f} steps/s)')
    print(f'  every imperfection on:  {best_full * 1e6:8.2f} us/step  ({1 / best_full:9.0f} steps/s)')
    print(f'  ratio {ratio:.3f} (goal <= {GOAL_RATIO})  {"ok" if ratio <= GOAL_RATIO else "ABOVE GOAL"}')
    if args.json:
        cli.write_json(args.json, {'steps': args.steps, 'repeats': args.repeats,
                                   'ideal_us_per_step': best_ideal * 1e6, 'all_on_us_per_step': best_full * 1e6,
                                   'ratio': ratio, 'goal_ratio': GOAL_RATIO})
    return 0 if ratio <= GOAL_RATIO else 1


if __name__ == '__main__':
    sys.exit(main())
