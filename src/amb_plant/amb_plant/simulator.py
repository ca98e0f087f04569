"""Step-by-step simulation of the rig: rotor model plus disturbances, sensors, amplifiers and backup bearings.

The simulator is the ROS-free core of ``plant_node``.  One control step k covers [t_k, t_{k+1}),
t_k = k·T, T = 1/control_rate_hz:

1. :meth:`PlantSimulator.measure` returns what the ADCs see at t_k: sensor displacement minus runout
   (thesis eq 2.8, q̂_s = q_s − Θq_s), plus noise, quantised to ``displacement_counts_per_m`` and clipped to
   the ADC range (thesis §5.1, eq 5.1/5.2); the measured coil currents, quantised the same way; the rotor
   angle and speed from the encoder.
2. :meth:`PlantSimulator.advance` takes the current command for step k, clips it to ±current_limit_a
   (saturation event), holds it over the step (zero-order hold), and advances the exact discretisation.
   Forces that are not part of the linear model are evaluated once per step and held too: gravity,
   unbalance (at the interval's midpoint angle, which makes the hold error O((Ω·T)²)) and backup-bearing
   contact (at t_k; penalty spring-damper with Coulomb friction, stiff but stable at the control rate).

Conventions (axes, phasors, channel order) are those of ``docs/CONVENTIONS.md``.

Unbalance (thesis §2.3.1, eq 2.5): point masses on the correction planes at a radius.  A mass m_u at
rotor-frame angle φ on a plane at axial position z exerts on the rotor the inertial force
F_x + j·F_y = m_u·r·e^{j(θ+φ)}·(Ω² − j·Ω̇) at z.  The equivalent static eccentricity ξ·e^{jθ_s} and couple
tilt σ·e^{jγ} of eq 2.5 are given by :func:`unbalance_to_eccentricity`.

Sensor runout (eq 2.7): for each plane P ∈ {A, B} and harmonic order k an out-of-roundness of amplitude
A_k and phase φ_k; the x sensor reads A_k·cos(kθ + φ_k), the y sensor (90° further round in the direction
of rotation) A_k·cos(kθ + φ_k − k·π/2).  (For k = 1 this is a centre offset of the sensor track.)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from amb_plant.profiles import ProfileError, RigProfile
from amb_plant.rotor_model import (AXIAL_I, AXIAL_V, AXIAL_Z, CURRENT_INDICES, N_STATES, RADIAL_Q,
                                   RADIAL_V, RotorModel)

TWO_PI = 2.0 * math.pi


@dataclass
class UnbalanceMass:
    """A point mass on a correction plane; angle in the rotor frame (from the rotor-angle zero)."""

    plane: str          # 'A' or 'B'
    mass_kg: float
    angle_rad: float
    radius_m: float

    def phasor_kgm(self) -> complex:
        return self.mass_kg * self.radius_m * complex(math.cos(self.angle_rad), math.sin(self.angle_rad))


@dataclass
class RunoutHarmonic:
    """Sensor-track runout of one harmonic order on one sensor plane (eq 2.7)."""

    plane: str          # 'A' or 'B'
    order: int
    amplitude_m: float
    phase_rad: float


class SpeedSchedule:
    """Piecewise-linear rotor speed Ω(t) with the angle integrated exactly.

    ``times_s`` strictly increasing, starting at 0; ``speeds_hz`` ≥ 0; constant after the last point.
    """

    def __init__(self, times_s, speeds_hz, initial_angle_rad: float = 0.0):
        times = np.asarray(times_s, dtype=float).ravel()
        speeds = np.asarray(speeds_hz, dtype=float).ravel()
        if times.size == 0 or times.size != speeds.size:
            raise ProfileError('speed.times_s', 'needs as many times as speeds (at least one)')
        if times[0] != 0.0 or np.any(np.diff(times) <= 0.0):
            raise ProfileError('speed.times_s', f'must start at 0 and increase strictly, got {times.tolist()}')
        if np.any(~np.isfinite(speeds)) or np.any(speeds < 0.0):
            raise ProfileError('speed.speeds_hz', f'must be finite and >= 0, got {speeds.tolist()}')
        self.times_s = times
        self.omega = TWO_PI * speeds
        slopes = np.zeros(times.size)
        slopes[:-1] = np.diff(self.omega) / np.diff(times)
        self.slopes = slopes
        angles = np.zeros(times.size)
        for j in range(times.size - 1):
            dt = times[j + 1] - times[j]
            angles[j + 1] = angles[j] + self.omega[j] * dt + 0.5 * slopes[j] * dt * dt
        self.angles = angles + initial_angle_rad

    @classmethod
    def constant(cls, speed_hz: float) -> 'SpeedSchedule':
        return cls([0.0], [speed_hz])

    def _segment(self, t: float) -> int:
        return max(0, int(np.searchsorted(self.times_s, t, side='right')) - 1)

    def evaluate(self, t: float) -> tuple[float, float, float]:
        """(angle [rad, unwrapped], speed [rad/s], acceleration [rad/s²]) at time t."""
        j = self._segment(t)
        tau = t - self.times_s[j]
        slope = self.slopes[j]
        return (self.angles[j] + self.omega[j] * tau + 0.5 * slope * tau * tau,
                self.omega[j] + slope * tau, slope)

    @property
    def max_speed_hz(self) -> float:
        return float(np.max(self.omega)) / TWO_PI


@dataclass
class Disturbances:
    """Everything a scenario adds to the rig: unbalance, runout, speed, noise."""

    masses: list[UnbalanceMass] = field(default_factory=list)
    runout: list[RunoutHarmonic] = field(default_factory=list)
    speed: SpeedSchedule = field(default_factory=lambda: SpeedSchedule.constant(0.0))
    axial_force_n: float = 0.0


def unbalance_to_eccentricity(profile: RigProfile, masses: list[UnbalanceMass]) -> dict[str, complex]:
    """Static eccentricity ξ·e^{jθ_s} [m] and couple tilt σ·e^{jγ} [rad] of the inertia axis (eq 2.5).

    ξ = ΣU/m; σ = Σ z·U / (I_r − I_z) (the inertia axis' tilt that the product of inertia of the masses
    produces; the sign follows x(z) = x + β·z).
    """
    z_of = {'A': -profile.correction_plane_a_m, 'B': profile.correction_plane_b_m}
    static = sum((m.phasor_kgm() for m in masses), 0j) / profile.mass_kg
    moment = sum((z_of[m.plane] * m.phasor_kgm() for m in masses), 0j)
    couple = moment / (profile.inertia_radial_kgm2 - profile.inertia_polar_kgm2)
    return {'static_m': static, 'couple_rad': couple}


@dataclass
class Measurement:
    """What the plant publishes for one step (SI units)."""

    step: int
    time_s: float
    displacement_m: np.ndarray      # 5, as the ADC sees it (runout, noise, quantisation)
    true_displacement_m: np.ndarray  # 5, true position at the sensor planes
    currents_a: np.ndarray          # 5, measured coil currents (quantised)
    angle_rad: float                # wrapped to [0, 2π)
    revolutions: int
    speed_hz: float


@dataclass
class PlantEvent:
    kind: str          # 'touchdown', 'liftoff', 'saturation', 'saturation_end', 'mass_changed'
    step: int
    channel: str
    value: float
    description: str


class PlantSimulator:
    """The simulated rig (see module docstring)."""

    NOISE_BLOCK = 4096
    SPEED_GRID_HZ = 1e-3   # ramps re-discretise on this speed grid (G(Ω) changes by < 1e-6 relative)

    def __init__(self, profile: RigProfile, disturbances: Disturbances | None = None, seed: int = 0,
                 initial_state: str = 'resting'):
        self.profile = profile
        self.model = RotorModel(profile)
        self.disturbances = disturbances or Disturbances()
        self.rng = np.random.default_rng(seed)
        self.step_index = 0
        self.period_s = profile.control_period_s
        self.state = np.zeros(N_STATES)
        self.events: list[PlantEvent] = []
        self._contact = {'A': False, 'B': False, 'z': False}
        self._saturated = np.zeros(5, dtype=bool)
        self._noise = np.zeros((0, 5))
        self._noise_pos = 0
        full_scale = 2 ** (profile.adc_bits - 1)
        self._adc_min, self._adc_max = -full_scale, full_scale - 1
        self._displacement_scale = profile.displacement_counts_per_m * profile.sensor_gain
        self._current_scale = profile.current_counts_per_a
        g = profile.gravity_m_s2 * np.asarray(profile.gravity_direction)
        self._gravity_q = np.array([profile.mass_kg * g[0], profile.mass_kg * g[1], 0.0, 0.0,
                                    profile.mass_kg * g[2]])
        self._gravity_q[4] += self.disturbances.axial_force_n
        self._z_backup = self.model.z_bearing
        self._rebuild_unbalance()
        self._rebuild_runout()
        self._speed_key = None
        self._disc = None
        if initial_state == 'resting':
            self._rest_on_backup_bearings()
        elif initial_state != 'centred':
            raise ProfileError('initial_state', f"must be 'resting' or 'centred', got {initial_state!r}")

    # ----------------------------------------------------------------------------------- set-up
    def _rest_on_backup_bearings(self) -> None:
        """Static equilibrium on the backup bearings with zero current (gravity + k_x against contact)."""
        p = self.profile
        g_dir = np.asarray(p.gravity_direction)
        k_c, k_x = p.contact_stiffness_n_per_m, p.position_stiffness_n_per_m
        radial = math.hypot(g_dir[0], g_dir[1])
        if radial > 1e-9:
            weight_per_bearing = 0.5 * p.mass_kg * p.gravity_m_s2 * radial
            depth = (weight_per_bearing + k_x * p.backup_clearance_m) / (k_c - k_x)
            offset = (p.backup_clearance_m + depth) / radial
            self.state[0] = g_dir[0] * offset
            self.state[1] = g_dir[1] * offset
        if abs(g_dir[2]) > 1e-9:
            k_xz = p.axial_position_stiffness_n_per_m
            weight = p.mass_kg * p.gravity_m_s2 * abs(g_dir[2])
            depth = (weight + k_xz * p.axial_backup_clearance_m) / (k_c - k_xz)
            self.state[AXIAL_Z] = math.copysign(p.axial_backup_clearance_m + depth, g_dir[2])

    def _rebuild_unbalance(self) -> None:
        z_of = {'A': self.model.z_correction[0], 'B': self.model.z_correction[1]}
        self._u_force = sum((m.phasor_kgm() for m in self.disturbances.masses), 0j)
        self._u_moment = sum((z_of[m.plane] * m.phasor_kgm() for m in self.disturbances.masses), 0j)

    def _rebuild_runout(self) -> None:
        runout = self.disturbances.runout
        self._runout_orders = np.array([h.order for h in runout], dtype=float)
        coeff = np.zeros((4, len(runout)), dtype=complex)
        rows = {'A': (0, 2), 'B': (1, 3)}
        for j, h in enumerate(runout):
            row_x, row_y = rows[h.plane]
            coeff[row_x, j] = h.amplitude_m * np.exp(1j * h.phase_rad)
            coeff[row_y, j] = h.amplitude_m * np.exp(1j * (h.phase_rad - h.order * 0.5 * math.pi))
        self._runout_coeff = coeff

    def attach_mass(self, mass: UnbalanceMass) -> None:
        """Attach (or with a negative mass remove) a point mass on the running rotor."""
        if mass.plane not in ('A', 'B'):
            raise ProfileError('plane', f"must be 'A' or 'B', got {mass.plane!r}")
        if not (math.isfinite(mass.mass_kg) and math.isfinite(mass.angle_rad)
                and math.isfinite(mass.radius_m) and mass.radius_m > 0.0):
            raise ProfileError('mass', f'non-finite mass, angle or non-positive radius: {mass}')
        self.disturbances.masses.append(mass)
        self._rebuild_unbalance()
        self.events.append(PlantEvent('mass_changed', self.step_index, mass.plane, mass.mass_kg,
                                      f'{mass.mass_kg * 1e6:.1f} mg at {math.degrees(mass.angle_rad):.1f} deg, '
                                      f'r = {mass.radius_m * 1e3:.1f} mm on plane {mass.plane}'))

    # --------------------------------------------------------------------------------- stepping
    @property
    def time_s(self) -> float:
        return self.step_index * self.period_s

    def true_sensor_displacement(self) -> np.ndarray:
        return self.model.sensor_output @ self.state

    def runout_m(self, angle_rad: float) -> np.ndarray:
        """Runout Θq_s at the four radial sensors for a rotor angle (eq 2.7)."""
        if self._runout_orders.size == 0:
            return np.zeros(4)
        return (self._runout_coeff @ np.exp(1j * self._runout_orders * angle_rad)).real

    def _next_noise(self) -> np.ndarray:
        if self._noise_pos >= self._noise.shape[0]:
            self._noise = self.rng.standard_normal((self.NOISE_BLOCK, 5)) * self.profile.sensor_noise_m
            self._noise_pos = 0
        row = self._noise[self._noise_pos]
        self._noise_pos += 1
        return row

    def measure(self) -> Measurement:
        """The ADC readings and encoder at the current step t_k (does not advance time)."""
        t = self.time_s
        angle, omega, _ = self.disturbances.speed.evaluate(t)
        true = self.model.sensor_output @ self.state
        seen = true.copy()
        seen[:4] -= self.runout_m(angle)
        if self.profile.sensor_noise_m > 0.0:
            seen += self._next_noise()
        counts = np.clip(np.rint(seen * self._displacement_scale), self._adc_min, self._adc_max)
        current_counts = np.clip(np.rint(self.state[list(CURRENT_INDICES)] * self._current_scale),
                                 self._adc_min, self._adc_max)
        revolutions = math.floor(angle / TWO_PI)
        return Measurement(step=self.step_index, time_s=t, displacement_m=counts / self._displacement_scale,
                           true_displacement_m=true, currents_a=current_counts / self._current_scale,
                           angle_rad=angle - revolutions * TWO_PI, revolutions=revolutions,
                           speed_hz=omega / TWO_PI)

    def _discretisation(self, omega: float):
        key = round(omega / (TWO_PI * self.SPEED_GRID_HZ))
        if key != self._speed_key:
            self._speed_key = key
            self._disc = self.model.discretise(key * TWO_PI * self.SPEED_GRID_HZ)
        return self._disc

    def _unbalance_q(self, t_mid: float) -> tuple[np.ndarray, float]:
        angle, omega, alpha = self.disturbances.speed.evaluate(t_mid)
        q = np.zeros(5)
        if self._u_force != 0j or self._u_moment != 0j:
            rot = complex(math.cos(angle), math.sin(angle)) * complex(omega * omega, -alpha)
            force = self._u_force * rot
            moment = self._u_moment * rot       # Σ z·F
            q[0], q[1] = force.real, force.imag
            q[2], q[3] = -moment.imag, moment.real   # Q_α = −Σ z·F_y, Q_β = Σ z·F_x
        return q, omega

    def _contact_q(self, omega: float) -> np.ndarray:
        p = self.profile
        q = np.zeros(5)
        s = self.state
        c = p.backup_clearance_m
        for plane, z in zip(('A', 'B'), self._z_backup):
            x = s[0] + s[3] * z
            y = s[1] - s[2] * z
            r = math.hypot(x, y)
            in_contact = r > c
            if in_contact:
                nx, ny = x / r, y / r
                vx = s[4] + s[7] * z
                vy = s[5] - s[6] * z
                normal = p.contact_stiffness_n_per_m * (r - c) + p.contact_damping_ns_per_m * (vx * nx + vy * ny)
                normal = max(normal, 0.0)
                friction = p.extra.get('contact_friction', 0.1) * normal if omega > 0.0 else 0.0
                # Friction on the rotor opposes its surface velocity (+θ direction: tangent (−ny, nx)).
                fx = -normal * nx + friction * ny
                fy = -normal * ny - friction * nx
                q[0] += fx
                q[1] += fy
                q[2] += -z * fy
                q[3] += z * fx
            self._contact_transition(plane, in_contact, max(r - c, 0.0))
        z_pos = s[AXIAL_Z]
        in_axial = abs(z_pos) > p.axial_backup_clearance_m
        if in_axial:
            sign = math.copysign(1.0, z_pos)
            normal = (p.contact_stiffness_n_per_m * (abs(z_pos) - p.axial_backup_clearance_m)
                      + p.contact_damping_ns_per_m * s[AXIAL_V] * sign)
            q[4] = -sign * max(normal, 0.0)
        self._contact_transition('z', in_axial, max(abs(z_pos) - p.axial_backup_clearance_m, 0.0))
        return q

    def _contact_transition(self, plane: str, in_contact: bool, depth: float) -> None:
        if in_contact == self._contact[plane]:
            return
        was_any = any(self._contact.values())
        self._contact[plane] = in_contact
        if in_contact:
            self.events.append(PlantEvent('touchdown', self.step_index, plane, depth,
                                          f'rotor touched the backup bearing at {plane}'))
        elif was_any and not any(self._contact.values()):
            self.events.append(PlantEvent('liftoff', self.step_index, plane, 0.0,
                                          'rotor clear of every backup bearing'))

    @property
    def in_contact(self) -> bool:
        return any(self._contact.values())

    def advance(self, command_a) -> None:
        """Apply the coil-current command for step k over [t_k, t_{k+1}) and move to step k+1."""
        command = np.asarray(command_a, dtype=float)
        limit = self.profile.current_limit_a
        saturated = np.abs(command) > limit
        if np.any(saturated != self._saturated):
            for ch in np.flatnonzero(saturated != self._saturated):
                name = ('xa', 'xb', 'ya', 'yb', 'z')[ch]
                kind = 'saturation' if saturated[ch] else 'saturation_end'
                self.events.append(PlantEvent(kind, self.step_index, name, float(command[ch]),
                                              f'current command {command[ch]:+.3f} A on {name} '
                                              f'{"clipped to" if saturated[ch] else "back within"} ±{limit} A'))
            self._saturated = saturated
        command = np.clip(command, -limit, limit)
        t_mid = self.time_s + 0.5 * self.period_s
        q_unbalance, omega_mid = self._unbalance_q(t_mid)
        q_ext = self._gravity_q + q_unbalance + self._contact_q(omega_mid)
        disc = self._discretisation(omega_mid)
        self.state = disc.ad @ self.state + disc.bd @ np.concatenate((command, q_ext))
        self.step_index += 1

    def take_events(self) -> list[PlantEvent]:
        events, self.events = self.events, []
        return events


__all__ = ['Disturbances', 'Measurement', 'PlantEvent', 'PlantSimulator', 'RunoutHarmonic',
           'SpeedSchedule', 'UnbalanceMass', 'unbalance_to_eccentricity', 'RADIAL_Q', 'RADIAL_V',
           'AXIAL_I']
