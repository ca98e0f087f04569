#!/usr/bin/env python3
"""Sensorless speed estimation on the molecular pump (issue #14): the type-2 FLL (``method fll``, the
default) beside the seed's dual-input notch (``method notch``, seed 002 eq 11-15) in the same run, each
next to the issue's goal.  In-process, sensorless (the controller runs on the estimate) with cross-feedback,
the seed's tilt runout and sensor noise (``speed_ramp --in-process --speed-source estimator``).

    python bench/bench_speed_estimator.py [--full] [--rates 1 2 10] [--no-jumps] [--json out.json]

Ramps: ``--full`` the issue's 30 -> 300 Hz at each rate (1 Hz/s: 2.7 M steps per method, ~10 min per method
on a loaded machine); default a short ramp ending at 150 Hz (8 s at the rate, estimator started at the ramp's
first speed), the error taken once the ramp has run 3 s: the same kind of ramp end (the acceleration step
that dominates the error) on a shorter run, so the figures are close to, not equal to, the full ramp's.  (At
300 Hz the seed's notch, unlocked for its first 0.5 s, leaves the controller without cross-feedback and the
pump touches down: 150 Hz is where that start does not matter.)  Figure:
max |estimate - true| on the 10 ms record (the report's ``max_error_above_50hz``) and at every sample.
Jumps 200 -> 220 and 300 -> 250 Hz in closed loop: touchdowns and the re-acquisition time (every sample
within 0.5 Hz and locked from then on, 1 ms record).
"""
from __future__ import annotations

import math
import sys
import time

from amb_common import cli

GOALS = {1.0: 0.05, 2.0: 0.10, 10.0: 0.30}       # Hz, max error above 50 Hz (issue #14)
JUMPS = ((200.0, 220.0), (300.0, 250.0))
JUMP_GOAL_S = 0.5
END_HZ = 300.0
SHORT_END_HZ = 150.0     # the short ramps end here: the seed's notch starts unlocked (cross-feedback off)


def _ramp(method: str, rate: float, full: bool) -> dict:
    import numpy as np
    from amb_balancing.speed_ramp import speed_ramp
    if full:
        to_hz, from_hz, params, settle_hz = END_HZ, 30.0, {'method': method}, 50.0
    else:
        to_hz = SHORT_END_HZ
        from_hz = to_hz - 8.0 * rate
        params, settle_hz = {'method': method, 'initial_speed_hz': from_hz}, from_hz + 3.0 * rate
    t0 = time.perf_counter()
    res = speed_ramp('molecular_pump', from_hz, to_hz, rate, hold_s=2.0, window_s=1.0, speed_source='estimator',
                     cross_feedback=True, compare_off=False, estimator_params=params, log=None, decimate=100)
    rec = res['_record']
    sel = rec['true_hz'] > settle_hz
    err = np.abs(rec['estimate_hz'] - rec['true_hz'])[sel]
    out = {'from_hz': from_hz, 'to_hz': to_hz, 'rate_hz_s': rate, 'error_above_hz': settle_hz,
           'max_error_hz': float(np.max(np.where(np.isfinite(err), err, np.inf))) if err.size else math.nan,
           'touchdowns': len(res['touchdowns']), 'steps': res['steps'], 'wall_s': time.perf_counter() - t0}
    if full:
        fr = res['full_rate_above_50hz']
        out['not_locked_full_rate'] = fr['not_locked']
        # a sample without an estimate counts as an unbounded error (as the 10 ms figure)
        out['max_error_full_rate_hz'] = math.inf if fr['not_locked'] else fr['max_error_hz']
    return out


def _jump(method: str, jump) -> dict:
    from amb_balancing.speed_ramp import speed_ramp
    f0, f1 = jump
    t0 = time.perf_counter()
    res = speed_ramp('molecular_pump', f0, f1, 1.0, hold_s=3.0, window_s=1.0, speed_source='estimator',
                     cross_feedback=True, compare_off=False, log=None, jump=(3.0, f1), decimate=10,
                     estimator_params={'method': method, 'initial_speed_hz': f0})
    ra = res['reacquisition']
    return {'from_hz': f0, 'to_hz': f1, 'touchdowns': len(res['touchdowns']), 'reacquisition_s': ra['reacquisition_s'],
            'locked_but_wrong_s': ra['locked_but_wrong_s'], 'wall_s': time.perf_counter() - t0}


def _fmt(x, unit=''):
    return 'never' if x is None else ('inf' if x == math.inf else f'{x:.3f}{unit}')


@cli.command('bench_speed_estimator')
def main(argv=None) -> int:
    ap = cli.ArgumentParser(prog='bench_speed_estimator', description=__doc__.split('\n')[0])
    ap.add_argument('--full', action='store_true', help="the issue's whole 30 -> 300 Hz ramps (slow)")
    ap.add_argument('--rates', type=cli.positive_float, nargs='+', default=sorted(GOALS))
    ap.add_argument('--no-jumps', action='store_true')
    ap.add_argument('--json', default=None)
    a = ap.parse_args(argv)
    report = {'mode': 'full' if a.full else 'short', 'ramps': [], 'jumps': []}
    kind = '30 -> 300 Hz' if a.full else f'short ramp ending at {SHORT_END_HZ:g} Hz'
    print(f'speed estimation, molecular_pump, sensorless with cross-feedback, in-process ({kind}):')
    print(f"  {'case':<22} {'goal':>8} {'fll':>10} {'notch (seed)':>14}")
    for rate in a.rates:
        row = {'rate_hz_s': rate, 'goal_hz': GOALS.get(rate)}
        for method in ('fll', 'notch'):
            row[method] = _ramp(method, rate, a.full)
        report['ramps'].append(row)
        goal = GOALS.get(rate)
        print(f"  ramp {rate:g} Hz/s{'':<12} {_fmt(goal, ' Hz') if goal else '-':>8} "
              f"{_fmt(row['fll']['max_error_hz'], ' Hz'):>10} {_fmt(row['notch']['max_error_hz'], ' Hz'):>14}"
              f"   touchdowns fll {row['fll']['touchdowns']}, notch {row['notch']['touchdowns']}; error above "
              f"{row['fll']['error_above_hz']:g} Hz" + (f"; every sample fll {row['fll']['max_error_full_rate_hz']:.3f}"
                                                         f" notch {row['notch']['max_error_full_rate_hz']:.3f} Hz"
                                                         if a.full else ''), flush=True)
    if not a.no_jumps:
        for jump in JUMPS:
            row = {'jump_hz': list(jump), 'goal_reacquisition_s': JUMP_GOAL_S}
            for method in ('fll', 'notch'):
                row[method] = _jump(method, jump)
            report['jumps'].append(row)
            f, n = row['fll'], row['notch']
            print(f"  jump {jump[0]:g} -> {jump[1]:g} Hz{'':<6} {f'{JUMP_GOAL_S} s':>8} "
                  f"{_fmt(f['reacquisition_s'], ' s'):>10} {_fmt(n['reacquisition_s'], ' s'):>14}   touchdowns fll "
                  f"{f['touchdowns']}, notch {n['touchdowns']} (goal: none)", flush=True)
    met = [row['fll']['max_error_hz'] <= row['goal_hz'] for row in report['ramps'] if row['goal_hz']]
    met += [j['fll']['touchdowns'] == 0 and j['fll']['reacquisition_s'] is not None
            and j['fll']['reacquisition_s'] <= JUMP_GOAL_S for j in report['jumps']]
    report['goals_met'] = f'{sum(met)}/{len(met)}'
    print(f"  goals met by the fll: {report['goals_met']}")
    if a.json:
        cli.write_json(a.json, report)      # a figure that was not measured (NaN) is null
    return 0


if __name__ == '__main__':
    sys.exit(main())
