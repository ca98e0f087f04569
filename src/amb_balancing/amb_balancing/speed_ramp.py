"""Seed 002 §5.2 speed ramp: sensorless speed estimation and gyroscopic-effect suppression.

``speed_ramp --profile molecular_pump --from-hz 20 --to-hz 350 --rate-hz-s 1 [--in-process] [--json out.json]
[--plots dir] [--speed-source encoder|estimator] [--no-cross-feedback] [--hold-s 4] [--window-s 2]
[--lead-s 0] [--estimator NAME=VALUE ...] [--run-dir DIR] [--timeout-s S]
[--jump-s T --jump-to-hz F] [--decimate N]``

Without ``--in-process`` the ramp runs in the ROS graph (:func:`speed_ramp_graph`): plant_node,
controller_node (``speed_source``, ``cross_feedback.enabled``) and speed_estimator_node as processes,
run by the graph harness (amb_common.harness; the plant's start gate waits for the estimator too, so
every node starts at once); the report comes from the plant's trace (true speed, displacement) and
summary (touchdowns) and the estimator's trace (``trace_file``: step, speed_hz, locked).  The graph runs only a few
hundred lock-step steps per second, so the full seed ramp (3.3 M steps) takes hours there; use a short
ramp (``--from-hz 100 --to-hz 101 --lead-s 1.5``).  The comparison without cross-feedback is in-process only.
In-process the ramp steps on ``closed_loop.run_closed_loop``'s compiled whole loop (estimator, SpeedHold,
cross-feedback and plant in one numba kernel, bit-identical to the per-step path: ``speed_ramp(...,
compiled=False)``); the seed's 3.34 M-step ramp takes about a minute there.

The scenario of §5.2: speed ramps at ``rate`` from ``from`` to ``to`` and holds; a synchronous tilt of
2e-5 rad at π/3 (the paper's "dynamic unbalance added on the plant output", modelled as order-1 sensor
runout on both planes, :func:`amb_controller.speed_estimation.tilt_runout`) and the profile's sensor
noise (3e-12 rad² on the tilt).  The rotor starts levitated (centred) at the start speed (``--from-hz 0``:
start-up from standstill; the report's ``first_lock_*`` say at which speed the estimator locked).  The
estimator is ``speed_estimator.method`` (``--estimator method=notch`` for the seed's, default the FLL).

Printed (and in ``--json``): max and RMS |estimate − true| by speed band (decimated record; estimate NaN
counts as not locked), the same check at EVERY sample above 50 Hz (``full_rate_above_50hz``), touchdowns,
and the nutation (NF) / precession (PF) comparison at the end speed:

* ``gyroscopic`` (window-independent, the figure to quote): steady-state peaks of α over ambient noise from
  the linear discrete closed loop's frequency response, disturbance = the seed's noise added on the plant
  output (``cross_feedback.gyroscopic_peaks``).  Without cross-feedback the pump model is unstable at
  350 Hz (nutation and precession modes grow), so its steady-state peaks are unbounded (inf) and the
  modes' growth rates are reported; ``gyroscopic_time_domain_check`` compares the end window's Welch
  spectrum of α (loop with cross-feedback) with that prediction.
* ``peaks_with`` / ``peaks_without`` / ``drop_db`` (window-DEPENDENT, information only): single-window
  spectra at the end and, from the same state, after switching the cross-feedback off for ``window_s``;
  the loop then diverges (and touches down), so these grow with the window.

Speed jump (``--jump-s T --jump-to-hz F``, in-process): ``from`` until T, then F for ``hold_s``; the report
adds ``reacquisition`` (:func:`reacquisition`: time after the jump from which every recorded sample is
locked and within 0.5 Hz; record every ``--decimate`` steps, default 10 = 1 ms at 10 kHz).  For a
sensorless run start the estimator locked (``--estimator initial_speed_hz=F0``): while the estimate is
unpublished the controller holds the last locked one (``speed_estimation.SpeedHold``), so cross-feedback
stays on through the jump.

Lock-step determinism in sensorless mode: the controller's plug-ins at step k get SpeedHold's speed from the
estimate published from the sample of step k−1 (:class:`SensorlessController`); the graph version publishes
the estimate with the sample's step and the controller uses the one stamped k−1.  Everything here takes the
plant and the controller core as the nodes wrap them, so a graph run can reuse ``make_scenario``/``analyse``.
"""
from __future__ import annotations

import copy
import math
import time

import numpy as np


from amb_common.angle_sensing import angle_sensor_of
from amb_common.profiles import ProfileError, load_profile
from amb_common.disturbances import Disturbances, SpeedSchedule
from amb_plant.simulator import PlantSimulator
from amb_plant.truth import checked_plant_parameters
from amb_controller.core import ControllerCore
from amb_controller.cross_feedback import (build_cross_feedback, discrete_stability, gyroscopic_peaks,
                                          profile_speed_source)
from amb_controller.speed_estimation import (SpeedEstimator, SpeedHold, array_slot, tilt_from_displacement,
                                             tilt_runout)

SEED_TILT_RAD = 2e-5
SEED_TILT_PHASE_RAD = math.pi / 3


def speed_points(from_hz, to_hz, rate_hz_s, hold_s, lead_s=0.0, jump=None) -> tuple[list, list]:
    """(times_s, speeds_hz) of the ramp: hold ``from`` for ``lead_s``, ramp at ``rate``, hold ``to``.
    With ``jump=(t_s, new_hz)`` instead: ``from`` until t_s, then (within 1 µs) ``new_hz`` for ``hold_s``."""
    if jump is not None:
        t_jump, new_hz = float(jump[0]), float(jump[1])
        return ([0.0, t_jump, t_jump + 1e-6, t_jump + max(hold_s, 1e-3)],
                [float(from_hz), float(from_hz), new_hz, new_hz])
    ramp_s = abs(to_hz - from_hz) / rate_hz_s
    times, speeds = [0.0], [from_hz]
    if lead_s > 0.0:
        times.append(lead_s)
        speeds.append(from_hz)
    times += [lead_s + ramp_s, lead_s + ramp_s + max(hold_s, 1e-3)]
    speeds += [to_hz, to_hz]
    return [float(t) for t in times], [float(v) for v in speeds]


def ramp_steps(profile, from_hz, to_hz, rate_hz_s, hold_s, lead_s=0.0, jump=None) -> int:
    if jump is not None:
        return int(round((float(jump[0]) + hold_s) / profile.control_period_s))
    return int(round((lead_s + abs(to_hz - from_hz) / rate_hz_s + hold_s) / profile.control_period_s))


def scenario_disturbances(profile, from_hz=20.0, to_hz=350.0, rate_hz_s=1.0, hold_s=4.0, lead_s=0.0,
                          tilt_rad=SEED_TILT_RAD, tilt_phase_rad=SEED_TILT_PHASE_RAD, jump=None) -> dict:
    """The scenario-file ``disturbances`` mapping of the ramp (what the graph's plant_node receives)."""
    times, speeds = speed_points(from_hz, to_hz, rate_hz_s, hold_s, lead_s, jump)
    runout = [{'plane': r.plane, 'order': int(r.order), 'amplitude_m': float(r.amplitude_m),
               'phase_deg': float(math.degrees(r.phase_rad))}
              for r in (tilt_runout(profile, tilt_rad, tilt_phase_rad) if tilt_rad > 0 else [])]
    return {'runout': runout, 'speed': {'times_s': times, 'speeds_hz': speeds}}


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
    ``'estimator'``: they get what :class:`SpeedHold` makes of the estimate published for step k−1 (the
    estimate while locked; while not, the last locked one extrapolated at its acceleration, clamped; 0 Hz
    before the first lock), as controller_node does in the graph.  ``speed_fed_hz`` is the speed the
    plug-ins got at the last step.

    The step's state (the last published estimate, its acceleration and lock, the speed fed) lives in the array
    ``published``, which amb_balancing.compiled_loop steps in place with the same kernels (SpeedHold's
    ``hold_kernel``, the core's, the estimator's ``estimator_kernel``) in this order.
    """

    def __init__(self, core: ControllerCore, estimator: SpeedEstimator, speed_source: str = 'encoder'):
        if speed_source not in ('encoder', 'estimator'):
            raise ValueError("speed_source must be 'encoder' or 'estimator'")
        self.core = core
        self.estimator = estimator
        self.speed_source = speed_source
        self.hold = SpeedHold(core.profile)
        self.published = np.array([math.nan, 0.0, 0.0, 0.0])

    previous_estimate_hz = array_slot(0, array='published')
    previous_accel_hz_s = array_slot(1, array='published')
    previous_locked = array_slot(2, bool, 'published')
    speed_fed_hz = array_slot(3, array='published')

    def step(self, displacement_m, angle_rad, encoder_speed_hz, reading=None):
        angle_rad, sensed_speed_hz = self.core.sense(angle_rad, encoder_speed_hz, reading)
        if self.speed_source == 'encoder':
            speed = sensed_speed_hz
        else:
            speed = self.hold.update(self.previous_estimate_hz, self.previous_accel_hz_s, self.previous_locked)
        self.speed_fed_hz = speed
        command = self.core.step_sensed(displacement_m, angle_rad, speed)
        est = self.estimator
        self.previous_estimate_hz = est.update(displacement_m)
        self.previous_accel_hz_s = est.accel_hz_s
        self.previous_locked = est.locked
        return command


def build(profile, cross_feedback=True, speed_source='encoder', estimator_params=None, cf_params=None):
    core = ControllerCore(profile)
    if cross_feedback:
        core.command_plugins.append(build_cross_feedback(profile, cf_params))
    return SensorlessController(core, SpeedEstimator(profile, estimator_params), speed_source)


RUN_CHUNK = 1 << 16      # steps per run_closed_loop call of :func:`run` (its full-rate record is per chunk)


def run(plant: PlantSimulator, ctrl: SensorlessController, n_steps: int, decimate: int = 100,
        full_rate_tail: int = 0, check_above_hz: float = 50.0, compiled: bool | None = None) -> dict:
    """Step the loop; decimated speed/estimate record, full-rate displacement for the last steps.

    The steps are ``closed_loop.run_closed_loop``'s (the compiled whole loop; ``compiled`` False: the per-step
    reference), in chunks of RUN_CHUNK steps recorded at full rate, from which the decimated record, the tail
    and the checks are taken.  Full-rate check (every sample, not only the decimated record): while the true
    speed is above ``check_above_hz``, the largest |estimate − true| (``max_error_full_rate_hz``) and the number
    of samples without a published estimate (``not_locked_full_rate``)."""
    from amb_balancing.closed_loop import run_closed_loop

    rows = (n_steps + decimate - 1) // decimate
    t = np.zeros(rows)
    true_hz = np.zeros(rows)
    est_hz = np.zeros(rows)
    raw_hz = np.zeros(rows)
    fed_hz = np.zeros(rows)
    locked = np.zeros(rows, dtype=bool)
    tail = np.zeros((full_rate_tail, 5))
    touchdowns = []
    tail_start = n_steps - full_rate_tail
    max_err = 0.0
    not_locked = 0
    checked = 0
    period = plant.period_s
    n = 0
    while n < n_steps:
        chunk = min(RUN_CHUNK, n_steps - n)
        rec = run_closed_loop(plant, ctrl, chunk, record=True, decimate=1, compiled=compiled)
        true = rec.true_speed_hz                # the estimate is judged against the rotor's own speed
        above = true > check_above_hz
        checked += int(np.count_nonzero(above))
        err = np.abs(rec.estimate_hz[above] - true[above])
        missing = np.isnan(err)
        not_locked += int(np.count_nonzero(missing))
        if not missing.all():
            max_err = max(max_err, float(np.max(err[~missing])))
        first = -n % decimate              # the chunk's first step on the decimated grid
        rows_here = slice((n + first) // decimate, (n + first) // decimate + len(range(first, chunk, decimate)))
        t[rows_here] = rec.step[first::decimate] * period
        true_hz[rows_here] = true[first::decimate]
        est_hz[rows_here] = rec.estimate_hz[first::decimate]
        raw_hz[rows_here] = rec.raw_estimate_hz[first::decimate]
        fed_hz[rows_here] = rec.fed_speed_hz[first::decimate]
        locked[rows_here] = rec.estimate_locked[first::decimate]
        if n + chunk > tail_start:
            skip = max(0, tail_start - n)
            tail[n + skip - tail_start:n + chunk - tail_start] = rec.displacement_m[skip:]
        touchdowns += [(ev.step, ev.channel) for ev in plant.take_events() if ev.kind == 'touchdown']
        n += chunk
    return {'time_s': t, 'true_hz': true_hz, 'estimate_hz': est_hz, 'raw_hz': raw_hz, 'fed_hz': fed_hz,
            'locked': locked, 'tail_displacement_m': tail, 'touchdowns': touchdowns, 'max_error_full_rate_hz': max_err,
            'not_locked_full_rate': not_locked, 'checked_full_rate': checked, 'check_above_hz': check_above_hz}


def error_bands(rec: dict, edges=(0, 20, 50, 100, 150, 200, 250, 300, 350.001)) -> list[dict]:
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


def lock_report(rec: dict, above_hz: float = 50.0) -> dict:
    """The first lock of a record (time, true speed and estimate there; None if never locked) and the
    largest |estimate − true| from then on while the true speed is above ``above_hz`` (inf if an estimate
    is missing there)."""
    locked_at = np.flatnonzero(rec['locked'])
    if not locked_at.size:
        return {'first_lock_s': None, 'first_lock_true_hz': None, 'first_lock_estimate_hz': None}
    i = locked_at[0]
    after = (np.arange(rec['true_hz'].size) >= i) & (rec['true_hz'] > above_hz)
    e = np.abs(rec['estimate_hz'] - rec['true_hz'])[after]
    return {'first_lock_s': float(rec['time_s'][i]), 'first_lock_true_hz': float(rec['true_hz'][i]),
            'first_lock_estimate_hz': float(rec['estimate_hz'][i]),
            f'max_error_once_locked_above_{above_hz:g}hz': float(np.max(np.where(np.isfinite(e), e, np.inf)))
            if e.size else math.nan}


def reacquisition(rec: dict, t_jump_s: float, tol_hz: float = 0.5) -> dict:
    """Re-acquisition after a jump of the true speed at ``t_jump_s``: the time from the jump after which
    every recorded sample is locked and within ``tol_hz`` of the true speed (None if the last sample is
    not), the time spent locked but off by more than ``tol_hz``, the worst such error, and the record's
    resolution (the re-acquisition time is exact to one record interval)."""
    t, true, est = rec['time_s'], rec['true_hz'], rec['estimate_hz']
    after = t >= t_jump_s
    good = np.isfinite(est) & (np.abs(est - true) <= tol_hz)
    bad = np.flatnonzero(after & ~good)
    dt = float(t[1] - t[0]) if t.size > 1 else math.nan
    wrong = after & np.isfinite(est) & (np.abs(est - true) > tol_hz)
    if not bad.size:
        t_re = 0.0
    elif bad[-1] == t.size - 1:
        t_re = None
    else:
        t_re = float(t[bad[-1] + 1] - t_jump_s)
    err = np.abs(est - true)[after & np.isfinite(est)]
    return {'t_jump_s': float(t_jump_s), 'tolerance_hz': tol_hz, 'reacquisition_s': t_re,
            'resolution_s': dt, 'locked_but_wrong_s': float(np.sum(wrong) * dt),
            'not_locked_s': float(np.sum(after & ~np.isfinite(est)) * dt),
            'worst_locked_error_hz': float(np.max(err)) if err.size else math.nan}


def alpha_noise_check(profile, displacement_m, gyro: dict, half_band_hz=(3.0, 1.5),
                      segment_s=(0.5, 1.0)) -> dict:
    """Time-domain check of the window-independent peaks (``cross_feedback.gyroscopic_peaks``, loop with
    cross-feedback): Welch PSD of the measured α (Hann, 50 % overlap) averaged over ±half_band around each
    predicted peak, over the prediction G(f)²·N, N the one-sided PSD of the output noise on α
    (sensor_noise_m and ADC quantisation q²/12, q = 1/displacement_counts_per_m); also a far band
    (500–2000 Hz, G ≈ 1) as a check of N itself.  Returns measured/predicted in dB and the segment count."""
    from amb_controller.cross_feedback import alpha_noise_gain
    alpha, _ = tilt_from_displacement(profile, displacement_m)
    alpha = alpha - np.mean(alpha)
    T = profile.control_period_s
    span = profile.sensor_a_m + profile.sensor_b_m
    q = 1.0 / profile.displacement_counts_per_m
    noise_psd = 2.0 * (profile.sensor_noise_m ** 2 + q * q / 12.0) / span ** 2 * 2.0 * T
    speed = gyro['speed_hz']
    out = {}
    bands = (('nutation', half_band_hz[0], segment_s[0]), ('precession', half_band_hz[1], segment_s[1]),
             ('far', None, segment_s[0]))
    for name, half, seg_s in bands:
        nseg = int(round(seg_s / T))
        w = np.hanning(nseg)
        starts = range(0, alpha.size - nseg + 1, nseg // 2)
        psd = np.mean([np.abs(np.fft.rfft(alpha[i:i + nseg] * w)) ** 2 for i in starts], axis=0) \
            * 2.0 * T / np.sum(w * w)
        f = np.fft.rfftfreq(nseg, T)
        if half is None:
            sel = (f > 500.0) & (f < 2000.0)
        else:
            fc = gyro['with'][name]['freq_hz']
            sel = (f > fc - half) & (f < fc + half) & (f > 0.2)
        pred = np.mean(alpha_noise_gain(profile, speed, True, f[sel]) ** 2) * noise_psd
        out[name] = {'measured_over_predicted_db': float(10.0 * math.log10(np.mean(psd[sel]) / pred)),
                     'bins': int(sel.sum()), 'segments': len(starts)}
    return out


def speed_ramp(profile_name='molecular_pump', from_hz=20.0, to_hz=350.0, rate_hz_s=1.0, hold_s=4.0,
               window_s=2.0, speed_source=None, cross_feedback=True, seed=0, compare_off=True,
               estimator_params=None, log=print, lead_s=0.0, jump=None, decimate=100, plant_parameters=None,
               compiled=None) -> dict:
    """The §5.2 ramp in-process (module docstring).  ``speed_source`` None: the profile's
    ``cross_feedback.speed_source`` (molecular_pump: the estimator, it has no speed sensor).
    ``jump=(t_s, new_hz)``: instead of the ramp, the speed
    holds ``from_hz`` until t_s and then jumps to new_hz for ``hold_s``; the report then has
    ``reacquisition`` (:func:`reacquisition`, record every ``decimate`` steps).  ``compiled`` False: the per-step
    reference path instead of the compiled whole loop (:func:`run`)."""
    from amb_common.scenario import disturbances_from_mapping
    profile = load_profile(profile_name)
    if speed_source is None:
        speed_source = profile_speed_source(profile)
    if speed_source == 'encoder' and not angle_sensor_of(profile).has_angle:
        raise ProfileError('--speed-source', f"encoder, but {profile.name}'s angle_sensor.kind is none (no speed to "
                           "feed): use the estimator")
    if jump is not None:
        to_hz = float(jump[1])
    # through the scenario mapping, exactly as the graph's plant_node gets it (speed_ramp_graph)
    dist = disturbances_from_mapping(scenario_disturbances(profile, from_hz, to_hz, rate_hz_s, hold_s, lead_s,
                                                           jump=jump), profile)
    plant = PlantSimulator(profile, dist, seed=seed, initial_state='centred', plant_parameters=plant_parameters)
    ctrl = build(profile, cross_feedback, speed_source, estimator_params)
    n_ramp = ramp_steps(profile, from_hz, to_hz, rate_hz_s, hold_s, lead_s, jump)
    n_tail = int(round(window_s / profile.control_period_s))
    t0 = time.perf_counter()
    rec = run(plant, ctrl, n_ramp, decimate=decimate, full_rate_tail=n_tail, compiled=compiled)
    wall = time.perf_counter() - t0
    result = {'profile': profile.name, 'from_hz': from_hz, 'to_hz': to_hz, 'rate_hz_s': rate_hz_s,
              'speed_source': speed_source, 'cross_feedback': cross_feedback, 'steps': n_ramp,
              'wall_s': wall, 'steps_per_s': n_ramp / wall, 'touchdowns': rec['touchdowns'],
              'error_bands': error_bands(rec)}
    above = rec['true_hz'] > 50.0
    err = np.abs(rec['estimate_hz'] - rec['true_hz'])[above]
    result['max_error_above_50hz'] = float(np.max(np.where(np.isfinite(err), err, np.inf))) if err.size else math.nan
    result['full_rate_above_50hz'] = {'samples': rec['checked_full_rate'],
                                      'not_locked': rec['not_locked_full_rate'],
                                      'max_error_hz': rec['max_error_full_rate_hz']}
    result['estimator'] = {k.split('.', 1)[1]: v for k, v in ctrl.estimator.params.items()}
    result.update(lock_report(rec))
    if jump is not None:
        result['jump'] = {'t_s': float(jump[0]), 'from_hz': float(from_hz), 'to_hz': float(jump[1])}
        result['reacquisition'] = reacquisition(rec, float(jump[0]))
    result['peaks_with'] = alpha_peaks(profile, rec['tail_displacement_m'], to_hz) if cross_feedback else None
    if compare_off and cross_feedback:
        # Switch-off experiment (window-DEPENDENT, for information): from the end state, cross-feedback off
        # for window_s; the loop is unstable without it, so these peaks grow with window_s.
        plant_off = copy.deepcopy(plant)
        ctrl_off = copy.deepcopy(ctrl)
        ctrl_off.core.command_plugins = [p for p in ctrl_off.core.command_plugins if p.name != 'cross_feedback']
        rec_off = run(plant_off, ctrl_off, n_tail, full_rate_tail=n_tail, compiled=compiled)
        result['peaks_without'] = alpha_peaks(profile, rec_off['tail_displacement_m'], to_hz)
        result['touchdowns_without'] = rec_off['touchdowns']
        result['first_touchdown_after_switch_off_s'] = (
            (rec_off['touchdowns'][0][0] - n_ramp) * profile.control_period_s if rec_off['touchdowns'] else None)
        result['drop_db'] = {k: result['peaks_without'][k]['db'] - result['peaks_with'][k]['db']
                             for k in ('nutation', 'precession')}
    result['stability_at_end'] = {'without': discrete_stability(profile, to_hz, False),
                                  'with': discrete_stability(profile, to_hz, True)}
    # window-independent comparison: steady-state α peaks from the closed loop's frequency response
    result['gyroscopic'] = gyroscopic_peaks(profile, to_hz)
    if cross_feedback and n_tail >= int(round(1.0 / profile.control_period_s)):
        result['gyroscopic_time_domain_check'] = alpha_noise_check(profile, rec['tail_displacement_m'],
                                                                   result['gyroscopic'])
    result['_record'] = rec
    return result


# ------------------------------------------------------------------------------------------ graph mode
def _number_or_name(value):
    """A command-line or override value: a float if it reads as one (``epsilon=8``), else the text
    (``method=notch``)."""
    try:
        return float(value)
    except (TypeError, ValueError):
        return str(value).strip()


def _estimator_overrides(estimator_params) -> dict:
    return {(k if k.startswith('speed_estimator.') else f'speed_estimator.{k}'): _number_or_name(v)
            for k, v in (estimator_params or {}).items()}


def graph_scenario(profile_name='molecular_pump', from_hz=20.0, to_hz=350.0, rate_hz_s=1.0, hold_s=4.0,
                   lead_s=0.0, speed_source='estimator', cross_feedback=True, seed=0, estimator_params=None,
                   plant_trace='', estimator_trace='', name='speed_ramp', plant_parameters=None) -> dict:
    """Scenario document (for ``amb_common.scenario.scenario_from_mapping``) of the ramp in the graph.

    The seed's tilt runout and the profile's sensor noise, rotor centred (levitated) at the start speed,
    as :func:`speed_ramp` in-process; controller ``speed_source`` and ``cross_feedback.enabled``; the
    estimator an extra node given the whole profile (plus any ``speed_estimator.*`` overrides).
    """
    from amb_common.profiles import profile_to_parameters
    profile = load_profile(profile_name)
    n = ramp_steps(profile, from_hz, to_hz, rate_hz_s, hold_s, lead_s)
    estimator = profile_to_parameters(profile)
    estimator.update(_estimator_overrides(estimator_params))
    if estimator_trace:
        estimator['trace_file'] = str(estimator_trace)
    # start-up under load (numba warm-up of every node) can take a while on a shared machine
    plant = {'startup_timeout_s': 120.0, **checked_plant_parameters(profile, plant_parameters or {})}
    if plant_trace:
        plant['trace_file'] = str(plant_trace)
    return {'scenario': {
        'name': name, 'profile': profile_name, 'duration_s': n * profile.control_period_s, 'seed': int(seed),
        'initial_state': 'centred',
        'disturbances': scenario_disturbances(profile, from_hz, to_hz, rate_hz_s, hold_s, lead_s),
        'plant': plant,
        'controller': {'speed_source': speed_source, 'cross_feedback': {'enabled': bool(cross_feedback)}},
        'extra_nodes': [{'package': 'amb_controller', 'executable': 'speed_estimator_node',
                         'parameters': estimator}],
    }}


def in_process_reference(document: dict, estimator_params=None) -> dict:
    """The graph scenario ``document`` in-process through :class:`SensorlessController`: full-rate record
    (the same plant construction as plant_node: profile + ``disturbances_from_mapping``)."""
    from amb_common.scenario import disturbances_from_mapping
    sc = document['scenario']
    profile = load_profile(sc['profile'])
    plant = PlantSimulator(profile, disturbances_from_mapping(sc['disturbances'], profile), seed=sc['seed'],
                           initial_state=sc['initial_state'])
    ctrl = build(profile, sc['controller']['cross_feedback']['enabled'], sc['controller']['speed_source'],
                 estimator_params)
    n = int(round(sc['duration_s'] * profile.control_rate_hz))
    return run(plant, ctrl, n, decimate=1, full_rate_tail=n)


def graph_record(plant_trace: dict, estimator_trace: dict, period_s: float) -> dict:
    """``run()``-style record (full rate) from the plant's and the estimator's trace files."""
    steps = np.asarray(plant_trace['step'])
    est = np.full(steps.size, math.nan)
    locked = np.zeros(steps.size, dtype=bool)
    e_steps = np.asarray(estimator_trace['step'], dtype=np.int64)
    ok = (e_steps >= 0) & (e_steps < steps.size)
    est[e_steps[ok]] = np.asarray(estimator_trace['speed_hz'])[ok]
    locked[e_steps[ok]] = np.asarray(estimator_trace['locked'])[ok]
    covered = np.zeros(steps.size, dtype=bool)
    covered[e_steps[ok]] = True
    return {'time_s': steps * period_s, 'true_hz': np.asarray(plant_trace['true_speed_hz'], dtype=float),
            'estimate_hz': est, 'locked': locked, 'covered': covered,
            'tail_displacement_m': np.asarray(plant_trace['displacement_m']),
            'true_displacement_m': np.asarray(plant_trace['true_displacement_m'])}


def speed_ramp_graph(profile_name='molecular_pump', from_hz=20.0, to_hz=350.0, rate_hz_s=1.0, hold_s=4.0,
                     window_s=2.0, speed_source='estimator', cross_feedback=True, seed=0, lead_s=0.0,
                     estimator_params=None, run_dir=None, timeout_s=None, log=print, plant_parameters=None) -> dict:
    """The ramp in the ROS graph (module docstring); the report of :func:`speed_ramp` from the traces.

    Touchdowns: the rotor starts centred, so there is no lift-off; ``touchdowns`` are the plant summary's
    touchdown events (``touchdown_events``: [step, plane], counted from the start for a centred rotor),
    and ``max_true_radial_m`` the largest true radial displacement at the sensor planes (compare
    ``backup_clearance_m``).  SIGINT/SIGTERM stop the graph: :class:`amb_common.harness.GraphInterrupted`.
    """
    import tempfile
    from pathlib import Path
    from amb_common import harness
    from amb_common.scenario import scenario_from_mapping
    profile = load_profile(profile_name)
    run_dir = Path(run_dir or tempfile.mkdtemp(prefix='amb-speed-ramp-'))
    run_dir.mkdir(parents=True, exist_ok=True)
    plant_trace, est_trace = run_dir / 'plant_trace.npz', run_dir / 'estimator_trace.npz'
    doc = graph_scenario(profile_name, from_hz, to_hz, rate_hz_s, hold_s, lead_s, speed_source, cross_feedback,
                         seed, estimator_params, plant_trace, est_trace, plant_parameters=plant_parameters)
    scenario = scenario_from_mapping(doc, source='speed_ramp graph scenario')
    n = int(round(scenario.duration_s * profile.control_rate_hz))
    if log:
        log(f'speed_ramp (graph): {n} steps ({scenario.duration_s:.2f} s simulated) in {run_dir}')
    t0 = time.perf_counter()
    res = harness.run(scenario, run_dir, timeout_s=timeout_s)
    wall = time.perf_counter() - t0
    if res.interrupted:
        res.check()
    result = {'mode': 'graph', 'profile': profile.name, 'from_hz': from_hz, 'to_hz': to_hz, 'rate_hz_s': rate_hz_s,
              'lead_s': lead_s, 'hold_s': hold_s, 'speed_source': speed_source, 'cross_feedback': cross_feedback,
              'steps': n, 'wall_s': wall, 'ok': res.ok, 'outcome': res.outcome, 'outcome_reason': res.reason,
              'exit_codes': res.exit_codes, 'plant_summary': res.summary, 'run_dir': str(run_dir),
              'run_id': res.run_id, 'steps_per_s': res.summary.get('steps_per_s') or n / wall}
    if not (plant_trace.exists() and est_trace.exists()):
        raise RuntimeError(f'graph run failed: {res.outcome}: {res.reason} (logs in {run_dir})')
    rec = graph_record(dict(np.load(plant_trace)), dict(np.load(est_trace)), profile.control_period_s)
    result['estimates_missing'] = int(np.sum(~rec['covered']))
    result['error_bands'] = error_bands(rec)
    above = rec['true_hz'] > 50.0
    err = np.abs(rec['estimate_hz'] - rec['true_hz'])[above]
    result['max_error_above_50hz'] = float(np.max(np.where(np.isfinite(err), err, np.inf))) if err.size else math.nan
    result.update(lock_report(rec))
    radial = np.max(np.abs(rec['true_displacement_m'][:, :4]), axis=1)
    result['max_true_radial_m'] = float(np.max(radial)) if radial.size else math.nan
    result['backup_clearance_m'] = profile.backup_clearance_m
    result['touchdowns'] = [(int(k), str(plane)) for k, plane in res.summary.get('touchdown_events', [])]
    n_tail = min(int(round(window_s / profile.control_period_s)), rec['tail_displacement_m'].shape[0])
    result['peaks_with'] = (alpha_peaks(profile, rec['tail_displacement_m'][-n_tail:], to_hz)
                            if cross_feedback and n_tail >= 1000 else None)
    result['stability_at_end'] = {'without': discrete_stability(profile, to_hz, False),
                                  'with': discrete_stability(profile, to_hz, True)}
    result['_record'] = rec
    result['_scenario'] = doc
    return result
