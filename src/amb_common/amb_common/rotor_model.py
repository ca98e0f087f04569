"""Linear model of a rigid rotor on two radial magnetic bearings and one axial bearing.

Thesis (seed 000) §2.2, eq 2.1–2.4, re-derived in the coordinates of ``docs/CONVENTIONS.md``:

* Radial generalised coordinates q = [x, y, α, β] of the geometric centre (α about +x, β about +y).
  A point of the axis at signed axial position z moves by x(z) = x + β·z, y(z) = y − α·z.
* Bearing displacements (thesis eq 2.1, q_b = Bᵀ q_g) in channel order [xa, xb, ya, yb]:
  q_b = T_b·q with T_b rows [1, 0, 0, z_bA], [1, 0, 0, z_bB], [0, 1, −z_bA, 0], [0, 1, −z_bB, 0],
  z_bA = −l_bA, z_bB = +l_bB.  Sensor displacements (thesis eq 2.2 with the typo fixed: the sensor rows
  use l_sA, l_sB) q_s = T_s·q, the same form at z_sA = −l_sA, z_sB = +l_sB.
* Bearing forces (eq 2.3) F_b = k_x·q_b + k_i·i with k_x > 0 (destabilising).  Virtual work maps forces
  at the bearings to generalised forces Q = T_bᵀ·F_b (Q_β = z·F_x, Q_α = −z·F_y).
* Equations of motion (eq 2.4): M·q̈ + G(Ω)·q̇ = k_x·T_bᵀT_b·q + k_i·T_bᵀ·i + Q_ext, with
  M = diag(m, m, I_r, I_r) and the gyroscopic coupling from the spin angular momentum I_z·Ω:
  I_r·α̈ + I_z·Ω·β̇ = M_x,  I_r·β̈ − I_z·Ω·α̇ = M_y.
* Power amplifiers: first order, di/dt = ω_a·(i_cmd − i), ω_a = 2π·amplifier_bandwidth_hz (the thesis'
  G_w(s) = 1/(s·f_s + 1) read as a first-order amplifier with a stated bandwidth).
* Axial DOF: m·z̈ = k_xz·z + k_iz·i_z + F_z, with its own amplifier.

State s = [x, y, α, β, ẋ, ẏ, α̇, β̇, i_xa, i_xb, i_ya, i_yb, z, ż, i_z] (15).
Input w = [i_cmd (5: xa, xb, ya, yb, z), Q_ext (5: Q_x, Q_y, Q_α, Q_β, F_z)] (10).
Outputs: true sensor-plane displacements [x_sA, x_sB, y_sA, y_sB, z] = C_s·s.

Per-bearing and per-channel stiffness (optional, e.g. a loop model calibrated on the rig): k_x given per
bearing [A, B] and k_i per channel [xa, xb, ya, yb] replace the scalars by K_x = diag(k_xA, k_xB, k_xA, k_xB)
and K_i = diag(k_i,xa, ...), i.e. T_bᵀ·K_x·T_b·q + T_bᵀ·K_i·i (the same form as amb_plant.plant_model's
per-bearing truth); not given, the matrices are the scalar ones above, bit for bit.

Discretisation is exact zero-order hold at the control rate (matrix exponential of the augmented
system); since G depends on Ω, a discretisation is cached per speed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from amb_common.profiles import RigProfile

N_STATES = 15
N_INPUTS = 10
RADIAL_Q = slice(0, 4)
RADIAL_V = slice(4, 8)
RADIAL_I = slice(8, 12)
AXIAL_Z, AXIAL_V, AXIAL_I = 12, 13, 14
CURRENT_INDICES = (8, 9, 10, 11, 14)


def axis_transform(z_a: float, z_b: float) -> np.ndarray:
    """Rows map q = [x, y, α, β] to [x(z_a), x(z_b), y(z_a), y(z_b)] (thesis eq 2.1/2.2)."""
    return np.array([[1.0, 0.0, 0.0, z_a],
                     [1.0, 0.0, 0.0, z_b],
                     [0.0, 1.0, -z_a, 0.0],
                     [0.0, 1.0, -z_b, 0.0]])


@dataclass(frozen=True)
class Discretisation:
    """Exact ZOH discretisation s[k+1] = Ad·s[k] + Bd·w[k] at one speed."""

    speed_rad_s: float
    ad: np.ndarray
    bd: np.ndarray


class RotorModel:
    """Continuous and discrete linear model of the rig (see module docstring)."""

    def __init__(self, profile: RigProfile, position_stiffness_n_per_m=None, current_stiffness_n_per_a=None):
        """``position_stiffness_n_per_m`` [A, B] and ``current_stiffness_n_per_a`` [xa, xb, ya, yb]: per-bearing
        and per-channel values instead of the profile's scalars (module docstring); None: the profile's."""
        self.profile = profile
        p = profile
        self.position_stiffness_per_channel = None if position_stiffness_n_per_m is None else np.array(
            [position_stiffness_n_per_m[j] for j in (0, 1, 0, 1)], dtype=float)
        self.current_stiffness_per_channel = None if current_stiffness_n_per_a is None else np.array(
            current_stiffness_n_per_a, dtype=float).reshape(4)
        self.z_bearing = (-p.bearing_a_m, p.bearing_b_m)
        self.z_sensor = (-p.sensor_a_m, p.sensor_b_m)
        self.z_correction = (-p.correction_plane_a_m, p.correction_plane_b_m)
        self.bearing_transform = axis_transform(*self.z_bearing)
        self.sensor_transform = axis_transform(*self.z_sensor)
        self.mass_matrix = np.diag([p.mass_kg, p.mass_kg, p.inertia_radial_kgm2, p.inertia_radial_kgm2])
        self.period_s = p.control_period_s
        self._cache: dict[float, Discretisation] = {}

        sensor_output = np.zeros((5, N_STATES))
        sensor_output[:4, RADIAL_Q] = self.sensor_transform
        sensor_output[4, AXIAL_Z] = 1.0
        self.sensor_output = sensor_output
        bearing_output = np.zeros((5, N_STATES))
        bearing_output[:4, RADIAL_Q] = self.bearing_transform
        bearing_output[4, AXIAL_Z] = 1.0
        self.bearing_output = bearing_output

    def gyroscopic_matrix(self, speed_rad_s: float) -> np.ndarray:
        """G(Ω) in M·q̈ + G·q̇ = ... (eq 2.4), q = [x, y, α, β]."""
        g = np.zeros((4, 4))
        spin_momentum = self.profile.inertia_polar_kgm2 * speed_rad_s
        g[2, 3] = spin_momentum
        g[3, 2] = -spin_momentum
        return g

    def continuous_matrices(self, speed_rad_s: float) -> tuple[np.ndarray, np.ndarray]:
        """A (15×15) and B (15×10) of ṡ = A·s + B·w."""
        p = self.profile
        tb = self.bearing_transform
        m_inv = np.linalg.inv(self.mass_matrix)
        omega_amp = 2.0 * math.pi * p.amplifier_bandwidth_hz
        a = np.zeros((N_STATES, N_STATES))
        b = np.zeros((N_STATES, N_INPUTS))
        a[RADIAL_Q, RADIAL_V] = np.eye(4)
        kx, ki = self.position_stiffness_per_channel, self.current_stiffness_per_channel
        a[RADIAL_V, RADIAL_Q] = m_inv @ (p.position_stiffness_n_per_m * tb.T @ tb if kx is None
                                         else tb.T @ np.diag(kx) @ tb)
        a[RADIAL_V, RADIAL_V] = -m_inv @ self.gyroscopic_matrix(speed_rad_s)
        a[RADIAL_V, RADIAL_I] = m_inv @ (p.current_stiffness_n_per_a * tb.T if ki is None else tb.T @ np.diag(ki))
        a[RADIAL_I, RADIAL_I] = -omega_amp * np.eye(4)
        b[RADIAL_I, 0:4] = omega_amp * np.eye(4)
        b[RADIAL_V, 5:9] = m_inv
        a[AXIAL_Z, AXIAL_V] = 1.0
        a[AXIAL_V, AXIAL_Z] = p.axial_position_stiffness_n_per_m / p.mass_kg
        a[AXIAL_V, AXIAL_I] = p.axial_current_stiffness_n_per_a / p.mass_kg
        a[AXIAL_I, AXIAL_I] = -omega_amp
        b[AXIAL_I, 4] = omega_amp
        b[AXIAL_V, 9] = 1.0 / p.mass_kg
        return a, b

    def discretise(self, speed_rad_s: float) -> Discretisation:
        """Exact zero-order-hold discretisation at the control period, cached per speed."""
        cached = self._cache.get(speed_rad_s)
        if cached is not None:
            return cached
        a, b = self.continuous_matrices(speed_rad_s)
        augmented = np.zeros((N_STATES + N_INPUTS, N_STATES + N_INPUTS))
        augmented[:N_STATES, :N_STATES] = a
        augmented[:N_STATES, N_STATES:] = b
        phi = scipy.linalg.expm(augmented * self.period_s)
        result = Discretisation(speed_rad_s, phi[:N_STATES, :N_STATES].copy(),
                                phi[:N_STATES, N_STATES:].copy())
        if len(self._cache) > 4096:
            self._cache.clear()
        self._cache[speed_rad_s] = result
        return result

    def open_loop_poles(self, speed_rad_s: float = 0.0) -> np.ndarray:
        """Eigenvalues of the mechanical part (amplifier states excluded)."""
        a, _ = self.continuous_matrices(speed_rad_s)
        mech = [0, 1, 2, 3, 4, 5, 6, 7, AXIAL_Z, AXIAL_V]
        return np.linalg.eigvals(a[np.ix_(mech, mech)])

    def current_to_sensor_system(self, speed_rad_s: float):
        """Continuous (A, B, C, D): coil-current commands (5) -> true sensor displacements (5)."""
        a, b = self.continuous_matrices(speed_rad_s)
        return a, b[:, :5], self.sensor_output.copy(), np.zeros((5, 5))

    def force_to_generalised(self, z: float) -> np.ndarray:
        """4×2 map of a radial force [F_x, F_y] applied at axial position z to Q = [Q_x, Q_y, Q_α, Q_β]."""
        return np.array([[1.0, 0.0], [0.0, 1.0], [0.0, -z], [z, 0.0]])
