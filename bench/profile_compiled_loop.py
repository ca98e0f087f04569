#!/usr/bin/env python3
"""Where a compiled in-process step goes (issue #15), on bench_inprocess's rig: thesis_rig with its imperfections on,
250 Hz, unbalance and runout, PID / PID + ZORC / PID + cross-feedback.

1. the run's CPU time split into the kernel (compiled_loop.loop_kernel) and the Python it returns to (the noise and
   jitter refills, the per-call packing), with the number of returns;
2. the random draws a step needs from NumPy's fill (the formula the noise blocks had) beside numba's Generator
   (imperfections.noise_block: the same numbers), per step.

Per CPU second of this process (time.process_time), which a loaded shared machine still measures fairly; best of
``--repeat``.  Not a bench_*.py (run_all does not run it): a diagnostic for notes/fast.md.

    python bench/profile_compiled_loop.py [--steps 200000] [--repeat 3] [--json out.json]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from amb_common import cli

sys.path.insert(0, str(Path(__file__).resolve().parent))


def split(profile, params, steps: int, repeat: int) -> dict:
    """CPU µs per step of the whole run, of loop_kernel and of each plant method it returns to (best run)."""
    from bench_inprocess import fresh

    from amb_balancing import compiled_loop
    from amb_balancing.closed_loop import run_closed_loop
    from amb_plant.simulator import PlantSimulator

    spent: dict[str, list] = {}
    originals = {}

    def wrap(owner, name):
        original = getattr(owner, name)
        originals[(owner, name)] = original

        def timed(*args, **kwargs):
            start = time.process_time()
            try:
                return original(*args, **kwargs)
            finally:
                entry = spent.setdefault(name, [0.0, 0])
                entry[0] += time.process_time() - start
                entry[1] += 1
        setattr(owner, name, timed)

    wrap(compiled_loop, 'loop_kernel')
    for name in ('loop_pack', 'loop_refill', 'loop_discretisations', 'loop_commit', 'loop_events'):
        wrap(PlantSimulator, name)
    try:
        best = None
        for _ in range(repeat):
            plant, core = fresh(profile, params)
            run_closed_loop(plant, core, 2000, record=False, compiled=True)
            spent.clear()
            start = time.process_time()
            run_closed_loop(plant, core, steps, record=False, compiled=True)
            total = time.process_time() - start
            if best is None or total < best['total_us_per_step'] * 1e-6 * steps:
                best = {'total_us_per_step': total / steps * 1e6,
                        **{name: {'us_per_step': s / steps * 1e6, 'calls': c} for name, (s, c) in spent.items()}}
    finally:
        for (owner, name), original in originals.items():
            setattr(owner, name, original)
    return best


def draws(profile, repeat: int) -> dict:
    """CPU µs per step of one noise block (NumPy's formula vs imperfections.noise_block) and of the jitter draw."""
    import numpy as np

    from bench_inprocess import fresh

    from amb_plant.imperfections import NoiseGenerator, pink_sum
    from amb_plant.simulator import PlantSimulator

    rows = PlantSimulator.NOISE_BLOCK
    noise = fresh(profile, {})[0].imperfections.noise       # the rig's sensor noise, as the runs above
    gen = NoiseGenerator(noise, np.random.default_rng(1), np.random.default_rng(2))
    poles, gains = (noise.pink_sections() if noise.has_pink else (np.zeros(0), np.zeros(0)))
    state = np.zeros((poles.size, 5))
    rng = np.random.default_rng(3)

    def numpy_block():
        out = rng.standard_normal((rows, 5)) * noise.white_rms_m
        if poles.size:
            out = out + pink_sum(poles, gains, rng.standard_normal((poles.size, rows, 5)), state) * noise.pink_rms_m
        return out

    def best_of(fn):
        fn()
        times = []
        for _ in range(repeat):
            start = time.process_time()
            fn()
            times.append(time.process_time() - start)
        return min(times) / rows * 1e6

    return {'normals_per_step': 5 * (1 + poles.size) + 1, 'pink_sections': int(poles.size),
            'numpy_block_us_per_step': best_of(numpy_block),
            'noise_block_us_per_step': best_of(lambda: gen.block(rows)),
            'jitter_us_per_step': best_of(lambda: rng.standard_normal(rows))}


@cli.command('profile_compiled_loop')
def main() -> int:
    parser = cli.ArgumentParser(prog='profile_compiled_loop', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--steps', type=cli.positive_int, default=200000)
    parser.add_argument('--repeat', type=cli.positive_int, default=3)
    parser.add_argument('--json', default='')
    args = parser.parse_args()
    from bench_inprocess import CASES

    from amb_common.profiles import load_profile

    profile = load_profile('thesis_rig')
    out: dict = {'profile': 'thesis_rig', 'speed_hz': 250.0, 'steps': args.steps}
    for case, params in CASES.items():
        row = split(profile, params, args.steps, args.repeat)
        out[case] = row
        parts = ', '.join(f'{name} {v["us_per_step"]:.3f} ({v["calls"]} calls)' for name, v in row.items()
                          if isinstance(v, dict) and v['us_per_step'] >= 0.005)
        print(f'{case:<20} {row["total_us_per_step"]:.3f} CPU us/step = {parts}')
    d = draws(profile, args.repeat)
    out['draws'] = d
    print(f'noise block ({d["normals_per_step"]} normals a step, {d["pink_sections"]} pink sections): NumPy formula '
          f'{d["numpy_block_us_per_step"]:.3f} us/step, imperfections.noise_block {d["noise_block_us_per_step"]:.3f}'
          f' us/step; jitter {d["jitter_us_per_step"]:.3f} us/step')
    if args.json:
        cli.write_json(args.json, out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
