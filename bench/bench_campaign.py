#!/usr/bin/env python3
"""Campaign throughput on Dask: cases per minute at 1 and at 2 workers, side by side from one run.

The same small balancing campaign (thesis_compressor at 250 Hz, k_i/k_x ±10 %, sensor gain ±5 %, 1 µm noise, the
campaign's own capture lengths: amb_balancing.capture_rule, unless ``--revolutions N`` fixes them) runs on a
LocalCluster of 1 worker process and then of 2 (one thread each). Each worker first runs one warm-up case (imports,
numba's cached kernels), so the figure is the steady rate a long campaign sees; the clusters' start-up is printed
beside it. The 2-worker records must equal the 1-worker ones (the campaign's determinism; a mismatch fails the
bench). Goal: ratio >= 1.8 on 2 cores.
``--calibration response`` times the self-calibrated cases (static offsets, two ZORC + injection captures:
three error plug-ins, compiled since amb_balancing.compiled_loop has four slots).

    python bench/bench_campaign.py [--cases 16] [--revolutions 0] [--calibration nominal|response] [--json out.json]
"""
from __future__ import annotations

import os
import sys
import time

from amb_common import cli


def measure(workers: int, cases: int, revolutions: int | None, calibration: str = 'nominal') -> dict:
    from distributed import Client, LocalCluster

    from amb_balancing import campaign as cp

    spec = cp.CampaignSpec('balancing', 'thesis_compressor', cases,
                           tuple(cp.parse_tolerance(t) for t in ('k_i=10%', 'k_x=10%', 'sensor_gain=5%')),
                           noise_m=1e-6, speed_hz=250.0, seed=11, revolutions=revolutions, calibration=calibration)
    os.environ.update(cp.worker_environment())
    start = time.perf_counter()
    import dask
    import logging
    with dask.config.set({'distributed.nanny.pre-spawn-environ': cp.worker_environment()}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR)
    client = Client(cluster, set_as_default=False)
    try:
        warm = cp.draw_cases(cp.CampaignSpec('balancing', 'thesis_compressor', workers, spec.tolerances,
                                             noise_m=1e-6, seed=99, revolutions=revolutions,
                                             calibration=calibration))
        names = list(client.scheduler_info()['workers'])
        for future in [client.submit(cp.run_case, spec, case, workers=[name], pure=False)
                       for case, name in zip(warm, names)]:
            future.result()
        ready_s = time.perf_counter() - start
        result = cp.run_campaign(spec, client=client)
    finally:
        client.close()
        cluster.close()
    run_s = result.wall_s
    return {'workers': workers, 'cases': cases, 'start_and_warm_up_s': ready_s, 'run_s': run_s,
            'cases_per_min': 60.0 * cases / run_s, 'failed': sum(r['status'] != 'ok' for r in result.records),
            'records': sorted(result.records, key=lambda r: r['index'])}


@cli.command('bench_campaign')
def main(argv=None) -> int:
    ap = cli.ArgumentParser(prog='bench_campaign', description=__doc__.split('\n')[0])
    ap.add_argument('--cases', type=int, default=16)
    # the campaign's default capture: short fixed cases (0.1 s) would time Dask's per-task overhead, not a campaign
    ap.add_argument('--revolutions', type=int, default=0,
                    help="fixed revolutions per capture (0: the campaign's default, the capture rule)")
    ap.add_argument('--calibration', choices=('nominal', 'stiffness', 'response'), default='nominal')
    ap.add_argument('--json', default=None)
    args = ap.parse_args(argv)
    runs = [measure(n, args.cases, args.revolutions or None, args.calibration) for n in (1, 2)]
    one, two = runs
    ratio = two['cases_per_min'] / one['cases_per_min']
    same = one['records'] == two['records']
    print(f'campaign throughput, balancing on thesis_compressor ({args.calibration}), {args.cases} cases of '
          + (f'{args.revolutions}-revolution captures' if args.revolutions else 'capture-rule captures')
          + f' ({os.cpu_count()} cores):')
    for r in runs:
        print(f"  {r['workers']} worker(s): {r['cases_per_min']:6.1f} cases/min ({r['run_s']:.1f} s; start-up and "
              f"warm-up {r['start_and_warm_up_s']:.1f} s; {r['failed']} failed)")
    print(f'  ratio 2/1 workers: {ratio:.2f} (goal >= 1.8)   identical records: {same}')
    if args.json:
        cli.write_json(args.json, {'cases': args.cases, 'revolutions': args.revolutions,
                                   'calibration': args.calibration, 'cores': os.cpu_count(),
                                   'cases_per_min_1_worker': one['cases_per_min'],
                                   'cases_per_min_2_workers': two['cases_per_min'],
                                   'ratio': ratio, 'goal_ratio': 1.8, 'identical_records': same,
                                   'runs': [{k: v for k, v in r.items() if k != 'records'} for r in runs]})
    return 0 if same else 1


if __name__ == '__main__':
    sys.exit(main())
