"""Monte-Carlo campaigns: many rigs drawn from tolerances, each run by the in-process tools, on Dask distributed.

A campaign draws N plants from tolerances on the plant's truth (:mod:`amb_plant.truth`); the controller,
the identification and every design choice keep the nominal profile, as on a real machine whose parts are
within their tolerances.  Each case is one in-process run of an existing tool's core, so a faster
in-process loop speeds every campaign up:

* ``balancing``: zero-current identification and correction (:func:`procedure.balance_without_trial_weights`
  on :class:`rigs.InProcessRig`, the thesis masses and runout of balance_scenario), with ``calibration`` and the
  zero-current plug-in ``method`` (zorc, or notch: only the 1× matters to the identification).
  Figures: ``error_pct`` = max over planes of |Û − U|/|U|·100, ``error_deg`` = max over planes of
  |arg(Û/U)|, ``residual_pct`` = max over planes of the residual |U + C|/|U|·100 after the exact
  correction (``residual_rounded_pct`` with the disc-rounded one).  A self-calibrated run adds the nominal
  (for ``response`` and ``measured`` the stiffness-only, for ``measured`` the ``response``) identification of
  the same captures (``nominal_error_pct``, ``response_error_pct``, ...); ``calibration`` defaults to
  ``measured``,
  the ZORC gain its rule chose with the margin, and each calibration fit's residual.  Capture lengths:
  ``revolutions``, or by default :mod:`capture_rule`'s adaptive length, whose figures are
  ``capture_revolutions_max`` (the longest capture), ``capture_seconds_total`` (of rotation, all captures
  kept) and ``captures_at_maximum`` (captures that reached the declared maximum short of the target).
* ``suppression``: compare_suppression's in-process runs of the profile's 250 Hz scenario (its masses,
  runout and method gains) at ``speed_hz``.  Figures: ``attenuation_<method>_<h>x_db`` (PID dB − method
  dB of i_xB's harmonic h) and ``spectral_radius_<method>`` of the simulated plant's closed loop with the
  method's plug-in (:func:`rig_calibration.stability_bounds`, the rig's exact loop).  A method whose loop
  has spectral radius ≥ 1, or whose run is not finite, makes the case *unstable* (failed, the reason
  names the methods); the summary counts them in ``unstable``.
* ``speed``: speed_ramp's in-process ramp with the sensorless estimator: ``from_hz`` held for ``lead_s``,
  then the ramp to ``speed_hz`` and a hold.  Figures: ``max_error_hz`` (max |estimate − true| above 50 Hz
  from the first lock on, recorded samples; inf if the estimate is lost again), ``max_locked_error_hz``
  (the same over the locked samples) with ``unlocked_after_lock`` (how many were not),
  ``max_error_full_rate_hz`` (every sample of the end window, locked ones), ``first_lock_s``.  A touchdown or
  an estimator that never locks fails the case.
* ``sensitivity``: the in-process stepped-sine S0 of each channel (:func:`sensitivity.measure_in_process`).
  Figures: ``s0_peak_db_<ch>`` and ``zone_<ch>`` (ISO 14839-3).
* ``thesis``: the thesis experiment (seed 000 §4.3, Table 4.2) over what nobody knows, the rotor's own residual
  unbalance: per case a residual on each correction plane at phases drawn uniformly (from the case's seed),
  equal magnitudes scaled so that its 1× displacement under the PID at the speed (the largest measured radial
  channel, measured on the case's rig) is ``residual_ratio`` of that with the Table 4.2 masses added (Fig 4.5:
  about 30 µm as delivered, about 90 µm with the masses, at 250 Hz: 1/3.  The ratio, not the µm: the model's
  1× displacement per mg is about 3× below the rig's at the ASSUMED 25 mm radius, thesis_rig.yaml); then the
  masses added and the thesis' procedure: zero-current (ZORC) capture, no
  runout compensation, the nominal model, eq 4.40 (``ident`` zero_current_thesis; eq 4.38's premise: the
  runout neglected) and, beside it, the exact 2×2 form (zero_current).  Figures, signed, against the *added*
  masses as the thesis compares them: ``<ident>_mag_<P>_pct`` = (|Û_P|/|m_P| − 1)·100 and ``<ident>_deg_<P>``
  = arg(Û_P/m_P) [deg]; and the 1× current and displacement (largest radial channel) under the PID at the
  speed and at 120 Hz before and after the correction placed on 36 holes (the nearest hole, 10 mg steps: the
  rig's holes every 10°), ``before_/after_current_<f>hz_a``, ``..._displacement_<f>hz_um`` (Fig 4.10/4.11).

Tolerances (``--tolerance KEY=S%``): the plant's value is the one it would have without the tolerance (the
nominal profile, or the profile's own truth file, e.g. ``thesis_rig``) times (1 + δ), δ uniform on
[−S, +S], drawn independently per bearing for ``k_x`` and ``k_i`` (``k_x_a``: bearing A only; k_i scales
both magnets of a bearing), per channel for ``sensor_gain`` and once for a scalar key (``mass``,
``amp_bw``, any scalar truth key).  The drawn δ are in each case's ``drawn`` (fractions, in that order).

Determinism: case i draws from ``numpy.random.SeedSequence(seed).spawn(N)[i]`` (tolerances first, then a
32-bit simulation seed for the plant's noise and the runout phases), all in the client; a worker only runs
the case.  So the results are identical whatever the number of workers or the cluster.

Summary: per numeric figure ``{n, p50, p95, max}`` over the cases that ran ok (``attenuation_*`` also ``p5``: the
attenuation 95 % of the rigs reach; the thesis kind's signed errors ``p5`` and ``min``); per text figure the count
of each value; ``failed`` counts the cases that failed, each with its ``reason`` (a refused identification, a
touchdown, an unstable loop, an exception in the case, a lost worker).
"""
from __future__ import annotations

import dataclasses
import math
import os
import re
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from amb_common.channels import CHANNELS
from amb_common.profiles import ProfileError, load_profile
from amb_balancing.procedure import CALIBRATIONS
from amb_plant.truth import (PER_BEARING_KEYS, PER_CHANNEL_KEYS, PREFIX, SCALAR_KEYS, SHORT_NAMES,
                             checked_plant_parameters, plant_parameters_of, plant_truth)

KINDS = ('balancing', 'suppression', 'speed', 'sensitivity', 'thesis')
# thread pools of numerical libraries inside a worker process: one worker per core, one thread each
THREAD_VARIABLES = ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS', 'NUMBA_NUM_THREADS')
_TOLERANCE = re.compile(r'^\s*([A-Za-z_]+)\s*=\s*([-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?|[-+]?\.\d+)\s*%\s*$')


class CampaignError(ValueError):
    """A bad campaign argument; the message names it."""


@dataclass(frozen=True)
class Tolerance:
    """Uniform ±``spread`` (a fraction) on truth key ``key``; ``bearing`` 0/1 for k_x_a etc., else None."""

    name: str
    key: str
    spread: float
    bearing: int | None = None

    @property
    def draws(self) -> int:
        if self.bearing is not None or self.key in SCALAR_KEYS:
            return 1
        return 2 if self.key in PER_BEARING_KEYS else len(CHANNELS)


def parse_tolerance(text: str) -> Tolerance:
    """'k_i=10%' -> Tolerance('k_i', 'current_stiffness_n_per_a', 0.10); a bad one raises CampaignError."""
    match = _TOLERANCE.match(text)
    if not match:
        raise CampaignError(f"--tolerance: expects KEY=SPREAD% (e.g. k_i=10%), got {text!r}")
    name, spread = match.group(1), float(match.group(2)) / 100.0
    bearing = None
    side = re.match(r'^(k_[xi])_([ab])$', name)
    key = name
    if side:
        key, bearing = side.group(1), 'ab'.index(side.group(2))
    key = SHORT_NAMES.get(key, key)
    known = sorted(set(SCALAR_KEYS) | set(PER_BEARING_KEYS) | {'sensor_gain'} | set(SHORT_NAMES)
                   | {'k_x_a', 'k_x_b', 'k_i_a', 'k_i_b'})
    if key not in set(SCALAR_KEYS) | set(PER_BEARING_KEYS) | {'sensor_gain'}:
        extra = ' (an offset has nominal 0: a relative tolerance means nothing)' if key in PER_CHANNEL_KEYS else ''
        raise CampaignError(f'--tolerance: unknown parameter {name!r}{extra} (known: {", ".join(known)})')
    if not math.isfinite(spread) or spread < 0.0:
        raise CampaignError(f'--tolerance: {name} spread must be >= 0 %, got {match.group(2)}%')
    if spread >= 1.0:
        raise CampaignError(f'--tolerance: {name} spread must be < 100 % (the value must stay > 0), '
                            f'got {match.group(2)}%')
    return Tolerance(name, key, spread, bearing)


@dataclass(frozen=True)
class CampaignSpec:
    """What every case of a campaign shares (picklable: it travels to the workers)."""

    kind: str
    profile: str
    cases: int
    tolerances: tuple[Tolerance, ...] = ()
    noise_m: float | None = None
    speed_hz: float | None = None
    calibration: str = 'measured'
    seed: int = 0
    revolutions: int | None = None      # balancing: revolutions per capture (None: capture_rule's adaptive length)
    methods: tuple[str, ...] = ()       # suppression: methods (default: the scenario's)
    duration_s: float | None = None     # suppression: simulated time per method (default: the scenario's)
    from_hz: float | None = None        # speed: ramp start (default 0.8 × speed_hz)
    rate_hz_s: float = 20.0             # speed: ramp rate
    hold_s: float = 0.2                 # speed: hold at speed_hz (also the end window)
    lead_s: float = 1.5                 # speed: hold from_hz this long first (the estimator locks)
    points: int = 12                    # sensitivity: frequencies per channel
    residual_ratio: float = 30.0 / 90.0  # thesis: the rotor's own unbalance: its PID 1× over that with the masses
    method: str = 'zorc'                # balancing: the zero-current plug-in (zorc | notch)
    channels: tuple[str, ...] = CHANNELS

    def __post_init__(self):
        if self.kind not in KINDS:
            raise CampaignError(f'kind must be one of {", ".join(KINDS)}, got {self.kind!r}')
        if isinstance(self.cases, bool) or not isinstance(self.cases, int) or self.cases <= 0:
            raise CampaignError(f'--cases must be a whole number > 0, got {self.cases!r}')
        if self.method not in ('zorc', 'notch'):
            raise CampaignError(f"--method must be 'zorc' or 'notch', got {self.method!r}")
        if self.calibration not in CALIBRATIONS:
            raise CampaignError(f'--calibration must be one of {", ".join(CALIBRATIONS)}, got {self.calibration!r}')
        if self.noise_m is not None and not (math.isfinite(self.noise_m) and self.noise_m >= 0.0):
            raise CampaignError(f'--noise-m must be a finite number >= 0, got {self.noise_m!r}')
        if self.speed_hz is not None and not (math.isfinite(self.speed_hz) and self.speed_hz > 0.0):
            raise CampaignError(f'--speed-hz must be a finite number > 0, got {self.speed_hz!r}')
        names = [t.name for t in self.tolerances]
        if len(set(names)) != len(names):
            raise CampaignError(f'--tolerance: a parameter is given twice ({", ".join(names)})')
        for c in self.channels:
            if c not in CHANNELS:
                raise CampaignError(f'--channels: unknown channel {c!r}; channels are {", ".join(CHANNELS)}')


def check_spec(spec: CampaignSpec) -> None:
    """What can be checked before any case runs: the profile, the methods of a suppression campaign, the first
    case's plant parameters (raises ProfileError / CampaignError naming the bad value)."""
    profile = load_profile(spec.profile)
    if spec.kind == 'suppression':
        from amb_balancing import compare_suppression as cs
        scenario = cs.load_scenario(cs.profile_scenario(profile.name))
        unknown = [m for m in spec.methods if m not in scenario.compare.methods]
        if unknown:
            raise CampaignError(f"--methods: {', '.join(unknown)} not in the scenario's compare.methods "
                                f"({', '.join(scenario.compare.methods)})")
    draw_cases(dataclasses.replace(spec, cases=1))


@dataclass(frozen=True)
class CaseInput:
    """One case as drawn in the client: its index, simulation seed, δ per tolerance, plant parameters."""

    index: int
    seed: int
    drawn: Mapping[str, list]
    plant_parameters: Mapping[str, Any]


def draw_cases(spec: CampaignSpec) -> list[CaseInput]:
    """Every case's draws (module docstring, Determinism); validates the plant parameters on the profile."""
    profile = load_profile(spec.profile)
    base = plant_truth(profile, plant_parameters_of(profile, {}))
    out = []
    for index, child in enumerate(np.random.SeedSequence(spec.seed).spawn(spec.cases)):
        rng = np.random.default_rng(child)
        drawn = {t.name: rng.uniform(-t.spread, t.spread, t.draws).tolist() for t in spec.tolerances}
        sim_seed = int(rng.integers(0, 2 ** 32))
        out.append(CaseInput(index, sim_seed, drawn, _plant_parameters(spec, profile, base, drawn)))
    return out


def _plant_parameters(spec: CampaignSpec, profile, base, drawn: Mapping[str, list]) -> dict[str, Any]:
    kx = list(base.position_stiffness_n_per_m)       # xa, xb, ya, yb
    ki = list(base.current_stiffness_n_per_a)        # xa, xb, ya, yb
    gain = list(base.sensor_gain)
    params: dict[str, Any] = {}
    touched = set()
    for t in spec.tolerances:
        delta = drawn[t.name]
        touched.add(t.key)
        if t.key == 'position_stiffness_n_per_m':
            for j, d in zip([t.bearing] if t.bearing is not None else [0, 1], delta):
                kx[j] *= 1.0 + d
                kx[j + 2] *= 1.0 + d
        elif t.key == 'current_stiffness_n_per_a':
            for j, d in zip([t.bearing] if t.bearing is not None else [0, 1], delta):
                ki[j] *= 1.0 + d
                ki[j + 2] *= 1.0 + d
        elif t.key == 'sensor_gain':
            gain = [g * (1.0 + d) for g, d in zip(gain, delta)]
        else:
            params[PREFIX + t.key] = float(getattr(base.profile, t.key)) * (1.0 + delta[0])
    if 'position_stiffness_n_per_m' in touched:
        params[PREFIX + 'position_stiffness_n_per_m'] = [float(v) for v in kx]
    if 'current_stiffness_n_per_a' in touched:
        params[PREFIX + 'current_stiffness_n_per_a'] = [float(v) for v in ki]
    if 'sensor_gain' in touched:
        params[PREFIX + 'sensor_gain'] = [float(v) for v in gain]
    if spec.noise_m is not None:
        params['imperfections.sensor.noise_rms_m'] = [float(spec.noise_m)] * len(CHANNELS)
    return checked_plant_parameters(profile, params)


# ------------------------------------------------------------------------------------------ the cases
class CaseFailed(RuntimeError):
    """A case that ran but failed (touchdown, unstable, refused); the message is its reason."""


def run_case(spec: CampaignSpec, case: CaseInput) -> dict:
    """One case → its record (``status`` ok/failed with ``reason``, never an exception)."""
    for name in THREAD_VARIABLES:
        os.environ.setdefault(name, '1')
    record = {'index': case.index, 'seed': case.seed, 'drawn': dict(case.drawn), 'figures': {}, 'status': 'ok',
              'reason': ''}
    figures: dict[str, Any] = {}
    try:
        CASE_RUNNERS[spec.kind](spec, case, figures)
    except CaseFailed as failure:
        record.update(status='failed', reason=str(failure))
    except Exception as error:      # a case must never take the campaign down: record it, go on
        from amb_balancing.balancing import BalancingRefused
        reason = f'refused: {error.reason}' if isinstance(error, BalancingRefused) else \
            f'{type(error).__name__}: {error}'
        record.update(status='failed', reason=reason)
    record['figures'] = figures
    return record


def _balancing(spec: CampaignSpec, case: CaseInput, figures: dict) -> None:
    from amb_balancing import balancing as bal
    from amb_balancing.procedure import balance_without_trial_weights, procedure_disturbances
    from amb_balancing.rigs import InProcessRig

    profile = load_profile(spec.profile)
    speed = spec.speed_hz or 250.0
    r = profile.correction_radius_m
    # balance_scenario's defaults: the thesis masses (§4.4) and 0.5 µm 1× + 3 µm 3×/5×/7× runout
    masses, runout = procedure_disturbances('596mg@-140', '559mg@-125', 0.5, 3.0, r, case.seed)
    truth = bal.Unbalance.from_masses(masses)
    rig = InProcessRig(profile, masses, runout, seed=case.seed, plant_parameters=case.plant_parameters)
    res = balance_without_trial_weights(rig, profile, speed, spec.method, 'slow_roll', None,
                                        revolutions=spec.revolutions, calibration=spec.calibration)
    errors = bal.compare(res.identified, truth)
    figures['error_pct'] = 100.0 * max(e['vec_err'] for e in errors.values())
    figures['error_deg'] = max(abs(e['deg_err']) for e in errors.values())
    figures['residual_pct'] = 100.0 * max(bal.residual_unbalance(truth, res.correction)['ratio'].values())
    figures['residual_rounded_pct'] = 100.0 * max(bal.residual_unbalance(truth, res.rounded)['ratio'].values())
    for name in ('nominal', 'stiffness', 'response'):     # a calibrated run's others from the same captures
        if name in res.variants and name != spec.calibration:
            other = bal.compare(res.variants[name], truth)
            figures[f'{name}_error_pct'] = 100.0 * max(e['vec_err'] for e in other.values())
            figures[f'{name}_error_deg'] = max(abs(e['deg_err']) for e in other.values())
    report = res.calibration_report
    if 'gain' in report.get('zorc', {}):
        figures['zorc_gain'] = report['zorc']['gain']
        figures['zorc_margin'] = report['zorc']['margin']
    if 'stiffness' in report:
        # the weight-loaded channels' force-balance fits only: an unloaded channel has no force residual (nan)
        loaded = [v for v in report['stiffness']['residual_rms_n'].values() if math.isfinite(v)]
        figures['stiffness_residual_rms_n'] = max(loaded)
    if 'response' in report:
        figures['response_residual'] = report['response']['residual']
    lengths = report.get('capture_lengths')
    if lengths:             # the adaptive rule (capture_rule): the longest capture and the captures at the maximum
        figures['capture_revolutions_max'] = max(e['revolutions'] for e in lengths)
        figures['capture_seconds_total'] = sum(e['revolutions'] / e['speed_hz'] for e in lengths)
        figures['captures_at_maximum'] = sum(not e['met'] for e in lengths)
    if rig.touched_down:
        raise CaseFailed('touchdown during a capture')


def _suppression(spec: CampaignSpec, case: CaseInput, figures: dict) -> None:
    from amb_common.node_parameters import SUPPRESSION_PARAMETER_DEFAULTS
    from amb_balancing import compare_suppression as cs
    from amb_balancing.rig_calibration import stability_bounds

    profile = load_profile(spec.profile)
    scenario = cs.load_scenario(cs.profile_scenario(profile.name))
    scenario = scenario.replace(plant={**scenario.base.plant, **case.plant_parameters}, seed=case.seed)
    if spec.duration_s is not None:
        scenario = scenario.replace(duration_s=spec.duration_s)
    if spec.speed_hz is not None:
        scenario = scenario.with_speed(spec.speed_hz)
    speed = float(scenario.speed['speeds_hz'][-1])
    methods = list(spec.methods or scenario.compare.methods)
    results = cs.compare(profile, scenario, methods)
    unstable = []
    for method, result in results.items():
        params = scenario.compare.methods.get(method, {})
        kind = params.get('suppression.method', 'none')
        if method != 'pid':
            for h, att in zip(result['harmonics'], result['attenuation_db']):
                figures[f'attenuation_{method}_{h}x_db'] = att
        if kind in ('crc', 'zorc'):
            gain = params.get(f'suppression.{kind}.gain', SUPPRESSION_PARAMETER_DEFAULTS[f'suppression.{kind}.gain'])
            bound = stability_bounds(profile, scenario.base.plant, speed, {kind: gain})[kind]
            figures[f'spectral_radius_{method}'] = bound['rig_spectral_radius']
            if not bound['rig_spectral_radius'] < 1.0:
                unstable.append(f'{method} (spectral radius {bound["rig_spectral_radius"]:.4f})')
                continue
        if not result['finite']:
            unstable.append(f'{method} (the run diverged)')
    figures['unstable_methods'] = len(unstable)
    if unstable:
        raise CaseFailed('unstable: ' + ', '.join(unstable))


def _speed(spec: CampaignSpec, case: CaseInput, figures: dict) -> None:
    from amb_balancing.speed_ramp import speed_ramp

    profile = load_profile(spec.profile)
    to_hz = spec.speed_hz or profile.rated_speed_hz
    from_hz = spec.from_hz if spec.from_hz is not None else 0.8 * to_hz
    result = speed_ramp(spec.profile, from_hz, to_hz, spec.rate_hz_s, spec.hold_s, window_s=spec.hold_s,
                        speed_source='estimator', seed=case.seed, compare_off=False, log=lambda *a, **k: None,
                        lead_s=spec.lead_s, plant_parameters=case.plant_parameters)
    figures['touchdowns'] = len(result['touchdowns'])
    if result['touchdowns']:
        raise CaseFailed(f"{len(result['touchdowns'])} touchdowns during the ramp")
    if result.get('first_lock_s') is None:
        raise CaseFailed('the speed estimator never locked')
    figures['first_lock_s'] = result['first_lock_s']
    figures['max_error_hz'] = result['max_error_once_locked_above_50hz']     # inf: it lost lock again
    rec = result['_record']
    after = (rec['time_s'] >= result['first_lock_s']) & (rec['true_hz'] > 50.0)
    error = np.abs(rec['estimate_hz'] - rec['true_hz'])[after]
    figures['max_locked_error_hz'] = float(np.max(error[np.isfinite(error)])) if np.isfinite(error).any() \
        else math.inf
    figures['unlocked_after_lock'] = int(np.sum(~np.isfinite(error)))
    figures['max_error_full_rate_hz'] = result['full_rate_above_50hz']['max_error_hz']
    figures['not_locked_full_rate'] = result['full_rate_above_50hz']['not_locked']


def _sensitivity(spec: CampaignSpec, case: CaseInput, figures: dict) -> None:
    from amb_balancing import sensitivity as sens

    profile = load_profile(spec.profile)
    speed = spec.speed_hz or 0.0
    freqs = sens.sweep_frequencies(profile, spec.points, 10.0, speed)
    notes = []
    for channel in spec.channels:
        sweep = sens.measure_in_process(profile, channel, freqs, speed_hz=speed, seed=case.seed,
                                        plant_parameters=case.plant_parameters)
        figures[f's0_peak_db_{channel}'] = sweep.measured_peak_db
        figures[f'zone_{channel}'] = sens.zone(sweep.measured_peak_db)
        notes += [f'{channel}: {n}' for n in sweep.notes]
    if any('touchdown' in n for n in notes):
        raise CaseFailed('; '.join(notes))


THESIS_SWEEP_HZ = (120.0,)       # thesis: the run-up speeds besides the balancing speed (Fig 4.10: above 90 Hz)


def _thesis(spec: CampaignSpec, case: CaseInput, figures: dict) -> None:
    from amb_balancing import balancing as bal
    from amb_balancing.procedure import balance_without_trial_weights, procedure_disturbances
    from amb_balancing.rigs import InProcessRig
    import scipy.optimize

    from amb_common.disturbances import UnbalanceMass

    profile = load_profile(spec.profile)
    speed = spec.speed_hz or 250.0
    if not 0.0 <= spec.residual_ratio < 1.0:
        raise CampaignError(f'--residual-ratio must be in [0, 1), got {spec.residual_ratio!r}')
    r = profile.correction_radius_m
    added, runout = procedure_disturbances('596mg@-140', '559mg@-125', 0.5, 3.0, r, case.seed)
    phases = np.random.default_rng([case.seed, 24]).uniform(-math.pi, math.pi, 2)
    unit = [UnbalanceMass(p, 100e-6, float(a), r) for p, a in zip('AB', phases)]     # 100 mg, then scaled

    def pid_1x(masses):       # the 1× displacement channel phasors under the PID (linear in the unbalance)
        probe = InProcessRig(profile, masses, [], seed=case.seed, plant_parameters=case.plant_parameters)
        return probe.capture(speed, 'pid', 20, label='probe').true_displacement_phasors[0, :4]
    x_r, x_a = pid_1x(unit), pid_1x(added)
    ratio = spec.residual_ratio

    def excess(s):            # its 1× over ratio × that with the masses; < 0 at 0, > 0 for large s (ratio < 1)
        return s * np.max(np.abs(x_r)) - ratio * np.max(np.abs(s * x_r + x_a))
    hi = 1.0
    while excess(hi) < 0.0:
        hi *= 2.0
    scale = float(scipy.optimize.brentq(excess, 0.0, hi, xtol=1e-9)) if ratio > 0.0 else 0.0
    residual = [UnbalanceMass(m.plane, m.mass_kg * scale, m.angle_rad, r) for m in unit]
    figures['residual_mg'] = 100.0 * scale
    rig = InProcessRig(profile, residual + list(added), runout, seed=case.seed, plant_parameters=case.plant_parameters)
    res = balance_without_trial_weights(rig, profile, speed, 'zorc', 'none', revolutions=spec.revolutions,
                                        calibration='nominal')
    truth = bal.Unbalance.from_masses(added)
    for ident in ('zero_current_thesis', 'zero_current'):
        u = res.variants[ident].plane_kgm
        for j, p in enumerate('AB'):
            figures[f'{ident}_mag_{p}_pct'] = 100.0 * (abs(u[j]) / abs(truth.plane_kgm[j]) - 1.0)
            figures[f'{ident}_deg_{p}'] = math.degrees(np.angle(u[j] / truth.plane_kgm[j]))
    thesis = bal.Unbalance(res.variants['zero_current_thesis'].plane_kgm, 'thesis', speed)
    placed = bal.round_correction(bal.correction_from_unbalance(thesis, profile), 36, 10e-6, 'nearest')
    speeds = (speed,) + tuple(f for f in THESIS_SWEEP_HZ if f != speed)

    def run_up(when: str) -> None:
        for f in speeds:
            cap = rig.capture(f, 'pid', 20, label=f'{when} @ {f:g} Hz')
            figures[f'{when}_current_{f:g}hz_a'] = float(np.max(np.abs(cap.of(1, 'current')[:4])))
            figures[f'{when}_displacement_{f:g}hz_um'] = 1e6 * float(np.max(np.abs(cap.of(1)[:4])))
    run_up('before')
    for plane, m, a in placed.masses:
        rig.attach(plane, m, a)
    run_up('after')
    if rig.touched_down:
        raise CaseFailed('touchdown during a capture')


CASE_RUNNERS: dict[str, Callable[[CampaignSpec, CaseInput, dict], None]] = {
    'balancing': _balancing, 'suppression': _suppression, 'speed': _speed, 'sensitivity': _sensitivity,
    'thesis': _thesis}


# --------------------------------------------------------------------------------------- the summary
def summarise(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Per figure over ``records`` (module docstring, Summary)."""
    values: dict[str, list] = {}
    for rec in records:
        for name, value in rec.get('figures', {}).items():
            values.setdefault(name, []).append(value)
    out: dict[str, Any] = {}
    for name in sorted(values):
        vals = values[name]
        if all(isinstance(v, str) for v in vals):
            out[name] = {v: vals.count(v) for v in sorted(set(vals))}
            continue
        x = np.array([float(v) for v in vals], dtype=float)
        x = x[~np.isnan(x)]         # an infinite figure (a lost lock, an unbounded peak) stays in: it is a miss
        stats: dict[str, Any] = {'n': int(x.size)}
        if x.size:
            stats.update(p50=float(np.percentile(x, 50)), p95=float(np.percentile(x, 95)), max=float(np.max(x)))
            if name.startswith('attenuation_') or name.startswith('zero_current'):   # (signed: thesis)
                stats['p5'] = float(np.percentile(x, 5))
                stats['min'] = float(np.min(x))
        out[name] = stats
    return out


def unstable_count(records: Sequence[Mapping[str, Any]]) -> int:
    return sum(1 for r in records if r['status'] == 'failed' and r['reason'].startswith('unstable'))


@dataclass
class CampaignResult:
    spec: CampaignSpec
    records: list[dict]
    interrupted: bool = False
    workers: int = 0
    wall_s: float = 0.0
    scheduler: str = ''
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        records = sorted(self.records, key=lambda r: r['index'])
        spec = self.spec
        doc = {'kind': spec.kind, 'profile': spec.profile, 'cases_requested': spec.cases,
               'cases_finished': len(records), 'seed': spec.seed, 'speed_hz': spec.speed_hz,
               'calibration': spec.calibration, 'noise_m': spec.noise_m,
               'tolerances': [{'name': t.name, 'key': t.key, 'spread': t.spread, 'draws': t.draws}
                              for t in spec.tolerances],
               'complete': len(records) == spec.cases and not self.interrupted,
               'interrupted': self.interrupted, 'workers': self.workers, 'wall_s': self.wall_s,
               'cases': records, 'summary': summarise([r for r in records if r['status'] == 'ok']),
               'failed': sum(1 for r in records if r['status'] != 'ok')}
        if spec.kind == 'suppression':
            doc['unstable'] = unstable_count(records)
        doc.update(self.extra)
        return doc


# ------------------------------------------------------------------------------------------ running
def worker_environment() -> dict[str, str]:
    """What a LocalCluster's worker processes get: one thread per numerical library."""
    return {name: '1' for name in THREAD_VARIABLES}


def check_reachable(scheduler: str, timeout_s: float = 5.0) -> None:
    """A tcp:// scheduler must accept a connection (refused or silent: CampaignError at once, before a Client
    exists that would complain again when it is collected)."""
    import socket
    from urllib.parse import urlsplit

    if not scheduler.startswith('tcp://'):
        return
    try:
        parts = urlsplit(scheduler)
        host, port = parts.hostname, parts.port
    except ValueError as error:
        raise CampaignError(f'--scheduler: not an address like tcp://HOST:PORT: {scheduler!r} ({error})') from None
    if not host or port is None:
        raise CampaignError(f'--scheduler: not an address like tcp://HOST:PORT: {scheduler!r}')
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as error:
        raise CampaignError(f'--scheduler: cannot reach {scheduler} within {timeout_s:g} s '
                            f'({error.strerror or error})') from None


def connect(scheduler: str | None, workers: int | None = None, timeout_s: float = 5.0):
    """(client, cluster or None): a LocalCluster of ``workers`` processes (default one per core, one thread
    each), or a client of the running scheduler at ``scheduler`` (an unreachable one raises CampaignError
    within ``timeout_s``)."""
    import logging

    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        check_reachable(scheduler, timeout_s)
        try:
            return Client(scheduler, timeout=f'{timeout_s}s', set_as_default=False), None
        except Exception as error:      # refused, timed out, a bad address, not a Dask scheduler at all
            text = str(error).splitlines()[0] if str(error) else type(error).__name__
            raise CampaignError(f'--scheduler: cannot reach {scheduler} within {timeout_s:g} s ({text})') from None
    n = workers or os.cpu_count() or 1
    env = worker_environment()
    os.environ.update(env)      # a spawned worker process inherits them before it imports numba or BLAS
    with dask.config.set({'distributed.nanny.pre-spawn-environ': env, 'distributed.worker.daemon': False}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR)
    return Client(cluster, set_as_default=False), cluster


def run_campaign(spec: CampaignSpec, scheduler: str | None = None, workers: int | None = None,
                 progress: bool = False, on_record: Callable[[dict], None] | None = None,
                 client=None) -> CampaignResult:
    """Draw the cases, run them on the cluster, collect every record (failed ones included).

    ``client``: a connected ``distributed.Client`` to use (left open); otherwise :func:`connect` makes one
    (and its LocalCluster) and closes both at the end.  KeyboardInterrupt (SIGINT) cancels the outstanding
    cases, closes the cluster and returns the finished ones with ``interrupted`` set.
    """
    import time

    from distributed import as_completed

    cases = draw_cases(spec)
    start = time.perf_counter()
    own = client is None
    client, cluster = connect(scheduler, workers) if own else (client, None)
    records: list[dict] = []
    interrupted = False
    bar = None
    futures = []
    try:
        n_workers = len(client.scheduler_info().get('workers', {}))
        if progress:
            from tqdm import tqdm
            import sys
            bar = tqdm(total=len(cases), desc=f'campaign {spec.kind}', unit='case', file=sys.stdout)
        by_key = {}
        for case in cases:
            future = client.submit(run_case, spec, case, key=f'campaign-{spec.kind}-{spec.seed}-{case.index}',
                                   pure=False)
            futures.append(future)
            by_key[future.key] = case
        for future in as_completed(futures, loop=client.loop):
            case = by_key[future.key]
            try:
                record = future.result()
            except Exception as error:      # the worker died or the scheduler lost the task
                record = {'index': case.index, 'seed': case.seed, 'drawn': dict(case.drawn), 'figures': {},
                          'status': 'failed', 'reason': f'lost: {type(error).__name__}: {error}'}
            records.append(record)
            if on_record:
                on_record(record)
            if bar is not None:
                bar.update(1)
    except KeyboardInterrupt:
        interrupted = True
        try:
            client.cancel(futures)
        except Exception:
            pass
    finally:
        if bar is not None:
            bar.close()
        if own:
            try:
                client.close(timeout=5)
            finally:
                if cluster is not None:
                    cluster.close(timeout=5)
    return CampaignResult(spec, records, interrupted, n_workers, time.perf_counter() - start, scheduler or 'local')


# ---------------------------------------------------------------------------------------------- plots
def plot_histograms(doc: Mapping[str, Any], directory: str) -> list[str]:
    """One histogram per numeric figure (cases that ran), PNG in ``directory``."""
    from amb_common.cli import pyplot
    plt = pyplot()
    os.makedirs(directory, exist_ok=True)
    paths = []
    for name, stats in doc['summary'].items():
        if 'p50' not in stats:
            continue
        x = [float(r['figures'][name]) for r in doc['cases'] if name in r['figures']]
        x = [v for v in x if math.isfinite(v)]
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.hist(x, bins=max(5, min(40, len(x) // 5)), color='C0', alpha=0.8)
        for q, style in (('p50', '-'), ('p95', '--'), ('p5', ':')):
            if q in stats:
                ax.axvline(stats[q], color='C3', ls=style, lw=1, label=f'{q} {stats[q]:.3g}')
        ax.set_xlabel(name)
        ax.set_ylabel('cases')
        ax.set_title(f"{doc['kind']} on {doc['profile']}: {len(x)} cases ({doc['failed']} failed)", fontsize=9)
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = os.path.join(directory, f"campaign_{doc['kind']}_{name}.png")
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def summary_lines(doc: Mapping[str, Any]) -> list[str]:
    """The printed summary: one line per figure."""
    lines = [f"campaign {doc['kind']} on {doc['profile']}: {doc['cases_finished']}/{doc['cases_requested']} cases "
             f"({doc['failed']} failed) on {doc['workers']} workers in {doc['wall_s']:.1f} s"
             + (' — INTERRUPTED' if doc['interrupted'] else '')]
    if 'unstable' in doc:
        lines.append(f"  unstable cases: {doc['unstable']}")
    for name, stats in doc['summary'].items():
        if 'p50' in stats:
            p5 = (f"min {stats['min']:.3g}  " if 'min' in stats else '') + (f"p5 {stats['p5']:.3g}  " if 'p5' in stats
                                                                         else '')
            lines.append(f"  {name:34s} {p5}p50 {stats['p50']:.3g}  p95 {stats['p95']:.3g}  max {stats['max']:.3g}"
                         f"  (n {stats['n']})")
        elif 'n' not in stats:
            lines.append(f"  {name:34s} " + ', '.join(f'{k}: {v}' for k, v in stats.items()))
    reasons: dict[str, int] = {}
    for r in doc['cases']:
        if r['status'] != 'ok':
            reasons[r['reason'].split(' (')[0]] = reasons.get(r['reason'].split(' (')[0], 0) + 1
    for reason, count in sorted(reasons.items()):
        lines.append(f'  failed {count}: {reason}')
    return lines


__all__ = ['KINDS', 'CALIBRATIONS', 'CampaignError', 'CampaignResult', 'CampaignSpec', 'CaseInput', 'Tolerance',
           'ProfileError', 'check_reachable', 'check_spec', 'connect', 'draw_cases', 'parse_tolerance',
           'plot_histograms', 'run_campaign', 'run_case', 'summarise', 'summary_lines']
