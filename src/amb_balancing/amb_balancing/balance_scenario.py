"""balance_scenario: the whole field-balancing procedure of thesis chapter 4 on the simulated rig.

    balance_scenario --profile thesis_compressor --speed-hz 250 --mass-a 596mg@-140 --mass-b 559mg@-125 \
        --method zorc|notch|influence [--in-process | --graph] [--json out.json] [--plots dir] [--seed S]

Prints the truth, the identified unbalance (with and without runout compensation), the correction masses
(exact and rounded to the disc), and the 1× vibration before/after correction over a speed sweep
(thesis Fig 4.10/4.11).

Structure: the procedures (:mod:`amb_balancing.procedure`) drive a *rig*
(:class:`amb_balancing.procedure.BalancingRig`: capture / attach / touched_down / captures).  This CLI runs
them on :class:`amb_balancing.rigs.InProcessRig` (a fresh steady run per capture); ``balancing_node``
runs the same procedure on the ROS graph (its ``GraphRig``) or on a recording (``rigs.BagRig``).

``--graph`` runs the zero-current procedure on the ROS graph instead: a scenario (the profile, the masses,
the runout, a constant speed) is written to a temporary run directory and run by the graph harness
(amb_common.harness) with ``balancing_node`` as an extra node (auto-started, ``attach`` true); the
node's result file is read back and the same report printed.  ``--compensation slow_roll`` works there too
(balancing_node commands the plant's motor down to the slow-roll speed and back), and so does
``--calibration stiffness|response|measured`` (the motor down to the slow-roll speed for the static offsets, which
the controller's ``setpoint_m`` holds, averaged over whole revolutions, and the injections through its
``excitation.mode: forward_circle``, under ``measured`` also under the PID at the slow roll); no sweep in the graph.

``--calibration`` defaults to ``measured`` for the zero-current methods (amb_balancing.self_calibration, "The
measured calibration": the runout separated on measured maps only) and to ``nominal`` for the influence
method; ``--slow-roll-hz`` to a speed clear of the loop's modes and S0 peaks (procedure.auto_slow_roll_hz).

On the graph the capture lengths follow amb_balancing.capture_rule as in-process unless ``--revolutions`` fixes
them; the scenario's duration then only bounds them and balancing_node ends the graph when its run is done
(:func:`graph_duration_s`).
"""
from __future__ import annotations

import argparse
import inspect
import json
import math
import sys

import numpy as np

from amb_common import cli
from amb_plant.truth import add_truth_arguments

from amb_balancing import balancing as bal
from amb_balancing.procedure import parse_mass as procedure_parse_mass
from amb_balancing.procedure import (CALIBRATIONS, COMPENSATIONS, DEFAULT_SWEEP_HZ, SLOW_ROLL_HZ, balance_influence,
                                     balance_without_trial_weights, procedure_disturbances, speed_sweep,
                                     sweep_reduction)
from amb_balancing.rigs import InProcessRig

INFLUENCE_REVOLUTIONS = 20     # the influence method without --revolutions
# --graph: the harness' wall-time limit per simulated second of the scenario (the slowest graph seen, on 2 loaded
# cores, ran 66 700 steps = 5.3 s simulated in 4 min: 45 s per simulated s)
GRAPH_WALL_S_PER_SIMULATED_S = 90.0

def parse_mass(text: str) -> tuple[float, float]:
    """:func:`procedure.parse_mass` for argparse (its message on a bad mass)."""
    try:
        return procedure_parse_mass(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def mass_argument(text: str) -> str:
    """--mass-a / --mass-b: '' (none) or a mass parse_mass reads, checked where it is parsed."""
    if text.strip():
        parse_mass(text)
    return text


def sweep_argument(text: str) -> list[float]:
    """--sweep: comma-separated speeds > 0 [Hz], '' for none."""
    return [cli.positive_float(item) for item in text.split(',') if item.strip()]


def plot_sweep(before: list[dict], after: list[dict], directory: str, modes_hz=()) -> list[str]:
    """Fig 4.10 (1× i_xA, i_xB) and Fig 4.11 (1× x_sA, x_sB) before/after, as PNG files."""
    import os

    plt = cli.pyplot()
    os.makedirs(directory, exist_ok=True)
    f = [r['speed_hz'] for r in before]
    paths = []
    for key, unit, scale, title, name in (
            (('i_xa_a', 'i_xb_a'), 'A', 1.0, '1× control current before/after balancing (cf. thesis Fig 4.10)',
             'fig_4_10_current_1x.png'),
            (('x_sa_m', 'x_sb_m'), 'µm', 1e6, '1× sensor displacement before/after balancing (cf. thesis Fig 4.11)',
             'fig_4_11_displacement_1x.png')):
        fig, ax = plt.subplots(figsize=(7, 4))
        for k, style in zip(key, ('o-', 's-')):
            end = k.split('_')[1][-1].upper()
            ax.plot(f, [r[k] * scale for r in before], style, label=f'{end} before')
            ax.plot(f, [r[k] * scale for r in after], style, mfc='none', label=f'{end} after')
        for fn in modes_hz:
            ax.axvline(fn, color='0.8', lw=0.8)
        ax.set_xlabel('speed [Hz]')
        ax.set_ylabel(f'1× amplitude [{unit}]')
        ax.set_title(title, fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        path = os.path.join(directory, name)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        paths.append(path)
    return paths


# ------------------------------------------------------------------------------------------- CLI
def _fmt(u: complex, radius: float) -> str:
    return f'{abs(u) / radius * 1e6:8.1f} mg ∠ {math.degrees(np.angle(u)):7.1f}°'


DEFAULT_CALIBRATION = 'measured'     # the zero-current methods' default; the influence method: nominal


def check_calibration_argument(args) -> None:
    """--calibration other than nominal: only for the zero-current methods (influence needs no loop model).
    Without --calibration: :data:`DEFAULT_CALIBRATION` for zorc / notch, nominal for influence."""
    if args.calibration is None:
        args.calibration = 'nominal' if args.method == 'influence' else DEFAULT_CALIBRATION
    if args.calibration != 'nominal' and args.method == 'influence':
        raise bal.BalancingRefused(f'--calibration {args.calibration} applies to --method zorc or notch '
                                   '(the influence method measures its coefficients)', 'calibration')


def run(args) -> dict:
    from amb_common.profiles import load_profile

    check_calibration_argument(args)

    profile = load_profile(args.profile)
    r = profile.correction_radius_m
    masses, runout = _disturbances(args, r)
    truth = bal.Unbalance.from_masses(masses)
    rig = InProcessRig(profile, masses, runout, seed=args.seed, plant_parameters=plant_overrides_of(args, profile))
    return _run_in_process(args, profile, r, masses, runout, truth, rig)


def _disturbances(args, r):
    return procedure_disturbances(args.mass_a, args.mass_b, args.runout_1x_um, args.runout_harmonics_um, r, args.seed)


def _run_in_process(args, profile, r, masses, runout, truth, rig) -> dict:
    out: dict = {'profile': profile.name, 'speed_hz': args.speed_hz, 'method': args.method,
                 'calibration': args.calibration, 'truth': truth.as_dict(r), 'runout': [vars(h) for h in runout],
                 'rigid_body_modes_hz': [fn for fn, _ in bal.rigid_body_modes(profile, args.speed_hz)]}
    print(f'profile {profile.name}; correction radius {r * 1e3:.1f} mm; speed {args.speed_hz:g} Hz; '
          f'method {args.method}')
    for p, u in zip('AB', truth.plane_kgm):
        print(f'  truth      {p}: {_fmt(u, r)}')
    if args.method in ('zorc', 'notch'):
        res = balance_without_trial_weights(rig, profile, args.speed_hz, args.method, args.compensation,
                                            args.slow_roll_hz, args.second_speed_hz, revolutions=args.revolutions,
                                            calibration=args.calibration, runout_speeds_hz=args.runout_speeds_hz,
                                            injection_current_a=args.injection_current_a)
        corr = res.correction
        out['calibration'] = res.calibration
        out['calibration_report'] = res.calibration_report
        out['zero_current_harmonics_a'] = res.capture.harmonic_current_amplitude()
        out['identified_raw'] = res.identified_raw.as_dict(r)
        out['identified'] = res.identified.as_dict(r)
        out['variants'] = {k: v.as_dict(r) for k, v in res.variants.items()}
        if masses:
            out['error_raw'] = bal.compare(res.identified_raw, truth)
            out['error'] = bal.compare(res.identified, truth)
        for p, u in zip('AB', res.identified_raw.plane_kgm):
            print(f'  identified {p}: {_fmt(u, r)}   (no runout compensation, thesis eq 4.38)')
        for p, u in zip('AB', res.identified.plane_kgm):
            print(f'  identified {p}: {_fmt(u, r)}   ({res.compensation} compensation)')
        if res.runout_estimate is not None:
            out['runout_estimate_um'] = [bal._polar(x * 1e6) for x in res.runout_estimate]
        report_calibration(res, truth if masses else None, r, out)
        rounded = res.rounded
    else:
        trial = bal.TrialMass('A', args.trial_mg * 1e-6, 0.0), bal.TrialMass('B', args.trial_mg * 1e-6, 0.0)
        ic = balance_influence(rig, profile, args.speed_hz, *trial, two_speed=args.two_speed,
                               second_speed_hz=args.second_speed_hz,
                               revolutions=args.revolutions or INFLUENCE_REVOLUTIONS,
                               control=args.ic_control)
        corr = ic.correction
        rounded = bal.round_correction(corr, 36, 10e-6, 'split')
    out['correction'] = corr.as_dict()
    out['correction_rounded'] = rounded.as_dict()
    report_correction(out, truth if masses else None, corr, rounded)
    if args.sweep:
        speeds = list(args.sweep)
        before = speed_sweep(rig, speeds)
        applied = rounded if args.apply_rounded else corr
        for plane, m, a in applied.masses:
            rig.attach(plane, m, a)
        after = speed_sweep(rig, speeds)
        red = sweep_reduction(before, after)
        out['sweep'] = {'before': before, 'after': after, 'reduction': red,
                        'applied': 'rounded' if args.apply_rounded else 'exact'}
        print('  speed [Hz]   i_xA  i_xB [A] before -> after     x_sA  x_sB [µm] before -> after')
        for b, a in zip(before, after):
            print(f"  {b['speed_hz']:8.0f}   {b['i_xa_a']:.3f} {b['i_xb_a']:.3f} -> {a['i_xa_a']:.3f} {a['i_xb_a']:.3f}"
                  f"      {b['x_sa_m'] * 1e6:6.2f} {b['x_sb_m'] * 1e6:6.2f} -> {a['x_sa_m'] * 1e6:6.2f} "
                  f"{a['x_sb_m'] * 1e6:6.2f}")
        if args.plots:
            out['plots'] = plot_sweep(before, after, args.plots, out['rigid_body_modes_hz'])
    return out


def _graph_run(args, profile, masses, runout, truth) -> dict:
    """--graph: the procedure through the graph harness + balancing_node; the node's result as a dict."""
    import os
    import tempfile

    import yaml

    from amb_common import harness
    from amb_common.profiles import profile_to_parameters, resolve_profile_path
    from amb_common.scenario import scenario_from_mapping

    if args.method not in ('zorc', 'notch'):
        raise bal.BalancingRefused('--graph runs the zero-current procedure (balancing_node): --method zorc or '
                                   'notch', 'graph_method')
    run_dir = args.run_dir or tempfile.mkdtemp(prefix='balance_scenario_graph_')
    os.makedirs(run_dir, exist_ok=True)
    result_file = os.path.join(run_dir, 'balancing_result.json')
    params = profile_to_parameters(load_profile_for_graph(args.profile))
    start_s, settle_s = 0.1, 0.15
    compensation = graph_compensation(args)
    rate_hz_s = 500.0
    params.update({'method': args.method, 'revolutions': int(args.revolutions or 0), 'settle_s': settle_s,
                   'attach': True, 'auto_start_s': start_s, 'result_file': result_file, 'timeout_s': 60.0,
                   'exit_after_run': True, 'end_graph_after_run': True, 'compensation': compensation,
                   'slow_roll_hz': float(args.slow_roll_hz or 0.0), 'calibration': args.calibration,
                   'speed_rate_hz_s': rate_hz_s})
    duration = graph_duration_s(args, profile, start_s, settle_s, rate_hz_s)
    doc = {'scenario': {
        'name': 'balance_scenario_graph', 'profile': resolve_profile_path(args.profile), 'duration_s': duration,
        'seed': int(args.seed), 'initial_state': 'centred',
        'disturbances': {
            'masses': [{'plane': m.plane, 'mass_kg': m.mass_kg, 'angle_deg': math.degrees(m.angle_rad),
                        'radius_m': m.radius_m} for m in masses],
            'runout': [{'plane': h.plane, 'order': h.order, 'amplitude_m': h.amplitude_m,
                        'phase_deg': math.degrees(h.phase_rad)} for h in runout],
            'speed': {'times_s': [0.0], 'speeds_hz': [float(args.speed_hz)]}},
        'controller': {'stale_timeout_s': 60.0},
        'plant': {'command_timeout_s': 60.0, **plant_overrides_of(args, profile)},
        'extra_nodes': [{'package': 'amb_balancing', 'executable': 'balancing_node', 'parameters': params}]}}
    path = os.path.join(run_dir, 'scenario.yaml')
    with open(path, 'w', encoding='utf-8') as fh:
        yaml.safe_dump(doc, fh)
    print(f'  graph: {path} (run directory {run_dir})')
    result = harness.run(scenario_from_mapping(doc, source=path), os.path.join(run_dir, 'run'),
                         timeout_s=max(600.0, GRAPH_WALL_S_PER_SIMULATED_S * duration))
    if result.interrupted:
        result.check()
    if not os.path.exists(result_file):
        raise RuntimeError(f'the graph run wrote no result ({result.outcome_line()}; logs in {result.run_dir})')
    with open(result_file, encoding='utf-8') as fh:
        res = json.load(fh)
    if not res.get('ok'):
        raise bal.BalancingRefused(res.get('reason', 'the graph run failed'), res.get('code', ''))
    res['graph_outcome'] = result.outcome
    res['graph_exit_code'] = result.exit_code
    return res


def graph_duration_s(args, profile, start_s: float, settle_s: float, rate_hz_s: float) -> float:
    """The scenario's simulated time [s] for a --graph run: room for every capture balancing_node's GraphRig
    schedules, each change ``switch_lead_steps`` after the previous milestone.  With fixed ``--revolutions``
    that is the run itself; with the capture rule (the default) an upper bound — per capture its pilot and two
    longer captures at capture_rule.MAX_CAPTURE_S — and the node ends the graph when its run is done
    (``end_graph_after_run``: the plant's ``end_at_step``), so the bound costs no wall time.  The switch to
    zero-current control goes through the controller's parameter service while the plant keeps stepping, so
    it may land late (~700 steps seen, more on a loaded machine): half a second of slack per capture."""
    from amb_balancing import capture_rule as cr
    from amb_balancing import self_calibration as sc
    from amb_balancing.rigs import RAMP_S, SWITCH_LEAD_STEPS, static_mean_steps

    lead = SWITCH_LEAD_STEPS / profile.control_rate_hz
    length = cr.CaptureLength(args.revolutions)

    def capture_s(speed_hz: float, pilot: int | None = None, fixed: int | None = None) -> float:
        if not length.adaptive:
            return lead + settle_s + ((fixed or length.revolutions) + 1) / speed_hz + 0.5
        first = lead + settle_s + ((pilot or length.pilot) + 1) / speed_hz
        return first + 2 * (lead + settle_s + (length.max_revolutions(speed_hz, pilot) + 1) / speed_hz) + 0.5

    # the automatic slow roll (procedure.auto_slow_roll_hz) may be below 30 Hz: bound it at half of that
    roll = float(args.slow_roll_hz or 0.5 * SLOW_ROLL_HZ)
    total = start_s + capture_s(args.speed_hz)
    if graph_compensation(args) == 'slow_roll':     # down to the slow roll, its PID capture, and back up
        total += 2 * (lead + abs(args.speed_hz - roll) / rate_hz_s) + capture_s(roll, 10, 10)
    if args.calibration != 'nominal':
        # the motor down to the slow-roll speed and back; per static offset a setpoint ramp, its settling
        # and the whole revolutions averaged; the setpoint back
        static = inspect.signature(sc.calibrate_stiffness).parameters       # its settling and averaging times
        n_settle, n_avg = static_mean_steps(profile, static['settle_s'].default, static['average_s'].default, roll)
        per_offset = lead + RAMP_S + (n_settle + n_avg) / profile.control_rate_hz
        total += (2 * (lead + abs(args.speed_hz - roll) / rate_hz_s) + len(sc.static_offsets(profile)) * per_offset
                  + lead + RAMP_S)
    if args.calibration in ('response', 'measured'):  # two injection captures and the possible recapture
        total += 3 * capture_s(args.speed_hz)
    if args.calibration == 'measured' and graph_compensation(args) == 'slow_roll':   # two PID injections there
        total += 2 * capture_s(roll)
    return total + lead + 0.1


def report_calibration(res, truth, radius_m: float, out: dict) -> None:
    """Print the self-calibration's fits with their residuals, the ZORC gain rule and, beside the calibrated
    identification, the nominal (and stiffness-only) one from the same captures; errors into ``out``."""
    rep = res.calibration_report
    lengths = rep.get('capture_lengths', [])
    if lengths:
        print('  capture lengths (1× standard error / magnitude, target '
              f"{100 * lengths[0]['target']:.2g} %, amb_balancing.capture_rule): "
              + ', '.join(f"{e['label']} {e['revolutions']} rev {100 * e['relative_stderr']:.2g} %"
                          for e in lengths))
    for warning in rep.get('warnings', []):
        print(f'balance_scenario: warning: {warning}', file=sys.stderr)
    if res.calibration == 'nominal':
        return
    st = rep['stiffness']
    ki, kx = st['current_stiffness_n_per_a'], st['position_stiffness_n_per_m']
    offsets = ', '.join(f'{o:g}' for o in st['offsets_um'])
    print(f"  calibration stiffness ({st['points']} static offsets {offsets} µm):"
          f" k_i " + ' '.join(f'{c} {v:.2f}' for c, v in ki.items()) + ' N/A; k_x/g '
          + ' '.join(f'{b} {v:.4g}' for b, v in kx.items()) + ' N/m')
    def fitted(v):         # NaN: the channel had no fit of that kind (null once through JSON, --graph)
        return v is not None and math.isfinite(v)
    loaded = [f'{c} {v:.3g} N' for c, v in st['residual_rms_n'].items() if fitted(v)]
    unloaded = [f'{c} {v * 1e3:.3g} mA' for c, v in st['residual_rms_a'].items() if fitted(v)]
    print('    residual rms: ' + ', '.join(loaded) + '; ' + ', '.join(unloaded))
    for key in ('response', 'response_second'):
        if key in rep:
            rs = rep[key]
            print(f"  calibration response @ {rs['speed_hz']:g} Hz "
                  f"(injected 1× current {rs['injected_current_a']:.3f} A):"
                  f" sensor gain A {rs['sensor_gain']['A']:.4f} B {rs['sensor_gain']['B']:.4f};"
                  f" residual of M vs diag(g)·M_model {rs['residual']:.2%}")
    z = rep.get('zorc', {})
    if 'gain' in z:
        print(f"  ZORC gain {z['gain']:.3g} (exact bound {z['bound']:.3g} on the {z['loop']} loop, margin "
              f"{z['margin']:.2f}×; rule min(nominal {z['nominal_gain']:g}, bound/2))")
    if truth is None:
        return
    out['error_variants'] = {}
    for name in ('nominal', 'stiffness', 'response'):
        if name in res.variants:
            err = bal.compare(res.variants[name], truth)
            out['error_variants'][name] = err
            print(f'  beside it, {name} on the same captures: ' + ', '.join(
                f"{p} {e['mag_err']:+.2%} {e['deg_err']:+.2f}°" for p, e in err.items()))
    err = bal.compare(res.identified, truth)
    print(f'  {res.calibration}-calibrated: ' + ', '.join(f"{p} {e['mag_err']:+.2%} {e['deg_err']:+.2f}°"
                                                        for p, e in err.items()))


def graph_calibration_report(res: dict, truth, radius_m: float, out: dict) -> None:
    """:func:`report_calibration` on balancing_node's JSON result (its variants as mass and angle)."""
    from types import SimpleNamespace

    def unbalance(planes: dict, name: str) -> bal.Unbalance:
        return bal.Unbalance(np.array([planes[p]['mass_mg'] * 1e-6 * radius_m
                                       * complex(math.cos(math.radians(planes[p]['angle_deg'])),
                                                 math.sin(math.radians(planes[p]['angle_deg']))) for p in 'AB']),
                             name)
    view = SimpleNamespace(calibration=res['calibration'], calibration_report=res['calibration_report'],
                           identified=bal.Unbalance(np.array([complex(d['re'], d['im'])
                                                              for d in res['identified_kgm']]), 'graph'),
                           variants={k: unbalance(v, k) for k, v in res['variants'].items()})
    report_calibration(view, truth, radius_m, out)


def report_correction(out: dict, truth, corr, rounded) -> None:
    """Print the correction (exact and disc-rounded) and, when the truth is known, the residual unbalance."""
    for p, (m, a) in zip('AB', corr.per_plane()):
        print(f'  correction {p}: {m * 1e6:8.1f} mg ∠ {math.degrees(a):7.1f}°')
    print('  rounded:    ' + ', '.join(f'{p} {m * 1e6:.0f} mg∠{math.degrees(a):.0f}°' for p, m, a in rounded.masses))
    if truth is None:
        return
    res_exact = bal.residual_unbalance(truth, corr)
    res_round = bal.residual_unbalance(truth, rounded)
    out['residual_ratio'] = res_exact['ratio']
    out['residual_ratio_rounded'] = res_round['ratio']
    print(f"  residual unbalance: exact A {res_exact['ratio']['A']:.2%} B {res_exact['ratio']['B']:.2%}; "
          f"rounded A {res_round['ratio']['A']:.2%} B {res_round['ratio']['B']:.2%}")


def graph_compensation(args) -> str:
    """The graph's runout compensation: slow roll or none (two-speed needs a second zero-current run)."""
    if args.compensation in ('two_speed', 'multi_speed'):
        raise bal.BalancingRefused('--graph supports --compensation slow_roll or none', 'graph_compensation')
    if getattr(args, 'injection_current_a', None) is not None:
        raise bal.BalancingRefused('--graph: --injection-current-a is in-process only (balancing_node designs its '
                                   'injections)', 'graph_injection')
    return args.compensation


def load_profile_for_graph(name):
    from amb_common.profiles import load_profile, resolve_profile_path
    return load_profile(resolve_profile_path(name))


def run_graph(args) -> dict:
    """--graph mode of :func:`run` (same truth / identified / correction / residual report)."""
    from amb_common.profiles import load_profile

    check_calibration_argument(args)
    profile = load_profile(args.profile)
    r = profile.correction_radius_m
    masses, runout = _disturbances(args, r)
    truth = bal.Unbalance.from_masses(masses)
    compensation = graph_compensation(args)
    print(f'profile {profile.name}; correction radius {r * 1e3:.1f} mm; speed {args.speed_hz:g} Hz; '
          f'method {args.method}; on the ROS graph (balancing_node, runout compensation: {compensation})')
    for p, u in zip('AB', truth.plane_kgm):
        print(f'  truth      {p}: {_fmt(u, r)}')
    res = _graph_run(args, profile, masses, runout, truth)
    ident = bal.Unbalance(np.array([complex(d['re'], d['im']) for d in res['identified_kgm']]), 'graph')
    corr = bal.Correction([(p, v['mass_mg'] * 1e-6, math.radians(v['angle_deg']))
                           for p, v in res['correction']['resultant'].items()], res['correction']['radius_m'])
    rounded = bal.Correction([(m['plane'], m['mass_mg'] * 1e-6, math.radians(m['angle_deg']))
                              for m in res['correction_rounded']['masses']], res['correction_rounded']['radius_m'])
    out = {'profile': profile.name, 'speed_hz': args.speed_hz, 'method': args.method, 'mode': 'graph',
           'truth': truth.as_dict(r), 'identified': ident.as_dict(r), 'correction': corr.as_dict(),
           'correction_rounded': rounded.as_dict(), 'graph_result': res}
    for p, u in zip('AB', ident.plane_kgm):
        print(f'  identified {p}: {_fmt(u, r)}   ({compensation} compensation; graph)')
    if masses:
        out['error'] = bal.compare(ident, truth)
    if res.get('calibration', 'nominal') != 'nominal':
        out['calibration'], out['calibration_report'] = res['calibration'], res['calibration_report']
    graph_calibration_report(res, truth if masses else None, r, out)     # nominal: the capture lengths only
    report_correction(out, truth if masses else None, corr, rounded)
    print('  attached on the graph: ' + ', '.join(f"{a['plane']} {a['mass_mg']:.1f} mg∠{a['angle_deg']:.1f}°"
                                                for a in res.get('attached', [])))
    return out


def build_parser() -> argparse.ArgumentParser:
    ap = cli.ArgumentParser(prog='balance_scenario', description=__doc__.split('\n')[0])
    ap.add_argument('--profile', default='thesis_compressor')
    ap.add_argument('--speed-hz', type=cli.positive_float, default=250.0)
    ap.add_argument('--mass-a', type=mass_argument, default='596mg@-140',
                    help="initial mass on plane A, e.g. '596mg@-140' ('' for none)")
    ap.add_argument('--mass-b', type=mass_argument, default='559mg@-125')
    ap.add_argument('--method', choices=('zorc', 'notch', 'influence'), default='zorc')
    ap.add_argument('--compensation', choices=COMPENSATIONS, default='slow_roll',
                    help='runout: a PID slow roll, a second zero-current speed (two_speed), the zero-current '
                         'speeds of --runout-speeds-hz (multi_speed) or none')
    ap.add_argument('--runout-speeds-hz', type=sweep_argument, default=[],
                    help="--compensation multi_speed: comma-separated zero-current speeds [Hz] besides --speed-hz "
                         "(at least one)")
    ap.add_argument('--calibration', choices=CALIBRATIONS, default=None,
                    help='zero-current methods: identify with the nominal loop model, with k_i/k_x identified on '
                         'the rig first (stiffness), with the loop response measured by injection (response), or '
                         'with the runout separated on measured maps too (measured: the default for zorc and '
                         'notch; influence: nominal)')
    ap.add_argument('--injection-current-a', type=cli.positive_float, default=None,
                    help='response / measured: the 1× coil current of each injection [A] (default: 10 %% of the '
                         'limit, at most 5 %% of the clearance; refused above saturation or 20 %% of the clearance)')
    ap.add_argument('--two-speed', action='store_true', help='influence method: use two speeds (§4.1.2)')
    ap.add_argument('--slow-roll-hz', type=cli.positive_float, default=None,
                    help='slow roll / second IC speed [Hz] (default: 30 Hz if clear of the loop\'s modes and S0 '
                         'peaks, else 0.75 of the lowest; a speed given is checked and refused near one)')
    ap.add_argument('--second-speed-hz', type=cli.positive_float, default=40.0,
                    help='second speed of the two-speed variants')
    ap.add_argument('--ic-control', choices=('pid', 'zorc', 'notch'), default='pid',
                    help='influence method: control during the vibration measurements')
    ap.add_argument('--trial-mg', type=cli.positive_float, default=500.0)
    ap.add_argument('--revolutions', type=cli.positive_int, default=None,
                    help='revolutions per capture (default: the zero-current methods, in-process and --graph, '
                         'extend each capture until its 1× standard error meets amb_balancing.capture_rule\'s '
                         'target; the influence '
                         f'method {INFLUENCE_REVOLUTIONS})')
    ap.add_argument('--runout-1x-um', type=cli.non_negative_float, default=0.5)
    ap.add_argument('--runout-harmonics-um', type=cli.non_negative_float, default=3.0)
    ap.add_argument('--sweep', type=sweep_argument, default=','.join(f'{f:g}' for f in DEFAULT_SWEEP_HZ),
                    help="comma-separated sweep speeds [Hz] ('' for none)")
    ap.add_argument('--apply-rounded', action='store_true', help='attach the disc-rounded correction')
    ap.add_argument('--in-process', action='store_true', default=True,
                    help='run in-process (the default)')
    ap.add_argument('--graph', action='store_true',
                    help='run the zero-current procedure on the ROS graph (graph harness + balancing_node)')
    ap.add_argument('--run-dir', default='', help='--graph: run directory (default: a new temporary one)')
    ap.add_argument('--json', default='')
    ap.add_argument('--plots', default='')
    ap.add_argument('--seed', type=cli.non_negative_int, default=0)
    add_truth_arguments(ap)
    return ap


def plant_overrides_of(args, profile) -> dict:
    """The plant's truth and imperfections from --truth / --mismatch (validated, absolute numbers)."""
    from amb_plant.truth import checked_plant_parameters, plant_overrides
    return checked_plant_parameters(profile, plant_overrides(getattr(args, 'truth', None),
                                                             getattr(args, 'mismatch', ())))


@cli.command('balance_scenario')
def main(argv=None) -> int:
    from amb_common.harness import GraphInterrupted
    args = build_parser().parse_args(argv)
    try:
        out = run_graph(args) if args.graph else run(args)
    except GraphInterrupted as stopped:
        print(f'balance_scenario: {stopped} (logs in {stopped.result.run_dir})', file=sys.stderr)
        return stopped.exit_code
    except bal.BalancingRefused as exc:
        print(f'balance_scenario: refused: {exc.reason}', file=sys.stderr)
        return 2
    if args.json:
        cli.write_json(args.json, out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
