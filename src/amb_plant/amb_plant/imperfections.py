"""What makes the simulated rig differ from an ideal one: sensor noise and filters, a voltage-limited
amplifier with eddy-current lag, the nonlinear bearing force, drive-speed ripple and jitter, and
non-synchronous disturbance forces (ROS-free).

Every imperfection is a profile (or scenario ``plant:``) parameter under ``imperfections.``; each is OFF
by default, so a profile without the section is the ideal rig the closed-form tests run on.  The
simulator (:mod:`amb_plant.simulator`) reads them with :func:`imperfections_from_parameters`; nothing
in the controllers reads them.  Parameters (flat ROS names; a list is per channel xa, xb, ya, yb, z)::

    imperfections.sensor.noise_rms_m: [5]         white noise rms [m] (default: sensor_noise_m on every channel)
    imperfections.sensor.pink_noise_rms_m: [5]    1/f noise rms [m] over pink_band_hz (default 0)
    imperfections.sensor.pink_band_hz: [lo, hi]   band of the 1/f part (default [1 Hz, Nyquist])
    imperfections.sensor.lowpass_order: 0         Butterworth anti-alias filter order (0 = none)
    imperfections.sensor.lowpass_corner_hz        its -3 dB corner
    imperfections.amplifier.inductance_h: 0       coil inductance L (0 = no voltage limit)
    imperfections.amplifier.supply_voltage_v      DC-link voltage V_s (slew limit (V_s - R|i|)/L)
    imperfections.amplifier.eddy_time_constant_s: 0   first-order lag of the force behind the coil current
    imperfections.amplifier.command_delay_s: [5]  controller computation + PWM-update delay τ (default 0)
    imperfections.amplifier.back_emf: false       motional EMF k_i·ẋ_b in the coil voltage (needs inductance_h)
    imperfections.amplifier.hysteresis_band_a: 0  hysteresis current controller's band h: its ripple (0 = off)
    imperfections.current_sensor.shunt_ohm        the current sensor chain (thesis §5.1, eq 5.2): shunt [Ω],
    imperfections.current_sensor.gain             amplifier stage gain(s) (a number or a list, multiplied) and the
    imperfections.current_sensor.adc_range_v      ADC's ±range [V]; together they must give current_counts_per_a
    imperfections.current_sensor.noise_rms_a: [5] white noise of the current reading [A rms] (default 0)
    imperfections.current_sensor.lowpass_corner_hz: 0   first-order low-pass of the current reading (0 = none)
    imperfections.bearing_force.nonlinear: false  radial force of the magnet pairs over the profile's air_gap_m
    imperfections.bearing_force.axial_nonlinear: false   the same for the axial bearing (axial_air_gap_m)
    imperfections.speed.ripple_fraction: 0        drive-speed ripple amplitude / scheduled speed
    imperfections.speed.ripple_hz                 ripple frequency [Hz]
    imperfections.speed.ripple_phase_deg: 0
    imperfections.speed.jitter_fraction_rms: 0    random speed wander (rms / scheduled speed)
    imperfections.speed.jitter_correlation_s      its correlation time (Ornstein-Uhlenbeck)
    imperfections.speed.steady_error_fraction: 0  the drive's steady speed error δ: the rotor turns at Ω_s·(1 + δ)
    imperfections.forces.frequencies_hz: []       fixed-frequency forces at the bearing planes (base
    imperfections.forces.amplitudes_n: []         excitation seen by the rotor), parallel arrays with
    imperfections.forces.phases_deg: []           phases and channels (xa, xb, ya, yb, z)
    imperfections.forces.channels: []
    imperfections.forces.broadband_rms_n: 0       white force on each radial bearing channel, held per step

Closed forms (each tested in ``test/test_imperfections.py``):

* White noise of rms σ sampled at f_s: one-sided PSD 2σ²/f_s, flat.
* 1/f noise: a sum of first-order (AR(1)) sections with log-spaced corners f_k, three per decade, of
  equal variance: each is a Lorentzian ∝ f_k/(f_k² + f²), and Σ_k over equal steps Δ of ln f_k is
  ≈ (1/Δ)·∫ df_k/(f_k² + f²) = π/(2Δ·f) between the band edges (the exact PSD is
  :meth:`SensorNoise.pink_psd`); the sum's stationary rms is exactly the requested one.
* Anti-alias filter: Butterworth of order n, bilinear with the corner pre-warped, so
  |H(e^{j2πf/f_s})| = 1/√(1 + (tan(πf/f_s)/tan(πf_c/f_s))^{2n}) exactly (and → the analogue
  1/√(1 + (f/f_c)^{2n}) well below Nyquist).
* Amplifier (ASSUMED structure: the thesis gives only G_w(s)): a current loop with integral action whose
  small-signal response is the profile's first order ω_a = 2π·amplifier_bandwidth_hz, i.e. the demanded
  coil voltage is u = L·ω_a·(i_cmd − i) + R·i; the bridge clips u to ±V_s, so L·di/dt = sat(u) − R·i and
  the current slews at (V_s − R·i)/L at most.  :func:`amb_plant.kernels.amplifier_step` integrates that
  exactly over one step: while the demand exceeds ±V_s, i(t) = i_∞ + (i − i_∞)·e^{−R t/L}, i_∞ = ±V_s/R
  (a ramp ±V_s·t/L if R = 0); it leaves saturation where the demand equals ±V_s, at
  i_sw = (L·ω_a·i_cmd ∓ V_s)/(L·ω_a − R), and then relaxes with ω_a.  Eddy currents: the force-producing current
  i_f lags the coil current, τ_e·di_f/dt = i − i_f.
* Command latency τ = (d + f)·T (d an integer, 0 ≤ f < 1, :func:`split_delay`): the command c_k computed from
  sample k reaches the amplifier at t_k + τ, so over step k, [t_k, t_{k+1}), the amplifier sees c_{k−d−1} for
  f·T, then c_{k−d} for (1 − f)·T (commands before the run are 0; the plant keeps a FIFO of the last d + 2).
  The loop is integrated piecewise over the two parts (voltage-limited as above when L > 0) and replaced by the
  equivalent constant command of the whole step (as for the voltage limit).  Without a voltage limit this is exactly
  c_eff = α·c_{k−d−1} + (1 − α)·c_{k−d}, α = e^{−ω_a(1−f)T}·(1 − e^{−ω_a·f·T})/(1 − e^{−ω_a·T})
  (:func:`command_delay_weights`): i_end = c_new + (c_old + (i0 − c_old)·e^{−ω_a f T} − c_new)·e^{−ω_a(1−f)T}
  equals c_eff + (i0 − c_eff)·e^{−ω_a T}.  At the sample instants the delayed response is the undelayed one
  shifted by τ exactly.
* Back-EMF (``amplifier.back_emf``): the rotor moving at ẋ_b in a channel's bearing plane induces
  e = k_i·ẋ_b in that channel's coil (k_i the plant's true current stiffness).  Sign from energy: the k_i·i part
  of the bearing force does mechanical work k_i·i·ẋ_b on the rotor per unit time, which the coil must supply as
  electrical power e·i, so e opposes the drive: L·di/dt = sat(u) − R·i − e, with u = L·ω_a·(i_cmd − i) + R·i
  as above (the loop has no EMF feed-forward).  Unsaturated, di/dt = ω_a·(i_cmd − e/(L·ω_a) − i): the current
  error to a sinusoidal ẋ_b is −(k_i/L)/(jω + ω_a)·ẋ_b; saturated the current relaxes to (±V_s − e)/R, so the
  coil voltage left for the current, ±V_s − e, is smaller and the limit is reached earlier.  e is taken from the
  state at t_k and held over the step (ẋ_b = C_b·A·s, C_b the bearing-plane rows, exact at t_k), so the sampled
  current error is −(1 − e^{−ω_aT})·k_i/(L·ω_a)/(e^{jωT} − e^{−ω_aT})·ẋ_b: against the continuous form 0.06 %
  in magnitude and 4.2° of lag (between ωT/2 and ωT) at 250 Hz with ω_a = 2π·2 kHz, T = 80 µs.
* Hysteresis ripple (thesis §5.1: full-bridge hysteresis amplifiers on the 50 V bus; re-derived here, the
  classical result of hysteresis current control, e.g. Brod & Novotny, IEEE Trans. Ind. Appl. IA-21 (1985)): the
  bridge applies ±V_s (bipolar) and switches when the coil current leaves ±h/2 around the averaged current the
  loop above models.  The ripple r = i − ī obeys L·dr/dt = ±V_s − e_tot, e_tot = R·ī + e + L·dī/dt (what the
  averaged current itself needs), so it rises at (V_s − e_tot)/L for h·L/(V_s − e_tot), falls at (V_s + e_tot)/L
  for h·L/(V_s + e_tot): a triangle of peak h/2, rms h/(2√3), at f_sw = (V_s² − e_tot²)/(2·h·L·V_s) (17.7 kHz for
  50 V, 9.4 mH, 0.15 A at e_tot = 0).  Per step e_tot is taken from the averaged current's step (mean current,
  mean slope (i_end − i0)/T) and the EMF, and the triangle is advanced exactly over T (its phase modulo the
  period, :func:`amb_plant.kernels.ripple_step`); while |e_tot| ≥ V_s the bridge sits on one rail and the ripple
  holds.  It starts at 0, rising.  The ripple is ADDED to what the current sensor samples at t_k, before its
  low-pass, noise and ADC, so it aliases into the measured current spectrum (at |f_sw − n·f_s|) as on the rig;
  the force uses the averaged current: the ripple's force k_i·h/2 at f_sw moves the rotor by about
  k_i·h/(2·m_b·(2π·f_sw)²) ≈ 0.2 nm (67 N/A, 0.15 A, m_b ~ 2 kg, 18 kHz), far below the 0.15 µm ADC step.
* Current sensor (thesis §5.1): the coil current through a shunt R_sh, amplifier stages G_1·G_2·…, into the
  ADC of ±U_r on ``adc_bits``: counts per ampere R_sh·ΠG·(2^(bits−1) − 1)/U_r (eq 5.2: 31 mΩ·8.2·10·32767/10 V =
  8329.4/A, 0.12 mA per count), which must be the profile's current_counts_per_a (the controllers and tools scale
  the counts with it) within 1e-4 (the thesis prints five digits).  The reading is the coil current, through the
  optional low-pass y_k = a·y_{k−1} + (1 − a)·x_k, a = e^{−2π·f_c·T} (matched pole, unit DC gain;
  |H(e^{jωT})| = (1 − a)/|1 − a·e^{−jωT}|), plus white noise of the stated rms from its own seeded stream
  (``default_rng([seed, 4])``), then quantised and clipped as before.
* Bearing force of a differential pair (thesis eq 2.3 before linearisation):
  F = k·[(i0 + i)²/(g0 − x)² − (i0 − i)²/(g0 + x)²]; at the centre ∂F/∂x = 4k·i0²/g0³ = k_x and
  ∂F/∂i = 4k·i0/g0² = k_i, hence i0 = g0·k_x/k_i and k = k_i·g0²/(4·i0).
* Steady speed error, ripple and jitter: Ω(t) = Ω_s(t)·(1 + δ)·(1 + ε(t)), the scheduled angle scaled by (1 + δ)
  (a drive holding the speed to a fraction δ; the set speed is what the controllers may assume),
  ε = a_r·sin(2πf_r·t + φ_r) + ε_j(t), ε_j an Ornstein-Uhlenbeck process; the angle integrates Ω (midpoint rule
  per control step).  At constant Ω_s
  the rotor angle is phase-modulated, θ = Ω_s·t − β·cos(2πf_r·t + φ_r) + const, β = a_r·Ω_s/(2πf_r), so
  a synchronous signal cos θ has side lines at Ω_s ± 2πf_r of relative amplitude J₁(β)/J₀(β).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
import scipy.signal

from amb_common.jit import njit
from amb_common.channels import CHANNELS
from amb_common.node_parameters import IMPERFECTION_KEYS, check_family_names
from amb_common.profiles import ProfileError, RigProfile

PREFIX = 'imperfections.'
TWO_PI = 2.0 * math.pi
KNOWN = set(IMPERFECTION_KEYS)        # the key table: amb_common.node_parameters
MAX_COMMAND_DELAY_S = 0.1             # a longer computation delay is no current loop (and a long FIFO)


# ------------------------------------------------------------------------------ validation helpers
def _num(name: str, raw: Any, source: str, minimum: float | None = None, strict: bool = False) -> float:
    if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw):
        raise ProfileError(name, f'must be a finite number, got {raw!r}', source)
    value = float(raw)
    if minimum is not None and (value < minimum or (strict and value == minimum)):
        raise ProfileError(name, f'must be {">" if strict else ">="} {minimum:g}, got {raw!r}', source)
    return value


def _per_channel(name: str, raw: Any, source: str, default: float) -> np.ndarray:
    if raw is None:
        return np.full(5, default)
    if isinstance(raw, (int, float)) and not isinstance(raw, bool):
        raw = [raw] * 5
    if not isinstance(raw, (list, tuple)) or len(raw) != 5:
        raise ProfileError(name, f'must be a number or a list of 5 (xa, xb, ya, yb, z), got {raw!r}', source)
    return np.array([_num(name, v, source, 0.0) for v in raw])


# ------------------------------------------------------------------------------------- sensors
@dataclass(frozen=True)
class SensorNoise:
    """White plus optional 1/f noise per channel, given as rms in metres (see module docstring)."""

    white_rms_m: np.ndarray
    pink_rms_m: np.ndarray
    pink_band_hz: tuple[float, float]
    sample_rate_hz: float

    @property
    def has_pink(self) -> bool:
        return bool(np.any(self.pink_rms_m > 0.0))

    def pink_sections(self) -> tuple[np.ndarray, np.ndarray]:
        """(pole a_k, input std b_k) of the AR(1) sections giving unit total variance."""
        lo, hi = self.pink_band_hz
        count = max(2, int(math.ceil(3.0 * math.log10(hi / lo))) + 1)
        corners = np.geomspace(lo, hi, count)
        poles = np.exp(-TWO_PI * corners / self.sample_rate_hz)
        # equal variances 1/count; the stationary variance of section k is b_k²/(1 − a_k²)
        input_var = (1.0 - poles ** 2) / count
        return poles, np.sqrt(input_var)

    def pink_psd(self, freq_hz: np.ndarray) -> np.ndarray:
        """Exact one-sided PSD [1/Hz] of the unit-variance 1/f generator (multiply by pink_rms_m²)."""
        poles, b = self.pink_sections()
        z = np.exp(-1j * TWO_PI * np.asarray(freq_hz)[:, None] / self.sample_rate_hz)
        return 2.0 / self.sample_rate_hz * np.sum(b ** 2 / np.abs(1.0 - poles * z) ** 2, axis=1)


@njit
def _pink_section(a, b, drive, state, out):
    """out += the AR(1) section y[n] = a·y[n−1] + b·drive[n, c] (per channel c) from y[−1] = state[c]; state ← the
    last y.  The roundings of scipy.signal.lfilter([b], [1, −a], zi=a·y[−1]): y = a·y⁻ + b·x."""
    rows, channels = drive.shape
    for n in range(rows):           # the channels' recursions side by side (independent chains)
        for c in range(channels):
            y = a * state[c] + b * drive[n, c]
            out[n, c] += y
            state[c] = y


@njit
def pink_sum(poles, gains, drive, state):
    """Σ_k of the AR(1) sections y_k[n] = a_k·y_k[n−1] + b_k·drive[k, n] (per channel), from y_k[−1] = state[k];
    state ← the last y_k (:func:`_pink_section`, k in order)."""
    n_sections, rows, channels = drive.shape
    out = np.zeros((rows, channels))
    for k in range(n_sections):
        _pink_section(poles[k], gains[k], drive[k], state[k], out)
    return out


@njit
def noise_block(rng, pink_rng, rows, white_rms, pink_rms, poles, gains, state):
    """``rng.standard_normal((rows, 5))·white_rms`` plus (``poles`` not empty) ``pink_sum(poles, gains,
    pink_rng.standard_normal((len(poles), rows, 5)), state)·pink_rms``: the same draws from the same generators in
    the same order (numba's Generator is NumPy's algorithm on the same bit generator, which it advances), the same
    roundings, without the (sections, rows, 5) drive array; numba draws normals ~2.5x faster than NumPy's fill here
    (notes/fast.md), and the 1/f part's 11 sections draw 55 normals a step."""
    channels = white_rms.shape[0]
    out = np.empty((rows, channels))
    for n in range(rows):
        for c in range(channels):
            out[n, c] = rng.standard_normal() * white_rms[c]
    n_sections = poles.shape[0]
    if n_sections == 0:
        return out
    pink = np.zeros((rows, channels))
    drive = np.empty((rows, channels))
    for k in range(n_sections):
        for n in range(rows):
            for c in range(channels):
                drive[n, c] = pink_rng.standard_normal()
        _pink_section(poles[k], gains[k], drive, state[k], pink)
    for n in range(rows):
        for c in range(channels):
            out[n, c] = out[n, c] + pink[n, c] * pink_rms[c]
    return out


class NoiseGenerator:
    """Blocks of sensor noise (rows = steps, columns = channels); deterministic for one seed.

    The white part draws ``rng.standard_normal((block, 5))`` exactly as the ideal plant always has, so a
    profile with only ``sensor_noise_m`` gives the same numbers as before; the 1/f part uses its own
    stream (``pink_rng``) and carries its filter state from block to block.
    """

    def __init__(self, noise: SensorNoise, rng: np.random.Generator, pink_rng: np.random.Generator):
        self.noise = noise
        self.rng = rng
        self.pink_rng = pink_rng
        if noise.has_pink:
            self._poles, self._b = noise.pink_sections()
            # start in the stationary distribution, so the rms holds from the first step
            self._pink_state = (pink_rng.standard_normal((self._poles.size, 5))
                                * (self._b / np.sqrt(1.0 - self._poles ** 2))[:, None])
        else:
            self._poles, self._b, self._pink_state = np.zeros(0), np.zeros(0), np.zeros((0, 5))
        self._white_rms = np.ascontiguousarray(noise.white_rms_m, dtype=float)
        self._pink_rms = np.ascontiguousarray(noise.pink_rms_m, dtype=float)

    def block(self, rows: int) -> np.ndarray:
        """The next ``rows`` steps of noise [m] (rows, 5) (:func:`noise_block`)."""
        return noise_block(self.rng, self.pink_rng, rows, self._white_rms, self._pink_rms, self._poles, self._b,
                           self._pink_state)


@dataclass(frozen=True)
class SensorFilter:
    """Butterworth anti-alias low-pass of one order and corner on every channel (bilinear, pre-warped)."""

    order: int
    corner_hz: float
    sample_rate_hz: float

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        b, a = scipy.signal.butter(self.order, self.corner_hz, btype='low', fs=self.sample_rate_hz)
        ad, bd, cd, dd = scipy.signal.tf2ss(b, a)
        return ad, bd[:, 0].copy(), cd[0].copy(), float(dd[0, 0])

    def magnitude(self, freq_hz) -> np.ndarray:
        """Closed form |H(e^{j2πf/f_s})| of the pre-warped bilinear Butterworth."""
        ratio = np.tan(math.pi * np.asarray(freq_hz) / self.sample_rate_hz) / math.tan(
            math.pi * self.corner_hz / self.sample_rate_hz)
        return 1.0 / np.sqrt(1.0 + ratio ** (2 * self.order))


# ----------------------------------------------------------------------------------- amplifier
def split_delay(delay_s: float, period_s: float) -> tuple[int, float]:
    """(d, f) of τ = (d + f)·T, d ≥ 0 an integer, 0 ≤ f < 1 (a ratio within 1e-9 of an integer is that integer)."""
    ratio = delay_s / period_s
    whole = round(ratio)
    if abs(ratio - whole) <= 1e-9 * max(1.0, ratio):
        return int(whole), 0.0
    d = math.floor(ratio)
    return int(d), ratio - d


def command_delay_weights(delay_s: float, period_s: float, bandwidth_hz: float) -> tuple[int, float]:
    """(d, α) of a command delay τ = (d + f)·T through the first-order amplifier ω_a = 2π·bandwidth_hz:
    the constant command equivalent over step k is c_eff = α·c_{k−d−1} + (1 − α)·c_{k−d},
    α = e^{−ω_a(1−f)T}·(1 − e^{−ω_a f T})/(1 − e^{−ω_a T}) (module docstring)."""
    d, f = split_delay(delay_s, period_s)
    w_t = TWO_PI * bandwidth_hz * period_s
    alpha = math.exp(-w_t * (1.0 - f)) * -math.expm1(-w_t * f) / -math.expm1(-w_t)
    return d, alpha


@dataclass(frozen=True)
class Amplifier:
    """Voltage-limited current loop (see module docstring); inductance 0 means no voltage limit."""

    bandwidth_hz: float
    inductance_h: float
    resistance_ohm: float
    supply_voltage_v: float
    eddy_time_constant_s: float
    command_delay_s: np.ndarray = field(default_factory=lambda: np.zeros(5))    # τ per channel xa, xb, ya, yb, z
    back_emf: bool = False
    hysteresis_band_a: float = 0.0

    @property
    def voltage_limited(self) -> bool:
        return self.inductance_h > 0.0

    @property
    def delayed(self) -> bool:
        return bool(np.any(self.command_delay_s > 0.0))

    def slew_limit_a_s(self, current_a: float = 0.0) -> float:
        """Largest |di/dt| the bridge can drive away from zero at current i: (V_s − R·|i|)/L."""
        return (self.supply_voltage_v - self.resistance_ohm * abs(current_a)) / self.inductance_h


def equivalent_command(i0: float, i_end: float, period_s: float, omega_a: float) -> float:
    """The command that makes the linear first-order amplifier end the step at ``i_end``."""
    decay = math.exp(-omega_a * period_s)
    return (i_end - i0 * decay) / (1.0 - decay)


# ------------------------------------------------------------------------------ current sensor
@dataclass(frozen=True)
class CurrentSensor:
    """The current-measurement chain (module docstring): shunt, gains, ADC range; noise and low-pass."""

    noise_rms_a: np.ndarray
    lowpass_corner_hz: float
    sample_rate_hz: float
    shunt_ohm: float = 0.0             # 0: no chain declared (the profile's current_counts_per_a stands alone)
    gains: tuple[float, ...] = ()
    adc_range_v: float = 0.0

    @property
    def noisy(self) -> bool:
        return bool(np.any(self.noise_rms_a > 0.0))

    @property
    def pole(self) -> float:
        """a of the low-pass (0: none)."""
        if self.lowpass_corner_hz == 0.0:
            return 0.0
        return math.exp(-TWO_PI * self.lowpass_corner_hz / self.sample_rate_hz)

    def magnitude(self, freq_hz) -> np.ndarray:
        """|H(e^{jωT})| of the low-pass."""
        a = self.pole
        return (1.0 - a) / np.abs(1.0 - a * np.exp(-1j * TWO_PI * np.asarray(freq_hz) / self.sample_rate_hz))


def chain_counts_per_a(shunt_ohm: float, gains, adc_range_v: float, adc_bits: int) -> float:
    """ADC counts per ampere of a shunt current sensor (thesis eq 5.2): R_sh·ΠG·(2^(bits−1) − 1)/U_r."""
    return shunt_ohm * math.prod(gains) * (2 ** (adc_bits - 1) - 1) / adc_range_v


CHAIN_TOLERANCE = 1e-4      # relative: the thesis prints counts per ampere to five digits (8329.4)


# ------------------------------------------------------------------------------- bearing force
@dataclass(frozen=True)
class BearingForce:
    """Nonlinear force of a differential electromagnet pair matched to k_x and k_i at the centre."""

    air_gap_m: float
    bias_current_a: float
    force_constant: float          # k [N m²/A²]

    @classmethod
    def matched(cls, air_gap_m: float, position_stiffness: float, current_stiffness: float) -> 'BearingForce':
        bias = air_gap_m * position_stiffness / current_stiffness
        return cls(air_gap_m, bias, current_stiffness * air_gap_m ** 2 / (4.0 * bias))

    def force(self, x_m, i_a):
        """F = k·[(i0 + i)²/(g0 − x)² − (i0 − i)²/(g0 + x)²] (positive x and i pull towards +x)."""
        g, i0, k = self.air_gap_m, self.bias_current_a, self.force_constant
        return k * ((i0 + i_a) ** 2 / (g - x_m) ** 2 - (i0 - i_a) ** 2 / (g + x_m) ** 2)

    def stiffness_at(self, x_m: float = 0.0, i_a: float = 0.0) -> tuple[float, float]:
        """(∂F/∂x, ∂F/∂i) at (x, i): 2k·[(i0+i)²/(g0−x)³ + (i0−i)²/(g0+x)³] and
        2k·[(i0+i)/(g0−x)² + (i0−i)/(g0+x)²]; at the centre 4k·i0²/g0³ = k_x and 4k·i0/g0² = k_i (thesis eq 2.3)."""
        g, i0, k = self.air_gap_m, self.bias_current_a, self.force_constant
        k_x = 2.0 * k * ((i0 + i_a) ** 2 / (g - x_m) ** 3 + (i0 - i_a) ** 2 / (g + x_m) ** 3)
        k_i = 2.0 * k * ((i0 + i_a) / (g - x_m) ** 2 + (i0 - i_a) / (g + x_m) ** 2)
        return k_x, k_i

    def with_bias(self, bias_current_a: float) -> 'BearingForce':
        """The same magnet (gap, force constant k = μ0·N²·A/4) run at another bias current: k_i ∝ i0, k_x ∝ i0²,
        so k_x = k_i·i0/g0 holds at every bias (what a calibration that moves the bias moves)."""
        return BearingForce(self.air_gap_m, float(bias_current_a), self.force_constant)


# ---------------------------------------------------------------------------------- drive speed
@dataclass(frozen=True)
class SpeedWander:
    """Drive-speed ripple and Ornstein-Uhlenbeck jitter as a fraction of the scheduled speed."""

    ripple_fraction: float = 0.0
    ripple_hz: float = 0.0
    ripple_phase_rad: float = 0.0
    jitter_fraction_rms: float = 0.0
    jitter_correlation_s: float = 0.0
    steady_error_fraction: float = 0.0

    @property
    def active(self) -> bool:
        return self.ripple_fraction > 0.0 or self.jitter_fraction_rms > 0.0 or self.steady_error_fraction != 0.0

    def ripple(self, t: float) -> tuple[float, float]:
        """(ε_r(t), dε_r/dt)."""
        if self.ripple_fraction == 0.0:
            return 0.0, 0.0
        w = TWO_PI * self.ripple_hz
        arg = w * t + self.ripple_phase_rad
        return self.ripple_fraction * math.sin(arg), self.ripple_fraction * w * math.cos(arg)


# ------------------------------------------------------------------------- non-synchronous forces
@dataclass(frozen=True)
class DisturbanceForces:
    """Fixed-frequency and broadband forces at the bearing planes (channel order xa, xb, ya, yb, z)."""

    frequencies_hz: tuple[float, ...] = ()
    amplitudes_n: tuple[float, ...] = ()
    phases_rad: tuple[float, ...] = ()
    channels: tuple[int, ...] = ()
    broadband_rms_n: float = 0.0

    @property
    def active(self) -> bool:
        return bool(self.frequencies_hz) or self.broadband_rms_n > 0.0


# ----------------------------------------------------------------------------------- the whole set
@dataclass(frozen=True)
class Imperfections:
    """Every imperfection of one simulated rig (defaults: the ideal rig)."""

    noise: SensorNoise
    sensor_filter: SensorFilter | None = None
    amplifier: Amplifier | None = None
    radial_force: BearingForce | None = None
    axial_force: BearingForce | None = None
    speed: SpeedWander = field(default_factory=SpeedWander)
    forces: DisturbanceForces = field(default_factory=DisturbanceForces)
    current_sensor: CurrentSensor | None = None

    @property
    def eddy_time_constant_s(self) -> float:
        return self.amplifier.eddy_time_constant_s if self.amplifier is not None else 0.0


def imperfection_parameters(params: Mapping[str, Any]) -> dict[str, Any]:
    """The ``imperfections.*`` entries of a flat parameter dict, prefix removed; unknown names refused."""
    found = {k[len(PREFIX):]: v for k, v in params.items() if k.startswith(PREFIX)}
    check_family_names({PREFIX + key: value for key, value in found.items()})
    return found


def imperfections_from_parameters(params: Mapping[str, Any], profile: RigProfile,
                                  source: str = '') -> Imperfections:
    """Validate the ``imperfections.*`` parameters (see module docstring) against ``profile``."""
    source = source or profile.source_path
    raw = imperfection_parameters(params)
    fs = profile.control_rate_hz
    nyquist = 0.5 * fs

    def get(name, default=None):
        return raw.get(name, default)

    def name(key):
        return PREFIX + key

    white = _per_channel(name('sensor.noise_rms_m'), get('sensor.noise_rms_m'), source, profile.sensor_noise_m)
    pink = _per_channel(name('sensor.pink_noise_rms_m'), get('sensor.pink_noise_rms_m'), source, 0.0)
    band = get('sensor.pink_band_hz', [1.0, nyquist])
    if not isinstance(band, (list, tuple)) or len(band) != 2:
        raise ProfileError(name('sensor.pink_band_hz'), f'must be [low_hz, high_hz], got {band!r}', source)
    lo = _num(name('sensor.pink_band_hz'), band[0], source, 0.0, strict=True)
    hi = _num(name('sensor.pink_band_hz'), band[1], source, 0.0, strict=True)
    if not lo < hi <= nyquist:
        raise ProfileError(name('sensor.pink_band_hz'), f'needs 0 < low < high <= {nyquist:g} Hz, got {band!r}',
                           source)
    noise = SensorNoise(white, pink, (lo, hi), fs)

    order = get('sensor.lowpass_order', 0)
    if isinstance(order, bool) or not isinstance(order, int) or not 0 <= order <= 8:
        raise ProfileError(name('sensor.lowpass_order'), f'must be an integer 0..8, got {order!r}', source)
    sensor_filter = None
    if order > 0:
        corner = _num(name('sensor.lowpass_corner_hz'), get('sensor.lowpass_corner_hz'), source, 0.0, strict=True)
        if corner >= nyquist:
            raise ProfileError(name('sensor.lowpass_corner_hz'), f'must be below Nyquist {nyquist:g} Hz, '
                               f'got {corner}', source)
        sensor_filter = SensorFilter(order, corner, fs)

    inductance = _num(name('amplifier.inductance_h'), get('amplifier.inductance_h', 0.0), source, 0.0)
    eddy = _num(name('amplifier.eddy_time_constant_s'), get('amplifier.eddy_time_constant_s', 0.0), source, 0.0)
    delay = _per_channel(name('amplifier.command_delay_s'), get('amplifier.command_delay_s'), source, 0.0)
    if np.any(delay > MAX_COMMAND_DELAY_S):
        raise ProfileError(name('amplifier.command_delay_s'), f'must be at most {MAX_COMMAND_DELAY_S:g} s, got '
                           f'{get("amplifier.command_delay_s")!r}', source)
    back_emf = get('amplifier.back_emf', False)
    if not isinstance(back_emf, bool):
        raise ProfileError(name('amplifier.back_emf'), f'must be true or false, got {back_emf!r}', source)
    if back_emf and not inductance > 0.0:
        raise ProfileError(name('amplifier.back_emf'), 'needs imperfections.amplifier.inductance_h > 0 (the EMF '
                           'acts through the coil voltage)', source)
    band = _num(name('amplifier.hysteresis_band_a'), get('amplifier.hysteresis_band_a', 0.0), source, 0.0)
    if band > 0.0 and not inductance > 0.0:
        raise ProfileError(name('amplifier.hysteresis_band_a'), 'needs imperfections.amplifier.inductance_h > 0 (the '
                           'ripple slopes are (V_s -+ e)/L)', source)
    if band > 0.5 * profile.current_limit_a:
        raise ProfileError(name('amplifier.hysteresis_band_a'), f'{band} A is implausibly wide for a '
                           f'{profile.current_limit_a:g} A amplifier', source)
    amplifier = None
    if inductance > 0.0 or eddy > 0.0 or np.any(delay > 0.0):
        supply = 0.0
        if inductance > 0.0:
            supply = _num(name('amplifier.supply_voltage_v'), get('amplifier.supply_voltage_v'), source, 0.0,
                          strict=True)
            r_i = profile.coil_resistance_ohm * profile.current_limit_a
            if supply <= r_i:
                raise ProfileError(name('amplifier.supply_voltage_v'),
                                   f'{supply} V cannot hold the current limit ({r_i:g} V across R)', source)
        amplifier = Amplifier(profile.amplifier_bandwidth_hz, inductance, profile.coil_resistance_ohm, supply, eddy,
                              delay, back_emf, band)

    # g0 is the profile's air gap (validated there to exceed the backup clearance), i0 = g0·k_x/k_i
    radial_force = axial_force = None
    for key in ('bearing_force.nonlinear', 'bearing_force.axial_nonlinear'):
        if not isinstance(get(key, False), bool):
            raise ProfileError(name(key), f'must be true or false, got {get(key)!r}', source)
    if get('bearing_force.nonlinear', False):
        radial_force = BearingForce.matched(profile.air_gap_m, profile.position_stiffness_n_per_m,
                                            profile.current_stiffness_n_per_a)
    if get('bearing_force.axial_nonlinear', False):
        axial_force = BearingForce.matched(profile.axial_air_gap_m, profile.axial_position_stiffness_n_per_m,
                                           profile.axial_current_stiffness_n_per_a)

    ripple = _num(name('speed.ripple_fraction'), get('speed.ripple_fraction', 0.0), source, 0.0)
    ripple_hz = 0.0
    if ripple > 0.0:
        ripple_hz = _num(name('speed.ripple_hz'), get('speed.ripple_hz'), source, 0.0, strict=True)
        if ripple_hz >= nyquist:
            raise ProfileError(name('speed.ripple_hz'), f'must be below Nyquist {nyquist:g} Hz', source)
    jitter = _num(name('speed.jitter_fraction_rms'), get('speed.jitter_fraction_rms', 0.0), source, 0.0)
    correlation = 0.0
    if jitter > 0.0:
        correlation = _num(name('speed.jitter_correlation_s'), get('speed.jitter_correlation_s'), source, 0.0,
                           strict=True)
    steady = _num(name('speed.steady_error_fraction'), get('speed.steady_error_fraction', 0.0), source)
    if abs(steady) >= 0.05:
        raise ProfileError(name('speed.steady_error_fraction'), f'must be within ±0.05 (a speed-controlled drive), '
                                                                f'got {steady!r}', source)
    if ripple >= 0.5 or jitter >= 0.1:
        raise ProfileError(name('speed.ripple_fraction' if ripple >= 0.5 else 'speed.jitter_fraction_rms'),
                           'is implausibly large for a speed-controlled drive', source)
    speed = SpeedWander(ripple, ripple_hz, math.radians(_num(name('speed.ripple_phase_deg'),
                                                             get('speed.ripple_phase_deg', 0.0), source)),
                        jitter, correlation, steady)

    arrays = {key: list(get(f'forces.{key}', []) or []) for key in ('frequencies_hz', 'amplitudes_n', 'phases_deg',
                                                                   'channels')}
    count = len(arrays['frequencies_hz'])
    for key, values in arrays.items():
        if len(values) != count and not (key == 'phases_deg' and not values):
            raise ProfileError(name(f'forces.{key}'), f'has {len(values)} entries but forces.frequencies_hz has '
                               f'{count}', source)
    freqs = tuple(_num(name('forces.frequencies_hz'), f, source, 0.0, strict=True) for f in arrays['frequencies_hz'])
    if any(f >= nyquist for f in freqs):
        raise ProfileError(name('forces.frequencies_hz'), f'must be below Nyquist {nyquist:g} Hz', source)
    amps = tuple(_num(name('forces.amplitudes_n'), a, source, 0.0) for a in arrays['amplitudes_n'])
    phases = tuple(math.radians(_num(name('forces.phases_deg'), p, source))
                   for p in (arrays['phases_deg'] or [0.0] * count))
    channels = []
    for c in arrays['channels']:
        if c not in CHANNELS:
            raise ProfileError(name('forces.channels'), f'must name channels of {CHANNELS}, got {c!r}', source)
        channels.append(CHANNELS.index(c))
    broadband = _num(name('forces.broadband_rms_n'), get('forces.broadband_rms_n', 0.0), source, 0.0)
    forces = DisturbanceForces(freqs, amps, phases, tuple(channels), broadband)
    return Imperfections(noise, sensor_filter, amplifier, radial_force, axial_force, speed, forces,
                         _current_sensor(get, name, profile, source))


def _current_sensor(get, name, profile: RigProfile, source: str) -> CurrentSensor | None:
    """The ``current_sensor.*`` keys (module docstring), or None when none is given."""
    keys = ('shunt_ohm', 'gain', 'adc_range_v', 'noise_rms_a', 'lowpass_corner_hz')
    if all(get(f'current_sensor.{key}') is None for key in keys):
        return None
    fs = profile.control_rate_hz
    noise = _per_channel(name('current_sensor.noise_rms_a'), get('current_sensor.noise_rms_a'), source, 0.0)
    corner = _num(name('current_sensor.lowpass_corner_hz'), get('current_sensor.lowpass_corner_hz', 0.0), source, 0.0)
    if corner >= 0.5 * fs:
        raise ProfileError(name('current_sensor.lowpass_corner_hz'), f'must be below Nyquist {0.5 * fs:g} Hz, got '
                           f'{corner}', source)
    chain = [get(f'current_sensor.{key}') for key in ('shunt_ohm', 'gain', 'adc_range_v')]
    if all(value is None for value in chain):
        return CurrentSensor(noise, corner, fs)
    for key, value in zip(('shunt_ohm', 'gain', 'adc_range_v'), chain):
        if value is None:
            raise ProfileError(name(f'current_sensor.{key}'), 'is missing: the chain needs shunt_ohm, gain and '
                               'adc_range_v together', source)
    shunt = _num(name('current_sensor.shunt_ohm'), chain[0], source, 0.0, strict=True)
    raw_gains = chain[1] if isinstance(chain[1], (list, tuple)) else [chain[1]]
    if not raw_gains:
        raise ProfileError(name('current_sensor.gain'), 'must be a number or a non-empty list', source)
    gains = tuple(_num(name('current_sensor.gain'), g, source, 0.0, strict=True) for g in raw_gains)
    adc_range = _num(name('current_sensor.adc_range_v'), chain[2], source, 0.0, strict=True)
    counts = chain_counts_per_a(shunt, gains, adc_range, profile.adc_bits)
    if abs(counts / profile.current_counts_per_a - 1.0) > CHAIN_TOLERANCE:
        stages = ' x '.join(f'{g:g}' for g in gains)
        raise ProfileError(name('current_sensor.shunt_ohm'),
                           f'the chain gives {counts:.6g} counts/A ({shunt:g} ohm x {stages} x '
                           f'{2 ** (profile.adc_bits - 1) - 1}/{adc_range:g} V) but current_counts_per_a is '
                           f'{profile.current_counts_per_a:g}', source)
    return CurrentSensor(noise, corner, fs, shunt, gains, adc_range)
