"""The simulated plant's linear part: the nominal rotor model, or its extension to the plant's truth.

Without plant truth, eddy-current lag, flexible modes or extra forces this IS
:class:`amb_common.rotor_model.RotorModel` (same matrices, same discretisation, bit for bit).  Otherwise
the state and input of rotor_model are extended, keeping their first 15 states and 10 inputs where
they are (the kernels index them):

* per-channel stiffness (plant truth): F_b = K_x·x_b + K_i·i_f with K_x = diag(k_x,xa, k_x,xb, k_x,ya, k_x,yb),
  K_i = diag(k_i,xa, k_i,xb, k_i,ya, k_i,yb) (channel order), instead of the scalar k_x, k_i of eq 2.3;
* eddy-current lag (amb_plant.imperfections): 5 states i_f, τ_e·di_f/dt = i − i_f, and the bearing force
  uses i_f (the shunt still measures the coil current i);
* flexible modes (amb_plant.modal): per mode, states η_x, η_y, η̇_x, η̇_y; the bearing and sensor
  displacements gain Φ·η, the bearing forces drive the modes through Φ_bᵀ, so a mode near a bearing node
  but far from one at the sensors (non-collocation) is seen by the controller and fed back (spill-over);
* inputs: 5 forces at the bearing planes (xa, xb, ya, yb, z: nonlinear-force residual, disturbance
  forces; they act on the rigid body through T_bᵀ and on the modes through Φ_bᵀ), then 2 per mode
  (x, y) of forces that act on the modes only (the modal part of the unbalance).

State: [rotor_model's 15, i_f (5) if eddy, (η_x, η_y, η̇_x, η̇_y) per mode].
Input: [rotor_model's 10, F_b (5), (F_ηx, F_ηy) per mode] (the extra inputs only when extended).
"""
from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from amb_common.rotor_model import (AXIAL_I, AXIAL_V, N_INPUTS, N_STATES, RADIAL_Q, RADIAL_V,
                                    Discretisation, RotorModel)
from amb_plant.modal import FlexibleModes
from amb_plant.truth import PlantTruth


class PlantModel:
    """Continuous and discrete linear model of the simulated plant (module docstring)."""

    def __init__(self, truth: PlantTruth, eddy_time_constant_s: float = 0.0, modes: FlexibleModes | None = None,
                 force_inputs: bool = False):
        self.truth = truth
        self.profile = truth.profile
        self.rotor = RotorModel(truth.profile)
        self.eddy_s = float(eddy_time_constant_s)
        self.modes = modes
        n_modes = modes.count if modes is not None else 0
        self.extended = bool(truth.per_bearing or self.eddy_s > 0.0 or n_modes or force_inputs)
        self.z_bearing = self.rotor.z_bearing
        self.z_correction = self.rotor.z_correction
        self.period_s = self.rotor.period_s
        if not self.extended:
            self.n_states, self.n_inputs = N_STATES, N_INPUTS
            self.sensor_output = self.rotor.sensor_output
            self.bearing_output = self.rotor.bearing_output
            self.force_current = np.array([8, 9, 10, 11, 14])
            return
        self.eddy_index = N_STATES if self.eddy_s > 0.0 else None
        self.modal_index = N_STATES + (5 if self.eddy_s > 0.0 else 0)
        self.n_states = self.modal_index + 4 * n_modes
        self.force_input = N_INPUTS
        self.modal_input = N_INPUTS + 5
        self.n_inputs = self.modal_input + 2 * n_modes
        self.force_current = (np.arange(self.eddy_index, self.eddy_index + 5) if self.eddy_index is not None
                              else np.array([8, 9, 10, 11, 14]))
        self.n_modes = n_modes
        self.phi_bearing = self._shape_matrix('bearing_a', 'bearing_b')      # 4 × n_states (radial)
        self.phi_sensor = self._shape_matrix('sensor_a', 'sensor_b')
        sensor_output = np.zeros((5, self.n_states))
        sensor_output[:, :N_STATES] = self.rotor.sensor_output
        sensor_output[:4] += self.phi_sensor
        bearing_output = np.zeros((5, self.n_states))
        bearing_output[:, :N_STATES] = self.rotor.bearing_output
        bearing_output[:4] += self.phi_bearing
        self.sensor_output = sensor_output
        self.bearing_output = bearing_output
        self._cache: dict[float, Discretisation] = {}

    def modal_position(self, mode: int, direction: int) -> int:
        """State index of η of ``mode`` in x (direction 0) or y (1)."""
        return self.modal_index + 4 * mode + direction

    def _shape_matrix(self, plane_a: str, plane_b: str) -> np.ndarray:
        """Rows xa, xb, ya, yb of the elastic displacement Φ·η at two planes (zero without modes)."""
        out = np.zeros((4, self.n_states))
        if self.modes is None:
            return out
        for n in range(self.modes.count):
            for row, plane, direction in ((0, plane_a, 0), (1, plane_b, 0), (2, plane_a, 1), (3, plane_b, 1)):
                out[row, self.modal_position(n, direction)] = self.modes.shapes[plane][n]
        return out

    def correction_shapes(self) -> np.ndarray:
        """(n_modes, 2): φ_n at the correction planes A, B (the unbalance's modal forces)."""
        if self.modes is None:
            return np.zeros((0, 2))
        return np.column_stack([self.modes.shapes['correction_a'], self.modes.shapes['correction_b']])

    # ------------------------------------------------------------------------------- matrices
    def continuous_matrices(self, speed_rad_s: float) -> tuple[np.ndarray, np.ndarray]:
        if not self.extended:
            return self.rotor.continuous_matrices(speed_rad_s)
        p = self.profile
        a0, b0 = self.rotor.continuous_matrices(speed_rad_s)
        n, m = self.n_states, self.n_inputs
        a = np.zeros((n, n))
        b = np.zeros((n, m))
        a[:N_STATES, :N_STATES] = a0
        b[:N_STATES, :N_INPUTS] = b0
        tb = self.rotor.bearing_transform
        m_inv = np.linalg.inv(self.rotor.mass_matrix)
        kx = np.diag(self.truth.position_stiffness_n_per_m)
        ki = np.diag(self.truth.current_stiffness_n_per_a)
        # bearing displacement x_b = T_b q + Φ_b η ; force F_b = K_x x_b + K_i i_f (+ F_extra)
        xb = np.zeros((4, n))
        xb[:, RADIAL_Q] = tb
        xb += self.phi_bearing
        current_cols = self.force_current[:4]
        fb = kx @ xb                                   # force per unit state, radial channels
        fb_i = np.zeros((4, n))
        fb_i[:, current_cols] = ki
        a[RADIAL_V, :] = 0.0
        a[RADIAL_V, RADIAL_V] = -m_inv @ self.rotor.gyroscopic_matrix(speed_rad_s)
        a[RADIAL_V, :] += m_inv @ tb.T @ (fb + fb_i)
        b[RADIAL_V, self.force_input:self.force_input + 4] = m_inv @ tb.T
        # axial: force current i_f,z when eddy currents lag
        if self.eddy_index is not None:
            a[AXIAL_V, AXIAL_I] = 0.0
            a[AXIAL_V, self.force_current[4]] = p.axial_current_stiffness_n_per_a / p.mass_kg
            tau = 1.0 / self.eddy_s
            for ch, coil in enumerate((8, 9, 10, 11, AXIAL_I)):
                f = self.force_current[ch]
                a[f, f] = -tau
                a[f, coil] = tau
        b[AXIAL_V, self.force_input + 4] = 1.0 / p.mass_kg
        # modes: η̈ = −ω²η − 2ζωη̇ + Φ_bᵀ F_b (+ modal-only force)
        if self.modes is not None:
            for k in range(self.modes.count):
                w = 2.0 * math.pi * self.modes.frequencies_hz[k]
                zeta = self.modes.damping_ratios[k]
                phi_b = np.array([self.modes.shapes['bearing_a'][k], self.modes.shapes['bearing_b'][k]])
                for direction, rows in ((0, slice(0, 2)), (1, slice(2, 4))):
                    eta = self.modal_position(k, direction)
                    eta_dot = eta + 2
                    a[eta, eta_dot] = 1.0
                    a[eta_dot, eta] = -w * w
                    a[eta_dot, eta_dot] = -2.0 * zeta * w
                    a[eta_dot, :] += phi_b @ (fb + fb_i)[rows]
                    b[eta_dot, self.force_input + rows.start:self.force_input + rows.stop] = phi_b
                    b[eta_dot, self.modal_input + 2 * k + direction] = 1.0
        return a, b

    def discretise(self, speed_rad_s: float) -> Discretisation:
        """Exact zero-order-hold discretisation at the control period, cached per speed."""
        if not self.extended:
            return self.rotor.discretise(speed_rad_s)
        cached = self._cache.get(speed_rad_s)
        if cached is not None:
            return cached
        result = self.discretise_over(speed_rad_s, self.period_s)
        if len(self._cache) > 4096:
            self._cache.clear()
        self._cache[speed_rad_s] = result
        return result

    def discretise_over(self, speed_rad_s: float, period_s: float) -> Discretisation:
        """Exact ZOH discretisation over any period (the contact sub-steps use T/n)."""
        a, b = self.continuous_matrices(speed_rad_s)
        n, m = self.n_states, self.n_inputs
        augmented = np.zeros((n + m, n + m))
        augmented[:n, :n] = a
        augmented[:n, n:] = b
        phi = scipy.linalg.expm(augmented * period_s)
        return Discretisation(speed_rad_s, phi[:n, :n].copy(), phi[:n, n:].copy())
