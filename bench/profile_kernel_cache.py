#!/usr/bin/env python3
"""Start-up cost of numba's on-disk kernel cache (issue 25, item 1): the first compiled-loop call in a fresh process,
cold (empty cache), warm, after an edit of a callee (ZORC's read-out in repetitive.py), after an edit of a file
outside every kernel's source closure (amb_common/cli.py), on a fresh copy of ``src/`` at ``--rev`` (default HEAD)
and, for the same-run baseline, at ``--baseline REV`` (numba's own cache=True before amb_common.jit).

The rig is bench_inprocess's: thesis_rig, 250 Hz, unbalance and runout, PID + ZORC, 2000 steps recorded.  Each row
is one process: its wall time to the result, its CPU time (user + system, what a loaded shared machine still
measures fairly), the first compiled call alone, and the last command (so a stale cache shows: after the edit it
must differ from before).  Warm rows are the median of ``--repeat`` processes, old and new interleaved.  Not a
bench_*.py (run_all does not run it): a cold compile takes about a minute.

    python bench/profile_kernel_cache.py [--baseline bebe47a] [--repeat 5] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ('amb_common', 'amb_controller', 'amb_plant', 'amb_balancing')
ZORC_READ_OUT = ('theta - math.pi, offsets', 'theta - 0.5 * math.pi, offsets')

FIRST_CALL = '''
import time
from amb_balancing.closed_loop import run_closed_loop
from amb_common.disturbances import Disturbances, RunoutHarmonic, SpeedSchedule, UnbalanceMass
from amb_common.profiles import load_profile
from amb_controller.core import ControllerCore
from amb_controller.plugins import build_plugins
from amb_plant.simulator import PlantSimulator

profile = load_profile('thesis_rig')
dist = Disturbances(masses=[UnbalanceMass('A', 3e-4, 0.5, profile.correction_radius_m)],
                    runout=[RunoutHarmonic('A', 1, 1e-6, 0.3)], speed=SpeedSchedule.constant(250.0))
plant = PlantSimulator(profile, dist, seed=1, initial_state='centred')
core = ControllerCore(profile)
core.error_plugins.extend(build_plugins(profile, {'suppression.method': 'zorc'})[0])
start = time.perf_counter()
rec = run_closed_loop(plant, core, 2000, record=True, compiled=True)
print(time.perf_counter() - start, float(rec.command_a[-1, 0]))
'''


def checkout(rev: str, into: Path) -> Path:
    """``src/`` of ``rev`` (git archive), without any cache file."""
    blob = subprocess.run(['git', 'archive', rev, 'src'], cwd=ROOT, check=True, capture_output=True).stdout
    with tarfile.open(fileobj=BytesIO(blob)) as tar:
        tar.extractall(into, filter='data')
    return into / 'src'


def first_call(src: Path) -> dict:
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE='1',
               PYTHONPATH=os.pathsep.join([*(str(src / p) for p in PACKAGES),
                                           *filter(None, [os.environ.get('PYTHONPATH')])]))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    out = subprocess.run([sys.executable, '-c', FIRST_CALL], env=env, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    call_s, command = out.stdout.split()
    return {'process_wall_s': wall, 'process_cpu_s': (after.ru_utime - before.ru_utime) + (after.ru_stime -
                                                                                         before.ru_stime),
            'first_call_s': float(call_s), 'last_command_xa_a': float(command),
            'load_1min': os.getloadavg()[0]}


def median_row(rows: list[dict]) -> dict:
    keys = ('process_wall_s', 'process_cpu_s', 'first_call_s', 'load_1min')
    out = {k: statistics.median(r[k] for r in rows) for k in keys}
    out['last_command_xa_a'] = rows[0]['last_command_xa_a']
    return out


def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert text.count(old) == 1, f'{path}: {old!r} not found once'
    path.write_text(text.replace(old, new))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--rev', default='HEAD')
    ap.add_argument('--baseline', help='a revision before amb_common.jit (numba\'s own cache=True), same run')
    ap.add_argument('--repeat', type=int, default=5)
    ap.add_argument('--json')
    args = ap.parse_args(argv)
    trees = {'new': args.rev, **({'old': args.baseline} if args.baseline else {})}
    results: dict[str, dict] = {}
    with tempfile.TemporaryDirectory(prefix='kernel_cache_') as tmp:
        src = {name: checkout(rev, Path(tmp) / name) for name, rev in trees.items()}
        for name in src:
            results[f'{name} cold'] = first_call(src[name])
        warm: dict[str, list] = {name: [] for name in src}
        for _ in range(args.repeat):
            for name in src:
                warm[name].append(first_call(src[name]))
        for name in src:
            results[f'{name} warm'] = median_row(warm[name])
        for name in src:
            edit(src[name] / 'amb_controller' / 'amb_controller' / 'repetitive.py', *ZORC_READ_OUT)
            results[f'{name} after the ZORC edit'] = first_call(src[name])
        results['new warm after the edit'] = first_call(src['new'])
        with open(src['new'] / 'amb_common' / 'amb_common' / 'cli.py', 'a') as f:
            f.write('# an edit outside every kernel closure\n')
        results['new after a cli.py edit'] = first_call(src['new'])
    print(f'first compiled call in a fresh process (warm: median of {args.repeat}); revs {trees}')
    print(f'{"case":<28} {"wall s":>8} {"cpu s":>8} {"call s":>8} {"load":>6}  last i_xa (A)')
    for case, r in results.items():
        print(f'{case:<28} {r["process_wall_s"]:8.2f} {r["process_cpu_s"]:8.2f} {r["first_call_s"]:8.2f} '
              f'{r["load_1min"]:6.2f}  {r["last_command_xa_a"]:.6g}')
    if args.json:
        with open(args.json, 'w') as f:
            json.dump({'revisions': trees, 'repeat': args.repeat, 'results': results}, f, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
