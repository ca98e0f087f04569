"""compare_suppression's command line (the thin shell): arguments, the markdown table, plots and --json.

The runs, the scenario schema and the metrics: :mod:`amb_balancing.compare_suppression`.
"""
from __future__ import annotations

import math
import os
import sys

import numpy as np

from amb_common import cli
from amb_common.profiles import RigProfile, load_profile, load_yaml
from amb_plant.truth import add_truth_arguments, checked_plant_parameters, plant_overrides

from amb_balancing import compare_suppression as core
from amb_balancing.compare_suppression import (DEFAULT_SCENARIO, THESIS_FIG_3_10, THESIS_ORBIT_UM, THESIS_PEAK_A,
                                               THESIS_POWER_W, CompareScenario, calibrate, compare,
                                               config_directory, load_scenario, profile_scenario)


# -------------------------------------------------------------------------------------- report
def _cell(ours: float, thesis: float | None, fmt: str = '{:.1f}') -> str:
    text = fmt.format(ours)
    return f'{text} ({fmt.format(thesis)})' if thesis is not None else text


def markdown_table(results: dict[str, dict], profile: RigProfile, speed_hz: float) -> str:
    harmonics = next(iter(results.values()))['harmonics']
    # the thesis' figures belong to its compressor and to the 1st/3rd/5th/7th harmonics (at 250 Hz)
    thesis = profile.name in ('thesis_compressor', 'thesis_rig') and list(harmonics) == [1, 3, 5, 7]
    head = (['method'] + [f'{h}× [dB]' for h in harmonics] + [f'att {h}× [dB]' for h in harmonics]
            + ['peak AC [A]', 'loss proxy [W]', 'loss cut', 'orbit A [µm]', 'orbit B [µm]', 'converge [s]'])
    title = f'i_xB harmonics, {profile.name} at {speed_hz:g} Hz'
    # beside the thesis, our dB (re 1 A amplitude) on its scale 20·log10(2·A) (amb_balancing.thesis_chain)
    scale_db = 20.0 * math.log10(2.0) if thesis else 0.0
    if thesis:
        title += (' — ours (thesis Fig 3.10 / Table 3.1 / Fig 3.11 in brackets, measured at 250 Hz); dB on the '
                  "thesis' scale 20·log10(2·A)")
    lines = [title, '', '| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    pid_thesis = THESIS_FIG_3_10['pid']
    for m, r in results.items():
        th = THESIS_FIG_3_10.get(m) if thesis else None
        th_att = [a - b for a, b in zip(pid_thesis, th)] if th else None
        cells = [m]
        cells += [_cell(v + scale_db, th[k] if th and len(th) > k else None)
                  for k, v in enumerate(r['amplitude_db'])]
        cells += [_cell(v, th_att[k] if th_att and len(th_att) > k else None)
                  for k, v in enumerate(r['attenuation_db'])]
        cells.append(_cell(r['peak_ac_a'], THESIS_PEAK_A.get(m) if thesis else None, '{:.3f}'))
        cells.append(_cell(r['loss_proxy_w'], None, '{:.3g}'))
        power = THESIS_POWER_W.get(m) if thesis else None
        thesis_cut = 1.0 - power / THESIS_POWER_W['pid'] if power else None
        cells.append(_cell(100.0 * r['loss_reduction'], 100.0 * thesis_cut if thesis_cut is not None else None,
                           '{:.0f}%'))
        orbit = THESIS_ORBIT_UM.get(m, (None, None)) if thesis else (None, None)
        cells.append(_cell(r['orbit_a_m'] * 1e6, orbit[0]))
        cells.append(_cell(r['orbit_b_m'] * 1e6, orbit[1]))
        cells.append('—' if r['convergence_s'] is None else f"{r['convergence_s']:.3f}")
        lines.append('| ' + ' | '.join(cells) + ' |')
    if thesis:
        lines += ['', 'Thesis figures in brackets; its power (Table 3.1) is the whole system\'s, so only the relative '
                  'cut compares with our Σ R·i_ac² proxy.  Thesis ZORC attenuation: 42.8, 44.2, 32.6, 34.1 dB.  '
                  'Its dB are 20·log10(2·A): its 2.8 dB 1st harmonic is 0.69 A, beside its 0.7 A waveform '
                  '(seeds README).']
    return '\n'.join(lines)


def _plots(results, scenario, profile, directory):
    plt = cli.pyplot()
    from amb_controller.suppression_analysis import analyse

    os.makedirs(directory, exist_ok=True)
    speed = float(scenario.speed['speeds_hz'][-1])
    zg = scenario.compare.methods.get('zorc', {}).get('suppression.zorc.gain', 0.3)
    cg = scenario.compare.methods.get('crc', {}).get('suppression.crc.gain', 0.2)
    analyse(profile, speed, zorc_gain=zg, crc_gain=cg, plot_path=os.path.join(directory, 'fig3_6_L0_L1_L2.png'),
            exact_bounds=False)
    fig, ax = plt.subplots(figsize=(7, 4))
    names = list(results)
    width = 0.8 / len(names)
    harmonics = scenario.compare.harmonics
    for k, m in enumerate(names):
        ax.bar(np.arange(len(harmonics)) + k * width, results[m]['amplitude_db'], width, label=m)
    ax.set_xticks(np.arange(len(harmonics)) + 0.4 - width / 2)
    ax.set_xticklabels([f'{h}×' for h in harmonics])
    ax.set_ylabel('i_xB harmonic [dB re 1 A]')
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(directory, 'harmonics_ixb.png'), dpi=120)
    plt.close(fig)


def _write_scenario(path: str, scenario: CompareScenario, source: str) -> None:
    """Rewrite the calibrated masses/runout into a copy of the source YAML."""
    import yaml
    doc = load_yaml(source)
    for key in ('masses', 'runout'):
        doc['scenario']['disturbances'][key] = scenario.base.disturbances.get(key, [])
    with open(path, 'w', encoding='utf-8') as stream:
        yaml.safe_dump(doc, stream, sort_keys=False)


@cli.command('compare_suppression')
def main(argv=None) -> int:
    parser = cli.ArgumentParser(prog='compare_suppression', description=core.__doc__.split('\n')[0])
    parser.add_argument('--profile', default=None, help='profile name or path (default: the scenario\'s)')
    parser.add_argument('--scenario', default=None, help=f'scenario YAML (default config/{DEFAULT_SCENARIO})')
    parser.add_argument('--speed-hz', type=cli.positive_float, default=None, help='constant rotor speed (default 250)')
    parser.add_argument('--in-process', action='store_true',
                        help='run the closed loop in this process (the default)')
    parser.add_argument('--graph', metavar='DIR', default=None,
                        help='run each method as separate ROS processes (the graph harness), one bag per method in DIR')
    parser.add_argument('--timeout-s', type=cli.positive_float, default=None, help='wall-clock limit per graph run')
    parser.add_argument('--methods', default=None, help='comma list (default: every method of the scenario)')
    parser.add_argument('--json', default=None, help='write the metrics here')
    parser.add_argument('--plots', default=None, help='write Fig 3.6-style and bar plots into this directory')
    parser.add_argument('--calibrate', default=None, metavar='OUT_YAML',
                        help='scale masses/runout so PID matches Fig 3.10a, write the scenario here')
    add_truth_arguments(parser)
    args = parser.parse_args(argv)
    if args.graph and args.in_process:
        parser.error('--graph and --in-process exclude each other')
    scenario = load_scenario(args.scenario or profile_scenario(args.profile))
    profile = load_profile(args.profile or scenario.base.profile)
    plant = {**scenario.base.plant, **plant_overrides(args.truth, args.mismatch)}
    checked_plant_parameters(profile, plant)
    scenario = scenario.replace(plant=plant)
    if args.speed_hz is not None:
        scenario = scenario.with_speed(args.speed_hz)
    if args.calibrate:
        scenario = calibrate(profile, scenario)
        _write_scenario(args.calibrate, scenario, args.scenario or os.path.join(config_directory(), DEFAULT_SCENARIO))
        print(f'calibrated scenario written to {args.calibrate}')
    methods = [m.strip() for m in args.methods.split(',') if m.strip()] if args.methods else None
    unknown = [m for m in methods or () if m not in scenario.compare.methods]
    if unknown or methods == []:
        parser.error(f"--methods: {', '.join(unknown) or 'none given'} not in the scenario's compare.methods "
                     f"({', '.join(scenario.compare.methods)})")
    from amb_common.harness import GraphInterrupted
    try:
        results = compare(profile, scenario, methods, graph_dir=args.graph, timeout_s=args.timeout_s)
    except GraphInterrupted as stopped:
        print(f'compare_suppression: {stopped} (logs in {stopped.result.run_dir})', file=sys.stderr)
        return stopped.exit_code
    except (ValueError, RuntimeError) as error:     # a run that failed (diverged, a stability bound, ...)
        print(f'compare_suppression: {error}', file=sys.stderr)
        return 1
    speed = float(scenario.speed['speeds_hz'][-1])
    print(markdown_table(results, profile, speed))
    if args.json:
        cli.write_json(args.json, {'profile': profile.name, 'speed_hz': speed, 'results': results})
    if args.plots:
        _plots(results, scenario, profile, args.plots)
    return 0


if __name__ == '__main__':
    sys.exit(main())
