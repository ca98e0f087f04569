"""Seed 002 §5.2 speed ramp: sensorless speed estimation and gyroscopic-effect suppression.

``speed_ramp --profile molecular_pump --from-hz 20 --to-hz 350 --rate-hz-s 1 [--in-process] [--json out.json]
[--plots dir] [--speed-source encoder|estimator] [--no-cross-feedback] [--hold-s 4] [--window-s 2]``

The scenario of §5.2: speed ramps at ``rate`` from ``from`` to ``to`` and holds; a synchronous tilt of
2e-5 rad at π/3 (the paper's "dynamic unbalance added on the plant output", modelled as order-1 sensor
runout on both planes, :func:`amb_controller.speed_estimation.tilt_runout`) and the profile's sensor
noise (3e-12 rad² on the tilt).  The rotor starts levitated (centred) at the start speed.

Printed: max and RMS |estimate − true| by speed band (estimate NaN counts as not locked), touchdowns, and
α's nutation (NF) and precession (PF) peak amplitudes at the end speed with cross-feedback and, from the
same state, after switching it off (without cross-feedback the model is unstable at 350 Hz, so that
amplitude grows with the window; the growth rates come from ``cross_feedback.discrete_stability``).

Lock-step determinism in sensorless mode: the controller's plug-ins at step k get the estimate published
from the sample of step k−1 (:class:`SensorlessController`); the graph version publishes the estimate with
the sample's step and the controller uses the one stamped k−1.  Everything here takes the plant and the
controller core as the nodes wrap them, so a graph run can reuse ``make_scenario``/``analyse``.
"""
from __future__ import annotations

import argparse
import copy
import json
import math
import os
import sys
import time

import numpy as np

from amb_plant.profiles import load_profile
from amb_plant.simulator import Disturbances, PlantSimulator, SpeedSchedule
from amb_controller.core import ControllerCore
from amb_controller.cross_feedback import build_cross_feedback, discrete_stability
from amb_controller.speed_estimation import SpeedEstimator, tilt_from_displacement, tilt_runout

SEED_TILT_RAD = 2e-5
SEED_TILT_PHASE_RAD = math.pi / 3


def make_scenario(profile, from_hz=20.0, to_hz=350.0, rate_hz_s=1.0, hold_s=4.0,
                  tilt_rad=SEED_TILT_RAD, tilt_phase_rad=SEED_TILT_PHASE_RAD, jump=None) -> Disturbances:
    """Ramp (or, with ``jump=(t_s, new_hz)``, a constant speed that steps) plus the seed's output tilt."""
    if jump is not None:
        t_jump, new_hz = jump
        eps = profile.control_period_s * 0.5
        speed = SpeedSchedule([0.0, t_jump, t_jump + eps], [from_hz, from_hz, new_hz])
    else:
        ramp_s = abs(to_hz - from_hz) / rate_hz_s
        speed = SpeedSchedule([0.0, ramp_s, ramp_s + max(hold_s, 1e-3)], [from_hz, to_hz, to_hz])
    runout = tilt_runout(profile, tilt_rad, tilt_phase_rad) if tilt_rad > 0 else []
    return Disturbances(runout=runout, speed=speed)


class SensorlessController:
    """Controller core + speed estimator; the plug-ins get the speed of the previous sample.

    ``speed_source='encoder'``: plug-ins get the encoder speed (the estimator still runs, for the figures);
    ``'estimator'``: they get the estimate published for step k−1 (NaN, not locked, is passed as 0 Hz: no
    speed information, no speed-dependent action).
    """

    def __init__(self, core: ControllerCore, estimator: SpeedEstimator, speed_source: str = 'encoder'):
        if speed_source not in ('encoder', 'estimator'):
            raise ValueError("speed_source must be 'encoder' or 'estimator'")
        self.core = core
        self.estimator = estimator
        self.speed_source = speed_source
        self.previous_estimate_hz = math.nan

    def step(self, displacement_m, angle_rad, encoder_speed_hz):
        if self.speed_source == 'encoder':
            speed = encoder_speed_hz
        else:
            speed = self.previous_estimate_hz if self.previous_estimate_hz == self.previous_estimate_hz else 0.0
        command = self.core.step(displacement_m, angle_rad, speed)
        self.previous_estimate_hz = self.estimator.update(displacement_m)
        return command


def build(profile, cross_feedback=True, speed_source='encoder', estimator_params=None, cf_params=None):
    core = ControllerCore(profile)
    if cross_feedback:
        core.command_plugins.append(build_cross_feedback(profile, cf_params))
    return SensorlessController(core, SpeedEstimator(profile, estimator_params), speed_source)


def run(plant: PlantSimulator, ctrl: SensorlessController, n_steps: int, decimate: int = 100,
        full_rate_tail: int = 0) -> dict:
    """Step the loop; decimated speed/estimate record, full-rate displacement for the last steps."""
    rows = (n_steps + decimate - 1) // decimate
    t = np.zeros(rows)
    true_hz = np.zeros(rows)
    est_hz = np.zeros(rows)
    raw_hz = np.zeros(rows)
    locked = np.zeros(rows, dtype=bool)
    tail = np.zeros((full_rate_tail, 5))
    touchdowns = []
    est = ctrl.estimator
    tail_start = n_steps - full_rate_tail
    for n in range(n_steps):
        meas = plant.measure()
        command = ctrl.step(meas.displacement_m, meas.angle_rad, meas.speed_hz)
        if n % decimate == 0:
            r = n // decimate
            t[r] = meas.time_s
            true_hz[r] = meas.speed_hz
            est_hz[r] = ctrl.previous_estimate_hz
            raw_hz[r] = est.omega / (2 * math.pi)
            locked[r] = est.locked
        if n >= tail_start:
            tail[n - tail_start] = meas.displacement_m
        plant.advance(command)
        if plant.events:
            for ev in plant.take_events():
                if ev.kind == 'touchdown':
                    touchdowns.append((ev.step, ev.channel))
    return {'time_s': t, 'true_hz': true_hz, 'estimate_hz': est_hz, 'raw_hz': raw_hz, 'locked': locked,
            'tail_displacement_m': tail, 'touchdowns': touchdowns}


def error_bands(rec: dict, edges=(20, 50, 100, 150, 200, 250, 300, 350.001)) -> list[dict]:
    out = []
    err = np.abs(rec['estimate_hz'] - rec['true_hz'])
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (rec['true_hz'] >= lo) & (rec['true_hz'] < hi)
        if not np.any(sel):
            continue
        e = err[sel]
        unlocked = int(np.sum(~np.isfinite(e)))
        fin = e[np.isfinite(e)]
        out.append({'band_hz': [lo, round(hi)], 'samples': int(sel.sum()), 'not_locked': unlocked,
                    'max_hz': float(np.max(fin)) if fin.size else math.nan,
                    'rms_hz': float(np.sqrt(np.mean(fin ** 2))) if fin.size else math.nan})
    return out


def alpha_peaks(profile, displacement_m, speed_hz) -> dict:
    """Nutation and precession peak amplitudes of α (Hann window, amplitude-corrected) [rad and dB]."""
    alpha, _ = tilt_from_displacement(profile, displacement_m)
    alpha = alpha - np.mean(alpha)
    n = alpha.size
    win = np.hanning(n)
    spec = np.abs(np.fft.rfft(alpha * win)) * 2.0 / np.sum(win)
    f = np.fft.rfftfreq(n, profile.control_period_s)
    ratio = profile.inertia_polar_kgm2 / profile.inertia_radial_kgm2
    nf_band = (f > 0.5 * ratio * speed_hz) & (f < min(0.97 * speed_hz, 1.3 * ratio * speed_hz))
    pf_band = (f > 0.3) & (f < 20.0)
    res = {}
    for name, band in (('nutation', nf_band), ('precession', pf_band)):
        i = np.flatnonzero(band)[np.argmax(spec[band])]
        res[name] = {'freq_hz': float(f[i]), 'amplitude_rad': float(spec[i]),
                     'db': float(20 * math.log10(max(spec[i], 1e-300)))}
    return res


def speed_ramp(profile_name='molecular_pump', from_hz=20.0, to_hz=350.0, rate_hz_s=1.0, hold_s=4.0,
               window_s=2.0, speed_source='encoder', cross_feedback=True, seed=0, compare_off=True,
               estimator_params=None, log=print) -> dict:
    profile = load_profile(profile_name)
    dist = make_scenario(profile, from_hz, to_hz, rate_hz_s, hold_s)
    plant = PlantSimulator(profile, dist, seed=seed, initial_state='centred')
    ctrl = build(profile, cross_feedback, speed_source, estimator_params)
    n_ramp = int(round((abs(to_hz - from_hz) / rate_hz_s + hold_s) / profile.control_period_s))
    n_tail = int(round(window_s / profile.control_period_s))
    t0 = time.perf_counter()
    rec = run(plant, ctrl, n_ramp, full_rate_tail=n_tail)
    wall = time.perf_counter() - t0
    result = {'profile': profile.name, 'from_hz': from_hz, 'to_hz': to_hz, 'rate_hz_s': rate_hz_s,
              'speed_source': speed_source, 'cross_feedback': cross_feedback, 'steps': n_ramp,
              'wall_s': wall, 'steps_per_s': n_ramp / wall, 'touchdowns': rec['touchdowns'],
              'error_bands': error_bands(rec)}
    above = rec['true_hz'] > 50.0
    err = np.abs(rec['estimate_hz'] - rec['true_hz'])[above]
    result['max_error_above_50hz'] = float(np.max(np.where(np.isfinite(err), err, np.inf))) if err.size else math.nan
    result['peaks_with'] = alpha_peaks(profile, rec['tail_displacement_m'], to_hz) if cross_feedback else None
    if compare_off and cross_feedback:
        plant_off = copy.deepcopy(plant)
        ctrl_off = copy.deepcopy(ctrl)
        ctrl_off.core.command_plugins = [p for p in ctrl_off.core.command_plugins if p.name != 'cross_feedback']
        rec_off = run(plant_off, ctrl_off, n_tail, full_rate_tail=n_tail)
        result['peaks_without'] = alpha_peaks(profile, rec_off['tail_displacement_m'], to_hz)
        result['touchdowns_without'] = rec_off['touchdowns']
        result['drop_db'] = {k: result['peaks_without'][k]['db'] - result['peaks_with'][k]['db']
                             for k in ('nutation', 'precession')}
    result['stability_at_end'] = {'without': discrete_stability(profile, to_hz, False),
                                  'with': discrete_stability(profile, to_hz, True)}
    result['_record'] = rec
    return result


def _print(result, out=sys.stdout):
    w = out.write
    w(f"profile {result['profile']}: {result['from_hz']} -> {result['to_hz']} Hz at {result['rate_hz_s']} Hz/s, "
      f"speed source {result['speed_source']}, cross-feedback {'on' if result['cross_feedback'] else 'off'}\n")
    w(f"  {result['steps']} steps in {result['wall_s']:.1f} s ({result['steps_per_s']:.0f} steps/s)\n")
    w('  estimation error |estimate - true| by band (seed: 1.48 Hz max sim, 2.04 Hz rig):\n')
    for b in result['error_bands']:
        w(f"    {b['band_hz'][0]:>4}-{b['band_hz'][1]:<4} Hz  max {b['max_hz']:.3f} Hz  rms {b['rms_hz']:.3f} Hz"
          f"  not locked {b['not_locked']}/{b['samples']}\n")
    w(f"  max error above 50 Hz: {result['max_error_above_50hz']:.3f} Hz\n")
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
            w(f"  touchdowns in the window without CF: {len(result['touchdowns_without'])}\n")
    st = result['stability_at_end']
    w(f"  discrete closed loop at {result['to_hz']} Hz: without CF spectral radius "
      f"{st['without']['spectral_radius']:.6f} unstable modes (Hz, 1/s) {st['without']['unstable_modes']}; "
      f"with CF {st['with']['spectral_radius']:.6f}\n")


def _plots(result, directory):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--profile', default='molecular_pump')
    ap.add_argument('--from-hz', type=float, default=20.0)
    ap.add_argument('--to-hz', type=float, default=350.0)
    ap.add_argument('--rate-hz-s', type=float, default=1.0)
    ap.add_argument('--hold-s', type=float, default=4.0)
    ap.add_argument('--window-s', type=float, default=2.0)
    ap.add_argument('--speed-source', choices=('encoder', 'estimator'), default='encoder')
    ap.add_argument('--no-cross-feedback', action='store_true')
    ap.add_argument('--in-process', action='store_true', help='run in-process (the only mode so far)')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--json')
    ap.add_argument('--plots')
    a = ap.parse_args(argv)
    if not a.in_process:
        print('speed_ramp: graph mode is not implemented yet; running in-process', file=sys.stderr)
    result = speed_ramp(a.profile, a.from_hz, a.to_hz, a.rate_hz_s, a.hold_s, a.window_s, a.speed_source,
                        not a.no_cross_feedback, a.seed)
    _print(result)
    if a.plots:
        _plots(result, a.plots)
    if a.json:
        with open(a.json, 'w', encoding='utf-8') as fh:
            json.dump({k: v for k, v in result.items() if not k.startswith('_')}, fh, indent=2, default=float)
    return 0


if __name__ == '__main__':
    sys.exit(main())
