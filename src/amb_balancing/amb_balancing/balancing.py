"""Field balancing of a rigid rotor on active magnetic bearings (thesis, seed 000, chapter 4). ROS-free core.

Conventions are those of ``docs/CONVENTIONS.md``; what this module adds is written down here.

Complex notation (thesis eq 4.34)
---------------------------------
η = x + j·y (translation of the geometric centre), v = β − j·α (tilt), so a point of the axis at axial
position z moves by x(z) + j·y(z) = η + z·v.  A synchronous *forward* orbit η = H·e^{jθ} has x-phasor H and
y-phasor −jH (CONVENTIONS: a·cos(θ + φ) ↔ a·e^{jφ}), so from the fitted channel phasors X, Y of one plane
the forward component is H = (X + jY)/2 (the backward one, (X̄ − jȲ)/2 conjugated, is ≈ 0 on this isotropic
rig and is only reported).

Unbalance is described by one phasor per correction plane, U_P = Σ m·r·e^{jφ} [kg·m] in the rotor frame
(φ from the rotor-angle zero in the direction of rotation), i.e. exactly ``UnbalanceMass.phasor_kgm()``.
Static and couple unbalance: U_s = U_A + U_B, U_c = z_cA·U_A + z_cB·U_B (z signed, eq 4.41–4.43).  The thesis'
ξ·e^{jθ_s} = U_s/m and σ·e^{jγ} = U_c/(I_r − I_z) (eq 2.5, 4.35).

Synchronous equations of motion (eq 4.29–4.31 re-derived with the sign of CONVENTIONS, k_x > 0)
---------------------------------------------------------------------------------------------------
With bearing forces F_b = k_x·(η + z_b·v) + k_i·i_b (complex i_b = forward current phasor at bearing b)
and the gyroscopic coupling of ``rotor_model`` (I_r·v̈ − j·I_z·Ω·v̇ = moment), the 1× steady state is

    Ω²·[U_s, U_c]ᵀ = A(Ω)·[η, v]ᵀ − k_i·T_b·[i_A, i_B]ᵀ,        T_b = [[1, 1], [z_bA, z_bB]]
    A(Ω) = −[[m·Ω² + 2k_x,          k_x·(z_bA + z_bB)               ],
             [k_x·(z_bA + z_bB),    (I_r − I_z)·Ω² + k_x·(z_bA² + z_bB²)]]

which holds under *any* controller.  The thesis' three no-trial-weight methods are special cases:

* zero current (eq 4.19–4.22, 4.36–4.40): i = 0 ⇒ Ω²·U = A·[η, v].  The thesis additionally assumes
  l_bA = l_bB (eq 4.33, decoupling translation and tilt), G = 0 (assumption 2) and writes eq 4.40 with
  ξ = A_η·(mΩ² + 2k_s)/(mΩ²) and the phase read directly from the displacement.  Physically (eq 4.37)
  η_g = −mΩ²/(mΩ² + 2k_x)·ξ: the geometric centre moves *opposite* to the mass centre above any
  resonance, so with k_s = k_x > 0 the magnitude factor is right but the phase needs +π; with eq 2.4's
  k_s = −2.38e5 the factor would be (mΩ² − 2k_x)/(mΩ²), 10 % off at 250 Hz.  ``method='zero_current_thesis'``
  implements eq 4.40 under the thesis' assumptions (with the +π and k_s = k_x), ``'zero_current'`` the
  exact 2×2 form above (gyroscopics, l_bA ≠ l_bB kept), ``'general'`` adds the measured residual current.
* zero displacement (eq 4.12–4.14): η = v = 0 ⇒ Ω²·U = −k_i·T_b·i (ξ = k_i·A_i/(mΩ²), φ = φ_i + π).
* zero force (eq 4.15–4.18): the bearing force vanishes ⇒ U_s = −m·η, U_c = −(I_r − I_z)·v (the thesis
  writes φ_0 = φ_z; the geometric centre sits opposite the mass centre, so physically φ_0 = φ_z + π).

η and v come from the two sensor planes: [S_A, S_B] = T_s·[η, v], T_s = [[1, z_sA], [1, z_sB]].

Sensor runout
-------------
The ADC sees q_s − Θq_s (eq 2.8).  For harmonic order 1 the simulator's runout is a pure forward circle,
R_P = A_1·e^{jφ_1} per sensor plane, indistinguishable at one speed from a synchronous response; the
thesis simply neglects it (eq 4.38).  Two compensations are implemented:

* slow roll: a capture at low speed under the ordinary PID, where the unbalance response is ∝ Ω².  Note that
  on an AMB the levitated rotor partly follows the runout (the loop tracks the measured signal), so
  S_slow = (T − I)·R + G_pid·U, not −R; ``runout_from_slow_roll`` inverts the loop model's T − I
  (optionally removing the predicted slow-roll unbalance response of a first estimate);
* model-based multi-speed (the two-speed idea of §4.1.2 applied to the model): every capture i gives
  S_i = G_i·U − R with G_i the model's 2×2 map (zero-current rotor or PID loop), R shared;
  ``identify_with_runout`` solves the stacked system in least squares for U and R together.

Correction masses (eq 4.41–4.48)
--------------------------------
Adding C_P = m_P·r·e^{jφ_P} on each plane must cancel static and couple unbalance:
T_c·[C_A, C_B] = −T_c·[U_A, U_B] with T_c = [[1, 1], [z_cA, z_cB]] (eq 4.43, 4.46 in complex form), i.e.
C_P = −U_P: the same magnitude, 180° opposite (thesis §4.4).  Eq 4.44/4.47 write the couple with I_r·σ;
with σ as defined above the product of inertia is (I_r − I_z)·σ.  ``round_correction`` places the masses
on a real disc (n holes, a mass step): 'nearest' (one hole) or 'split' (two neighbouring holes).

Trial-weight baselines (§4.1)
-----------------------------
``influence_coefficients`` (eq 4.1–4.4) with complex vibration vectors A, B = the forward 1× displacement
phasors at sensor planes A and B, trial masses as complex mass phasors m·e^{jφ} [kg]; ``two_speed=True``
uses the differences of the vectors at Ω_0 and Ω_1 (§4.1.2), which cancels speed-independent runout.
The premise holds only when the runout *appears* the same at both speeds: under zero-current control the
sensor shows −R at every speed, but under PID it shows (T(Ω) − I)·R (≈ 0.77−0.26j at 40 Hz, −1.23−0.44j
at 250 Hz on the thesis rig), so a difference of a PID capture and a zero-current one (or of two PID
captures) does not cancel it.  ``influence_with_runout`` solves for R with the runout map of each
capture (−I or the loop model's T − I) and reduces to the difference method when both maps are −I.

Refusals
--------
:class:`BalancingRefused` with the reason: speed near a rigid-body resonance of the PID-levitated rotor
(where the thesis says the output sensitivity peaks and zero-current control converges poorly, 70–100 Hz
on its rig) or near a singularity of A(Ω) (a resonance of the zero-current rotor, possible e.g. for a disc
rotor with I_z > I_r); too few revolutions; no (or a frozen) rotor angle; a rotor that touched down.
"""
from __future__ import annotations

import cmath
import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from amb_balancing.harmonics import fit_harmonics, whole_revolutions
from amb_controller.loop_model import LoopModel
from amb_controller.plugins import build_plugins

TWO_PI = 2.0 * math.pi
PLANES = ('A', 'B')
FIT_ORDERS = (1, 2, 3, 4, 5, 6, 7, 8)


class BalancingRefused(RuntimeError):
    """The procedure refuses to identify / balance; ``reason`` says why."""

    def __init__(self, reason: str, code: str = ''):
        self.reason = reason
        self.code = code
        super().__init__(reason)


# ---------------------------------------------------------------------------------------- geometry
@dataclass(frozen=True)
class Geometry:
    """The rotor data the identification needs (from a RigProfile)."""

    mass_kg: float
    inertia_radial_kgm2: float
    inertia_polar_kgm2: float
    z_bearing: tuple[float, float]
    z_sensor: tuple[float, float]
    z_correction: tuple[float, float]
    k_x: float
    k_i: float
    radius_m: float

    @classmethod
    def from_profile(cls, profile) -> 'Geometry':
        p = profile
        return cls(p.mass_kg, p.inertia_radial_kgm2, p.inertia_polar_kgm2,
                   (-p.bearing_a_m, p.bearing_b_m), (-p.sensor_a_m, p.sensor_b_m),
                   (-p.correction_plane_a_m, p.correction_plane_b_m),
                   p.position_stiffness_n_per_m, p.current_stiffness_n_per_a, p.correction_radius_m)

    @property
    def t_sensor(self) -> np.ndarray:
        return np.array([[1.0, self.z_sensor[0]], [1.0, self.z_sensor[1]]])

    @property
    def t_bearing(self) -> np.ndarray:
        return np.array([[1.0, 1.0], [self.z_bearing[0], self.z_bearing[1]]])

    @property
    def t_correction(self) -> np.ndarray:
        return np.array([[1.0, 1.0], [self.z_correction[0], self.z_correction[1]]])


def _geometry(profile_or_geometry) -> Geometry:
    return profile_or_geometry if isinstance(profile_or_geometry, Geometry) else Geometry.from_profile(
        profile_or_geometry)


def zero_current_matrix(geom: Geometry, speed_hz: float, gyroscopic: bool = True,
                        position_stiffness_per_bearing=None) -> np.ndarray:
    """A(Ω) of the module docstring: Ω²·[U_s, U_c] = A·[η, v] − k_i·T_b·i.  With k_x per bearing [A, B]
    the stiffness terms are Σ k_xb·[1, z_b; z_b, z_b²] (2k_x, k_x·Σz_b, k_x·Σz_b² for equal bearings)."""
    w2 = (TWO_PI * speed_hz) ** 2
    zb = geom.z_bearing
    ip = geom.inertia_polar_kgm2 if gyroscopic else 0.0
    if position_stiffness_per_bearing is not None:
        k = np.asarray(position_stiffness_per_bearing, dtype=float)
        z = np.asarray(zb, dtype=float)
        return -np.array([[geom.mass_kg * w2 + k.sum(), k @ z],
                          [k @ z, (geom.inertia_radial_kgm2 - ip) * w2 + k @ (z * z)]], dtype=complex)
    s1 = zb[0] + zb[1]
    s2 = zb[0] ** 2 + zb[1] ** 2
    return -np.array([[geom.mass_kg * w2 + 2.0 * geom.k_x, geom.k_x * s1],
                      [geom.k_x * s1, (geom.inertia_radial_kgm2 - ip) * w2 + geom.k_x * s2]], dtype=complex)


def zero_current_response(profile, speed_hz: float) -> np.ndarray:
    """2×2 complex G: forward sensor phasors [S_A, S_B] = G·[U_A, U_B] of the zero-current rotor (true, no runout)."""
    g = _geometry(profile)
    w2 = (TWO_PI * speed_hz) ** 2
    return g.t_sensor @ np.linalg.solve(zero_current_matrix(g, speed_hz), w2 * g.t_correction)


# ----------------------------------------------------------------------------------------- phasors
def forward_phasors(channel_phasors) -> np.ndarray:
    """[xa, xb, ya, yb] channel phasors -> forward phasors [A, B] = (X + jY)/2."""
    c = np.asarray(channel_phasors, dtype=complex)
    return np.array([(c[0] + 1j * c[2]) / 2.0, (c[1] + 1j * c[3]) / 2.0])


def backward_phasors(channel_phasors) -> np.ndarray:
    """Backward whirl phasors [A, B]: x = Re(B·e^{−jθ}) ... (0 for a circular forward orbit)."""
    c = np.asarray(channel_phasors, dtype=complex)
    return np.array([np.conj((c[0] - 1j * c[2]) / 2.0), np.conj((c[1] - 1j * c[3]) / 2.0)])


def channel_phasors(forward) -> np.ndarray:
    """Forward phasors [A, B] -> channel phasors [xa, xb, ya, yb] (x = H, y = −jH)."""
    f = np.asarray(forward, dtype=complex)
    return np.array([f[0], f[1], -1j * f[0], -1j * f[1]])


@dataclass
class SyncCapture:
    """Synchronous (1× and harmonic) content of one capture at one steady speed."""

    speed_hz: float
    revolutions: int
    n_samples: int
    control: str                      # 'zero_current', 'pid', 'zero_displacement', 'zero_force'
    displacement_phasors: np.ndarray  # (n_orders, 4) complex, measured (ADC) displacement [m]
    current_phasors: np.ndarray       # (n_orders, 4) complex, measured coil currents [A]
    orders: tuple[int, ...] = FIT_ORDERS
    true_displacement_phasors: np.ndarray | None = None   # simulation only, for diagnostics
    label: str = ''
    displacement_stderr: np.ndarray | None = None   # (n_orders, 4) standard error of Re and Im of each phasor [m]
    current_stderr: np.ndarray | None = None        # (n_orders, 4) the same for the currents [A]

    def of(self, k: int = 1, what: str = 'displacement') -> np.ndarray:
        table = {'displacement': self.displacement_phasors, 'current': self.current_phasors,
                 'true_displacement': self.true_displacement_phasors}[what]
        return table[self.orders.index(k)]

    @property
    def displacement_forward(self) -> np.ndarray:
        return forward_phasors(self.of(1, 'displacement'))

    @property
    def current_forward(self) -> np.ndarray:
        return forward_phasors(self.of(1, 'current'))

    def harmonic_current_amplitude(self) -> dict[int, float]:
        """max over the four radial channels of |I_k| for each fitted order [A]."""
        return {k: float(np.max(np.abs(self.current_phasors[j]))) for j, k in enumerate(self.orders)}

    def as_dict(self) -> dict:
        d = self.displacement_forward
        i = self.current_forward
        return {'speed_hz': self.speed_hz, 'revolutions': self.revolutions, 'control': self.control,
                'label': self.label,
                'disp_1x_um': {'xa': abs(self.of(1)[0]) * 1e6, 'xb': abs(self.of(1)[1]) * 1e6},
                'current_1x_a': {'xa': abs(self.of(1, 'current')[0]), 'xb': abs(self.of(1, 'current')[1])},
                'disp_forward_um': [_polar(x * 1e6) for x in d],
                'current_forward_a': [_polar(x) for x in i],
                'current_harmonics_a': self.harmonic_current_amplitude()}


def _polar(z: complex, unit_scale: float = 1.0) -> dict:
    return {'mag': abs(z) * unit_scale, 'deg': math.degrees(cmath.phase(z))}


def capture_from_arrays(displacement_m, currents_a, theta_rad, *, control: str = 'zero_current',
                        min_revolutions: int = 10, max_revolutions: int | None = None,
                        touched_down: bool = False, true_displacement_m=None, speed_hz: float | None = None,
                        orders: Sequence[int] = FIT_ORDERS, label: str = '') -> SyncCapture:
    """Fit the synchronous content of a capture (rows = samples, channels xa, xb, ya, yb[, z]).

    ``theta_rad``: the *unwrapped* rotor angle of every sample (None if there is no rotor angle).
    Raises :class:`BalancingRefused` for no rotor angle, too few revolutions or a touchdown.
    """
    if touched_down:
        raise BalancingRefused('the rotor touched the backup bearings during the capture; '
                               'a rubbing rotor does not obey the free-rotor model', 'touchdown')
    if theta_rad is None:
        raise BalancingRefused('no rotor angle: synchronous identification needs the once-per-revolution '
                               'angle reference', 'no_angle')
    theta = np.asarray(theta_rad, dtype=float)
    if theta.size < 2 or not np.all(np.isfinite(theta)):
        raise BalancingRefused('no rotor angle: the angle signal is missing or not finite', 'no_angle')
    if np.any(np.diff(theta) < -1e-9) or theta[-1] - theta[0] < 1e-6:
        raise BalancingRefused('no rotor angle: the angle does not advance (rotor at rest or angle frozen)',
                               'no_angle')
    sl = whole_revolutions(theta, max_revs=max_revolutions)
    n_rev = int(round((theta[sl.stop - 1] - theta[sl.start]) / TWO_PI)) if sl.stop > sl.start else 0
    n_rev = int(math.floor((theta[-1] - theta[0]) / TWO_PI + 1e-12)) if n_rev == 0 and sl.stop > sl.start else n_rev
    if sl.stop - sl.start < 2 or n_rev < min_revolutions:
        raise BalancingRefused(f'too few revolutions: {n_rev} whole revolutions captured, '
                               f'at least {min_revolutions} needed', 'too_few_revolutions')
    th = theta[sl]
    disp = np.asarray(displacement_m, dtype=float)[sl, :4]
    cur = np.asarray(currents_a, dtype=float)[sl, :4]
    fd = fit_harmonics(disp, th, orders)
    fc = fit_harmonics(cur, th, orders)
    ft = None
    if true_displacement_m is not None:
        ft = fit_harmonics(np.asarray(true_displacement_m, dtype=float)[sl, :4], th, orders).phasor
    if speed_hz is None:
        speed_hz = float(np.median(np.diff(th))) / TWO_PI  # per sample; caller should pass the speed
    return SyncCapture(float(speed_hz), n_rev, sl.stop - sl.start, control, fd.phasor, fc.phasor,
                       tuple(orders), ft, label, fd.stderr, fc.stderr)


def capture_from_record(record, *, start: int = 0, control: str = 'zero_current', min_revolutions: int = 10,
                        max_revolutions: int | None = None, touched_down: bool = False,
                        label: str = '') -> SyncCapture:
    """:func:`capture_from_arrays` on an ``amb_balancing.closed_loop.ClosedLoopRecord`` from row ``start``."""
    theta = record.unwrapped_angle_rad[start:]
    speed = float(np.mean(record.speed_hz[start:])) if len(record.speed_hz[start:]) else 0.0
    return capture_from_arrays(record.displacement_m[start:], record.currents_a[start:], theta,
                               control=control, min_revolutions=min_revolutions,
                               max_revolutions=max_revolutions, touched_down=touched_down,
                               true_displacement_m=record.true_displacement_m[start:], speed_hz=speed,
                               label=label)


# ----------------------------------------------------------------------------------- unbalance data
@dataclass
class Unbalance:
    """Unbalance phasors on the two correction planes [kg·m], rotor frame."""

    plane_kgm: np.ndarray            # complex [U_A, U_B]
    method: str = ''
    speed_hz: float = 0.0

    @classmethod
    def from_masses(cls, masses: Iterable, method: str = 'truth') -> 'Unbalance':
        u = np.zeros(2, dtype=complex)
        for m in masses:
            u[PLANES.index(m.plane)] += m.phasor_kgm()
        return cls(u, method)

    def static_couple(self, geom: Geometry) -> tuple[complex, complex]:
        us, uc = geom.t_correction @ self.plane_kgm
        return complex(us), complex(uc)

    def eccentricity(self, geom: Geometry) -> dict:
        """ξ·e^{jθ_s} [m] and σ·e^{jγ} [rad] (eq 2.5, 4.35)."""
        us, uc = self.static_couple(geom)
        return {'static_m': us / geom.mass_kg,
                'couple_rad': uc / (geom.inertia_radial_kgm2 - geom.inertia_polar_kgm2)}

    def masses_at(self, radius_m: float) -> list[tuple[float, float]]:
        """[(mass_kg, angle_rad)] per plane at a radius."""
        return [(abs(u) / radius_m, cmath.phase(u)) for u in self.plane_kgm]

    def as_dict(self, radius_m: float) -> dict:
        return {p: {'mass_mg': abs(u) / radius_m * 1e6, 'angle_deg': math.degrees(cmath.phase(u)),
                    'kgm': abs(u)} for p, u in zip(PLANES, self.plane_kgm)}


def compare(identified: Unbalance, truth: Unbalance) -> dict:
    """Per plane: relative magnitude error and angle error [deg]; plus the vector error relative to truth."""
    out = {}
    for j, p in enumerate(PLANES):
        u, t = identified.plane_kgm[j], truth.plane_kgm[j]
        out[p] = {'mag_err': abs(u) / abs(t) - 1.0 if abs(t) > 0 else float('inf'),
                  'deg_err': math.degrees(cmath.phase(u / t)) if abs(t) > 0 and abs(u) > 0 else float('nan'),
                  'vec_err': abs(u - t) / abs(t) if abs(t) > 0 else float('inf')}
    return out


# ---------------------------------------------------------------------------------- identification
IDENT_METHODS = ('zero_current', 'zero_current_thesis', 'general', 'zero_displacement', 'zero_force')


def identify(capture: SyncCapture, profile, method: str = 'zero_current', runout_forward=None,
             measured_rows=None) -> Unbalance:
    """Unbalance on the correction planes from one capture (methods in the module docstring).

    ``runout_forward``: estimated 1× sensor runout R [A, B] (forward, m) to add back (true = measured + R).
    ``measured_rows`` (a, K_i) of :func:`measured_zero_current_rows` ('zero_current' and 'general' only):
    Ω²·T_c·U = a·s − T_b·K_i·i with the measured a instead of the model's A·T_s⁻¹.
    """
    g = _geometry(profile)
    speed = capture.speed_hz
    w2 = (TWO_PI * speed) ** 2
    s = capture.displacement_forward
    if runout_forward is not None:
        s = s + np.asarray(runout_forward, dtype=complex)
    i = capture.current_forward
    q = np.linalg.solve(g.t_sensor, s)          # [η, v]
    if measured_rows is not None:
        if method not in ('zero_current', 'general'):
            raise ValueError(f'a measured response applies to zero_current or general, not {method!r}')
        a, ki = measured_rows
        usc = (a @ s - (g.t_bearing @ bearing_forces(ki, capture.of(1, 'current')) if method == 'general'
                        else 0.0)) / w2
        return Unbalance(np.linalg.solve(g.t_correction, usc), method + '/measured', speed)
    if method == 'zero_current':
        usc = zero_current_matrix(g, speed) @ q / w2
    elif method == 'general':
        usc = (zero_current_matrix(g, speed) @ q - g.k_i * g.t_bearing @ i) / w2
    elif method == 'zero_current_thesis':
        # eq 4.40 (l_bA = l_bB = mean, G = 0), with k_s = k_x > 0 and the +π of eq 4.37
        lb = 0.5 * (abs(g.z_bearing[0]) + abs(g.z_bearing[1]))
        m, ir = g.mass_kg, g.inertia_radial_kgm2
        xi = -q[0] * (m * w2 + 2.0 * g.k_x) / (m * w2)
        sigma = -q[1] * (ir * w2 + 2.0 * g.k_x * lb * lb) / (ir * w2)
        usc = np.array([m * xi, ir * sigma])     # eq 4.47 with I_r·σ
    elif method == 'zero_displacement':
        usc = -g.k_i * g.t_bearing @ i / w2      # eq 4.14 generalised to both ends
    elif method == 'zero_force':
        usc = -np.array([g.mass_kg * q[0], (g.inertia_radial_kgm2 - g.inertia_polar_kgm2) * q[1]])  # eq 4.18
    else:
        raise ValueError(f'unknown identification method {method!r}; one of {IDENT_METHODS}')
    return Unbalance(np.linalg.solve(g.t_correction, usc), method, speed)


# ------------------------------------------------------------------------ PID loop frequency response
@dataclass
class LoopResponse:
    """Synchronous response of the PID-levitated rig at one frequency, as forward 2×2 maps."""

    frequency_hz: float
    unbalance_to_sensor: np.ndarray    # [U_A, U_B] -> true sensor forward phasors (at Ω = f)
    unbalance_to_current: np.ndarray   # [U_A, U_B] -> coil-current forward phasors
    runout_to_sensor: np.ndarray       # runout R -> measured sensor phasors: −S0 (= T − I)
    runout_to_current: np.ndarray      # runout R -> coil-current forward phasors: L0 = P_i·G_c·S0


def pid_loop_response(profile, frequency_hz: float, speed_hz: float | None = None,
                      loop: LoopModel | None = None) -> LoopResponse:
    """Forward maps of the PID loop at ``frequency_hz`` (rotor at ``speed_hz``, default the same), from
    amb_controller.loop_model (exact ZOH, one-sample delay, unbalance held from the step's midpoint).

    Unbalance U_P on correction plane P (axial position z_c) is the rotating force U_P·Ω²·e^{jθ}: channel
    phasors F_x = U·Ω², F_y = −j·U·Ω², i.e. generalised forces [Q_x, Q_y, Q_α, Q_β] = U·Ω²·[1, −j, j·z_c, z_c].
    Runout R (the ADC sees y − R) enters the loop like the signal d of loop_model: measured −S0·R, coil
    current L0·R.  ``loop``: a LoopModel to use instead of the profile's (e.g. one with a calibrated sensor
    gain, amb_balancing.self_calibration.loop_model); its sensor output is what the maps then give.
    """
    speed_hz = frequency_hz if speed_hz is None else speed_hz
    loop = LoopModel(profile, speed_hz) if loop is None else loop
    force = loop.force_responses([frequency_hz])
    base = loop.responses([frequency_hz])
    w2 = (TWO_PI * speed_hz) ** 2
    u_sensor = np.zeros((2, 2), dtype=complex)
    u_current = np.zeros((2, 2), dtype=complex)
    r_sensor = np.zeros((2, 2), dtype=complex)
    r_current = np.zeros((2, 2), dtype=complex)
    for j, zc in enumerate(_geometry(profile).z_correction):
        q = w2 * np.array([1.0, -1j, 1j * zc, zc])
        u_sensor[:, j] = forward_phasors(force['sensor'][0] @ q)
        u_current[:, j] = forward_phasors(force['current'][0] @ q)
        r = channel_phasors(np.eye(2)[j])
        r_sensor[:, j] = forward_phasors(-base['S0'][0] @ r)
        r_current[:, j] = forward_phasors(base['L0'][0] @ r)
    return LoopResponse(frequency_hz, u_sensor, u_current, r_sensor, r_current)


# --------------------------------------------------------------------- runout-compensated identification
def runout_from_slow_roll(slow: SyncCapture, profile, refine_with: Unbalance | None = None) -> np.ndarray:
    """Runout estimate R [A, B] from a slow-roll capture under the ordinary PID.

    Under PID the rotor partly *follows* the runout (the loop tracks the measured signal), so the measured
    1× is S_slow = H_r·R + G_pid·U with H_r = T − I from the loop model, not simply −R.  The unbalance term
    is ∝ Ω² and neglected unless ``refine_with`` (a first unbalance estimate) is given.
    """
    lr = pid_loop_response(profile, slow.speed_hz)
    s = slow.displacement_forward
    if refine_with is not None:
        s = s - lr.unbalance_to_sensor @ refine_with.plane_kgm
    return np.linalg.solve(lr.runout_to_sensor, s)


def measured_zero_current_rows(profile, response: np.ndarray, k_i_per_bearing) -> tuple[np.ndarray, np.ndarray]:
    """(a, K_i) of the zero-current rows from a *measured* response M (coil-current forward phasors ->
    measured sensor forward phasors, amb_balancing.self_calibration): 0 = a·ΔS − T_b·K_i·ΔI for every
    current change ΔI = M⁻¹·ΔS, so a = T_b·K_i·M⁻¹ replaces A(Ω)·T_s⁻¹ (the sensor gain cancels)."""
    ki = np.diag(np.asarray(k_i_per_bearing, dtype=complex))
    return _geometry(profile).t_bearing @ ki @ np.linalg.inv(response), ki


def bearing_forces(k_i, current_channel_phasors) -> np.ndarray:
    """Forward 1× force phasors [F_A, F_B] of the bearings from the coil-current channel phasors (xa, xb, ya, yb).

    ``k_i``: a 2×2 matrix (per-bearing K_i on the forward current phasors, the forward formulation), or a
    length-4 vector of per-channel k_i (complex: times the force lag E): then each channel's own force
    F_c = k_i,c·I_c and its forward component (F_x + j·F_y)/2, exact when the x and y magnets of a bearing
    differ and the currents are no circle (under the PID, whose loop gains then differ per channel)."""
    k = np.asarray(k_i, dtype=complex)
    c = np.asarray(current_channel_phasors, dtype=complex)
    if k.ndim == 1:
        return forward_phasors(k * c)
    return k @ forward_phasors(c)


def measured_force_rows(profile, ds, di_channels, k_i_channels, modal=None) -> tuple[np.ndarray, np.ndarray]:
    """(a, k_i per channel) of the measured rows from two injections: ``ds`` (2×2, the forward sensor-phasor
    changes, one column per injection) and ``di_channels`` (4×2, their coil-current channel phasors).  The
    bearing-force changes ΔF = :func:`bearing_forces` of each column give the plant's measured force-to-sensor
    map M_F = ΔS·ΔF⁻¹, and 0 = a·ΔS − T_b·ΔF for both, so a = T_b·M_F⁻¹ = T_b·ΔF·ΔS⁻¹.  ``modal``
    (:func:`modal_correction`, 2×2): what the unbalance does to the sensors beyond the bearing forces of the
    same rigid generalised force, a = T_b·(M_F + modal)⁻¹."""
    k = np.asarray(k_i_channels, dtype=complex).reshape(4)
    dforce = np.column_stack([bearing_forces(k, np.asarray(di_channels)[:, j]) for j in range(2)])
    m_f = np.asarray(ds, dtype=complex) @ np.linalg.inv(dforce)
    if modal is not None:
        m_f = m_f + np.asarray(modal, dtype=complex)
    return _geometry(profile).t_bearing @ np.linalg.inv(m_f), k


def modal_correction(profile, speed_hz: float) -> np.ndarray:
    """D (2×2): the sensor forward phasors the profile's declared bending modes (``modes.*``, mass-normalised,
    amb_plant.modal) add per bearing-force-equivalent F_eq of an unbalance, beyond what bearing forces F_eq
    themselves do.  An injection measures the map from *bearing* forces; the unbalance acts at the correction
    planes.  For the rigid rotor both are the same generalised force (T_b·F_eq = T_c·Ω²U), for a mode k
    (η̈ = −ω_k²η − 2ζ_kω_kη̇ + φ_bᵀF_b + φ_cᵀF_u) they are not: the unbalance drives it with φ_cᵀ·T_c⁻¹·T_b·F_eq,
    the bearing forces with φ_bᵀ·F_eq, so
        D = Σ_k φ_s,k·(φ_c,kᵀ·T_c⁻¹·T_b − φ_b,kᵀ) / (ω_k² − Ω² + 2jζ_kω_kΩ)
    (the mode's own k_x coupling through φ_b, ≪ 1, left out).  Zero without declared modes.  On thesis_rig at
    250 Hz the 2192 Hz mode, its bearings near the nodes (0.03) and the correction planes far from them
    (−0.82), makes |D| ≈ 2 % of the measured map: what the bearing-force map alone misses."""
    from amb_plant.modal import modes_from_parameters

    modes = modes_from_parameters({k: v for k, v in profile.extra.items() if k.startswith('modes.')}, profile)
    d = np.zeros((2, 2), dtype=complex)
    if modes is None:
        return d
    g = _geometry(profile)
    w = TWO_PI * speed_hz
    to_correction = np.linalg.solve(g.t_correction, g.t_bearing)
    for k in range(modes.count):
        wk = TWO_PI * modes.frequencies_hz[k]
        h = 1.0 / (wk * wk - w * w + 2j * modes.damping_ratios[k] * wk * w)
        phi_s = np.array([modes.shapes['sensor_a'][k], modes.shapes['sensor_b'][k]])
        phi_c = np.array([modes.shapes['correction_a'][k], modes.shapes['correction_b'][k]])
        phi_b = np.array([modes.shapes['bearing_a'][k], modes.shapes['bearing_b'][k]])
        d += h * np.outer(phi_s, phi_c @ to_correction - phi_b)
    return d


SPEED_MATCH = 0.01     # measured_speed: a capture belongs to a measured map within 1 % of its speed


def measured_speed(measured_rows, speed_hz: float) -> list:
    """[the speed of ``measured_rows`` (keys: the commanded speeds [Hz]) a capture at ``speed_hz`` belongs to], or [].

    A capture's speed is the mean of the rotor's measured speed, which a drive with speed wander keeps off the
    commanded one (thesis_rig: 0.02 % rms, 249.98 Hz for 250 Hz): a match to 1e-6 dropped the measured rows of
    every capture there and used the model instead, silently.  Within :data:`SPEED_MATCH` the nearest one; the
    map itself moves by far less than its noise over 1 % of speed, and each row takes Ω² from its capture."""
    near = [f for f in (measured_rows or {}) if abs(f - speed_hz) <= SPEED_MATCH * f]
    return sorted(near, key=lambda f: abs(f - speed_hz))[:1]


def identify_with_runout(captures: Sequence[SyncCapture], profile,
                         method: str = 'zero_current', measured_rows: dict | None = None,
                         loop_for=None) -> tuple[Unbalance, np.ndarray]:
    """Joint least squares for the plane unbalance U and the 1× runout R from several captures.

    Zero-current captures: true = measured + R with Ω²·U = A·T_s⁻¹·true (− k_i·T_b·i for 'general');
    PID captures (e.g. slow roll): measured = G_pid·U + H_r·R (H_r the loop's runout map).
    ``measured_rows``: {speed_hz: (a, K_i)} (:func:`measured_zero_current_rows`) — a zero-current capture
    at that speed uses the measured a = T_b·K_i·M⁻¹ instead of the model's A·T_s⁻¹.  ``loop_for(speed_hz)``:
    the LoopModel of the PID rows (default: the profile's).

    A PID capture at a speed of ``measured_rows`` needs no loop model at all: the rotor obeys
    Ω²·T_c·U = a·(S + R) − T_b·K_i·I under *any* controller (module docstring, the 'general' form), and M,
    the current-to-sensor map of the plant, does not depend on the controller, so its row is
    [Ω²·T_c, −a]·[U, R] = a·S − T_b·K_i·I with the capture's own coil current I (the PID's response to the
    unbalance and to the runout: the loop's S0, sensor filter, delays and bending mode are in S and I).
    """
    g = _geometry(profile)
    rows, rhs = [], []
    for c in captures:
        s = c.displacement_forward
        near = measured_speed(measured_rows, c.speed_hz)
        if c.control == 'pid' and near:
            a, ki = measured_rows[near[0]]
            w2 = (TWO_PI * c.speed_hz) ** 2
            rows.append(np.hstack([w2 * g.t_correction, -a]))
            rhs.append(a @ s - g.t_bearing @ bearing_forces(ki, c.of(1, 'current')))
        elif c.control == 'pid':
            lr = pid_loop_response(profile, c.speed_hz, loop=loop_for(c.speed_hz) if loop_for else None)
            rows.append(np.hstack([lr.unbalance_to_sensor, lr.runout_to_sensor]))
            rhs.append(s)
        else:
            w2 = (TWO_PI * c.speed_hz) ** 2
            if near:
                a, ki = measured_rows[near[0]]
            else:
                a, ki = zero_current_matrix(g, c.speed_hz) @ np.linalg.inv(g.t_sensor), g.k_i * np.eye(2)
            # w2·Tc·U − a·R = a·S − Tb·K_i·i
            rows.append(np.hstack([w2 * g.t_correction, -a]))
            b = a @ s
            if method == 'general':
                b = b - g.t_bearing @ bearing_forces(ki, c.of(1, 'current'))
            rhs.append(b)
    m = np.vstack(rows)
    scale = np.linalg.norm(m, axis=0)
    sol, *_ = np.linalg.lstsq(m / scale, np.concatenate(rhs), rcond=None)
    sol = sol / scale
    return Unbalance(sol[:2], method + '+runout', captures[-1].speed_hz), sol[2:]


# ----------------------------------------------------------------------------------- correction masses
@dataclass
class Correction:
    """Correction masses per plane (mass [kg], angle [rad], rotor frame) at a radius."""

    masses: list[tuple[str, float, float]]   # (plane, mass_kg, angle_rad); a plane may have several
    radius_m: float
    note: str = ''

    def plane_kgm(self) -> np.ndarray:
        u = np.zeros(2, dtype=complex)
        for plane, m, a in self.masses:
            u[PLANES.index(plane)] += m * self.radius_m * cmath.exp(1j * a)
        return u

    def per_plane(self) -> list[tuple[float, float]]:
        """(mass_kg, angle_rad) of the resultant on each plane."""
        return [(abs(u) / self.radius_m, cmath.phase(u)) for u in self.plane_kgm()]

    def as_dict(self) -> dict:
        return {'radius_m': self.radius_m, 'note': self.note,
                'masses': [{'plane': p, 'mass_mg': m * 1e6, 'angle_deg': math.degrees(a)}
                           for p, m, a in self.masses],
                'resultant': {p: {'mass_mg': m * 1e6, 'angle_deg': math.degrees(a)}
                              for p, (m, a) in zip(PLANES, self.per_plane())}}


def correction_from_unbalance(unbalance: Unbalance, profile=None, radius_m: float | None = None) -> Correction:
    """Eq 4.41–4.48: masses C_P = −U_P on planes A and B (magnitude m_P, angle φ_P)."""
    if radius_m is None:
        radius_m = _geometry(profile).radius_m
    c = -np.asarray(unbalance.plane_kgm, dtype=complex)
    return Correction([(p, abs(u) / radius_m, cmath.phase(u)) for p, u in zip(PLANES, c)], radius_m,
                      f'from {unbalance.method}')


def correction_from_static_couple(static_kgm: complex, couple_kgm2: complex, geom: Geometry) -> Correction:
    """Eq 4.46/4.47: solve T_c·[C_A, C_B] = −[U_s, U_c] (complex form of the real 4×4 system)."""
    c = -np.linalg.solve(geom.t_correction, np.array([static_kgm, couple_kgm2]))
    return Correction([(p, abs(u) / geom.radius_m, cmath.phase(u)) for p, u in zip(PLANES, c)], geom.radius_m)


def round_correction(correction: Correction, holes: int = 36, mass_step_kg: float = 10e-6,
                     mode: str = 'split', hole_offset_rad: float = 0.0) -> Correction:
    """Place the resultant correction of each plane on a disc with ``holes`` equally spaced holes.

    'nearest': the whole mass in the nearest hole, rounded to the step; 'split': the vector split over the
    two holes either side, each rounded to the step (much smaller residual).
    """
    pitch = TWO_PI / holes
    out = []
    for plane, (m, a) in zip(PLANES, correction.per_plane()):
        rel = (a - hole_offset_rad) / pitch
        if mode == 'nearest':
            k = round(rel)
            mm = round(m / mass_step_kg) * mass_step_kg
            if mm > 0:
                out.append((plane, mm, _wrap(hole_offset_rad + k * pitch)))
        elif mode == 'split':
            k0 = math.floor(rel)
            a0, a1 = hole_offset_rad + k0 * pitch, hole_offset_rad + (k0 + 1) * pitch
            # m e^{ja} = m0 e^{ja0} + m1 e^{ja1}
            mat = np.array([[math.cos(a0), math.cos(a1)], [math.sin(a0), math.sin(a1)]])
            m0, m1 = np.linalg.solve(mat, [m * math.cos(a), m * math.sin(a)])
            for mk, ak in ((m0, a0), (m1, a1)):
                mr = round(mk / mass_step_kg) * mass_step_kg
                if mr > 0:
                    out.append((plane, mr, _wrap(ak)))
        else:
            raise ValueError(f"mode must be 'nearest' or 'split', got {mode!r}")
    return Correction(out, correction.radius_m,
                      f'{correction.note}; rounded ({mode}, {holes} holes, step {mass_step_kg * 1e6:g} mg)')


def _wrap(a: float) -> float:
    return (a + math.pi) % TWO_PI - math.pi


def residual_unbalance(truth: Unbalance, correction: Correction) -> dict:
    """Residual U + C per plane [kg·m] and its ratio to the initial |U| per plane and overall."""
    res = truth.plane_kgm + correction.plane_kgm()
    return {'residual_kgm': res,
            'ratio': {p: abs(r) / abs(u) if abs(u) > 0 else float('inf')
                      for p, r, u in zip(PLANES, res, truth.plane_kgm)},
            'ratio_total': float(np.linalg.norm(res) / np.linalg.norm(truth.plane_kgm))}


# ---------------------------------------------------------------------------- trial-weight baselines
@dataclass
class TrialMass:
    plane: str
    mass_kg: float
    angle_rad: float

    @property
    def phasor(self) -> complex:
        return self.mass_kg * cmath.exp(1j * self.angle_rad)


def influence_coefficients(base, trial_a, trial_b, mass_a: TrialMass, mass_b: TrialMass,
                           radius_m: float) -> tuple[Correction, np.ndarray]:
    """Eq 4.1–4.4.  ``base``, ``trial_a``, ``trial_b``: forward vibration vectors [A_sensor, B_sensor]
    (complex, e.g. :attr:`SyncCapture.displacement_forward`, or two-speed differences).
    Returns the correction (masses M_A, M_B) and the 2×2 influence matrix [[a_A, a_B], [b_A, b_B]] [m/kg].
    """
    base, ta, tb = (np.asarray(v, dtype=complex) for v in (base, trial_a, trial_b))
    a_a, b_a = (ta - base) / mass_a.phasor          # eq 4.1
    a_b, b_b = (tb - base) / mass_b.phasor          # eq 4.2
    k = np.array([[a_a, a_b], [b_a, b_b]])
    det = k[0, 0] * k[1, 1] - k[0, 1] * k[1, 0]
    m_a = (-base[0] * b_b + a_b * base[1]) / det    # eq 4.4 (Cramer)
    m_b = (-a_a * base[1] + b_a * base[0]) / det
    return Correction([('A', abs(m_a), cmath.phase(m_a)), ('B', abs(m_b), cmath.phase(m_b))], radius_m,
                      'influence coefficients'), k


def influence_two_speed(captures0: Sequence[SyncCapture], captures1: Sequence[SyncCapture],
                        mass_a: TrialMass, mass_b: TrialMass, radius_m: float) -> tuple[Correction, np.ndarray]:
    """§4.1.2: the same as :func:`influence_coefficients` on the differences of the vibration vectors at
    Ω_0 and Ω_1 (captures ordered base, trial A, trial B at each speed); speed-independent runout cancels."""
    diffs = [c0.displacement_forward - c1.displacement_forward for c0, c1 in zip(captures0, captures1)]
    corr, k = influence_coefficients(*diffs, mass_a, mass_b, radius_m)
    corr.note = 'influence coefficients, two speeds'
    return corr, k


def influence_with_runout(captures_by_speed: Sequence[Sequence[SyncCapture]], runout_maps: Sequence,
                          mass_a: TrialMass, mass_b: TrialMass,
                          radius_m: float) -> tuple[Correction, list[np.ndarray], np.ndarray]:
    """§4.1.2 generalised: influence coefficients at several speeds with the 1× runout solved for.

    ``captures_by_speed[i]`` = (base, trial A, trial B) at speed i; ``runout_maps[i]`` the 2×2 map H_i from
    the forward runout R to the measured forward 1× at that speed and control: −I under zero-current
    control (the rotor ignores the runout), :attr:`LoopResponse.runout_to_sensor` = T − I under PID.
    The trial differences at one speed give K_i model-free (the runout cancels there); the base vectors
    b_i = K_i·u + H_i·R are then solved in least squares for the unbalance u [kg, mass phasors at the
    correction radius] and R.  With H_i = −I at two speeds this is exactly :func:`influence_two_speed`
    ((K_0 − K_1)·u = b_0 − b_1); under PID it is not, because the loop makes the runout's appearance
    speed dependent.  Returns (correction −u, [K_i], R).
    """
    rows, rhs, ks = [], [], []
    for caps, h in zip(captures_by_speed, runout_maps):
        base, ta, tb = (c.displacement_forward for c in caps)
        k = np.column_stack([(ta - base) / mass_a.phasor, (tb - base) / mass_b.phasor])
        ks.append(k)
        rows.append(np.hstack([k, np.asarray(h, dtype=complex)]))
        rhs.append(base)
    m = np.vstack(rows)
    scale = np.linalg.norm(m, axis=0)
    sol, *_ = np.linalg.lstsq(m / scale, np.concatenate(rhs), rcond=None)
    sol = sol / scale
    c = -sol[:2]
    corr = Correction([(p, abs(x), cmath.phase(x)) for p, x in zip(PLANES, c)], radius_m,
                      f'influence coefficients, {len(ks)} speeds, runout solved with the loop model')
    return corr, ks, sol[2:]


# ------------------------------------------------------------------------------------ speed checks
def rigid_body_modes(profile, speed_hz: float = 0.0) -> list[tuple[float, float]]:
    """(natural frequency [Hz], damping ratio) of the lightly damped radial modes of the PID-levitated rotor.

    Continuous approximation: rotor + amplifiers + PID with its derivative filter, computation delay
    neglected (it shifts the frequencies by a few per cent at most below 200 Hz).
    """
    from amb_common.rotor_model import RotorModel

    model = RotorModel(profile)
    a, b = model.continuous_matrices(TWO_PI * speed_hz)
    radial = list(range(12))
    a_r = a[np.ix_(radial, radial)]
    b_r = b[radial, 0:4]
    c_r = model.sensor_output[:4, :][:, radial]
    g = profile.radial_pid
    wd = TWO_PI * g.derivative_filter_hz
    n = 12
    # controller states: integral (4), derivative-filter (4)
    big = np.zeros((n + 8, n + 8))
    big[:n, :n] = a_r
    # u = −(kp·y + ki·xi + kd·wd·(y − xd)),  ẋi = y,  ẋd = wd·(y − xd)
    k_y = -(g.kp + g.kd * wd) * c_r
    big[:n, :n] += b_r @ k_y
    big[:n, n:n + 4] = -g.ki * b_r
    big[:n, n + 4:] = g.kd * wd * b_r
    big[n:n + 4, :n] = c_r
    big[n + 4:, :n] = wd * c_r
    big[n + 4:, n + 4:] = -wd * np.eye(4)
    ev = np.linalg.eigvals(big)
    modes = []
    for lam in ev:
        if lam.imag > 1.0:
            wn = abs(lam)
            zeta = -lam.real / wn
            if zeta < 0.7 and wn / TWO_PI < 1000.0:
                modes.append((wn / TWO_PI, zeta))
    return sorted(modes)


S0_PEAK_GRID_HZ = (2.0, 2000.0, 400)    # loop_resonances: log grid of the S0 peak search (from, to, points)
MODE_DAMPING_MAX = 0.7                  # loop_resonances: a closed-loop pole pair above this damping is no mode


def loop_resonances(loop: LoopModel) -> list[tuple[str, float, str]]:
    """What a capture speed must keep clear of on the PID loop ``loop`` (the nominal profile's, or a calibrated
    one, amb_balancing.self_calibration.loop_model): [(name, frequency [Hz], detail)], lowest first.

    * the S0 peak of each radial channel (the diagonal of S0 = (I + P·G_c)⁻¹, amb_controller.loop_model; thesis
      §5.3): the maximum on a log grid (:data:`S0_PEAK_GRID_HZ`, below Nyquist) refined by a parabola in log f;
    * the loop's modes: the discrete closed-loop poles z of the PID loop (no plug-in), s = ln(z)/T, with
      Im s > 0 and damping −Re s/|s| < :data:`MODE_DAMPING_MAX`, at |s|/2π.
    Both at the loop's own rotor speed (gyroscopics)."""
    lo, hi, n = S0_PEAK_GRID_HZ
    hi = min(hi, 0.45 / loop.period_s)
    f = np.geomspace(lo, hi, n)
    s0 = loop.responses(f)['S0']
    mag = np.abs(np.diagonal(s0, axis1=1, axis2=2))           # n × 4
    out = []
    for ch, name in enumerate(('xa', 'xb', 'ya', 'yb')):
        k = int(np.argmax(mag[:, ch]))
        fk = f[k]
        if 0 < k < n - 1:        # vertex of the parabola through the three grid points (in log f, dB)
            y = 20.0 * np.log10(mag[k - 1:k + 2, ch])
            den = y[0] - 2.0 * y[1] + y[2]
            if den < 0.0:
                fk = float(f[k] * (f[k + 1] / f[k]) ** (0.5 * (y[0] - y[2]) / den))
        out.append((f'S0 peak of channel {name}', float(fk), f'{20.0 * math.log10(mag[k, ch]):.1f} dB'))
    poles = np.linalg.eigvals(loop.closed_loop_matrix(None))
    poles = poles[np.abs(poles) > 1e-12].astype(complex)
    seen: list[float] = []
    for s in np.log(poles) / loop.period_s:
        wn = abs(s)
        if s.imag > 1.0 and -s.real / wn < MODE_DAMPING_MAX and wn / TWO_PI < hi:
            fn = wn / TWO_PI
            if not any(abs(fn - g) <= 1e-6 * g for g in seen):
                seen.append(fn)
                out.append(('loop mode', float(fn), f'damping {-s.real / wn:.2f}'))
    return sorted(out, key=lambda r: r[1])


def check_clear_of_loop(loop: LoopModel, speed_hz: float, margin: float = 0.2, what: str = 'speed',
                        model: str = 'the nominal loop model') -> None:
    """Raise :class:`BalancingRefused` (code ``resonance``) naming the nearest (relative to its frequency) of
    the :func:`loop_resonances` that ``speed_hz`` lies within ``margin`` (a fraction of its frequency) of."""
    near = [(abs(speed_hz - fn) / fn, name, fn, detail) for name, fn, detail in loop_resonances(loop)
            if abs(speed_hz - fn) < margin * fn]
    if near:
        _, name, fn, detail = min(near)
        raise BalancingRefused(
            f'{what} {speed_hz:.1f} Hz is within {margin:.0%} of the {name} at {fn:.1f} Hz ({detail}) of '
            f'{model}: the synchronous response there is dominated by the poorly damped loop', 'resonance')


def check_speed(profile, speed_hz: float, margin: float = 0.2) -> None:
    """Raise :class:`BalancingRefused` if ``speed_hz`` is unsuitable for zero-current identification: the
    zero-current rotor's resonance, the rigid-body modes of the levitated rotor, and the S0 peaks and modes of
    the nominal PID loop (:func:`check_clear_of_loop`)."""
    if not (math.isfinite(speed_hz) and speed_hz > 0.0):
        raise BalancingRefused(f'speed {speed_hz} Hz: the rotor must spin', 'no_speed')
    g = _geometry(profile)
    a = zero_current_matrix(g, speed_hz)
    inertia = np.diag([g.mass_kg, g.inertia_radial_kgm2]) * (TWO_PI * speed_hz) ** 2
    lam = np.linalg.eigvals(np.linalg.solve(-inertia, a))   # 1 + stiffness/inertia terms; 0 at resonance
    if np.min(np.abs(lam)) < 0.2:
        raise BalancingRefused(
            f'speed {speed_hz:.1f} Hz is near a resonance of the zero-current rotor (A(Ω) nearly singular, '
            f'normalised eigenvalue {np.min(np.abs(lam)):.3f}); the synchronous response is unbounded there',
            'resonance')
    for fn, zeta in rigid_body_modes(profile, speed_hz):
        if abs(speed_hz - fn) < margin * fn:
            raise BalancingRefused(
                f'speed {speed_hz:.1f} Hz is within {margin:.0%} of the rigid-body resonance at {fn:.1f} Hz '
                f'(damping {zeta:.2f}) of the levitated rotor; zero-current control and the identification '
                f'are unreliable there (thesis §4.4: 70–100 Hz on its rig)', 'resonance')
    check_clear_of_loop(LoopModel(profile, speed_hz), speed_hz, margin)


# -------------------------------------------------------------------- zero-current control plug-in
def zero_current_plugins(profile, method: str, speed_hz: float = 250.0, zorc_gain: float | None = None) -> list:
    """Zero-current error plug-ins for ``method`` 'notch' (1×, thesis eq 4.23–4.27) or 'zorc' (the odd
    harmonics, §4.3.1): the controller's own plug-ins (amb_controller.plugins.build_plugins), designed and
    stability-checked at ``speed_hz``; ``zorc_gain`` None: the default ε."""
    if method not in ('notch', 'zorc'):
        raise ValueError(f"zero-current method must be 'notch' or 'zorc', got {method!r}")
    params = {'suppression.method': method, 'suppression.design_speeds_hz': [float(speed_hz)]}
    if zorc_gain is not None and method == 'zorc':
        params['suppression.zorc.gain'] = float(zorc_gain)
    errs, _ = build_plugins(profile, params)
    return list(errs)


__all__ = ['BalancingRefused', 'Geometry', 'SyncCapture', 'Unbalance', 'Correction', 'TrialMass',
           'LoopResponse', 'capture_from_arrays', 'capture_from_record', 'identify',
           'identify_with_runout', 'measured_zero_current_rows', 'measured_force_rows', 'bearing_forces',
           'modal_correction',
           'measured_speed',
           'runout_from_slow_roll', 'pid_loop_response', 'zero_current_matrix',
           'zero_current_response', 'correction_from_unbalance', 'correction_from_static_couple',
           'round_correction', 'residual_unbalance', 'influence_coefficients', 'influence_two_speed',
           'influence_with_runout',
           'rigid_body_modes', 'check_speed', 'loop_resonances', 'check_clear_of_loop', 'compare',
           'forward_phasors', 'backward_phasors',
           'channel_phasors', 'zero_current_plugins', 'IDENT_METHODS']
