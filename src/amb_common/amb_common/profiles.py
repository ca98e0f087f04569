"""Rig profiles: one YAML parameter file per AMB system of the source documents.

A profile is an ordinary ROS 2 parameter file (``/**: ros__parameters: ...``) so the very same file is
passed to every node with ``--ros-args --params-file``.  Nested mappings become dotted parameter names
(``pid.kp``).  This module loads such a file without ROS, validates every value and returns a
:class:`RigProfile`; an invalid file raises :class:`ProfileError` naming the parameter.

Conventions (axes, signs, channel order) are those of ``docs/CONVENTIONS.md``: distances along the shaft
are given as positive magnitudes measured from the rotor's geometric centre (A side and B side), the
bearing position stiffness ``position_stiffness_n_per_m`` is positive (destabilising: F = k_x·x + k_i·i).
"""
from __future__ import annotations

import dataclasses
import functools
import glob
import math
import os
import re
from dataclasses import dataclass, field
from typing import Any, Mapping

import yaml

PROFILE_DIR_ENV = 'AMB_PROFILE_DIR'
PROFILE_RESOURCE = 'amb_profiles'     # ament index resource type of the profile directory (profile_directory)


class _RosYamlLoader(yaml.SafeLoader):
    """SafeLoader that reads ``2.38e5`` as a float, as ROS 2's parameter parser does (YAML 1.1 would not)."""


_RosYamlLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'''^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                 |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                 |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                 |[-+]?\.(?:inf|Inf|INF)
                 |\.(?:nan|NaN|NAN))$''', re.X),
    list('-+0123456789.'))


def load_yaml(path: str):
    """Parse a YAML file the way ROS 2 parameter files are read."""
    with open(path, encoding='utf-8') as stream:
        return yaml.load(stream, Loader=_RosYamlLoader)


class ProfileError(ValueError):
    """A profile or scenario value is missing or non-physical; the message names the parameter."""

    def __init__(self, parameter: str, problem: str, source: str = ''):
        self.parameter = parameter
        where = f' in {source}' if source else ''
        super().__init__(f"parameter '{parameter}'{where}: {problem}")


def _positive(name: str, value: float, source: str) -> float:
    if not math.isfinite(value) or value <= 0.0:
        raise ProfileError(name, f'must be a finite number > 0, got {value!r}', source)
    return value


def _non_negative(name: str, value: float, source: str) -> float:
    if not math.isfinite(value) or value < 0.0:
        raise ProfileError(name, f'must be a finite number >= 0, got {value!r}', source)
    return value


@dataclass(frozen=True)
class PidGains:
    """Decentralised PID gains of one channel family (thesis §2.3 G_c(s) = k_p + k_i/s + k_d·s).

    Units: kp [A/m], ki [A/(m·s)], kd [A·s/m]; derivative low-pass corner derivative_filter_hz [Hz].
    """

    kp: float
    ki: float
    kd: float
    derivative_filter_hz: float


# name -> (type, required, check, default)  ; check in {'pos', 'nonneg', 'any'}
_SCALARS: dict[str, tuple[type, bool, str, Any]] = {
    'mass_kg': (float, True, 'pos', None),
    'inertia_radial_kgm2': (float, True, 'pos', None),
    'inertia_polar_kgm2': (float, True, 'pos', None),
    'bearing_a_m': (float, True, 'pos', None),
    'bearing_b_m': (float, True, 'pos', None),
    'sensor_a_m': (float, True, 'pos', None),
    'sensor_b_m': (float, True, 'pos', None),
    'correction_plane_a_m': (float, True, 'pos', None),
    'correction_plane_b_m': (float, True, 'pos', None),
    'correction_radius_m': (float, True, 'pos', None),
    'position_stiffness_n_per_m': (float, True, 'pos', None),
    'current_stiffness_n_per_a': (float, True, 'pos', None),
    'axial_position_stiffness_n_per_m': (float, True, 'pos', None),
    'axial_current_stiffness_n_per_a': (float, True, 'pos', None),
    'control_rate_hz': (float, True, 'pos', None),
    'amplifier_bandwidth_hz': (float, True, 'pos', None),
    'current_limit_a': (float, True, 'pos', None),
    'displacement_counts_per_m': (float, True, 'pos', None),
    'current_counts_per_a': (float, True, 'pos', None),
    'adc_bits': (int, False, 'pos', 16),
    'sensor_gain': (float, False, 'pos', 1.0),
    'backup_clearance_m': (float, True, 'pos', None),
    'axial_backup_clearance_m': (float, True, 'pos', None),
    'air_gap_m': (float, True, 'pos', None),
    'axial_air_gap_m': (float, True, 'pos', None),
    'backup_hertz_constant_n_per_m1_5': (float, True, 'pos', None),
    'backup_restitution': (float, True, 'pos', None),
    'contact_friction': (float, False, 'nonneg', 0.1),
    'gravity_m_s2': (float, False, 'nonneg', 9.81),
    'rated_speed_hz': (float, True, 'pos', None),
    'sensor_noise_m': (float, False, 'nonneg', 0.0),
    'coil_resistance_ohm': (float, False, 'pos', 1.0),
}


@dataclass(frozen=True)
class RigProfile:
    """Validated physical parameters of one rig (SI units; see module docstring)."""

    name: str
    description: str
    mass_kg: float
    inertia_radial_kgm2: float
    inertia_polar_kgm2: float
    bearing_a_m: float
    bearing_b_m: float
    sensor_a_m: float
    sensor_b_m: float
    correction_plane_a_m: float
    correction_plane_b_m: float
    correction_radius_m: float
    position_stiffness_n_per_m: float
    current_stiffness_n_per_a: float
    axial_position_stiffness_n_per_m: float
    axial_current_stiffness_n_per_a: float
    control_rate_hz: float
    amplifier_bandwidth_hz: float
    current_limit_a: float
    displacement_counts_per_m: float
    current_counts_per_a: float
    adc_bits: int
    sensor_gain: float
    backup_clearance_m: float
    axial_backup_clearance_m: float
    air_gap_m: float                 # radial magnet air gap at the bearing planes (the divergence guard's limit)
    axial_air_gap_m: float
    backup_hertz_constant_n_per_m1_5: float   # K of the retainer's N = K·δ^1.5 (amb_plant.kernels docstring)
    backup_restitution: float        # coefficient of restitution e of an impact on the retainer, at any speed
    contact_friction: float          # Coulomb coefficient of the journal on the retainer (simulator docstring)
    gravity_m_s2: float
    rated_speed_hz: float
    sensor_noise_m: float
    coil_resistance_ohm: float
    gravity_direction: tuple[float, float, float]
    radial_pid: PidGains
    axial_pid: PidGains
    source_path: str = ''
    extra: Mapping[str, Any] = field(default_factory=dict)

    @property
    def control_period_s(self) -> float:
        return 1.0 / self.control_rate_hz

    def replace(self, **changes) -> 'RigProfile':
        """A copy with some fields changed (and validated again)."""
        flat = profile_to_parameters(self)
        flat.update(changes)
        return profile_from_parameters(flat, source=self.source_path)


def flatten_parameters(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Nested YAML mapping -> dotted ROS parameter names."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(flatten_parameters(value, name + '.'))
        else:
            flat[name] = value
    return flat


def read_parameter_file(path: str) -> dict[str, Any]:
    """Read a ROS 2 parameter YAML file and return its parameters as a flat dotted dict.

    Parameters under ``/**`` and under any node name are merged (node-specific win).
    """
    try:
        document = load_yaml(path)
    except FileNotFoundError:
        raise ProfileError('params_file', f'no such file: {path}') from None
    except yaml.YAMLError as error:
        raise ProfileError('params_file', f'not valid YAML: {error}', path) from None
    if not isinstance(document, Mapping):
        raise ProfileError('params_file', 'expected a mapping "/**: ros__parameters: ..."', path)
    flat: dict[str, Any] = {}
    for node_name in sorted(document, key=lambda n: n != '/**'):
        section = document[node_name]
        if not isinstance(section, Mapping) or 'ros__parameters' not in section:
            raise ProfileError('ros__parameters', f'section {node_name!r} has no ros__parameters', path)
        flat.update(flatten_parameters(section['ros__parameters']))
    return flat


def _number(name: str, raw: Any, kind: type, source: str) -> float:
    if isinstance(raw, bool) or not isinstance(raw, (int, float)):
        raise ProfileError(name, f'must be a number, got {raw!r}', source)
    if kind is int and not float(raw).is_integer():
        raise ProfileError(name, f'must be a whole number, got {raw!r}', source)
    return kind(raw)


def _pid(params: Mapping[str, Any], prefix: str, source: str) -> PidGains:
    values = {}
    for key in ('kp', 'ki', 'kd', 'derivative_filter_hz'):
        name = f'{prefix}.{key}'
        if name not in params:
            raise ProfileError(name, 'is missing', source)
        value = _number(name, params[name], float, source)
        if key in ('kp', 'derivative_filter_hz'):
            _positive(name, value, source)
        else:
            _non_negative(name, value, source)
        values[key] = value
    return PidGains(**values)


def profile_from_parameters(params: Mapping[str, Any], source: str = '') -> RigProfile:
    """Validate a flat parameter dict and build a :class:`RigProfile`."""
    values: dict[str, Any] = {}
    for name, (kind, required, check, default) in _SCALARS.items():
        if name not in params:
            if required:
                raise ProfileError(name, 'is missing', source)
            values[name] = default
            continue
        value = _number(name, params[name], kind, source)
        if check == 'pos':
            _positive(name, value, source)
        elif check == 'nonneg':
            _non_negative(name, value, source)
        values[name] = value
    profile_name = params.get('profile_name', '')
    if not isinstance(profile_name, str) or not profile_name:
        raise ProfileError('profile_name', 'must be a non-empty string', source)
    direction = params.get('gravity_direction', [0.0, -1.0, 0.0])
    if (not isinstance(direction, (list, tuple)) or len(direction) != 3
            or any(isinstance(c, bool) or not isinstance(c, (int, float)) for c in direction)):
        raise ProfileError('gravity_direction', f'must be a list of 3 numbers, got {direction!r}', source)
    norm = math.sqrt(sum(c * c for c in direction))
    if not math.isfinite(norm) or abs(norm - 1.0) > 1e-6:
        raise ProfileError('gravity_direction', f'must be a unit vector, got {direction!r}', source)

    # Physical consistency: what no measurement could give.
    if values['sensor_a_m'] == values['bearing_a_m'] == 0.0:
        raise ProfileError('sensor_a_m', 'sensor and bearing cannot both sit at the centre', source)
    if values['inertia_polar_kgm2'] > 2.0 * values['inertia_radial_kgm2'] + 1e-12:
        raise ProfileError('inertia_polar_kgm2',
                           'exceeds 2 x inertia_radial_kgm2, impossible for a rigid body', source)
    nyquist = 0.5 * values['control_rate_hz']
    if values['amplifier_bandwidth_hz'] >= 10.0 * values['control_rate_hz']:
        raise ProfileError('amplifier_bandwidth_hz', 'is implausibly above the control rate', source)
    if values['rated_speed_hz'] >= nyquist:
        raise ProfileError('rated_speed_hz', f'must be below the Nyquist rate {nyquist} Hz', source)
    for gap, clearance in (('air_gap_m', 'backup_clearance_m'), ('axial_air_gap_m', 'axial_backup_clearance_m')):
        if values[gap] <= values[clearance]:
            raise ProfileError(gap, f'must exceed {clearance} = {values[clearance]!r} (the backup bearing keeps the '
                                    f'rotor off the magnet), got {values[gap]!r}', source)
    if values['backup_restitution'] > 1.0:
        raise ProfileError('backup_restitution', f'must be in (0, 1] (a contact cannot return more energy than it '
                                                 f'took), got {values["backup_restitution"]!r}', source)
    if values['adc_bits'] < 2 or values['adc_bits'] > 32:
        raise ProfileError('adc_bits', f'must be between 2 and 32, got {values["adc_bits"]}', source)

    radial_pid = _pid(params, 'pid', source)
    axial_pid = _pid(params, 'axial_pid', source)
    known = set(_SCALARS) | {'profile_name', 'description', 'gravity_direction'}
    extra = {k: v for k, v in params.items()
             if k not in known and not k.startswith(('pid.', 'axial_pid.'))}
    profile = RigProfile(
        name=profile_name, description=str(params.get('description', '')),
        gravity_direction=tuple(float(c) for c in direction),
        radial_pid=radial_pid, axial_pid=axial_pid, source_path=source, extra=extra, **values)
    from amb_common.angle_sensing import angle_sensor_of     # (it builds on this module)
    angle_sensor_of(profile)            # the declared angle sensor: refused here, at load, when it is wrong
    return profile


def family_parameters(defaults: Mapping[str, Any], profile: RigProfile, overrides: Mapping[str, Any] | None,
                      family: str, what: str) -> dict[str, Any]:
    """One plug-in family's parameters: its defaults, then the profile's values, then ``overrides``.

    Names are ``<family>.<name>``; an override may leave the prefix out.  An unknown name raises
    ValueError naming it (``what`` says whose parameter it is).
    """
    merged = dict(defaults)
    for key, value in profile.extra.items():
        if key in merged:
            merged[key] = value
    for key, value in (overrides or {}).items():
        full = key if key.startswith(family + '.') else f'{family}.{key}'
        if full not in merged:
            raise ValueError(f'unknown {what} parameter {key!r}')
        merged[full] = value
    return merged


def profile_parameter_names() -> set[str]:
    """Every parameter name a profile declares (its scalars, name, description, gravity and PID gains)."""
    gains = {f'{prefix}.{key}' for prefix in ('pid', 'axial_pid') for key in PidGains.__dataclass_fields__}
    return set(_SCALARS) | {'profile_name', 'description', 'gravity_direction'} | gains


def profile_to_parameters(profile: RigProfile) -> dict[str, Any]:
    """Inverse of :func:`profile_from_parameters` (flat dotted dict)."""
    flat: dict[str, Any] = {'profile_name': profile.name, 'description': profile.description,
                            'gravity_direction': list(profile.gravity_direction)}
    for name in _SCALARS:
        flat[name] = getattr(profile, name)
    for prefix, gains in (('pid', profile.radial_pid), ('axial_pid', profile.axial_pid)):
        for key, value in dataclasses.asdict(gains).items():
            flat[f'{prefix}.{key}'] = value
    flat.update(profile.extra)
    return flat


def profile_directory() -> str:
    """Where the shipped profiles live: ``$AMB_PROFILE_DIR``, else the one directory a package declares.

    The profile files are a plant package's data (the rigs it simulates); this layer names no package.  A
    package that ships profiles registers an ament index resource of type ``amb_profiles`` named after it
    (amb_plant: ``resource/amb_profiles/amb_plant``, installed by its setup.py) whose text is the profiles'
    directory relative to the package's share directory.  Exactly one package may declare one.  With
    colcon's ``--symlink-install`` (scripts/setup.sh) the installed profiles are links into the source tree:
    the look-up follows them, so a profile or truth file written there (calibrate_rig) is seen at once.  In a
    source checkout whose install space is not on AMENT_PREFIX_PATH the same declaration is read from the
    packages' source trees (``src/<package>/resource/amb_profiles/<package>``).  A ProfileError says why when
    there is none.
    """
    override = os.environ.get(PROFILE_DIR_ENV)
    if override:
        return override
    return _declared_profile_directory(os.environ.get('AMENT_PREFIX_PATH', ''))


@functools.lru_cache(maxsize=4)
def _declared_profile_directory(ament_prefix_path: str) -> str:
    try:
        from ament_index_python.resources import get_resource, get_resources
        providers = {package: os.path.join(prefix, 'share', package, get_resource(PROFILE_RESOURCE, package)[0].strip())
                     for package, prefix in get_resources(PROFILE_RESOURCE).items()}
    except (ImportError, OSError, LookupError):
        providers = {}
    where = f'ament index resource {PROFILE_RESOURCE!r}'
    if not providers:
        # a source checkout without its install space on AMENT_PREFIX_PATH (ROS-free tests, `-m "not ros"`):
        # the same declaration, read from the packages' source trees (their share dirs mirror them)
        source = os.path.normpath(os.path.join(os.path.dirname(os.path.realpath(__file__)), os.pardir, os.pardir))
        for marker in sorted(glob.glob(os.path.join(source, '*', 'resource', PROFILE_RESOURCE, '*'))):
            package_dir = os.path.dirname(os.path.dirname(os.path.dirname(marker)))
            with open(marker, encoding='utf-8') as stream:
                providers[os.path.basename(marker)] = os.path.join(package_dir, stream.read().strip())
        where += f' (none installed; {source}/*/resource/{PROFILE_RESOURCE})'
    if len(providers) != 1:
        found = f'packages {sorted(providers)} declare' if providers else 'no package declares'
        raise ProfileError('profile', f'{found} the profile directory ({where}); build and source env.sh, or set '
                                      f'${PROFILE_DIR_ENV}')
    (directory,) = providers.values()
    linked = sorted(f for f in glob.glob(os.path.join(directory, '*.yaml')) if os.path.islink(f))
    return os.path.dirname(os.path.realpath(linked[0])) if linked else directory


def resolve_profile_path(name_or_path: str) -> str:
    """A profile name (``thesis_compressor``) or a path to a YAML file -> the file's path."""
    if os.path.sep in name_or_path or name_or_path.endswith(('.yaml', '.yml')):
        return name_or_path
    path = os.path.join(profile_directory(), f'{name_or_path}.yaml')
    if not os.path.exists(path):
        available = sorted(f[:-5] for f in os.listdir(profile_directory()) if f.endswith('.yaml'))
        raise ProfileError('profile', f'unknown profile {name_or_path!r}; available: {available}')
    return path


def load_profile(name_or_path: str) -> RigProfile:
    """Load and validate a rig profile by name or path."""
    path = resolve_profile_path(name_or_path)
    return profile_from_parameters(read_parameter_file(path), source=path)
