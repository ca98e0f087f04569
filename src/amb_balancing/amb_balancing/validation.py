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

The rotor's own residual unbalance (what the 250 Hz calibration fitted) sits at a phase nobody knows relative to the
added masses.  Rows with added or correction masses are therefore computed for ``phases`` rotations of the residual
and the model's value is the range over them; such a row passes when the rig's value is within tolerance of it.
A band value [lo, hi] passes when the model lies within tolerance of the band.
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

ROLES = ('fitted', 'predicted')
THESIS_ADDED_MASSES = (('A', 596e-6, -140.0), ('B', 559e-6, -125.0))          # Table 4.2, added
THESIS_IDENTIFIED_MASSES = (('A', 648e-6, -148.0), ('B', 646e-6, -128.0))     # Table 4.2, identified (ZORC)
HOLE_PITCH_DEG = 10.0                                                           # §4.4: 36 holes
RUNUP_HZ = (10.0, 250.0)
RUNUP_RATE_HZ_S = 40.0
# what a missing row lacks, by group (named in the table when a row misses)
MISSING_PHYSICS = {
    's0_band': 'the loop phase between 70 and 100 Hz beyond the latency fitted to the peak heights',
    's0_phase': 'the latency split between channels (the thesis does not say which channel has which S0 peak)',
    'waveform': 'the non-synchronous current (amplifier ripple, current-sensor noise) and the runout spectrum',
    'crc_ixb': 'the CRC timing and low-pass as the rig realised them',
    'zorc_ixb': 'the delay line\'s mismatch to the rotor (drive speed error, angle sensing) and the rig\'s noise '
                'floor',
    'orbit': 'the rotor\'s own unbalance and the correction radius (ASSUMED)',
    'masses_current': 'the correction radius (ASSUMED) and the rotor\'s own unbalance',
    'masses_ixb': 'the correction radius (ASSUMED) and the 1x sensor runout (ASSUMED)',
    'runup_current': 'the 1x sensor runout (ASSUMED 5 um; at 10 Hz the rig reads 80-120 um) and the correction '
                     'radius',
    'runup_displacement': 'the 1x sensor runout (ASSUMED 5 um; at 10 Hz the rig reads 80-120 um)',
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

    def experiment(self) -> dict[str, Any]:
        out = {}
        for method in ('pid', 'crc', 'zorc'):
            rec = self._record(method)
            tones = self._tones_db(rec, self.scenario.compare.channel)
            for h, v in zip((1, 3, 5, 7), tones):
                out[f'{method}_ixb.{h}x'] = v
            out[f'waveform.{method}'] = chain.waveform_amplitude(rec.currents_a[:, CHANNELS.index('xb')])
            if method == 'pid':
                out['orbit.delivered'] = 1e6 * max(chain.waveform_amplitude(rec.displacement_m[:, k])
                                                   for k in range(4))
        return out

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


GROUPS = {'s0_peak': 's0', 's0_band': 's0', 's0_phase': 's0_phase', 'pid_ixb': 'experiment',
          'crc_ixb': 'experiment', 'zorc_ixb': 'experiment', 'waveform': 'experiment', 'orbit': None,
          'masses_current': 'masses', 'masses_ixb': 'masses', 'runup_current': 'runup', 'runup_displacement': 'runup'}
GROUP_RUNS = {'s0': ValidationRuns.s0, 's0_phase': ValidationRuns.s0_phase, 'experiment': ValidationRuns.experiment,
              'masses': ValidationRuns.masses, 'runup': ValidationRuns.runup}


def _run_group(measurement: Measurement) -> str:
    if measurement.group == 'orbit':
        return 'experiment' if measurement.id == 'orbit.delivered' else 'masses'
    return GROUPS[measurement.group]


def validate(profile: RigProfile, measurements: Sequence[Measurement], phases: int = 8) -> list[Row]:
    """One Row per measurement, the model's value from the runs (module docstring)."""
    runs = ValidationRuns(profile, phases)
    rows = []
    for m in measurements:
        group = _run_group(m)
        if group not in runs.cache:
            runs.cache[group] = GROUP_RUNS[group](runs)
        value = runs.cache[group].get(m.id)
        row = Row(m, value)
        if not row.passed:
            row.note = MISSING_PHYSICS.get(m.group, '') if value is not None else 'not computed'
        rows.append(row)
    return rows


def _fmt(value, unit: str) -> str:
    if value is None:
        return '–'
    digits = 1 if unit in ('dB', 'deg', 'Hz', 'um') else 2
    if isinstance(value, tuple):
        return f'{value[0]:.{digits}f} … {value[1]:.{digits}f}'
    return f'{value:.{digits}f}'


def markdown(rows: Sequence[Row], title: str = '') -> str:
    """The table: row, figure, rig, model, tolerance, fitted/predicted, verdict, what a miss lacks."""
    lines = [title] if title else []
    lines += ['| row | thesis | rig | model | tolerance | role | verdict | missing physics |',
              '| --- | --- | --- | --- | --- | --- | --- | --- |']
    for r in rows:
        m = r.measurement
        tol = f'{100 * m.tolerance:g} %' if m.relative else f'{m.tolerance:g} {m.unit}'
        lines.append(f'| {m.quantity} | {m.figure} | {_fmt(m.value, m.unit)} {m.unit} | {_fmt(r.model, m.unit)} '
                     f'{m.unit} | {tol} | {m.role} | {"ok" if r.passed else "MISS"} | {r.note} |')
    fitted = [r for r in rows if r.measurement.role == 'fitted']
    predicted = [r for r in rows if r.measurement.role == 'predicted']
    lines.append('')
    lines.append(f'fitted rows within tolerance: {sum(r.passed for r in fitted)} of {len(fitted)}; predicted rows '
                 f'within tolerance: {sum(r.passed for r in predicted)} of {len(predicted)}')
    return '\n'.join(lines)


def as_json(rows: Sequence[Row]) -> list[dict[str, Any]]:
    return [{'id': r.measurement.id, 'figure': r.measurement.figure, 'quantity': r.measurement.quantity,
             'unit': r.measurement.unit, 'rig': r.measurement.value, 'model': r.model,
             'tolerance': r.measurement.tolerance, 'relative_tolerance': r.measurement.relative,
             'role': r.measurement.role, 'passed': r.passed, 'missing_physics': r.note} for r in rows]
