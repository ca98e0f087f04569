"""CLI: identify k_i and k_h from mean currents (seed 001 §1.3) on generated data or a CSV of measurements.

Conventions: see amb_balancing.stiffness_id.
"""
from __future__ import annotations

import math
import sys

from amb_common import cli
from amb_balancing import stiffness_id as sid


@cli.command('stiffness_identification', ValueError, OSError)
def main(argv=None) -> int:
    t1 = sid.FLYWHEEL_TABLE1
    ap = cli.ArgumentParser(prog='stiffness_identification', description=__doc__.split('\n')[0])
    ap.add_argument('--csv', default=None, help='measurements: displacement_m,current_a,tilt_angle_rad')
    ap.add_argument('--mass-kg', type=cli.positive_float, default=t1['mass_kg'], help='mass carried by the channel')
    ap.add_argument('--noise-a', type=cli.non_negative_float, default=1e-3,
                    help='std of the mean-current noise [A] (generated)')
    ap.add_argument('--noise-m', type=cli.non_negative_float, default=0.5e-6,
                    help='std of the mean-displacement noise [m]')
    ap.add_argument('--repeats', type=cli.positive_int, default=3, help='repetitions of each offset x tilt point')
    ap.add_argument('--offsets-um', type=cli.finite_float, nargs='+', default=[-150, -100, -50, 0, 50, 100, 150])
    ap.add_argument('--tilts-deg', type=cli.finite_float, nargs='+', default=[90, 0, 180],
                    help='angle between channel axis and gravity; 90 = no load (rotor "horizontal")')
    ap.add_argument('--offset-force-n', type=cli.finite_float, default=0.3, help='constant rig force in the generator')
    ap.add_argument('--seed', type=cli.non_negative_int, default=0)
    ap.add_argument('--true-ki', type=cli.positive_float, default=t1['current_stiffness_n_per_a'])
    ap.add_argument('--true-kh', type=cli.positive_float, default=t1['displacement_stiffness_n_per_m'])
    ap.add_argument('--write-csv', default=None, help='save the generated measurements')
    ap.add_argument('--json', default=None)
    a = ap.parse_args(argv)
    if a.csv:
        meas = sid.read_csv(a.csv, a.mass_kg)
        truth = None
    else:
        meas = sid.generate_measurements([o * 1e-6 for o in a.offsets_um], [math.radians(t) for t in a.tilts_deg],
                                         a.repeats, a.noise_a, a.noise_m, a.offset_force_n, a.seed, a.mass_kg,
                                         a.true_ki, a.true_kh)
        truth = (a.true_ki, a.true_kh)
        if a.write_csv:
            sid.write_csv(a.write_csv, meas)
    est = sid.identify(meas)
    print(f'# Stiffness identification (seed 001 eq 4-13), {est.n_points} points, m = {meas.mass_kg:g} kg\n')
    print('| quantity | identified | ±1σ |' + (' true | error |' if truth else ''))
    print('|---|---|---|' + ('---|---|' if truth else ''))
    rows = [('k_i [N/A]', est.current_stiffness_n_per_a, est.std_current_stiffness_n_per_a),
            ('k_h [N/m]', est.displacement_stiffness_n_per_m, est.std_displacement_stiffness_n_per_m)]
    for j, (name, v, s) in enumerate(rows):
        line = f'| {name} | {v:.6g} | {s:.3g} |'
        if truth:
            line += f' {truth[j]:.6g} | {100 * (v - truth[j]) / truth[j]:+.3f} % |'
        print(line)
    print(f'| constant force f_0 [N] | {est.offset_force_n:.4g} | |' + (f' {a.offset_force_n:g} | |' if truth else ''))
    print(f'| residual rms [N] | {est.residual_rms_n:.3g} | |' + (' | |' if truth else ''))
    if a.json:
        cli.write_json(a.json, est.__dict__)
    return 0


if __name__ == '__main__':
    sys.exit(main())
