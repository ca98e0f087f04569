"""Flexible rotor modes: the profile's modal extension and its generation from a shaft with ROSS.

The rigid rotor model (amb_common.rotor_model) stays the design model.  The simulated plant may add the
shaft's free-free bending modes to it by modal superposition (the free-free elastic modes are
M-orthogonal to the rigid-body ones, so adding them does not change the rigid part).  Per mode n, in
each of the x-z and y-z planes (identical shapes, gyroscopic coupling of the bending modes neglected:
ASSUMED, the bending modes lie well above the running speed):

    η̈_n + 2ζ_n·ω_n·η̇_n + ω_n²·η_n = Σ_p φ_n(z_p)·F(z_p),        x_elastic(z) = Σ_n φ_n(z)·η_n,

with mass-normalised shapes (φᵀ·M·φ = 1, so φ is in 1/√kg and η in m·√kg).  A profile carries, under
``modes.`` (flat ROS names, one list entry per mode)::

    modes.frequencies_hz: [...]          free-free bending frequency
    modes.damping_ratios: [...]          modal damping ζ (ASSUMED from material damping unless measured)
    modes.bearing_a: [...]               φ_n at the bearing planes (actuator)
    modes.bearing_b: [...]
    modes.sensor_a: [...]                φ_n at the sensor planes (non-collocated: spill-over)
    modes.sensor_b: [...]
    modes.correction_a: [...]            φ_n at the correction planes (unbalance excites the mode)
    modes.correction_b: [...]

:func:`shaft_modes` generates these values for a shaft description with ROSS (``ross-rotordynamics``):
ROSS assembles the Timoshenko beam mass and stiffness matrices of the free-free shaft; the x-z plane
DOFs (x, β per node) are solved here as a generalised eigenproblem so that the shapes at the planes are
exact node values, and the frequencies are checked against ROSS' own ``run_modal`` in the tests.
``python -m amb_plant.modal SHAFT.yaml PROFILE`` prints the ``modes:`` section for a profile.

ROSS 2.3.0 is the version that installs on this project's Python 3.11 (ROSS 3.x needs Python ≥ 3.13,
and the ROS 2 Jazzy wheels used here are cp311/cp312); it is imported only here, lazily, because its
import takes seconds and nothing else needs it.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
import scipy.linalg

from amb_common import cli
from amb_common.node_parameters import MODAL_KEYS, MODAL_PLANES, check_family_names
from amb_common.profiles import ProfileError, RigProfile, load_profile, load_yaml

PREFIX = 'modes.'
PLANES = MODAL_PLANES              # the key tables: amb_common.node_parameters
KNOWN = set(MODAL_KEYS)


@dataclass(frozen=True)
class FlexibleModes:
    """Mass-normalised free-free bending modes, their values at the rig's planes (see module docstring)."""

    frequencies_hz: np.ndarray
    damping_ratios: np.ndarray
    shapes: Mapping[str, np.ndarray]     # plane name (PLANES) -> φ_n at that plane [1/√kg], one per mode

    @property
    def count(self) -> int:
        return int(self.frequencies_hz.size)

    def to_parameters(self) -> dict[str, list[float]]:
        params = {PREFIX + 'frequencies_hz': [float(f) for f in self.frequencies_hz],
                  PREFIX + 'damping_ratios': [float(z) for z in self.damping_ratios]}
        params.update({PREFIX + p: [float(v) for v in self.shapes[p]] for p in PLANES})
        return params


def modes_from_parameters(params: Mapping[str, Any], profile: RigProfile | None = None,
                          source: str = '') -> FlexibleModes | None:
    """The ``modes.*`` parameters (validated), or None when the profile has no modal extension."""
    source = source or (profile.source_path if profile is not None else '')
    raw = {k[len(PREFIX):]: v for k, v in params.items() if k.startswith(PREFIX)}
    if not raw:
        return None
    check_family_names({PREFIX + key: value for key, value in raw.items()}, source=source)
    missing = sorted(KNOWN - set(raw))
    if missing:
        raise ProfileError(PREFIX + missing[0], 'is missing (a modal extension needs every plane)', source)

    def vector(key: str) -> np.ndarray:
        value = raw[key]
        if not isinstance(value, (list, tuple)) or any(isinstance(v, bool) or not isinstance(v, (int, float))
                                                       or not math.isfinite(v) for v in value):
            raise ProfileError(PREFIX + key, f'must be a list of finite numbers, got {value!r}', source)
        return np.array(value, dtype=float)

    freqs = vector('frequencies_hz')
    if freqs.size == 0 or np.any(freqs <= 0.0):
        raise ProfileError(PREFIX + 'frequencies_hz', f'must be a non-empty list of frequencies > 0, got {freqs}',
                           source)
    if profile is not None and np.any(freqs >= 2.0 * profile.control_rate_hz):
        raise ProfileError(PREFIX + 'frequencies_hz', 'modes far above the control loop do not need simulating '
                           '(and make the discretisation stiff)', source)
    damping = vector('damping_ratios')
    shapes = {p: vector(p) for p in PLANES}
    for key, values in (('damping_ratios', damping), *shapes.items()):
        if values.size != freqs.size:
            raise ProfileError(PREFIX + key, f'has {values.size} values for {freqs.size} modes', source)
    if np.any(damping < 0.0) or np.any(damping >= 1.0):
        raise ProfileError(PREFIX + 'damping_ratios', f'must be in [0, 1), got {damping}', source)
    return FlexibleModes(freqs, damping, shapes)


# ------------------------------------------------------------------------------ shaft -> modes
@dataclass(frozen=True)
class Shaft:
    """A shaft of cylindrical segments along z (from the A end), centred on the rotor's geometric centre."""

    segments: tuple[tuple[float, float, float], ...]    # (length_m, outer_diameter_m, inner_diameter_m)
    density_kg_m3: float
    young_pa: float
    shear_pa: float
    max_element_m: float = 0.01

    @property
    def length_m(self) -> float:
        return float(sum(s[0] for s in self.segments))

    @property
    def mass_kg(self) -> float:
        return float(sum(self.density_kg_m3 * math.pi / 4.0 * (d ** 2 - di ** 2) * length
                         for length, d, di in self.segments))


def shaft_from_mapping(doc: Mapping[str, Any], source: str = '') -> Shaft:
    """``{shaft: {material: {density_kg_m3, young_pa, shear_pa}, segments: [{length_m, outer_diameter_m,
    inner_diameter_m}], max_element_m}}`` -> :class:`Shaft` (validated, errors name the key)."""
    sh = doc.get('shaft') if isinstance(doc, Mapping) else None
    if not isinstance(sh, Mapping):
        raise ProfileError('shaft', 'top-level mapping "shaft" is missing', source)
    mat = sh.get('material', {})
    values = {}
    for key in ('density_kg_m3', 'young_pa', 'shear_pa'):
        v = mat.get(key) if isinstance(mat, Mapping) else None
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
            raise ProfileError(f'shaft.material.{key}', f'must be a number > 0, got {v!r}', source)
        values[key] = float(v)
    segments = []
    for n, seg in enumerate(sh.get('segments', []) or []):
        where = f'shaft.segments[{n}]'
        if not isinstance(seg, Mapping):
            raise ProfileError(where, 'must be {length_m, outer_diameter_m[, inner_diameter_m]}', source)
        length, d, di = seg.get('length_m'), seg.get('outer_diameter_m'), seg.get('inner_diameter_m', 0.0)
        for key, v in (('length_m', length), ('outer_diameter_m', d)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
                raise ProfileError(f'{where}.{key}', f'must be a number > 0, got {v!r}', source)
        if isinstance(di, bool) or not isinstance(di, (int, float)) or not 0 <= di < d:
            raise ProfileError(f'{where}.inner_diameter_m', f'must be in [0, outer_diameter_m), got {di!r}', source)
        segments.append((float(length), float(d), float(di)))
    if not segments:
        raise ProfileError('shaft.segments', 'needs at least one segment', source)
    max_el = sh.get('max_element_m', 0.01)
    if isinstance(max_el, bool) or not isinstance(max_el, (int, float)) or not max_el > 0:
        raise ProfileError('shaft.max_element_m', f'must be > 0, got {max_el!r}', source)
    return Shaft(tuple(segments), values['density_kg_m3'], values['young_pa'], values['shear_pa'], float(max_el))


def plane_positions(profile: RigProfile) -> dict[str, float]:
    """Signed axial position of every plane from the geometric centre (docs/CONVENTIONS.md: A side < 0)."""
    return {'bearing_a': -profile.bearing_a_m, 'bearing_b': profile.bearing_b_m,
            'sensor_a': -profile.sensor_a_m, 'sensor_b': profile.sensor_b_m,
            'correction_a': -profile.correction_plane_a_m, 'correction_b': profile.correction_plane_b_m}


def _element_edges(shaft: Shaft, planes_from_end: list[float]) -> np.ndarray:
    """Element boundaries from the A end: segment ends and every plane are nodes; elements ≤ max_element_m."""
    fixed = {0.0, shaft.length_m}
    position = 0.0
    for length, _, _ in shaft.segments:
        position += length
        fixed.add(round(position, 12))
    for p in planes_from_end:
        if not 0.0 <= p <= shaft.length_m:
            raise ProfileError('shaft.segments', f'a plane at {p:.4f} m from the A end lies outside the '
                               f'{shaft.length_m:.4f} m shaft', '')
        fixed.add(round(p, 12))
    edges = sorted(fixed)
    out = [edges[0]]
    for a, b in zip(edges[:-1], edges[1:]):
        pieces = max(1, int(math.ceil((b - a) / shaft.max_element_m - 1e-9)))
        out.extend(np.linspace(a, b, pieces + 1)[1:].tolist())
    return np.array(out)


def ross_rotor(shaft: Shaft, edges: np.ndarray):
    """The free-free ROSS rotor of ``shaft`` with nodes at ``edges`` (Timoshenko elements)."""
    import ross as rs   # lazily: seconds to import, only the modal generator needs it

    material = rs.Material(name='shaft_material', rho=shaft.density_kg_m3, E=shaft.young_pa, G_s=shaft.shear_pa)
    bounds = np.cumsum([0.0] + [s[0] for s in shaft.segments])
    elements = []
    for a, b in zip(edges[:-1], edges[1:]):
        mid = 0.5 * (a + b)
        seg = shaft.segments[min(int(np.searchsorted(bounds, mid) - 1), len(shaft.segments) - 1)]
        elements.append(rs.ShaftElement(L=float(b - a), idl=seg[2], odl=seg[1], material=material,
                                        shear_effects=True, rotary_inertia=True, gyroscopic=True))
    return rs.Rotor(elements, bearing_elements=[])


def shaft_modes(shaft: Shaft, profile: RigProfile, count: int = 2, damping_ratio: float = 0.005,
                max_frequency_hz: float | None = None) -> FlexibleModes:
    """The first ``count`` free-free bending modes of ``shaft`` at ``profile``'s planes (ROSS matrices)."""
    positions = plane_positions(profile)
    centre = 0.5 * shaft.length_m
    edges = _element_edges(shaft, [centre + z for z in positions.values()] + [centre])
    rotor = ross_rotor(shaft, edges)
    dof = rotor.number_dof
    lateral = np.array([[dof * k, dof * k + 4] for k in range(edges.size)]).ravel()   # x, β (x-z plane)
    m = np.asarray(rotor.M(0))[np.ix_(lateral, lateral)]
    k = np.asarray(rotor.K(0))[np.ix_(lateral, lateral)]
    eigvals, vectors = scipy.linalg.eigh(k, m)
    omega = np.sqrt(np.clip(eigvals, 0.0, None))
    # the two rigid-body modes (translation, tilt) have ω ≈ 0: keep the elastic ones
    elastic = np.flatnonzero(omega > 2.0 * math.pi * 1.0)[:count]
    if elastic.size < count:
        raise ProfileError('modes', f'the shaft model has only {elastic.size} bending modes')
    freqs = omega[elastic] / (2.0 * math.pi)
    if max_frequency_hz is not None and freqs[-1] > max_frequency_hz:
        raise ProfileError('modes', f'mode {count} at {freqs[-1]:.0f} Hz is above {max_frequency_hz:g} Hz')
    shapes = {}
    node_z = edges - centre
    for plane, z in positions.items():
        node = int(np.argmin(np.abs(node_z - z)))
        # eigh returns M-orthonormal vectors: φᵀMφ = 1 already; x of node `node` is entry 2·node
        shapes[plane] = vectors[2 * node, elastic].copy()
    # sign convention: positive at bearing A, so regenerated data compare directly
    sign = np.where(shapes['bearing_a'] < 0.0, -1.0, 1.0)
    shapes = {p: v * sign for p, v in shapes.items()}
    return FlexibleModes(freqs, np.full(count, float(damping_ratio)), shapes)


def ross_frequencies_hz(shaft: Shaft, profile: RigProfile, count: int) -> np.ndarray:
    """ROSS' own modal analysis of the same free-free shaft: its first ``count`` distinct bending frequencies."""
    positions = plane_positions(profile)
    centre = 0.5 * shaft.length_m
    rotor = ross_rotor(shaft, _element_edges(shaft, [centre + z for z in positions.values()] + [centre]))
    modal = rotor.run_modal(speed=0.0, num_modes=4 * count + 8)
    dof = rotor.number_dof
    n_dof = rotor.ndof
    freqs = []
    for j, wn in enumerate(modal.wn):
        f = float(wn) / (2.0 * math.pi)
        shape = np.abs(modal.evectors[:n_dof, j]).reshape(-1, dof)
        # bending moves x, y (and α, β); axial and torsional modes move z or θ only
        lateral = np.max(shape[:, [0, 1]])
        other = np.max(shape[:, [2, 5]]) * shaft.length_m
        if f > 1.0 and lateral > other and all(abs(f - g) > 1e-3 * f for g in freqs):
            freqs.append(f)
    return np.array(freqs[:count])


@cli.command('python -m amb_plant.modal', FileNotFoundError)
def main(argv=None) -> int:
    parser = cli.ArgumentParser(prog='python -m amb_plant.modal',
                                description='Free-free bending modes of a shaft (ROSS) as a profile "modes:" section')
    parser.add_argument('shaft', help='shaft YAML ({shaft: {material, segments}})')
    parser.add_argument('profile', help='profile name or path (its bearing, sensor and correction planes)')
    parser.add_argument('--count', type=cli.positive_int, default=2)
    parser.add_argument('--damping', type=cli.finite_float, default=0.005, help='modal damping ratio (ASSUMED)')
    args = parser.parse_args(argv)
    profile = load_profile(args.profile)
    shaft = shaft_from_mapping(load_yaml(args.shaft), args.shaft)
    if not 0.0 <= args.damping < 1.0:
        raise ProfileError('--damping', f'must be in [0, 1), got {args.damping}')
    modes = shaft_modes(shaft, profile, args.count, args.damping)
    print(f'# shaft {args.shaft}: {shaft.mass_kg:.3f} kg, {shaft.length_m:.3f} m (free-free, ROSS matrices)')
    print('modes:')
    for key, values in modes.to_parameters().items():
        print(f'  {key[len(PREFIX):]}: [{", ".join(f"{v:.6g}" for v in values)}]')
    return 0


if __name__ == '__main__':
    sys.exit(main())
