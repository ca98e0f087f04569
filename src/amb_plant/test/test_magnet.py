"""The magnet of the plant truth: k_x and k_i of a differential pair follow from one bias current, air gap and
force constant (thesis eq 2.3), at the centre and at an offset, and the plant's nonlinear force is that magnet."""
import math

import numpy as np
import pytest

from amb_common.profiles import ProfileError, load_profile
from amb_plant.imperfections import BearingForce
from amb_plant.simulator import PlantSimulator
from amb_plant.truth import nominal_magnets, plant_truth

MU0 = 4e-7 * math.pi


@pytest.fixture(scope='module')
def profile():
    return load_profile('thesis_compressor')


def test_a_magnet_from_its_geometry_has_the_textbook_stiffnesses():
    """k = μ0·N²·A/4 for a pair of C-cores (two gaps each); at the centre k_i = 4k·i0/g0², k_x = 4k·i0²/g0³."""
    turns, area, gap, bias = 200, 6e-4, 5e-4, 1.5
    k = MU0 * turns ** 2 * area / 4.0
    magnet = BearingForce(gap, bias, k)
    k_x, k_i = magnet.stiffness_at()
    assert k_i == pytest.approx(4 * k * bias / gap ** 2, rel=1e-14)
    assert k_x == pytest.approx(4 * k * bias ** 2 / gap ** 3, rel=1e-14)
    assert k_x == pytest.approx(k_i * bias / gap, rel=1e-14)


@pytest.mark.parametrize('x_m, i_a', [(0.0, 0.0), (5e-5, 0.0), (-8e-5, 0.4), (1.2e-4, -0.9)])
def test_the_local_stiffnesses_are_the_derivatives_of_the_force(profile, x_m, i_a):
    magnet, _ = nominal_magnets(profile)
    dx, di = 1e-9, 1e-6
    num_kx = (magnet.force(x_m + dx, i_a) - magnet.force(x_m - dx, i_a)) / (2 * dx)
    num_ki = (magnet.force(x_m, i_a + di) - magnet.force(x_m, i_a - di)) / (2 * di)
    k_x, k_i = magnet.stiffness_at(x_m, i_a)
    assert k_x == pytest.approx(num_kx, rel=1e-6)
    assert k_i == pytest.approx(num_ki, rel=1e-6)
    if x_m != 0.0 and i_a == 0.0:      # off centre, at bias, a real magnet is stiffer (the closing gap dominates)
        centre = magnet.stiffness_at()
        assert k_x > centre[0]


def test_the_nominal_magnet_is_the_profiles(profile):
    magnet, axial = nominal_magnets(profile)
    assert magnet.stiffness_at() == pytest.approx((profile.position_stiffness_n_per_m,
                                                  profile.current_stiffness_n_per_a), rel=1e-12)
    assert magnet.bias_current_a == pytest.approx(profile.air_gap_m * 2.38e5 / 67.0, rel=1e-12)   # 1.78 A
    assert axial.stiffness_at() == pytest.approx((profile.axial_position_stiffness_n_per_m,
                                                 profile.axial_current_stiffness_n_per_a), rel=1e-12)


def test_a_true_bias_current_moves_k_x_with_k_i_as_a_real_magnet_does(profile):
    magnet, axial = nominal_magnets(profile)
    i0 = magnet.bias_current_a
    biases = [0.8 * i0, 0.9 * i0, 1.1 * i0, 1.25 * i0]
    truth = plant_truth(profile, {'truth.bias_current_a': biases, 'truth.axial_bias_current_a': '-20%'})
    for ch, b in enumerate(biases):
        s = b / i0
        assert truth.current_stiffness_n_per_a[ch] == pytest.approx(67.0 * s, rel=1e-12)
        assert truth.position_stiffness_n_per_m[ch] == pytest.approx(2.38e5 * s * s, rel=1e-12)
        # k_x = k_i·i0/g0 at the new bias: one magnet, not two independent numbers
        assert truth.position_stiffness_n_per_m[ch] == pytest.approx(
            truth.current_stiffness_n_per_a[ch] * b / profile.air_gap_m, rel=1e-12)
    assert truth.profile.axial_current_stiffness_n_per_a == pytest.approx(0.8 * profile.axial_current_stiffness_n_per_a)
    assert truth.profile.axial_position_stiffness_n_per_m == pytest.approx(
        0.64 * profile.axial_position_stiffness_n_per_m)


def test_the_plants_nonlinear_force_is_the_same_magnet_at_the_true_bias(profile):
    """With the nonlinear force on, each channel's (g0, i0, k) is the nominal magnet's gap and force constant at the
    true bias: the plant's force and the truth's k_x, k_i are one magnet."""
    magnet, _ = nominal_magnets(profile)
    biases = [1.6, 1.7, 1.9, 2.0]
    plant = PlantSimulator(profile, initial_state='centred',
                           plant_parameters={'truth.bias_current_a': biases,
                                             'imperfections.bearing_force.nonlinear': True})
    kx, ki, gap, bias, k = plant._channel
    np.testing.assert_allclose(gap[:4], profile.air_gap_m, rtol=1e-14)
    np.testing.assert_allclose(bias[:4], biases, rtol=1e-12)
    np.testing.assert_allclose(k[:4], magnet.force_constant, rtol=1e-12)
    for ch in range(4):
        assert (kx[ch], ki[ch]) == pytest.approx(BearingForce(gap[ch], bias[ch], k[ch]).stiffness_at(), rel=1e-12)


def test_a_bias_beside_an_explicit_stiffness_is_refused(profile):
    for other in ('current_stiffness_n_per_a', 'position_stiffness_n_per_m'):
        with pytest.raises(ProfileError, match='truth.bias_current_a'):
            plant_truth(profile, {'truth.bias_current_a': 1.7, f'truth.{other}': '+5%'})
    with pytest.raises(ProfileError, match='truth.axial_bias_current_a'):
        plant_truth(profile, {'truth.axial_bias_current_a': 1.0, 'truth.axial_current_stiffness_n_per_a': 50.0})
    with pytest.raises(ProfileError, match='truth.bias_current_a'):
        plant_truth(profile, {'truth.bias_current_a': [1.0, 2.0, 3.0]})
    with pytest.raises(ProfileError, match='truth.bias_current_a'):
        plant_truth(profile, {'truth.bias_current_a': -1.0})
