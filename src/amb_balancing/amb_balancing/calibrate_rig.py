"""calibrate_rig: fit a rig profile's declared free parameters to declared measurements; print the residual.

    calibrate_rig [--profile thesis_rig] [--free sensor_gain,disturbance] [--s0-json SWEEP.json]
                  [--s0-target ch=dB ...] [--write] [--json out.json]

Declared free parameters (amb_balancing.rig_calibration): ``current_stiffness`` — the true k_i of each
channel (plant truth, written to the profile's ``truth_file``), or instead ``sensor_gain`` — the true
probe gain of each channel; ``amplifier_bandwidth`` — the true current-loop bandwidth, fitted so that the
mean radial S0 peak sits at the centre of the thesis' 70–100 Hz; ``disturbance`` — the rig's unbalance and
runout of the 250 Hz experiment (mass scale, runout amplitudes of orders 3, 5, 7; written to
``config/compare_250hz_<profile>.yaml``, which ``compare_suppression --profile <profile>`` then uses).

Declared measurements (the thesis' PID-only data, nothing else): the five S0 peaks of §5.3 (or those of
``--s0-json``, a ``sensitivity_sweep --json`` of one's own rig, or ``--s0-target xa=8.0``), and the PID
i_xB harmonics at 250 Hz of Fig 3.10a.  The fit never sees the CRC, ZORC or balancing figures that are
later compared as predictions.  A target the free parameters cannot reach stops the tool (exit 2) with a
line naming it.  Without ``--write`` nothing is written (a dry run that prints the fit).
"""
from __future__ import annotations

import json
import math
import os
import sys

import yaml

from amb_common import cli
from amb_common.profiles import ProfileError, load_profile, load_yaml, profile_directory
from amb_balancing import rig_calibration as rc

FREE = ('current_stiffness', 'sensor_gain', 'amplifier_bandwidth', 'disturbance')
DEFAULT_FREE = 'current_stiffness,disturbance'


def _targets(args) -> dict[str, float]:
    if args.s0_json:
        try:
            with open(args.s0_json, encoding='utf-8') as stream:
                targets = rc.peaks_from_sweep_json(json.load(stream))
        except (OSError, ValueError) as error:
            raise ProfileError('--s0-json', f'cannot read {args.s0_json}: {error}') from None
    else:
        targets = dict(rc.THESIS_S0_PEAKS_DB)
    for item in args.s0_target:
        ch, _, value = item.partition('=')
        try:
            targets[ch.strip()] = float(value)
        except ValueError:
            raise ProfileError('--s0-target', f'expects ch=dB, got {item!r}') from None
    return targets


def _truth_path(profile) -> str:
    name = profile.extra.get('truth_file')
    if not name:
        raise ProfileError('truth_file', f'profile {profile.name} names no truth_file to write the fit into')
    return name if os.path.isabs(name) else os.path.join(profile_directory(), name)


def write_truth(path: str, fit: rc.ScaleFit, extra: dict | None = None) -> None:
    """The fitted truth into the profile's truth file (the fit's keys replace the file's; others are kept)."""
    doc = (load_yaml(path) if os.path.exists(path) else {}) or {}
    truth = {k: v for k, v in (doc.get('plant_truth') or {}).items() if k not in rc.SCALED_KEYS}
    truth.pop('amplifier_bandwidth_hz', None)
    for key, value in {**fit.parameters, **(extra or {})}.items():
        truth[key[len('truth.'):]] = ([round(float(v), 5) for v in value] if isinstance(value, list)
                                      else round(float(value), 5))
    doc['plant_truth'] = truth
    header = (f'# Plant truth of the rig, written by calibrate_rig: {fit.kind} per channel (scales '
              f'{ {k: round(v, 4) for k, v in fit.scale.items()} })\n'
              f'# fitted to the S0 peaks {fit.target_db} dB; residual '
              f'{ {k: round(v, 3) for k, v in fit.residual_db.items()} } dB.\n')
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write(header)
        yaml.safe_dump(doc, stream, sort_keys=False)


def calibrate(args) -> dict:
    profile = load_profile(args.profile)
    free = [f.strip() for f in args.free.split(',') if f.strip()]
    unknown = sorted(set(free) - set(FREE))
    if not free:
        raise ProfileError('--free', f'declares nothing to fit (declared: {FREE})')
    if unknown:
        raise ProfileError('--free', f'unknown free parameter {unknown[0]!r} (declared: {FREE})')
    out: dict = {'profile': profile.name, 'free': free, 'measurements': {}}
    if 'disturbance' in free:       # checked before the S0 fit, not minutes later
        rc.load_compare_document(args.scenario)
    plant = rc.plant_parameters_of(profile)
    scaled = [f for f in free if f in rc.SCALED]
    if len(scaled) > 1:
        raise ProfileError('--free', f'{scaled} both set the S0 peaks: declare one of them')
    if 'amplifier_bandwidth' in free and not scaled:
        raise ProfileError('--free', 'amplifier_bandwidth is fitted together with current_stiffness or sensor_gain')
    if scaled:
        targets = _targets(args)
        # a refit of the S0 peaks starts from the nominal bandwidth, not from the truth file's earlier fit
        plant['truth.amplifier_bandwidth_hz'] = profile.amplifier_bandwidth_hz
        if 'amplifier_bandwidth' in free:
            s0_fit = rc.fit_s0(profile, targets, scaled[0], rc.THESIS_PEAK_BAND_HZ, base_parameters=plant)
            print(f'amplifier bandwidth {s0_fit.bandwidth_hz:.0f} Hz: mean radial S0 peak {s0_fit.mean_peak_hz:.1f} Hz '
                  f'(thesis band {s0_fit.band_hz[0]:g}-{s0_fit.band_hz[1]:g} Hz)')
            fit, bandwidth = s0_fit.channels, {'truth.amplifier_bandwidth_hz': s0_fit.bandwidth_hz}
            out['amplifier_bandwidth_hz'] = s0_fit.bandwidth_hz
        else:
            fit, bandwidth = rc.fit_channel_scales(profile, targets, scaled[0], plant), {}
        plant.update(fit.parameters)
        plant.update(bandwidth)
        out[scaled[0]] = fit.scale
        out['measurements']['s0_peak'] = {ch: {'target_db': fit.target_db[ch], 'model_db': fit.achieved_db[ch],
                                               'residual_db': fit.residual_db[ch], 'peak_hz': fit.peak_hz[ch]}
                                          for ch in targets}
        print(f'S0 peaks — free: {fit.kind} per channel (scale on the nominal)')
        for ch in targets:
            print(f'  {ch:<3} target {fit.target_db[ch]:5.1f} dB  model {fit.achieved_db[ch]:6.2f} dB at '
                  f'{fit.peak_hz[ch]:6.1f} Hz  scale {fit.scale[ch]:.4f}  residual {fit.residual_db[ch]:+.3f} dB')
        print(f'  rms residual {fit.rms_residual_db:.3f} dB')
        if args.write:
            path = _truth_path(profile)
            write_truth(path, fit, bandwidth)
            print(f'  written: {path}')
    if 'disturbance' in free:
        document = rc.load_compare_document(args.scenario)
        document['scenario']['profile'] = profile.name
        calibrated = rc.fit_disturbances(profile, plant, document)
        check = rc.pid_harmonics(profile, plant, calibrated)
        orders = list(calibrated['scenario']['compare']['harmonics'])
        print('PID i_xB harmonics at 250 Hz (thesis Fig 3.10a) — free: mass scale, runout amplitudes 3x/5x/7x')
        rows = {}
        for h, phasor in zip(orders, check):
            target = rc.THESIS_PID_IXB_DB[h]
            got = float(20.0 * math.log10(max(abs(phasor), 1e-12)))
            rows[f'{h}x'] = {'target_db': target, 'model_db': got, 'residual_db': got - target}
            print(f'  {h}x  target {target:6.1f} dB  model {got:6.2f} dB  residual {got - target:+.3f} dB')
        residual = [r['residual_db'] for r in rows.values()]
        print(f'  rms residual {(sum(r * r for r in residual) / len(residual)) ** 0.5:.3f} dB')
        out['measurements']['pid_ixb'] = rows
        out['disturbances'] = {k: calibrated['scenario']['disturbances'].get(k) for k in ('masses', 'runout')}
        out['stability'] = _gains_with_margin(profile, calibrated, plant, args.gain_margin)
        if args.write:
            path = rc.config_path(f'compare_250hz_{profile.name}.yaml')
            with open(path, 'w', encoding='utf-8') as stream:
                stream.write(f'# {profile.name}: the 250 Hz experiment with disturbances fitted by calibrate_rig '
                             'to thesis Fig 3.10a (PID only);\n# CRC/ZORC gains at most '
                             f'{args.gain_margin:g} x the nominal model\'s exact bound.\n')
                yaml.safe_dump(calibrated, stream, sort_keys=False)
            print(f'  written: {path}')
    return out


def _gains_with_margin(profile, document, plant, margin: float) -> dict:
    """CRC/ZORC gains of the compare document (changed in place) kept at most ``margin`` × the exact bound on the
    NOMINAL model (what the controller can compute); the bound on the calibrated rig's loop is printed
    beside it (a prediction: whether the stated margin covers the rig's difference from the model)."""
    if not 0.0 < margin <= 1.0:
        raise ProfileError('--gain-margin', f'must be in (0, 1], got {margin}')
    sc = document['scenario']
    speed = float(sc['disturbances']['speed']['speeds_hz'][-1])
    methods = sc['compare']['methods']
    gains = {m: float(p[f'suppression.{m}.gain']) for m, p in methods.items()
             if m in ('crc', 'zorc') and f'suppression.{m}.gain' in p}
    first = rc.stability_bounds(profile, plant, speed, gains)
    kept = {m: min(g, margin * first[m]['nominal_bound']) for m, g in gains.items()}
    bounds = rc.stability_bounds(profile, plant, speed, kept)
    print(f'plug-in gains at {speed:g} Hz (at most {margin:g} x the nominal model\'s exact bound; the rig\'s bound '
          'is a prediction)')
    for m, b in bounds.items():
        verdict = 'stable' if b['rig_spectral_radius'] < 1.0 else 'UNSTABLE on the rig'
        print(f'  {m:<4} gain {b["gain"]:.4g} (scenario {gains[m]:.4g})  nominal bound {b["nominal_bound"]:.4g}  '
              f'rig bound {b["rig_bound"]:.4g}  rig margin {b["rig_margin"]:.2f}  {verdict}')
        methods[m][f'suppression.{m}.gain'] = float(kept[m])
    return bounds


@cli.command('calibrate_rig')
def main(argv=None) -> int:
    parser = cli.ArgumentParser(prog='calibrate_rig', description=__doc__.split('\n')[0])
    parser.add_argument('--profile', default='thesis_rig')
    parser.add_argument('--free', default=DEFAULT_FREE, help=f'declared free parameters, from {FREE}')
    parser.add_argument('--s0-json', default=None, help='measured S0: a sensitivity_sweep --json result')
    parser.add_argument('--s0-target', action='append', default=[], metavar='CH=DB',
                        help='one S0 peak target (overrides the thesis or --s0-json value)')
    parser.add_argument('--scenario', default=None, help='the 250 Hz compare scenario to fit the disturbances of')
    parser.add_argument('--gain-margin', type=cli.positive_float, default=0.5,
                        help='CRC/ZORC gains at most this fraction of the nominal exact bound (default 0.5)')
    parser.add_argument('--write', action='store_true', help='write the fit (truth file, compare scenario)')
    parser.add_argument('--json', default=None)
    args = parser.parse_args(argv)
    out = calibrate(args)
    if args.json:
        cli.write_json(args.json, out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
