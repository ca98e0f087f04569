"""Unit tests of amb_balancing.balancing: closed forms, synthetic phasors, refusals, loop model vs simulator."""
import cmath
import math

import numpy as np
import pytest

from amb_balancing import balancing as bal
from amb_common.angle_sensing import with_angle_sensor
from amb_common.profiles import load_profile

# the ideal angle sensor: the loop model's closed forms hold for an exact angle.  With the profile's 1024-count
# encoder the fits' phase reference lags by the mean quantisation π/N (0.18°): the PID loop model then misses by
# 0.33 % (notes of the angle task)
PROFILE = with_angle_sensor(load_profile('thesis_compressor'))
R = PROFILE.correction_radius_m


def _rand_unbalance(rng, lo_mg=100, hi_mg=1000):
    m = rng.uniform(lo_mg, hi_mg, 2) * 1e-6
    a = rng.uniform(-math.pi, math.pi, 2)
    return bal.Unbalance(m * R * np.exp(1j * a))


def _synthetic_capture(speed_hz, sensor_fwd, current_fwd=(0, 0), control='zero_current'):
    orders = (1,)
    d = bal.channel_phasors(sensor_fwd)[None, :]
    i = bal.channel_phasors(current_fwd)[None, :]
    return bal.SyncCapture(speed_hz, 20, 1000, control, d, i, orders)


def test_forward_backward_phasors_of_a_forward_circle():
    h = 3e-6 * cmath.exp(0.7j)
    ch = bal.channel_phasors([h, 2 * h])
    assert np.allclose(bal.forward_phasors(ch), [h, 2 * h])
    assert np.allclose(bal.backward_phasors(ch), 0.0)
    # time-domain check of the convention x = Re(H e^{jθ}), y = Im(H e^{jθ})
    th = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    x, y = np.real(h * np.exp(1j * th)), np.imag(h * np.exp(1j * th))
    from amb_balancing.harmonics import fit_harmonics
    f = fit_harmonics(np.column_stack([x, y]), th)
    assert np.allclose(bal.forward_phasors([f.of(1)[0], 0, f.of(1)[1], 0])[0], h)


@pytest.mark.parametrize('speed', [150.0, 250.0, 400.0])
def test_zero_current_identification_inverts_the_rotor_model_exactly(speed):
    rng = np.random.default_rng(int(speed))
    truth = _rand_unbalance(rng)
    s = bal.zero_current_response(PROFILE, speed) @ truth.plane_kgm
    u = bal.identify(_synthetic_capture(speed, s), PROFILE, 'zero_current')
    assert np.allclose(u.plane_kgm, truth.plane_kgm, rtol=1e-12, atol=1e-15)


def test_zero_current_response_closed_form_translation_eq_4_37():
    # pure static unbalance on a symmetric rotor: η = −mΩ²/(mΩ² + 2k_x)·ξ at both sensors (eq 4.37, k_s = k_x)
    speed = 250.0
    w2 = (2 * math.pi * speed) ** 2
    u_s = 1e-5 * cmath.exp(0.3j)
    ua_ub = np.linalg.solve(bal.Geometry.from_profile(PROFILE).t_correction, [u_s, 0.0])
    s = bal.zero_current_response(PROFILE, speed) @ ua_ub
    m, kx = PROFILE.mass_kg, PROFILE.position_stiffness_n_per_m
    expected = -m * w2 / (m * w2 + 2 * kx) * u_s / m
    assert np.allclose(s, [expected, expected], rtol=1e-12)


def test_thesis_eq_4_40_agrees_with_exact_form_under_its_assumptions_only():
    speed = 250.0
    truth = _rand_unbalance(np.random.default_rng(4))
    # I_z -> 0 and l_bA = l_bB: eq 4.40 (with +π and k_s = k_x) is exact
    p0 = PROFILE.replace(inertia_polar_kgm2=1e-12)
    s = bal.zero_current_response(p0, speed) @ truth.plane_kgm
    u = bal.identify(_synthetic_capture(speed, s), p0, 'zero_current_thesis')
    assert np.allclose(u.plane_kgm, truth.plane_kgm, rtol=1e-8)
    # with gyroscopics the thesis formula (G = 0, I_r·σ) misses the couple part by about I_z/I_r
    s = bal.zero_current_response(PROFILE, speed) @ truth.plane_kgm
    u = bal.identify(_synthetic_capture(speed, s), PROFILE, 'zero_current_thesis')
    g = bal.Geometry.from_profile(PROFILE)
    _, uc_t = truth.static_couple(g)
    _, uc_i = u.static_couple(g)
    assert abs(uc_i / uc_t - 1) == pytest.approx(PROFILE.inertia_polar_kgm2 / PROFILE.inertia_radial_kgm2, rel=0.1)
    # and with l_bA != l_bB
    p1 = PROFILE.replace(bearing_a_m=0.06, bearing_b_m=0.10)
    s = bal.zero_current_response(p1, speed) @ truth.plane_kgm
    assert np.allclose(bal.identify(_synthetic_capture(speed, s), p1, 'zero_current').plane_kgm, truth.plane_kgm)


def test_zero_force_and_zero_displacement_closed_forms():
    speed = 250.0
    g = bal.Geometry.from_profile(PROFILE)
    truth = _rand_unbalance(np.random.default_rng(7))
    us, uc = truth.static_couple(g)
    w2 = (2 * math.pi * speed) ** 2
    # zero force: rotor spins about its inertia axis: η = −U_s/m, v = −U_c/(I_r − I_z)  (eq 4.18, +π)
    q = np.array([-us / g.mass_kg, -uc / (g.inertia_radial_kgm2 - g.inertia_polar_kgm2)])
    cap = _synthetic_capture(speed, g.t_sensor @ q, control='zero_force')
    assert np.allclose(bal.identify(cap, PROFILE, 'zero_force').plane_kgm, truth.plane_kgm)
    # the same motion with the bearing force zero: i = −k_x·(bearing displacement)/k_i; 'general' agrees
    qb = np.array([q[0] + g.z_bearing[0] * q[1], q[0] + g.z_bearing[1] * q[1]])
    cap = _synthetic_capture(speed, g.t_sensor @ q, -g.k_x * qb / g.k_i)
    assert np.allclose(bal.identify(cap, PROFILE, 'general').plane_kgm, truth.plane_kgm)
    # zero displacement: k_i·T_b·i = −Ω²·[U_s, U_c]  (eq 4.12–4.14: ξ = k_i A_i/(mΩ²), φ = φ_i + π)
    i = np.linalg.solve(g.k_i * g.t_bearing, -w2 * np.array([us, uc]))
    cap = _synthetic_capture(speed, [0, 0], i, control='zero_displacement')
    assert np.allclose(bal.identify(cap, PROFILE, 'zero_displacement').plane_kgm, truth.plane_kgm)


def test_correction_masses_eq_4_41_to_4_48():
    g = bal.Geometry.from_profile(PROFILE)
    truth = bal.Unbalance(np.array([596e-6 * R * cmath.exp(1j * math.radians(-140)),
                                    559e-6 * R * cmath.exp(1j * math.radians(-125))]))
    corr = bal.correction_from_unbalance(truth, PROFILE)
    (ma, pa), (mb, pb) = corr.per_plane()
    assert ma == pytest.approx(596e-6) and mb == pytest.approx(559e-6)
    assert math.degrees(pa) == pytest.approx(40.0) and math.degrees(pb) == pytest.approx(55.0)
    us, uc = truth.static_couple(g)
    corr2 = bal.correction_from_static_couple(us, uc, g)
    assert np.allclose(corr2.plane_kgm(), corr.plane_kgm())
    assert bal.residual_unbalance(truth, corr)['ratio_total'] < 1e-12


def test_rounding_to_a_36_hole_disc():
    truth = _rand_unbalance(np.random.default_rng(11), 300, 900)
    corr = bal.correction_from_unbalance(truth, PROFILE)
    near = bal.round_correction(corr, 36, 10e-6, 'nearest')
    split = bal.round_correction(corr, 36, 10e-6, 'split')
    for _, m, a in near.masses + split.masses:
        assert (math.degrees(a) / 10.0) == pytest.approx(round(math.degrees(a) / 10.0), abs=1e-9)
        assert (m / 10e-6) == pytest.approx(round(m / 10e-6), abs=1e-9)
    res_near = bal.residual_unbalance(truth, near)['ratio']
    res_split = bal.residual_unbalance(truth, split)['ratio']
    for p in 'AB':
        # nearest hole: angle error ≤ 5° -> ≤ 2 sin(2.5°) + step; split: ≤ about one step per hole
        assert res_near[p] <= 2 * math.sin(math.radians(2.5)) + 10e-6 * R / abs(truth.plane_kgm['AB'.index(p)]) + 1e-9
        assert res_split[p] <= 2 * 5e-6 * R / abs(truth.plane_kgm['AB'.index(p)]) + 1e-9


def test_influence_coefficients_recover_a_linear_rotor_exactly():
    rng = np.random.default_rng(3)
    k = rng.normal(size=(2, 2)) + 1j * rng.normal(size=(2, 2))   # [m/kg]
    u = rng.normal(size=2) + 1j * rng.normal(size=2)             # unbalance as mass phasors [kg]
    runout = rng.normal(size=2) + 1j * rng.normal(size=2)
    ta, tb = bal.TrialMass('A', 0.5e-3, 0.3), bal.TrialMass('B', 0.4e-3, -1.0)
    vib = lambda extra: k @ (u + extra) + runout
    corr, kk = bal.influence_coefficients(vib(0), vib(np.array([ta.phasor, 0])), vib(np.array([0, tb.phasor])),
                                          ta, tb, R)
    assert np.allclose(kk, k)
    # one speed: the correction zeroes the *measured* vibration, runout included (biased unbalance)
    assert np.allclose(vib(corr.plane_kgm() / R), 0.0, atol=1e-9)
    # two speeds with a speed-independent runout: the difference cancels it, correction = −u exactly
    k1 = rng.normal(size=(2, 2)) + 1j * rng.normal(size=(2, 2))
    vib1 = lambda extra: k1 @ (u + extra) + runout
    caps = []
    for f in (vib, vib1):
        caps.append([_synthetic_capture(1.0, f(e)) for e in (0, np.array([ta.phasor, 0]), np.array([0, tb.phasor]))])
    corr2, _ = bal.influence_two_speed(caps[0], caps[1], ta, tb, R)
    assert np.allclose(corr2.plane_kgm() / R, -u)


def test_influence_with_runout_generalises_the_two_speed_difference():
    rng = np.random.default_rng(8)
    u = rng.normal(size=2) + 1j * rng.normal(size=2)              # [kg] mass phasors
    runout = rng.normal(size=2) + 1j * rng.normal(size=2)
    ta, tb = bal.TrialMass('A', 0.5e-3, 0.3), bal.TrialMass('B', 0.4e-3, -1.0)
    ks = [rng.normal(size=(2, 2)) + 1j * rng.normal(size=(2, 2)) for _ in range(2)]
    trials = (np.zeros(2), np.array([ta.phasor, 0]), np.array([0, tb.phasor]))

    def caps(k, h):
        return [_synthetic_capture(1.0, k @ (u + e) + h @ runout) for e in trials]
    # zero-current at both speeds (maps −I): identical to the thesis' difference method
    minus_i = -np.eye(2)
    c_diff, _ = bal.influence_two_speed(caps(ks[0], minus_i), caps(ks[1], minus_i), ta, tb, R)
    c_gen, k_gen, r_est = bal.influence_with_runout([caps(k, minus_i) for k in ks], [minus_i, minus_i], ta, tb, R)
    assert np.allclose(c_gen.plane_kgm(), c_diff.plane_kgm()) and np.allclose(c_gen.plane_kgm() / R, -u)
    assert np.allclose(k_gen[0], ks[0]) and np.allclose(r_est, runout)
    # speed-dependent runout maps (PID: T − I): the difference is biased, the modelled solve is exact
    hs = [bal.pid_loop_response(PROFILE, f).runout_to_sensor for f in (250.0, 40.0)]
    c_diff, _ = bal.influence_two_speed(caps(ks[0], hs[0]), caps(ks[1], hs[1]), ta, tb, R)
    c_gen, _, r_est = bal.influence_with_runout([caps(k, h) for k, h in zip(ks, hs)], hs, ta, tb, R)
    assert np.allclose(c_gen.plane_kgm() / R, -u) and np.allclose(r_est, runout)
    assert np.max(np.abs(c_diff.plane_kgm() / R + u)) > 0.1 * np.max(np.abs(u))


def test_joint_runout_identification_synthetic():
    truth = _rand_unbalance(np.random.default_rng(5))
    runout = np.array([2e-6 * cmath.exp(0.4j), 3e-6 * cmath.exp(-2.0j)])
    caps = []
    for f in (40.0, 250.0):
        s = bal.zero_current_response(PROFILE, f) @ truth.plane_kgm - runout
        caps.append(_synthetic_capture(f, s))
    u, r = bal.identify_with_runout(caps, PROFILE)
    assert np.allclose(u.plane_kgm, truth.plane_kgm, rtol=1e-8)
    assert np.allclose(r, runout, rtol=1e-8)
    slow = bal.pid_loop_response(PROFILE, 30.0)
    s_slow = slow.unbalance_to_sensor @ truth.plane_kgm + slow.runout_to_sensor @ runout
    caps = [_synthetic_capture(30.0, s_slow, control='pid'), caps[1]]
    u, r = bal.identify_with_runout(caps, PROFILE)
    assert np.allclose(u.plane_kgm, truth.plane_kgm, rtol=1e-8)
    assert np.allclose(bal.runout_from_slow_roll(caps[0], PROFILE, refine_with=truth), runout)


# -------------------------------------------------------------------------------------- refusals
def test_refuses_near_rigid_body_resonance_with_reason():
    modes = bal.rigid_body_modes(PROFILE)
    assert 60.0 < modes[0][0] < 110.0     # thesis §4.4: 70–100 Hz
    with pytest.raises(bal.BalancingRefused) as exc:
        bal.check_speed(PROFILE, modes[0][0] * 1.05)
    assert exc.value.code == 'resonance' and 'resonance' in exc.value.reason
    bal.check_speed(PROFILE, 250.0)


def test_refuses_near_a_resonance_of_the_zero_current_rotor():
    disc = PROFILE.replace(inertia_polar_kgm2=0.05)   # disc rotor, I_z > I_r: conical zero-current resonance
    g = bal.Geometry.from_profile(disc)
    f_res = math.sqrt(g.k_x * (g.z_bearing[0] ** 2 + g.z_bearing[1] ** 2)
                      / (g.inertia_polar_kgm2 - g.inertia_radial_kgm2)) / (2 * math.pi)
    with pytest.raises(bal.BalancingRefused) as exc:
        bal.check_speed(disc, f_res, margin=0.0)
    assert 'zero-current rotor' in exc.value.reason


def test_refuses_too_few_revolutions_no_angle_touchdown():
    n = 2000
    th = np.linspace(0, 2 * np.pi * 5.5, n)
    y = np.zeros((n, 5))
    with pytest.raises(bal.BalancingRefused) as exc:
        bal.capture_from_arrays(y, y, th, min_revolutions=10)
    assert exc.value.code == 'too_few_revolutions' and '5 whole revolutions' in exc.value.reason
    for bad in (None, np.zeros(n), np.full(n, np.nan)):
        with pytest.raises(bal.BalancingRefused) as exc:
            bal.capture_from_arrays(y, y, bad)
        assert exc.value.code == 'no_angle' and 'rotor angle' in exc.value.reason
    with pytest.raises(bal.BalancingRefused) as exc:
        bal.capture_from_arrays(y, y, th * 3, touched_down=True)
    assert exc.value.code == 'touchdown'


# ------------------------------------------------------------------------ loop model vs simulator
def _sim(profile, masses, runout, speed, plugins=(), n=5000):
    from amb_balancing.closed_loop import run_closed_loop
    from amb_controller.core import ControllerCore
    from amb_common.disturbances import Disturbances, SpeedSchedule
    from amb_plant.simulator import PlantSimulator
    plant = PlantSimulator(profile, Disturbances(masses=list(masses), runout=list(runout),
                                                 speed=SpeedSchedule.constant(speed)), initial_state='centred')
    core = ControllerCore(profile)
    core.error_plugins.extend(plugins)
    return run_closed_loop(plant, core, n)


def test_pid_loop_model_matches_the_simulator():
    from amb_common.disturbances import RunoutHarmonic, UnbalanceMass
    masses = [UnbalanceMass('A', 500e-6, 0.5, R), UnbalanceMass('B', 300e-6, -2.0, R)]
    runout_fwd = np.array([1e-6 * cmath.exp(0.3j), 1.5e-6 * cmath.exp(2.0j)])
    runout = [RunoutHarmonic('A', 1, abs(runout_fwd[0]), cmath.phase(runout_fwd[0])),
              RunoutHarmonic('B', 1, abs(runout_fwd[1]), cmath.phase(runout_fwd[1]))]
    rec = _sim(PROFILE, masses, runout, 200.0, n=4000)
    cap = bal.capture_from_record(rec, start=2500, control='pid')
    lr = bal.pid_loop_response(PROFILE, 200.0)
    u = bal.Unbalance.from_masses(masses).plane_kgm
    model = lr.unbalance_to_sensor @ u + lr.runout_to_sensor @ runout_fwd
    # the model's accuracy is ~5e-4 (quantisation, the hold of the unbalance force); runout drives
    # current too (L0·R): leaving that path out is a 10-14 % current error here
    np.testing.assert_allclose(cap.displacement_forward, model, rtol=1e-3)
    np.testing.assert_allclose(cap.current_forward, lr.unbalance_to_current @ u + lr.runout_to_current @ runout_fwd,
                               rtol=1e-3)
    assert np.max(np.abs(bal.backward_phasors(cap.of(1)))) < 0.01 * np.max(np.abs(cap.displacement_forward))


def test_zero_current_identification_on_an_asymmetric_gyroscopic_rotor():
    """l_bA ≠ l_bB, l_sA ≠ l_sB, large I_z: the exact 2×2 form keeps working in simulation."""
    from amb_common.disturbances import UnbalanceMass
    p = PROFILE.replace(bearing_a_m=0.07, bearing_b_m=0.09, sensor_a_m=0.11, sensor_b_m=0.13,
                        inertia_polar_kgm2=0.008)
    masses = [UnbalanceMass('A', 700e-6, 2.0, R), UnbalanceMass('B', 400e-6, -0.4, R)]
    bal.check_speed(p, 250.0)
    rec = _sim(p, masses, (), 250.0, bal.zero_current_plugins(p, 'notch'), n=5500)
    cap = bal.capture_from_record(rec, start=4000)
    truth = bal.Unbalance.from_masses(masses)
    assert cap.harmonic_current_amplitude()[1] < 1e-3
    err = bal.compare(bal.identify(cap, p, 'zero_current'), truth)
    thesis = bal.compare(bal.identify(cap, p, 'zero_current_thesis'), truth)
    for plane in 'AB':
        assert abs(err[plane]['mag_err']) < 0.02 and abs(err[plane]['deg_err']) < 2.0
    # the thesis' simplified eq 4.40 is visibly worse on such a rotor
    assert max(thesis[pl]['vec_err'] for pl in 'AB') > 3 * max(err[pl]['vec_err'] for pl in 'AB')
