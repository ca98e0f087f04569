"""Self-calibration of the trial-weight-free identification on the rig itself (issue #13 item 1). ROS-free.

The zero-current identification (:mod:`amb_balancing.balancing`) turns the measured synchronous sensor
phasors into unbalance through a model: Ω²·T_c·U = A(Ω)·T_s⁻¹·s − k_i·T_b·i.  Whatever that model gets
wrong goes straight into Û.  Two calibrations measure what it depends on before identifying.

What can be identified at all (forward phasors, per bearing plane; g the sensor gain, measured = g·true)
-----------------------------------------------------------------------------------------------------
* Dynamic data (a current and the displacement it causes) only ever gives the products g·k_i and the
  ratios k_x/k_i: force is known only through k_i, displacement only through g.
* The one absolutely known force on the rig is the rotor's weight.  Seed 001's mean-current method
  (:mod:`amb_balancing.stiffness_id`) uses it: at a static offset x_j (a controller setpoint) a loaded
  channel obeys 0 = (k_x/g)·x_j + k_i·i_j + W_b·cos θ (W_b the weight the bearing carries, eq 6/10, f_0 = 0
  declared), which gives k_i and the *sensor-referred* k_x/g; an unloaded channel gives the ratio
  (k_x/g)/k_i (eq 7) and with the loaded channel's k_x/g its k_i.  g itself stays invisible: a static test
  measures positions only through the sensor.
* Sensor gains per channel: the PID holds the *measured* offset o on every channel, so the rotor sits at
  o/g_c at each sensor, and a bearing's displacement is the rigid rotor's between the sensor planes,
  x_b = T_b·T_s⁻¹·(o/g) per axis (with g_A ≠ g_B the rotor tilts: bearings and sensors are 40 mm apart on
  the thesis rigs).  The fit uses these bearing displacements; with gains known only relatively its k_x is
  in the units of the gains given (k_x/g_y for gains relative to the plane's y sensor).
* The x/y gain ratio of a plane, ρ = g_y/g_x, is what a static test cannot give and eq 7 needs: an
  unloaded channel's line gives (k_x/g_c)/k_i,c, the loaded one k_x/g_loaded, so its k_i is
  (k_x/g_loaded)·(g_loaded/g_c)/ratio.  The zero-current capture measures it: with no 1× bearing current
  the rotor's synchronous orbit is a forward circle (the rotor and K_x = diag(k_xA, k_xB, k_xA, k_xB) are
  isotropic, the unbalance force rotates, and the 1× sensor runout is a centre offset of the track, a
  forward circle too), so the measured y phasor is −j·ρ times the x one: ρ_P = |Y_P / X_P|
  (:func:`orbit_gain_ratio`).  Without it a 4 % x/y gain difference puts 4 % into the x channel's k_i and
  half of that into the bearing's k_i, which the identification scales U by.
* The static means are taken with the rotor turning slowly (the slow-roll speed), over whole revolutions
  (:func:`calibrate_stiffness`): at rest the sensor runout of the stop angle would be an unmodelled offset.
* ``stiffness`` calibration: the identification with a profile carrying these k_i and k_x/g.  The
  zero-current formula then reads U ∝ (m·Ω²·g + 2·k_x)·q: a sensor-gain error g − 1 passes almost fully
  (m·Ω²/(m·Ω² + 2k_x) ≈ 0.95 of it at 250 Hz on the thesis compressor) into Û.
* ``response`` calibration: in addition, the zero-current response itself is measured at the balancing
  speed.  Under zero-current control a synchronous signal d is injected at the sensor summing point
  *behind* the zero-current plug-in (the S0 excitation, :class:`amb_controller.excitation.SineExcitation`;
  the plug-in keeps the rotor's own 1× out of the PID, so the PID turns d into a 1× coil current and the
  loop stays open at 1×).  A forward circular d at plane A, then at plane B, gives the measured 2×2 map
  M = ΔS·ΔI⁻¹ from coil-current forward phasors to sensor forward phasors (differences against the
  capture without injection: the unbalance cancels).  It includes the sensor gain, k_x and the geometry.
  The identification (module docstring of balancing: 0 = A·T_s⁻¹·g⁻¹·ΔS − k_i·E·T_b·ΔI) then uses
      Ω²·T_c·U = T_b·K_i·E·(M⁻¹·s − i),      K_i = diag(k_iA, k_iB) from the stiffness calibration,
  in which g cancels.  E(Ω) relates the force to the *sampled* current: the eddy-current lag and the
  amplifier's inter-sample response; the current is the only handle on the force, so no measurement on the
  rig separates E from the sensor's own phase, and the profile's declared values give it (:func:`force_lag`).
  The sensor gain per plane is reported as the least-squares ĝ of M ≈ diag(ĝ)·E·M_model(k_i, k_x/g) and
  used where a parametric loop model is still needed (the PID slow-roll rows of the runout compensation
  and the ZORC gain).  ĝ is the plane's forward gain (g_x + g_y)/2, so with ρ: g_y = 2ĝρ/(1 + ρ), g_x = g_y/ρ;
  the static means are then refitted with these absolute gains (true k_x, exact bearing displacements) and
  ĝ fitted again on that model (:data:`GAIN_PASSES` passes; the dependence is weak, two suffice).

The measured calibration (``measured``: procedure.balance_without_trial_weights)
-----------------------------------------------------------------------------
What ``response`` still took from models, found by experiment on thesis_rig (250 Hz, Table 4.2 masses, 0.5 µm 1×
runout, no noise, one draw): ``response`` with the slow roll 7.1 % (worst plane), without runout 0.4 %.  Two
pieces carried the 7 %: (1) the measured rows were matched to a capture's *measured* mean speed to 1e-6, and
thesis_rig's drive wanders (249.98 Hz for 250), so with a runout fit they were silently dropped and the
stiffness-calibrated model used (3.2 % once matched within 1 %: balancing.measured_speed); (2) the slow roll's
PID rows, the rigid loop model at 30 Hz, just below the calibrated loop's S0 peaks at 33–49 Hz.  ``measured``
replaces every one of those pieces by a measurement:

* the slow roll: the PID capture and two forward-circle injections under the PID at the slow-roll speed give
  the plant's current-to-sensor map there (:func:`measure_current_response`: ΔS = M·ΔI under any controller),
  and its row is the general one (balancing.identify_with_runout): no S0, no loop model, the sensor filter,
  delay, eddy lag, bending mode and angle sensor are in S, I and M by construction;
* forces per channel: F_P = (k_i,x·I_x + j·k_i,y·I_y)/2 (balancing.bearing_forces) rather than a mean k_i on the
  forward current, which under the PID (loop gains differing per channel, non-circular currents) is not the
  force;
* k_i of the unloaded axis without the sensor gain: per axis the injections' map H_axis = ΔS_axis·ΔI_axis⁻¹
  (x scaled by the orbit's ρ) is g_y·H·K_axis with one rotor map H (the rotor is axisymmetric and, the
  currents being nearly forward circles, both axes see the same forward dynamics), so
  H_y⁻¹·H_x = K_y⁻¹·K_x: k_i,x = k_i,y·ratio, k_i,y the weight's (:func:`measured_channel_stiffness`).  The
  static fit's x channels went through k_x and the model-fitted ĝ (±11 % on the campaign's draws);
* the bending mode between the correction planes and the bearings: the injections measure the map from
  bearing forces, the unbalance acts at the correction planes; the declared modes give the difference
  (balancing.modal_correction, −2.2 % on thesis_rig at 250 Hz).
What stays declared: the force lag E(Ω) (:func:`force_lag`, no measurement separates it), the geometry T_b,
T_c, the modes' shapes for that last correction.  Measured on the same draw, no noise: 0.4–1.4 % on the
campaign's first draws (its p50/p95 in the README).  The slow-roll speed must be clear of the calibrated
loop's modes and S0 peaks (balancing.check_clear_of_loop; ``None``: chosen, procedure.auto_slow_roll_hz).
Injections are checked before the run (:func:`check_injection`: amplifier current and voltage, ≤ 20 % of
the clearance).

The calibrated loop (:func:`loop_model`): the PID slow-roll rows need the PID loop at the slow-roll
speed, where the runout map −S0 and the unbalance map depend on each channel's loop gain g_c·k_i,c and on
each bearing's k_x.  The loop model (amb_controller.loop_model.LoopModel) therefore carries k_i per
channel, k_x per bearing and the gain per channel of the last stiffness fit (relative gains for
``stiffness``, absolute ones for ``response``), never their means: the means left 3–6 % in the
identification when the bearings differ by ±10 % (issue #13's campaign, notes/calib.md).

ZORC gain rule (both calibrations)
----------------------------------
The exact repetitive-control bound ε_max (every closed-loop eigenvalue inside the unit circle,
:func:`amb_controller.suppression_analysis.exact_gain_bound` on :class:`amb_controller.loop_model.LoopModel`)
is evaluated on the calibrated loop (:func:`loop_model`: k_i, k_x and the channel gains of the last fit), and
    ε = min(ε_nominal, ε_max / GAIN_MARGIN),        GAIN_MARGIN = 2 (6 dB gain margin),
ε_nominal the profile's ``suppression.zorc.gain`` default.  With ε_max ≤ 0 (no stable gain) the run is
refused.

Residuals: each fit reports its own — the rms of the mean-current equations per channel [N] (stiffness),
the relative misfit ‖M − diag(ĝ)·M_model‖/‖M‖ (response; the non-parametric M itself has none: two
injections, four complex unknowns).
SI units throughout; channels xa, xb, ya, yb; planes/bearings A, B.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from amb_balancing import balancing as bal
from amb_balancing import stiffness_id as sid

GAIN_MARGIN = 2.0
OFFSET_FRACTION = 0.2            # static offsets: ± this fraction of the backup clearance
INJECTION_CURRENT_FRACTION = 0.1     # injected 1× current: this fraction of the current limit (sensitivity's rule)
INJECTION_CLEARANCE_FRACTION = 0.05  # and a 1× displacement ≤ this fraction of the clearance (nominal model)
CHANNEL_AXIS = (0, 0, 1, 1)      # xa, xb, ya, yb -> gravity_direction component x / y
CHANNEL_BEARING = (0, 1, 0, 1)
GAIN_PASSES = 2                  # response: ĝ -> absolute gains -> refit the static means -> ĝ again


# ----------------------------------------------------------------------------------------- stiffness
@dataclass
class StiffnessCalibration:
    """k_i per channel and sensor-referred k_x per bearing from mean currents at static offsets (seed 001)."""

    current_stiffness_n_per_a: np.ndarray        # xa, xb, ya, yb [N/A]
    position_stiffness_n_per_m: np.ndarray       # bearing A, B: k_x in the units of ``sensor_gain`` [N/m]
    residual_rms_n: np.ndarray                   # per loaded channel: rms of the fitted force balance [N]
    residual_rms_a: np.ndarray                   # per unloaded channel: rms of the eq 7 line fit [A]
    offsets_m: list
    mean_displacement_m: np.ndarray              # points × 4
    mean_current_a: np.ndarray                   # points × 4
    sensor_gain: np.ndarray = field(default_factory=lambda: np.ones(4))   # the gains the fit assumed, xa..yb

    @property
    def orbit_gain_ratio(self) -> np.ndarray:
        """ρ = g_y/g_x per plane of the gains the fit assumed."""
        return self.sensor_gain[2:] / self.sensor_gain[:2]

    @property
    def current_stiffness_per_bearing(self) -> np.ndarray:
        """k_i of each bearing for the forward (x + jy) formulation: the mean of its x and y channels."""
        k = self.current_stiffness_n_per_a
        return np.array([0.5 * (k[0] + k[2]), 0.5 * (k[1] + k[3])])

    def as_dict(self) -> dict:
        return {'current_stiffness_n_per_a': dict(zip(('xa', 'xb', 'ya', 'yb'), self.current_stiffness_n_per_a)),
                'position_stiffness_n_per_m': dict(zip('AB', self.position_stiffness_n_per_m)),
                'residual_rms_n': dict(zip(('xa', 'xb', 'ya', 'yb'), self.residual_rms_n)),
                'residual_rms_a': dict(zip(('xa', 'xb', 'ya', 'yb'), self.residual_rms_a)),
                'offsets_um': [o * 1e6 for o in self.offsets_m], 'points': len(self.offsets_m),
                'orbit_gain_ratio': dict(zip('AB', self.orbit_gain_ratio)),
                'sensor_gain': dict(zip(('xa', 'xb', 'ya', 'yb'), self.sensor_gain))}


def static_offsets(profile, fraction: float = OFFSET_FRACTION) -> list[float]:
    """The commanded offsets (all four radial channels together) [m]: −, 0, + ``fraction`` of the clearance."""
    a = fraction * profile.backup_clearance_m
    return [-a, 0.0, a]


def bearing_weights_n(profile) -> np.ndarray:
    """The weight each radial bearing carries [N] (statics of the two supports about the mass centre)."""
    la, lb = profile.bearing_a_m, profile.bearing_b_m
    w = profile.mass_kg * profile.gravity_m_s2
    return np.array([w * lb / (la + lb), w * la / (la + lb)])


def fit_stiffness(profile, offsets_m, mean_displacement_m, mean_current_a,
                  sensor_gain=(1.0, 1.0, 1.0, 1.0)) -> StiffnessCalibration:
    """Seed 001 eq 6/7/10 per channel on the static means (rows = offset points, columns xa, xb, ya, yb).

    Free parameters: per loaded channel k_i and k_x (f_0 = 0 declared: the sensor has no zero offset and the
    bias currents are symmetric); per unloaded channel k_i (its bearing's k_x).  Declared: the sensor gain
    of each channel (``sensor_gain``, absolute or relative, module docstring; the bearing displacements are
    the rigid rotor's through both sensor planes) — 1: equal gains assumed.
    Raises ValueError (naming the reason) when no channel of a bearing carries weight.
    """
    gains = np.asarray(sensor_gain, dtype=float).reshape(4)
    i = np.asarray(mean_current_a, dtype=float)
    measured = np.asarray(mean_displacement_m, dtype=float)
    geom = bal.Geometry.from_profile(profile)
    to_bearing = np.array([[1.0, z] for z in geom.z_bearing]) @ np.linalg.inv(geom.t_sensor)
    x = np.empty_like(measured[:, :4])
    for axis in (slice(0, 2), slice(2, 4)):        # x channels (xa, xb), then y (ya, yb)
        x[:, axis] = (measured[:, axis] / gains[axis]) @ to_bearing.T
    gdir = np.asarray(profile.gravity_direction, dtype=float)
    gnorm = float(np.linalg.norm(gdir)) or 1.0
    weights = bearing_weights_n(profile) if profile.gravity_m_s2 > 0 else np.zeros(2)
    k_i = np.full(4, np.nan)
    k_h = [[], []]
    res_n = np.full(4, np.nan)
    res_a = np.full(4, np.nan)
    cos_t = np.array([gdir[CHANNEL_AXIS[c]] / gnorm for c in range(4)])
    for c in range(4):
        b = CHANNEL_BEARING[c]
        if abs(cos_t[c]) * weights[b] > 1e-3 * max(weights[b], 1e-12):
            meas = sid.Measurements(x[:, c], i[:, c], np.full(len(x), math.acos(cos_t[c])),
                                    weights[b] / sid.G_M_S2)
            est = sid.identify(meas, estimate_offset_force=False)
            k_i[c] = est.current_stiffness_n_per_a
            k_h[b].append(est.displacement_stiffness_n_per_m)
            res_n[c] = est.residual_rms_n
    k_x = np.array([np.mean(k) if k else np.nan for k in k_h])
    if not np.all(np.isfinite(k_x)):
        bad = 'AB'[int(np.flatnonzero(~np.isfinite(k_x))[0])]
        raise ValueError(f'bearing {bad}: no channel carries the rotor weight, so k_i is not identifiable from '
                         'mean currents (seed 001 eq 7 gives only k_x/k_i)')
    for c in range(4):
        if np.isnan(k_i[c]):
            ratio = sid.ratio_from_horizontal(x[:, c], i[:, c])        # k_x/k_i, eq 7
            k_i[c] = k_x[CHANNEL_BEARING[c]] / ratio
            slope, icpt = np.polyfit(x[:, c], i[:, c], 1)
            res_a[c] = float(np.sqrt(np.mean((i[:, c] - (slope * x[:, c] + icpt)) ** 2)))
    if np.any(k_i <= 0):
        raise ValueError(f'identified k_i {k_i} not positive: check the current and gravity signs')
    return StiffnessCalibration(k_i, k_x, res_n, res_a, list(offsets_m), measured, i, gains.copy())


def orbit_gain_ratio(capture: bal.SyncCapture) -> np.ndarray:
    """ρ_P = g_y/g_x of each plane from a zero-current capture's 1× orbit (module docstring):
    |Y_P / X_P|, the measured y phasor being −j·ρ times the x one on the forward circle."""
    if capture.control != 'zero_current':
        raise ValueError(f'the x/y gain ratio needs a zero-current capture, got a {capture.control!r} one')
    c = capture.of(1, 'displacement')
    return np.array([abs(c[2] / c[0]), abs(c[3] / c[1])])


def refit_stiffness(cal: StiffnessCalibration, profile, sensor_gain) -> StiffnessCalibration:
    """The same static means refitted with the channel gains ``sensor_gain`` (:func:`channel_gains`)."""
    return fit_stiffness(profile, cal.offsets_m, cal.mean_displacement_m, cal.mean_current_a, sensor_gain)


def calibrate_stiffness(rig, profile, roll_hz: float, settle_s: float = 0.15,
                        average_s: float = 0.05) -> StiffnessCalibration:
    """Mean currents at the static offsets on the rig, the rotor levitated and turning slowly at ``roll_hz``
    (the procedure's slow-roll speed), each mean over whole revolutions (``rig.static_means``), then
    :func:`fit_stiffness`.

    Why turning: a rotor at rest reads the sensor runout at its stop angle, r(θ_0), as a constant offset on
    every channel, which eq 10 (f_0 = 0) does not model and which moves each mean displacement and, through
    the PID, each mean current: with thesis_compressor's 3 µm 3×/5×/7× runout it put +4.2 % into plane A's k_i
    on the graph (notes/gcal.md).  Over whole revolutions the mean of every synchronous component is zero —
    the runout of any order, the loop's response to it and the unbalance response alike (the loop is
    linear about the offset) — so the means are those of the rotor at rest without runout.  The speed: the
    unbalance force m·r·Ω² rotates and averages out too; what could remain is second order in the 1× motion
    (the force law's curvature, ~(x₁/air gap)²: < 1e-5 at 30 Hz, where 596 mg at 25 mm give 0.5 N against the
    38 N weight), and gyroscopic coupling ∝ Ω acts on the 1× tilt only.  The slow-roll speed is one the
    procedure already runs the rotor at under PID, clear of the rigid-body modes; each mean spans
    rigs.roll_revolutions(roll_hz, ``average_s``) revolutions (2 at 30 Hz for 0.05 s).  ``roll_hz`` 0 holds the
    rotor at rest (the former method, biased by the runout)."""
    offsets = static_offsets(profile)
    means = rig.static_means([np.array([o, o, o, o, 0.0]) for o in offsets], settle_s, average_s, roll_hz)
    x = np.array([d[:4] for d, _ in means])
    i = np.array([c[:4] for _, c in means])
    return fit_stiffness(profile, offsets, x, i)


def stiffness_profile(profile, cal: StiffnessCalibration):
    """The nominal profile carrying the identified k_i, k_x (the mean over channels / bearings: the
    profile and the loop model hold one value each; per-bearing values stay in the calibration)."""
    return profile.replace(current_stiffness_n_per_a=float(np.mean(cal.current_stiffness_n_per_a)),
                           position_stiffness_n_per_m=float(np.mean(cal.position_stiffness_n_per_m)))


# ------------------------------------------------------------------------------------------ response
@dataclass
class ResponseCalibration:
    """The measured zero-current response at the balancing speed (module docstring)."""

    speed_hz: float
    measured: np.ndarray             # M: 2×2 coil-current forward phasors -> sensor forward phasors [m/A]
    model: np.ndarray                # M_model of the stiffness-calibrated profile (sensor gain 1)
    sensor_gain: np.ndarray          # ĝ per plane A, B (least squares, real)
    residual: float                  # ‖M − diag(ĝ)·M_model‖ / ‖M‖
    current_stiffness_per_bearing: np.ndarray   # k_i·E(Ω) per bearing: the force per coil-current phasor
    injected_current_a: float
    captures: list = field(default_factory=list)
    stiffness: StiffnessCalibration | None = None   # the static means refitted with the absolute channel gains
    injections: 'Injections | None' = None

    def as_dict(self) -> dict:
        return {'speed_hz': self.speed_hz, 'sensor_gain': dict(zip('AB', self.sensor_gain)),
                'residual': self.residual, 'injected_current_a': self.injected_current_a,
                'measured_um_per_a': [[bal._polar(v * 1e6) for v in row] for row in self.measured],
                'model_um_per_a': [[bal._polar(v * 1e6) for v in row] for row in self.model]}


def zero_current_current_response(profile, speed_hz: float, k_i_per_bearing=None,
                                  k_x_per_bearing=None) -> np.ndarray:
    """Model 2×2 map coil-current forward phasors [i_A, i_B] -> sensor forward phasors (sensor gain 1):
    0 = A·T_s⁻¹·s − T_b·K_i·i (balancing module docstring with U = 0); k_x per bearing optional."""
    g = bal.Geometry.from_profile(profile)
    k = np.full(2, g.k_i) if k_i_per_bearing is None else np.asarray(k_i_per_bearing, dtype=float)
    a = bal.zero_current_matrix(g, speed_hz, position_stiffness_per_bearing=k_x_per_bearing)
    return g.t_sensor @ np.linalg.solve(a, g.t_bearing @ np.diag(k))


def force_lag(profile, speed_hz: float) -> complex:
    """E(Ω): the force's 1× phasor per 1× phasor of the *sampled* coil current, over k_i.  Two factors:

    * eddy currents, 1/(1 + jΩτ_e), τ_e the time constant the profile declares
      (``imperfections.amplifier.eddy_time_constant_s``, amb_plant.imperfections; none: 1);
    * sampling: the coil current is the first-order amplifier's response to the held command, so its
      fundamental is G_a(jΩ)·ZOH(jΩ)·i_cmd while its samples carry G_a,d(e^{jΩT})·i_cmd (the images of the
      staircase alias onto 1×): the ratio G_a·ZOH/G_a,d (0.59° at 250 Hz on the thesis compressor).

    No measurement on the rig can tell either apart from the sensor's own phase (the current is the only
    handle on the force), so the declared amplifier bandwidth, control rate and eddy constant are used."""
    from amb_plant.imperfections import imperfections_from_parameters

    # the profile's own declaration only, never its truth file: what the rig's maker states, not what it is
    params = {k: v for k, v in profile.extra.items() if k.startswith('imperfections.')}
    declared = imperfections_from_parameters(params, profile) if params else None
    tau = declared.eddy_time_constant_s if declared is not None else 0.0
    w, t = 2.0 * math.pi * speed_hz, profile.control_period_s
    wa = 2.0 * math.pi * profile.amplifier_bandwidth_hz
    s, z, a = 1j * w, np.exp(1j * w * t), math.exp(-wa * t)
    sampling = (wa / (s + wa)) * ((1.0 - np.exp(-s * t)) / (s * t)) / ((1.0 - a) / (z - a))
    # a declared first-order low-pass of the current reading (imperfections.current_sensor.lowpass_corner_hz):
    # the force is k_i times the coil current, the reading H·i, so per reading 1/H
    sensor = getattr(declared, 'current_sensor', None)
    reading = 1.0 if sensor is None or sensor.pole == 0.0 else (1.0 - sensor.pole) / (1.0 - sensor.pole / z)
    return complex(sampling / (1.0 + s * tau) / reading)


ANGLE_REFERENCE_REVOLUTIONS = 200   # angle_reference: revolutions simulated per start phase
ANGLE_REFERENCE_PHASES = 8          # angle_reference: start phases, evenly over one control step


@functools.lru_cache(maxsize=64)
def _angle_reference(sensor, period_s: float, speed_hz: float) -> complex:
    from amb_common.angle_sensing import AngleReader
    from amb_plant.angle_sensor import OUT_ANGLE, OUT_LAST_PULSE, OUT_PULSES, OUT_REVS, OUT_SPEED, PlantAngleSensor

    w = 2.0 * math.pi * speed_hz
    n = int(math.ceil(ANGLE_REFERENCE_REVOLUTIONS / (speed_hz * period_s)))
    warm = int(math.ceil(3.0 / (speed_hz * period_s)))          # the reader's first intervals
    acc, count = 0j, 0
    for k in range(ANGLE_REFERENCE_PHASES):
        theta0 = w * period_s * (k + 0.5) / ANGLE_REFERENCE_PHASES
        plant, reader = PlantAngleSensor(sensor, np.random.default_rng(k)), AngleReader(sensor)
        for step in range(n):
            theta = theta0 + w * period_s * step
            out = plant.read(step, theta, w)
            angle, revs, _ = reader(out[OUT_ANGLE], int(out[OUT_REVS]), out[OUT_SPEED], step, int(out[OUT_PULSES]),
                                    int(out[OUT_LAST_PULSE]))
            if step >= warm and math.isfinite(angle):
                acc += complex(math.cos(theta - angle), math.sin(theta - angle))
                count += 1
    return acc / count if count else 1.0 + 0j


def angle_reference(profile, speed_hz: float) -> complex:
    """c(Ω) = E[e^{j(θ − θ̂)}]: what the declared rotor-angle sensor (``angle_sensor.*``,
    amb_common.angle_sensing) does to every 1× phasor fitted on its reading θ̂ at a steady ``speed_hz``: a
    rotor-fixed X·cos(θ + φ) fits as X̂ = X·c (its 1× against e^{−jθ̂}).  A keyphasor seen on the control clock
    is late by a fraction λ of a step and its interpolation runs on the last interval counted in steps, so c has
    the phase of about Ω·T/2 (3.6° at 250 Hz, 12.5 kHz); the encoder's quantisation gives π/N.  No measurement
    at one speed separates it from the unbalance's own phase (a rotor-fixed reference of known phase would be
    a calibration mass), so it is the declared sensor's, like :func:`force_lag`: the plant's sensor and the
    reader (amb_plant.angle_sensor, amb_common.angle_sensing) run on a rotor at exactly ``speed_hz`` for
    :data:`ANGLE_REFERENCE_REVOLUTIONS` revolutions from :data:`ANGLE_REFERENCE_PHASES` start phases spread
    over one step (the lateness of a real start, or of a drive whose speed drifts, is anywhere in it).
    1 for the ideal sensor."""
    from amb_common.angle_sensing import angle_sensor_of

    sensor = angle_sensor_of(profile)
    if sensor.kind in ('ideal', 'none'):
        return 1.0 + 0j
    return _angle_reference(sensor, float(profile.control_period_s), float(speed_hz))


def in_rotor_frame(capture: bal.SyncCapture, profile) -> bal.SyncCapture:
    """``capture`` with its 1× displacement and current phasors divided by :func:`angle_reference` at its speed:
    the phasors against the true rotor angle (what the unbalance and the runout are fixed to)."""
    import dataclasses
    c = angle_reference(profile, capture.speed_hz)
    if c == 1.0:
        return capture
    j = capture.orders.index(1)
    disp, cur = capture.displacement_phasors.copy(), capture.current_phasors.copy()
    disp[j] /= c
    cur[j] /= c
    return dataclasses.replace(capture, displacement_phasors=disp, current_phasors=cur)


def injection_current_a(profile, speed_hz: float) -> float:
    """The injection's designed 1× coil current [A, peak]: ≤ 10 % of the current limit and a 1× rotor
    displacement ≤ 5 % of the clearance (nominal model), as sensitivity.safe_amplitude."""
    current = INJECTION_CURRENT_FRACTION * profile.current_limit_a
    disp_per_a = float(np.max(np.abs(zero_current_current_response(profile, speed_hz))))
    return min(current, INJECTION_CLEARANCE_FRACTION * profile.backup_clearance_m / disp_per_a)


def pid_injection_response(loop, speed_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Under the PID alone, per unit forward circle d at plane A, then B (columns): the 1× coil-current and
    the 1× measured-displacement channel phasors (4 × 2 each) of ``loop`` (amb_controller.loop_model: d enters
    the error like the runout, e = d − y; the coil current is L0·d, the measured signal T·d = (I − S0)·d)."""
    r = loop.responses([speed_hz])
    d = np.column_stack([bal.channel_phasors(np.eye(2)[p]) for p in (0, 1)])
    return r['L0'][0] @ d, (np.eye(4) - r['S0'][0]) @ d


def injection_amplitude_m(profile, speed_hz: float, control: str = 'zero_current', loop=None,
                          current_a: float | None = None) -> float:
    """Peak d [m] of the injection at ``speed_hz``.  Zero-current control (the loop is open at 1×): the coil
    current is G_c·d, so d = :func:`injection_current_a` (or ``current_a``) over the PID's |G_c| at 1×.  PID
    (``control`` 'pid', e.g. the slow roll of the measured calibration): d gives L0·d and T·d
    (:func:`pid_injection_response` on ``loop``, default the profile's), so d is the largest with
    max|L0·d| ≤ 10 % of the current limit (or = ``current_a``) and max|T·d| ≤ 5 % of the clearance."""
    from amb_controller.loop_model import LoopModel, filter_response
    loop = LoopModel(profile, speed_hz) if loop is None else loop
    if control != 'pid':
        gc = abs(filter_response(*loop.pid, loop.z_of([speed_hz]))[0])
        return (injection_current_a(profile, speed_hz) if current_a is None else current_a) / gc
    cur, disp = pid_injection_response(loop, speed_hz)
    per_m = float(np.max(np.abs(cur)))
    if current_a is not None:
        return current_a / per_m
    return min(INJECTION_CURRENT_FRACTION * profile.current_limit_a / per_m,
               INJECTION_CLEARANCE_FRACTION * profile.backup_clearance_m / float(np.max(np.abs(disp))))


INJECTION_REFUSE_CLEARANCE_FRACTION = 0.2    # check_injection: a 1× displacement above this fraction is refused


def check_injection(profile, speed_hz: float, current_a: float, control: str = 'zero_current',
                    what: str = 'injection') -> dict:
    """Refuse (BalancingRefused, code ``injection``) before the run an injection of peak 1× coil current
    ``current_a`` [A] at ``speed_hz`` that the nominal model says would

    * saturate the amplifier: the weight's static current of the most loaded channel (its bearing's share of
      m·g over k_i) plus ``current_a`` above the current limit, or, where the profile declares the coil
      (``imperfections.amplifier.inductance_h`` and ``supply_voltage_v``), a voltage |R + jΩL|·I + R·i_static
      above the supply (the slew a 1× current needs);
    * move the rotor by more than :data:`INJECTION_REFUSE_CLEARANCE_FRACTION` of the backup clearance: the
      predicted 1× measured displacement (zero-current: the model map M·I; PID: T·d for that current).
    Returns the predicted {'current_a', 'static_current_a', 'displacement_m', 'voltage_v'}."""
    from amb_controller.loop_model import LoopModel
    if not (math.isfinite(current_a) and current_a > 0.0):
        raise bal.BalancingRefused(f'{what}: the injected 1× current must be > 0 A, got {current_a!r}', 'injection')
    static = float(np.max(bearing_weights_n(profile))) / profile.current_stiffness_n_per_a \
        if profile.gravity_m_s2 > 0 else 0.0
    if control == 'pid':
        loop = LoopModel(profile, speed_hz)
        cur, disp = pid_injection_response(loop, speed_hz)
        displacement = current_a * float(np.max(np.abs(disp))) / float(np.max(np.abs(cur)))
    else:
        displacement = current_a * float(np.max(np.abs(zero_current_current_response(profile, speed_hz))))
    limit = profile.current_limit_a
    if static + current_a > limit:
        raise bal.BalancingRefused(
            f'{what} of {current_a:.3g} A at {speed_hz:g} Hz would saturate the amplifier: with the weight\'s '
            f'{static:.3g} A it needs {static + current_a:.3g} A of the {limit:g} A current limit', 'injection')
    extra = profile.extra
    inductance = extra.get('imperfections.amplifier.inductance_h')
    supply = extra.get('imperfections.amplifier.supply_voltage_v')
    voltage = float('nan')
    if inductance and supply:
        resistance = float(getattr(profile, 'coil_resistance_ohm', 0.0) or 0.0)
        voltage = abs(resistance + 2j * math.pi * speed_hz * float(inductance)) * current_a + resistance * static
        if voltage > float(supply):
            raise bal.BalancingRefused(
                f'{what} of {current_a:.3g} A at {speed_hz:g} Hz would saturate the amplifier: it needs '
                f'{voltage:.3g} V of the {float(supply):g} V supply (coil {float(inductance) * 1e3:.3g} mH)',
                'injection')
    bound = INJECTION_REFUSE_CLEARANCE_FRACTION * profile.backup_clearance_m
    if displacement > bound:
        raise bal.BalancingRefused(
            f'{what} of {current_a:.3g} A at {speed_hz:g} Hz would move the rotor by {displacement * 1e6:.3g} µm, '
            f'more than {INJECTION_REFUSE_CLEARANCE_FRACTION:.0%} of the {profile.backup_clearance_m * 1e6:g} µm '
            'clearance', 'injection')
    return {'current_a': current_a, 'static_current_a': static, 'displacement_m': displacement,
            'voltage_v': voltage}


def measure_current_response(rig, speed_hz: float, control: str, base: bal.SyncCapture, amplitude_m: float,
                             length, log: list | None = None, label: str = '') -> tuple:
    """Two injection captures under ``control`` (a forward circle of peak ``amplitude_m`` at plane A, then B)
    against ``base`` (the same control, no injection): the plant's measured current-to-sensor map
    M = ΔS·ΔI⁻¹ (2×2, coil-current forward phasors -> measured sensor forward phasors) -> (M, ΔI, captures).

    M is the plant's own (sensor gain and filter, k_x, eddy lag, bending mode between the bearing forces and
    the sensors), whatever the controller: under zero-current control ΔI = G_c·d, under the PID the loop's
    L0·d, and ΔS = M·ΔI either way.  Capture lengths: :mod:`amb_balancing.capture_rule` on ΔS."""
    from amb_balancing import capture_rule as cr

    def error_of(cap):     # ΔS against its own standard error (the reference's and the currents': capture_rule)
        return cr.relative_stderr(cap, 'displacement', base)

    ds, dc, dsc, caps = [], [], [], []
    for plane in (0, 1):
        cap = cr.capture(rig, length, speed_hz, control,
                         f'{label or control} injection {"AB"[plane]} @ {speed_hz:g} Hz', error_of, log,
                         injection={'plane': plane, 'amplitude_m': amplitude_m})
        caps.append(cap)
        ds.append(cap.displacement_forward - base.displacement_forward)
        dc.append(cap.of(1, 'current')[:4] - base.of(1, 'current')[:4])
        dsc.append(cap.of(1, 'displacement')[:4] - base.of(1, 'displacement')[:4])
    ds, dc, dsc = np.column_stack(ds), np.column_stack(dc), np.column_stack(dsc)
    di = np.vstack([bal.forward_phasors(dc[:, j]) for j in range(2)]).T
    if np.linalg.cond(di) > 1e3:
        raise bal.BalancingRefused(f'the injections at {speed_hz:g} Hz did not move the coil currents '
                                   f'independently (condition {np.linalg.cond(di):.3g})', 'calibration')
    return Injections(speed_hz, control, ds, di, dc, amplitude_m, caps, dsc)


@dataclass
class Injections:
    """Two injections against their base capture (:func:`measure_current_response`)."""

    speed_hz: float
    control: str
    ds: np.ndarray           # 2×2 forward sensor-phasor changes, one column per injection (A, B) [m]
    di: np.ndarray           # 2×2 forward coil-current changes [A]
    di_channels: np.ndarray  # 4×2 coil-current channel-phasor changes (xa, xb, ya, yb) [A]
    amplitude_m: float
    captures: list
    ds_channels: np.ndarray | None = None   # 4×2 measured-displacement channel-phasor changes [m]

    @property
    def current_map(self) -> np.ndarray:
        """M = ΔS·ΔI⁻¹: coil-current forward phasors -> sensor forward phasors [m/A]."""
        return self.ds @ np.linalg.inv(self.di)

    def axis_ratio(self, rho) -> np.ndarray:
        """k_i,x / k_i,y per bearing A, B from the two injections (module docstring, "The measured
        calibration"): per axis the map from that axis' coil currents to that axis' sensors,
        H_x = ρ·ΔX·ΔI_x⁻¹ and H_y = ΔY·ΔI_y⁻¹ (ρ = g_y/g_x per plane brings x to the y sensors' units), is
        g_y·H·K_axis for one and the same rotor map H of both axes, so H_y⁻¹·H_x = K_y⁻¹·K_x, whose diagonal
        is the ratio (its real part; the off-diagonal and imaginary parts measure how far the premise holds,
        :attr:`axis_ratio_misfit`)."""
        q = self._axis_quotient(rho)
        return np.real(np.diag(q))

    def axis_ratio_misfit(self, rho) -> float:
        """‖H_y⁻¹·H_x − diag(ratio)‖ / ‖diag(ratio)‖ of :meth:`axis_ratio`."""
        q = self._axis_quotient(rho)
        return float(np.linalg.norm(q - np.diag(np.real(np.diag(q)))) / np.linalg.norm(np.real(np.diag(q))))

    def _axis_quotient(self, rho) -> np.ndarray:
        rho = np.asarray(rho, dtype=float).reshape(2)
        hx = (rho[:, None] * self.ds_channels[:2]) @ np.linalg.inv(self.di_channels[:2])
        hy = self.ds_channels[2:] @ np.linalg.inv(self.di_channels[2:])
        return np.linalg.solve(hy, hx)


def measured_channel_stiffness(stiffness: StiffnessCalibration, injections: 'Injections') -> np.ndarray:
    """k_i per channel (xa, xb, ya, yb) of the measured calibration: the weight-loaded channels' own k_i from
    the static means (seed 001 eq 6/10: the weight is the one known force, no sensor gain in it), the
    other axis of the same bearing through the injections' axis ratio (:meth:`Injections.axis_ratio`, with
    the zero-current orbit's ρ).  A bearing whose both channels carry weight keeps both static values."""
    k = np.array(stiffness.current_stiffness_n_per_a, dtype=float)
    loaded = np.isfinite(stiffness.residual_rms_n)
    ratio = injections.axis_ratio(stiffness.orbit_gain_ratio)        # k_x-axis / k_y-axis per bearing
    for b in (0, 1):
        x, y = b, b + 2
        if loaded[y] and not loaded[x]:
            k[x] = k[y] * ratio[b]
        elif loaded[x] and not loaded[y]:
            k[y] = k[x] / ratio[b]
    return k


def calibrate_response(rig, profile, speed_hz: float, method: str, stiffness: StiffnessCalibration,
                       base: bal.SyncCapture, revolutions: int | None = 20, log: list | None = None,
                       length=None, current_a: float | None = None) -> ResponseCalibration:
    """Two injection captures (forward circular d at plane A, then B) against ``base`` -> M, ĝ.

    Their length: ``revolutions``, or with ``revolutions`` None the adaptive rule of
    :mod:`amb_balancing.capture_rule` (``length``: its CaptureLength, default the declared one) on ΔS, each
    entry appended to ``log``.  ``current_a``: the injected 1× coil current (default
    :func:`injection_current_a`)."""
    from amb_balancing import capture_rule as cr

    if length is None:
        length = cr.CaptureLength(revolutions)
    amp = injection_amplitude_m(profile, speed_hz, current_a=current_a)
    inj = measure_current_response(rig, speed_hz, method, base, amp, length, log, method)
    measured, di, caps = inj.current_map, inj.di, inj.captures
    lag = force_lag(profile, speed_hz)
    rho = stiffness.orbit_gain_ratio
    for _ in range(GAIN_PASSES):       # ĝ on the model of the last fit, then the static means with those gains
        model = lag * zero_current_current_response(profile, speed_hz, stiffness.current_stiffness_per_bearing,
                                                    stiffness.position_stiffness_n_per_m)
        gain = np.array([float(np.real(np.vdot(model[p], measured[p])) / np.vdot(model[p], model[p]).real)
                         for p in range(2)])
        stiffness = refit_stiffness(stiffness, profile, channel_gains(rho, gain))
    residual = float(np.linalg.norm(measured - np.diag(gain) @ model) / np.linalg.norm(measured))
    return ResponseCalibration(speed_hz, measured, model, gain, residual,
                               stiffness.current_stiffness_per_bearing * lag, float(np.max(np.abs(di))), caps,
                               stiffness, inj)


# -------------------------------------------------------------------------------------- ZORC gain
def relative_gains(rho) -> np.ndarray:
    """Channel gains xa, xb, ya, yb relative to each plane's y sensor, from ρ = g_y/g_x per plane."""
    rho = np.asarray(rho, dtype=float)
    return np.array([1.0 / rho[0], 1.0 / rho[1], 1.0, 1.0])


def channel_gains(rho, forward_gain) -> np.ndarray:
    """Absolute channel gains xa, xb, ya, yb from ρ = g_y/g_x and ĝ = (g_x + g_y)/2 per plane (module
    docstring): g_y = 2ĝρ/(1 + ρ), g_x = g_y/ρ."""
    rho, forward = np.asarray(rho, dtype=float), np.asarray(forward_gain, dtype=float)
    return 2.0 * np.concatenate([forward, forward * rho]) / np.concatenate([1.0 + rho, 1.0 + rho])


def loop_model(profile, speed_hz: float, sensor_gain=None, stiffness: StiffnessCalibration | None = None):
    """The calibrated LoopModel (module docstring): with ``stiffness`` its k_i per channel, k_x per bearing
    and the channel gains its fit assumed; without, ``profile`` carries the sensor-referred k_x/g and
    ``sensor_gain`` (per plane, optional) the gains."""
    from amb_controller.loop_model import LoopModel
    if stiffness is not None:
        if sensor_gain is not None:
            raise ValueError('loop_model: the gains come from the stiffness fit; give one of the two')
        return LoopModel(profile, speed_hz, position_stiffness_n_per_m=stiffness.position_stiffness_n_per_m,
                         current_stiffness_n_per_a=stiffness.current_stiffness_n_per_a,
                         sensor_gain=stiffness.sensor_gain)
    if sensor_gain is None:
        return LoopModel(profile, speed_hz)
    g = np.asarray(sensor_gain, dtype=float)
    return LoopModel(profile, speed_hz, position_stiffness_n_per_m=profile.position_stiffness_n_per_m * g,
                     sensor_gain=[g[0], g[1], g[0], g[1]])


def zorc_gain(profile, speed_hz: float, sensor_gain=None, stiffness: StiffnessCalibration | None = None) -> dict:
    """The ZORC gain rule of the module docstring on the calibrated loop: {'gain', 'bound', 'margin'}."""
    from amb_common.node_parameters import SUPPRESSION_PARAMETER_DEFAULTS
    from amb_controller.loop_model import FilterSpec
    from amb_controller.suppression_analysis import exact_gain_bound

    nominal = float(SUPPRESSION_PARAMETER_DEFAULTS['suppression.zorc.gain'])
    spec = FilterSpec('zorc', nominal, speed_hz, profile.control_rate_hz, 0)
    bound = exact_gain_bound(loop_model(profile, speed_hz, sensor_gain, stiffness), spec)
    if bound <= 0.0:
        raise bal.BalancingRefused(f'no ZORC gain is stable at {speed_hz:g} Hz on the calibrated loop',
                                   'unstable_control')
    gain = min(nominal, bound / GAIN_MARGIN)
    return {'gain': gain, 'bound': bound, 'margin': bound / gain, 'nominal_gain': nominal}
