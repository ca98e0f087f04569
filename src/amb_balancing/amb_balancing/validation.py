"""The validation table: every documented measurement of the thesis rig beside the simulated rig's value.

``calibrate_rig --validate`` (ROS-free core here).  The measurements, their tolerances and whether the default
calibration fits them or never sees them are a file (``config/thesis_rig_measurements.yaml``,
:func:`load_measurements`); the model's values come from runs of the calibrated rig made here, each computed the
way the thesis computed it (amb_balancing.thesis_chain: 1000 samples at 12.5 kHz, dB = 20·log10(2·A); S0 as §5
measures it, a sine added to the position reference and the error read back,
amb_balancing.sensitivity.measure_in_process).

Rows by group (each group one set of runs, :class:`ValidationRuns`):

* ``s0_peak`` / ``s0_band``: the calibrated plant's S0 (amb_balancing.rig_calibration.S0Model) peaks and their
  frequencies;
* ``s0_phase``: S0 at 250 Hz, rotor at rest, measured in-process on each radial channel;
* ``pid_ixb`` / ``crc_ixb`` / ``zorc_ixb`` / ``waveform`` / ``orbit.delivered``: the calibrated 250 Hz experiment
  (``config/compare_250hz_<profile>.yaml``), i_xB's tones and waveform, the radial displacement amplitude;
* ``orbit.masses`` / ``masses_current`` / ``masses_ixb``: the same with Table 4.2's added masses;
* ``runup_*``: a PID run-up 10 → 250 Hz with the added masses, before and after the thesis' correction (Table 4.2's
  identified masses placed opposite, on the 10° holes), 1× amplitudes of i_xA, i_xB and x_sA, x_sB.

The 250 Hz experiment's rows are the range over ``EXPERIMENT_SEEDS`` seeds: the thesis' figures are one 80 ms record
each, one draw of the rig's noise, and at the ZORC residual's level a draw moves a harmonic by up to ~20 dB.
The rotor's own residual unbalance (what the 250 Hz calibration fitted) sits at a phase nobody knows relative to the
added masses.  Rows with added or correction masses are therefore computed for ``phases`` rotations of the residual
and the model's value is the range over them; such a row passes when the rig's value is within tolerance of it.
A band value [lo, hi] passes when the model lies within tolerance of the band.

The molecular pump (seed 002; ``calibrate_rig --validate --profile molecular_pump``,
``config/molecular_pump_measurements.yaml``), groups ``pump_*`` (:class:`PumpRuns`): §5.2's run-up, 1 Hz/s from 20
to 350 Hz and a hold, sensorless (the paper's estimator feeding Table 1's cross-feedback), once on the rig's twin
(the profile with the measurement file's ``plant_truth``, config/pump_imperfections.yaml) for the rig's rows and
once on the ideal profile for the rows of the paper's own simulation (role ``paper_sim``, counted apart):

* ``pump_estimator``: max |estimate − true speed| at every sample above 50 Hz (ramp and hold);
* ``pump_touchdowns``: touchdowns during the run;
* ``pump_level``: the α peak with cross-feedback in the nutation / precession band (amb_controller.cross_feedback
  .mode_bands) over the ambient noise, :func:`alpha_level_db` on the hold's record;
* ``pump_change``: with − without cross-feedback at 350 Hz.  The paper's dBV scale is not established (the
  measurement file's header), so only the change is compared.  The model's loop without cross-feedback at 350 Hz
  has no steady state (growing nutation and precession modes, as the paper's own Fig 5 analysis, Z = 1): its
  change is not computed and the row names the growth rates and when the rotor touches down after switching off.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from amb_common.channels import CHANNELS, RADIAL_CHANNELS
from amb_common.profiles import ProfileError, RigProfile, load_yaml
from amb_balancing import thesis_chain as chain

ROLES = ('fitted', 'predicted', 'paper_sim')
THESIS_ADDED_MASSES = (('A', 596e-6, -140.0), ('B', 559e-6, -125.0))          # Table 4.2, added
THESIS_IDENTIFIED_MASSES = (('A', 648e-6, -148.0), ('B', 646e-6, -128.0))     # Table 4.2, identified (ZORC)
HOLE_PITCH_DEG = 10.0                                                           # §4.4: 36 holes
# the 250 Hz experiment's rows: one 80 ms record of a noisy rig is one draw of the noise, jitter, ripple and current
# noise, so the model's value is the range over this many seeds (the scenario's seed and the next ones)
EXPERIMENT_SEEDS = 6
RUNUP_HZ = (10.0, 250.0)
RUNUP_RATE_HZ_S = 40.0
# what a missing row lacks, by group (named in the table when a row misses)
MISSING_PHYSICS = {
    's0_band': 'the loop phase near the peak: one latency per channel sets each peak\'s height, not its frequency',
    's0_phase': 'which channel has which S0 peak (ASSUMED in the thesis table\'s order; the shortest latency gives '
                'the largest phase)',
    'waveform': 'the rig\'s broadband current (probe noise through the PID\'s derivative, ASSUMED 0.3 um rms; '
                'current-sensor noise ASSUMED 2.4 mA)',
    'crc_ixb': 'the CRC timing and low-pass as the rig realised them',
    'zorc_ixb': 'the drive\'s speed error against the set speed of the delay line (declared 1e-4; 5x/7x follow it, '
                'docs/RESULTS.md)',
    'orbit': 'the correction radius (ASSUMED 25 mm; the thesis\' balancing discs, radius not given) and the '
             'rotor\'s own unbalance',
    'masses_current': 'the correction radius (ASSUMED 25 mm) and the rotor\'s own unbalance',
    'masses_ixb': 'the correction radius (ASSUMED 25 mm) and the 1x sensor runout (ASSUMED)',
    'runup_current': 'the 1x sensor runout (ASSUMED 5 um; at 10 Hz the rig reads 80-120 um) and the correction '
                     'radius',
    'runup_displacement': 'the 1x sensor runout (ASSUMED 5 um; at 10 Hz the rig reads 80-120 um)',
    'pump_estimator': 'the rig\'s speed reference (unnamed in seed 002) and its drive\'s speed ripple (ASSUMED 0.05 %)',
    'pump_touchdowns': 'the loop lag beyond g_a (amb_controller.cross_feedback.lag_budget)',
    'pump_level': 'the rig\'s ambient noise spectrum (only white and ASSUMED 1/f probe noise here)',
    'pump_change': 'what holds the rig\'s loop without cross-feedback at 350 Hz',     # with the run's figures
}


@dataclass(frozen=True)
class Measurement:
    id: str
    figure: str
    quantity: str
    unit: str
    value: float | tuple[float, float]
    tolerance: float
    relative: bool
    role: str

    @property
    def group(self) -> str:
        return self.id.split('.', 1)[0]

    def tolerance_abs(self) -> float:
        if not self.relative:
            return self.tolerance
        ref = self.value if isinstance(self.value, float) else 0.5 * (self.value[0] + self.value[1])
        return self.tolerance * abs(ref)


@dataclass
class Row:
    measurement: Measurement
    model: float | tuple[float, float] | None
    note: str = ''

    @property
    def passed(self) -> bool:
        if self.model is None:
            return False
        m = self.measurement
        tol = m.tolerance_abs()
        lo_m, hi_m = (self.model, self.model) if isinstance(self.model, float) else self.model
        lo_r, hi_r = (m.value, m.value) if isinstance(m.value, float) else m.value
        gap = max(lo_r - hi_m, lo_m - hi_r, 0.0)          # distance between the two intervals
        return bool(gap <= tol + 1e-12)


def default_measurements_path(profile_name: str = 'thesis_rig') -> str:
    from amb_balancing.rig_calibration import config_path
    return config_path(f'{profile_name}_measurements.yaml')


def load_measurements(path: str) -> list[Measurement]:
    """The measurement file (module docstring); a missing file or a bad row stops with ProfileError naming it."""
    if not os.path.exists(path):
        raise ProfileError('--measurements', f'no such measurement file: {path}')
    doc = load_yaml(path) or {}
    rows = doc.get('rows') if isinstance(doc, dict) else None
    if not isinstance(rows, list) or not rows:
        raise ProfileError('--measurements', f'{path} holds no rows:')
    out = []
    for raw in rows:
        if not isinstance(raw, dict) or not {'id', 'unit', 'value', 'tolerance', 'role'} <= set(raw):
            raise ProfileError('--measurements', f'{path}: a row lacks id/unit/value/tolerance/role: {raw!r:.80}')
        rid = str(raw['id'])
        if raw['role'] not in ROLES:
            raise ProfileError(f'{rid}.role', f'must be one of {ROLES}, got {raw["role"]!r}', path)
        value = raw['value']
        value = (float(value[0]), float(value[1])) if isinstance(value, list) else float(value)
        tol = raw['tolerance']
        relative = isinstance(tol, str) and tol.strip().endswith('%')
        tol = float(tol.strip()[:-1]) / 100.0 if relative else float(tol)
        group = rid.split('.', 1)[0]
        if group not in GROUPS:
            raise ProfileError(f'{rid}', f'no computation for group {group!r} (known: {sorted(GROUPS)})', path)
        out.append(Measurement(rid, str(raw.get('figure', '')), str(raw.get('quantity', rid)), str(raw['unit']),
                               value, tol, relative, str(raw['role'])))
    return out


def measurement_header(path: str) -> dict[str, Any]:
    """The measurement file's keys other than ``rows`` (``source``, ``note``, ``plant_truth``)."""
    doc = load_yaml(path) if os.path.exists(path) else {}
    return {k: v for k, v in (doc or {}).items() if k != 'rows'} if isinstance(doc, dict) else {}


def plant_truth_path(path: str) -> str:
    """The measurement file's ``plant_truth`` (relative to the file's directory), '' without one."""
    name = measurement_header(path).get('plant_truth')
    return os.path.join(os.path.dirname(os.path.abspath(path)), str(name)) if name else ''


def _rotated(masses, phase_deg: float) -> list[dict]:
    return [dict(m, angle_deg=float(m['angle_deg']) + phase_deg) for m in masses]


def _thesis_masses(table, radius_m: float, opposite: bool = False) -> list[dict]:
    out = []
    for plane, mass, angle in table:
        if opposite:    # the correction: the same mass at +180°, on the nearest hole
            angle = HOLE_PITCH_DEG * round((angle + 180.0) / HOLE_PITCH_DEG)
        out.append({'plane': plane, 'mass_kg': mass, 'angle_deg': angle, 'radius_m': radius_m})
    return out


def _span(values) -> float | tuple[float, float]:
    values = [float(v) for v in values]
    return values[0] if len(values) == 1 else (min(values), max(values))


@dataclass
class ValidationRuns:
    """The runs behind the table, each made once (module docstring)."""

    profile: RigProfile
    phases: int = 8
    cache: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self):
        from amb_balancing import compare_suppression as cs
        path = cs.profile_scenario(self.profile.name)
        if path is None:
            raise ProfileError('--profile', f'{self.profile.name} has no calibrated 250 Hz scenario '
                               f'(config/compare_250hz_{self.profile.name}.yaml): run calibrate_rig --write first')
        self.scenario = cs.load_scenario(path)
        self.set_speed_hz = float(self.scenario.speed['speeds_hz'][-1])

    # --------------------------------------------------------------------------- the runs
    def _record(self, method: str, **changes):
        from amb_balancing import compare_suppression as cs
        scenario = self.scenario.replace(**changes) if changes else self.scenario
        return cs.simulate(self.profile, scenario, cs.method_parameters(scenario, method))

    def _tones_db(self, rec, channel: str, orders=(1, 3, 5, 7)) -> list[float]:
        i = rec.currents_a[:, CHANNELS.index(channel)]
        amps = chain.tone_amplitudes(i, self.profile.control_rate_hz, [h * self.set_speed_hz for h in orders])
        return [float(v) for v in chain.thesis_db(amps)]

    def s0(self) -> dict[str, Any]:
        from amb_balancing.rig_calibration import true_s0_peaks
        peaks = true_s0_peaks(self.profile, None)
        out = {f's0_peak.{ch}': peaks[ch][0] for ch in CHANNELS}
        out.update({f's0_band.{ch}': peaks[ch][1] for ch in CHANNELS})
        return out

    def s0_phase(self) -> dict[str, Any]:
        from amb_balancing.sensitivity import measure_in_process
        out = {}
        for ch in RADIAL_CHANNELS:
            s0 = measure_in_process(self.profile, ch, [self.set_speed_hz]).measured[0]
            out[f's0_phase.{ch}'] = math.degrees(math.atan2(s0.imag, s0.real))
        return out

    def experiment_seeds(self) -> list[int]:
        return [int(self.scenario.base.seed) + n for n in range(EXPERIMENT_SEEDS)]

    def experiment(self) -> dict[str, Any]:
        """The 250 Hz experiment, once per seed of :func:`experiment_seeds` (module docstring): the range."""
        found: dict[str, list[float]] = {}
        for seed in self.experiment_seeds():
            for method in ('pid', 'crc', 'zorc'):
                rec = self._record(method, seed=seed)
                tones = self._tones_db(rec, self.scenario.compare.channel)
                for h, v in zip((1, 3, 5, 7), tones):
                    found.setdefault(f'{method}_ixb.{h}x', []).append(v)
                found.setdefault(f'waveform.{method}', []).append(
                    chain.waveform_amplitude(rec.currents_a[:, CHANNELS.index('xb')]))
                if method == 'pid':
                    found.setdefault('orbit.delivered', []).append(
                        1e6 * max(chain.waveform_amplitude(rec.displacement_m[:, k]) for k in range(4)))
        return {k: _span(v) for k, v in found.items()}

    def residual_phases(self) -> np.ndarray:
        return np.arange(self.phases) * 360.0 / self.phases

    def masses(self) -> dict[str, Any]:
        residual = [dict(m) for m in self.scenario.base.disturbances.get('masses', []) or []]
        added = _thesis_masses(THESIS_ADDED_MASSES, self.profile.correction_radius_m)
        found: dict[str, list[float]] = {}
        for phase in self.residual_phases():
            masses = _rotated(residual, phase) + added
            for method in ('pid', 'notch', 'zorc'):
                rec = self._record(method, masses=masses)
                amplitude = max(chain.waveform_amplitude(rec.currents_a[:, k]) for k in range(4))
                found.setdefault(f'masses_current.{method}', []).append(amplitude)
                if method in ('pid', 'notch'):
                    found.setdefault(f'masses_ixb.{method}', []).append(self._tones_db(rec, 'xb', (1,))[0])
                if method == 'pid':
                    found.setdefault('orbit.masses', []).append(
                        1e6 * max(chain.waveform_amplitude(rec.displacement_m[:, k]) for k in range(4)))
        return {k: _span(v) for k, v in found.items()}

    def runup(self) -> dict[str, Any]:
        from amb_balancing import compare_suppression as cs
        residual = [dict(m) for m in self.scenario.base.disturbances.get('masses', []) or []]
        added = _thesis_masses(THESIS_ADDED_MASSES, self.profile.correction_radius_m)
        correction = _thesis_masses(THESIS_IDENTIFIED_MASSES, self.profile.correction_radius_m, opposite=True)
        lo, hi = RUNUP_HZ
        hold_s = 1.0
        ramp_s = (hi - lo) / RUNUP_RATE_HZ_S
        speed = {'times_s': [0.0, hold_s, hold_s + ramp_s, hold_s + ramp_s + 0.5], 'speeds_hz': [lo, lo, hi, hi]}
        duration = hold_s + ramp_s + 0.5
        found: dict[str, list[float]] = {}
        for phase in self.residual_phases():
            for label, extra in (('before', []), ('after', correction)):
                masses = _rotated(residual, phase) + added + extra
                rec = self._record('pid', masses=masses, speed=speed, duration_s=duration)
                t = rec.step * self.profile.control_period_s
                theta = rec.angle_rad + 2.0 * math.pi * rec.revolutions
                omega_hz = np.interp(t, speed['times_s'], speed['speeds_hz'])
                tracks = {}
                for name, signal, scale in (('current', rec.currents_a, 1.0), ('displacement', rec.displacement_m,
                                                                                1e6)):
                    amps = []
                    for ch in ('xa', 'xb'):
                        ends, db = cs.harmonic_track(t, theta, signal[:, CHANNELS.index(ch)], 1, 0.2, 0.1,
                                                     start_s=0.3)
                        amps.append(scale * 10.0 ** (db / 20.0))
                    tracks[name] = (ends, np.mean(amps, axis=0))
                for name, (ends, amp) in tracks.items():
                    f_end = np.interp(ends, t, omega_hz)
                    if label == 'before':
                        found.setdefault(f'runup_{name}.10hz', []).append(float(np.mean(amp[ends <= hold_s])))
                        found.setdefault(f'runup_{name}.before', []).append(float(np.mean(amp[f_end >= 0.9 * hi])))
                    else:
                        found.setdefault(f'runup_{name}.after', []).append(float(np.mean(amp[f_end >= 90.0])))
        return {k: _span(v) for k, v in found.items()}


PUMP_RAMP = (20.0, 350.0, 1.0)        # §5.2 / §5.3: from, to [Hz], rate [Hz/s]
PUMP_HOLD_S = 4.0                     # the hold at 350 Hz; its record is the spectra's
PUMP_SEGMENT_S = (1.0, 1.0)           # Welch segments of alpha_level_db: nutation, precession (1 Hz bins)


def alpha_level_db(profile: RigProfile, displacement_m: np.ndarray, speed_hz: float,
                   segment_s: tuple[float, float] = PUMP_SEGMENT_S) -> dict[str, dict[str, float]]:
    """The α peak of each gyroscopic band over the ambient noise [dB], from a record of the sensor readings:
    α = (y_sA − y_sB)/(l_sA + l_sB) (mean removed), Welch PSD (Hann segments of ``segment_s``, 50 % overlap), in the
    band of amb_controller.cross_feedback.mode_bands at ``speed_hz``: 10·log10(max PSD / median PSD), the peak over
    the band's own floor (0 dB: nothing stands out of the noise; a spectrum of white noise alone gives a few dB,
    the spread of its averaged periodogram)."""
    from amb_controller.cross_feedback import mode_bands
    from amb_controller.speed_estimation import tilt_from_displacement
    alpha, _ = tilt_from_displacement(profile, displacement_m)
    alpha = alpha - np.mean(alpha)
    period = profile.control_period_s
    out = {}
    for (mode, (lo, hi)), seg_s in zip(mode_bands(profile, speed_hz).items(), segment_s):
        n = int(round(seg_s / period))
        if alpha.size < n:
            raise ProfileError('pump_level', f'the record ({alpha.size} samples) is shorter than a segment ({n})')
        window = np.hanning(n)
        starts = range(0, alpha.size - n + 1, n // 2)
        psd = np.mean([np.abs(np.fft.rfft(alpha[i:i + n] * window)) ** 2 for i in starts], axis=0)
        f = np.fft.rfftfreq(n, period)
        band = (f >= lo) & (f <= hi)
        k = np.flatnonzero(band)[int(np.argmax(psd[band]))]
        out[mode] = {'freq_hz': float(f[k]), 'db': float(10.0 * math.log10(psd[k] / np.median(psd[band])))}
    return out


@dataclass
class PumpRuns:
    """The pump's runs (module docstring): the rig's twin and the ideal pump, each once, §5.2's run-up."""

    profile: RigProfile
    phases: int = 8                   # unused (the thesis rows' rotations); the same constructor as ValidationRuns
    ramp: tuple[float, float, float] = PUMP_RAMP
    hold_s: float = PUMP_HOLD_S
    truth_file: str = ''
    cache: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self):
        if not self.truth_file:
            self.truth_file = plant_truth_path(default_measurements_path(self.profile.name))
        if not self.truth_file or not os.path.exists(self.truth_file):
            raise ProfileError('plant_truth', f'no such truth file: {self.truth_file}')

    def plant_parameters(self) -> dict:
        from amb_plant.truth import checked_plant_parameters, plant_overrides
        return checked_plant_parameters(self.profile, plant_overrides(self.truth_file))

    def run(self, plant_parameters=None) -> dict:
        """One §5.2 run-up (amb_balancing.speed_ramp.speed_ramp): the paper's estimator (from 0 Hz, not locked: it
        locks during the ramp's start), cross-feedback on, then the switch-off window (the loop without it, from the
        end state, for ``hold_s``)."""
        from amb_balancing.speed_ramp import speed_ramp
        lo, hi, rate = self.ramp
        return speed_ramp(self.profile.name, lo, hi, rate, hold_s=self.hold_s, window_s=self.hold_s,
                          speed_source='estimator', cross_feedback=True, compare_off=True,
                          estimator_params={'method': 'notch'}, log=None,
                          plant_parameters=plant_parameters)

    def lag_budget(self, plant_parameters=None) -> dict:
        """amb_controller.cross_feedback.lag_budget at the end speed for this plant's lags: the loop's 1.5 samples
        (one-sample computation + ZOH) and the plant parameters' eddy lag and anti-alias filter."""
        from amb_controller.cross_feedback import lag_budget
        get = (plant_parameters or {}).get
        return lag_budget(self.profile, float(self.ramp[1]), 1.5 * self.profile.control_period_s,
                          float(get('imperfections.amplifier.eddy_time_constant_s', 0.0)),
                          int(get('imperfections.sensor.lowpass_order', 0)),
                          float(get('imperfections.sensor.lowpass_corner_hz', 0.0)))

    def rows(self, result: dict, suffix: str, plant_parameters=None) -> dict[str, Any]:
        """The rows of one run; ``suffix`` 'rig' (the twin) or 'sim' (the ideal pump, the paper's simulation),
        with what a miss lacks (``note:<id>``) from the run itself and the loop models."""
        speed = float(self.ramp[1])
        budget = self.lag_budget(plant_parameters)
        out: dict[str, Any] = {f'lag_budget.{suffix}': budget}
        out.update({f'pump_estimator.{suffix}': float(result['full_rate_above_50hz']['max_error_hz']),
                    f'pump_touchdowns.{suffix}': float(len(result['touchdowns']))})
        out[f'note:pump_estimator.{suffix}'] = (
            MISSING_PHYSICS['pump_estimator'] if suffix == 'rig' else
            'the paper\'s discrete realisation of eq 11-15 (its step and integration are not given)')
        levels = alpha_level_db(self.profile, result['_record']['tail_displacement_m'], speed)
        unstable = result['stability_at_end']['without']['unstable_modes']
        off = result.get('first_touchdown_after_switch_off_s')
        growth = ', '.join(f'{abs(f):.2f} Hz at {rate:+.2f} 1/s' for f, rate in unstable if f > 0)
        whose = 'the rig\'s loop' if suffix == 'rig' else 'the paper\'s simulated loop (its own Fig 5: Z = 1)'
        for mode in ('nutation', 'precession'):
            out[f'pump_level.{mode}.{suffix}'] = levels[mode]['db']
            with_cf = result['gyroscopic']['with'][mode]
            delay = ' with the ASSUMED 10 kHz loop delay the paper does not model' if suffix == 'sim' else ''
            left = (f'; of the design\'s {budget["margin_deg"]:.1f} deg nutation margin this plant\'s lags leave '
                    f'{budget["remaining_deg"]:.1f}' if mode == 'nutation' else '')
            out[f'note:pump_level.{mode}.{suffix}'] = (
                f'the {mode} mode\'s damping with cross-feedback (nominal discrete loop: {with_cf["mode_hz"]:.2f} Hz '
                f'decaying at {with_cf["mode_rate_per_s"]:.2f} 1/s{delay}{left}) and '
                f'{"the rig" if suffix == "rig" else "the simulation"}\'s noise floor (not given)')
            out[f'pump_change.{mode}.{suffix}'] = None
            landed = f'; the rotor touches down {off:.2f} s after switch-off' if off is not None else ''
            out[f'note:pump_change.{mode}.{suffix}'] = (
                f'what holds {whose} without cross-feedback at 350 Hz: the model\'s has no steady state (nominal '
                f'discrete loop\'s modes growing: {growth or "none"}{landed})')
        out[f'_result.{suffix}'] = result
        return out

    def rig(self) -> dict[str, Any]:
        params = self.plant_parameters()
        return self.rows(self.run(params), 'rig', params)

    def sim(self) -> dict[str, Any]:
        return self.rows(self.run(None), 'sim')


GROUPS = {'s0_peak': 's0', 's0_band': 's0', 's0_phase': 's0_phase', 'pid_ixb': 'experiment',
          'crc_ixb': 'experiment', 'zorc_ixb': 'experiment', 'waveform': 'experiment', 'orbit': None,
          'masses_current': 'masses', 'masses_ixb': 'masses', 'runup_current': 'runup', 'runup_displacement': 'runup',
          'pump_estimator': 'pump', 'pump_touchdowns': 'pump', 'pump_level': 'pump', 'pump_change': 'pump'}
GROUP_RUNS = {'s0': ValidationRuns.s0, 's0_phase': ValidationRuns.s0_phase, 'experiment': ValidationRuns.experiment,
              'masses': ValidationRuns.masses, 'runup': ValidationRuns.runup, 'pump.rig': PumpRuns.rig,
              'pump.sim': PumpRuns.sim}
RUNS_CLASS = {'pump': PumpRuns}          # the runs object of a group (default ValidationRuns)


def _run_group(measurement: Measurement) -> str:
    if measurement.group == 'orbit':
        return 'experiment' if measurement.id == 'orbit.delivered' else 'masses'
    group = GROUPS[measurement.group]
    if group == 'pump':
        return 'pump.sim' if measurement.role == 'paper_sim' else 'pump.rig'
    return group


def validate(profile: RigProfile, measurements: Sequence[Measurement], phases: int = 8, runs=None) -> list[Row]:
    """One Row per measurement, the model's value from the runs (module docstring).  ``runs``: {class: the runs
    object} to use (made here when absent)."""
    runs = {} if runs is None else runs
    rows = []
    for m in measurements:
        group = _run_group(m)
        cls = RUNS_CLASS.get(GROUPS[m.group], ValidationRuns)
        if cls not in runs:
            runs[cls] = cls(profile, phases)
        owner = runs[cls]
        if group not in owner.cache:
            owner.cache[group] = GROUP_RUNS[group](owner)
        value = owner.cache[group].get(m.id)
        row = Row(m, value)
        if not row.passed:
            row.note = owner.cache[group].get(f'note:{m.id}') or (
                MISSING_PHYSICS.get(m.group, '') if value is not None else 'not computed')
        rows.append(row)
    return rows


def _fmt(value, unit: str) -> str:
    if value is None:
        return '–'
    digits = 1 if unit in ('dB', 'deg', 'Hz', 'um') else 2
    if unit == 'count':
        digits = 0
    elif unit == 'Hz' and not isinstance(value, tuple) and abs(value) < 10.0:
        digits = 2
    if isinstance(value, tuple):
        return f'{value[0]:.{digits}f} … {value[1]:.{digits}f}'
    return f'{value:.{digits}f}'


def markdown(rows: Sequence[Row], title: str = '', note: str = '') -> str:
    """The table: row, figure, rig, model, tolerance, role, verdict, what a miss lacks; ``note`` below it."""
    lines = [title] if title else []
    lines += ['| row | source | rig | model | tolerance | role | verdict | missing physics |',
              '| --- | --- | --- | --- | --- | --- | --- | --- |']
    for r in rows:
        m = r.measurement
        tol = f'{100 * m.tolerance:g} %' if m.relative else f'{m.tolerance:g} {m.unit}'
        lines.append(f'| {m.quantity} | {m.figure} | {_fmt(m.value, m.unit)} {m.unit} | {_fmt(r.model, m.unit)} '
                     f'{m.unit} | {tol} | {m.role} | {"ok" if r.passed else "MISS"} | {r.note} |')
    lines.append('')
    counts = []
    for role in ROLES:
        these = [r for r in rows if r.measurement.role == role]
        if these:
            counts.append(f'{role.replace("_", " ")} rows within tolerance: {sum(r.passed for r in these)} of '
                          f'{len(these)}')
    lines.append('; '.join(counts))
    if note:
        lines += ['', note]
    return '\n'.join(lines)


def as_json(rows: Sequence[Row]) -> list[dict[str, Any]]:
    return [{'id': r.measurement.id, 'figure': r.measurement.figure, 'quantity': r.measurement.quantity,
             'unit': r.measurement.unit, 'rig': r.measurement.value, 'model': r.model,
             'tolerance': r.measurement.tolerance, 'relative_tolerance': r.measurement.relative,
             'role': r.measurement.role, 'passed': r.passed, 'missing_physics': r.note} for r in rows]
