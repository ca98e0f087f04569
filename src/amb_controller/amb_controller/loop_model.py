"""The linear discrete model of the controlled rig: plant, PID and plug-ins at one speed (ROS-free).

One model serves the stability bounds of the suppression plug-ins (suppression_analysis, plugins), the
output sensitivity (amb_balancing.sensitivity) and the PID-loop maps of the balancing identification
(amb_balancing.balancing).  Its pieces are the ones the time-domain code runs: the exact ZOH
discretisation of ``amb_common.rotor_model.RotorModel`` (amplifiers and gyroscopics at the speed
included), the PID of ``pid.pid_coefficients`` (one-sample computation delay inside) and the plug-ins'
filters ``rc_filter`` (the same Lagrange interpolator as repetitive.py).  Radial and axial loops are
decoupled in RotorModel, so the radial loop (12 plant states, channels xa, xb, ya, yb) and the axial one
(3 states) are built apart.

Loop and sign convention (the same as the controller core, docs/CONVENTIONS.md):

    e  = r − y_meas = d − y            d = sensor runout (the ADC sees y − d) or an injected test signal
    e' = e + c                          the plug-in's correction c is added to the error (thesis Fig 3.2)
    c  = R(z)·e'                        every plug-in is, at constant speed, an LTI filter R(z) on e'
    u  = G_c(z)·e'                      PID, one-sample computation delay inside (pid.py)
    y  = P(z)·u + P_f(z)·q              4×4 radial plant (amplifier included); q generalised forces

so that  S0(z) = (I + P·G_c)⁻¹  (d → e', thesis eq 3.8, computed from the MIMO loop; the per-channel
SISO S0 of the thesis is the diagonal element — the other channels closed),  T = I − S0 (d → y),
L0 = P_i·G_c·S0 (d → coil current, eq 3.9, P_i the amplifier response), the measured signal y − d = −S0·d,
and with a plug-in on every radial channel L = P_i·G_c·((1 − R)·I + P·G_c)⁻¹, i.e. per channel
L1 = L0·(1 − z⁻ᴺQ)/(1 − z⁻ᴺQ(1 − εC·S0)) (eq 3.10) and L2 = L0·(1 + z^(−N/2))/(1 + z^(−N/2)(1 − εQC·S0))
(the intent of eq 3.14/3.16).  A force phasor q (Q_x, Q_y, Q_α, Q_β, as the simulator applies the
unbalance: evaluated at the step's midpoint and held, a factor e^{jωT/2}) moves the state by
(zI − A_d + B_d·G_c·C_s)⁻¹·B_f·q (``force_responses``).

The filters R(z) (``rc_filter``) — one definition shared with the time-domain plug-ins:

* CRC  R = −εC·z⁻ᴺQ/(1 − z⁻ᴺQ), Q = (1−α)/(1 − α z⁻¹) first-order low-pass inside the delay loop.
* ZORC R = +εC·Q·z^(−N/2)/(1 + z^(−N/2)), Q = a z + b + a z⁻¹ outside the loop; z^(−N/2) with
  fractional N/2 is the same Lagrange interpolator the plug-in uses.
* notch (Herzog, eq 4.23–4.27) R = −k_f·T·[cos(θ_f+ΩT) z⁻¹ − cos θ_f z⁻²]/(1 − 2cos(ΩT) z⁻¹ + z⁻²)
  (the discrete integrate-and-modulate law of notch.py).  Near z = e^{jΩT} the closed-loop pole is
  z ≈ e^{jΩT}(1 − ½k_f·T·e^{jθ_f}·S0), so θ_f = −arg S0(e^{jΩT}) (thesis §4.3.1) puts it on the radius,
  decaying with time constant 2/(k_f·|S0|).
* LMS (seed 001 eq 14) the same form with k_f·T → μ and θ_f → the phase correction φ at hΩ.

C = z^m is an m-sample phase lead realised inside the delay line (m = 0: C = 1).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from amb_common.profiles import RigProfile
from amb_common.rotor_model import AXIAL_I, AXIAL_V, AXIAL_Z, RotorModel
from amb_controller.pid import pid_coefficients

RADIAL_STATES = list(range(12))       # x, y, α, β, velocities, four coil currents
AXIAL_STATES = [AXIAL_Z, AXIAL_V, AXIAL_I]
RADIAL_FORCE_INPUTS = list(range(5, 9))   # RotorModel inputs Q_x, Q_y, Q_α, Q_β
ZORC_A, ZORC_B = 0.25, 0.5            # thesis §3.2.3: a = 1/4, b = 1/2


# ----------------------------------------------------------------------------- interpolation
def lagrange_taps(mu: float, n_taps: int) -> tuple[np.ndarray, np.ndarray]:
    """Lagrange interpolation of a sequence at j0 + mu (0 ≤ mu < 1): (offsets t from j0, weights).

    Offsets run from −(n_taps/2 − 1) to n_taps/2 (n_taps even) so the point sits in the central interval.
    """
    if n_taps < 2 or n_taps % 2:
        raise ValueError(f'interpolation taps must be even and >= 2, got {n_taps}')
    offsets = np.arange(-(n_taps // 2 - 1), n_taps // 2 + 1)
    weights = np.ones(n_taps)
    for i, t in enumerate(offsets):
        for s in offsets:
            if s != t:
                weights[i] *= (mu - s) / (t - s)
    return offsets, weights


def fractional_delay_fir(delay_samples: float, n_taps: int) -> dict[int, float]:
    """z^(−D) as {delay n: weight}: the Lagrange interpolator the angle-domain delay line applies."""
    position = -delay_samples
    j0 = math.floor(position + 1e-12)
    mu = position - j0
    if mu < 1e-9:
        return {int(round(delay_samples)): 1.0}
    offsets, weights = lagrange_taps(mu, n_taps)
    return {int(-(j0 + t)): float(w) for t, w in zip(offsets, weights)}


def _poly(terms: dict[int, float], length: int) -> np.ndarray:
    out = np.zeros(length)
    for power, value in terms.items():
        out[power] += value
    return out


def _mul(a: dict[int, float], b: dict[int, float]) -> dict[int, float]:
    out: dict[int, float] = {}
    for pa, va in a.items():
        for pb, vb in b.items():
            out[pa + pb] = out.get(pa + pb, 0.0) + va * vb
    return out


def _add(a: dict[int, float], b: dict[int, float], scale: float = 1.0) -> dict[int, float]:
    out = dict(a)
    for p, v in b.items():
        out[p] = out.get(p, 0.0) + scale * v
    return out


# ------------------------------------------------------------------------------- filters R(z)
@dataclass(frozen=True)
class FilterSpec:
    """One plug-in's linear description at constant speed (see module docstring)."""

    method: str                  # 'crc' | 'zorc' | 'notch' | 'lms'
    gain: float                  # ε (crc, zorc), k_f [1/s] (notch), μ per sample (lms)
    speed_hz: float
    control_rate_hz: float
    lead_samples: int = 0        # C = z^m
    crc_cutoff_hz: float = 2250.0
    zorc_a: float = ZORC_A
    zorc_b: float = ZORC_B
    interp_taps: int = 6
    harmonic: int = 1            # lms
    phase_rad: float = 0.0       # notch θ_f / lms φ


def rc_filter(spec: FilterSpec) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) of R(z) in ascending powers of z⁻¹ (c = R·e')."""
    fs = spec.control_rate_hz
    period = 1.0 / fs
    m = spec.lead_samples
    if spec.method in ('crc', 'zorc'):
        if spec.speed_hz <= 0.0:
            raise ValueError('repetitive control needs a positive speed')
        n_period = fs / spec.speed_hz
        if spec.method == 'crc':
            alpha = math.exp(-2.0 * math.pi * spec.crc_cutoff_hz * period)
            f = fractional_delay_fir(n_period, spec.interp_taps)           # z^-N
            # w = Q(x + F w) : w(1 − α z⁻¹ − (1−α)F) = (1−α)x ;  c = −ε z^m F w
            den = _add({0: 1.0, 1: -alpha}, f, -(1.0 - alpha))
            num = {p - m: -spec.gain * (1.0 - alpha) * v for p, v in f.items()}
        else:
            f = fractional_delay_fir(0.5 * n_period, spec.interp_taps)     # z^-(N/2)
            den = _add({0: 1.0}, f)
            q = {-1: spec.zorc_a, 0: spec.zorc_b, 1: spec.zorc_a}
            num = {p - m: spec.gain * v for p, v in _mul(q, f).items()}
        if min(num) < 1:
            raise ValueError(f'phase lead of {m} samples leaves no causal delay (N/2 = {0.5 * n_period:.2f})')
    elif spec.method in ('notch', 'lms'):
        h = spec.harmonic if spec.method == 'lms' else 1
        w = 2.0 * math.pi * h * spec.speed_hz * period
        k = spec.gain * (period if spec.method == 'notch' else 1.0)
        num = {1: -k * math.cos(spec.phase_rad + w), 2: k * math.cos(spec.phase_rad)}
        den = {0: 1.0, 1: -2.0 * math.cos(w), 2: 1.0}
    else:
        raise ValueError(f'unknown method {spec.method!r}')
    length = max(max(num), max(den)) + 1
    return _poly(num, length), _poly(den, length)


def filter_response(num: np.ndarray, den: np.ndarray, z: np.ndarray) -> np.ndarray:
    """num/den (ascending powers of z⁻¹: a plug-in's R or the PID's C) at the points z."""
    zinv = 1.0 / z
    return np.polyval(num[::-1], zinv) / np.polyval(den[::-1], zinv)


# ------------------------------------------------------------------------------ loop responses
class LoopModel:
    """The loop of one profile at one speed (module docstring): frequency responses, exact closed loop."""

    def __init__(self, profile: RigProfile, speed_hz: float, position_stiffness_n_per_m=None,
                 current_stiffness_n_per_a=None, sensor_gain=None):
        """The profile's loop; optionally with k_x per bearing [A, B], k_i per channel [xa, xb, ya, yb]
        (amb_common.rotor_model) and a sensor gain per radial channel (the measured signal is g times the
        sensor displacement), e.g. the values a calibration identified on the rig."""
        self.profile = profile
        self.speed_hz = speed_hz
        self.period_s = profile.control_period_s
        model = RotorModel(profile, position_stiffness_n_per_m, current_stiffness_n_per_a)
        disc = model.discretise(2.0 * math.pi * speed_hz)
        idx = RADIAL_STATES
        self.ad = disc.ad[np.ix_(idx, idx)]
        self.bd = disc.bd[np.ix_(idx, range(4))]
        self.bf = disc.bd[np.ix_(idx, RADIAL_FORCE_INPUTS)]
        self.c_sensor = model.sensor_output[:4][:, idx]
        if sensor_gain is not None:
            self.c_sensor = np.asarray(sensor_gain, dtype=float).reshape(4)[:, None] * self.c_sensor
        self.c_current = np.zeros((4, 12))
        self.c_current[:, 8:12] = np.eye(4)
        self.ad_axial = disc.ad[np.ix_(AXIAL_STATES, AXIAL_STATES)]
        self.bd_axial = disc.bd[AXIAL_STATES, 4]
        self.pid = pid_coefficients(profile.radial_pid, profile.control_rate_hz)
        self.pid_axial = pid_coefficients(profile.axial_pid, profile.control_rate_hz)
        self.pid_abc = strictly_proper_realisation(*self.pid)

    def z_of(self, freqs_hz) -> np.ndarray:
        return np.exp(2j * math.pi * np.asarray(freqs_hz, dtype=float) * self.period_s)

    def responses(self, freqs_hz) -> dict[str, np.ndarray]:
        """Radial P, P_i (current), G_c, S0 = (I + P G_c)⁻¹ and L0 = P_i G_c S0 at each frequency."""
        z = self.z_of(freqs_hz)
        gc = filter_response(*self.pid, z)
        eye12, eye4 = np.eye(12), np.eye(4)
        p = np.empty((z.size, 4, 4), complex)
        pi = np.empty((z.size, 4, 4), complex)
        s0 = np.empty((z.size, 4, 4), complex)
        for k, zz in enumerate(z):
            x = np.linalg.solve(zz * eye12 - self.ad, self.bd)
            p[k] = self.c_sensor @ x
            pi[k] = self.c_current @ x
            s0[k] = np.linalg.inv(eye4 + p[k] * gc[k])
        l0 = pi * gc[:, None, None] @ s0
        return {'z': z, 'P': p, 'Pi': pi, 'Gc': gc, 'S0': s0, 'L0': l0}

    def axial_responses(self, freqs_hz) -> dict[str, np.ndarray]:
        """Axial SISO loop: P_z, G_cz and S0_z = 1/(1 + P_z·G_cz) at each frequency."""
        z = self.z_of(freqs_hz)
        gc = filter_response(*self.pid_axial, z)
        p = np.array([np.linalg.solve(zz * np.eye(3) - self.ad_axial, self.bd_axial)[0] for zz in z])
        return {'z': z, 'P': p, 'Gc': gc, 'S0': 1.0 / (1.0 + p * gc)}

    def force_responses(self, freqs_hz) -> dict[str, np.ndarray]:
        """Closed-loop (PID) maps from the radial force phasors [Q_x, Q_y, Q_α, Q_β] (midpoint-held, module
        docstring) to the true sensor displacements and the coil currents (n × 4 × 4 each)."""
        z = self.z_of(freqs_hz)
        gc = filter_response(*self.pid, z)
        hold = np.exp(1j * math.pi * np.asarray(freqs_hz, dtype=float) * self.period_s)   # e^{jωT/2}
        sensor = np.empty((z.size, 4, 4), complex)
        current = np.empty((z.size, 4, 4), complex)
        for k, zz in enumerate(z):
            x = np.linalg.solve(zz * np.eye(12) - self.ad + gc[k] * self.bd @ self.c_sensor, self.bf) * hold[k]
            sensor[k] = self.c_sensor @ x
            current[k] = self.c_current @ x
        return {'z': z, 'sensor': sensor, 'current': current}

    def suppressed_current_response(self, freqs_hz, spec: FilterSpec, base=None) -> np.ndarray:
        """d → coil current with the plug-in on all four radial channels (L1 for CRC, L2 for ZORC)."""
        base = base or self.responses(freqs_hz)
        num, den = rc_filter(spec)
        r = filter_response(num, den, base['z'])
        eye4 = np.eye(4)
        out = np.empty_like(base['S0'])
        for k in range(r.size):
            gc = base['Gc'][k]
            out[k] = base['Pi'][k] * gc @ np.linalg.inv((1.0 - r[k]) * eye4 + base['P'][k] * gc)
        return out

    def closed_loop_matrix(self, spec: FilterSpec | None, channels=(0, 1, 2, 3)) -> np.ndarray:
        """State matrix of the whole discrete radial closed loop (plant, PID, plug-in filters on ``channels``)."""
        return self.closed_loop(spec, channels)[0]

    def closed_loop(self, spec: FilterSpec | None = None, channels=(0, 1, 2, 3), command_plugin=None,
                    axial: bool = False):
        """(A, B, C, D) of the whole discrete closed loop: x+ = A·x + B·d, measured y − d = C·x + D·d.

        States, in this order: radial plant (12, or as many as ``ad`` has), the PID of each radial channel, the
        error plug-in's filter R(z) of ``spec`` on each of ``channels``, the states of ``command_plugin`` —
        (A_f, B_f, C_f), a strictly proper map x_f+ = A_f·x_f + B_f·(measured radial signals), u_f = C_f·x_f of
        commands added to the PID's (a CommandPlugin at constant speed) — and with ``axial`` the axial plant (3)
        and its PID.  d is the signal the ADC subtracts on each channel (radial, then axial), as in the module
        docstring; the output is the measured signal of each channel.
        """
        ac, bc, cc = self.pid_abc
        nc = ac.shape[0]
        if spec is not None:
            num, den = rc_filter(spec)
            ar, br, cr = strictly_proper_realisation(num, den)
        else:
            ar, br, cr = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
        nr = ar.shape[0]
        chans = list(channels) if spec is not None else []
        af, bf, cf = command_plugin if command_plugin is not None else (np.zeros((0, 0)), np.zeros((0, 4)),
                                                                         np.zeros((4, 0)))
        nf = af.shape[0]
        aac, abc, acc = strictly_proper_realisation(*self.pid_axial) if axial else (None, None, None)
        nca = aac.shape[0] if axial else 0
        n_p = self.ad.shape[0]         # 12 here; a plant with more states (amb_balancing.rig_calibration) too
        n_radial = n_p + 4 * nc + len(chans) * nr
        n = n_radial + nf + (3 + nca if axial else 0)
        nd = 5 if axial else 4
        # rows over [x, d]: a = [A | B], the measured signals y_m = [C | D]
        a = np.zeros((n, n + nd))
        a[:n_p, :n_p] = self.ad
        measured = np.zeros((nd, n + nd))
        measured[:4, :n_p] = self.c_sensor
        measured[:4, n:n + 4] = -np.eye(4)
        # e'_i = −y_m,i + (C_r x_r,i if channel has a plug-in)
        eprime = -measured[:4]
        for j, ch in enumerate(chans):
            o = n_p + 4 * nc + j * nr
            eprime[ch, o:o + nr] = cr.ravel()
        for ch in range(4):
            o = n_p + ch * nc
            a[:n_p, o:o + nc] += self.bd[:, [ch]] @ cc          # u_ch = C_c x_c
            a[o:o + nc, o:o + nc] += ac
            a[o:o + nc, :] += bc @ eprime[[ch]]
        for j, ch in enumerate(chans):
            o = n_p + 4 * nc + j * nr
            a[o:o + nr, o:o + nr] += ar
            a[o:o + nr, :] += br @ eprime[[ch]]
        if nf:
            o = n_radial
            a[o:o + nf, o:o + nf] += af
            a[o:o + nf, :] += bf @ measured[:4]
            a[:n_p, o:o + nf] += self.bd @ cf
        if axial:
            o = n_radial + nf
            oc = o + 3
            measured[4, o] = 1.0                                 # the axial sensor reads z
            measured[4, n + 4] = -1.0
            a[o:o + 3, o:o + 3] = self.ad_axial
            a[o:o + 3, oc:oc + nca] += self.bd_axial[:, None] @ acc
            a[oc:oc + nca, oc:oc + nca] += aac
            a[oc:oc + nca, :] += abc @ -measured[[4]]
        return a[:, :n], a[:, n:], measured[:, :n], measured[:, n:]

    def spectral_radius(self, spec: FilterSpec | None, channels=(0, 1, 2, 3)) -> float:
        """Largest |eigenvalue| of the closed loop, the structural DC mode of the CRC excluded.

        The CRC's internal model has a pole at z = 1 and S0(1) = 0 (the PID integrator), so that pole
        is fixed whatever ε: a held constant in the delay line that the PID integral cancels.  It
        neither grows nor decays and is left out; every other eigenvalue counts.
        """
        ev = np.linalg.eigvals(self.closed_loop_matrix(spec, channels))
        if spec is not None and spec.method == 'crc':
            ev = ev[np.abs(ev - 1.0) > 1e-7]
        return float(np.max(np.abs(ev)))


def strictly_proper_realisation(num: np.ndarray, den: np.ndarray):
    """x+ = A x + B e, c = C x for a strictly proper R(z) = num/den (ascending powers of z⁻¹), controllable
    canonical form (a common factor 1 + z⁻¹ removed first, :func:`_cancel_nyquist`)."""
    if abs(num[0]) > 0:
        raise ValueError('filter must be strictly proper')
    num = num / den[0]
    den = den / den[0]
    num, den = _cancel_nyquist(num, den)
    n = len(den) - 1
    a = np.zeros((n, n))
    a[0, :] = -den[1:]
    a[1:, :-1] = np.eye(n - 1)
    b = np.zeros((n, 1))
    b[0, 0] = 1.0
    c = num[1:].reshape(1, n)
    return a, b, c


def _cancel_nyquist(num: np.ndarray, den: np.ndarray):
    """Remove a common factor (1 + z⁻¹): ZORC with odd N/2 has a pole at z = −1 that Q's zero cancels.

    That mode is unobservable at the output (Q(−1) = b − 2a = 0), so it is not a closed-loop pole.
    """
    alt = (-1.0) ** np.arange(len(num))
    while len(den) > 2 and abs(np.dot(num, alt[:len(num)])) < 1e-12 * np.abs(num).sum() \
            and abs(np.dot(den, alt[:len(den)])) < 1e-12 * np.abs(den).sum():
        num = _divide_one_plus(num)
        den = _divide_one_plus(den)
        alt = alt[:len(den)]
    return num, den


def _divide_one_plus(poly: np.ndarray) -> np.ndarray:
    """poly(z⁻¹)/(1 + z⁻¹) for a poly with a root at z⁻¹ = −1 (ascending powers)."""
    out = np.zeros(len(poly) - 1)
    carry = 0.0
    for i in range(len(poly) - 1):
        out[i] = poly[i] - carry
        carry = out[i]
    return out


