"""Filtered cross-feedback for gyroscopic-effect suppression (seed 002 eq 16–27, Table 1) and its analysis.

ROS-free core; conventions of ``docs/CONVENTIONS.md``.

Complex-coefficient rotation model (eq 6–10).  With φ = α + jβ the tilt equations
I_r α̈ + I_z Ω β̇ = M_α, I_r β̈ − I_z Ω α̇ = M_β (the RotorModel's, identical to eq 9) become

    J_r φ̈ − j J_z Ω φ̇ − K_n φ = −K_c g_a(s) [g_c(s) + j g_cr(s)] φ          (eq 10, 17, 19)

K_n = k_h l_m (rotation negative stiffness), K_c = k_i k_s l_s (control moment per unit controller output
before the amplifier gain A_a, which sits in g_a = A_a/(T_a s + 1)), g_c = K_p + K_d s/(T_f s + 1) + K_i/s.
Forward whirl (nutation) is at positive frequency, backward whirl (precession) at negative frequency.
Open loop without cross-feedback g_ol = K_c g_a g_c g_oe, g_oe = 1/(J_r s² − jJ_zΩ s − K_n) (eq 18); with it
g_oc = K_c g_a g_oe (g_c + j g_cr) (eq 19), where (eq 16)

    g_cr(s) = K_HΩ·g_HF(s) − K_LΩ·g_LF(s),   g_HF = s²/(s² + 2ξω_h s + ω_h²),  g_LF = ω_l²/(s² + 2ξω_l s + ω_l²)

with K_HΩ = K_H·Ω̃ and K_LΩ = K_L·Ω̃ the products Table 1 schedules (Ω̃ in Hz, as the table's break points
212/250/350 Hz show).  The values are read from the profile's ``seed002.*`` (Table 2 raw values):
K_n = l_ma k_sa (l_ma + l_mb), K_c = l_ma k_ia (l_sb − l_sa) k_s: the paper's l_s = l_sb − l_sa (eq 8),
the reading that reproduces its 350 Hz figures (f_p1 = 1.99 Hz at 174°, f_n1 = 249 Hz at 181.6°).

Stability (eq 20–21).  ``closed_loop_poles`` gives the roots of the complex characteristic polynomial
(exact).  ``double_frequency_bode`` applies the paper's criterion Z = P − (N_p+ + N_n+ − N_p− − N_n−): the
phase curves of G_H(+jω) and G_H(−jω), ω ≥ 0, are scanned in L_p / L_n (|G_H| ≥ 1) for crossings of the
(2k+1)π lines.  The integrator and the marginal poles of g_oe on the imaginary axis (at Ω ≠ 0 both
gyroscopic modes of the open-loop are undamped) are handled by evaluating on s = δ + jω with δ → 0⁺, the
standard small detour; the curves then start on the π line at ω = 0 (a half crossing, the paper's virtual
ν·90° line), and P counts the poles right of the detour.  Orientation: a crossing counts + when, following
the contour ω: −∞ → +∞, the phase increases (a counter-clockwise turn round −1): on the positive branch
phase increasing with ω, on the negative branch (plotted against |ω|) phase decreasing.  Z = P − N_ccw,
the argument principle.

Design (eq 22–27).  At the nutation crossover ω_n1 of g_ol(+jω) the correction n1→n2 to the target phase
(margin γ_n2) is c_nc e^{jφ_nc}; the high-pass corner ω_h is the one for which ∠(j K_c g_a g_oe g_HF) = φ_nc
(eq 24; the printed "g_oc" in eq 23/24 is g_oe), K_HΩ = c_nc/|K_c g_a g_oe g_HF|.  Precession: with ω_l fixed
the frequency ω_p11 ≥ ω_p1 is searched at which the correction −j K_LΩ K_c g_a g_oe g_LF(−jω), direction
eq 25, carries g_ol(−jω) onto the unit circle at the target margin γ_p2; K_LΩ from eq 26.

Time domain: :class:`FilteredCrossFeedback` is a ``CommandPlugin``.  Tilt from the sensors
α = (y_sA − y_sB)/(l_sA + l_sB), β = (x_sB − x_sA)/(l_sA + l_sB); the complex law replaces the PID's
g_c α by g_c α − g_cr β and g_c β by g_c β + g_cr α, i.e. with K = gain_scale_a_per_m (k_s·A_a: paper
controller units → A/m, the factor relating the profile's PID to the paper's) and the PID's tilt mapping
(i_y tilt part −C l_sA α at A, +C l_sB α at B; i_x +C l_sA β at A, −C l_sB β at B):

    Δi_ya = +l_sA K g_cr[β],  Δi_yb = −l_sB K g_cr[β],  Δi_xa = +l_sA K g_cr[α],  Δi_xb = −l_sB K g_cr[α].

On the profile's symmetric equivalent this is exactly K_c j g_cr of eq 19.  The filters are Tustin with
pre-warping at their corners; like the PID the output is delayed one sample (computed from sample k−1).
Gains are scheduled on the speed passed to ``update`` (encoder or estimator); NaN (estimator not locked)
is treated as 0 Hz, where K_HΩ = K_LΩ = 0 (no cross-feedback).  The per-sample code is the compiled
:func:`cross_feedback_kernel` (numba), shared by the node and the in-process runs.

Nutation / precession peaks of α (seed §5.2–5.3 Fig 14/16), window-independent (:func:`gyroscopic_peaks`):
the seed injects noise on the plant output, so the α spectrum is the output-noise spectrum shaped by the
closed loop.  :func:`closed_loop_output_disturbance` gives the discrete 4-DOF loop (the simulator's: ZOH
plant, one-sample-delay PID, Tustin cross-feedback) driven by a disturbance on the sensor readings;
:func:`alpha_noise_gain` the ratio G(f) of α's spectrum to the ambient noise's (0 dB = ambient).  The
peaks of G in the nutation and precession bands are steady-state quantities, independent of any window.
A loop whose mode in a band grows (no steady state) gets an unbounded peak there (inf dB) and the growth
rate; the formal unit-circle value of an unstable loop is NOT used, since |G| near a mode σ ± jω_m is
≈ |residue|/|σ| whichever the sign of σ (at 350 Hz it would rate the 8.5 1/s growing nutation mode of the
loop without cross-feedback 4.5 dB *below* the 5.3 1/s decaying one of the loop with it).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from amb_common.jit import njit
from amb_common.profiles import RigProfile, family_parameters
from amb_common.node_parameters import CROSS_FEEDBACK_PARAMETER_DEFAULTS

TWO_PI = 2.0 * math.pi


# ----------------------------------------------------------------------------------- gain schedule
@njit
def _table1(speed_hz, k_l):
    """(K_HΩ, ω_h [Hz], K_LΩ) of Table 1; a non-finite speed is 0 Hz (the one implementation, used by
    :func:`table1_schedule` and the time-domain kernel)."""
    s = speed_hz if math.isfinite(speed_hz) and speed_hz > 0.0 else 0.0
    kh = 0.0408 * s if s <= 212.0 else 0.1988 + 0.0271 * s
    wh = 128.0 if s <= 250.0 else -26.4854 + 0.6164 * s
    return kh, wh, k_l * s


def table1_schedule(speed_hz: float, k_l: float = 0.0075, omega_l_hz: float = 80.0) -> dict:
    """Seed 002 Table 1 at a speed [Hz]: K_HΩ, ω_h [Hz], ω_l [Hz], K_LΩ (products with Ω̃ in Hz)."""
    kh, wh, kl = _table1(float(speed_hz), float(k_l))
    return {'k_h_omega': kh, 'omega_h_hz': wh, 'omega_l_hz': omega_l_hz, 'k_l_omega': kl}


# --------------------------------------------------------------------------- complex-coefficient model
@dataclass(frozen=True)
class RotationModel:
    """Coefficients of eq 10/18 (paper units: controller output in V before A_a)."""

    j_r: float
    j_z: float
    k_n: float        # k_h l_m [N m/rad]
    k_c: float        # k_i k_s l_s
    a_a: float
    t_a: float
    kp: float
    kd: float
    ki: float
    t_f: float

    @classmethod
    def from_profile(cls, profile: RigProfile, l_s_reading: str = 'difference') -> 'RotationModel':
        e = profile.extra
        if 'seed002.l_ma_m' in e:
            l_ma, l_mb = e['seed002.l_ma_m'], e['seed002.l_mb_m']
            l_sa, l_sb = e['seed002.l_sa_m'], e['seed002.l_sb_m']
            l_s = l_sb - l_sa if l_s_reading == 'difference' else l_sb + l_sa
            k_i = l_ma * e['seed002.k_ia_n_per_a']
            k_h = l_ma * e['seed002.k_sa_n_per_m']
            return cls(profile.inertia_radial_kgm2, profile.inertia_polar_kgm2, k_h * (l_ma + l_mb),
                       k_i * e['seed002.k_s'] * l_s, e['seed002.a_a'], e['seed002.t_a_s'],
                       e['seed002.kp'], e['seed002.kd'], e['seed002.ki'], e['seed002.t_f_s'])
        # Any other profile: its own 4-DOF rotation coefficients with the PID in A/m (scale 1).
        p = profile
        k_n = p.position_stiffness_n_per_m * (p.bearing_a_m ** 2 + p.bearing_b_m ** 2)
        k_c = p.current_stiffness_n_per_a * (p.bearing_a_m * p.sensor_a_m + p.bearing_b_m * p.sensor_b_m)
        g = p.radial_pid
        return cls(p.inertia_radial_kgm2, p.inertia_polar_kgm2, k_n, k_c, 1.0,
                   1.0 / (TWO_PI * p.amplifier_bandwidth_hz), g.kp, g.kd, g.ki,
                   1.0 / (TWO_PI * g.derivative_filter_hz))

    # polynomials (numpy order: highest power first), complex coefficients allowed
    def plant_den(self, speed_hz: float):
        om = TWO_PI * speed_hz
        return np.array([self.j_r, -1j * self.j_z * om, -self.k_n])

    def g_c(self, s):
        return self.kp + self.kd * s / (self.t_f * s + 1.0) + self.ki / s

    def g_a(self, s):
        return self.a_a / (self.t_a * s + 1.0)

    def g_oe(self, s, speed_hz):
        om = TWO_PI * speed_hz
        return 1.0 / (self.j_r * s * s - 1j * self.j_z * om * s - self.k_n)

    def open_loop(self, s, speed_hz: float, cf: dict | None = None, xi: float = 0.707):
        """g_ol (cf None) or g_oc (cf = schedule dict) at complex s (array)."""
        s = np.asarray(s, dtype=complex)
        ctrl = self.g_c(s)
        if cf is not None:
            ctrl = ctrl + 1j * g_cr(s, cf, xi)
        return self.k_c * self.g_a(s) * ctrl * self.g_oe(s, speed_hz)

    def characteristic(self, speed_hz: float, cf: dict | None = None, xi: float = 0.707):
        """Closed-loop characteristic polynomial (complex coefficients)."""
        P = np.polynomial.polynomial
        # work in ascending order with numpy.polynomial, convert at the end
        den_plant = np.array([-self.k_n, -1j * self.j_z * TWO_PI * speed_hz, self.j_r])
        den_amp = np.array([1.0, self.t_a])
        den_pid = P.polymul([0.0, 1.0], [1.0, self.t_f])            # s (T_f s + 1)
        num_pid = P.polyadd(P.polyadd(P.polymul([self.kp], den_pid), [0.0, 0.0, self.kd]),
                            P.polymul([self.ki], [1.0, self.t_f]))
        den = P.polymul(P.polymul(den_plant, den_amp), den_pid)
        num = self.k_c * self.a_a * num_pid
        if cf is not None:
            wh, wl = TWO_PI * cf['omega_h_hz'], TWO_PI * cf['omega_l_hz']
            dh = np.array([wh * wh, 2 * xi * wh, 1.0])
            dl = np.array([wl * wl, 2 * xi * wl, 1.0])
            # g_c + j g_cr = [num_pid dh dl + j den_pid (K_HΩ s² dl − K_LΩ wl² dh)] / (den_pid dh dl)
            cr = P.polysub(cf['k_h_omega'] * P.polymul([0, 0, 1.0], dl), cf['k_l_omega'] * wl * wl * dh)
            num = self.k_c * self.a_a * P.polyadd(P.polymul(P.polymul(num_pid, dh), dl),
                                                  1j * P.polymul(den_pid, cr))
            den = P.polymul(P.polymul(den, dh), dl)
        return P.polyadd(den, num)

    def closed_loop_poles(self, speed_hz: float, cf: dict | None = None, xi: float = 0.707):
        return np.polynomial.polynomial.polyroots(self.characteristic(speed_hz, cf, xi))


def g_cr(s, cf: dict, xi: float = 0.707):
    wh, wl = TWO_PI * cf['omega_h_hz'], TWO_PI * cf['omega_l_hz']
    hf = s * s / (s * s + 2 * xi * wh * s + wh * wh)
    lf = wl * wl / (s * s + 2 * xi * wl * s + wl * wl)
    return cf['k_h_omega'] * hf - cf['k_l_omega'] * lf


# ------------------------------------------------------------------------ double-frequency Bode (eq 20)
def double_frequency_bode(model: RotationModel, speed_hz: float, cf: dict | None = None, xi: float = 0.707,
                          f_min_hz: float = 1e-3, f_max_hz: float = 1e4, n: int = 200000,
                          delta: float = 1e-3) -> dict:
    """Eq 20–21 crossing count on s = δ + jω (see module docstring). Returns counts, Z, crossovers."""
    f = np.concatenate(([0.0], np.logspace(math.log10(f_min_hz), math.log10(f_max_hz), n)))
    w = TWO_PI * f
    out = {}
    crossings = []
    n_ccw = 0.0
    for branch, sign in (('p', 1.0), ('n', -1.0)):
        g = model.open_loop(delta + 1j * sign * w, speed_hz, cf, xi)
        phase = np.unwrap(np.angle(g))
        mag_db = 20 * np.log10(np.abs(g))
        # (2k+1)π lines crossed between consecutive samples inside L (|G| >= 1)
        k = np.floor((phase - math.pi) / TWO_PI)          # index of the line band
        plus = minus = 0.0
        # start on a line (ω = 0 is on the real axis): half crossing in the leaving direction
        # (within 0.01 rad: with complex coefficients G_H(δ) is real only as δ -> 0)
        on_line = abs((phase[0] - math.pi) - TWO_PI * round((phase[0] - math.pi) / TWO_PI)) < 1e-2
        if on_line and mag_db[0] >= 0.0:
            leaving_up = phase[min(5, phase.size - 1)] > phase[0]
            inc = leaving_up if sign > 0 else not leaving_up
            if inc:
                plus += 0.5
            else:
                minus += 0.5
            crossings.append((branch, 0.0, math.degrees(phase[0]), 0.5 if inc else -0.5))
            k[0] = np.floor((phase[1] - math.pi) / TWO_PI)
        for i in np.flatnonzero(np.diff(k) != 0):
            if i == 0 and on_line:
                continue
            if mag_db[i] < 0.0 and mag_db[i + 1] < 0.0:
                continue
            up = phase[i + 1] > phase[i]
            inc = up if sign > 0 else not up
            count = abs(k[i + 1] - k[i])
            if inc:
                plus += count
            else:
                minus += count
            crossings.append((branch, f[i], math.degrees(phase[i]), count if inc else -count))
        out[f'N_{branch}+'] = plus
        out[f'N_{branch}-'] = minus
        n_ccw += plus - minus
        # 0 dB crossovers with their phase
        idx = np.flatnonzero(np.diff(np.sign(mag_db)) != 0)
        out[f'crossovers_{branch}'] = [(float(f[i]), float(math.degrees(np.angle(g[i])))) for i in idx]
    poles_ol = np.roots(np.polynomial.polynomial.polysub(
        model.characteristic(speed_hz, cf, xi), _numerator(model, cf, xi))[::-1])
    p_rhp = int(np.sum(poles_ol.real > delta))
    out['P'] = p_rhp
    out['Z'] = p_rhp - n_ccw
    out['crossings'] = crossings
    return out


def _numerator(model: RotationModel, cf, xi):
    """Open-loop numerator polynomial (ascending), consistent with ``characteristic``."""
    zero = RotationModel(model.j_r, model.j_z, model.k_n, 0.0, model.a_a, model.t_a,
                         model.kp, model.kd, model.ki, model.t_f)
    return np.polynomial.polynomial.polysub(model.characteristic(0.0, cf, xi),
                                            zero.characteristic(0.0, cf, xi))


def rhp_count(model: RotationModel, speed_hz: float, cf: dict | None = None, xi: float = 0.707) -> int:
    return int(np.sum(model.closed_loop_poles(speed_hz, cf, xi).real > 0.0))


# --------------------------------------------------------------------------------- design (eq 22–27)
def _crossover(fun, f_lo, f_hi, n=20000):
    f = np.logspace(math.log10(f_lo), math.log10(f_hi), n)
    g = fun(TWO_PI * f)
    m = np.abs(g)
    idx = np.flatnonzero(np.diff(np.sign(m - 1.0)) != 0)
    return f, g, idx


def design_cross_feedback(model: RotationModel, speed_hz: float, gamma_n_deg: float = 20.0,
                          gamma_p_deg: float = 10.0, omega_l_hz: float = 80.0, xi: float = 0.707) -> dict:
    """Nyquist-based design of K_HΩ, ω_h, K_LΩ at one speed (eq 22–26)."""
    res = {'speed_hz': speed_hz}
    # --- nutation: highest positive-frequency crossover of g_ol near J_z/J_r·Ω
    f, g, idx = _crossover(lambda w: model.open_loop(1j * w, speed_hz), 1.0, 5000.0)
    i_n = idx[-1]
    f_n1, g_n1 = f[i_n], g[i_n]
    phi_n1 = math.atan2(g_n1.imag, g_n1.real) % TWO_PI          # in (0, 2π)
    # stable side of the positive branch: phase above π (the paper's 181.6° = margin +1.6°)
    phi_n2 = math.pi + math.radians(gamma_n_deg)
    corr = np.exp(1j * phi_n2) - np.exp(1j * phi_n1)
    c_nc, phi_nc = abs(corr), math.atan2(corr.imag, corr.real)
    w_n1 = TWO_PI * f_n1
    base = model.k_c * model.g_a(1j * w_n1) * model.g_oe(1j * w_n1, speed_hz)
    want = (phi_nc - np.angle(base) - math.pi / 2)               # required ∠g_HF(jω_n1)
    want = (want + math.pi) % TWO_PI - math.pi
    # ∠g_HF falls from π (ω_h ≫ ω) to 0 (ω_h ≪ ω): solve on a grid
    wh = TWO_PI * np.logspace(0, 4, 40000)
    hf = (1j * w_n1) ** 2 / ((1j * w_n1) ** 2 + 2 * xi * wh * 1j * w_n1 + wh * wh)
    ang = np.angle(hf)
    j = int(np.argmin(np.abs((ang - want + math.pi) % TWO_PI - math.pi)))
    omega_h = wh[j]
    k_h_omega = c_nc / abs(base * hf[j])
    res.update(f_n1_hz=f_n1, phi_n1_deg=math.degrees(phi_n1), gamma_n1_deg=math.degrees(phi_n1 - math.pi),
               omega_h_hz=omega_h / TWO_PI, k_h_omega=k_h_omega,
               angle_error_deg=math.degrees(abs((ang[j] - want + math.pi) % TWO_PI - math.pi)))
    # --- precession: crossover of g_ol(−jω)
    f, g, idx = _crossover(lambda w: model.open_loop(-1j * w, speed_hz), 0.01, 100.0)
    i_p = idx[-1]
    f_p1, g_p1 = f[i_p], g[i_p]
    phi_p1 = math.atan2(g_p1.imag, g_p1.real) % TWO_PI
    # stable side of the negative branch: phase below π (the paper prints −∠, 174° = margin −6°)
    phi_p2 = math.pi - math.radians(gamma_p_deg)
    wl = TWO_PI * omega_l_hz
    fp = np.logspace(math.log10(f_p1), math.log10(100.0), 40000)
    s = -1j * TWO_PI * fp
    gol = model.open_loop(s, speed_hz)
    lf = wl * wl / (s * s + 2 * xi * wl * s + wl * wl)
    shape = model.k_c * model.g_a(s) * model.g_oe(s, speed_hz) * lf
    direction = np.angle(shape) - math.pi / 2                    # eq 25: ∠(−j·shape)
    need = np.exp(1j * phi_p2) - gol
    err = (np.angle(need) - direction + math.pi) % TWO_PI - math.pi
    sign_change = np.flatnonzero((np.diff(np.sign(err)) != 0) & (np.abs(err[:-1]) < 1.0))
    j = int(sign_change[0]) if sign_change.size else int(np.argmin(np.abs(err)))
    c_pc, m_p = abs(need[j]), abs(shape[j])
    res.update(f_p1_hz=f_p1, phi_p1_deg=math.degrees(phi_p1), gamma_p1_deg=math.degrees(math.pi - phi_p1),
               f_p11_hz=float(fp[j]), k_l_omega=c_pc / m_p, omega_l_hz=omega_l_hz,
               precession_angle_error_deg=math.degrees(abs(err[j])))
    return res


def lag_phase_deg(f_hz: float, delay_s: float = 0.0, eddy_time_constant_s: float = 0.0,
                  lowpass_order: int = 0, lowpass_corner_hz: float = 0.0) -> float:
    """Phase lag [deg] at f_hz of lags in series with the loop that eq 18-19 do not contain: a pure delay
    (ω·τ), a first-order lag (atan ωτ_e) and an analogue Butterworth low-pass of order n at f_c (the phase of
    Π_k 1/(s/ω_c − p_k), p_k its poles on the unit circle; n = 2: atan(√2·r/(1 − r²)), r = f/f_c)."""
    w = TWO_PI * f_hz
    lag = w * delay_s + math.atan(w * eddy_time_constant_s)
    if lowpass_order:
        n = int(lowpass_order)
        poles = np.exp(1j * math.pi * (2 * np.arange(1, n + 1) + n - 1) / (2 * n))
        lag += float(np.sum(np.angle(1j * f_hz / lowpass_corner_hz - poles)))
    return math.degrees(lag)


def lag_budget(profile: RigProfile, speed_hz: float, delay_s: float = 0.0, eddy_time_constant_s: float = 0.0,
               lowpass_order: int = 0, lowpass_corner_hz: float = 0.0, xi: float = 0.707) -> dict:
    """The nutation phase margin of seed 002's design (eq 19, Table 1 at ``speed_hz``) and what unmodelled lags
    take of it.  At the nutation crossover f_c (the 0 dB crossing of g_oc(+jω) above J_z/J_r·Ω/2 with the phase
    on the stable side of π, as eq 22) the margin is γ = ∠g_oc − π; a lag φ(f) in series rotates g_oc(jω) by −φ,
    so (to first order in the lag's small change of the crossover, which moves |g_oc| not at all) the loop keeps
    γ − φ(f_c) and is unstable once φ(f_c) > γ (the Nyquist criterion eq 20 at the one crossing that moves).
    Returns f_c [Hz], γ [deg], each lag's phase there [deg] (:func:`lag_phase_deg`) and the remaining margin."""
    model = RotationModel.from_profile(profile)
    cf = table1_schedule(speed_hz)
    ratio = profile.inertia_polar_kgm2 / profile.inertia_radial_kgm2
    f = np.linspace(0.5 * ratio * speed_hz, min(0.97 * speed_hz, 1.3 * ratio * speed_hz), 40001)
    g = model.open_loop(2j * math.pi * f, speed_hz, cf, xi)
    idx = np.flatnonzero(np.diff(np.sign(np.abs(g) - 1.0)) != 0)
    margins = [(float(f[i]), (math.degrees(float(np.angle(g[i]))) % 360.0) - 180.0) for i in idx]
    stable_side = [fm for fm in margins if fm[1] > 0.0]
    f_c, gamma = (stable_side or margins)[-1]
    lags = {'delay': lag_phase_deg(f_c, delay_s=delay_s),
            'eddy': lag_phase_deg(f_c, eddy_time_constant_s=eddy_time_constant_s),
            'lowpass': lag_phase_deg(f_c, lowpass_order=lowpass_order, lowpass_corner_hz=lowpass_corner_hz)}
    total = sum(lags.values())
    return {'speed_hz': speed_hz, 'crossover_hz': f_c, 'margin_deg': gamma, 'lags_deg': lags,
            'total_lag_deg': total, 'remaining_deg': gamma - total}


def analyse_speed(profile: RigProfile, speed_hz: float, params: dict | None = None) -> dict:
    """Everything the paper prints for one speed: crossovers, Z without / with Table 1 gains, design."""
    p = _params(profile, params)
    model = RotationModel.from_profile(profile)
    cf = table1_schedule(speed_hz, p['cross_feedback.k_l'], p['cross_feedback.omega_l_hz'])
    xi = p['cross_feedback.xi']
    without = double_frequency_bode(model, speed_hz, None, xi)
    with_cf = double_frequency_bode(model, speed_hz, cf, xi)
    return {
        'speed_hz': speed_hz, 'table1': cf,
        'without': {k: without[k] for k in ('P', 'N_p+', 'N_p-', 'N_n+', 'N_n-', 'Z', 'crossovers_p',
                                            'crossovers_n')},
        'without_rhp_poles': rhp_count(model, speed_hz, None, xi),
        'with': {k: with_cf[k] for k in ('P', 'N_p+', 'N_p-', 'N_n+', 'N_n-', 'Z', 'crossovers_p',
                                         'crossovers_n')},
        'with_rhp_poles': rhp_count(model, speed_hz, cf, xi),
        'design': design_cross_feedback(model, speed_hz, omega_l_hz=p['cross_feedback.omega_l_hz'], xi=xi),
    }


# ------------------------------------------------------------------------------------ time domain
def _params(profile: RigProfile, params: dict | None) -> dict:
    p = family_parameters(CROSS_FEEDBACK_PARAMETER_DEFAULTS, profile, params, 'cross_feedback', 'cross-feedback')
    if p['cross_feedback.speed_source'] not in ('encoder', 'estimator'):
        raise ValueError("cross_feedback.speed_source must be 'encoder' or 'estimator'")
    if not p['cross_feedback.gain_scale_a_per_m']:
        kp_paper = profile.extra.get('seed002.kp')
        p['cross_feedback.gain_scale_a_per_m'] = (profile.radial_pid.kp / kp_paper) if kp_paper else 1.0
    return p


@njit
def _tustin_coefficients(high_pass, w0, xi, period, out):
    """Tustin with pre-warping at w0 of s²/(s²+2ξw0 s+w0²) (high_pass) or w0²/(…): out ← b0 b1 b2 a1 a2."""
    k = w0 / math.tan(0.5 * w0 * period)
    k2 = k * k
    w2 = w0 * w0
    a0 = k2 + 2 * xi * w0 * k + w2
    num = k2 if high_pass else w2
    out[0] = num / a0
    out[1] = (-2.0 if high_pass else 2.0) * num / a0
    out[2] = num / a0
    out[3] = (2 * w2 - 2 * k2) / a0
    out[4] = (k2 - 2 * xi * w0 * k + w2) / a0


def _tustin_second_order(kind: str, w0: float, xi: float, period: float):
    """(b0, b1, b2, a1, a2) of :func:`_tustin_coefficients`, kind 'hp' or 'lp'."""
    out = np.empty(5)
    _tustin_coefficients(kind == 'hp', float(w0), float(xi), float(period), out)
    return tuple(float(v) for v in out)


@njit
def _biquad(st, i, x, c, j):
    """Transposed direct form II section with states st[i], st[i+1] and coefficients c[j:j+5]."""
    y = c[j] * x + st[i]
    st[i] = c[j + 1] * x - c[j + 3] * y + st[i + 1]
    st[i + 1] = c[j + 2] * x - c[j + 4] * y
    return y


# parameters of the kernel: k_l, ξ, T, gain scale, l_sA, l_sB, span; coefficients: lp (5), hp (5)
@njit
def cross_feedback_kernel(st, p, coef, pending, d, speed_hz):
    """One sample of :class:`FilteredCrossFeedback`: returns the command computed from the previous sample
    (:func:`cross_feedback_step` into a new array)."""
    out = np.empty(5)
    cross_feedback_step(st, p, coef, pending, d, speed_hz, out)
    return out


@njit
def cross_feedback_step(st, p, coef, pending, d, speed_hz, out):
    """One sample of :class:`FilteredCrossFeedback`: out ← the command computed from the previous sample;
    this sample's is stored in ``pending``.  st: 8 biquad states (HF α, HF β, LF α, LF β) and the ω_h key
    [Hz, 1e-3 Hz rounding] the high-pass coefficients coef[5:10] were computed for.  What the plug-in's
    update and amb_balancing.compiled_loop's whole loop both call."""
    for ch in range(5):
        out[ch] = pending[ch]
    alpha = (d[2] - d[3]) / p[6]
    beta = (d[1] - d[0]) / p[6]
    kh, wh, kl = _table1(speed_hz, p[0])
    key = round(wh, 3)
    if key != st[8]:
        st[8] = key
        _tustin_coefficients(True, 2.0 * math.pi * key, p[1], p[2], coef[5:10])
    cr_a = kh * _biquad(st, 0, alpha, coef, 5) - kl * _biquad(st, 4, alpha, coef, 0)
    cr_b = kh * _biquad(st, 2, beta, coef, 5) - kl * _biquad(st, 6, beta, coef, 0)
    k = p[3]
    pending[0] = p[4] * k * cr_a
    pending[1] = -p[5] * k * cr_a
    pending[2] = p[4] * k * cr_b
    pending[3] = -p[5] * k * cr_b
    pending[4] = 0.0


class FilteredCrossFeedback:
    """Filtered cross-feedback CommandPlugin (eq 16), gains scheduled on the speed it is given.

    The per-sample arithmetic is :func:`cross_feedback_kernel` (numba), the same for the node and the
    in-process runs."""

    name = 'cross_feedback'

    def __init__(self, profile: RigProfile, params: dict | None = None):
        p = _params(profile, params)
        self.params = p
        self.period_s = profile.control_period_s
        self.xi = float(p['cross_feedback.xi'])
        self.k_l = float(p['cross_feedback.k_l'])
        self.omega_l_hz = float(p['cross_feedback.omega_l_hz'])
        self.scale = float(p['cross_feedback.gain_scale_a_per_m'])
        self.l_sa, self.l_sb = profile.sensor_a_m, profile.sensor_b_m
        self._span = self.l_sa + self.l_sb
        self._lp = _tustin_second_order('lp', TWO_PI * self.omega_l_hz, self.xi, self.period_s)
        self._p = np.array([self.k_l, self.xi, self.period_s, self.scale, self.l_sa, self.l_sb, self._span])
        self._coef = np.zeros(10)
        self._coef[:5] = self._lp
        self._st = np.zeros(9)
        self._pending = np.zeros(5)
        # compile / load from numba's cache now, not at the first control step
        cross_feedback_kernel(np.zeros(9), self._p, self._coef.copy(), np.zeros(5), np.zeros(5), 0.0)
        self.reset()

    def reset(self) -> None:
        self._st[:8] = 0.0
        self._st[8] = math.nan          # no high-pass coefficients yet
        self._pending[:] = 0.0

    def gains(self, speed_hz: float) -> dict:
        return table1_schedule(speed_hz, self.k_l, self.omega_l_hz)

    def compiled_pack(self) -> tuple:
        """(state, parameters, coefficients, pending command) of :func:`cross_feedback_step`, the arrays
        themselves (stepped in place by amb_balancing.compiled_loop)."""
        return self._st, self._p, self._coef, self._pending

    def update(self, displacement_m, angle_rad: float, speed_hz: float) -> np.ndarray:
        return cross_feedback_kernel(self._st, self._p, self._coef, self._pending,
                                     np.asarray(displacement_m, dtype=float), float(speed_hz))

    def linear_model(self, speed_hz: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A_f, B_f, C_f) of the plug-in at a constant speed, :func:`cross_feedback_kernel`'s arithmetic:
        x_f+ = A_f·x_f + B_f·y, command = C_f·x_f, y the four measured radial displacements; x_f = the four
        biquads' TDF-II states (HF α, HF β, LF α, LF β) and the four pending commands (one-sample delay)."""
        g = self.gains(speed_hz)
        hp = _tustin_second_order('hp', TWO_PI * g['omega_h_hz'], self.xi, self.period_s)
        tilt = np.array([[0.0, 0.0, 1.0, -1.0], [-1.0, 1.0, 0.0, 0.0]]) / self._span     # α, β from y
        a = np.zeros((12, 12))
        b = np.zeros((12, 4))
        outs = []                                   # each biquad's output y_j = b0·t·y + s1, as (x row, y row)
        for j, (coef, sig) in enumerate(((hp, 0), (hp, 1), (self._lp, 0), (self._lp, 1))):
            b0, b1, b2, a1, a2 = coef
            s1, s2 = 2 * j, 2 * j + 1
            y_x, y_y = np.eye(12)[s1], b0 * tilt[sig]
            a[s1], b[s1] = -a1 * y_x, b1 * tilt[sig] - a1 * y_y        # s1+ = b1 u − a1 y + s2
            a[s1, s2] += 1.0
            a[s2], b[s2] = -a2 * y_x, b2 * tilt[sig] - a2 * y_y        # s2+ = b2 u − a2 y
            outs.append((y_x, y_y))
        cr = [(g['k_h_omega'] * outs[k][0] - g['k_l_omega'] * outs[k + 2][0],
               g['k_h_omega'] * outs[k][1] - g['k_l_omega'] * outs[k + 2][1]) for k in (0, 1)]
        for row, (lever, (cx, cy)) in enumerate(((self.l_sa, cr[0]), (-self.l_sb, cr[0]),
                                                 (self.l_sa, cr[1]), (-self.l_sb, cr[1]))):
            a[8 + row], b[8 + row] = lever * self.scale * cx, lever * self.scale * cy
        c = np.zeros((4, 12))
        c[:, 8:] = np.eye(4)
        return a, b, c


def profile_speed_source(profile: RigProfile) -> str:
    """The speed the profile's cross-feedback is scheduled on: ``cross_feedback.speed_source`` (encoder or
    estimator)."""
    return str(_params(profile, None)['cross_feedback.speed_source'])


def build_cross_feedback(profile: RigProfile, params: dict | None = None) -> FilteredCrossFeedback:
    """The plugin for ``controller_node`` (``cross_feedback.*`` parameters; see the defaults dict).  It needs a
    speed: from the profile's angle sensor (``speed_source: encoder``) or the speed estimator; refused with a sensor
    of kind none and the encoder as the source."""
    from amb_common.angle_sensing import angle_sensor_of

    if (_params(profile, params)['cross_feedback.speed_source'] == 'encoder'
            and not angle_sensor_of(profile).has_angle):
        raise ValueError("parameter 'cross_feedback.speed_source': encoder, but the profile's angle_sensor.kind is "
                         "none (no speed to feed): use the estimator")
    return FilteredCrossFeedback(profile, params)


# ------------------------------------------------------------ discrete closed loop of the 4-DOF model
def _closed_loop(profile: RigProfile, speed_hz: float, cross_feedback: bool):
    """amb_controller.loop_model's discrete closed loop of all five channels (RotorModel ZOH, the PID of
    pid.py with its one-sample delay, unsaturated) with the cross-feedback plug-in's linear model."""
    from amb_controller.loop_model import LoopModel

    plugin = FilteredCrossFeedback(profile).linear_model(speed_hz) if cross_feedback else None
    return LoopModel(profile, speed_hz).closed_loop(command_plugin=plugin, axial=True)


def closed_loop_matrix(profile: RigProfile, speed_hz: float, cross_feedback: bool) -> np.ndarray:
    """State matrix of the linear discrete closed loop: RotorModel ZOH + decentralised PID (pid.py's
    equations, one-sample delay, unsaturated) + (optionally) the cross-feedback at a fixed speed."""
    return _closed_loop(profile, speed_hz, cross_feedback)[0]


def closed_loop_output_disturbance(profile: RigProfile, speed_hz: float, cross_feedback: bool):
    """(A, B, C, D) of the discrete closed loop of :func:`closed_loop_matrix` driven by a disturbance d_k
    added to the five sensor readings (the seed's "added on the plant output": noise, runout) with the
    measured tilt α_k = [(y_sA + d_ya) − (y_sB + d_yb)]/(l_sA + l_sB) as output:
    x_{k+1} = A x_k + B d_k,  α_k = C x_k + D d_k  (B: 5 columns in sensor order, C, D: one row)."""
    a, b, c, d = _closed_loop(profile, speed_hz, cross_feedback)
    # the loop model's d is subtracted by the ADC, this one is added: flip its sign
    tilt = np.array([[0.0, 0.0, 1.0, -1.0, 0.0]]) / (profile.sensor_a_m + profile.sensor_b_m)
    return a, -b, tilt @ c, -tilt @ d


def discrete_stability(profile: RigProfile, speed_hz: float, cross_feedback: bool) -> dict:
    """Spectral radius and the unstable modes (frequency [Hz], growth [1/s]) of the discrete closed loop."""
    A = closed_loop_matrix(profile, speed_hz, cross_feedback)
    lam = np.linalg.eigvals(A)
    T = profile.control_period_s
    s = np.log(lam[np.abs(lam) > 1e-12].astype(complex)) / T
    unstable = sorted({(round(float(z.imag) / TWO_PI, 2), round(float(z.real), 3)) for z in s if z.real > 0})
    return {'spectral_radius': float(np.max(np.abs(lam))), 'stable': bool(np.max(np.abs(lam)) < 1.0),
            'unstable_modes': unstable}


# ------------------------------------------------ nutation / precession peaks of α (window-independent)
def mode_bands(profile: RigProfile, speed_hz: float) -> dict:
    """Frequency bands [Hz] searched for the nutation (forward whirl, ≈ J_z/J_r·Ω) and precession
    (backward whirl, a few Hz) peaks of α; the same bands as ``speed_ramp.alpha_peaks``."""
    ratio = profile.inertia_polar_kgm2 / profile.inertia_radial_kgm2
    return {'nutation': (0.5 * ratio * speed_hz, min(0.97 * speed_hz, 1.3 * ratio * speed_hz)),
            'precession': (0.3, 20.0)}


def alpha_noise_gain(profile: RigProfile, speed_hz: float, cross_feedback: bool, f_hz) -> np.ndarray:
    """|α spectrum| / |ambient-noise spectrum of α| at f_hz for i.i.d. white noise on the four radial
    sensors (the seed's noise "added on the plant output", the profile's sensor_noise_m):

        G(f)² = Σ_i |H_i(e^{j2πfT})|² σ_s² / σ_α²,   σ_α² = 2 σ_s²/(l_sA + l_sB)²

    with H_i the transfer from sensor i's disturbance to the measured α
    (:func:`closed_loop_output_disturbance`).  G = 1 (0 dB) is "comparable to ambient noise"; the loop
    without feedback would give exactly 1.  Evaluated through the eigen-decomposition of A on the unit
    circle; for an unstable loop this is the two-sided (non-causal) frequency response, whose magnitude
    near a mode s_m = σ ± jω_m is ≈ |residue|/|σ| on either side of the stability boundary."""
    A, B, C, D = closed_loop_output_disturbance(profile, speed_hz, cross_feedback)
    lam, V = np.linalg.eig(A)
    cv = (C @ V)[0]                          # (n,)
    vb = np.linalg.solve(V, B[:, :4])        # (n, 4)
    z = np.exp(2j * math.pi * np.asarray(f_hz, dtype=float) * profile.control_period_s)
    h = (cv[None, :, None] * vb[None, :, :] / (z[:, None, None] - lam[None, :, None])).sum(axis=1) + D[0, :4]
    span = profile.sensor_a_m + profile.sensor_b_m
    return np.sqrt(np.sum(np.abs(h) ** 2, axis=1) * span * span / 2.0)


def gyroscopic_peaks(profile: RigProfile, speed_hz: float, df_hz: float = 0.005) -> dict:
    """Nutation and precession peaks of α's steady-state response to the seed's output noise, with and
    without the cross-feedback, from the discrete closed loop's frequency response (window-independent).

    Peaks are of :func:`alpha_noise_gain` in dB (0 dB = ambient noise), searched in :func:`mode_bands`.
    A loop with a growing mode in a band has no steady state: its peak there is unbounded (``db`` = inf)
    and the mode's growth rate [1/s] is given instead; ``two_sided_db`` is the formal unit-circle value,
    kept only to show why it is not used (it rates a mode growing at σ like one decaying at σ)."""
    out = {'speed_hz': speed_hz, 'bands_hz': mode_bands(profile, speed_hz)}
    T = profile.control_period_s
    for label, on in (('with', True), ('without', False)):
        lam = np.linalg.eigvals(closed_loop_matrix(profile, speed_hz, on))
        lam = lam[np.abs(lam) > 1e-12].astype(complex)
        s_modes = np.log(lam) / T
        res = {'stable': bool(np.max(np.abs(lam)) < 1.0)}
        for mode, (lo, hi) in out['bands_hz'].items():
            f_m = s_modes.imag / TWO_PI
            in_band = s_modes[(f_m >= lo) & (f_m <= hi)]
            least = in_band[np.argmax(in_band.real)] if in_band.size else None
            f = np.arange(lo, hi, df_hz)
            g = alpha_noise_gain(profile, speed_hz, on, f)
            i = int(np.argmax(g))
            if 0 < i < f.size - 1:               # refine the peak on a fine local grid
                f2 = np.linspace(f[i - 1], f[i + 1], 201)
                g2 = alpha_noise_gain(profile, speed_hz, on, f2)
                j = int(np.argmax(g2))
                fi, gi = float(f2[j]), float(g2[j])
            else:
                fi, gi = float(f[i]), float(g[i])
            growing = least is not None and least.real > 0.0
            res[mode] = {'freq_hz': fi, 'db': math.inf if growing else 20.0 * math.log10(gi),
                         'two_sided_db': 20.0 * math.log10(gi),
                         'mode_hz': float(least.imag / TWO_PI) if least is not None else math.nan,
                         'mode_rate_per_s': float(least.real) if least is not None else math.nan}
        out[label] = res
    out['drop_db'] = {m: out['without'][m]['db'] - out['with'][m]['db'] for m in ('nutation', 'precession')}
    return out
