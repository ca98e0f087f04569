"""Sensorless rotor-speed estimation: the dual-input adaptive notch of seed 002 (eq 11–15) as the front end,
followed either by the seed's integration (``speed_estimator.method: notch``) or by a type-2 frequency-locked
loop that tracks acceleration without lag (``fll``, the default).

ROS-free core of ``speed_estimator_node``; conventions of ``docs/CONVENTIONS.md``.

Tilt angles from the displacement sample alone (sensor geometry of the profile, sensors at z = −l_sA, +l_sB;
x(z) = x + β·z, y(z) = y − α·z):

    α = (y_sA − y_sB)/(l_sA + l_sB),      β = (x_sB − x_sA)/(l_sA + l_sB)

(seed 002 eq 8 in the toolkit's axes).  The complex tilt φ = α + jβ (eq 10): a synchronous (unbalance or
runout) component whirls forward, φ ∝ e^{+jΩt}.

Front end, derived from eq 13 (the printed eq 11 lost its second transfer function; eq 13 fixes the
structure).  With x₂ tracking α and x₁ tracking β, Y = x₂ + j·x₁ obeys

    Ẏ = j·Ω̃·Y + ε·e^{jθ}·(φ − Y)                                    (complex form of eq 11)

i.e. Y/φ = ε e^{jθ}/(s − jΩ̃ + ε e^{jθ}): unity gain at s = +jΩ̃, ≈0 far from it (eq 12); its real form has the
printed denominator s² + 2ε cosθ s + Ω̃² − 2εΩ̃ sinθ + ε².  Writing ẋ₁, ẋ₂ out and forming eq 13's
(ẋ₁x₂ − x₁ẋ₂)/(x₁² + x₂²) gives exactly the printed right-hand side, so

    Ω̂ = d/dt arg Y = Ω̃ + ε·Im(e^{jθ}·(φ/Y − 1))       instantaneous frequency of the extracted signal (eq 13)

(known trap: eq 13 calls Ω̂ the "true" speed; Ω̂ is the extracted signal's instantaneous frequency, Ω̃ the
estimate).  Because Ω̂ is normalised by |Y|² it is the frequency of whatever tone dominates Y, including the
forced response to a tone far from Ω̃; hence the wide pull-in range (the "nonlinear frequency estimation").
Discretisation at the control period T: Y_{k+1} = e^{jΩ̃_k T}·[Y_k + T·ε e^{jθ}(φ_k − Y_k)] (exact rotation,
Euler on the slow coupling).

``method: notch`` — the seed (eq 14–15): dΩ̃/dt = k_e·(Ω̂ − Ω̃), Ω̃_{k+1} = Ω̃_k + T·k_e·(Ω̂_k − Ω̃_k), Ω̂_k
clipped to [0, 2π·max_speed_hz].  A type-1 loop: during a ramp of Ω̇ the steady lag is Ω̇/k_e (1 Hz/s,
k_e = 4 → 0.25 Hz; 10 Hz/s → 2.5 Hz).

``method: fll`` — a type-2 FLL on the discriminator output Ω̂ − Ω̃ = ε·ψ, ψ = Im(φ/Y) (θ = 0; ψ ≈ sin of
the phase error of Y against φ, clipped to ±1), with an acceleration state â:

    dΩ̃/dt = â + k_ω·ψ,   dâ/dt = k_a·ψ,   ε = 3p, k_ω = 3p², k_a = p³

(Euler at T, as the front end).  Linearised, the phase of Y obeys d(arg Y)/dt = Ω̃ + ε·ψ, so the loop is a
type-3 phase-locked loop with characteristic (s + p)³: in a ramp ψ → 0 and Ω̃ → Ω exactly (no lag at any
rate), the ramp's acceleration is held in â.  Two figures of the loop (derived here, not in the seed):

* a step Δa of the acceleration (the end of a ramp) gives the frequency error
  e(t) = Δa·(t + p t²)·e^{−pt}, peak 0.840·Δa/p at t = 1.618/p;
* white phase noise of two-sided density S_n [rad²/Hz] gives σ(Ω̃) = 1.32·√S_n·p^{3/2}
  (∫|jω(3p²jω + p³)|²/|jω + p|⁶ dω/2π = 1.75 p³).

So the bandwidth trades the error at an acceleration change against noise; the loop chooses it each sample
to minimise 0.840·|â|/p + m·1.32·√S_n·p^{3/2} (m = ``fll.noise_margin``: how many σ of noise count against
a full stop of the present acceleration):

    p = (0.423·|â| / (m·√S_n))^{2/5},  clipped to 2π·[fll.bandwidth_min_hz, fll.bandwidth_max_hz],

with S_n the phase noise measured near the tone: from the variance of ⟨ψ⟩ (the phase detector averaged
over ``fll.phase_average_s`` = τ, var ⟨ψ⟩ ≈ S_n/(2τ)) while locked, excursions beyond 3σ clipped, and
kept within [1, ``fll.noise_inband_max``] times the broadband figure T·⟨|φ − Y|²⟩/(2⟨|Y|²⟩) (the
residual's component across Y over the tone's power; in closed loop the noise near the tone is 1.3–2.5
times the broadband, shaped by the loop's modes; the cap keeps a tracking error or a plant transient read
as noise from narrowing the loop without end).  At constant speed the loop is narrow (low noise); during
a fast ramp it widens so that the ramp's end costs little; a ramp that starts from constant speed meets
the narrow loop, which widens as â grows (at most 0.84·Δa/p_min; 0.56 Hz measured when 10 Hz/s starts
after a hold at 100 Hz).

What the error of a ramp is made of, in closed loop (test_speed_estimation_closed_loop.py,
``..._ramp_error_is_noise_and_the_ramp_end_not_lag``): no lag (mean error in the ramp ≈ 1e-3 Hz at 2 Hz/s),
no frequency offset from the plant (the closed loop's group delay at Ω times Ω̇: < 1e-3 Hz), the timing
of the estimate (Ω̃ after sample k turns Y over [t_{k+1}, t_{k+2}]: 1.5·T·Ω̇, 1.5e-4 Hz at 1 Hz/s)
negligible; what is left is the phase noise through the loop, 1.32·√S_n·p^{3/2}, and the acceleration
step at the ramp's end, 0.840·Δa/p.  Both are set by p against S_n; neither a fixed bandwidth, another
noise margin nor another third-order loop shape (s³ + c₂ps² + c₁p²s + c₀p³, optimised: 1 % better than
(s + p)³ on corner^{3/5}·noise^{2/5}) does materially better, and a change detector that keeps the loop
narrow cannot tell an acceleration step Δa from noise sooner than √(Δa²τ⁵/(20 S_n)) ≈ 3 allows.

While not locked the loop runs at ``fll.acquisition_bandwidth_hz`` (wide pull-in), narrowed linearly to
the tracking bandwidth over the hold that precedes a lock (so that the state published at the lock has
been filtered by the tracking loop, not only by the wide one); while the phase does not hold
(|⟨ψ⟩| ≥ ``fll.phase_error_max_rad``, cycles slipping) â is reset to 0, to be learnt again once it
holds.  â is clamped to ±``max_accel_hz_s`` (no rotor accelerates faster; a ramp close to it
overshoots the clamp and unlocks, so set it well above the fastest run-up).

Lock criterion (the estimate is published only while locked, NaN otherwise):
* signal-to-residual ratio  SNR = ⟨|Y|²⟩ / ⟨|φ − Y|²⟩ (both first-order averages with time constant
  ``average_s``).  Broadband noise alone gives SNR ≈ εT/2 (≈1e-4 for the seed's ε, ≈1e-2 for the FLL's
  acquisition ε), a noise-excited resonance of bandwidth B near Ω̃ at most ≈ ε/B; a synchronous tone gives
  its power over the residual's (≫ 1 normally).  Lock needs SNR > ``snr_lock`` (0.1), unlock below
  ``snr_unlock`` (0.05);
* notch: frequency settled, the averaged |dΩ̃/dt| below ``max_accel_hz_s`` (a rotor cannot accelerate
  faster; noise drives Ω̃ around by hundreds of Hz/s); held for ``hold_s``;
* fll: phase held, |⟨ψ⟩| below ``fll.phase_error_max_rad`` (first-order average over
  ``fll.phase_average_s``; a speed jump of Δ makes ψ grow at Δ rad/s, so this trips within milliseconds),
  the unclamped â within ±``max_accel_hz_s``, and Ω̃ ≥ ``fll.min_lock_speed_hz`` (below it the tone is
  not told apart from the precession mode and the slow drift of a levitating rotor); all held for
  ``fll.hold_s`` before declaring lock, any one failing unlocks at once.

The estimator publishes its acceleration too (fll: â; notch: dΩ̃/dt of the last sample) so that a
controller can bridge an unlock: :class:`SpeedHold` is what a sensorless controller feeds its plug-ins —
the locked estimate, and while not locked the last locked one extrapolated at its acceleration, clamped
(0 Hz only before the first lock).

The per-sample arithmetic is one compiled kernel per method (:func:`notch_kernel`, :func:`fll_kernel`,
numba) used by the node and by the in-process runs alike; the class keeps the state in a float array and
exposes it as attributes.
"""
from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np

from amb_common.jit import njit
from amb_common.node_parameters import SPEED_ESTIMATOR_PARAMETER_DEFAULTS, unknown_name
from amb_common.profiles import ProfileError, RigProfile, family_parameters

TWO_PI = 2.0 * math.pi
METHODS = ('fll', 'notch')

# (test, what it must be) of every parameter but the method
_CHECKS = {
    'speed_estimator.epsilon': (lambda v: v > 0.0, 'a finite number > 0'),
    'speed_estimator.theta_rad': (lambda v: True, 'a finite number'),
    'speed_estimator.k_e': (lambda v: v > 0.0, 'a finite number > 0'),
    'speed_estimator.initial_speed_hz': (lambda v: v >= 0.0, 'a finite number >= 0'),
    'speed_estimator.max_speed_hz': (lambda v: v >= 0.0, 'a finite number >= 0 (0: 1.5 x rated_speed_hz)'),
    'speed_estimator.snr_lock': (lambda v: v > 0.0, 'a finite number > 0'),
    'speed_estimator.snr_unlock': (lambda v: v > 0.0, 'a finite number > 0'),
    'speed_estimator.max_accel_hz_s': (lambda v: v > 0.0, 'a finite number > 0'),
    'speed_estimator.average_s': (lambda v: v > 0.0, 'a finite number > 0'),
    'speed_estimator.hold_s': (lambda v: v >= 0.0, 'a finite number >= 0'),
    'speed_estimator.fll.bandwidth_min_hz': (lambda v: v > 0.0, 'a finite number > 0'),
    'speed_estimator.fll.bandwidth_max_hz': (lambda v: v > 0.0, 'a finite number > 0'),
    'speed_estimator.fll.acquisition_bandwidth_hz': (lambda v: v > 0.0, 'a finite number > 0'),
    'speed_estimator.fll.noise_margin': (lambda v: v > 0.0, 'a finite number > 0'),
    'speed_estimator.fll.phase_error_max_rad': (lambda v: 0.0 < v <= 1.0, 'a number in (0, 1]'),
    'speed_estimator.fll.phase_average_s': (lambda v: v > 0.0, 'a finite number > 0'),
    'speed_estimator.fll.hold_s': (lambda v: v >= 0.0, 'a finite number >= 0'),
    'speed_estimator.fll.min_lock_speed_hz': (lambda v: v >= 0.0, 'a finite number >= 0'),
    'speed_estimator.fll.noise_inband_max': (lambda v: v >= 1.0, 'a finite number >= 1'),
    'speed_estimator.hold_extrapolation_s': (lambda v: v >= 0.0, 'a finite number >= 0'),
}


def check_parameters(merged: dict) -> dict:
    """The merged ``speed_estimator.*`` parameters validated (ProfileError names the first bad one); numbers
    as floats, the method as its name."""
    out = {}
    method = merged['speed_estimator.method']
    if not isinstance(method, str) or method.strip().lower() not in METHODS:
        raise ProfileError('speed_estimator.method', f'must be one of {list(METHODS)}, got {method!r}')
    out['speed_estimator.method'] = method.strip().lower()
    for name, value in merged.items():
        if name == 'speed_estimator.method':
            continue
        check, what = _CHECKS[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                or not check(float(value)):
            raise ProfileError(name, f'must be {what}, got {value!r}')
        out[name] = float(value)
    if out['speed_estimator.snr_unlock'] > out['speed_estimator.snr_lock']:
        raise ProfileError('speed_estimator.snr_unlock', f"must be <= speed_estimator.snr_lock "
                                                          f"({out['speed_estimator.snr_lock']}), got "
                                                          f"{out['speed_estimator.snr_unlock']}")
    if out['speed_estimator.fll.bandwidth_min_hz'] > out['speed_estimator.fll.bandwidth_max_hz']:
        raise ProfileError('speed_estimator.fll.bandwidth_min_hz',
                           f"must be <= speed_estimator.fll.bandwidth_max_hz "
                           f"({out['speed_estimator.fll.bandwidth_max_hz']}), got "
                           f"{out['speed_estimator.fll.bandwidth_min_hz']}")
    return out


def estimator_parameters(profile: RigProfile, overrides: dict | None = None) -> dict:
    """Defaults, then the profile's ``speed_estimator.*``, then ``overrides`` (prefix optional), validated;
    an unknown name or a bad value raises ProfileError naming it."""
    for key in overrides or {}:
        full = key if key.startswith('speed_estimator.') else f'speed_estimator.{key}'
        if full not in SPEED_ESTIMATOR_PARAMETER_DEFAULTS:
            raise unknown_name(full, SPEED_ESTIMATOR_PARAMETER_DEFAULTS, '', 'speed-estimator parameter')
    merged = family_parameters(SPEED_ESTIMATOR_PARAMETER_DEFAULTS, profile, overrides, 'speed_estimator',
                               'speed-estimator')
    return check_parameters(merged)


def tilt_from_displacement(profile: RigProfile, displacement_m) -> tuple:
    """(α, β) [rad] from sensor readings [x_sA, x_sB, y_sA, y_sB, (z)]; works on arrays (…, 5) too."""
    d = np.asarray(displacement_m, dtype=float)
    span = profile.sensor_a_m + profile.sensor_b_m
    alpha = (d[..., 2] - d[..., 3]) / span
    beta = (d[..., 1] - d[..., 0]) / span
    return alpha, beta


# ------------------------------------------------------------------------------ method: notch (seed)
# state vector of the notch kernel (_DOMEGA: dΩ̃/dt of the last sample, the published acceleration)
_Y_RE, _Y_IM, _OMEGA, _OMEGA_HAT, _P_Y, _P_R, _ACCEL, _LOCKED, _GOOD, _STEP, _DOMEGA = range(11)
# parameter vector of the notch kernel
(_EPS, _ROT_RE, _ROT_IM, _K_E, _T, _MAX_OMEGA, _AVG, _MAX_ACCEL, _SNR_LOCK, _SNR_UNLOCK, _HOLD, _CPL_RE,
 _CPL_IM) = range(13)


@njit
def notch_kernel(st, p, alpha, beta):
    """One sample of the seed's estimator (module docstring, ``method: notch``) on state ``st`` with
    parameters ``p``; returns the published speed [Hz] (NaN while not locked)."""
    st[_STEP] += 1.0
    phi = complex(alpha, beta)
    y = complex(st[_Y_RE], st[_Y_IM])
    omega = st[_OMEGA]
    residual = phi - y
    # Ω̂ = Ω̃ + ε Im(e^{jθ}(φ/Y − 1))  (eq 13)
    if y != 0j:
        omega_hat = omega + p[_EPS] * (complex(p[_ROT_RE], p[_ROT_IM]) * (phi / y - 1.0)).imag
        if omega_hat < 0.0:
            omega_hat = 0.0
        elif omega_hat > p[_MAX_OMEGA]:
            omega_hat = p[_MAX_OMEGA]
    else:
        omega_hat = omega
    st[_OMEGA_HAT] = omega_hat
    d_omega = p[_K_E] * (omega_hat - omega)
    st[_DOMEGA] = d_omega
    # lock statistics
    g = p[_AVG]
    st[_P_Y] += g * ((y.real * y.real + y.imag * y.imag) - st[_P_Y])
    st[_P_R] += g * ((residual.real * residual.real + residual.imag * residual.imag) - st[_P_R])
    st[_ACCEL] += g * (abs(d_omega) - st[_ACCEL])
    # state update
    y_new = (math.cos(omega * p[_T]) + 1j * math.sin(omega * p[_T])) * (
        y + complex(p[_CPL_RE], p[_CPL_IM]) * residual)
    st[_Y_RE] = y_new.real
    st[_Y_IM] = y_new.imag
    st[_OMEGA] = omega + p[_T] * d_omega
    snr = st[_P_Y] / st[_P_R] if st[_P_R] > 0.0 else 0.0
    locked = st[_LOCKED] != 0.0
    threshold = p[_SNR_UNLOCK] if locked else p[_SNR_LOCK]
    if snr > threshold and st[_ACCEL] < p[_MAX_ACCEL]:
        st[_GOOD] += 1.0
    else:
        st[_GOOD] = 0.0
        locked = False
    if not locked and st[_GOOD] >= p[_HOLD]:
        locked = True
    st[_LOCKED] = 1.0 if locked else 0.0
    return st[_OMEGA] / TWO_PI if locked else math.nan


# ------------------------------------------------------------------------------------- method: fll
# state vector of the FLL kernel: the first ten slots mean what the notch kernel's do (_ACCEL there is the
# averaged |dΩ̃/dt|, here â itself); then ⟨ψ⟩ and the loop's bandwidth p [rad/s] at the last sample
(_F_Y_RE, _F_Y_IM, _F_OMEGA, _F_OMEGA_HAT, _F_P_Y, _F_P_R, _F_ACCEL, _F_LOCKED, _F_GOOD, _F_STEP, _F_PSI,
 _F_BW, _F_PSI_VAR) = range(13)
# parameter vector of the FLL kernel
(_F_T, _F_MAX_OMEGA, _F_AVG, _F_PSI_AVG, _F_MAX_ACCEL, _F_SNR_LOCK, _F_SNR_UNLOCK, _F_HOLD, _F_P_MIN, _F_P_MAX,
 _F_P_ACQ, _F_MARGIN, _F_PSI_MAX, _F_MIN_OMEGA, _F_INBAND_MAX) = range(15)


@njit
def fll_kernel(st, p, alpha, beta):
    """One sample of the type-2 FLL (module docstring, ``method: fll``) on state ``st`` with parameters
    ``p``; returns the published speed [Hz] (NaN while not locked)."""
    T = p[_F_T]
    st[_F_STEP] += 1.0
    phi = complex(alpha, beta)
    y = complex(st[_F_Y_RE], st[_F_Y_IM])
    omega = st[_F_OMEGA]
    accel = st[_F_ACCEL]
    residual = phi - y
    g = p[_F_AVG]
    st[_F_P_Y] += g * ((y.real * y.real + y.imag * y.imag) - st[_F_P_Y])
    st[_F_P_R] += g * ((residual.real * residual.real + residual.imag * residual.imag) - st[_F_P_R])
    # phase detector ψ = Im(φ/Y) ≈ sin(arg φ − arg Y); clipped, so that a tiny Y (start, jump) cannot kick
    psi = (phi / y).imag if y != 0j else 0.0
    if psi > 1.0:
        psi = 1.0
    elif psi < -1.0:
        psi = -1.0
    g_psi = p[_F_PSI_AVG]
    st[_F_PSI] += g_psi * (psi - st[_F_PSI])
    locked = st[_F_LOCKED] != 0.0
    # phase noise: the broadband figure (the residual across Y over the tone, per sample) and the in-band
    # one, ⟨ψ̄²⟩ while locked (excursions above 3σ clipped), kept within [1, fll.noise_inband_max] × broadband
    # so that a tracking error or a plant transient read as noise cannot narrow the loop without end
    psi_sq = st[_F_PSI] * st[_F_PSI]
    var_bb = st[_F_P_R] / (2.0 * st[_F_P_Y]) * g_psi / (2.0 - g_psi) if st[_F_P_Y] > 0.0 else 0.0
    if locked:
        st[_F_PSI_VAR] += g * (min(psi_sq, 9.0 * st[_F_PSI_VAR]) - st[_F_PSI_VAR])
    else:
        st[_F_PSI_VAR] = var_bb
    var = min(max(st[_F_PSI_VAR], var_bb), p[_F_INBAND_MAX] * var_bb)
    # bandwidth: the minimiser of corner error + m·noise (module docstring) while locked; while not, the
    # acquisition bandwidth, narrowed linearly to the tracking one over the hold before a lock
    bw = p[_F_P_MIN]
    if var > 0.0:
        s_n = var * (2.0 - g_psi) * T / g_psi
        bw = (0.423 * abs(accel) / (p[_F_MARGIN] * math.sqrt(s_n))) ** 0.4
    if bw < p[_F_P_MIN]:
        bw = p[_F_P_MIN]
    elif bw > p[_F_P_MAX]:
        bw = p[_F_P_MAX]
    if not locked and bw < p[_F_P_ACQ]:
        bw += (p[_F_P_ACQ] - bw) * max(0.0, 1.0 - st[_F_GOOD] / p[_F_HOLD])
    st[_F_BW] = bw
    eps = 3.0 * bw
    st[_F_OMEGA_HAT] = omega + eps * psi
    y_new = (math.cos(omega * T) + 1j * math.sin(omega * T)) * (y + (T * eps) * residual)
    st[_F_Y_RE] = y_new.real
    st[_F_Y_IM] = y_new.imag
    omega += T * (accel + 3.0 * bw * bw * psi)
    if locked or abs(st[_F_PSI]) < p[_F_PSI_MAX]:
        accel += T * (bw * bw * bw * psi)
    else:
        accel = 0.0     # pulling in (cycle slips): no acceleration to learn yet; relearnt once the phase holds
    accel_ok = True
    if accel > p[_F_MAX_ACCEL]:
        accel = p[_F_MAX_ACCEL]
        accel_ok = False
    elif accel < -p[_F_MAX_ACCEL]:
        accel = -p[_F_MAX_ACCEL]
        accel_ok = False
    if omega < 0.0:
        omega = 0.0
    elif omega > p[_F_MAX_OMEGA]:
        omega = p[_F_MAX_OMEGA]
    st[_F_OMEGA] = omega
    st[_F_ACCEL] = accel
    snr = st[_F_P_Y] / st[_F_P_R] if st[_F_P_R] > 0.0 else 0.0
    threshold = p[_F_SNR_UNLOCK] if locked else p[_F_SNR_LOCK]
    if snr > threshold and abs(st[_F_PSI]) < p[_F_PSI_MAX] and accel_ok and omega >= p[_F_MIN_OMEGA]:
        st[_F_GOOD] += 1.0
    else:
        st[_F_GOOD] = 0.0
        locked = False
    if not locked and st[_F_GOOD] >= p[_F_HOLD]:
        locked = True
    st[_F_LOCKED] = 1.0 if locked else 0.0
    return omega / TWO_PI if locked else math.nan


# SpeedEstimator.method as the kernels take it
METHOD_FLL, METHOD_NOTCH = 0, 1


@njit
def estimator_kernel(method, st, p, span, d):
    """One sample of the estimator of ``method`` (METHOD_FLL / METHOD_NOTCH) from the displacement ``d``
    [x_sA, x_sB, y_sA, y_sB, z] (tilt of the module docstring); returns the published speed [Hz].  What
    :meth:`SpeedEstimator.update` and amb_balancing.compiled_loop's whole loop both call."""
    alpha = (d[2] - d[3]) / span
    beta = (d[1] - d[0]) / span
    if method == METHOD_NOTCH:
        return notch_kernel(st, p, alpha, beta)
    return fll_kernel(st, p, alpha, beta)


def array_slot(index, kind=float, array='_st'):
    """A property reading and writing slot ``index`` of the object's float array ``array`` (the compiled kernels'
    state vectors) as ``kind``."""
    def get(self):
        return kind(getattr(self, array)[index])

    def put(self, value):
        getattr(self, array)[index] = float(value)
    return property(get, put)


@dataclass
class SpeedEstimate:
    step: int
    speed_hz: float          # NaN while not locked
    locked: bool
    raw_speed_hz: float      # Ω̃/2π whether locked or not (diagnostics)
    snr: float
    accel_hz_s: float        # the estimator's acceleration (fll: â; notch: dΩ̃/dt), whether locked or not


class SpeedEstimator:
    """Sensorless speed estimator (module docstring) of ``speed_estimator.method``; one :meth:`update` per
    sample."""

    def __init__(self, profile: RigProfile, params: dict | None = None):
        p = estimator_parameters(profile, params)
        self.params = p
        self.method = p['speed_estimator.method']
        self.epsilon = p['speed_estimator.epsilon']
        self.theta = p['speed_estimator.theta_rad']
        self.k_e = p['speed_estimator.k_e']
        self.period_s = profile.control_period_s
        max_hz = p['speed_estimator.max_speed_hz'] or 1.5 * profile.rated_speed_hz
        self.max_omega = TWO_PI * min(max_hz, 0.45 * profile.control_rate_hz)
        self.snr_lock = p['speed_estimator.snr_lock']
        self.snr_unlock = p['speed_estimator.snr_unlock']
        self.max_accel = TWO_PI * p['speed_estimator.max_accel_hz_s']
        self.avg_gain = min(1.0, self.period_s / p['speed_estimator.average_s'])
        self.initial_omega = TWO_PI * p['speed_estimator.initial_speed_hz']
        self._span = profile.sensor_a_m + profile.sensor_b_m
        if self.method == 'notch':
            self.hold_steps = max(1, int(round(p['speed_estimator.hold_s'] / self.period_s)))
            coupling = self.period_s * self.epsilon * cmath.exp(1j * self.theta)
            rot = cmath.exp(1j * self.theta)
            self._kernel = notch_kernel
            self.method_code = METHOD_NOTCH
            self._p = np.array([self.epsilon, rot.real, rot.imag, self.k_e, self.period_s, self.max_omega,
                                self.avg_gain, self.max_accel, self.snr_lock, self.snr_unlock,
                                float(self.hold_steps), coupling.real, coupling.imag])
            self._st = np.zeros(11)
            self._i_accel = _DOMEGA
        else:
            self.hold_steps = max(1, int(round(p['speed_estimator.fll.hold_s'] / self.period_s)))
            psi_gain = min(1.0, self.period_s / p['speed_estimator.fll.phase_average_s'])
            self._kernel = fll_kernel
            self.method_code = METHOD_FLL
            self._p = np.array([
                self.period_s, self.max_omega, self.avg_gain, psi_gain, self.max_accel, self.snr_lock,
                self.snr_unlock, float(self.hold_steps), TWO_PI * p['speed_estimator.fll.bandwidth_min_hz'],
                TWO_PI * p['speed_estimator.fll.bandwidth_max_hz'],
                TWO_PI * p['speed_estimator.fll.acquisition_bandwidth_hz'],
                p['speed_estimator.fll.noise_margin'], p['speed_estimator.fll.phase_error_max_rad'],
                TWO_PI * p['speed_estimator.fll.min_lock_speed_hz'], p['speed_estimator.fll.noise_inband_max']])
            self._st = np.zeros(13)
            self._i_accel = _F_ACCEL
        # compile / load from cache now, not at step 0
        estimator_kernel(self.method_code, np.zeros_like(self._st), self._p, self._span, np.zeros(5))
        self.reset()

    omega = array_slot(_OMEGA)            # Ω̃ [rad/s]  (same slot in both kernels)
    omega_hat = array_slot(_OMEGA_HAT)    # Ω̂ [rad/s]
    p_y = array_slot(_P_Y)
    p_r = array_slot(_P_R)
    locked = array_slot(_LOCKED, bool)
    step = array_slot(_STEP, int)

    @property
    def accel(self) -> float:
        """The published acceleration [rad/s²] (fll: â; notch: dΩ̃/dt of the last sample)."""
        return float(self._st[self._i_accel])

    @property
    def accel_hz_s(self) -> float:
        return self.accel / TWO_PI

    @property
    def bandwidth_hz(self) -> float:
        """fll: the loop's bandwidth p/2π at the last sample; notch: NaN (fixed ε, k_e)."""
        return float(self._st[_F_BW]) / TWO_PI if self.method == 'fll' else math.nan

    @property
    def y(self) -> complex:
        return complex(self._st[_Y_RE], self._st[_Y_IM])

    def reset(self) -> None:
        self._st[:] = 0.0
        self._st[_OMEGA] = self.initial_omega
        self._st[_OMEGA_HAT] = self.initial_omega
        self._st[_STEP] = -1.0

    @property
    def snr(self) -> float:
        return self.p_y / self.p_r if self.p_r > 0.0 else 0.0

    @property
    def speed_hz(self) -> float:
        """Published estimate: Ω̃/2π while locked, NaN otherwise."""
        return self.omega / TWO_PI if self.locked else math.nan

    def describe(self) -> str:
        """One line of the method and its gains (logs)."""
        if self.method == 'notch':
            return f'method notch: eps={self.epsilon} theta={self.theta} k_e={self.k_e} hold={self.hold_steps} steps'
        pr = self.params
        return (f"method fll: bandwidth {pr['speed_estimator.fll.bandwidth_min_hz']}-"
                f"{pr['speed_estimator.fll.bandwidth_max_hz']} Hz (acquisition "
                f"{pr['speed_estimator.fll.acquisition_bandwidth_hz']} Hz), noise margin "
                f"{pr['speed_estimator.fll.noise_margin']}, hold={self.hold_steps} steps")

    def update_tilt(self, alpha: float, beta: float) -> float:
        """Advance one sample with the tilt angles; returns the published speed (NaN while not locked)."""
        return self._kernel(self._st, self._p, alpha, beta)

    def update(self, displacement_m) -> float:
        """Advance one sample from the displacement [x_sA, x_sB, y_sA, y_sB, z]; returns the published speed."""
        return estimator_kernel(self.method_code, self._st, self._p, self._span,
                                np.asarray(displacement_m, dtype=np.float64))

    def compiled_pack(self) -> tuple:
        """(method code, state, parameters, sensor span): what :func:`estimator_kernel` takes, the state array
        itself (stepped in place by amb_balancing.compiled_loop), and the state slot of the published
        acceleration [rad/s²]."""
        return self.method_code, self._st, self._p, float(self._span), int(self._i_accel)

    def estimate(self) -> SpeedEstimate:
        return SpeedEstimate(step=self.step, speed_hz=self.speed_hz, locked=self.locked,
                             raw_speed_hz=self.omega / TWO_PI, snr=self.snr, accel_hz_s=self.accel_hz_s)

    def run(self, displacement_m, decimate: int = 1) -> dict:
        """Run over a block of samples (n, 5); returns per-sample arrays (every ``decimate``-th)."""
        d = np.asarray(displacement_m, dtype=float)
        alpha, beta = tilt_from_displacement_span(d, self._span)
        n = alpha.shape[0]
        rows = (n + decimate - 1) // decimate
        speed = np.empty(rows)
        raw = np.empty(rows)
        locked = np.empty(rows, dtype=bool)
        snr = np.empty(rows)
        update = self.update_tilt
        for i, (a, b) in enumerate(zip(alpha.tolist(), beta.tolist())):
            s = update(a, b)
            if i % decimate == 0:
                r = i // decimate
                speed[r] = s
                raw[r] = self.omega / TWO_PI
                locked[r] = self.locked
                snr[r] = self.snr
        return {'speed_hz': speed, 'raw_speed_hz': raw, 'locked': locked, 'snr': snr}


# SpeedHold's state (last locked speed [Hz], its acceleration [Hz/s], samples since) and parameters
_H_SPEED, _H_ACCEL, _H_STEPS = range(3)
_H_PERIOD, _H_MAX_SPEED, _H_MAX_ACCEL, _H_MAX_STEPS = range(4)


class SpeedHold:
    """The speed a sensorless controller gives its plug-ins, from the estimates it receives.

    Locked: the estimate.  Not locked after a lock: the last locked estimate s_L extrapolated at its
    acceleration a_L, s_L + a_L·min(t, t_max), with |a_L| clamped to ``max_accel_hz_s``, t the time since
    that estimate and t_max = ``hold_extrapolation_s``, the result clamped to [0, max speed] (the
    estimator's range) — so speed-scheduled plug-ins (cross-feedback) stay on through an unlock.  Before
    the first lock: 0 Hz (no speed information, no speed-dependent action).

    The limits are the profile's ``speed_estimator.*`` (never the estimator node's overrides), so the
    controller node and an in-process loop compute the same speeds from the same estimates.
    """

    def __init__(self, profile: RigProfile):
        p = estimator_parameters(profile)
        self.period_s = profile.control_period_s
        max_hz = p['speed_estimator.max_speed_hz'] or 1.5 * profile.rated_speed_hz
        self.max_speed_hz = min(max_hz, 0.45 * profile.control_rate_hz)
        self.max_accel_hz_s = p['speed_estimator.max_accel_hz_s']
        self.max_steps = int(round(p['speed_estimator.hold_extrapolation_s'] / self.period_s))
        self._p = np.array([self.period_s, self.max_speed_hz, self.max_accel_hz_s, float(self.max_steps)])
        self._st = np.zeros(3)
        self.reset()

    last_speed_hz = array_slot(_H_SPEED)
    last_accel_hz_s = array_slot(_H_ACCEL)
    steps_since = array_slot(_H_STEPS, int)

    def reset(self) -> None:
        self._st[:] = (math.nan, 0.0, 0.0)

    def update(self, speed_hz: float, accel_hz_s: float, locked: bool) -> float:
        """One estimate (one per control step); returns the speed for the plug-ins [Hz]."""
        return hold_kernel(self._st, self._p, float(speed_hz), float(accel_hz_s), bool(locked))

    def compiled_pack(self) -> tuple:
        """(state, parameters) of :func:`hold_kernel`, the state array itself."""
        return self._st, self._p


@njit
def hold_kernel(st, p, speed_hz, accel_hz_s, locked):
    """One estimate through :class:`SpeedHold` (its docstring); returns the speed for the plug-ins [Hz].
    min/max written out as Python's builtins resolve ties (the first argument wins)."""
    if locked and math.isfinite(speed_hz):
        st[_H_SPEED] = speed_hz
        a = accel_hz_s if math.isfinite(accel_hz_s) else 0.0
        limit = p[_H_MAX_ACCEL]
        a = a if a < limit else limit
        st[_H_ACCEL] = a if a > -limit else -limit
        st[_H_STEPS] = 0.0
        return speed_hz
    if not math.isfinite(st[_H_SPEED]):
        return 0.0
    if st[_H_STEPS] < p[_H_MAX_STEPS]:
        st[_H_STEPS] += 1.0
    held = st[_H_SPEED] + st[_H_ACCEL] * (st[_H_STEPS] * p[_H_PERIOD])
    held = held if held < p[_H_MAX_SPEED] else p[_H_MAX_SPEED]
    return held if held > 0.0 else 0.0


def tilt_from_displacement_span(d: np.ndarray, span: float):
    return (d[..., 2] - d[..., 3]) / span, (d[..., 1] - d[..., 0]) / span


def tilt_runout(profile: RigProfile, amplitude_rad: float, phase_rad: float):
    """Order-1 runout harmonics on both sensor planes that make the sensors see a forward-whirling tilt
    φ = amplitude·e^{j(θ + phase)} added at the plant output (seed 002 §5.2 "dynamic unbalance 2e-5 at π/3
    added on the plant output").

    Runout r_x + j·r_y = A·e^{j(θ+φ_P)} on plane P is subtracted from the reading; an apparent tilt φ at
    z reads −j·z·φ (x(z) + j·y(z) = x + jy − j·z·φ), so A_P e^{jφ_P} = j·z_P·φ₀ with z_A = −l_sA, z_B = +l_sB.
    """
    from amb_common.disturbances import RunoutHarmonic

    out = []
    for plane, z in (('A', -profile.sensor_a_m), ('B', profile.sensor_b_m)):
        c = 1j * z * amplitude_rad * cmath.exp(1j * phase_rad)
        out.append(RunoutHarmonic(plane=plane, order=1, amplitude_m=abs(c), phase_rad=cmath.phase(c)))
    return out
