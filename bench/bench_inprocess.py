#!/usr/bin/env python3
"""In-process closed-loop rates from one run, side by side: the per-step path (plant.measure, controller.step,
plant.advance from Python) against the compiled whole loop (amb_balancing.compiled_loop, N steps per numba call),
on thesis_rig with its imperfections on (noise, filter, amplifier, eddy lag, nonlinear force, drive ripple and
jitter, bending mode, truth), at a constant 250 Hz with unbalance and runout, for PID alone, PID + ZORC and PID +
cross-feedback (the command plug-in, seed 002).  Goal: ratio >= 15 and >= 2M steps/s for PID + ZORC.
The twin's cost: the compiled PID + ZORC with thesis_rig's issue-23 pieces on (as shipped) against off, same run
(goal: at most 1.5x).

speed_ramp: the sensorless ramp of seed 002 §5.2 in-process (molecular_pump, the FLL estimator feeding the
cross-feedback through SpeedHold, seed tilt and noise), ``--ramp-s`` of a 1 Hz/s ramp from 100 Hz, per-step vs
compiled in the same run: steps per second of the stepping (speed_ramp.run, the report's record included) and the
wall time of the whole speed_ramp call (with its analysis: discrete stability, gyroscopic peaks).

Campaign throughput: the wall time of one balance_scenario in-process case (ZORC zero-current procedure, no
sweep, 20 revolutions per capture) on each path, in the same run.

    python bench/bench_inprocess.py [--per-step-steps 20000] [--compiled-steps 1000000] [--ramp-s 4] [--json out.json]

Rates are per wall-clock second (the keys the goal reads); per CPU second of the process alongside, which is
what a loaded shared machine still measures fairly.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import sys
import time

from amb_common import cli

CASES = {'pid': {}, 'pid+zorc': {'suppression.method': 'zorc'}, 'pid+cross_feedback': {'cross_feedback': True}}


# thesis_rig's twin pieces (issue 23) switched off: the exact angle, the angle-indexed delay line, no latency,
# back-EMF, ripple, current-sensor noise or drive speed error
TWIN_OFF_PLANT = {'imperfections.amplifier.command_delay_s': 0.0, 'imperfections.amplifier.back_emf': False,
                  'imperfections.amplifier.hysteresis_band_a': 0.0, 'imperfections.current_sensor.noise_rms_a': 0.0,
                  'imperfections.speed.steady_error_fraction': 0.0}


def twin_cost(profile, steps: int) -> dict:
    """Compiled PID + ZORC on thesis_rig with its twin pieces on (as shipped) and off, one after the other."""
    from amb_common.angle_sensing import with_angle_sensor

    on, on_cpu = rate(profile, {'suppression.method': 'zorc'}, steps, True)
    off_profile = with_angle_sensor(profile)
    off, off_cpu = rate(off_profile, {'suppression.method': 'zorc', 'suppression.timing': 'angle',
                                      'plant': TWIN_OFF_PLANT}, steps, True)
    return {'what': 'compiled PID + ZORC, thesis_rig at 250 Hz: keyphasor, set-speed timing, fitted latency, back-EMF, '
                    'hysteresis ripple, current-sensor noise, drive speed error on vs off',
            'on_steps_per_s': on, 'off_steps_per_s': off, 'cost': off / on, 'cost_per_cpu_s': off_cpu / on_cpu,
            'goal_max_cost': 1.5, 'met': off_cpu / on_cpu <= 1.5}


def fresh(profile, params):
    from amb_common.disturbances import Disturbances, RunoutHarmonic, SpeedSchedule, UnbalanceMass
    from amb_controller.core import ControllerCore
    from amb_controller.plugins import build_plugins
    from amb_plant.simulator import PlantSimulator

    dist = Disturbances(masses=[UnbalanceMass('A', 3e-4, 0.5, profile.correction_radius_m)],
                        runout=[RunoutHarmonic('A', 1, 1e-6, 0.3)], speed=SpeedSchedule.constant(250.0))
    plant = PlantSimulator(profile, dist, seed=1, initial_state='centred', plant_parameters=params.get('plant'))
    core = ControllerCore(profile)
    suppression = {k: v for k, v in params.items() if k.startswith('suppression.')}
    if suppression:
        core.error_plugins.extend(build_plugins(profile, suppression)[0])
    if params.get('cross_feedback'):
        from amb_controller.cross_feedback import build_cross_feedback
        core.command_plugins.append(build_cross_feedback(profile))
    return plant, core


def rate(profile, params, steps: int, compiled: bool) -> tuple[float, float]:
    """(steps per wall-clock second, steps per CPU second of this process)."""
    from amb_balancing.closed_loop import run_closed_loop

    plant, core = fresh(profile, params)
    run_closed_loop(plant, core, 2000, record=False, compiled=compiled)      # compile / load, and settle
    start, cpu = time.perf_counter(), time.process_time()
    run_closed_loop(plant, core, steps, record=False, compiled=compiled)
    return steps / (time.perf_counter() - start), steps / (time.process_time() - cpu)


def ramp_rate(ramp_s: float, compiled: bool) -> tuple[float, float, float]:
    """(steps per wall-clock second of the stepping, wall-clock seconds of the whole speed_ramp call, the largest
    |estimate - true| once locked above 50 Hz) of speed_ramp's in-process ramp (module docstring) on one path."""
    from amb_balancing.speed_ramp import speed_ramp

    kwargs = dict(hold_s=0.1, window_s=0.1, speed_source='estimator', compare_off=False, log=None,
                  estimator_params={'initial_speed_hz': 100.0}, compiled=compiled)
    speed_ramp('molecular_pump', 100.0, 100.02, 1.0, **kwargs)     # compile / load
    start = time.perf_counter()
    result = speed_ramp('molecular_pump', 100.0, 100.0 + ramp_s, 1.0, **kwargs)
    return result['steps_per_s'], time.perf_counter() - start, result['max_error_once_locked_above_50hz']


def campaign_case_s(compiled: bool) -> float:
    from amb_balancing import balance_scenario, closed_loop

    closed_loop.COMPILED = compiled
    try:
        start = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):
            # 20 revolutions per capture, fixed: the figure compares the two paths on the same work
            code = balance_scenario.main(['--profile', 'thesis_rig', '--method', 'zorc', '--sweep', '', '--seed', '3',
                                          '--revolutions', '20'])
        if code not in (0, None):
            raise RuntimeError(f'balance_scenario exited {code}')
        return time.perf_counter() - start
    finally:
        closed_loop.COMPILED = True


@cli.command('bench_inprocess')
def main() -> int:
    parser = cli.ArgumentParser(prog='bench_inprocess', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--per-step-steps', type=int, default=20000)
    parser.add_argument('--compiled-steps', type=int, default=1000000)
    parser.add_argument('--ramp-s', type=float, default=4.0, help='length of the speed_ramp case [s] (0: skip it)')
    parser.add_argument('--no-campaign', action='store_true', help='skip the balance_scenario case')
    parser.add_argument('--json', default='')
    args = parser.parse_args()
    from amb_common.profiles import load_profile

    profile = load_profile('thesis_rig')
    out: dict = {'profile': 'thesis_rig', 'speed_hz': 250.0}
    print(f'{"loop":<20} {"per-step [steps/s]":>20} {"compiled [steps/s]":>20} {"ratio":>8}')
    for name, params in CASES.items():
        per_step, per_step_cpu = rate(profile, params, args.per_step_steps, False)
        compiled, compiled_cpu = rate(profile, params, args.compiled_steps, True)
        out[name] = {'per_step_steps_per_s': per_step, 'compiled_steps_per_s': compiled,
                     'ratio': compiled / per_step, 'per_step_steps_per_cpu_s': per_step_cpu,
                     'compiled_steps_per_cpu_s': compiled_cpu}
        print(f'{name:<20} {per_step:>20,.0f} {compiled:>20,.0f} {compiled / per_step:>8.1f}'
              f'   (per CPU second: {per_step_cpu:,.0f} / {compiled_cpu:,.0f})')
    if args.ramp_s > 0.0:
        per_step, per_step_s, error_per_step = ramp_rate(args.ramp_s, False)
        compiled, compiled_s, error_compiled = ramp_rate(args.ramp_s, True)
        out['speed_ramp'] = {'what': f'speed_ramp in-process, molecular_pump, FLL + cross-feedback, 100 -> '
                                     f'{100.0 + args.ramp_s:g} Hz at 1 Hz/s',
                             'per_step_steps_per_s': per_step, 'compiled_steps_per_s': compiled,
                             'ratio': compiled / per_step, 'per_step_call_s': per_step_s, 'compiled_call_s': compiled_s,
                             'max_error_once_locked_hz': [error_per_step, error_compiled]}
        print(f'{"speed_ramp":<20} {per_step:>20,.0f} {compiled:>20,.0f} {compiled / per_step:>8.1f}'
              f'   (whole call {per_step_s:.2f} s / {compiled_s:.2f} s; max error once locked '
              f'{error_per_step:.4f} / {error_compiled:.4f} Hz)')
    if not args.no_campaign:
        campaign_case_s(True)            # compile / load everything the case uses once
        before = campaign_case_s(False)
        after = campaign_case_s(True)
        out['campaign_case'] = {'what': 'balance_scenario --profile thesis_rig --method zorc --sweep "" (in-process)',
                                'per_step_s': before, 'compiled_s': after, 'ratio': before / after}
        print(f'campaign case (balance_scenario, zorc, thesis_rig): per-step {before:.2f} s, compiled {after:.2f} s '
              f'({before / after:.1f}x)')
    twin = out['twin'] = twin_cost(profile, args.compiled_steps)
    print(f'twin pieces (issue 23), compiled PID + ZORC: on {twin["on_steps_per_s"]:,.0f}, off '
          f'{twin["off_steps_per_s"]:,.0f} steps/s: cost {twin["cost"]:.2f}x (per CPU second '
          f'{twin["cost_per_cpu_s"]:.2f}x; goal <= 1.5x: {"met" if twin["met"] else "NOT met"})')
    zorc = out['pid+zorc']
    met = zorc['ratio'] >= 15.0 and zorc['compiled_steps_per_s'] >= 2e6 and out['pid']['ratio'] >= 15.0
    out['goal'] = {'ratio_min': 15.0, 'pid_zorc_min_steps_per_s': 2e6, 'met': met}
    print(f'goal (ratio >= 15, PID + ZORC >= 2M steps/s): {"met" if met else "NOT met"}')
    if args.json:
        cli.write_json(args.json, out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
