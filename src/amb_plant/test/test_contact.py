"""Backup-bearing contact and the divergence guard (amb_plant.kernels / simulator docstrings).

The Hertz contact against closed forms (the retainer's constant from its geometry, a static indentation, the
impact depth and restitution of the continuous Hertz / Hunt–Crossley law, energy that no step adds, no tensile
force, friction that only removes energy) and the guard.  The closed-loop cases of the reliability issue (a PID
with a 20-step command delay, 20 g at 250 Hz, a drop at speed) are in
amb_balancing/test/test_backup_bearing_closed_loop.py (they need the controller).
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from amb_common.disturbances import Disturbances, SpeedSchedule
from amb_common.profiles import ProfileError, load_profile, profile_from_parameters, profile_to_parameters
from amb_plant.kernels import hertz_held_force
from amb_plant.simulator import (PlantDiverged, PlantSimulator, hertz_damping_ratio, hertz_impact_depth_m,
                                 hertz_restitution)

TWO_PI = 2.0 * math.pi


@pytest.fixture(scope='module')
def thesis():
    return load_profile('thesis_compressor')


def free_rotor(profile, **changes):
    """No gravity, (almost) no magnet stiffness: the rotor moves only by its momentum and the contact."""
    return profile.replace(**(dict(gravity_m_s2=0.0, position_stiffness_n_per_m=1e-9) | changes))


def bearing_xy(plant) -> np.ndarray:
    """(x, y) of the rotor axis at the two bearing planes [m], shape (2, 2)."""
    s = plant.state
    return np.array([[s[0] + s[3] * z, s[1] - s[2] * z] for z in plant.model.z_bearing])


def radial_at_bearings(plant) -> np.ndarray:
    return np.hypot(*bearing_xy(plant).T)


def hertz_pair_constant(ball_m, pitch_m, balls, conformity=0.52, contact_deg=15.0, e_prime_pa=2.075e11 / 0.91):
    """K [N/m^1.5] of a duplex pair of angular-contact ball bearings under radial load (the profiles' derivation).

    Per contact Hamrock–Brewe (Harris & Kotzalas vol. 1 ch. 6): δ = F̄·(9/(2·Ē·R)·(Q/(π·k̄·E'))²)^(1/3) with
    k̄ = 1.0339·(R_y/R_x)^0.636, Ē = 1.0003 + 0.5968·R_x/R_y, F̄ = 1.5277 + 0.6023·ln(R_y/R_x); inner and outer
    contact in series; Stribeck's Q_max = 5·F_r/(Z·cos α) with δ_n = δ_r·cos α; two bearings side by side."""
    alpha = math.radians(contact_deg)
    gamma = ball_m * math.cos(alpha) / pitch_m
    r_y = conformity * ball_m / (2.0 * conformity - 1.0)
    compliance = 0.0
    for r_x in (0.5 * ball_m * (1.0 - gamma), 0.5 * ball_m * (1.0 + gamma)):      # inner, outer race
        ratio = r_y / r_x
        curvature = 1.0 / (1.0 / r_x + 1.0 / r_y)
        k_bar = 1.0339 * ratio ** 0.636
        e_bar = 1.0003 + 0.5968 / ratio
        f_bar = 1.5277 + 0.6023 * math.log(ratio)
        compliance += f_bar * (9.0 / (2.0 * e_bar * curvature) / (math.pi * k_bar * e_prime_pa) ** 2) ** (1.0 / 3.0)
    ball = compliance ** -1.5              # Q = K_n·δ_n^1.5
    return 2.0 * balls * ball * math.cos(alpha) ** 2.5 / 5.0


@pytest.mark.parametrize('name, ball_m, pitch_m, balls', [
    ('thesis_compressor', 7.94e-3, 60e-3, 16), ('thesis_rig', 7.94e-3, 60e-3, 16),
    ('axial_bearing', 7.94e-3, 60e-3, 16), ('flywheel', 6.35e-3, 31e-3, 11), ('molecular_pump', 7.14e-3, 42.5e-3, 14)])
def test_each_profiles_hertz_constant_is_its_retainers_geometry(name, ball_m, pitch_m, balls):
    """K comes from the bearing its comment names (7009 / 7004 / 7006), not from a fit; its tangent 1.5·K^(2/3)·F^(1/3)
    reproduces the comment's table (3.1e8 N/m at 3 kN for the 7009 pair)."""
    profile = load_profile(name)
    hertz = hertz_pair_constant(ball_m, pitch_m, balls)
    assert profile.backup_hertz_constant_n_per_m1_5 == pytest.approx(hertz, rel=5e-3)
    if name == 'thesis_compressor':
        assert 1.5 * hertz ** (2.0 / 3.0) * 3e3 ** (1.0 / 3.0) == pytest.approx(3.1e8, rel=0.02)   # 2 digits


def test_the_damping_ratio_gives_the_stated_restitution_at_every_speed_mass_and_stiffness():
    """ζ of the stated e, against a direct integration of m·δ'' = −K·δ^1.5 − ζ·√(m·K)·δ^(1/4)·δ' until the force
    vanishes (speeds 0.05-1 m/s, masses 2-40 kg, K 1e9-5e10 N/m^1.5)."""
    def impact(mass, hertz, damping, speed):
        def leave(t, y):         # the force over δ^(1/4)
            return hertz * max(y[0], 0.0) ** 1.25 + damping * y[1]

        def deepest(t, y):
            return y[1]
        leave.terminal, leave.direction = True, -1
        sol = solve_ivp(lambda t, y: [y[1], -(hertz * max(y[0], 0.0) ** 1.5
                                              + damping * max(y[0], 0.0) ** 0.25 * y[1]) / mass],
                        (0.0, 1.0), [0.0, speed], events=(leave, deepest), rtol=1e-11, atol=1e-16)
        return -sol.y_events[0][0][1] / speed, sol.y_events[1][0][0]

    for restitution in (0.88, 0.5):
        ratio = hertz_damping_ratio(restitution)
        for mass, hertz, speed in ((2.0, 5e10, 0.05), (2.0, 5e10, 1.0), (40.0, 1e9, 0.3)):
            rebound, depth = impact(mass, hertz, ratio * math.sqrt(mass * hertz), speed)
            assert rebound == pytest.approx(restitution, rel=1e-6)
            assert depth == pytest.approx(hertz_impact_depth_m(mass, hertz, speed, ratio), rel=1e-6)
    assert hertz_damping_ratio(1.0) == 0.0


@pytest.mark.parametrize('restitution', [1.0, 0.88, 0.5])
@pytest.mark.parametrize('speed', [0.05, 0.3, 0.7])
def test_an_impact_has_the_restitution_and_depth_of_the_hertz_closed_forms(thesis, restitution, speed):
    """Both retainers hit at once (pure translation, m/2 per bearing).  Damping off (e = 1): the depth of
    ½·m·v² = (2/5)·K·δ_max^2.5 and the rebound speed exactly the impact speed (the held force is the Hertz energy's
    discrete gradient).  Damping on: the continuous law's restitution and depth with the plant's η on m/2 (the
    profile's e holds on m_b, the mass one plane sees when the rotor tilts).  Measured: depth and rebound within
    0.1 % at e = 0.88, 0.7 % at e = 0.5 (the contact ends where the damped force crosses zero, inside a
    sub-step)."""
    p = free_rotor(thesis, backup_restitution=restitution, contact_friction=0.0)
    plant = PlantSimulator(p, initial_state='centred')
    plant.state[1] = -(p.backup_clearance_m - 1e-6)
    plant.state[5] = -speed
    while plant.state[5] < 0.0 or plant.in_contact:
        plant.advance(np.zeros(5))
    half_mass, hertz = p.mass_kg / 2.0, p.backup_hertz_constant_n_per_m1_5
    if restitution == 1.0:
        assert plant.contact_damping == 0.0
        assert plant.state[5] / speed == pytest.approx(1.0, abs=1e-12)
        assert plant.max_penetration_m[0] == pytest.approx((1.25 * half_mass * speed ** 2 / hertz) ** 0.4, rel=5e-3)
    else:
        ratio = plant.contact_damping / math.sqrt(half_mass * hertz)
        accuracy = 2e-3 if restitution > 0.8 else 1e-2
        assert plant.state[5] / speed == pytest.approx(hertz_restitution(ratio), rel=accuracy)
        assert plant.max_penetration_m[0] == pytest.approx(hertz_impact_depth_m(half_mass, hertz, speed, ratio),
                                                           rel=accuracy)
    assert [e.kind for e in plant.take_events()] == ['touchdown', 'touchdown', 'liftoff']


@pytest.mark.parametrize('gravity_m_s2', [9.81, 400.0])
def test_a_static_load_indents_the_retainer_by_the_hertz_depth(thesis, gravity_m_s2):
    """A rotor dropped onto the retainers (no magnet stiffness) settles where K·δ^1.5 carries its weight:
    δ = (F/K)^(2/3), F = m·g/2 per bearing (19 N and 780 N here); the resting start is that state already."""
    p = free_rotor(thesis, gravity_m_s2=gravity_m_s2)
    depth = (0.5 * p.mass_kg * gravity_m_s2 / p.backup_hertz_constant_n_per_m1_5) ** (2.0 / 3.0)
    dropped = PlantSimulator(p, initial_state='centred')
    for _ in range(int(0.5 * p.control_rate_hz)):
        dropped.advance(np.zeros(5))
    assert radial_at_bearings(dropped) - p.backup_clearance_m == pytest.approx([depth, depth], rel=1e-3)
    resting = PlantSimulator(p)
    assert radial_at_bearings(resting) - p.backup_clearance_m == pytest.approx([depth, depth], rel=1e-9)
    resting.advance(np.zeros(5))
    assert radial_at_bearings(resting) - p.backup_clearance_m == pytest.approx([depth, depth], rel=1e-6)


def test_a_vertical_rotor_indents_its_thrust_face_by_the_hertz_depth():
    """The molecular pump hangs on its axis (gravity along −z): dropped onto the thrust face with no axial magnet
    stiffness it settles at δ = (m·g/K)^(2/3) (the thrust face's law is the retainer's, ASSUMED); resting starts
    there."""
    p = load_profile('molecular_pump').replace(axial_position_stiffness_n_per_m=1e-9, position_stiffness_n_per_m=1e-9)
    depth = (p.mass_kg * p.gravity_m_s2 / p.backup_hertz_constant_n_per_m1_5) ** (2.0 / 3.0)
    dropped = PlantSimulator(p, initial_state='centred')
    for _ in range(int(0.5 * p.control_rate_hz)):
        dropped.advance(np.zeros(5))
    assert -dropped.state[12] - p.axial_backup_clearance_m == pytest.approx(depth, rel=1e-3)
    resting = PlantSimulator(p)
    assert -resting.state[12] - p.axial_backup_clearance_m == pytest.approx(depth, rel=1e-9)


def test_the_held_force_is_never_tensile_and_its_slope_is_the_derivative():
    """hertz_held_force over gaps entering, inside and leaving contact, and receding fast."""
    hertz, damping, substep = 5.5e10, 1.5e4, 6.4e-6
    rng = np.random.default_rng(3)
    for g0, g1 in rng.uniform(-3e-5, 6e-5, size=(2000, 2)):
        force, slope = hertz_held_force(g0, g1, hertz, damping, substep)
        assert force >= 0.0
        if force > 0.0 and abs(g1) > 1e-7:
            step = 1e-6 * max(abs(g1), 1e-6)
            numeric = (hertz_held_force(g0, g1 + step, hertz, damping, substep)[0]
                       - hertz_held_force(g0, g1 - step, hertz, damping, substep)[0]) / (2.0 * step)
            assert slope == pytest.approx(numeric, rel=1e-4)
    depth = 2e-5                                   # g0 = g1: the law itself, K·δ^1.5
    assert hertz_held_force(depth, depth, hertz, damping, substep)[0] == pytest.approx(hertz * depth ** 1.5, rel=1e-14)
    assert hertz_held_force(depth, -0.5 * depth, hertz, damping, substep) == (0.0, 0.0)    # leaving at 4.7 m/s


def test_a_heavily_damped_impact_only_ever_pushes_the_rotor_back(thesis):
    """e = 0.2 at 0.7 m/s: a linear dashpot's force turns tensile as the rotor leaves; here the only force on the
    free rotor is the contact's, and no step slows its rebound (rebound measured 1.4 % under the continuous law's:
    the force's zero crossing falls inside a sub-step)."""
    p = free_rotor(thesis, backup_restitution=0.2, contact_friction=0.0)
    plant = PlantSimulator(p, initial_state='centred')
    plant.state[1] = -(p.backup_clearance_m - 1e-6)
    plant.state[5] = -0.7
    speeds = [plant.state[5]]
    while plant.state[5] < 0.0 or plant.in_contact:
        plant.advance(np.zeros(5))
        speeds.append(plant.state[5])
    assert np.all(np.diff(speeds) >= 0.0)
    ratio = plant.contact_damping / math.sqrt(0.5 * p.mass_kg * p.backup_hertz_constant_n_per_m1_5)
    assert speeds[-1] / 0.7 == pytest.approx(hertz_restitution(ratio), rel=0.02)


def rotor_energy(plant) -> float:
    """Kinetic energy of the rigid rotor plus the Hertz energy (2/5)·K·δ^2.5 stored in the retainers [J]."""
    p = plant.profile
    s = plant.state
    kinetic = 0.5 * p.mass_kg * (s[4] ** 2 + s[5] ** 2) + 0.5 * p.inertia_radial_kgm2 * (s[6] ** 2 + s[7] ** 2)
    depth = np.maximum(radial_at_bearings(plant) - p.backup_clearance_m, 0.0)
    return kinetic + 0.4 * p.backup_hertz_constant_n_per_m1_5 * float(np.sum(depth ** 2.5))


@pytest.mark.parametrize('restitution, friction', [(1.0, 0.0), (1.0, 0.3), (0.88, 0.0), (0.88, 0.3)])
def test_a_contact_never_gains_energy_nor_lets_friction_pump_it(thesis, restitution, friction):
    """A rotor sent off-centre with a tangential velocity bounces and slides round the retainers for
    0.2 s (tens of contacts, both planes, tilting).  Undamped and frictionless the energy is kept (the
    discrete gradient) but for what the race's curvature costs within a sub-step (measured 0.9 % over the 0.2 s);
    damping and friction only remove energy.  No step adds any, to the 1e-6 (measured) at which the true radial depth
    differs from the one along the sub-step's normal.  On the explicit contact
    this replaced (its own 1e7 N/m, c = 0) the energy grew 3e16-fold, 1e74-fold with friction (which pushed
    against the spin whatever the slip)."""
    p = free_rotor(thesis, backup_restitution=restitution, contact_friction=friction)
    plant = PlantSimulator(p, Disturbances(speed=SpeedSchedule.constant(250.0)), initial_state='centred')
    plant.state[4:8] = [0.25, -0.15, 0.4, 0.9]      # [m/s, m/s, rad/s, rad/s]
    start = rotor_energy(plant)
    energies = []
    for _ in range(int(0.2 * p.control_rate_hz)):
        plant.advance(np.zeros(5))
        energies.append(rotor_energy(plant))
    touchdowns = sum(e.kind == 'touchdown' for e in plant.take_events())
    assert touchdowns > 30
    energies = np.array(energies)
    assert np.max(np.diff(energies)) < 1e-5 * start
    if restitution == 1.0 and friction == 0.0:
        assert np.max(np.abs(energies - start)) < 0.02 * start
    elif restitution == 1.0:
        assert energies[-1] < 0.99 * start          # friction alone: 3 % (measured)
    else:
        assert energies[-1] < 0.05 * start          # e = 0.88: < 1 % left (measured)


def test_the_divergence_guard_stops_a_non_finite_state(thesis):
    """A NaN command once passed straight into the state and every later step; now the guard records a
    ``diverged`` event and raises, and the plant refuses to step on."""
    plant = PlantSimulator(thesis, initial_state='centred')
    plant.advance(np.zeros(5))
    with pytest.raises(PlantDiverged, match='not finite'):
        plant.advance(np.array([math.nan, 0.0, 0.0, 0.0, 0.0]))
    events = plant.take_events()
    assert events[-1].kind == 'diverged' and events[-1].step == 2
    with pytest.raises(PlantDiverged):
        plant.advance(np.zeros(5))


def test_the_divergence_guard_stops_a_rotor_pushed_through_its_thrust_face(thesis):
    """An axial force no thrust face can hold (1 MN): the rotor passes the axial air gap; the guard ends
    the run with the reason instead of simulating a rotor inside the magnet."""
    plant = PlantSimulator(thesis, Disturbances(axial_force_n=1.0e6), initial_state='centred')
    with pytest.raises(PlantDiverged, match='axial air gap') as exc:
        for _ in range(1000):
            plant.advance(np.zeros(5))
    assert exc.value.event.kind == 'diverged'
    assert abs(plant.state[12]) >= thesis.axial_air_gap_m


def test_an_air_gap_inside_the_backup_clearance_is_refused(thesis):
    params = profile_to_parameters(thesis)
    params['air_gap_m'] = params['backup_clearance_m']
    with pytest.raises(ProfileError, match="'air_gap_m'.*must exceed backup_clearance_m"):
        profile_from_parameters(params)
