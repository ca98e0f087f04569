#!/usr/bin/env python3
"""Run every bench/bench_*.py in turn (each as its own process, with this interpreter).

    python bench/run_all.py              # all benches
    python bench/run_all.py pingpong     # only those whose name contains 'pingpong'

Exit status: non-zero if any bench failed. A summary with wall times is printed last.
"""
import subprocess
import sys
import time
from pathlib import Path

from amb_common import cli

HERE = Path(__file__).resolve().parent


@cli.command('run_all')
def main(argv=None) -> int:
    ap = cli.ArgumentParser(prog='run_all', description=__doc__.split('\n')[0])
    ap.add_argument('filters', nargs='*', help='run only the benches whose name contains one of these')
    filters = ap.parse_args(argv).filters
    benches = sorted(HERE.glob('bench_*.py'))
    if filters:
        benches = [b for b in benches if any(f in b.stem for f in filters)]
    if not benches:
        return cli.fail_usage('run_all', f'no bench/bench_*.py matched {filters}')
    results = []
    for bench in benches:
        print(f'\n===== {bench.name} =====', flush=True)
        t0 = time.monotonic()
        rc = subprocess.call([sys.executable, str(bench)], cwd=HERE.parent, stdin=subprocess.DEVNULL)
        results.append((bench.name, rc, time.monotonic() - t0))
    print('\n===== bench summary =====')
    for name, rc, dt in results:
        print(f'{name:<40} {"ok" if rc == 0 else f"FAILED (exit {rc})":<18} {dt:7.1f} s')
    return 0 if all(rc == 0 for _, rc, _ in results) else 1


if __name__ == '__main__':
    sys.exit(main())
