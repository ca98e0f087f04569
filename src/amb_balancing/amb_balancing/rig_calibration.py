"""Calibrating the simulated rig against measurements (ROS-free core of ``calibrate_rig``).

Honest system identification: a declared list of free parameters, each a physical quantity with a declared range,
is fitted to a declared list of measurements, and nothing else; the residual of every measurement, each fitted value
with its 1σ from the fit's Jacobian and the correlation matrix are reported.  A parameter the declared data cannot
identify (more free parameters than measurements, or a Jacobian whose columns are dependent) is refused with that
reason.  Predictions made afterwards (the validation table, amb_balancing.validation) are never fed in.

Free parameters (``FREE_FAMILIES``, each per channel ``<family>.<ch>`` or the whole family by its name):

* ``command_delay`` [s], 0–1 ms: the loop latency of each channel, i.e. the controller's computation and PWM-update
  delay plus what the amplifier adds beyond its first-order bandwidth (plant
  ``imperfections.amplifier.command_delay_s``).  The thesis gives no latency; a DSP loop at 12.5 kHz has at least
  one period (80 µs).  It moves the S0 peaks by phase lag, as the rig's 70–100 Hz peaks and the ~0° S0 phase at
  250 Hz (Table 4.1) need, where a gain change alone cannot.
* ``bias_current`` [A], 0.5–1.5 × nominal: the bias of each magnet pair (plant ``truth.bias_current_a``,
  ``truth.axial_bias_current_a``); k_i and k_x move together as in a real magnet (amb_plant.truth).
* ``sensor_gain`` [1], 0.5–1.5: the probe gain of each channel relative to the nominal 20 V/mm (§5.1).
* ``amplifier_bandwidth`` [Hz], 300–5000 Hz: the current loop's small-signal bandwidth (one value; the thesis
  prints only G_w(s)).
* ``disturbance``: the rig's unbalance and sensor-track runout of the 250 Hz test (mass scale and runout
  amplitudes of orders 3, 5, 7; :func:`fit_disturbances`), which set the PID-only harmonics.
* any other plant key (``truth.*``, ``imperfections.*``) as ``KEY[index]`` with a range declared
  ``--range KEY=LO:HI`` (refused without one).

Measurements (thesis = seed 000):

* ``s0_peak.<ch>``: the output-sensitivity peaks of §5.3 (text under Table 5.3): radial 8.0, 10.1, 11.0,
  10.8 dB, axial 13.3 dB, printed to 0.1 dB (σ = 0.1/√12 dB, the rounding).  The thesis does not say which
  radial channel has which value; they are taken in its table's order xa, xb, ya, yb (ASSUMED).  Or measured S0
  curves of one's own rig: the peaks of a ``sensitivity_sweep --json`` file.
* ``pid_ixb.<h>x``: i_xB at 1×/3×/5×/7× with PID only at 250 Hz (Fig 3.10a): 2.8, −12.5, −15.8, −14.7 dB on the
  thesis' scale (amb_balancing.thesis_chain: 1000 samples at 12.5 kHz, 20·log10(2·amplitude / 1 A)).

S0 (thesis eq 3.6 and §5.3) is the transfer function from the position reference to the position error,
S = (I + M·P·D·G_c)⁻¹ per channel: a sine added to the reference (or, the same thing, to the error the PID reads)
and the error read back, which is what §5 measures and ``sensitivity_sweep`` does.  The model is the TRUE plant's
small-signal loop: the plant's discretisation (amb_plant.plant_model.PlantModel: eddy lag, bending mode, true
stiffness), the sensor chain M = diag(gain·H_f) (anti-alias filter, true gain), the command delay D (amb_plant.
imperfections.command_delay_weights), the back-EMF as a state feedback on the command (:func:`back_emf_feedback`)
and the nominal PID.  With the ideal plant it is exactly
amb_controller.loop_model's S0 (tested), and ``sensitivity_sweep --in-process`` measures it on the simulated rig.
"""
from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
import scipy.optimize
import scipy.signal

from amb_common.channels import CHANNELS, RADIAL_CHANNELS
from amb_common.profiles import ProfileError, RigProfile
from amb_controller.loop_model import FilterSpec, LoopModel, filter_response
from amb_controller.suppression_analysis import exact_gain_bound
from amb_controller.pid import pid_coefficients
from amb_plant.imperfections import command_delay_weights
from amb_plant.simulator import PlantSimulator
from amb_plant.truth import plant_parameters_of
from amb_balancing.thesis_chain import amplitude_of_thesis_db

__all__ = ['plant_parameters_of', 'true_s0', 'true_s0_peaks', 'true_loop', 'stability_bounds', 'S0Model',
           'FreeParameter', 'declared_parameters', 'fit_s0_peaks', 'ParameterFit', 'peaks_from_sweep_json',
           'pid_harmonics', 'fit_disturbances', 'load_compare_document', 'config_path']

THESIS_S0_PEAKS_DB = {'xa': 8.0, 'xb': 10.1, 'ya': 11.0, 'yb': 10.8, 'z': 13.3}
THESIS_PID_IXB_DB = {1: 2.8, 3: -12.5, 5: -15.8, 7: -14.7}


def command_delays(plant: PlantSimulator) -> list[tuple[int, float]]:
    """(d, α) per channel of the plant's command delay (amb_plant.imperfections.command_delay_weights)."""
    amp = plant.imperfections.amplifier
    delays = np.asarray(getattr(amp, 'command_delay_s', np.zeros(5)), dtype=float)
    return [command_delay_weights(float(t), plant.period_s, plant.profile.amplifier_bandwidth_hz) for t in delays]


def back_emf_feedback(plant: PlantSimulator, speed_rad_s: float) -> np.ndarray | None:
    """K (5 × n) of the back-EMF as a state feedback on the amplifier command, or None without it: the coil sees
    e = k_i·ẋ_b held over the step (amb_plant.imperfections), which the unsaturated current loop turns into the
    command c − e/(L·ω_a), so u_eff = c − K·x with K = diag(k_i/(L·ω_a))·C_b·A (ẋ_b = C_b·A·x)."""
    amp = plant.imperfections.amplifier
    if amp is None or not getattr(amp, 'back_emf', False):
        return None
    a_c, _ = plant.model.continuous_matrices(speed_rad_s)
    k_i = np.array([*plant.truth.current_stiffness_n_per_a, plant.profile.axial_current_stiffness_n_per_a])
    omega_a = 2.0 * math.pi * plant.profile.amplifier_bandwidth_hz
    return (k_i / (amp.inductance_h * omega_a))[:, None] * (plant.model.bearing_output @ a_c)


def delay_response(z: np.ndarray, d: int, alpha: float) -> np.ndarray:
    """D(z) = z^−d·((1 − α) + α·z⁻¹): the equivalent command of a delay (d, α) (amb_plant.imperfections)."""
    return z ** (-d) * ((1.0 - alpha) + alpha / z)


class S0Model:
    """The simulated plant's linear loop under the nominal PID (module docstring), built once per parameter set."""

    def __init__(self, profile: RigProfile, plant_parameters: Mapping[str, Any] | None, speed_hz: float = 0.0):
        plant = PlantSimulator(profile, plant_parameters=plant_parameters, initial_state='centred')
        model = plant.model
        disc = model.discretise(2.0 * math.pi * speed_hz)
        self.a, self.b, self.c = disc.ad, disc.bd[:, :5], model.sensor_output
        emf = back_emf_feedback(plant, 2.0 * math.pi * speed_hz)
        if emf is not None:
            self.a = self.a - self.b @ emf
        self.period_s = profile.control_period_s
        self.fs = profile.control_rate_hz
        self.radial_pid = pid_coefficients(profile.radial_pid, profile.control_rate_hz)
        self.axial_pid = pid_coefficients(profile.axial_pid, profile.control_rate_hz)
        self.gain = plant.truth.sensor_gain
        filt = plant.imperfections.sensor_filter
        self.filter = None if filt is None else scipy.signal.butter(filt.order, filt.corner_hz, fs=self.fs)
        self.delays = command_delays(plant)

    def response(self, freqs_hz) -> np.ndarray:
        """S0_ii (n × 5 complex) at ``freqs_hz``."""
        freqs = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
        z = np.exp(2j * math.pi * freqs * self.period_s)
        gc = np.empty((z.size, 5), complex)
        gc[:, :4] = filter_response(*self.radial_pid, z)[:, None]
        gc[:, 4] = filter_response(*self.axial_pid, z)
        for ch, (d, alpha) in enumerate(self.delays):
            if d or alpha:
                gc[:, ch] *= delay_response(z, d, alpha)
        chain = np.ones((z.size, 5), complex) * self.gain[None, :]
        if self.filter is not None:
            chain *= scipy.signal.freqz(*self.filter, worN=freqs, fs=self.fs)[1][:, None]
        eye = np.eye(self.a.shape[0])
        out = np.empty((z.size, 5), complex)
        for k, zz in enumerate(z):
            p = self.c @ np.linalg.solve(zz * eye - self.a, self.b)
            loop = chain[k][:, None] * p * gc[k][None, :]
            out[k] = np.diagonal(np.linalg.inv(np.eye(5) + loop))
        return out

    def peaks(self, f_max_hz: float = 2000.0, n_points: int = 300) -> dict[str, tuple[float, float]]:
        """{channel: (peak dB, peak Hz)}: a log grid, then a bounded 1-D maximisation around each grid maximum (so
        the peak is a smooth function of the parameters, as the fit's Jacobian needs)."""
        f = np.geomspace(5.0, f_max_hz, n_points)
        mag = np.abs(self.response(f))
        out = {}
        for ch, name in enumerate(CHANNELS):
            k = int(np.argmax(mag[:, ch]))
            lo, hi = f[max(k - 1, 0)], f[min(k + 1, f.size - 1)]
            best = scipy.optimize.minimize_scalar(lambda x, ch=ch: -abs(self.response([x])[0, ch]), bounds=(lo, hi),
                                                  method='bounded', options={'xatol': 1e-4 * lo})
            out[name] = (float(20.0 * np.log10(-best.fun)), float(best.x))
        return out


def true_s0(profile: RigProfile, plant_parameters: Mapping[str, Any] | None, freqs_hz,
            speed_hz: float = 0.0) -> np.ndarray:
    """S0_ii (n × 5 complex) of the simulated plant's linear loop (module docstring) under the nominal PID."""
    return S0Model(profile, plant_parameters, speed_hz).response(freqs_hz)


def delayed_inputs(ad: np.ndarray, bd: np.ndarray, delays: list[tuple[int, float]]):
    """The plant x+ = A·x + B·u_eff with u_eff,ch = (1 − α)·c_{k−d} + α·c_{k−d−1} (:func:`delay_response`) as one
    LTI system in the commands c: the state gains, per channel, a register of c_{k−1} … c_{k−D}.
    Returns (A', B', n_extra)."""
    n, m = bd.shape
    depth = max(d for d, _ in delays) + 1
    if all(d == 0 and alpha == 0.0 for d, alpha in delays):
        return ad, bd, 0
    big_a = np.zeros((n + m * depth, n + m * depth))
    big_b = np.zeros((n + m * depth, m))
    big_a[:n, :n] = ad
    for ch, (d, alpha) in enumerate(delays):
        reg = n + ch * depth                       # reg + j − 1 holds c_{k−j}
        for lag, weight in ((d, 1.0 - alpha), (d + 1, alpha)):
            if weight == 0.0:
                continue
            if lag == 0:
                big_b[:n, ch] += weight * bd[:, ch]
            else:
                big_a[:n, reg + lag - 1] += weight * bd[:, ch]
        big_b[reg, ch] = 1.0
        for j in range(1, depth):
            big_a[reg + j, reg + j - 1] = 1.0
    return big_a, big_b, m * depth


def true_loop(profile: RigProfile, plant_parameters, speed_hz: float) -> LoopModel:
    """The nominal PID's LoopModel with its plant replaced by the simulated plant's radial part (eddy lag,
    bending mode, true stiffness, command delay, anti-alias filter states, true gain), for the exact closed-loop
    bounds."""
    loop = LoopModel(profile, speed_hz)
    plant = PlantSimulator(profile, plant_parameters=plant_parameters, initial_state='centred')
    model = plant.model
    disc = model.discretise(2.0 * math.pi * speed_hz)
    axial = {12, 13, 14}
    if model.extended and model.eddy_index is not None:
        axial.add(int(model.force_current[4]))
    idx = [i for i in range(model.n_states) if i not in axial]
    ad = disc.ad[np.ix_(idx, idx)]
    bd = disc.bd[np.ix_(idx, range(4))]
    c = model.sensor_output[:4][:, idx]
    emf = back_emf_feedback(plant, 2.0 * math.pi * speed_hz)
    if emf is not None:
        ad = ad - bd @ emf[:4][:, idx]
    ad, bd, extra = delayed_inputs(ad, bd, command_delays(plant)[:4])
    c = np.hstack([c, np.zeros((4, extra))])
    gain = plant.truth.sensor_gain[:4]
    filt = plant.imperfections.sensor_filter
    if filt is not None:
        # the filter in series per channel: x_f+ = A_f x_f + B_f·(C x), reading = g·(C_f x_f + D_f·C x)
        af, bf, cf, df = filt.state_space()
        m, n = af.shape[0], ad.shape[0]
        big = np.zeros((n + 4 * m, n + 4 * m))
        big[:n, :n] = ad
        c_out = np.zeros((4, n + 4 * m))
        for ch in range(4):
            o = n + ch * m
            big[o:o + m, o:o + m] = af
            big[o:o + m, :n] = np.outer(bf, c[ch])
            c_out[ch, :n] = df * c[ch]
            c_out[ch, o:o + m] = cf
        ad = big
        bd = np.vstack([bd, np.zeros((4 * m, 4))])
        c = c_out
    loop.ad, loop.bd, loop.c_sensor = ad, bd, gain[:, None] * c
    return loop


def stability_bounds(profile: RigProfile, plant_parameters, speed_hz: float,
                     gains: Mapping[str, float]) -> dict[str, dict[str, float]]:
    """Per method (``crc``, ``zorc``): the exact gain bound on the nominal model (what the controller
    enforces), on the simulated rig's loop, the gain used and the margin bound/gain on the rig."""
    nominal, true = LoopModel(profile, speed_hz), true_loop(profile, plant_parameters, speed_hz)
    out = {}
    for method, gain in gains.items():
        spec = FilterSpec(method, float(gain), speed_hz, profile.control_rate_hz, 0)
        b_nom, b_true = exact_gain_bound(nominal, spec), exact_gain_bound(true, spec)
        out[method] = {'gain': float(gain), 'nominal_bound': b_nom, 'rig_bound': b_true,
                       'rig_margin': b_true / float(gain), 'rig_spectral_radius': true.spectral_radius(spec)}
    return out


def true_s0_peaks(profile: RigProfile, plant_parameters, f_max_hz: float = 2000.0,
                  n_points: int = 300) -> dict[str, tuple[float, float]]:
    """{channel: (peak dB, peak Hz)} of :func:`true_s0` (:meth:`S0Model.peaks`); ``plant_parameters`` None: the
    profile as calibrated (its own parameters and truth file)."""
    if plant_parameters is None:
        plant_parameters = plant_parameters_of(profile)
    return S0Model(profile, plant_parameters).peaks(f_max_hz, n_points)


# ------------------------------------------------------------------ declared free parameters
THESIS_PEAK_BAND_HZ = (70.0, 100.0)
S0_RESOLUTION_DB = 0.1 / math.sqrt(12.0)       # the thesis prints S0 peaks to 0.1 dB: σ of the rounding


@dataclass(frozen=True)
class FreeParameter:
    """One declared free parameter: a plant key (an element of it when ``index`` is set), its unit, range and
    the physical quantity it is."""

    name: str
    key: str
    index: int | None
    unit: str
    bounds: tuple[float, float]
    start: float
    what: str
    size: int = 5                # elements of the plant key's vector (when ``index`` is set)
    fill: float = 0.0            # their value where the plant parameters do not give the key

    def plant_value(self, current: Any, value: float) -> Any:
        """The plant key's new value: ``value`` at ``index`` of the current vector (or ``fill`` × size)."""
        if self.index is None:
            return float(value)
        if current is None:
            current = [self.fill] * self.size
        values = [float(v) for v in (current if isinstance(current, (list, tuple)) else [current] * self.size)]
        values[self.index] = float(value)
        return values


def _family(profile: RigProfile, family: str) -> list[FreeParameter]:
    """The declared free parameters of ``family`` (module docstring), one per channel where per channel."""
    from amb_plant.truth import nominal_magnets
    radial, axial = nominal_magnets(profile)
    if family == 'command_delay':
        return [FreeParameter(f'command_delay.{ch}', 'imperfections.amplifier.command_delay_s', k, 's',
                              (0.0, 1e-3), 1e-4, 'loop latency (computation, PWM update, amplifier dead time)',
                              5, 0.0)
                for k, ch in enumerate(CHANNELS)]
    if family == 'bias_current':
        out = [FreeParameter(f'bias_current.{ch}', 'truth.bias_current_a', k, 'A',
                             (0.5 * radial.bias_current_a, 1.5 * radial.bias_current_a), radial.bias_current_a,
                             'magnet bias current (k_i ∝ i0, k_x ∝ i0²)', 4, radial.bias_current_a)
               for k, ch in enumerate(RADIAL_CHANNELS)]
        out.append(FreeParameter('bias_current.z', 'truth.axial_bias_current_a', None, 'A',
                                 (0.5 * axial.bias_current_a, 1.5 * axial.bias_current_a), axial.bias_current_a,
                                 'axial magnet bias current'))
        return out
    if family == 'sensor_gain':
        return [FreeParameter(f'sensor_gain.{ch}', 'truth.sensor_gain', k, '1', (0.5, 1.5), 1.0,
                              'probe gain / nominal 20 V/mm', 5, 1.0) for k, ch in enumerate(CHANNELS)]
    if family == 'amplifier_bandwidth':
        return [FreeParameter('amplifier_bandwidth', 'truth.amplifier_bandwidth_hz', None, 'Hz', (300.0, 5000.0),
                              profile.amplifier_bandwidth_hz, 'current-loop small-signal bandwidth')]
    raise ProfileError('--free', f'unknown free parameter {family!r} (declared: {FREE_FAMILIES + ("disturbance",)})')


FREE_FAMILIES = ('command_delay', 'bias_current', 'sensor_gain', 'amplifier_bandwidth')
_INDEXED = re.compile(r'^(?P<key>(truth|imperfections)\.[a-z0-9_.]+?)(\[(?P<index>\d)\])?$')


def declared_parameters(profile: RigProfile, names, ranges: Mapping[str, tuple[float, float]] | None = None
                        ) -> list[FreeParameter]:
    """The FreeParameters of ``names``: a family (all its channels), ``family.<ch>``, or a plant key ``KEY`` /
    ``KEY[i]`` whose range ``ranges[name]`` must be declared.  ``ranges`` also narrows a family's declared range."""
    ranges = dict(ranges or {})
    out: list[FreeParameter] = []
    for name in names:
        family, _, channel = name.partition('.')
        if family in FREE_FAMILIES:
            members = _family(profile, family)
            if channel:
                members = [m for m in members if m.name == name]
                if not members:
                    raise ProfileError('--free', f'{name!r}: {family} has no channel {channel!r}')
            out.extend(members)
            continue
        match = _INDEXED.match(name)
        if not match:
            raise ProfileError('--free', f'unknown free parameter {name!r} (declared: {FREE_FAMILIES}, '
                               'disturbance, or a truth.*/imperfections.* key with --range)')
        if name not in ranges:
            raise ProfileError('--free', f'{name!r} has no declared range: give --range {name}=LO:HI')
        lo, hi = ranges[name]
        index = match.group('index')
        out.append(FreeParameter(name, match.group('key'), None if index is None else int(index), '?', (lo, hi),
                                 0.5 * (lo + hi), 'user-declared'))
    for parameter in list(out):
        if parameter.name in ranges and parameter.what != 'user-declared':
            lo, hi = ranges[parameter.name]
            out[out.index(parameter)] = dataclasses.replace(parameter, bounds=(lo, hi),
                                                            start=min(max(parameter.start, lo), hi))
    for parameter in out:
        lo, hi = parameter.bounds
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ProfileError('--range', f'{parameter.name}: range must be LO < HI, got {lo}:{hi}')
    names_seen = [p.name for p in out]
    if len(set(names_seen)) != len(names_seen):
        raise ProfileError('--free', f'a parameter is declared twice: {names_seen}')
    return out


def parameters_with(base: Mapping[str, Any], free: list[FreeParameter], values) -> dict[str, Any]:
    """Plant parameters: ``base`` with each free parameter set to its value."""
    out = dict(base)
    for parameter, value in zip(free, values):
        out[parameter.key] = parameter.plant_value(out.get(parameter.key), value)
    return out


@dataclass
class ParameterFit:
    """A least-squares fit of declared free parameters to declared measurements (module docstring)."""

    free: list[FreeParameter]
    values: np.ndarray
    sigma: np.ndarray                     # 1σ from the Jacobian at the solution and the measurement σ
    correlation: np.ndarray
    measurement_names: list[str]
    targets: np.ndarray
    model: np.ndarray
    measurement_sigma: np.ndarray
    parameters: dict[str, Any]
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def residual(self) -> np.ndarray:
        return self.model - self.targets

    @property
    def rms_residual(self) -> float:
        return float(np.sqrt(np.mean(self.residual ** 2)))


def identifiability(free: list[FreeParameter], jacobian: np.ndarray, measurement_names: list[str]) -> None:
    """Refuse (ProfileError) what the declared data cannot identify: more free parameters than measurements, a
    parameter the measurements do not see, or dependent Jacobian columns (naming the parameter most in the
    null direction)."""
    n_meas, n_free = jacobian.shape
    if n_free > n_meas:
        raise ProfileError('--free', f'{n_free} free parameters ({", ".join(p.name for p in free)}) cannot be '
                           f'identified from {n_meas} measurements ({", ".join(measurement_names)})')
    scaled = jacobian * np.array([p.bounds[1] - p.bounds[0] for p in free])[None, :]
    norms = np.linalg.norm(scaled, axis=0)
    for parameter, norm in zip(free, norms):
        if norm < 1e-9 * max(norms.max(), 1e-300):
            raise ProfileError('--free', f'{parameter.name} cannot be identified: the declared measurements do '
                               'not depend on it')
    _, sv, vt = np.linalg.svd(scaled / norms[None, :])
    if sv[-1] < 1e-6 * sv[0]:
        worst = free[int(np.argmax(np.abs(vt[-1])))]
        raise ProfileError('--free', f'{worst.name} cannot be identified: its effect on the declared measurements '
                           f'is a combination of the others\' (Jacobian condition {sv[0] / sv[-1]:.1e})')


def _jacobian(func, x: np.ndarray, free: list[FreeParameter]) -> np.ndarray:
    """Central differences, step 1e-4 of each parameter's range (inside the range)."""
    f0 = func(x)
    out = np.empty((f0.size, x.size))
    for j, parameter in enumerate(free):
        lo, hi = parameter.bounds
        h = 1e-4 * (hi - lo)
        up, down = min(x[j] + h, hi), max(x[j] - h, lo)
        xu, xd = x.copy(), x.copy()
        xu[j], xd[j] = up, down
        out[:, j] = (func(xu) - func(xd)) / (up - down)
    return out


def fit_s0_peaks(profile: RigProfile, targets_db: Mapping[str, float], free: list[FreeParameter],
                 base_parameters=None, sigma_db: float = S0_RESOLUTION_DB) -> ParameterFit:
    """Least squares of the S0 peak heights over the declared free parameters (bounded; module docstring)."""
    base = dict(base_parameters or {})
    for ch in targets_db:
        if ch not in CHANNELS:
            raise ProfileError(f's0_peak.{ch}', f'unknown channel (known: {CHANNELS})')
    names = [f's0_peak.{ch}' for ch in targets_db]
    target = np.array([float(v) for v in targets_db.values()])

    def peaks_at(x):
        return S0Model(profile, parameters_with(base, free, x)).peaks()

    def model(x):
        peaks = peaks_at(x)
        return np.array([peaks[ch][0] for ch in targets_db])

    x0 = np.array([p.start for p in free])
    identifiability(free, _jacobian(model, x0, free), names)
    lo = np.array([p.bounds[0] for p in free])
    hi = np.array([p.bounds[1] for p in free])
    result = scipy.optimize.least_squares(lambda x: (model(x) - target) / sigma_db, x0, bounds=(lo, hi),
                                          x_scale=hi - lo, diff_step=1e-4, xtol=1e-10, ftol=1e-10, gtol=1e-10)
    x = result.x
    peaks = peaks_at(x)
    achieved = np.array([peaks[ch][0] for ch in targets_db])
    jac = _jacobian(model, x, free) / sigma_db
    identifiability(free, jac, names)
    cov = np.linalg.pinv(jac.T @ jac)
    sigma = np.sqrt(np.maximum(np.diag(cov), 0.0))
    corr = cov / np.outer(sigma, sigma) if np.all(sigma > 0) else np.full_like(cov, np.nan)
    unreached = [(n, t, a) for n, t, a in zip(names, target, achieved) if abs(a - t) > 10.0 * sigma_db]
    if unreached and len(free) >= len(names):
        name, t, a = unreached[0]
        span = [p.bounds[1] - p.bounds[0] for p in free]
        at_bound = [p.name for p, v, w in zip(free, x, span) if min(v - p.bounds[0], p.bounds[1] - v) < 1e-6 * w]
        bound_note = f'; at its bound: {", ".join(at_bound)}' if at_bound else ''
        raise ProfileError(name, f'target {t:.1f} dB cannot be reached with {", ".join(p.name for p in free)} in '
                           f'their declared ranges (best {a:.2f} dB{bound_note})')
    return ParameterFit(free, x, sigma, corr, names, target, achieved, np.full(target.size, sigma_db),
                        parameters_with(base, free, x), {'peak_hz': {ch: peaks[ch][1] for ch in targets_db}})


def peaks_from_sweep_json(doc: Mapping[str, Any]) -> dict[str, float]:
    """The measured S0 peak of each channel of a ``sensitivity_sweep --json`` result."""
    channels = doc.get('channels') if isinstance(doc, Mapping) else None
    if isinstance(channels, Mapping):
        channels = list(channels.values())
    if not isinstance(channels, list) or not channels:
        raise ProfileError('--s0-json', 'holds no "channels" with measured_peak_db')
    out = {}
    for entry in channels:
        if not isinstance(entry, Mapping) or 'channel' not in entry or 'measured_peak_db' not in entry:
            raise ProfileError('--s0-json', f'a channel entry lacks channel/measured_peak_db: {entry!r:.80}')
        out[str(entry['channel'])] = float(entry['measured_peak_db'])
    return out


# ------------------------------------------------------------------ the 250 Hz PID harmonics (Fig 3.10a)
THESIS_COMPARE_SCENARIO = 'compare_250hz.yaml'


def config_path(name: str) -> str:
    """A file of amb_balancing's config/ (source tree, else the package's share directory)."""
    import os
    here = os.path.normpath(os.path.join(os.path.dirname(os.path.realpath(__file__)), os.pardir, 'config'))
    if os.path.isdir(here):
        return os.path.join(here, name)
    from ament_index_python.packages import get_package_share_directory
    return os.path.join(get_package_share_directory('amb_balancing'), 'config', name)


def load_compare_document(path: str | None = None) -> dict[str, Any]:
    """The 250 Hz compare scenario (compare_suppression's schema), validated by amb_common.scenario."""
    from amb_common.profiles import load_yaml
    from amb_common.scenario import load_scenario
    path = path or config_path(THESIS_COMPARE_SCENARIO)
    load_scenario(path, extensions=('compare', 'thesis'))
    return load_yaml(path)


def pid_harmonics(profile: RigProfile, plant_parameters, document: Mapping[str, Any]) -> np.ndarray:
    """Complex amplitudes of the compare channel's measured current at the compare harmonics of the set speed, PID
    only, in-process, as the thesis measured them (amb_balancing.thesis_chain: the last 1000 samples)."""
    from amb_balancing import thesis_chain as chain
    from amb_balancing.closed_loop import run_closed_loop
    from amb_common.scenario import disturbances_from_mapping
    from amb_controller.core import ControllerCore

    sc = document['scenario']
    cmp = sc.get('compare', {}) or {}
    plant = PlantSimulator(profile, disturbances_from_mapping(sc['disturbances'], profile), seed=sc.get('seed', 0),
                           initial_state=sc.get('initial_state', 'centred'), plant_parameters=plant_parameters)
    n = int(round(float(sc['duration_s']) * profile.control_rate_hz))
    rec = run_closed_loop(plant, ControllerCore(profile), n)
    set_speed_hz = float(sc['disturbances']['speed']['speeds_hz'][-1])
    orders = tuple(cmp.get('harmonics', (1, 3, 5, 7)))
    i = rec.currents_a[:, CHANNELS.index(cmp.get('channel', 'xb'))]
    return chain.tone_amplitudes(i, profile.control_rate_hz, [h * set_speed_hz for h in orders])


def fit_disturbances(profile: RigProfile, plant_parameters, document: Mapping[str, Any],
                     targets_db: Mapping[int, float] = THESIS_PID_IXB_DB, passes: int = 2) -> dict[str, Any]:
    """Free: the mass scale and the runout amplitude of each order h ≥ 3 (every plane alike), to the PID harmonics
    on the thesis' dB scale (amb_balancing.thesis_chain).  Superposition
    (the PID loop is linear away from saturation): a run with the masses only and one with the runout only
    give the phasors a, b at each harmonic; order h's runout is scaled to |target|/|a_h + b_h|, and the mass
    scale s solves |s·a_1 + b_1| = target_1.  Repeated ``passes`` times (the nonlinear force and noise leave
    a little).  Returns a new document."""
    import copy
    doc = copy.deepcopy(dict(document))
    sc = doc['scenario']
    orders = list((sc.get('compare', {}) or {}).get('harmonics', (1, 3, 5, 7)))
    for _ in range(passes):
        dist = sc['disturbances']
        only_masses = copy.deepcopy(doc)
        only_masses['scenario']['disturbances'] = dict(dist, runout=[])
        only_runout = copy.deepcopy(doc)
        only_runout['scenario']['disturbances'] = dict(dist, masses=[])
        a = pid_harmonics(profile, plant_parameters, only_masses)
        b = pid_harmonics(profile, plant_parameters, only_runout)
        runout = [dict(r) for r in dist.get('runout', []) or []]
        for k, order in enumerate(orders):
            if order == 1 or order not in targets_db:
                continue
            scale = float(amplitude_of_thesis_db(targets_db[order]) / abs(a[k] + b[k]))
            for r in runout:
                if int(r['order']) == order:
                    r['amplitude_m'] = float(r['amplitude_m']) * scale
        k1 = orders.index(1)
        target = amplitude_of_thesis_db(targets_db[1])
        qa, qb = abs(a[k1]) ** 2, 2.0 * (a[k1] * np.conj(b[k1])).real
        qc = abs(b[k1]) ** 2 - target ** 2
        disc = qb * qb - 4.0 * qa * qc
        if qa == 0.0 or disc < 0.0:
            raise ProfileError('pid_ixb.1x', f'{targets_db[1]} dB cannot be reached by scaling the masses')
        s = float((-qb + math.sqrt(disc)) / (2.0 * qa))
        masses = [dict(m, mass_kg=float(m['mass_kg']) * s) for m in dist.get('masses', []) or []]
        sc['disturbances'] = dict(dist, masses=masses, runout=runout)
    return doc
