"""Step-by-step simulation of the rig: rotor model plus disturbances, sensors, amplifiers and backup bearings.

The simulator is the ROS-free core of ``plant_node``.  One control step k covers [t_k, t_{k+1}),
t_k = k·T, T = 1/control_rate_hz:

1. :meth:`PlantSimulator.measure` returns what the ADCs see at t_k: sensor displacement minus runout
   (thesis eq 2.8, q̂_s = q_s − Θq_s), plus noise, quantised to ``displacement_counts_per_m`` and clipped to
   the ADC range (thesis §5.1, eq 5.1/5.2); the measured coil currents, quantised the same way (an ADC
   at the end of its range is an ``adc_clip`` event: the reading is no longer the current); the true
   coil currents; the rotor angle and speed as the declared angle sensor gives them (amb_plant.angle_sensor:
   an encoder's count, a keyphasor's pulses, nothing; the ideal sensor by default), and the rotor's own speed as
   analysis ground truth.
2. :meth:`PlantSimulator.advance` takes the current command for step k, clips it to ±current_limit_a,
   holds it over the step (zero-order hold), and advances the exact discretisation.  A command or a coil
   current AT the limit is a ``saturation`` event, whoever clipped it (the PID clips its own output).
   Forces that are not part of the linear model are evaluated once per step and held too: gravity and
   unbalance (at the interval's midpoint angle, which makes the hold error O((Ω·T)²)).
3. Backup bearings (a ball-bearing retainer at each radial bearing plane, a thrust face axially): when
   the rotor may touch during the step, the step is integrated in sub-steps with an implicit Hertz contact
   N = K·δ^1.5 + η·δ^(1/4)·δ̇ and Coulomb friction (amb_plant.kernels docstring): stable at any stiffness,
   only the damper and friction remove energy, nothing adds it, never tensile.
   K = ``backup_hertz_constant_n_per_m1_5`` (the retainer pair's, from its geometry: profile comments);
   η = ζ·√(m_b·K) with ζ such that an impact rebounds with the stated restitution ``backup_restitution``
   at every speed (:func:`hertz_damping_ratio`, Tsuji et al. 1992), m_b the rotor's effective mass at a
   bearing, 1/m_b = 1/m + l_b²/I_r.  Sub-steps: h = T/n with an impact at CONTACT_DESIGN_SPEED_M_PER_S
   lasting ≥ CONTACT_SUBSTEPS_PER_IMPACT sub-steps on m_b (:func:`hertz_impact_duration_s`).  Friction
   opposes the slip of the journal over the retainer's inner race; the race of a ball bearing turns
   freely and is ASSUMED to run at the journal's surface speed (it is light next to the rotor), so the
   slip is the whirl (the tangential velocity of the journal centre) and friction damps the whirl.  Not
   modelled: the race's spin-up, hence no friction-driven backward whirl (dry whip) — a retainer whose
   race seizes is outside this model.
4. Divergence guard: a non-finite state, or a rotor at a bearing plane farther from the centre than the
   magnet's air gap (``air_gap_m``, ``axial_air_gap_m``: the backup bearing has been crossed, no rig can
   be in that state), ends the run: a ``diverged`` event and :class:`PlantDiverged`.

Imperfections and plant truth (both OFF by default, so the ideal rig is unchanged): the plant reads
``imperfections.*`` and ``modes.*`` from the profile (or the ``plant_parameters`` given to it, which win)
and ``truth.*`` from ``plant_parameters`` only.  Sensor noise (white + 1/f), the anti-alias filter, the
true sensor gain and offset act in :meth:`measure`, and so do the current sensor's low-pass and noise and the
hysteresis ripple on the sampled current; the voltage-limited amplifier with its command latency (a FIFO of
commands), back-EMF and ripple state, the nonlinear bearing force, disturbance forces and the modal part of the
unbalance in :meth:`advance` (``kernels.imperfection_kernel``, before the linear step); eddy-current lag,
flexible modes and the true per-bearing stiffness are states and inputs of :class:`amb_plant.plant_model.PlantModel`;
drive-speed ripple and jitter perturb the speed schedule (amb_plant.imperfections).  Random streams: the white
noise draws from ``default_rng(seed)`` as the ideal plant always has; 1/f noise, jitter, broadband forces and the
current-sensor noise from ``default_rng([seed, 1|2|3|4])``, so one seed gives one run.  ASSUMED: backup-bearing
contact and the divergence checks see the rigid-body displacement (an elastic deflection at the bearing of a mode well
above the running speed is ≪ the clearance); gravity does not load the free-free modes (it is uniform).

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

import functools
import math
from dataclasses import dataclass

import numpy as np

from scipy.optimize import brentq
from scipy.special import beta as beta_function

from amb_plant import kernels
from amb_plant.angle_sensor import OUT_LAST_PULSE, OUT_PULSES, PlantAngleSensor
from amb_plant.imperfections import (BearingForce, NoiseGenerator, command_delay_weights, imperfections_from_parameters,
                                    split_delay)
from amb_plant.kernels import advance_kernel, contact_kernel, guard_kernel, imperfection_kernel, measure_kernel
from amb_plant.modal import modes_from_parameters
from amb_plant.plant_model import PlantModel
from amb_plant.truth import plant_parameters_of, plant_truth
from amb_common.angle_sensing import angle_sensor_of
from amb_common.channels import CHANNELS
from amb_common.disturbances import Disturbances, RunoutHarmonic, SpeedSchedule, UnbalanceMass
from amb_common.profiles import ProfileError, RigProfile
from amb_common.rotor_model import AXIAL_Z, CURRENT_INDICES

TWO_PI = 2.0 * math.pi
# Sub-steps over one impact at CONTACT_DESIGN_SPEED_M_PER_S (its Hertz duration; touchdowns hit at 0.3-0.7 m/s, and
# the duration goes as v^-0.2).  The discrete-gradient contact keeps the energy exactly at any h; this sets the
# accuracy of the damping and of the depth: measured in test_contact against the closed forms.
CONTACT_SUBSTEPS_PER_IMPACT = 40
CONTACT_DESIGN_SPEED_M_PER_S = 1.0
# t_c·v/δ_max of an undamped Hertz impact: 2∫₀¹ du/√(1 − u^2.5) = 0.8·B(0.4, 0.5) = 2.943 (Johnson, Contact
# Mechanics, eq 11.24: 2.94)
HERTZ_DURATION_FACTOR = 0.8 * float(beta_function(0.4, 0.5))
NO_CELL = -(1 << 62)            # loop_no_grid: no ramp grid cell loaded
GUARD_REASONS = {kernels.GUARD_NON_FINITE: 'the state is not finite',
                 kernels.GUARD_RADIAL: 'the rotor is beyond the radial air gap at a bearing',
                 kernels.GUARD_AXIAL: 'the rotor is beyond the axial air gap'}


def _impact_in_units_of_the_contact(damping_ratio: float):
    """m·δ'' = −K·δ^1.5 − η·δ^(1/4)·δ', η = ζ·√(m·K), from δ = 0 at speed v, in the units δ* = (m·v²/K)^(2/5),
    t* = δ*/v, where it no longer depends on m, K or v: u'' = −u^1.5 − ζ·u^(1/4)·u'.  Until the force vanishes (its
    damper would pull from then on: the rotor leaves).  Returns (restitution, deepest u) (kernels.hertz_impact_kernel,
    within 1e-7 of an adaptive integration at this step)."""
    return kernels.hertz_impact_kernel(damping_ratio, 2e-4)


def hertz_restitution(damping_ratio: float) -> float:
    """Restitution of an impact on N = K·δ^1.5 + ζ·√(m·K)·δ^(1/4)·δ' (Tsuji, Tanaka & Ishida 1992, Powder Technol.
    71, eq 10): the δ^(1/4) makes it the same at every impact speed, as the linear spring-dashpot's is."""
    return 1.0 if damping_ratio == 0.0 else _impact_in_units_of_the_contact(damping_ratio)[0]


@functools.lru_cache(maxsize=64)
def hertz_damping_ratio(restitution: float) -> float:
    """ζ of :func:`hertz_restitution` for a stated restitution in (0, 1]."""
    if restitution >= 1.0:
        return 0.0
    high = 0.1
    while hertz_restitution(high) > restitution:
        high *= 2.0
    return brentq(lambda ratio: hertz_restitution(ratio) - restitution, 0.0, high, xtol=1e-10)


def hertz_impact_depth_m(mass_kg: float, hertz: float, speed_m_per_s: float, damping_ratio: float = 0.0) -> float:
    """Deepest penetration of an impact at ``speed_m_per_s``: ½·m·v² = (2/5)·K·δ_max^2.5 undamped (Johnson, Contact
    Mechanics, eq 11.23), (m·v²/K)^(2/5)·u_max(ζ) damped (:func:`_impact_in_units_of_the_contact`)."""
    scale = (mass_kg * speed_m_per_s ** 2 / hertz) ** 0.4
    if damping_ratio == 0.0:
        return 1.25 ** 0.4 * scale
    return scale * _impact_in_units_of_the_contact(damping_ratio)[1]


def hertz_impact_duration_s(mass_kg: float, hertz: float, speed_m_per_s: float) -> float:
    """Duration of an undamped Hertz impact: HERTZ_DURATION_FACTOR·δ_max/v."""
    return HERTZ_DURATION_FACTOR * hertz_impact_depth_m(mass_kg, hertz, speed_m_per_s) / speed_m_per_s


def hertz_resting_depth_m(hertz: float, load_n: float, pull_n_per_m: float, clearance_m: float) -> float:
    """δ of K·δ^1.5 = load + k_x·(c + δ): a rotor resting on a retainer, pulled outward by the magnets' k_x."""
    def balance(depth):
        return hertz * depth ** 1.5 - load_n - pull_n_per_m * (clearance_m + depth)
    high = max((load_n + pull_n_per_m * clearance_m) / hertz, 1e-300) ** (2.0 / 3.0)
    while balance(high) <= 0.0:
        high *= 2.0
    return brentq(balance, 0.0, high, xtol=1e-18, rtol=1e-15)


def _transposed(disc) -> tuple[np.ndarray, np.ndarray]:
    """(Adᵀ, Bdᵀ), C-contiguous: the layout the step kernels read (kernels._linear_step)."""
    return np.ascontiguousarray(disc.ad.T), np.ascontiguousarray(disc.bd.T)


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


@dataclass(slots=True)
class Measurement:
    """What the plant publishes for one step (SI units)."""

    step: int
    time_s: float
    displacement_m: np.ndarray      # 5, as the ADC sees it (runout, noise, quantisation)
    true_displacement_m: np.ndarray  # 5, true position at the sensor planes
    currents_a: np.ndarray          # 5, measured coil currents (quantised, clipped at the ADC's range)
    angle_rad: float                # what the angle sensor gives (amb_common.angle_sensing), wrapped to [0, 2π)
    revolutions: int
    speed_hz: float
    true_currents_a: np.ndarray | None = None   # 5, the coil currents themselves
    adc_clipped: int = 0            # bits 0-4: displacement ADC at its range end; bits 5-9: current ADC
    sensor_kind: int = 0            # amb_common.angle_sensing.KIND_*
    pulse_count: int = 0            # index / keyphasor pulses seen
    last_pulse_step: int = 0        # the step of the last one
    true_speed_hz: float = 0.0      # the rotor's own speed: analysis ground truth (like true_displacement_m), never
    #                                 a controller's input

    @property
    def reading(self) -> tuple[int, int, int, int]:
        """(step, revolutions, pulse_count, last_pulse_step): what a reader decodes besides angle and speed
        (amb_common.angle_sensing.decode_kernel)."""
        return self.step, self.revolutions, self.pulse_count, self.last_pulse_step


@dataclass
class PlantEvent:
    kind: str          # 'touchdown', 'liftoff', 'saturation', 'saturation_end', 'mass_changed', 'adc_clip',
    #                    'adc_clip_end', 'diverged', 'trip'
    step: int
    channel: str
    value: float
    description: str


class PlantDiverged(RuntimeError):
    """The divergence guard ended the run (module docstring); ``event`` is the ``diverged`` PlantEvent."""

    def __init__(self, event: PlantEvent):
        self.event = event
        super().__init__(f'plant diverged at step {event.step}: {event.description}')


class PlantSimulator:
    """The simulated rig (see module docstring)."""

    NOISE_BLOCK = 4096
    # During a ramp, Ad and Bd are interpolated linearly between exact discretisations on this speed grid;
    # they depend on Ω only through the gyroscopic term, so the error is O((I_z/I_r·Δ·T)²) ≈ 1e-11.
    RAMP_GRID_HZ = 1.0

    def __init__(self, profile: RigProfile, disturbances: Disturbances | None = None, seed: int = 0,
                 initial_state: str = 'resting', plant_parameters=None):
        """``profile``: the nominal rig; ``plant_parameters``: flat ``truth.*`` / ``imperfections.*`` /
        ``modes.*`` values for this plant (module docstring), over the profile's own."""
        params = plant_parameters_of(profile, plant_parameters)
        self.nominal = profile
        self.truth = plant_truth(profile, params)
        # from here on the plant's own (true) parameters; the controllers never see this object
        profile = self.truth.profile
        self.profile = profile
        self.imperfections = imperfections_from_parameters(params, profile, profile.source_path)
        imp = self.imperfections
        modes = modes_from_parameters(params, profile)
        self.model = PlantModel(self.truth, imp.eddy_time_constant_s, modes,
                                force_inputs=bool(imp.radial_force or imp.axial_force or imp.forces.active))
        self.disturbances = disturbances or Disturbances()
        self.rng = np.random.default_rng(seed)
        self._noise_source = NoiseGenerator(imp.noise, self.rng, np.random.default_rng([seed, 1]))
        self._jitter_rng = np.random.default_rng([seed, 2])
        self._force_rng = np.random.default_rng([seed, 3])
        self._current_rng = np.random.default_rng([seed, 4])
        # the declared rotor-angle sensor (the nominal profile's: the controllers decode with the same one)
        self.angle_sensor = PlantAngleSensor(angle_sensor_of(self.nominal), np.random.default_rng([seed, 5]))
        self.step_index = 0
        self.period_s = profile.control_period_s
        self.state = np.zeros(self.model.n_states)
        self.events: list[PlantEvent] = []
        self._contact = {'A': False, 'B': False, 'z': False}
        self._noise = np.zeros((0, 5))
        self._noise_pos = 0
        full_scale = 2 ** (profile.adc_bits - 1)
        self._adc_min, self._adc_max = -full_scale, full_scale - 1
        self._displacement_scale = profile.displacement_counts_per_m * profile.sensor_gain
        self._current_scale = profile.current_counts_per_a
        # the largest coil current the current ADC can read (thesis eq 5.2 gives 3.93 A against a 6 A limit)
        self.current_adc_full_scale_a = self._adc_max / self._current_scale
        g = profile.gravity_m_s2 * np.asarray(profile.gravity_direction)
        self._gravity_q = np.array([profile.mass_kg * g[0], profile.mass_kg * g[1], 0.0, 0.0,
                                    profile.mass_kg * g[2]])
        self._gravity_q[4] += self.disturbances.axial_force_n
        self._z_backup = np.array(self.model.z_bearing)
        self._rebuild_unbalance()
        self._rebuild_runout()
        self._constant_omega = None
        self._ramp_low = None
        self._schedule = None
        self._drive = np.zeros(3)
        self._discretised: dict = {}
        self._flags = 0
        self._adc_clipped = 0
        self._work = np.zeros(self.model.n_inputs)
        self._free = np.zeros(self.model.n_states)
        self._depth = np.zeros(3)
        self._zero_noise = np.zeros(5)
        self._setup_imperfections()
        self._sub_constant_omega = None
        self._sub_ramp_low = None
        # deepest penetration into each backup bearing (A, B, axial) over the run [m]
        self.max_penetration_m = np.zeros(3)
        self.failure: PlantEvent | None = None
        l_b = max(profile.bearing_a_m, profile.bearing_b_m)
        bearing_mass = 1.0 / (1.0 / profile.mass_kg + l_b ** 2 / profile.inertia_radial_kgm2)
        hertz = profile.backup_hertz_constant_n_per_m1_5
        # η [N s/m^1.25] of the stated restitution, on the rotor's mass seen at one bearing
        self.contact_damping = hertz_damping_ratio(profile.backup_restitution) * math.sqrt(bearing_mass * hertz)
        impact_s = hertz_impact_duration_s(bearing_mass, hertz, CONTACT_DESIGN_SPEED_M_PER_S)
        self.contact_substeps = max(1, math.ceil(CONTACT_SUBSTEPS_PER_IMPACT * self.period_s / impact_s))
        if initial_state == 'resting':
            self._rest_on_backup_bearings()
        elif initial_state != 'centred':
            raise ProfileError('initial_state', f"must be 'resting' or 'centred', got {initial_state!r}")
        # resting on the retainers is where the run starts, not a touchdown
        depth = self._contact_depths()
        self._contact = {plane: depth[plane] > 0.0 for plane in self._contact}
        self._flags = sum(1 << bit for bit, plane in enumerate(('A', 'B', 'z')) if self._contact[plane])

    # ----------------------------------------------------------------------------------- set-up
    def _rest_on_backup_bearings(self) -> None:
        """Static equilibrium on the backup bearings with zero current (gravity + k_x against contact)."""
        p = self.profile
        g_dir = np.asarray(p.gravity_direction)
        k_x = 0.5 * sum(self.truth.bearing_position_stiffness_n_per_m)
        radial = math.hypot(g_dir[0], g_dir[1])
        if radial > 1e-9:
            weight_per_bearing = 0.5 * p.mass_kg * p.gravity_m_s2 * radial
            depth = hertz_resting_depth_m(p.backup_hertz_constant_n_per_m1_5, weight_per_bearing, k_x,
                                          p.backup_clearance_m)
            offset = (p.backup_clearance_m + depth) / radial
            self.state[0] = g_dir[0] * offset
            self.state[1] = g_dir[1] * offset
        if abs(g_dir[2]) > 1e-9:
            k_xz = p.axial_position_stiffness_n_per_m
            weight = p.mass_kg * p.gravity_m_s2 * abs(g_dir[2])
            depth = hertz_resting_depth_m(p.backup_hertz_constant_n_per_m1_5, weight, k_xz,
                                          p.axial_backup_clearance_m)
            self.state[AXIAL_Z] = math.copysign(p.axial_backup_clearance_m + depth, g_dir[2])

    def _setup_imperfections(self) -> None:
        """Arrays the kernels take for the imperfections (all inert for the ideal rig)."""
        imp, model, truth = self.imperfections, self.model, self.truth
        p = self.profile
        filt = imp.sensor_filter
        if filt is not None:
            fa, fb, fc, fd = filt.state_space()
            self._filt = (fa, np.concatenate([fb, fc, [fd]]))
        else:
            self._filt = (np.zeros((0, 0)), np.zeros(1))
        self._filt_state = np.zeros((5, self._filt[0].shape[0]))
        self._filt_scratch = np.zeros(self._filt[0].shape[0])
        self._sensor_shaped = bool(filt is not None or np.any(truth.sensor_gain != 1.0)
                                   or np.any(truth.sensor_offset_m != 0.0))
        self._sensor = np.array([truth.sensor_gain, truth.sensor_offset_m], dtype=float)
        amp = imp.amplifier
        lrv = ((amp.inductance_h, amp.resistance_ohm, amp.supply_voltage_v)
               if amp is not None and amp.voltage_limited else (0.0, 0.0, 0.0))
        delayed = amp is not None and amp.delayed
        omega_a = 2.0 * math.pi * p.amplifier_bandwidth_hz
        emf = amp is not None and amp.back_emf
        band = amp.hysteresis_band_a if amp is not None else 0.0
        self._amp = np.array([p.current_limit_a, self.period_s, omega_a, *lrv, float(delayed), float(emf), band])
        # the hysteresis ripple per channel: value [A], direction (+1 rising); 0, rising at the start (kernels)
        self._rippled = band > 0.0
        self._ripple = np.zeros((2, 5))
        self._ripple[1] = 1.0
        # ẋ_b = C_b·A·s: the bearing-plane rows pick positions only, whose derivatives A takes from the velocity
        # states alone (C_b·B = 0), at any speed (the gyroscopic terms sit in the velocity rows)
        self._bearing_velocity = np.ascontiguousarray(model.bearing_output @ model.continuous_matrices(0.0)[0])
        # command latency (imperfections docstring): per channel d, α, f·T, T − f·T and the decays over both parts
        self._delay = np.zeros((6, 5))
        lags = [0] * 5
        if delayed:
            for ch, tau in enumerate(amp.command_delay_s):
                lag, alpha = command_delay_weights(float(tau), self.period_s, p.amplifier_bandwidth_hz)
                first = split_delay(float(tau), self.period_s)[1] * self.period_s
                rest = self.period_s - first
                self._delay[:, ch] = (lag, alpha, first, rest, math.exp(-omega_a * first), math.exp(-omega_a * rest))
                lags[ch] = lag
        # the last max(d) + 2 commands (0 before the run); the newest at row _fifo_pos[0]
        self._fifo = np.zeros((max(lags) + 2, 5))
        self._fifo_pos = np.zeros(1, dtype=np.int64)
        self._command_eff = np.zeros(5)
        kx = [*truth.position_stiffness_n_per_m, p.axial_position_stiffness_n_per_m]
        ki = [*truth.current_stiffness_n_per_a, p.axial_current_stiffness_n_per_a]
        # the nonlinear force of each channel is matched to the plant's true k_x, k_i there (imperfections)
        gaps = [imp.radial_force.air_gap_m if imp.radial_force else 0.0] * 4
        gaps.append(imp.axial_force.air_gap_m if imp.axial_force else 0.0)
        matched = [BearingForce.matched(g, x, i) if g > 0.0 else None for g, x, i in zip(gaps, kx, ki)]
        self._channel = np.array([kx, ki] + [[getattr(m, attr) if m else 0.0 for m in matched]
                                            for attr in ('air_gap_m', 'bias_current_a', 'force_constant')])
        forces = imp.forces
        self._tones = np.array([[f, a, ph, ch] for f, a, ph, ch in zip(forces.frequencies_hz, forces.amplitudes_n,
                                                                       forces.phases_rad, forces.channels)]
                               ).reshape(-1, 4)
        self._broadband = np.zeros(5)
        self._motion = np.zeros(3)
        self._inputs = np.array([model.force_input, model.modal_input] if model.extended else [-1, -1],
                                dtype=np.int64)
        self._correction_shapes = np.ascontiguousarray(model.correction_shapes())
        self._force_current = np.asarray(model.force_current, dtype=np.int64)
        self._imperfect_advance = bool(model.extended or amp is not None and (amp.voltage_limited or amp.delayed))
        self._speed_wander = imp.speed if imp.speed.active else None
        # [Δθ at t_k from ripple and jitter [rad], ε_j over the current step, Ω_s·ε at t_mid] (kernels.drive_motion)
        self._wander = np.zeros(3)
        wander = self._speed_wander
        self._wander_params = (np.array([1.0, wander.ripple_fraction, wander.ripple_hz, wander.ripple_phase_rad,
                                         wander.steady_error_fraction])
                               if wander is not None else np.zeros(5))
        self._jittered = bool(wander is not None and wander.jitter_fraction_rms > 0.0)
        self._jitter_decay = self._jitter_drive = 0.0
        self._jitter_block = np.zeros(0)
        self._jitter_pos = 0
        self._broadband_block = np.zeros((0, 5))
        self._broadband_pos = 0
        sensor = imp.current_sensor
        self._current_noisy = bool(sensor is not None and sensor.noisy)
        self._current_pole = float(sensor.pole) if sensor is not None else 0.0
        self._current_shaped = bool(self._current_noisy or self._current_pole != 0.0)
        self._current_state = np.zeros(5)
        self._current_noise_rms = (np.ascontiguousarray(sensor.noise_rms_a, dtype=float) if sensor is not None
                                   else np.zeros(5))
        self._noisy = bool(imp.noise.has_pink or np.any(imp.noise.white_rms_m) or self._current_noisy)
        if self._speed_wander is not None and self._speed_wander.jitter_fraction_rms > 0.0:
            w = self._speed_wander
            self._jitter_decay = math.exp(-self.period_s / w.jitter_correlation_s)
            self._jitter_drive = w.jitter_fraction_rms * math.sqrt(1.0 - self._jitter_decay ** 2)
            self._wander[kernels.WANDER_JITTER] = w.jitter_fraction_rms * float(self._jitter_rng.standard_normal())

    def _rebuild_unbalance(self) -> None:
        z_of = {'A': self.model.z_correction[0], 'B': self.model.z_correction[1]}
        force = sum((m.phasor_kgm() for m in self.disturbances.masses), 0j)
        moment = sum((z_of[m.plane] * m.phasor_kgm() for m in self.disturbances.masses), 0j)
        self._unbalance_force = np.array([force.real, force.imag])
        self._unbalance_moment = np.array([moment.real, moment.imag])
        per_plane = [sum((m.phasor_kgm() for m in self.disturbances.masses if m.plane == plane), 0j)
                     for plane in ('A', 'B')]
        self._unbalance_planes = np.array([[u.real, u.imag] for u in per_plane])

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
        self._runout_amp = np.abs(coeff)
        self._runout_phase = np.angle(coeff)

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

    def refill_noise(self) -> None:
        """The next block of sensor noise rows (when the current one is used up): displacement (5) and, with a noisy
        current sensor, current (5 more, from its own stream)."""
        block = self._noise_source.block(self.NOISE_BLOCK)
        if self._current_noisy:
            current = self._current_rng.standard_normal((self.NOISE_BLOCK, 5)) * self._current_noise_rms
            block = np.hstack([block, current])
        self._noise = block
        self._noise_pos = 0

    def refill_broadband(self) -> None:
        """The next block of broadband bearing-plane forces (when the current one is used up)."""
        self._broadband_block = np.zeros((self.NOISE_BLOCK, 5))
        self._broadband_block[:, :4] = self.imperfections.forces.broadband_rms_n * self._force_rng.standard_normal(
            (self.NOISE_BLOCK, 4))
        self._broadband_pos = 0

    def _next_noise(self) -> np.ndarray:
        if not self._noisy:
            return self._zero_noise
        if self._noise_pos >= self._noise.shape[0]:
            self.refill_noise()
        row = self._noise[self._noise_pos]
        self._noise_pos += 1
        return row

    def measure(self) -> Measurement:
        """The ADC readings and encoder at the current step t_k (does not advance time)."""
        t = self.step_index * self.period_s
        angle, omega, _ = self._speed(t, 0.0)
        displacement, true, currents, true_currents = np.empty((4, 5))
        clipped = measure_kernel(self.state, self.model.sensor_output, self._runout_amp, self._runout_phase,
                                 self._runout_orders, angle, self._next_noise(), self._displacement_scale,
                                 self._current_scale, self._adc_min, self._adc_max, displacement, true, currents,
                                 true_currents, self._sensor_shaped, self._sensor, *self._filt, self._filt_state,
                                 self._filt_scratch, self._current_shaped, self._current_noisy, self._current_pole,
                                 self._current_state, self._rippled, self._ripple)
        if clipped != self._adc_clipped:
            self._record_adc_transitions(clipped, displacement, currents)
        sensor = self.angle_sensor
        out = sensor.read(self.step_index, angle, omega)
        return Measurement(self.step_index, t, displacement, true, currents, float(out[0]), int(out[1]),
                           float(out[2]), true_currents, clipped, sensor.kind, int(out[OUT_PULSES]),
                           int(out[OUT_LAST_PULSE]), omega / TWO_PI)

    def _record_adc_transitions(self, clipped: int, displacement: np.ndarray, currents: np.ndarray) -> None:
        changed = clipped ^ self._adc_clipped
        for bit in range(10):
            if changed & (1 << bit):
                on = bool(clipped & (1 << bit))
                name = CHANNELS[bit % 5]
                what, value, unit = (('displacement', displacement[bit], 'm') if bit < 5
                                     else ('current', currents[bit - 5], 'A'))
                text = (f'{what} ADC of {name} at the end of its range ({value:+.4g} {unit}): the reading is '
                        'clipped' if on else f'{what} ADC of {name} back inside its range')
                self.events.append(PlantEvent('adc_clip' if on else 'adc_clip_end', self.step_index,
                                              f'{what}:{name}', float(value), text))
        self._adc_clipped = clipped

    def _speed(self, t: float, into_step_s: float) -> tuple[float, float, float]:
        """(angle, Ω, Ω̇) of the drive at t: the schedule, with ripple and jitter (amb_plant.imperfections).

        ``into_step_s`` is t − t_k; the wander's angle Δθ is integrated per step by the midpoint rule.
        """
        motion = self._drive
        kernels.drive_motion(*self.schedule_arrays(), t, into_step_s, self._wander_params, self._wander, motion)
        return motion[0], motion[1], motion[2]

    def schedule_arrays(self):
        """(times, angles, Ω, Ω̇, segment cache) of the speed schedule, for kernels.drive_motion."""
        schedule = self.disturbances.speed
        if schedule is not self._schedule:
            self._schedule = schedule
            self._schedule_arrays = (np.ascontiguousarray(schedule.times_s, dtype=float),
                                     np.ascontiguousarray(schedule.angles, dtype=float),
                                     np.ascontiguousarray(schedule.omega, dtype=float),
                                     np.ascontiguousarray(schedule.slopes, dtype=float), np.zeros(1, dtype=np.int64))
        return self._schedule_arrays

    def refill_jitter(self) -> None:
        """The next block of the jitter's standard normal draws (when the current one is used up)."""
        self._jitter_block = self._jitter_rng.standard_normal(self.NOISE_BLOCK)
        self._jitter_pos = 0

    def _advance_wander(self) -> None:
        """Δθ(t_{k+1}) = Δθ(t_k) + T·Ω_s(t_mid)·ε(t_mid); the jitter's next step (Ornstein-Uhlenbeck)."""
        draw = 0.0
        if self._jittered:
            if self._jitter_pos >= self._jitter_block.size:
                self.refill_jitter()
            draw = self._jitter_block[self._jitter_pos]
            self._jitter_pos += 1
        kernels.wander_advance(self._wander, self.period_s, self._jitter_decay, self._jitter_drive, draw,
                               self._jittered)

    def _discretisations(self, omega: float, ramping: bool):
        """(Ad0, Bd0, Ad1, Bd1, blend): exact at a constant speed, grid-interpolated during a ramp."""
        if not ramping:
            if omega != self._constant_omega:
                self._constant_omega = omega
                ad, bd = _transposed(self.model.discretise(omega))
                self._constant = (ad, bd, ad, bd, 0.0)
            return self._constant
        grid = omega / (TWO_PI * self.RAMP_GRID_HZ)
        low = math.floor(grid)
        if low != self._ramp_low:
            self._ramp_low = low
            self._ramp_pair = (self._grid_discretisation(low, False) + self._grid_discretisation(low + 1, False))
        return self._ramp_pair + (grid - low,)

    def _grid_discretisation(self, cell: int, substep: bool) -> tuple[np.ndarray, np.ndarray]:
        """(Ad, Bd) at grid speed ``cell``·RAMP_GRID_HZ over T (or T/n_sub), kept for the cells last used: a speed
        that wanders across a grid line (ripple) would otherwise recompute the same two matrices each time."""
        key = (cell, substep)
        found = self._discretised.get(key)
        if found is None:
            omega = cell * TWO_PI * self.RAMP_GRID_HZ
            found = self._substep(omega) if substep else _transposed(self.model.discretise(omega))
            if len(self._discretised) >= 32:
                self._discretised.pop(next(iter(self._discretised)))
            self._discretised[key] = found
        return found

    def _substep(self, omega: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact ZOH discretisation over one contact sub-step T/n at one speed (transposed, as the kernels take it)."""
        return _transposed(self.model.discretise_over(omega, self.period_s / self.contact_substeps))

    def _substep_discretisations(self, omega: float, ramping: bool):
        """The sub-step counterpart of :meth:`_discretisations` (same speed grid, same blend)."""
        if not ramping:
            if omega != self._sub_constant_omega:
                self._sub_constant_omega = omega
                ad, bd = self._substep(omega)
                self._sub_constant = (ad, bd, ad, bd, 0.0)
            return self._sub_constant
        grid = omega / (TWO_PI * self.RAMP_GRID_HZ)
        low = math.floor(grid)
        if low != self._sub_ramp_low:
            self._sub_ramp_low = low
            self._sub_ramp_pair = (self._grid_discretisation(low, True) + self._grid_discretisation(low + 1, True))
        return self._sub_ramp_pair + (grid - low,)

    def advance(self, command_a) -> None:
        """Apply the coil-current command for step k over [t_k, t_{k+1}) and move to step k+1.

        Raises :class:`PlantDiverged` (after recording a ``diverged`` event) when the guard trips.
        """
        if self.failure is not None:
            raise PlantDiverged(self.failure)
        command = np.asarray(command_a, dtype=float)
        t_mid = (self.step_index + 0.5) * self.period_s
        angle_mid, omega_mid, alpha_mid = self._speed(t_mid, 0.5 * self.period_s)
        ramping = alpha_mid != 0.0
        ad0, bd0, ad1, bd1, blend = self._discretisations(omega_mid, ramping)
        p = self.profile
        applied = command
        command_flags = 0
        if self._imperfect_advance:
            motion = self._motion
            motion[0], motion[1], motion[2] = angle_mid, omega_mid, alpha_mid
            command_flags = imperfection_kernel(
                self.state, command, self._amp, self._delay, self._fifo, self._fifo_pos, self._bearing_velocity,
                self._ripple, self._channel, self._tones, t_mid, self._broadband_forces(), self.model.bearing_output,
                self._force_current, self._unbalance_planes, self._correction_shapes, motion, self._inputs,
                self._command_eff, self._work)
            applied = self._command_eff
        flags = advance_kernel(self.state, ad0, bd0, ad1, bd1, blend, applied, p.current_limit_a,
                               self._gravity_q, self._unbalance_force, self._unbalance_moment,
                               angle_mid, omega_mid, alpha_mid, self._z_backup, p.backup_clearance_m,
                               p.axial_backup_clearance_m, self.period_s, self._work, self._free)
        flags |= command_flags
        if flags & kernels.CONTACT_PENDING:
            flags &= ~kernels.CONTACT_PENDING
            sub = self._substep_discretisations(omega_mid, ramping)
            flags |= contact_kernel(self.state, *sub, self.contact_substeps, self._work, self._z_backup,
                                    p.backup_clearance_m, p.axial_backup_clearance_m, self.period_s,
                                    p.backup_hertz_constant_n_per_m1_5, self.contact_damping,
                                    p.contact_friction, self._depth)
            np.maximum(self.max_penetration_m, self._depth, out=self.max_penetration_m)
        guard = guard_kernel(self.state, self._z_backup, p.air_gap_m, p.axial_air_gap_m)
        if self._speed_wander is not None:
            self._advance_wander()
        if flags != self._flags:
            self._record_transitions(flags, command)
        self.step_index += 1
        if guard != kernels.GUARD_OK:
            self._diverge(guard)

    def _diverge(self, guard: int) -> None:
        s = self.state
        radial = max(math.hypot(s[0] + s[3] * z, s[1] - s[2] * z) for z in self._z_backup)
        p = self.profile
        self.failure = PlantEvent(
            'diverged', self.step_index, '', float(radial if guard != kernels.GUARD_AXIAL else abs(s[AXIAL_Z])),
            f'{GUARD_REASONS[guard]} (radial {radial:.4g} m, air gap {p.air_gap_m:g} m; axial '
            f'{abs(s[AXIAL_Z]):.4g} m, air gap {p.axial_air_gap_m:g} m) at t = {self.time_s:.6f} s')
        self.events.append(self.failure)
        raise PlantDiverged(self.failure)

    def _broadband_forces(self) -> np.ndarray:
        """This step's random forces at the radial bearing planes (white, held over the step)."""
        rms = self.imperfections.forces.broadband_rms_n
        if rms == 0.0:
            return self._broadband
        if self._broadband_pos >= self._broadband_block.shape[0]:
            self.refill_broadband()
        row = self._broadband_block[self._broadband_pos]
        self._broadband_pos += 1
        return row

    def _record_transitions(self, flags: int, command: np.ndarray) -> None:
        changed = flags ^ self._flags
        for bit, plane in enumerate(('A', 'B', 'z')):
            if changed & (1 << bit):
                self._contact_transition(plane, bool(flags & (1 << bit)), float(max(self._depth[bit], 0.0)))
        limit = self.profile.current_limit_a
        for ch, name in enumerate(CHANNELS):
            bit = 1 << (kernels.SATURATION_SHIFT + ch)
            if changed & bit:
                on = bool(flags & bit)
                self.events.append(PlantEvent('saturation' if on else 'saturation_end', self.step_index, name,
                                              float(command[ch]),
                                              f'current command {command[ch]:+.3f} A on {name} '
                                              f'{"at the limit" if on else "back within"} ±{limit} A'))
        self._flags = flags

    def _contact_depths(self) -> dict[str, float]:
        s = self.state
        clearance = self.profile.backup_clearance_m
        depths = {plane: max(math.hypot(s[0] + s[3] * z, s[1] - s[2] * z) - clearance, 0.0)
                  for plane, z in zip(('A', 'B'), self._z_backup)}
        depths['z'] = max(abs(s[AXIAL_Z]) - self.profile.axial_backup_clearance_m, 0.0)
        return depths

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

    def trip(self, reason: str) -> None:
        """The drive switches off (plant_node's real-time watchdog, amb_plant.command_watchdog): the coil currents
        are zero from this step on and the caller commands zero from here on; a ``trip`` event.  Zero in this
        model's sense: the control currents of the linearised bearing (rotor_model), the state a rotor resting on
        the backup bearings starts in, where the negative stiffness k_x pulls it onto the bearing with gravity
        (a drive that also drops a bias current, taking k_x with it, is not modelled).  ASSUMED: the currents
        reach zero within a step (a disabled switching amplifier returns the coils' energy through its
        free-wheel path, far faster than a control period), so the current states are set to zero at once; the
        eddy-current lag's force currents (if modelled) decay by their own dynamics."""
        self.state[list(CURRENT_INDICES)] = 0.0
        self.events.append(PlantEvent('trip', self.step_index, '', 0.0, f'tripped: {reason}; coil currents zero, '
                                                                         'the rotor falls onto the backup bearings'))

    def command_speed(self, target_hz: float, rate_hz_s: float) -> None:
        """From the current step on, ramp the rotor speed to ``target_hz`` at ``rate_hz_s`` (motor command)."""
        if target_hz >= 0.5 * self.profile.control_rate_hz:
            raise ProfileError('speed.command_hz', f'{target_hz} Hz is above the Nyquist rate of the control loop')
        self.disturbances.speed = self.disturbances.speed.ramp_from(self.time_s, target_hz, rate_hz_s)
        self._constant_omega = None
        self._ramp_low = None

    # ------------------------------------------------------- the compiled whole loop (amb_balancing.compiled_loop)
    def loop_pack(self):
        """The arrays and constants of one step, as amb_balancing.compiled_loop's kernel takes them.

        The kernel steps ``measure``/``advance`` with exactly their kernels (measure_kernel, drive_motion,
        imperfection_kernel, advance_kernel, contact_kernel, guard_kernel, wander_advance) on these arrays, in
        place; the counters come back through :meth:`loop_commit`.  Returns (measure, drive, advance, blocks,
        counters, angle sensor: amb_plant.angle_sensor.sensor_kernel's arguments).
        """
        p = self.profile
        measure = (self.state, self.model.sensor_output, self._runout_amp, self._runout_phase, self._runout_orders,
                   float(self._displacement_scale), float(self._current_scale), int(self._adc_min),
                   int(self._adc_max), self._sensor_shaped, self._sensor, self._filt[0], self._filt[1],
                   self._filt_state, self._filt_scratch, self._noisy, self._current_shaped, self._current_noisy,
                   self._current_pole, self._current_state, self._rippled, self._ripple)
        drive = self.schedule_arrays() + (self._wander_params, self._wander, self._speed_wander is not None,
                                          self._jittered, float(self._jitter_decay), float(self._jitter_drive))
        advance = (self._imperfect_advance, self._amp, self._delay, self._fifo, self._fifo_pos,
                   self._bearing_velocity, self._ripple, self._channel, self._tones,
                   self.imperfections.forces.broadband_rms_n != 0.0, self.model.bearing_output, self._force_current,
                   self._unbalance_planes, self._correction_shapes, self._motion, self._inputs,
                   self._command_eff, self._work, float(p.current_limit_a), self._gravity_q, self._unbalance_force,
                   self._unbalance_moment, self._z_backup, float(p.backup_clearance_m),
                   float(p.axial_backup_clearance_m), float(self.period_s), self._free, int(self.contact_substeps),
                   float(p.backup_hertz_constant_n_per_m1_5), float(self.contact_damping),
                   float(p.contact_friction),
                   self._depth, self.max_penetration_m, float(p.air_gap_m), float(p.axial_air_gap_m),
                   float(TWO_PI * self.RAMP_GRID_HZ))
        sensor = self.angle_sensor
        if sensor.needs_refill:
            sensor.refill()
        blocks = (self._noise, self._jitter_block, self._broadband_block, sensor.block)
        counters = np.array([self.step_index, self._noise_pos, self._jitter_pos, self._broadband_pos, self._flags,
                             self._adc_clipped, sensor.pos], dtype=np.int64)
        angle = (sensor.kind, sensor.fp, sensor.st, sensor.ring, sensor.pending, sensor.out, sensor.jittered)
        return measure, drive, advance, blocks, counters, angle

    def loop_discretisations(self):
        """The constant-speed discretisations loaded now (transposed), for the kernel: (Ω, Adᵀ, Bdᵀ, sub-step Ω,
        Adᵀ, Bdᵀ), Ω NaN when none is loaded."""
        n, m = self.model.n_states, self.model.n_inputs
        none = np.zeros((n, n)), np.zeros((m, n))
        constant = ((float(self._constant_omega),) + self._constant[:2] if self._constant_omega is not None
                    else (math.nan,) + none)
        sub = ((float(self._sub_constant_omega),) + self._sub_constant[:2] if self._sub_constant_omega is not None
               else (math.nan,) + none)
        return constant + sub

    def loop_grid(self, first_cell: int, count: int):
        """(first cell, Adᵀ, Bdᵀ, sub-step Adᵀ, Bdᵀ) stacked over the ramp grid cells first_cell … + count − 1
        (RAMP_GRID_HZ apart): the kernel interpolates between neighbours without coming back for each cell."""
        cells = range(first_cell, first_cell + count)
        full = [self._grid_discretisation(c, False) for c in cells]
        sub = [self._grid_discretisation(c, True) for c in cells]
        return (int(first_cell), np.stack([d[0] for d in full]), np.stack([d[1] for d in full]),
                np.stack([d[0] for d in sub]), np.stack([d[1] for d in sub]))

    def loop_no_grid(self):
        """:meth:`loop_grid` with no cell loaded."""
        n, m = self.model.n_states, self.model.n_inputs
        return (NO_CELL, np.zeros((1, n, n)), np.zeros((1, m, n)), np.zeros((1, n, n)), np.zeros((1, m, n)))

    def grid_cell(self, omega: float) -> int:
        """The ramp grid cell of drive speed ``omega`` [rad/s] (as _discretisations)."""
        return math.floor(omega / (TWO_PI * self.RAMP_GRID_HZ))

    def prepare_discretisations(self, omega: float, ramping: bool) -> None:
        """Load the full- and sub-step discretisations a step at drive speed ``omega`` uses (as advance does)."""
        self._discretisations(omega, ramping)
        self._substep_discretisations(omega, ramping)

    def loop_refill(self, which: int) -> None:
        """Refill the noise (0), jitter (1), broadband-force (2) or angle-sensor jitter (3) block the kernel has used
        up."""
        (self.refill_noise, self.refill_jitter, self.refill_broadband, self.angle_sensor.refill)[which]()

    def loop_commit(self, counters) -> None:
        """Take back the step index and block positions the kernel advanced."""
        self.step_index = int(counters[0])
        self._noise_pos = int(counters[1])
        self._jitter_pos = int(counters[2])
        self._broadband_pos = int(counters[3])
        self.angle_sensor.pos = int(counters[6])

    def loop_events(self, step: int, flags: int, clipped: int, displacement, currents, command) -> None:
        """Record the events of kernel step ``step`` (ADC, then contact and saturation transitions)."""
        self.step_index = step
        if clipped != self._adc_clipped:
            self._record_adc_transitions(clipped, displacement, currents)
        if flags != self._flags:
            self._record_transitions(flags, command)
        self.step_index = step + 1

    def loop_diverge(self, guard: int) -> None:
        """The guard of the kernel's last step tripped: the ``diverged`` event and PlantDiverged."""
        self._diverge(guard)

    @staticmethod
    def warm_up(profile: RigProfile, plant_parameters=None) -> None:
        """Compile (or load from numba's cache) the step kernels before lock-step timing matters."""
        scratch = PlantSimulator(profile, Disturbances(masses=[UnbalanceMass('A', 1e-6, 0.0, 0.01)],
                                                       runout=[RunoutHarmonic('A', 1, 1e-7, 0.0)]),
                                 initial_state='centred', plant_parameters=plant_parameters)
        scratch.measure()
        scratch.advance(np.zeros(5))
        PlantSimulator(profile).advance(np.zeros(5))     # the contact kernel

    def take_events(self) -> list[PlantEvent]:
        events, self.events = self.events, []
        return events


__all__ = ['Disturbances', 'Measurement', 'PlantEvent', 'PlantSimulator', 'RunoutHarmonic',
           'SpeedSchedule', 'UnbalanceMass', 'unbalance_to_eccentricity']
