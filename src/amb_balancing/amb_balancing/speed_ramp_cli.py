"""speed_ramp's command line (the thin shell): arguments, the printed report, plots and --json.

The ramp itself, its options and its report's fields: :mod:`amb_balancing.speed_ramp`.
"""
from __future__ import annotations

import math
import os
import sys

from amb_common import cli
from amb_common.profiles import load_profile
from amb_plant.truth import add_truth_arguments, checked_plant_parameters, plant_overrides

from amb_balancing import speed_ramp as core
from amb_balancing.speed_ramp import _number_or_name, ramp_steps, speed_ramp, speed_ramp_graph


def _print(result, out=sys.stdout):
    w = out.write
    w(f"profile {result['profile']}: {result['from_hz']} -> {result['to_hz']} Hz at {result['rate_hz_s']} Hz/s, "
      f"speed source {result['speed_source']}, cross-feedback {'on' if result['cross_feedback'] else 'off'}\n")
    w(f"  {result['steps']} steps in {result['wall_s']:.1f} s ({result['steps_per_s']:.0f} steps/s)\n")
    if result.get('mode') == 'graph':
        w(f"  graph run in {result['run_dir']}: node exit codes {result['exit_codes']}, "
          f"estimates missing {result['estimates_missing']}, max true radial displacement "
          f"{result['max_true_radial_m'] * 1e6:.2f} um "
          f"(backup clearance {result['backup_clearance_m'] * 1e6:.0f} um)\n")
    w('  estimation error |estimate - true| by band (seed: 1.48 Hz max sim, 2.04 Hz rig):\n')
    for b in result['error_bands']:
        w(f"    {b['band_hz'][0]:>4}-{b['band_hz'][1]:<4} Hz  max {b['max_hz']:.3f} Hz  rms {b['rms_hz']:.3f} Hz"
          f"  not locked {b['not_locked']}/{b['samples']}\n")
    w(f"  max error above 50 Hz: {result['max_error_above_50hz']:.3f} Hz\n")
    fr = result.get('full_rate_above_50hz')
    if fr:
        w(f"  every sample above 50 Hz: max error {fr['max_error_hz']:.3f} Hz, not locked {fr['not_locked']}"
          f"/{fr['samples']}\n")
    if result.get('reacquisition'):
        ra, j = result['reacquisition'], result['jump']
        t_re = 'NOT re-acquired' if ra['reacquisition_s'] is None else f"re-acquired in {ra['reacquisition_s']:.3f} s"
        w(f"  speed jump {j['from_hz']} -> {j['to_hz']} Hz at {j['t_s']} s: {t_re} (within "
          f"{ra['tolerance_hz']} Hz, record every {ra['resolution_s'] * 1e3:.0f} ms); locked but wrong "
          f"{ra['locked_but_wrong_s']:.3f} s, not locked {ra['not_locked_s']:.3f} s, worst locked error "
          f"{ra['worst_locked_error_hz']:.2f} Hz\n")
    if result.get('first_lock_s') is not None:
        w(f"  first lock at {result['first_lock_s']:.4f} s (true speed {result['first_lock_true_hz']:.2f} Hz, "
          f"estimate {result['first_lock_estimate_hz']:.2f} Hz); max error once locked (above 50 Hz) "
          f"{result.get('max_error_once_locked_above_50hz', math.nan):.3f} Hz\n")
    w(f"  touchdowns: {len(result['touchdowns'])}\n")
    if result.get('peaks_with'):
        for k in ('nutation', 'precession'):
            pw = result['peaks_with'][k]
            line = f"  {k:10s} with CF {pw['freq_hz']:.2f} Hz {pw['db']:.1f} dB(rad)"
            if 'peaks_without' in result:
                po = result['peaks_without'][k]
                line += (f"; without {po['freq_hz']:.2f} Hz {po['db']:.1f} dB(rad); "
                         f"drop {result['drop_db'][k]:.1f} dB")
            w(line + '\n')
        if 'touchdowns_without' in result:
            w(f"  (switch-off experiment above: window-dependent, the loop without CF diverges) touchdowns in "
              f"the window without CF: {len(result['touchdowns_without'])}, first "
              f"{result['first_touchdown_after_switch_off_s']} s after switch-off\n")
    gy = result.get('gyroscopic')
    if gy:
        w(f"  steady-state alpha peaks at {gy['speed_hz']} Hz over ambient noise (closed-loop frequency response, "
          f"window-independent; seed sim NF -68.73 -> -84.04 dBV, PF -46.46 -> -87.64 dBV; rig NF -57.24 -> "
          f"-76.15 (18.9 dB), PF -37.34 -> -60.11 (22.8 dB)):\n")
        for k in ('nutation', 'precession'):
            a, b = gy['with'][k], gy['without'][k]
            w(f"    {k:10s} with CF {a['db']:+.1f} dB at {a['freq_hz']:.2f} Hz (mode {a['mode_hz']:.2f} Hz, "
              f"{a['mode_rate_per_s']:+.2f} 1/s); without CF {b['db']:+.1f} dB (mode {b['mode_hz']:.2f} Hz, "
              f"{b['mode_rate_per_s']:+.2f} 1/s{', growing: no steady state' if b['mode_rate_per_s'] > 0 else ''});"
              f" drop {gy['drop_db'][k]:.1f} dB\n")
    if result.get('gyroscopic_time_domain_check'):
        c = result['gyroscopic_time_domain_check']
        w('    time-domain check (end window, Welch): measured/predicted ' +
          ', '.join(f"{k} {v['measured_over_predicted_db']:+.2f} dB" for k, v in c.items()) + '\n')
    st = result['stability_at_end']
    w(f"  discrete closed loop at {result['to_hz']} Hz: without CF spectral radius "
      f"{st['without']['spectral_radius']:.6f} unstable modes "
      f"{_modes_text(st['without']['unstable_modes'])}; "
      f"with CF {st['with']['spectral_radius']:.6f}\n")


def _modes_text(modes) -> str:
    """Unstable modes as '250.0 Hz growing at 8.54 /s, ...' (plain numbers, never reprs)."""
    if not modes:
        return 'none'
    return ', '.join(f'{float(f):.2f} Hz growing at {float(rate):.3g} /s' for f, rate in modes)


def _plots(result, directory):
    plt = cli.pyplot()
    os.makedirs(directory, exist_ok=True)
    rec = result['_record']
    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    ax[0].plot(rec['time_s'], rec['true_hz'], label='true')
    ax[0].plot(rec['time_s'], rec['estimate_hz'], '--', label='estimate')
    ax[0].set_ylabel('speed [Hz]')
    ax[0].legend()
    ax[1].plot(rec['time_s'], rec['estimate_hz'] - rec['true_hz'])
    ax[1].set_ylabel('error [Hz]')
    ax[1].set_xlabel('time [s]')
    fig.savefig(os.path.join(directory, 'speed_estimate.png'), dpi=120)
    plt.close(fig)


@cli.command('speed_ramp')
def main(argv=None):
    ap = cli.ArgumentParser(prog='speed_ramp', description=core.__doc__.split('\n')[0])
    ap.add_argument('--profile', default='molecular_pump')
    ap.add_argument('--from-hz', type=cli.non_negative_float, default=20.0)
    ap.add_argument('--to-hz', type=cli.non_negative_float, default=350.0)
    ap.add_argument('--rate-hz-s', type=cli.positive_float, default=1.0)
    ap.add_argument('--hold-s', type=cli.non_negative_float, default=4.0)
    ap.add_argument('--lead-s', type=cli.non_negative_float, default=0.0,
                    help='hold the start speed this long before the ramp')
    ap.add_argument('--window-s', type=cli.positive_float, default=2.0)
    ap.add_argument('--speed-source', choices=('encoder', 'estimator'), default=None,
                    help="default: the profile's cross_feedback.speed_source in-process, estimator in the graph")
    ap.add_argument('--no-cross-feedback', action='store_true')
    ap.add_argument('--in-process', action='store_true', help='run in-process instead of in the ROS graph')
    ap.add_argument('--run-dir', help='graph mode: parameter files, logs and traces (default: a temp dir)')
    ap.add_argument('--timeout-s', type=cli.positive_float, default=None, help='graph mode: wall-clock limit')
    ap.add_argument('--seed', type=cli.non_negative_int, default=0)
    ap.add_argument('--estimator', action='append', default=[], metavar='NAME=VALUE',
                    help='speed_estimator.* override, e.g. initial_speed_hz=90 (repeatable)')
    ap.add_argument('--jump-s', type=cli.positive_float, default=None,
                    help='in-process: hold --from-hz until this time, then jump to --jump-to-hz for --hold-s '
                         '(reports the re-acquisition time)')
    ap.add_argument('--jump-to-hz', type=cli.non_negative_float, default=None)
    ap.add_argument('--decimate', type=cli.positive_int, default=None,
                    help='in-process record interval in steps (default 100, 10 with a jump)')
    ap.add_argument('--json')
    ap.add_argument('--plots')
    add_truth_arguments(ap)
    a = ap.parse_args(argv)
    plant_parameters = checked_plant_parameters(load_profile(a.profile), plant_overrides(a.truth, a.mismatch))
    if any('=' not in item for item in a.estimator):
        ap.error(f'--estimator takes NAME=VALUE, got {a.estimator}')
    est = {k.strip(): _number_or_name(v) for k, v in (item.split('=', 1) for item in a.estimator)} or None
    if (a.jump_s is None) != (a.jump_to_hz is None):
        ap.error('--jump-s and --jump-to-hz go together')
    jump = None if a.jump_s is None else (a.jump_s, a.jump_to_hz)
    if jump is not None and not a.in_process:
        ap.error('the speed-jump scenario runs --in-process only')
    profile = load_profile(a.profile)
    duration_s = ramp_steps(profile, a.from_hz, a.to_hz, a.rate_hz_s, a.hold_s, a.lead_s, jump) \
        * profile.control_period_s
    if a.window_s > duration_s:
        ap.error(f'--window-s {a.window_s:g} is longer than the run ({duration_s:g} s)')
    if a.in_process:
        result = speed_ramp(a.profile, a.from_hz, a.to_hz, a.rate_hz_s, a.hold_s, a.window_s,
                            a.speed_source, not a.no_cross_feedback, a.seed, estimator_params=est,
                            lead_s=a.lead_s, jump=jump,
                            decimate=a.decimate or (10 if jump is not None else 100),
                            plant_parameters=plant_parameters)
    if not a.in_process:
        n = int(round(duration_s / profile.control_period_s))
        if n > 100_000:
            print(f'speed_ramp: {n} steps in the graph at a few hundred steps/s take about '
                  f'{n / 500 / 60:.0f} min; --in-process is ~100x faster', file=sys.stderr)
        from amb_common.harness import GraphInterrupted
        try:
            result = speed_ramp_graph(a.profile, a.from_hz, a.to_hz, a.rate_hz_s, a.hold_s, a.window_s,
                                      a.speed_source or 'estimator', not a.no_cross_feedback, a.seed, a.lead_s, est,
                                      run_dir=a.run_dir, timeout_s=a.timeout_s, plant_parameters=plant_parameters)
        except GraphInterrupted as stopped:
            print(f'speed_ramp: {stopped} (logs in {stopped.result.run_dir})', file=sys.stderr)
            return stopped.exit_code
        except (ValueError, FileNotFoundError, RuntimeError) as error:
            print(f'speed_ramp: {error}', file=sys.stderr)
            return 2
    _print(result)
    if a.plots:
        _plots(result, a.plots)
    if a.json:
        cli.write_json(a.json, {k: v for k, v in result.items() if not k.startswith('_')})
    return 0 if result.get('ok', True) else 1


if __name__ == '__main__':
    sys.exit(main())
