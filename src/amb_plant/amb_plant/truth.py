"""What the simulated plant IS, where it differs from the nominal profile the controllers believe.

The rig profile stays the nominal rig: design tools, controllers, stability bounds, estimators and
identifications use it.  A plant-truth section makes the simulated plant differ from it; only the plant
(:class:`amb_plant.simulator.PlantSimulator`) reads it.  Flat plant parameters ``truth.<key>``, in a
scenario the mapping ``plant_truth: {<key>: value}`` (run_scenario hands it to plant_node only), and in
the experiment CLIs ``--truth FILE`` (a YAML with ``plant_truth:`` and optionally ``imperfections:``)
or ``--mismatch KEY=VALUE`` (repeatable).  A value is absolute, or relative to the nominal one as a
string ``"-10%"``:

    mass_kg, inertia_radial_kgm2, inertia_polar_kgm2, amplifier_bandwidth_hz,
    axial_position_stiffness_n_per_m, axial_current_stiffness_n_per_a     one value each
    position_stiffness_n_per_m                                             one value, [bearing A, bearing B],
    current_stiffness_n_per_a                                              or per channel [xa, xb, ya, yb] (the
                                                                           x and y magnets of a horizontal rotor
                                                                           run at different bias: gravity loads
                                                                           the y pair)
    bias_current_a                                                         the magnets' bias current i0: one
                                                                           value, [A, B] or [xa, xb, ya, yb]
    axial_bias_current_a                                                   the same for the axial magnet pair
    sensor_gain                                                            one value or 5 (xa, xb, ya, yb, z):
                                                                           multiplies the nominal reading
    sensor_offset_m                                                        one value or 5: added to the reading

The magnet (thesis eq 2.3): a differential pair of force constant k = μ0·N²·A/4 at air gap g0 and bias i0 has
k_i = 4k·i0/g0² and k_x = 4k·i0²/g0³, so k_x = k_i·i0/g0.  The nominal magnet is the one whose k_x, k_i are the
profile's at its ``air_gap_m`` (i0 = g0·k_x/k_i, amb_plant.imperfections.BearingForce.matched).  A true
``bias_current_a`` runs that same magnet (same k, same g0) at another bias, so k_i moves ∝ i0 and k_x ∝ i0² together, as
in a real magnet; it is refused beside an explicit ``current_stiffness_n_per_a`` or ``position_stiffness_n_per_m`` of
the same bearing family (two explanations of one magnet).  The explicit stiffness keys stay for model-error studies
(campaign tolerances vary k_x and k_i independently, as a tolerance analysis does).

A profile may name such a file as ``truth_file`` (relative to the profile directory): the rig's own
truth, e.g. ``thesis_rig``'s calibrated values; only the plant opens it (:func:`plant_parameters_of`).
Precedence: the profile's ``imperfections.*``, then its truth file, then the plant parameters given.

Short names for ``--mismatch``: k_x, k_i (both bearings), k_x_a, k_x_b, k_i_a, k_i_b, mass, amp_bw.
"""
from __future__ import annotations

import argparse
import math
import re
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from amb_common.node_parameters import (TRUTH_PER_BEARING_KEYS, TRUTH_PER_CHANNEL_KEYS, TRUTH_SCALAR_KEYS,
                                       check_family_names, nearest_hint)
from amb_common.profiles import ProfileError, RigProfile, flatten_parameters, load_yaml

PREFIX = 'truth.'
SCALAR_KEYS = TRUTH_SCALAR_KEYS           # the key tables: amb_common.node_parameters
PER_BEARING_KEYS = TRUTH_PER_BEARING_KEYS
PER_CHANNEL_KEYS = TRUTH_PER_CHANNEL_KEYS
KNOWN = set(SCALAR_KEYS) | set(PER_BEARING_KEYS) | set(PER_CHANNEL_KEYS)
SHORT_NAMES = {'k_x': 'position_stiffness_n_per_m', 'k_i': 'current_stiffness_n_per_a',
               'mass': 'mass_kg', 'amp_bw': 'amplifier_bandwidth_hz'}
_RELATIVE = re.compile(r'^\s*([-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)\s*%\s*$')


@dataclass(frozen=True)
class PlantTruth:
    """The plant's true parameters (SI); ``profile`` is the nominal one with the scalar truths applied."""

    profile: RigProfile
    position_stiffness_n_per_m: tuple[float, float, float, float]    # xa, xb, ya, yb
    current_stiffness_n_per_a: tuple[float, float, float, float]     # xa, xb, ya, yb
    sensor_gain: np.ndarray                             # 5, multiplies the nominal reading
    sensor_offset_m: np.ndarray                         # 5
    differs: bool                                       # False: the plant is the nominal profile

    @property
    def per_bearing(self) -> bool:
        return (any(k != self.profile.position_stiffness_n_per_m for k in self.position_stiffness_n_per_m)
                or any(k != self.profile.current_stiffness_n_per_a for k in self.current_stiffness_n_per_a))

    @property
    def bearing_position_stiffness_n_per_m(self) -> tuple[float, float]:
        """k_x of bearing A and B (the mean of their x and y magnets)."""
        kx = self.position_stiffness_n_per_m
        return 0.5 * (kx[0] + kx[2]), 0.5 * (kx[1] + kx[3])


def _value(name: str, raw: Any, nominal: float, positive: bool = True) -> float:
    if isinstance(raw, str):
        match = _RELATIVE.match(raw)
        if not match:
            raise ProfileError(name, f'must be a number or a relative change like "-10%", got {raw!r}')
        value = nominal * (1.0 + float(match.group(1)) / 100.0)
    elif isinstance(raw, bool) or not isinstance(raw, (int, float)):
        raise ProfileError(name, f'must be a number or a relative change like "-10%", got {raw!r}')
    else:
        value = float(raw)
    if not math.isfinite(value) or (positive and value <= 0.0):
        raise ProfileError(name, f'must give a finite value{" > 0" if positive else ""}, got {value!r}')
    return value


def _channels(name: str, raw: Any, nominal: float) -> list[float]:
    """One value, [A, B] or [xa, xb, ya, yb] → per radial channel xa, xb, ya, yb."""
    size = len(raw) if isinstance(raw, (list, tuple)) and len(raw) == 4 else 2
    values = _vector(name, raw, nominal, size, True)
    return values if size == 4 else [values[0], values[1], values[0], values[1]]


def nominal_magnets(nominal: RigProfile):
    """(radial, axial) BearingForce of the nominal profile: k_x, k_i at its air gaps (module docstring)."""
    from amb_plant.imperfections import BearingForce
    return (BearingForce.matched(nominal.air_gap_m, nominal.position_stiffness_n_per_m,
                                 nominal.current_stiffness_n_per_a),
            BearingForce.matched(nominal.axial_air_gap_m, nominal.axial_position_stiffness_n_per_m,
                                 nominal.axial_current_stiffness_n_per_a))


def _vector(name: str, raw: Any, nominal: float, size: int, positive: bool) -> list[float]:
    values = list(raw) if isinstance(raw, (list, tuple)) else [raw] * size
    if len(values) != size:
        raise ProfileError(name, f'needs 1 or {size} values{" (or 4 per channel)" if size == 2 else ""}, '
                           f'got {len(values)}')
    return [_value(name, v, nominal, positive) for v in values]


def truth_parameters(params: Mapping[str, Any]) -> dict[str, Any]:
    """The ``truth.*`` entries of a flat parameter dict, prefix removed; unknown keys refused by name."""
    found = {k[len(PREFIX):]: v for k, v in params.items() if k.startswith(PREFIX)}
    check_family_names({PREFIX + key: value for key, value in found.items()})
    return found


def _one_magnet(raw: Mapping[str, Any], bias_key: str, stiffness_keys) -> None:
    """A bias current sets k_x and k_i of its magnet together: refused beside either stiffness (two explanations)."""
    for key in stiffness_keys:
        if key in raw:
            raise ProfileError(PREFIX + bias_key, f'sets k_x and k_i of its magnet together; give it without '
                               f'{PREFIX + key}')


def plant_truth(nominal: RigProfile, params: Mapping[str, Any]) -> PlantTruth:
    """Apply the ``truth.*`` parameters to the nominal profile (validated; see module docstring)."""
    raw = truth_parameters(params)
    scalars = {key: _value(PREFIX + key, raw[key], getattr(nominal, key)) for key in SCALAR_KEYS if key in raw}
    radial_magnet, axial_magnet = nominal_magnets(nominal)
    if 'axial_bias_current_a' in raw:
        _one_magnet(raw, 'axial_bias_current_a',
                    ('axial_position_stiffness_n_per_m', 'axial_current_stiffness_n_per_a'))
        bias = _value(PREFIX + 'axial_bias_current_a', raw['axial_bias_current_a'], axial_magnet.bias_current_a)
        k_x, k_i = axial_magnet.with_bias(bias).stiffness_at()
        scalars.update(axial_position_stiffness_n_per_m=k_x, axial_current_stiffness_n_per_a=k_i)
    try:
        profile = nominal.replace(**scalars) if scalars else nominal
    except ProfileError as error:
        raise ProfileError(PREFIX + error.parameter, str(error).split(': ', 1)[1]) from None
    if 'bias_current_a' in raw:
        _one_magnet(raw, 'bias_current_a', ('position_stiffness_n_per_m', 'current_stiffness_n_per_a'))
        biases = _channels(PREFIX + 'bias_current_a', raw['bias_current_a'], radial_magnet.bias_current_a)
        kx, ki = (list(v) for v in zip(*(radial_magnet.with_bias(b).stiffness_at() for b in biases)))
    else:
        kx = _channels(PREFIX + 'position_stiffness_n_per_m', raw.get('position_stiffness_n_per_m',
                       nominal.position_stiffness_n_per_m), nominal.position_stiffness_n_per_m)
        ki = _channels(PREFIX + 'current_stiffness_n_per_a', raw.get('current_stiffness_n_per_a',
                       nominal.current_stiffness_n_per_a), nominal.current_stiffness_n_per_a)
    gain = _vector(PREFIX + 'sensor_gain', raw.get('sensor_gain', 1.0), 1.0, 5, True)
    offset = _vector(PREFIX + 'sensor_offset_m', raw.get('sensor_offset_m', 0.0), 0.0, 5, False)
    if any(abs(o) >= nominal.backup_clearance_m for o in offset):
        raise ProfileError(PREFIX + 'sensor_offset_m', f'{offset} reaches the backup clearance '
                           f'{nominal.backup_clearance_m} m')
    return PlantTruth(profile, tuple(kx), tuple(ki), np.array(gain), np.array(offset), bool(raw))


# ------------------------------------------------------------------------- the shared CLI option
def add_truth_arguments(parser: argparse.ArgumentParser) -> None:
    """``--truth FILE`` and ``--mismatch KEY=VALUE``: the plant differs from the profile (module docstring)."""
    group = parser.add_argument_group('plant truth (only the simulated plant sees these)')
    group.add_argument('--truth', metavar='FILE', default=None,
                       help='YAML with plant_truth: {...} and optionally imperfections: {...} for the plant')
    group.add_argument('--mismatch', metavar='KEY=VALUE', action='append', default=[],
                       help='one plant-truth value, e.g. k_i=-10%% or k_x_a=2.5e5 (repeatable)')


def _mismatch(item: str) -> tuple[str, Any]:
    if '=' not in item:
        raise ProfileError('--mismatch', f'expects KEY=VALUE, got {item!r}')
    key, value = (s.strip() for s in item.split('=', 1))
    bearing = None
    match = re.match(r'^(k_[xi])_([ab])$', key)
    if match:
        key, bearing = match.group(1), 'AB'.index(match.group(2).upper())
    key = SHORT_NAMES.get(key, key)
    if key not in KNOWN:
        known = KNOWN | set(SHORT_NAMES)
        raise ProfileError('--mismatch', f'unknown key {key!r}{nearest_hint(key, known)} (known: {sorted(known)})')
    parsed: Any = value if value.endswith('%') else _number(value)
    return (f'{key}[{bearing}]' if bearing is not None else key), parsed


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ProfileError('--mismatch', f'not a number or a percentage: {text!r}') from None


def plant_overrides(truth_file: str | None = None, mismatches=()) -> dict[str, Any]:
    """Flat plant parameters (``truth.*``, ``imperfections.*``) from ``--truth`` and ``--mismatch``."""
    flat: dict[str, Any] = {}
    if truth_file:
        try:
            doc = load_yaml(truth_file)
        except FileNotFoundError:
            raise ProfileError('--truth', f'no such file: {truth_file}') from None
        except Exception as error:
            raise ProfileError('--truth', f'not valid YAML: {error}') from None
        if not isinstance(doc, Mapping) or not set(doc) <= {'plant_truth', 'imperfections'} or not doc:
            raise ProfileError('--truth', f'{truth_file} must hold plant_truth: and/or imperfections: mappings')
        for section, prefix in (('plant_truth', PREFIX), ('imperfections', 'imperfections.')):
            body = doc.get(section) or {}
            if not isinstance(body, Mapping):
                raise ProfileError(section, f'must be a mapping in {truth_file}')
            flat.update({prefix + k: v for k, v in flatten_parameters(body).items()})
        check_family_names(flat, source=truth_file)
    for item in mismatches:
        key, value = _mismatch(item)
        if key.endswith(']'):
            base, index = key[:-3], int(key[-2])
            current = flat.get(PREFIX + base)
            pair = list(current) if isinstance(current, (list, tuple)) else ['+0%', '+0%'] if current is None \
                else [current, current]
            pair[index] = value
            flat[PREFIX + base] = pair
        else:
            flat[PREFIX + key] = value
    return flat


def scenario_truth_parameters(section: Mapping[str, Any] | None) -> dict[str, Any]:
    """A scenario's ``plant_truth:`` mapping -> plant_node parameters ``truth.*``."""
    if not section:
        return {}
    if not isinstance(section, Mapping):
        raise ProfileError('scenario.plant_truth', 'must be a mapping')
    return {PREFIX + k: v for k, v in flatten_parameters(section).items()}


def absolute_parameters(truth: PlantTruth) -> dict[str, Any]:
    """The truth as plant_node parameters with absolute numbers only (ROS arrays cannot mix types)."""
    if not truth.differs:
        return {}
    params = {PREFIX + key: float(getattr(truth.profile, key)) for key in SCALAR_KEYS}
    params[PREFIX + 'position_stiffness_n_per_m'] = [float(v) for v in truth.position_stiffness_n_per_m]
    params[PREFIX + 'current_stiffness_n_per_a'] = [float(v) for v in truth.current_stiffness_n_per_a]
    params[PREFIX + 'sensor_gain'] = [float(v) for v in truth.sensor_gain]
    params[PREFIX + 'sensor_offset_m'] = [float(v) for v in truth.sensor_offset_m]
    return params


def plant_parameters_of(profile: RigProfile, plant_parameters: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Everything the plant reads beyond the nominal profile: the profile's own extra parameters, its
    ``truth_file`` (if any), then ``plant_parameters``."""
    import os
    from amb_common.profiles import profile_directory

    given = dict(plant_parameters or {})
    params = dict(profile.extra)
    truth_file = given.get('truth_file', params.get('truth_file', ''))
    if truth_file:
        if not isinstance(truth_file, str):
            raise ProfileError('truth_file', f'must be a file name, got {truth_file!r}')
        path = truth_file if os.path.isabs(truth_file) else os.path.join(profile_directory(), truth_file)
        try:
            params.update(plant_overrides(path))
        except ProfileError as error:
            raise ProfileError('truth_file', f'{path}: {error}') from None
    params.update(given)
    return params


def checked_plant_parameters(nominal: RigProfile, params: Mapping[str, Any]) -> dict[str, Any]:
    """Validate plant parameters (``truth.*``, ``imperfections.*``, ``modes.*``) against the nominal profile
    and return them with the truth in absolute numbers, ready for plant_node (raises ProfileError)."""
    from amb_plant.imperfections import imperfections_from_parameters
    from amb_plant.modal import modes_from_parameters

    merged = plant_parameters_of(nominal, params)
    truth = plant_truth(nominal, merged)
    imperfections_from_parameters(merged, truth.profile)
    modes_from_parameters(merged, truth.profile)
    out = {k: v for k, v in params.items() if not k.startswith(PREFIX)}
    out.update(absolute_parameters(truth))
    return out


def check_scenario_plant(profile: str, plant: Mapping[str, Any], source: str = '') -> dict[str, Any]:
    """A scenario's ``plant:`` section (flat) checked before anything starts: its plant truth, imperfections and
    modes against the profile with the section's own profile overrides.  Returns the plant_node parameters
    (:func:`checked_plant_parameters`); a ProfileError names the key as ``scenario.plant.<key>``."""
    from amb_common.profiles import load_profile, profile_parameter_names

    names = profile_parameter_names()
    try:
        nominal = load_profile(profile).replace(**{k: v for k, v in plant.items() if k in names})
        return {**{k: v for k, v in plant.items() if k in names},
                **checked_plant_parameters(nominal, {k: v for k, v in plant.items() if k not in names})}
    except ProfileError as error:
        problem = str(error).split(': ', 1)[-1]
        raise ProfileError(f'scenario.plant.{error.parameter}', problem, source) from None
