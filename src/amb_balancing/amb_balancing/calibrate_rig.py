"""calibrate_rig: fit a rig profile's declared free parameters to declared measurements; print the residual.

    calibrate_rig [--profile thesis_rig] [--free command_delay,disturbance] [--range NAME=LO:HI ...]
                  [--s0-json SWEEP.json] [--s0-target ch=dB ...] [--write] [--json out.json]
    calibrate_rig --validate [--table FILE.md] [--json out.json]

Declared free parameters (amb_balancing.rig_calibration, each a physical quantity with a declared range):
``command_delay`` — the loop latency of each channel [s]; ``bias_current`` — each magnet pair's bias current [A]
(k_i and k_x move together); ``sensor_gain`` — each probe's gain; ``amplifier_bandwidth`` — the current loop's
bandwidth [Hz]; one channel alone as ``command_delay.xa``; any other plant key as ``truth.KEY`` or
``imperfections.KEY[i]`` with ``--range NAME=LO:HI``; and ``disturbance`` — the rig's unbalance and runout of the
250 Hz experiment (mass scale, runout amplitudes of orders 3, 5, 7; written to ``config/compare_250hz_<profile>.yaml``,
which ``compare_suppression --profile <profile>`` then uses).  The S0 part is written to the profile's
``truth_file`` (plant only).

Declared measurements (the thesis' PID-only data, nothing else): the five S0 peaks of §5.3 (or those of
``--s0-json``, a ``sensitivity_sweep --json`` of one's own rig, or ``--s0-target xa=8.0``), and the PID
i_xB harmonics at 250 Hz of Fig 3.10a on the thesis' dB scale.  Each fitted value is printed with its 1σ from the
fit's Jacobian, and the correlation matrix; more free parameters than the data can identify are refused with the
reason.  The fit never sees the figures that ``--validate`` compares as predictions (amb_balancing.validation).
A target the free parameters cannot reach stops the tool (exit 2) with a line naming it.  Without ``--write``
nothing is written (a dry run that prints the fit).
"""
from __future__ import annotations

import json
import os
import sys

import yaml

from amb_common import cli
from amb_common.profiles import ProfileError, load_profile, profile_directory
from amb_balancing import rig_calibration as rc
from amb_balancing.thesis_chain import thesis_db

DEFAULT_FREE = 'command_delay,disturbance'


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


def _ranges(items) -> dict[str, tuple[float, float]]:
    out = {}
    for item in items:
        name, _, span = item.partition('=')
        lo, _, hi = span.partition(':')
        try:
            out[name.strip()] = (float(lo), float(hi))
        except ValueError:
            raise ProfileError('--range', f'expects NAME=LO:HI, got {item!r}') from None
    return out


def write_truth(path: str, fit: rc.ParameterFit) -> None:
    """The fitted plant keys into the profile's truth file (``plant_truth:`` and ``imperfections:``), replacing
    the file's earlier fit."""
    truth: dict = {}
    imperfections: dict = {}
    for key, value in fit.parameters.items():
        if not key.startswith(('truth.', 'imperfections.')) or key not in {p.key for p in fit.free}:
            continue
        value = [round(float(v), 9) for v in value] if isinstance(value, list) else round(float(value), 9)
        if key.startswith('truth.'):
            truth[key[len('truth.'):]] = value
        else:
            node = imperfections
            *parents, leaf = key[len('imperfections.'):].split('.')
            for name in parents:
                node = node.setdefault(name, {})
            node[leaf] = value
    doc = {k: v for k, v in (('plant_truth', truth), ('imperfections', imperfections)) if v}
    lines = [f'# Plant truth of the rig, written by calibrate_rig: {", ".join(p.name for p in fit.free)}',
             f'# fitted to {", ".join(fit.measurement_names)}; rms residual {fit.rms_residual:.4f} dB.']
    for p, v, sd in zip(fit.free, fit.values, fit.sigma):
        lines.append(f'#   {p.name} = {v:.6g} ± {sd:.2g} {p.unit} (range {p.bounds[0]:.4g}..{p.bounds[1]:.4g})')
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write('\n'.join(lines) + '\n')
        yaml.safe_dump(doc, stream, sort_keys=False)


def print_fit(fit: rc.ParameterFit) -> None:
    """Each value with its 1σ and range, the correlation matrix, the residuals."""
    for p, v, sd in zip(fit.free, fit.values, fit.sigma):
        scale, unit = (1e6, 'µs') if p.unit == 's' else (1.0, p.unit)
        print(f'  {p.name:<22} {v * scale:10.4g} ± {sd * scale:.2g} {unit:<3} range {p.bounds[0] * scale:.4g}..'
              f'{p.bounds[1] * scale:.4g}  ({p.what})')
    if len(fit.free) > 1:
        print('  correlation:')
        print('    ' + ''.join(f'{p.name.split(".")[-1]:>8}' for p in fit.free))
        for p, row in zip(fit.free, fit.correlation):
            print('    ' + ''.join(f'{c:8.3f}' for c in row) + f'  {p.name}')
    for name, t, m in zip(fit.measurement_names, fit.targets, fit.model):
        print(f'  {name:<12} target {t:6.2f} dB  model {m:7.3f} dB  residual {m - t:+.4f} dB')
    print(f'  rms residual {fit.rms_residual:.4f} dB (measurement σ {fit.measurement_sigma[0]:.3f} dB)')


def calibrate(args) -> dict:
    profile = load_profile(args.profile)
    free = [f.strip() for f in args.free.split(',') if f.strip()]
    if not free:
        raise ProfileError('--free', f'declares nothing to fit (declared: {rc.FREE_FAMILIES + ("disturbance",)})')
    ranges = _ranges(args.range)
    s0_free = rc.declared_parameters(profile, [f for f in free if f != 'disturbance'], ranges)
    unused = sorted(set(ranges) - {p.name for p in s0_free} - set(free))
    if unused:
        raise ProfileError('--range', f'{unused[0]!r} is not a declared free parameter')
    out: dict = {'profile': profile.name, 'free': free, 'measurements': {}}
    if 'disturbance' in free:       # checked before the S0 fit, not minutes later
        rc.load_compare_document(args.scenario)
    # a refit starts from the profile without its truth file's earlier fit
    plant = rc.plant_parameters_of(profile, {'truth_file': ''})
    if s0_free:
        targets = _targets(args)
        fit = rc.fit_s0_peaks(profile, targets, s0_free, plant)
        plant = fit.parameters
        print(f'S0 peaks — free: {", ".join(p.name for p in s0_free)}')
        print_fit(fit)
        out['s0_fit'] = {'parameters': {p.name: {'value': float(v), 'sigma': float(sd), 'unit': p.unit,
                                                 'range': list(p.bounds), 'key': p.key, 'index': p.index}
                                        for p, v, sd in zip(fit.free, fit.values, fit.sigma)},
                         'correlation': fit.correlation.tolist(), 'rms_residual_db': fit.rms_residual}
        out['measurements']['s0_peak'] = {
            name.split('.', 1)[1]: {'target_db': float(t), 'model_db': float(m), 'residual_db': float(m - t),
                                    'peak_hz': fit.extra['peak_hz'][name.split('.', 1)[1]]}
            for name, t, m in zip(fit.measurement_names, fit.targets, fit.model)}
        if args.write:
            path = _truth_path(profile)
            write_truth(path, fit)
            print(f'  written: {path}')
    if 'disturbance' in free:
        document = rc.load_compare_document(args.scenario)
        document['scenario']['profile'] = profile.name
        calibrated = rc.fit_disturbances(profile, plant, document)
        check = rc.pid_harmonics(profile, plant, calibrated)
        orders = list(calibrated['scenario']['compare']['harmonics'])
        print('PID i_xB harmonics at 250 Hz (thesis Fig 3.10a, 1000 samples, dB = 20·log10(2·A)) — free: mass scale, '
              'runout amplitudes 3x/5x/7x')
        rows = {}
        for h, phasor in zip(orders, check):
            target = rc.THESIS_PID_IXB_DB[h]
            got = float(thesis_db(phasor))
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


def run_validation(args) -> dict:
    """``--validate``: the table of amb_balancing.validation for the profile as calibrated."""
    from amb_balancing import validation
    profile = load_profile(args.profile)
    path = args.measurements or validation.default_measurements_path(profile.name)
    measurements = validation.load_measurements(path)
    header = validation.measurement_header(path)
    runs = {}
    if header.get('plant_truth'):            # the rig's twin for the pump's rows (amb_balancing.validation)
        runs[validation.PumpRuns] = validation.PumpRuns(profile, truth_file=validation.plant_truth_path(path))
    rows = validation.validate(profile, measurements, args.phases, runs)
    table = validation.markdown(rows, f'Validation of {profile.name} against {header.get("source", "its rig")}',
                                str(header.get('note', '')).strip())
    print(table)
    if args.table:
        with open(args.table, 'w', encoding='utf-8') as stream:
            stream.write(table + '\n')
    return {'profile': profile.name, 'rows': validation.as_json(rows)}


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
    parser.add_argument('--free', default=DEFAULT_FREE,
                        help=f'declared free parameters, from {rc.FREE_FAMILIES + ("disturbance",)} (default '
                        f'{DEFAULT_FREE})')
    parser.add_argument('--range', action='append', default=[], metavar='NAME=LO:HI',
                        help='the range of a free parameter (required for a plant key; narrows a family\'s)')
    parser.add_argument('--s0-json', default=None, help='measured S0: a sensitivity_sweep --json result')
    parser.add_argument('--s0-target', action='append', default=[], metavar='CH=DB',
                        help='one S0 peak target (overrides the thesis or --s0-json value)')
    parser.add_argument('--scenario', default=None, help='the 250 Hz compare scenario to fit the disturbances of')
    parser.add_argument('--gain-margin', type=cli.positive_float, default=0.5,
                        help='CRC/ZORC gains at most this fraction of the nominal exact bound (default 0.5)')
    parser.add_argument('--write', action='store_true', help='write the fit (truth file, compare scenario)')
    parser.add_argument('--json', default=None)
    parser.add_argument('--validate', action='store_true',
                        help='write the validation table of the calibrated rig (every documented measurement)')
    parser.add_argument('--measurements', default=None, help='the measurement file of --validate '
                        '(default config/<profile>_measurements.yaml)')
    parser.add_argument('--phases', type=cli.positive_int, default=8,
                        help='--validate: rotations of the rotor\'s own unbalance for the rows with added masses')
    parser.add_argument('--table', default=None, help='--validate: also write the markdown table to this file')
    args = parser.parse_args(argv)
    out = run_validation(args) if args.validate else calibrate(args)
    if args.json:
        cli.write_json(args.json, out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
