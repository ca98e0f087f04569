"""The field-balancing procedures of thesis chapter 4, on any rig (ROS-free).

A *rig* is whatever captures synchronous data and takes masses: the simulated rotor run in-process
(:class:`amb_balancing.rigs.InProcessRig`), the running ROS graph (``balancing_node.GraphRig``) or a
recording (:class:`amb_balancing.rigs.BagRig`).  :class:`BalancingRig` says what a procedure may ask of
one; the procedures use nothing else, so the in-process runs, the graph and the bag give the same
identification from the same samples.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from amb_balancing import balancing as bal
from amb_balancing import capture_rule as cr

DEFAULT_SWEEP_HZ = (10.0, 20.0, 40.0, 60.0, 120.0, 150.0, 200.0, 250.0, 300.0)
CALIBRATIONS = ('nominal', 'stiffness', 'response', 'measured')
COMPENSATIONS = ('slow_roll', 'two_speed', 'multi_speed', 'none')
RESPONSE_CALIBRATIONS = ('response', 'measured')     # those that inject at the balancing speed


class CalibrationUnavailable(bal.BalancingRefused):
    """A calibration that this rig or this build cannot run (refused before any capture)."""


def check_calibration(calibration: str) -> str:
    """``calibration`` if it names one of :data:`CALIBRATIONS`, else ValueError naming it."""
    if calibration not in CALIBRATIONS:
        raise ValueError(f'calibration must be one of {", ".join(CALIBRATIONS)}, got {calibration!r}')
    return calibration


MASS_RE = re.compile(r'^\s*([0-9.eE+-]+)\s*(mg|g|kg)?\s*@\s*([0-9.eE+-]+)\s*(deg|rad)?\s*$')


def parse_mass(text: str) -> tuple[float, float]:
    """'596mg@-140' -> (5.96e-4 kg, −140° in rad).  Units mg (default), g, kg; deg (default) or rad."""
    m = MASS_RE.match(text)
    try:
        value, unit, angle, aunit = m.groups()
        mass, ang = float(value), float(angle)
    except (AttributeError, ValueError):
        raise ValueError(f"mass must look like '596mg@-140', got {text!r}") from None
    if not (math.isfinite(mass) and mass >= 0.0 and math.isfinite(ang)):
        raise ValueError(f'mass must be >= 0 at a finite angle, got {text!r}')
    scale = {'mg': 1e-6, 'g': 1e-3, 'kg': 1.0, None: 1e-6}[unit]
    return mass * scale, (ang if aunit == 'rad' else math.radians(ang))


def procedure_disturbances(mass_a: str, mass_b: str, runout_1x_um: float, runout_harmonics_um: float,
                           radius_m: float, seed: int) -> tuple[list, list]:
    """The balancing experiment's masses ('596mg@-140' per plane, '' for none) and sensor runout: 1× of
    ``runout_1x_um`` and 3×, 5×, 7× of 1, 0.6, 0.3 × ``runout_harmonics_um`` per plane, phases drawn
    uniformly from ``default_rng(seed)``."""
    from amb_common.disturbances import RunoutHarmonic, UnbalanceMass

    rng = np.random.default_rng(seed)
    masses = []
    for plane, spec in (('A', mass_a), ('B', mass_b)):
        if spec:
            m, a = parse_mass(spec)
            masses.append(UnbalanceMass(plane, m, a, radius_m))
    runout = []
    for plane in ('A', 'B'):
        if runout_1x_um > 0:
            runout.append(RunoutHarmonic(plane, 1, runout_1x_um * 1e-6, float(rng.uniform(-math.pi, math.pi))))
        for k, amp in ((3, runout_harmonics_um), (5, 0.6 * runout_harmonics_um), (7, 0.3 * runout_harmonics_um)):
            if amp > 0:
                runout.append(RunoutHarmonic(plane, k, amp * 1e-6, float(rng.uniform(-math.pi, math.pi))))
    return masses, runout


@runtime_checkable
class BalancingRig(Protocol):
    """What a balancing (or commissioning) procedure drives.

    ``capture`` brings the rotor to ``speed_hz`` under ``control`` (``'pid'``, or ``'notch'`` / ``'zorc'``
    zero-current control), waits ``settle_s`` (None: the rig's own settling time) and records a whole
    number of revolutions (at most ``revolutions``, at least ``min_revolutions``, None: ``revolutions``);
    it raises :class:`balancing.BalancingRefused` when it cannot.  ``attach`` adds a point mass on a
    correction plane (a negative mass takes it off again; ``radius_m`` 0: the profile's correction
    radius).  ``touched_down`` is true once the rotor has touched a backup bearing during a capture;
    ``captures`` records each capture made (label, first and last step, window in seconds).
    """

    touched_down: bool
    captures: list

    def capture(self, speed_hz: float, control: str = 'pid', revolutions: int = 20, label: str = '',
                min_revolutions: int | None = None, settle_s: float | None = None) -> bal.SyncCapture: ...

    def attach(self, plane: str, mass_kg: float, angle_rad: float, radius_m: float = 0.0) -> None: ...


@dataclass
class ZeroCurrentResult:
    method: str
    speed_hz: float
    capture: bal.SyncCapture
    identified_raw: bal.Unbalance                 # no runout compensation (thesis eq 4.38)
    identified: bal.Unbalance                     # with the chosen compensation
    runout_estimate: np.ndarray | None
    correction: bal.Correction
    rounded: bal.Correction
    compensation: str
    slow_roll: bal.SyncCapture | None = None
    variants: dict = field(default_factory=dict)  # other identification formulas on the same capture
    calibration: str = 'nominal'                  # what the identification's loop response came from
    calibration_report: dict = field(default_factory=dict)   # the calibration's fit: parameters, residual


def balance_without_trial_weights(rig, profile, speed_hz: float, method: str = 'zorc',
                                  compensation: str = 'slow_roll', slow_roll_hz: float | None = 30.0,
                                  second_speed_hz: float = 40.0, revolutions: int | None = None,
                                  slow_roll_revolutions: int = 10, ident: str = 'zero_current',
                                  holes: int = 36, mass_step_kg: float = 10e-6, round_mode: str = 'split',
                                  margin: float = 0.2, second_control: str = 'notch',
                                  calibration: str = 'nominal',
                                  capture_length: cr.CaptureLength | None = None,
                                  runout_speeds_hz=(), injection_current_a: float | None = None) -> ZeroCurrentResult:
    """Zero-current identification (thesis §4.3, Fig 4.12) and the correction masses.

    compensation 'slow_roll' adds a PID capture at ``slow_roll_hz``; 'two_speed' a zero-current capture at
    ``second_speed_hz`` under ``second_control`` (the notch by default: the ZORC has no stable gain at low
    speed on the thesis rig, and only the 1× matters for the runout); both solved jointly
    (:func:`balancing.identify_with_runout`).

    ``calibration`` (amb_balancing.self_calibration): 'nominal' identifies with the profile's model;
    'stiffness' first identifies k_i and k_x on the rig (mean currents at static offsets, the rotor turning at
    ``slow_roll_hz``, each mean over whole revolutions: self_calibration.calibrate_stiffness) and uses a profile
    carrying them; 'response' also measures the zero-current response at each zero-current speed by
    synchronous injection and identifies with it.  Both choose the ZORC gain on the calibrated loop; the
    result's ``calibration_report`` holds each fit with its residual, and ``variants`` the nominal (and for
    'response' the stiffness-only) identification from the same captures.

    ``slow_roll_hz`` None: :data:`SLOW_ROLL_HZ` for the static means, and for the slow-roll capture that speed
    if it is clear of the loop's modes and S0 peaks (under 'measured' the calibrated loop's, else the nominal
    one's), else :data:`AUTO_SLOW_ROLL_FRACTION` of the lowest of them (:func:`auto_slow_roll_hz`); a speed
    given is checked and refused instead.

    'measured' (:mod:`amb_balancing.self_calibration`, module docstring "The measured calibration") is
    'response' with the runout separated on measured maps only: at the slow roll the PID capture and two
    injections under the PID give the plant's current-to-sensor map M there, and the slow roll's row is the
    general one, Ω²·T_c·U = a·(S + R) − T_b·K_i·I (:func:`balancing.identify_with_runout`), so no loop model
    enters; the slow-roll speed must be clear of the calibrated loop's modes and S0 peaks
    (:func:`balancing.check_clear_of_loop`, refused naming the one it is near).  Its ``variants`` add the
    'response' identification of the same captures.

    compensation 'multi_speed': zero-current captures at ``runout_speeds_hz`` beside the balancing speed (each
    checked like it, each with its own injections under 'response'/'measured'), the runout the one shared
    unknown of the joint fit; at least one speed other than the balancing speed is needed (refused before the
    run).  'two_speed' is 'multi_speed' at ``second_speed_hz``.

    ``injection_current_a``: the 1× coil current of every injection (default: self_calibration's design),
    refused before the run if it would saturate the amplifier or move the rotor by more than 20 % of the
    clearance (:func:`self_calibration.check_injection`).

    Capture lengths: ``revolutions`` (and ``slow_roll_revolutions`` for the slow roll) fix them; with
    ``revolutions`` None (the default) every capture is extended until its 1× phasors meet the relative
    standard error of :mod:`amb_balancing.capture_rule` (``capture_length``: another target, pilot or
    maximum), and ``calibration_report['capture_lengths']`` / ``['warnings']`` say what each capture took.
    """
    check_calibration(calibration)
    if compensation not in COMPENSATIONS:
        raise ValueError(f"compensation must be one of {', '.join(COMPENSATIONS)}, got {compensation!r}")
    bal.check_speed(profile, speed_hz, margin)
    extra_speeds = _runout_speeds(compensation, speed_hz, second_speed_hz, runout_speeds_hz)
    for f in extra_speeds:
        bal.check_speed(profile, f, margin)
    auto_roll = slow_roll_hz is None
    if auto_roll:
        slow_roll_hz = auto_slow_roll_hz(bal.LoopModel(profile, SLOW_ROLL_HZ), margin)
    if compensation == 'slow_roll':
        bal.check_clear_of_loop(bal.LoopModel(profile, slow_roll_hz), slow_roll_hz, margin, 'slow-roll speed')
    injecting = calibration in RESPONSE_CALIBRATIONS
    if injecting:
        _check_injections(profile, speed_hz, extra_speeds, slow_roll_hz if compensation == 'slow_roll' and
                          calibration == 'measured' else None, injection_current_a)
    length = capture_length if capture_length is not None else cr.CaptureLength(revolutions)
    log: list = []
    report: dict = {}
    ident_profile, measured, loop_for = profile, {}, None
    if calibration != 'nominal':
        ident_profile, zorc_rule = _calibrate_before(rig, profile, speed_hz, method, report, slow_roll_hz)
        if calibration == 'measured' and auto_roll:     # the slow roll clear of the calibrated loop
            from amb_balancing import self_calibration as sc
            slow_roll_hz = auto_slow_roll_hz(sc.loop_model(profile, SLOW_ROLL_HZ,
                                                           stiffness=report['stiffness_object']), margin)
            report['slow_roll_hz'] = slow_roll_hz
        if calibration == 'measured':      # the speeds against the calibrated loop (the rig's k_i per channel)
            _check_calibrated_loop(profile, report['stiffness_object'], speed_hz, extra_speeds,
                                   slow_roll_hz if compensation == 'slow_roll' else None, margin)
    base_error = _zero_current_error()
    cap = cr.capture(rig, length, speed_hz, method, f'{method} zero-current @ {speed_hz:g} Hz', base_error, log)
    stiffness_loop = None
    if calibration != 'nominal':
        ident_profile, stiffness_loop = _with_orbit_gain_ratio(profile, cap, report)
        loop_for = stiffness_loop
    if injecting:
        measured[speed_hz], loop_for = _measure_response(rig, profile, speed_hz, method, cap, length, log, report,
                                                         zorc_rule, injection_current_a=injection_current_a,
                                                         force_rows=calibration == 'measured')
        if report['zorc'].get('recaptured'):
            cap = cr.capture(rig, length, speed_hz, method, f'{method} zero-current @ {speed_hz:g} Hz '
                             '(calibrated gain)', base_error, log)
    if calibration == 'measured':
        # the rows in the rotor's frame (self_calibration.in_rotor_frame: the declared angle sensor's 1× reference)
        # and in the general form (the zero-current plug-in's residual 1× current is a force too)
        from amb_balancing import self_calibration as sc
        frame, rows_ident = (lambda c: sc.in_rotor_frame(c, profile)), 'general'
    else:
        frame, rows_ident = (lambda c: c), ident
    raw = bal.identify(frame(cap), ident_profile, rows_ident, measured_rows=measured.get(speed_hz))
    variants = {m: bal.identify(cap, profile, m) for m in ('zero_current', 'zero_current_thesis', 'general')}
    slow = None
    runout = None
    captures = [cap]
    model_rows = dict(measured)         # the 'response' variant: the slow roll on the calibrated loop model
    if compensation == 'slow_roll':
        runout_map = bal.pid_loop_response(profile, slow_roll_hz,
                                           loop=loop_for(slow_roll_hz) if loop_for else None).runout_to_sensor
        slow = cr.capture(rig, length, slow_roll_hz, 'pid', f'slow roll @ {slow_roll_hz:g} Hz',
                          _runout_error(cap, runout_map), log, pilot=slow_roll_revolutions,
                          fixed=slow_roll_revolutions)
        captures = [slow, cap]
        if calibration == 'measured':
            measured[slow_roll_hz] = _measure_pid_response(rig, profile, slow_roll_hz, slow, length, log, report,
                                                           loop_for(slow_roll_hz), injection_current_a)
    elif extra_speeds:
        captures = []
        for k, f in enumerate(extra_speeds):
            cap2 = cr.capture(rig, length, f, second_control, f'{second_control} @ {f:g} Hz',
                              _zero_current_error(reference=cap), log)
            if injecting:
                key = 'response_second' if k == 0 else f'response_speed_{k + 1}'
                measured[f], _ = _measure_response(rig, profile, f, second_control, cap2, length, log, report, None,
                                                   key=key, injection_current_a=injection_current_a,
                                                   force_rows=calibration == 'measured')
                model_rows[f] = measured[f]
            captures.append(cap2)
        captures.append(cap)
    if compensation == 'none':
        ident_u = raw
    else:
        ident_u, runout = bal.identify_with_runout([frame(c) for c in captures], ident_profile, rows_ident, measured,
                                                   loop_for)
    if calibration != 'nominal':
        nominal_u = bal.identify_with_runout(captures, profile, ident)[0] if compensation != 'none' else \
            bal.identify(cap, profile, ident)
        nominal_u.method = f'{method}/{ident}/{compensation}/nominal'
        variants['nominal'] = nominal_u
    if injecting:     # the stiffness calibration alone, on the same captures
        stiff_u = bal.identify_with_runout(captures, ident_profile, ident, loop_for=stiffness_loop)[0] \
            if compensation != 'none' else \
            bal.identify(cap, ident_profile, ident)
        stiff_u.method = f'{method}/{ident}/{compensation}/stiffness'
        variants['stiffness'] = stiff_u
    if calibration == 'measured':     # 'response' on the same captures: the slow roll through the loop model
        resp_u = bal.identify_with_runout(captures, ident_profile, ident, model_rows, loop_for)[0] \
            if compensation != 'none' else raw
        resp_u = bal.Unbalance(resp_u.plane_kgm.copy(), f'{method}/{ident}/{compensation}/response', resp_u.speed_hz)
        variants['response'] = resp_u
    ident_u.method = f'{method}/{ident}/{compensation}' + ('' if calibration == 'nominal' else f'/{calibration}')
    corr = bal.correction_from_unbalance(ident_u, profile)
    rounded = bal.round_correction(corr, holes, mass_step_kg, round_mode)
    report.pop('stiffness_object', None)
    report.pop('stiffness_calibrated', None)
    report.pop('measured_k_channels', None)
    report.pop('measured_sensor_gain', None)
    if length.adaptive:
        report['capture_lengths'] = log
        report['warnings'] = [e['warning'] for e in log if 'warning' in e]
    return ZeroCurrentResult(method, speed_hz, cap, raw, ident_u, runout, corr, rounded, compensation, slow,
                             variants, calibration, report)


SLOW_ROLL_HZ = 30.0               # the slow roll (and the static means) when the speed is not given
AUTO_SLOW_ROLL_FRACTION = 0.75    # auto_slow_roll_hz: this fraction of the lowest mode or S0 peak


def auto_slow_roll_hz(loop, margin: float = 0.2, preferred_hz: float = SLOW_ROLL_HZ) -> float:
    """The slow-roll speed on ``loop`` (a LoopModel): ``preferred_hz`` if it lies outside ``margin`` of every
    mode and S0 peak (balancing.loop_resonances), else :data:`AUTO_SLOW_ROLL_FRACTION` (< 1 − margin for the
    default margin) of the lowest of them: below all, where the unbalance response (∝ Ω²) is small and the
    loop tracks the runout without resonating."""
    res = bal.loop_resonances(loop)
    if all(abs(preferred_hz - fn) >= margin * fn for _, fn, _ in res):
        return float(preferred_hz)
    return float(min(AUTO_SLOW_ROLL_FRACTION, 1.0 - margin) * min(fn for _, fn, _ in res))


MIN_RUNOUT_SPEEDS = 2     # multi_speed: the balancing speed and at least one more (U and R: 4 complex unknowns)


def _runout_speeds(compensation: str, speed_hz: float, second_speed_hz: float, runout_speeds_hz) -> list:
    """The zero-current speeds of a two- or multi-speed runout fit besides ``speed_hz`` (refused if too few)."""
    if compensation == 'two_speed':
        return [float(second_speed_hz)]
    if compensation != 'multi_speed':
        return []
    speeds = []
    for f in runout_speeds_hz or ():
        f = float(f)
        if abs(f - speed_hz) > 1e-6 * speed_hz and not any(abs(f - g) <= 1e-6 * g for g in speeds):
            speeds.append(f)
    if len(speeds) + 1 < MIN_RUNOUT_SPEEDS:
        raise bal.BalancingRefused(
            f'the multi-speed runout fit needs at least {MIN_RUNOUT_SPEEDS} distinct speeds (the balancing speed '
            f'{speed_hz:g} Hz and {MIN_RUNOUT_SPEEDS - 1} more; the unbalance and the runout are 4 complex '
            f'unknowns, each speed gives 2 equations), got {len(speeds) + 1}', 'runout_speeds')
    return speeds


def _check_injections(profile, speed_hz, extra_speeds, pid_speed, current_a) -> None:
    """self_calibration.check_injection at every speed the run will inject at, before the run."""
    from amb_balancing import self_calibration as sc

    for f in [speed_hz] + list(extra_speeds):
        sc.check_injection(profile, f, sc.injection_current_a(profile, f) if current_a is None else current_a,
                           what='the injection')
    if pid_speed is not None:
        amp = sc.injection_amplitude_m(profile, pid_speed, 'pid', current_a=current_a)
        cur, _ = sc.pid_injection_response(bal.LoopModel(profile, pid_speed), pid_speed)
        sc.check_injection(profile, pid_speed, amp * float(np.max(np.abs(cur))), 'pid',
                           what='the slow-roll injection')


def _check_calibrated_loop(profile, stiffness, speed_hz, extra_speeds, slow_roll_hz, margin) -> None:
    """The speeds of a measured calibration against the stiffness-calibrated loop's modes and S0 peaks."""
    from amb_balancing import self_calibration as sc

    model = 'the stiffness-calibrated loop model (k_i per channel, k_x per bearing)'
    for f, what in [(speed_hz, 'balancing speed')] + [(g, 'runout speed') for g in extra_speeds] + (
            [(slow_roll_hz, 'slow-roll speed')] if slow_roll_hz is not None else []):
        bal.check_clear_of_loop(sc.loop_model(profile, f, stiffness=stiffness), f, margin, what, model)


def _zero_current_error(reference=None):
    """r (capture_rule) of a zero-current capture: its 1× displacement against its own magnitude, or
    ``reference``'s (the runout a second speed gives corrects the main capture; the runout map there is −I)."""
    magnitude = None if reference is None else _rms(reference.of(1)[:4])
    return lambda cap: cr.relative_stderr(cap, 'displacement', magnitude=magnitude)


def _runout_error(zero_current, runout_map):
    """r (capture_rule) of a slow-roll capture: its 1× standard error through the runout map H_r
    (δR = H_r⁻¹·δS; for noise alike on both planes the rms gain is ‖H_r⁻¹‖_F/√2) against the zero-current
    phasor that R corrects."""
    gain = float(np.linalg.norm(np.linalg.inv(np.asarray(runout_map)))) / math.sqrt(2.0)
    magnitude = _rms(zero_current.of(1)[:4]) / gain
    return lambda cap: cr.relative_stderr(cap, 'displacement', magnitude=magnitude)


def _rms(v) -> float:
    return float(np.sqrt(np.mean(np.abs(np.asarray(v)) ** 2)))


def _calibrate_before(rig, profile, speed_hz, method, report, roll_hz):
    """Stiffness calibration on the rig (its static means turning at ``roll_hz``, the slow-roll speed) and
    the ZORC gain of the calibrated loop (self_calibration)."""
    from amb_balancing import self_calibration as sc

    if not hasattr(rig, 'static_means'):
        raise CalibrationUnavailable(f'{type(rig).__name__} cannot hold static offsets: no self-calibration on it',
                                     'calibration')
    try:
        stiffness = sc.calibrate_stiffness(rig, profile, roll_hz)
    except ValueError as exc:
        raise bal.BalancingRefused(f'stiffness calibration: {exc}', 'calibration') from exc
    ident_profile = sc.stiffness_profile(profile, stiffness)
    report['stiffness'] = stiffness.as_dict()
    report['stiffness_object'] = stiffness
    zorc_rule = None
    if method == 'zorc':
        zorc_rule = sc.zorc_gain(ident_profile, speed_hz)
        rig.zero_current_gain = zorc_rule['gain']
        report['zorc'] = dict(zorc_rule, loop='stiffness-calibrated')
    else:
        report['zorc'] = {'note': f'{method}: its nominal gain (the ZORC rule applies to zorc only)'}
    return ident_profile, zorc_rule


def _with_orbit_gain_ratio(profile, capture, report):
    """Refit the stiffness calibration with the x/y gain ratio of the zero-current capture's orbit
    (self_calibration.orbit_gain_ratio) -> (its profile, the loop model of the PID rows: per channel,
    the y gain taken as 1)."""
    from amb_balancing import self_calibration as sc

    stiffness = sc.refit_stiffness(report['stiffness_object'], profile,
                                   sc.relative_gains(sc.orbit_gain_ratio(capture)))
    report['stiffness_object'] = stiffness
    report['stiffness'] = stiffness.as_dict()
    return sc.stiffness_profile(profile, stiffness), (lambda f: sc.loop_model(profile, f, stiffness=stiffness))


def _measure_response(rig, profile, speed_hz, method, base, length, log, report, zorc_rule, key='response',
                      injection_current_a=None, force_rows=False):
    """Injection captures at ``speed_hz`` -> (measured rows, loop_for); re-checks the ZORC gain with ĝ."""
    from amb_balancing import self_calibration as sc

    if not getattr(rig, 'can_inject', False):
        raise CalibrationUnavailable(f'{type(rig).__name__} cannot inject: no response calibration on it',
                                     'calibration')
    stiffness = report['stiffness_object']
    resp = sc.calibrate_response(rig, profile, speed_hz, method, stiffness, base, length.revolutions, log, length,
                                 injection_current_a)
    report[key] = resp.as_dict()
    report['stiffness' if key == 'response' else f'stiffness_{key}'] = resp.stiffness.as_dict()
    ident_profile = sc.stiffness_profile(profile, resp.stiffness)
    if force_rows:     # the measured calibration: per-channel forces (balancing.measured_force_rows)
        k_channels = sc.measured_channel_stiffness(resp.stiffness, resp.injections)
        report.setdefault('measured_k_i', {})[f'{speed_hz:g}'] = {
            'current_stiffness_n_per_a': dict(zip(('xa', 'xb', 'ya', 'yb'), k_channels)),
            'axis_ratio': dict(zip('AB', resp.injections.axis_ratio(resp.stiffness.orbit_gain_ratio))),
            'axis_ratio_misfit': resp.injections.axis_ratio_misfit(resp.stiffness.orbit_gain_ratio)}
        report['measured_k_channels'] = k_channels
        report['measured_sensor_gain'] = resp.sensor_gain
        rows = bal.measured_force_rows(profile, resp.injections.ds, resp.injections.di_channels,
                                       k_channels * sc.force_lag(profile, speed_hz),
                                       np.diag(resp.sensor_gain) @ bal.modal_correction(profile, speed_hz))
    else:
        rows = bal.measured_zero_current_rows(ident_profile, resp.measured, resp.current_stiffness_per_bearing)
    if zorc_rule is not None:
        final = sc.zorc_gain(ident_profile, speed_hz, stiffness=resp.stiffness)
        recapture = final['gain'] < zorc_rule['gain'] * (1.0 - 1e-6)
        report['zorc'] = dict(final, loop='stiffness- and response-calibrated (k_i, gain per channel, k_x per bearing)',
                              recaptured=recapture)
        if recapture:
            rig.zero_current_gain = final['gain']
    report['stiffness_calibrated'] = resp.stiffness      # the last refit (absolute gains): the measured slow roll
    return rows, (lambda f: sc.loop_model(profile, f, stiffness=resp.stiffness))


def _measure_pid_response(rig, profile, speed_hz, base, length, log, report, loop, injection_current_a):
    """The measured calibration's slow roll: two injections under the PID at ``speed_hz`` against the slow-roll
    capture ``base`` -> the measured rows (a, K_i·E) of the general PID row (balancing.identify_with_runout)."""
    from amb_balancing import self_calibration as sc

    stiffness = report.pop('stiffness_calibrated')
    amp = sc.injection_amplitude_m(profile, speed_hz, 'pid', loop=loop, current_a=injection_current_a)
    inj = sc.measure_current_response(rig, speed_hz, 'pid', base, amp, length, log, 'slow roll')
    report['slow_roll_response'] = {'speed_hz': speed_hz, 'injected_current_a': float(np.max(np.abs(inj.di))),
                                    'amplitude_m': amp, 'measured_um_per_a': [[bal._polar(v * 1e6) for v in row]
                                                                              for row in inj.current_map]}
    k_channels = report.get('measured_k_channels', stiffness.current_stiffness_n_per_a)
    gain = np.diag(report.get('measured_sensor_gain', np.ones(2)))
    return bal.measured_force_rows(profile, inj.ds, inj.di_channels, k_channels * sc.force_lag(profile, speed_hz),
                                   gain @ bal.modal_correction(profile, speed_hz))


@dataclass
class InfluenceResult:
    speed_hz: float
    correction: bal.Correction
    matrix: np.ndarray
    captures: list
    two_speed: bool
    second_speed_hz: float | None = None
    controls: dict = field(default_factory=dict)      # speed -> control used for its captures
    runout_estimate: np.ndarray | None = None         # forward 1× runout [A, B] (two-speed, runout solved)
    runout_model: str = ''


def _runout_map(profile, speed_hz: float, control: str) -> np.ndarray:
    """2×2 map forward runout R -> measured forward 1×: −I under zero-current control, T − I under PID."""
    if control in ('notch', 'zorc'):
        return -np.eye(2, dtype=complex)
    return bal.pid_loop_response(profile, speed_hz).runout_to_sensor


def balance_influence(rig, profile, speed_hz: float, trial_a: bal.TrialMass, trial_b: bal.TrialMass,
                      two_speed: bool = False, second_speed_hz: float = 40.0, revolutions: int = 20,
                      margin: float = 0.2, control: str = 'pid', second_control: str | None = None,
                      runout_model: str = 'loop') -> InfluenceResult:
    """Influence-coefficient method (eq 4.1–4.4) with trial masses, one or two speeds (§4.1.2).

    ``control``: 'pid' (the thesis' procedure) or 'zorc'/'notch' (vibration vectors measured under
    zero-current control).  ``second_control`` (two speeds): the control at ``second_speed_hz``; None
    means the same kind as ``control`` — 'pid' for 'pid', the notch for 'zorc'/'notch' (the ZORC has no
    stable gain at 40 Hz on the thesis rig; only the 1× matters here).

    Under PID the measured 1× runout is (T(Ω) − I)·R — the loop partly follows the runout and T varies
    strongly with speed — so the §4.1.2 premise 'sensor error is speed independent' does not hold and the
    plain two-speed difference does *not* cancel it; under zero-current control the rotor ignores the
    runout, the measured runout is exactly −R at every speed, and it cancels.  ``runout_model``:
    'difference' is the thesis' literal difference of the vectors (right only if both speeds run
    zero-current control); 'loop' (default) solves for R with each capture's runout map
    (:func:`balancing.influence_with_runout`: −I under zero-current control, the loop model's T − I under
    PID), which equals the difference method when both maps are −I and also works under PID.
    """
    if runout_model not in ('loop', 'difference'):
        raise ValueError(f"runout_model must be 'loop' or 'difference', got {runout_model!r}")
    if second_control is None:
        second_control = 'notch' if control in ('zorc', 'notch') else control
    for f in (speed_hz,) + ((second_speed_hz,) if two_speed else ()):
        for fn, _ in bal.rigid_body_modes(profile, f):
            if abs(f - fn) < margin * fn:
                raise bal.BalancingRefused(f'speed {f:.1f} Hz is within {margin:.0%} of the rigid-body '
                                           f'resonance at {fn:.1f} Hz', 'resonance')
    r = profile.correction_radius_m
    speeds = (speed_hz, second_speed_hz) if two_speed else (speed_hz,)
    runs: dict[float, list] = {}
    ctrl = {speed_hz: control, second_speed_hz: second_control} if two_speed else {speed_hz: control}
    for f in speeds:
        runs[f] = [rig.capture(f, ctrl[f], revolutions, label=f'IC base @ {f:g} Hz ({ctrl[f]})')]
    for trial in (trial_a, trial_b):
        rig.attach(trial.plane, trial.mass_kg, trial.angle_rad)
        for f in speeds:
            runs[f].append(rig.capture(f, ctrl[f], revolutions,
                                       label=f'IC trial {trial.plane} @ {f:g} Hz ({ctrl[f]})'))
        rig.attach(trial.plane, -trial.mass_kg, trial.angle_rad)     # take the trial mass off
    runout = None
    if two_speed and runout_model == 'difference':
        corr, k = bal.influence_two_speed(runs[speed_hz], runs[second_speed_hz], trial_a, trial_b, r)
    elif two_speed:
        maps = [_runout_map(profile, f, ctrl[f]) for f in speeds]
        corr, ks, runout = bal.influence_with_runout([runs[f] for f in speeds], maps, trial_a, trial_b, r)
        k = ks[0]
    else:
        corr, k = bal.influence_coefficients(*(c.displacement_forward for c in runs[speed_hz]),
                                             trial_a, trial_b, r)
    return InfluenceResult(speed_hz, corr, k, [c for v in runs.values() for c in v], two_speed,
                           second_speed_hz if two_speed else None, ctrl, runout,
                           runout_model if two_speed else '')


def speed_sweep(rig, speeds_hz=DEFAULT_SWEEP_HZ, revolutions: int = 3, settle_s: float = 0.15) -> list[dict]:
    """1× current and 1× displacement (x channels, both ends; thesis Fig 4.10/4.11) under PID at each speed."""
    rows = []
    for f in speeds_hz:
        c = rig.capture(f, 'pid', revolutions, label=f'sweep @ {f:g} Hz', settle_s=settle_s)
        d = c.of(1)
        i = c.of(1, 'current')
        t = c.true_displacement_phasors[0] if c.true_displacement_phasors is not None else np.full(4, np.nan)
        rows.append({'speed_hz': f, 'i_xa_a': abs(i[0]), 'i_xb_a': abs(i[1]),
                     'x_sa_m': abs(d[0]), 'x_sb_m': abs(d[1]),
                     'x_sa_true_m': abs(t[0]), 'x_sb_true_m': abs(t[1])})
    return rows


def sweep_reduction(before: list[dict], after: list[dict]) -> list[dict]:
    """Per speed: fractional fall of 1× current and 1× displacement (worst of the two ends)."""
    out = []
    for b, a in zip(before, after):
        out.append({'speed_hz': b['speed_hz'],
                    'current_fall': min(1 - a['i_xa_a'] / b['i_xa_a'], 1 - a['i_xb_a'] / b['i_xb_a']),
                    'disp_fall': min(1 - a['x_sa_m'] / b['x_sa_m'], 1 - a['x_sb_m'] / b['x_sb_m']),
                    'true_disp_fall': min(1 - a['x_sa_true_m'] / b['x_sa_true_m'],
                                          1 - a['x_sb_true_m'] / b['x_sb_true_m'])})
    return out


def zero_current_summary(res: ZeroCurrentResult, rig: BalancingRig) -> dict:
    """The JSON-able result of a zero-current run (what balancing_node writes and answers)."""
    r = res.correction.radius_m
    return {'speed_hz': res.speed_hz, 'identified': res.identified.as_dict(r),
            'identified_kgm': [{'re': u.real, 'im': u.imag} for u in res.identified.plane_kgm],
            'variants': {k: v.as_dict(r) for k, v in res.variants.items()},
            'correction': res.correction.as_dict(), 'correction_rounded': res.rounded.as_dict(),
            'capture': res.capture.as_dict(), 'compensation': res.compensation,
            'calibration': res.calibration, 'calibration_report': res.calibration_report,
            'touched_down': bool(rig.touched_down)}


@runtime_checkable
class SessionRig(BalancingRig, Protocol):
    """A rig that is already running when a procedure starts (the graph, a recording).

    ``ready`` checks that it is fit for a run and returns the speed it runs at [Hz] (raises
    :class:`balancing.BalancingRefused` with the reason); ``finish`` leaves it as it was found: at
    ``speed_hz`` (None: wherever it is) under its previous control.
    """

    def ready(self, margin: float = 0.2) -> float: ...

    def finish(self, speed_hz: float | None = None) -> None: ...


def attach_correction(rig: BalancingRig, res: ZeroCurrentResult, rounded: bool = False) -> None:
    """Attach the correction of each plane (the disc-rounded one if ``rounded``)."""
    applied = res.rounded if rounded else res.correction
    for plane, mass_kg, angle_rad in applied.masses:
        rig.attach(plane, mass_kg, angle_rad, applied.radius_m)
