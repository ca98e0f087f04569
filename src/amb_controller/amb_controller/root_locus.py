"""Root-locus lead/lag compensator design for one AMB axis (seed 003, Wang/Cui/Liu 1997).

ROS-free numerical core plus a thin CLI (``main``).  Conventions, stated once:

* Plant (seed 003 eq 1-2, toolkit sign convention of docs/CONVENTIONS.md): m·x'' = k_x·x + k_i·i + f,
  k_x > 0 destabilising, k_i > 0.  The controller feeds back i = -G_c(s)·(x - r), so the loop is
  L(s) = G_c(s)·G(s) with G(s) = k_i / (m s^2 - k_x) under negative feedback and the closed loop
  x/r = k_i G_c / (m s^2 - k_x + k_i G_c) (seed 003 eq 3; the paper's "-C2 i_c" with i_c = G_c x is the
  same loop).  Open-loop poles ±sqrt(k_x/m) (eq 6).
* Lead compensator G_c(s) = A_c·(1 + s/z)/(1 + s/p) = A_c·(1 + T_d s)/(1 + T_p s), zero at -z, pole at -p,
  0 < z < p, A_c its DC gain in A/m.  Root-locus gain K_r = A_c·k_i·p/(z·m) (the eq 9 form
  (s+p)/((s+z)(s^2 - k_x/m))).
* Dominant poles from the overshoot σp and the settling time t_s (eq 4, 7, 8):
  ζ = |ln σp| / sqrt(π² + ln² σp), ω_n = 3/(ζ t_s), P_A = -ζω_n + jω_n sqrt(1-ζ²).
  The paper's settling criterion is the envelope e^{-ζω_n t_s} = e^{-3} ≈ 5 %, i.e. a 5 % band; closed-loop
  settling times below are therefore measured with python-control ``step_info`` at a 5 % band
  (``SETTLING_BAND``), the 2 % figure is reported beside it.  The paper's P_A = -1499 ± j1530 follows from ζ
  rounded to 0.7 (``zeta_decimals=1``); the exact ζ = 0.690 gives -1500 ± j1573.
* Lead by the bisector construction (§4.1): φ = required phase lead at P_A (angle condition).  At P_A draw
  the horizontal line P_A B towards -∞ and the line P_A O to the origin; the bisector P_A D of ∠B P_A O is
  rotated by ±φ/2; the two lines cut the real axis at the pole (left) and the zero (right).
* Static error constant (eq 10): e_p = |lim_{s→0} G_c(s) G(s)| = A_c·k_i/k_x (identical to eq 10's
  K_r(P_A)·Z_j/(P_j·C1/m)).  Because G(0) < 0, the reference-step final value is e_p/(e_p - 1) and the
  position error is 1/(e_p - 1); e_p > 1 is required for stability of the DC loop.
* Ross-Warren variant (eq 9-13): A_c is fixed by e_p, the zero and pole are placed so that the angle
  condition and eq 11 hold.  With c = e_p·|G(P_A)|/|G(0)| (= e_p C1/(|P_A+P1||P_A-P1| m), eq 11 RHS) eq 12
  gives cot λ = cot φ - c/sin φ, where λ = ∠O P_A P_j (angle at P_A between the lines to the origin and to
  the compensator pole), subject to eq 13, λ < π - θ (θ = angle of P_A from the negative real axis).
  ``construction='paper'`` measures λ from the line P_A P2 to the right-half-plane open-loop pole instead
  of the origin; that reproduces the paper's printed G_D (see ``ross_warren_lead``).
* Lag network (eq 14): G_lag(s) = α(1 + T_l s)/(1 + α T_l s) (A_l = α so that |G_lag(P_A)| ≈ 1), raising e_p
  by α.  It has no integrator, so e_p stays finite (the paper's "e_p = ∞" is not what eq 14 gives).
* Amplifier: first-order current amplifier 1/(1 + s/(2π f_bw)); optional digital control at f_ctrl with a
  ZOH plant, a Tustin controller and a one-sample computation delay z^-1.
* Set-point pre-filter: F(s) = (1/T(0))·(z/p3)·(s + p3)/(s + z) cancels the closed-loop zero at -z (the
  lead's zero) and the real closed-loop pole at -p3, leaving the dominant pair, DC gain 1.
All quantities SI: kg, N/m, N/A, s, rad/s, A/m.
"""
from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field, asdict

import numpy as np

from amb_common.reporting import jsonable
from amb_common import cli
import control as ct

SETTLING_BAND = 0.05  # seed 003 eq 4: t_s = 3/(ζ ω_n) ↔ 5 % envelope

# Seed 003 Table 1 and §4.5 (axial bearing) — used only for side-by-side comparison in reports/tests.
PAPER_TABLE1 = {'mass_kg': 4.5, 'position_stiffness_n_per_m': 4.21e6, 'current_stiffness_n_per_a': 1579.0}
PAPER_SPECS = {'overshoot': 0.05, 'settling_s': 0.002, 'static_error': 5.0}
PAPER_RESULTS = {
    'p_a': complex(-1499.0, 1530.0),
    'lead_zero_rad_s': 1.0 / 9.09e-4, 'lead_pole_rad_s': 1.0 / 2.27e-4, 'lead_gain_a_per_m': 6940.0,
    'lead_phi_deg': 75.54, 'lead_k0': 1.069e7,
    'rw_kr': 4.68e6, 'rw_kr_pa': 4.70e6, 'rw_lambda_deg': 128.5, 'rw_phi_deg': 76.60,
    'rw_zero_rad_s': 1.0 / 7.55e-4, 'rw_pole_rad_s': 1.0 / 1.75e-4, 'rw_gain_a_per_m': 9042.0,
    'lag_time_constant_s': 10.0, 'lag_alpha': 3.0, 'rw_with_lag_gain_a_per_m': 2.71e4,
}


# ----------------------------------------------------------------------------------------------- inputs
def _check_positive(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f'{name} must be a finite positive number, got {value!r}')
    return value


@dataclass
class AxisPlant:
    """Single-DOF linearised AMB axis, seed 003 eq 1-2 (k_x > 0 destabilising)."""
    mass_kg: float
    position_stiffness_n_per_m: float
    current_stiffness_n_per_a: float
    amplifier_bandwidth_hz: float | None = None  # None: ideal current amplifier
    loop_delay_s: float = 0.0  # pure loop delay used by the design conditions (digital: (n + 1/2)/f_ctrl)

    def __post_init__(self):
        self.mass_kg = _check_positive('mass_kg', self.mass_kg)
        self.position_stiffness_n_per_m = _check_positive('position_stiffness_n_per_m',
                                                          self.position_stiffness_n_per_m)
        self.current_stiffness_n_per_a = _check_positive('current_stiffness_n_per_a',
                                                         self.current_stiffness_n_per_a)
        if self.amplifier_bandwidth_hz is not None:
            self.amplifier_bandwidth_hz = _check_positive('amplifier_bandwidth_hz', self.amplifier_bandwidth_hz)
        self.loop_delay_s = float(self.loop_delay_s)
        if not (math.isfinite(self.loop_delay_s) and self.loop_delay_s >= 0.0):
            raise ValueError(f'loop_delay_s must be >= 0, got {self.loop_delay_s!r}')

    def freq(self, s: complex, with_actuator: bool = False) -> complex:
        """G(s) at one complex point; with_actuator adds the amplifier and the exact delay e^{-s τ}."""
        g = complex(self.tf(with_actuator)(s))
        if with_actuator and self.loop_delay_s > 0.0:
            g *= complex(np.exp(-s * self.loop_delay_s))
        return g

    def tf(self, with_amplifier: bool = True) -> ct.TransferFunction:
        """G(s) = k_i/(m s^2 - k_x) (eq 2), optionally times the first-order amplifier."""
        g = ct.tf([self.current_stiffness_n_per_a], [self.mass_kg, 0.0, -self.position_stiffness_n_per_m])
        if with_amplifier and self.amplifier_bandwidth_hz is not None:
            g = g * ct.tf([1.0], [1.0 / (2 * math.pi * self.amplifier_bandwidth_hz), 1.0])
        return g

    def open_loop_poles(self) -> tuple[float, float]:
        """P1 = -sqrt(C1/m), P2 = +sqrt(C1/m) (eq 6)."""
        w = math.sqrt(self.position_stiffness_n_per_m / self.mass_kg)
        return -w, w


def dominant_poles(overshoot: float, settling_s: float, zeta_decimals: int | None = None) -> dict:
    """ζ, ω_n and P_A from σp and t_s (seed 003 eq 7-8). ``zeta_decimals`` rounds ζ like the paper."""
    overshoot = float(overshoot)
    if not (0.0 < overshoot < 1.0):
        raise ValueError(f'overshoot must lie in (0, 1) (a fraction, 0.05 = 5 %), got {overshoot!r}')
    settling_s = _check_positive('settling_s', settling_s)
    ln_s = math.log(overshoot)
    zeta = abs(ln_s) / math.sqrt(math.pi ** 2 + ln_s ** 2)  # eq 7
    if zeta_decimals is not None:
        zeta = round(zeta, int(zeta_decimals))
    wn = 3.0 / (settling_s * zeta)  # eq 7 (5 % envelope criterion, eq 4)
    p_a = complex(-zeta * wn, wn * math.sqrt(1.0 - zeta ** 2))  # eq 8
    return {'zeta': zeta, 'wn_rad_s': wn, 'p_a': p_a}


# ----------------------------------------------------------------------------------------- compensators
@dataclass
class LeadCompensator:
    """G_c(s) = gain·(1 + s/zero)/(1 + s/pole) [A/m]; zero/pole are the magnitudes of the real roots."""
    gain_a_per_m: float
    zero_rad_s: float
    pole_rad_s: float
    method: str = 'bisector'
    lag_time_constant_s: float | None = None  # eq 14 lag network, optional
    lag_alpha: float | None = None
    info: dict = field(default_factory=dict)

    @property
    def td_s(self) -> float:
        return 1.0 / self.zero_rad_s

    @property
    def tp_s(self) -> float:
        return 1.0 / self.pole_rad_s

    def tf(self, with_lag: bool = True) -> ct.TransferFunction:
        c = ct.tf([self.gain_a_per_m * self.td_s, self.gain_a_per_m], [self.tp_s, 1.0])
        if with_lag and self.lag_time_constant_s is not None:
            c = c * lag_network(self.lag_time_constant_s, self.lag_alpha)
        return c

    def with_lag(self, time_constant_s: float, alpha: float) -> 'LeadCompensator':
        out = LeadCompensator(**{k: v for k, v in asdict(self).items()})
        out.lag_time_constant_s = _check_positive('lag_time_constant_s', time_constant_s)
        out.lag_alpha = float(alpha)
        if out.lag_alpha <= 1.0:
            raise ValueError(f'lag_alpha must be > 1 (eq 14), got {alpha!r}')
        return out


def lag_network(time_constant_s: float, alpha: float) -> ct.TransferFunction:
    """Seed 003 eq 14 with A_l = α: α(1 + T s)/(1 + α T s), unit gain far above 1/T, DC gain α."""
    t = _check_positive('lag_time_constant_s', time_constant_s)
    if not alpha > 1.0:
        raise ValueError(f'lag_alpha must be > 1 (eq 14), got {alpha!r}')
    return ct.tf([alpha * t, alpha], [alpha * t, 1.0])


def _real_axis_hit(p_a: complex, direction_rad: float) -> float:
    """x-coordinate where the line through P_A with the given direction crosses the real axis."""
    s = math.sin(direction_rad)
    if abs(s) < 1e-12:
        raise ValueError('construction line parallel to the real axis')
    t = -p_a.imag / s
    return p_a.real + t * math.cos(direction_rad)


def required_lead_angle(plant: AxisPlant, p_a: complex, with_amplifier: bool = False) -> float:
    """φ [rad]: phase the compensator must add at P_A so that arg L(P_A) = -π (angle condition)."""
    g = plant.freq(p_a, with_amplifier)
    phi = (-math.pi - np.angle(g)) % (2 * math.pi)
    if phi > math.pi:
        phi -= 2 * math.pi
    return phi


def _gain_for_magnitude(plant: AxisPlant, p_a: complex, z: float, p: float, with_amplifier: bool) -> float:
    """A_c from the magnitude condition |G_c(P_A) G(P_A)| = 1 (the gain step of §4.5)."""
    g = plant.freq(p_a, with_amplifier)
    lead = (1 + p_a / z) / (1 + p_a / p)
    return 1.0 / abs(lead * g)


def bisector_lead(plant: AxisPlant, p_a: complex, with_amplifier: bool = False) -> LeadCompensator:
    """Lead compensator by the bisector construction of seed 003 §4.1 (Fig 2)."""
    phi = required_lead_angle(plant, p_a, with_amplifier)
    psi = math.atan2(p_a.imag, p_a.real)  # angle of P_A from the positive real axis, = ∠B P_A O
    if not (0.0 < phi < psi):
        raise ValueError(f'bisector construction needs 0 < φ < ∠B P_A O: φ = {math.degrees(phi):.2f}°, '
                         f'∠B P_A O = {math.degrees(psi):.2f}° (choose other dominant poles)')
    bisector = math.pi + psi / 2.0  # direction of P_A D
    z = -_real_axis_hit(p_a, bisector + phi / 2.0)  # right intersection: zero Z_j
    p = -_real_axis_hit(p_a, bisector - phi / 2.0)  # left intersection: pole P_j
    gain = _gain_for_magnitude(plant, p_a, z, p, with_amplifier)
    p1, p2 = plant.open_loop_poles()
    kr = abs(p_a + p) * abs(p_a - p1) * abs(p_a + p1) / abs(p_a + z)  # eq 9
    e_p = gain * plant.current_stiffness_n_per_a / plant.position_stiffness_n_per_m  # eq 10
    return LeadCompensator(gain, z, p, 'bisector',
                           info={'phi_deg': math.degrees(phi), 'kr_at_pa': kr, 'static_error': e_p,
                                 'bisector_deg': math.degrees(bisector)})


def ross_warren_lead(plant: AxisPlant, p_a: complex, static_error: float, construction: str = 'origin',
                     with_amplifier: bool = False) -> LeadCompensator:
    """Lead with a prescribed static error constant e_p (seed 003 §4.2, eq 9-13, Fig 3).

    construction='origin' (default, consistent with eq 10-11): λ = ∠O P_A P_j, A_c = e_p k_x/k_i, so the
    result meets e_p exactly and satisfies the angle and magnitude conditions at P_A.
    construction='paper': λ (still from eq 12) is measured from the line P_A P2 (P2 = +sqrt(k_x/m), the
    open-loop RHP pole) — the geometry that reproduces the paper's printed G_D; A_c then follows from the
    magnitude condition and e_p is NOT met (reported in info['static_error']).
    """
    e_p = _check_positive('static_error', static_error)
    if construction not in ('origin', 'paper'):
        raise ValueError(f"construction must be 'origin' or 'paper', got {construction!r}")
    phi = required_lead_angle(plant, p_a, with_amplifier)
    if not phi > 0.0:
        raise ValueError(f'no phase lead required at P_A (φ = {math.degrees(phi):.2f}°)')
    g_pa = abs(plant.freq(p_a, with_amplifier))
    g_0 = abs(plant.freq(0.0, with_amplifier))
    c = e_p * g_pa / g_0  # eq 11 right-hand side, = e C1/(|P_A+P1||P_A-P1| m) for the ideal plant
    p1, _p2 = plant.open_loop_poles()
    kr_target = e_p * plant.position_stiffness_n_per_m / plant.mass_kg  # "K_r" of §4.5 (= e C1/m)
    kr_pa_plant = abs(p_a - p1) * abs(p_a + p1)  # "K_r(P_A)" of §4.5 (|P_A+P1||P_A-P1|)
    cot_lambda = 1.0 / math.tan(phi) - c / math.sin(phi)  # eq 12
    lam = math.atan2(1.0, cot_lambda)  # λ in (0, π)
    psi = math.atan2(p_a.imag, p_a.real)
    theta = math.pi - psi
    vertex = 0.0 if construction == 'origin' else -p1
    ref = math.atan2(p_a.imag, p_a.real - vertex)  # direction angle of (P_A - vertex)
    theta_p = ref - lam  # angle of (P_A + p) seen from the compensator pole
    theta_z = theta_p + phi
    if not (lam < math.pi - theta and theta_p > 0.0 and theta_z < math.pi):  # eq 13
        raise ValueError(f'Ross-Warren construction infeasible for e_p = {e_p:g}: λ = {math.degrees(lam):.2f}°, '
                         f'π - θ = {math.degrees(math.pi - theta):.2f}° (eq 13); lower static_error or move P_A')
    p = -p_a.real + p_a.imag / math.tan(theta_p)
    z = -p_a.real + p_a.imag / math.tan(theta_z)
    if not (0.0 < z < p):
        raise ValueError(f'Ross-Warren construction gives a zero at {-z:g} and pole at {-p:g} rad/s '
                         f'(needs 0 < z < p); lower static_error or move P_A')
    if construction == 'origin':
        gain = e_p * g_0 ** -1  # A_c = e_p / |G(0)| = e_p k_x / k_i
    else:
        gain = _gain_for_magnitude(plant, p_a, z, p, with_amplifier)
    e_achieved = gain * g_0
    kr = abs(p_a + p) * kr_pa_plant / abs(p_a + z)  # eq 9 with the new zero/pole
    return LeadCompensator(gain, z, p, f'ross-warren/{construction}',
                           info={'phi_deg': math.degrees(phi), 'lambda_deg': math.degrees(lam),
                                 'eq11_rhs': c, 'kr_target': kr_target, 'kr_pa_plant': kr_pa_plant,
                                 'kr_at_pa': kr, 'static_error': e_achieved,
                                 'static_error_requested': e_p,
                                 'eq13_limit_deg': math.degrees(math.pi - theta)})


# ----------------------------------------------------------------------------------------- analysis
def closed_loop(plant: AxisPlant, comp: LeadCompensator, with_amplifier: bool = True,
                control_rate_hz: float | None = None, delay_samples: int = 1, with_lag: bool = True):
    """Reference-to-position closed loop T = L/(1+L) (eq 3); discrete if control_rate_hz is given."""
    g = plant.tf(with_amplifier)
    c = comp.tf(with_lag)
    if control_rate_hz is None:
        return ct.feedback(c * g, 1)
    ts = 1.0 / _check_positive('control_rate_hz', control_rate_hz)
    gd = ct.sample_system(g, ts, method='zoh')
    cd = ct.sample_system(c, ts, method='tustin')
    delay = ct.tf([1.0], [1.0] + [0.0] * int(delay_samples), ts) if delay_samples > 0 else 1
    return ct.feedback(cd * delay * gd, 1)


def prefilter(plant: AxisPlant, comp: LeadCompensator, cancel_real_pole: bool = True,
              with_amplifier: bool = False, loop=None) -> ct.TransferFunction:
    """Set-point pre-filter F(s) cancelling the lead's closed-loop zero (and the real closed-loop pole).

    The ideal-amplifier closed loop (eq 3) is T = k_i A_c (p/z)(s+z)/((m s^2-k_x)(s+p) + k_i A_c (p/z)(s+z)):
    it keeps the lead zero at -z near the dominant poles, which raises the overshoot.
    F = (1/T(0))·(z/p3)(s+p3)/(s+z) removes it (p3 = real closed-loop pole nearest -z), leaving the dominant
    pair with DC gain 1; with cancel_real_pole=False, F = (1/T(0))·z/(s+z).  ``loop`` (continuous or
    discrete closed loop) overrides the loop whose real pole is cancelled.
    """
    t = loop if loop is not None else closed_loop(plant, comp, with_amplifier=with_amplifier, with_lag=False)
    t0 = float(np.real(ct.dcgain(t)))
    z = comp.zero_rad_s
    real = [pp.real for pp in continuous_poles(t) if abs(pp.imag) < 1e-6 * max(1.0, abs(pp))]
    if not cancel_real_pole or not real:
        return ct.tf([z / t0], [1.0, z])
    p3 = -min(real, key=lambda r: abs(r + z))
    return ct.tf([z / (p3 * t0), z / t0], [1.0, z])


def step_metrics(sys_cl, settling_band: float = SETTLING_BAND) -> dict:
    """Overshoot [fraction] and settling time [s] of the unit-step response (python-control step_info)."""
    info = ct.step_info(sys_cl, SettlingTimeThreshold=settling_band)
    info2 = ct.step_info(sys_cl, SettlingTimeThreshold=0.02)
    return {'overshoot': info['Overshoot'] / 100.0, 'settling_s': info['SettlingTime'],
            'settling_2pct_s': info2['SettlingTime'], 'rise_s': info['RiseTime'],
            'final_value': info['SteadyStateValue'], 'settling_band': settling_band}


def continuous_poles(sys_cl) -> np.ndarray:
    """Closed-loop poles in the s-plane (discrete poles mapped by s = ln z / T)."""
    p = np.asarray(ct.poles(sys_cl), dtype=complex)
    if ct.isdtime(sys_cl, strict=True):
        p = np.log(p) / sys_cl.dt
    return p[np.argsort(np.abs(p))]


def dominant_pole(poles: np.ndarray) -> complex:
    """The complex pole with positive imaginary part and the smallest damping distance to the jω axis."""
    cplx = [p for p in poles if p.imag > 1e-6 * abs(p)]
    return min(cplx, key=lambda p: -p.real) if cplx else complex(max(poles, key=lambda p: p.real))


def analyse(plant: AxisPlant, comp: LeadCompensator, control_rate_hz: float | None = None,
            delay_samples: int = 1, prefilter_with_amplifier: bool = False) -> dict:
    """Closed-loop poles and step metrics: ideal amplifier / real amplifier / digital, with and w/o pre-filter."""
    cases = {}
    variants = [('ideal amplifier', False, None)]
    if plant.amplifier_bandwidth_hz is not None:
        variants.append((f'amplifier {plant.amplifier_bandwidth_hz:g} Hz', True, None))
    if control_rate_hz is not None:
        variants.append((f'amplifier + {control_rate_hz:g} Hz digital, {delay_samples} sample delay', True,
                         control_rate_hz))
    for name, amp, rate in variants:
        t = closed_loop(plant, comp, with_amplifier=amp, control_rate_hz=rate, delay_samples=delay_samples)
        # pre-filter: from the ideal loop, or (design with actuator) from the loop analysed
        f = prefilter(plant, comp, loop=t if prefilter_with_amplifier and amp else None)
        fd = f if rate is None else ct.sample_system(f, 1.0 / rate, method='tustin')
        poles = continuous_poles(t)
        stable = bool(np.all(poles.real < 0))
        entry = {'poles': poles, 'stable': stable}
        if stable:
            entry['step'] = step_metrics(t)
            entry['step_prefilter'] = step_metrics(fd * t)
        cases[name] = entry
    return cases


def discrete_controller(comp: LeadCompensator, control_rate_hz: float, with_lag: bool = True,
                        prewarp_rad_s: float | None = None) -> ct.TransferFunction:
    """The designed controller as a discrete transfer function C(z) [A/m] at the control rate (Tustin).

    Lead alone: C(z) = (b0 + b1 z^-1)/(1 + a1 z^-1) (a filtered-PD form); with the eq 14 lag one order more.
    ``prewarp_rad_s`` (e.g. |P_A|) keeps the phase exact at that frequency.
    """
    ts = 1.0 / _check_positive('control_rate_hz', control_rate_hz)
    return ct.sample_system(comp.tf(with_lag), ts, method='tustin', prewarp_frequency=prewarp_rad_s)


def discrete_coefficients(cd: ct.TransferFunction) -> dict:
    """Numerator/denominator coefficients in z^-1 with a0 = 1 (for a difference-equation implementation)."""
    num = np.atleast_1d(np.squeeze(cd.num[0][0])).astype(float)
    den = np.atleast_1d(np.squeeze(cd.den[0][0])).astype(float)
    num = np.concatenate([np.zeros(len(den) - len(num)), num])
    return {'b': (num / den[0]).tolist(), 'a': (den / den[0]).tolist(), 'dt_s': float(cd.dt)}


# ----------------------------------------------------------------------------------------- reporting
def _c(p: complex) -> str:
    return f'{p.real:.1f} {"+" if p.imag >= 0 else "-"} j{abs(p.imag):.1f}'


def _pct(ours: float, paper: float) -> str:
    return f'{100.0 * (ours - paper) / paper:+.1f} %'


def _comp_rows(comp: LeadCompensator, paper: tuple | None) -> list[str]:
    rows = [f'| gain A_c [A/m] | {comp.gain_a_per_m:.1f} |', f'| zero [rad/s] (T_d [s]) | '
            f'{comp.zero_rad_s:.1f} ({comp.td_s:.3e}) |', f'| pole [rad/s] (T_p [s]) | '
            f'{comp.pole_rad_s:.1f} ({comp.tp_s:.3e}) |']
    if paper:
        pz, pp, pg = paper
        rows[0] = rows[0][:-1] + f'| {pg:.1f} | {_pct(comp.gain_a_per_m, pg)} |'
        rows[1] = rows[1][:-1] + f'| {pz:.1f} ({1/pz:.3e}) | {_pct(comp.zero_rad_s, pz)} |'
        rows[2] = rows[2][:-1] + f'| {pp:.1f} ({1/pp:.3e}) | {_pct(comp.pole_rad_s, pp)} |'
    return rows


def is_paper_case(plant: AxisPlant, overshoot: float, settling_s: float) -> bool:
    return (math.isclose(plant.mass_kg, PAPER_TABLE1['mass_kg'])
            and math.isclose(plant.position_stiffness_n_per_m, PAPER_TABLE1['position_stiffness_n_per_m'])
            and math.isclose(plant.current_stiffness_n_per_a, PAPER_TABLE1['current_stiffness_n_per_a'])
            and math.isclose(overshoot, PAPER_SPECS['overshoot'])
            and math.isclose(settling_s, PAPER_SPECS['settling_s']))


def design(plant: AxisPlant, overshoot: float, settling_s: float, static_error: float | None = None,
           zeta_decimals: int | None = None, lag: tuple[float, float] | None = None,
           design_with_amplifier: bool = False) -> dict:
    """Full design: dominant poles, bisector lead, optional Ross-Warren lead and eq 14 lag."""
    dp = dominant_poles(overshoot, settling_s, zeta_decimals)
    out = {'dominant': dp, 'lead': bisector_lead(plant, dp['p_a'], design_with_amplifier)}
    if static_error is not None:
        rw = ross_warren_lead(plant, dp['p_a'], static_error, 'origin', design_with_amplifier)
        if lag is not None:
            rw = rw.with_lag(*lag)
        out['ross_warren'] = rw
    return out


def _metrics_table(title: str, plant: AxisPlant, comp: LeadCompensator, overshoot: float, settling_s: float,
                   control_rate_hz, delay_samples, prefilter_with_amplifier=False) -> tuple[list[str], dict]:
    res = analyse(plant, comp, control_rate_hz, delay_samples, prefilter_with_amplifier)
    lines = [f'#### Closed loop: {title}', '',
             '| case | dominant pole [1/s] | all poles [1/s] | overshoot | t_s (5 %) | t_s (2 %) | '
             'overshoot w/ pre-filter | t_s (5 %) w/ pre-filter |', '|---|---|---|---|---|---|---|---|']
    for name, e in res.items():
        poles = ', '.join(_c(p) for p in e['poles'] if p.imag >= 0)
        if e['stable']:
            s, sf = e['step'], e['step_prefilter']
            lines.append(f'| {name} | {_c(dominant_pole(e["poles"]))} | {poles} | {100*s["overshoot"]:.1f} % | '
                         f'{1e3*s["settling_s"]:.2f} ms | {1e3*s["settling_2pct_s"]:.2f} ms | '
                         f'{100*sf["overshoot"]:.1f} % | {1e3*sf["settling_s"]:.2f} ms |')
        else:
            lines.append(f'| {name} | UNSTABLE | {poles} | - | - | - | - | - |')
    lines.append(f'| spec | | | ≤ {100*overshoot:.0f} % | ≤ {1e3*settling_s:.2f} ms | | ≤ {100*overshoot:.0f} % '
                 f'| ≤ {1e3*settling_s:.2f} ms |')
    lines.append('')
    return lines, res


def report(plant: AxisPlant, overshoot: float, settling_s: float, static_error: float | None,
           control_rate_hz: float | None, delay_samples: int, lag, zeta_decimals, design_with_amplifier):
    """Markdown report and a JSON-able dict."""
    d = design(plant, overshoot, settling_s, static_error, zeta_decimals, lag, design_with_amplifier)
    dp = d['dominant']
    p1, p2 = plant.open_loop_poles()
    paper = is_paper_case(plant, overshoot, settling_s)
    L = ['# Root-locus design (seed 003)', '',
         f'Plant: m = {plant.mass_kg:g} kg, k_x = {plant.position_stiffness_n_per_m:g} N/m, '
         f'k_i = {plant.current_stiffness_n_per_a:g} N/A, amplifier '
         f'{"ideal" if plant.amplifier_bandwidth_hz is None else f"{plant.amplifier_bandwidth_hz:g} Hz"}'
         f'{"" if not design_with_amplifier else f" (included in the design, loop delay {plant.loop_delay_s:.3g} s)"}. '
         f'Specs: σp ≤ {100*overshoot:g} %, t_s ≤ {1e3*settling_s:g} ms (5 % band, eq 4).', '',
         '## Poles', '', '| quantity | ours |' + (' paper | diff |' if paper else ''),
         '|---|---|' + ('---|---|' if paper else ''),
         f'| open-loop P1, P2 [1/s] (eq 6) | {p1:.1f}, {p2:.1f} |' + (' | |' if paper else ''),
         f'| ζ (eq 7) | {dp["zeta"]:.4f} |' + (' 0.7 (rounded) | |' if paper else ''),
         f'| ω_n [rad/s] (eq 7) | {dp["wn_rad_s"]:.1f} |' + (' | |' if paper else ''),
         f'| P_A [1/s] (eq 8) | {_c(dp["p_a"])} |' + (f' {_c(PAPER_RESULTS["p_a"])} | '
                                                       f're {_pct(dp["p_a"].real, -1499)}, im '
                                                       f'{_pct(dp["p_a"].imag, 1530)} |' if paper else ''), '']
    out = {'plant': asdict(plant), 'specs': {'overshoot': overshoot, 'settling_s': settling_s,
                                             'static_error': static_error},
           'dominant': {'zeta': dp['zeta'], 'wn_rad_s': dp['wn_rad_s'], 'p_a': [dp['p_a'].real, dp['p_a'].imag]}}
    comps = [('lead (bisector, §4.1)', d['lead'], None)]
    if 'ross_warren' in d:
        comps.append((f'Ross-Warren lead, e_p = {static_error:g} (§4.2)', d['ross_warren'], None))
    if paper:
        dpp = dominant_poles(overshoot, settling_s, zeta_decimals=1)
        comps.append(('paper reproduction: lead with ζ rounded to 0.7', bisector_lead(plant, dpp['p_a']),
                      (PAPER_RESULTS['lead_zero_rad_s'], PAPER_RESULTS['lead_pole_rad_s'],
                       PAPER_RESULTS['lead_gain_a_per_m'])))
        e = static_error if static_error is not None else PAPER_SPECS['static_error']
        comps.append((f'paper reproduction: Ross-Warren e_p = {e:g}, ζ = 0.7, λ from line P_A P2',
                      ross_warren_lead(plant, dpp['p_a'], e, 'paper'),
                      (PAPER_RESULTS['rw_zero_rad_s'], PAPER_RESULTS['rw_pole_rad_s'],
                       PAPER_RESULTS['rw_gain_a_per_m'])))
        comps.append(('paper G_c as printed', LeadCompensator(PAPER_RESULTS['lead_gain_a_per_m'],
                                                              PAPER_RESULTS['lead_zero_rad_s'],
                                                              PAPER_RESULTS['lead_pole_rad_s'], 'paper'), None))
    out['compensators'] = {}
    L += ['## Compensators', '']
    for title, comp, ref in comps:
        L += [f'### {title}', '', '| quantity | ours |' + (' paper | diff |' if ref else ''),
              '|---|---|' + ('---|---|' if ref else '')]
        L += _comp_rows(comp, ref)
        for k, v in comp.info.items():
            L.append(f'| {k} | {v:.6g} |' + (' | |' if ref else ''))
        if ref and 'lambda_deg' in comp.info:
            L.append(f'| λ vs paper | {comp.info["lambda_deg"]:.2f}° | {PAPER_RESULTS["rw_lambda_deg"]}° | |')
            L.append(f'| K_r = e C1/m | {comp.info["kr_target"]:.4g} | {PAPER_RESULTS["rw_kr"]:.3g} | |')
            L.append(f'| K_r(P_A) = |P_A+P1||P_A-P1| | {comp.info["kr_pa_plant"]:.4g} | '
                     f'{PAPER_RESULTS["rw_kr_pa"]:.3g} | |')
        L.append('')
        lines, res = _metrics_table(title, plant, comp, overshoot, settling_s, control_rate_hz, delay_samples,
                                    design_with_amplifier and comp.method != 'paper')
        L += lines
        out['compensators'][title] = {'gain_a_per_m': comp.gain_a_per_m, 'zero_rad_s': comp.zero_rad_s,
                                      'pole_rad_s': comp.pole_rad_s, 'method': comp.method,
                                      'lag_time_constant_s': comp.lag_time_constant_s, 'lag_alpha': comp.lag_alpha,
                                      'info': comp.info, 'closed_loop': jsonable(res)}
    if control_rate_hz is not None:
        cd = discrete_controller(d['lead'], control_rate_hz, prewarp_rad_s=abs(dp['p_a']))
        co = discrete_coefficients(cd)
        L += ['## Discrete lead controller (Tustin, prewarped at |P_A|)', '',
              f'C(z) = ({co["b"][0]:.6g} + {co["b"][1]:.6g} z^-1)/(1 + {co["a"][1]:.6g} z^-1) A/m at '
              f'{control_rate_hz:g} Hz', '']
        out['discrete_lead'] = co
    L += ['Notes: the lead zero lies near the dominant poles, so the reference-step overshoot exceeds the '
          'σp used to place P_A; the pre-filter F(s) (see `prefilter`) cancels that zero and the real '
          'closed-loop pole. Disturbance (force) rejection is set by the loop itself and is unaffected.', '']
    return '\n'.join(L), out, d


def make_plots(plant: AxisPlant, d: dict, plots_dir: str, control_rate_hz=None, delay_samples=1) -> list[str]:
    """Root locus of L = G_c G (python-control root_locus_plot) and reference-step responses."""
    plt = cli.pyplot()
    os.makedirs(plots_dir, exist_ok=True)
    files = []
    p_a = d['dominant']['p_a']
    comps = [('lead', d['lead'])] + ([('ross_warren', d['ross_warren'])] if 'ross_warren' in d else [])
    for name, comp in comps:
        lead_only = LeadCompensator(1.0, comp.zero_rad_s, comp.pole_rad_s)
        loop = lead_only.tf() * plant.tf(with_amplifier=False)
        k_design = comp.gain_a_per_m
        gains = np.concatenate([np.linspace(0, 4 * k_design, 2000)])
        fig, ax = plt.subplots(figsize=(7, 6))
        plt.sca(ax)
        ct.root_locus_plot(loop, gains=gains, ax=ax)
        ax.plot([p_a.real, p_a.real], [p_a.imag, -p_a.imag], 'r*', ms=12, label='P_A (design)')
        cl = ct.poles(ct.feedback(comp.tf(with_lag=False) * plant.tf(False), 1))
        ax.plot(cl.real, cl.imag, 'ks', mfc='none', ms=9, label=f'closed loop, A_c = {k_design:.0f} A/m')
        w = 3 * max(abs(p_a), comp.zero_rad_s)
        ax.set_xlim(-max(1.2 * comp.pole_rad_s, w), 1.5 * plant.open_loop_poles()[1])
        ax.set_ylim(-w, w)
        hl = [(h, lab) for h, lab in zip(*ax.get_legend_handles_labels()) if not lab.startswith('sys')]
        ax.legend([h for h, _ in hl], [lab for _, lab in hl], loc='upper left')
        ax.set_title(f'Root locus, {comp.method}: zero {-comp.zero_rad_s:.0f}, pole {-comp.pole_rad_s:.0f} 1/s')
        fn = os.path.join(plots_dir, f'root_locus_{name}.png')
        fig.savefig(fn, dpi=120)
        plt.close(fig)
        files.append(fn)
        fig, ax = plt.subplots(figsize=(8, 5))
        f = prefilter(plant, comp)
        t_end = 8e-3
        tt = np.linspace(0, t_end, 4000)
        for label, sysc in [('ideal amplifier', closed_loop(plant, comp, with_amplifier=False)),
                            ('ideal amplifier + pre-filter', f * closed_loop(plant, comp, with_amplifier=False))]:
            r = ct.step_response(sysc, tt)
            ax.plot(r.time * 1e3, r.outputs / r.outputs[-1], label=label)
        if plant.amplifier_bandwidth_hz is not None:
            t = closed_loop(plant, comp)
            if np.all(ct.poles(t).real < 0):
                r = ct.step_response(f * t, tt)
                ax.plot(r.time * 1e3, r.outputs / r.outputs[-1], label='amplifier + pre-filter')
        if control_rate_hz is not None:
            t = closed_loop(plant, comp, control_rate_hz=control_rate_hz, delay_samples=delay_samples)
            if np.all(np.abs(ct.poles(t)) < 1):
                fd = ct.sample_system(f, 1.0 / control_rate_hz, method='tustin')
                r = ct.step_response(fd * t, np.arange(0, t_end, 1.0 / control_rate_hz))
                ax.step(r.time * 1e3, r.outputs / r.outputs[-1], where='post', label='digital + pre-filter')
        ax.axhline(1.05, color='grey', ls=':')
        ax.axhline(0.95, color='grey', ls=':')
        ax.axvline(d['dominant']['zeta'] and 1e3 * 3 / (d['dominant']['zeta'] * d['dominant']['wn_rad_s']),
                   color='grey', ls='--')
        ax.set_xlabel('t [ms]')
        ax.set_ylabel('x / x_final')
        ax.grid(True)
        ax.legend()
        ax.set_title(f'Reference step, {comp.method}')
        fn = os.path.join(plots_dir, f'step_{name}.png')
        fig.savefig(fn, dpi=120)
        plt.close(fig)
        files.append(fn)
    return files


@cli.command('root_locus_design', ValueError)
def main(argv=None) -> int:
    ap = cli.ArgumentParser(prog='root_locus_design', description=__doc__.split('\n')[0])
    ap.add_argument('--mass-kg', type=cli.positive_float, default=PAPER_TABLE1['mass_kg'])
    ap.add_argument('--position-stiffness', type=cli.positive_float, default=PAPER_TABLE1['position_stiffness_n_per_m'],
                    help='k_x [N/m], > 0 (destabilising)')
    ap.add_argument('--current-stiffness', type=cli.positive_float, default=PAPER_TABLE1['current_stiffness_n_per_a'],
                    help='k_i [N/A]')
    ap.add_argument('--overshoot', type=cli.fraction, default=PAPER_SPECS['overshoot'], help='σp as a fraction')
    ap.add_argument('--settling-s', type=cli.positive_float, default=PAPER_SPECS['settling_s'],
                    help='t_s [s] (5 %% band)')
    ap.add_argument('--static-error', type=cli.positive_float, default=None, help='e_p for the Ross-Warren variant')
    ap.add_argument('--lag', type=cli.positive_float, nargs=2, metavar=('T_S', 'ALPHA'), default=None,
                    help='add the eq 14 lag network to the Ross-Warren design (paper: 10 3)')
    ap.add_argument('--amplifier-bandwidth-hz', type=cli.positive_float, default=None)
    ap.add_argument('--design-with-amplifier', action='store_true',
                    help='include the amplifier lag in the angle/magnitude conditions')
    ap.add_argument('--control-rate-hz', type=cli.positive_float, default=None)
    ap.add_argument('--delay-samples', type=cli.non_negative_int, default=1)
    ap.add_argument('--zeta-decimals', type=cli.non_negative_int, default=None,
                    help='round ζ like the paper (1 → 0.7)')
    ap.add_argument('--json', default=None, help='write the results to this JSON file')
    ap.add_argument('--plots', default=None, help='write root-locus and step plots into this directory')
    a = ap.parse_args(argv)
    delay_s = 0.0
    if a.design_with_amplifier and a.control_rate_hz:
        delay_s = (a.delay_samples + 0.5) / a.control_rate_hz  # computation delay + ZOH half sample
    plant = AxisPlant(a.mass_kg, a.position_stiffness, a.current_stiffness, a.amplifier_bandwidth_hz,
                      delay_s)
    text, out, d = report(plant, a.overshoot, a.settling_s, a.static_error, a.control_rate_hz,
                          a.delay_samples, a.lag, a.zeta_decimals, a.design_with_amplifier)
    print(text)
    if a.plots:
        for fn in make_plots(plant, d, a.plots, a.control_rate_hz, a.delay_samples):
            print(f'wrote {fn}')
    if a.json:
        cli.write_json(a.json, out)
        print(f'wrote {a.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
