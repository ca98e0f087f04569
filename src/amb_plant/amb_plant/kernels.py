"""Compiled per-step kernels of the plant simulator (numba).

These are the inner loops of :mod:`amb_plant.simulator`: one call measures, one or two calls advance a
step.  Both the node and the in-process loop call exactly these functions, so their floating-point
results are identical.  Loops are written out (no BLAS) because the matrices are tiny (15×15);
``fastmath`` is off so results are reproducible.  ``NUMBA_DISABLE_JIT=1`` runs the same code as plain
Python.

Backup-bearing contact (simulator docstring for the model) is integrated by :func:`contact_kernel`, only
for the steps where the rotor may touch: the step is split into ``n_sub`` sub-steps, each the exact ZOH
step of the linear model over h = T/n_sub plus a normal force N̄ held over the sub-step.  The law is Hertz
point contact (Harris & Kotzalas vol. 1 ch. 6 for K) with the damper of Tsuji, Tanaka & Ishida (1992),
N = K·δ^1.5 + η·δ^(1/4)·δ̇, δ the penetration: the δ^(1/4) gives one restitution at every impact speed
(simulator.hertz_damping_ratio) and no force jump at contact.  The held force is implicit in the sub-step's
end gap g⁺:

    N̄ = max(0, S + η·(S/K)^(1/6)·(g⁺ − g⁰)/h),   S = (U(g⁺) − U(g⁰))/(g⁺ − g⁰),   U(g) = (2/5)·K·max(g, 0)^2.5

with g⁺ = g_free + a·N̄ (a the gap per unit normal force through Γ_h), solved by Newton inside a bracket (the
tangent ∂S/∂g⁺ → 0.75·K·g^0.5, half the law's 1.5·K·g^0.5, as the discrete gradient weighs both ends); the two
radial planes (a force at one also moves the other through the tilt) by Gauss–Seidel sweeps.  S is the
discrete gradient of the Hertz energy: a held force does work N̄·(g⁰ − g⁺) exactly, so the spring part stores
and returns exactly ΔU (also when the contact starts or ends inside a sub-step, U being 0 off contact) and the
damper part removes η·(S/K)^(1/6)·(g⁺ − g⁰)²/h ≥ 0: no step can add energy, at any stiffness or sub-step, and
the force is never tensile (the max: the damper lets go when the rotor leaves faster than the race recovers).
The gaps are taken along the normal of the contact-free end position, so the race's curvature within a
sub-step can only lose energy (|x₀| − c ≥ n·x₀ − c).  Friction is then the force that would stop the
tangential slip at the end of the sub-step, projected onto the Coulomb limit |F_t| ≤ μ·N̄: it opposes the slip
and is never larger than what stops it, so it cannot pump energy into the whirl.
"""
from __future__ import annotations

import math

import numpy as np

from amb_common.jit import njit
from amb_common.rotor_model import CURRENT_INDICES


# State layout (rotor_model): q = s[0:4] = [x, y, α, β], v = s[4:8], radial currents s[8:12], z = s[12],
# ż = s[13], i_z = s[14].  Input w = [i_cmd (5), Q_x, Q_y, Q_α, Q_β, F_z].

# advance_kernel's return bits
CONTACT_BITS = 0b111            # bits 0-2: contact at plane A, B, axial (set by contact_kernel)
SATURATION_SHIFT = 3            # bits 3-7: command or coil current at the limit, channels xa..z
CONTACT_PENDING = 1 << 8        # the rotor may touch during this step: call contact_kernel
# guard_kernel's answers
GUARD_OK, GUARD_NON_FINITE, GUARD_RADIAL, GUARD_AXIAL = 0, 1, 2, 3


@njit
def measure_kernel(state, sensor_output, runout_amp, runout_phase, runout_order, angle, noise,
                   displacement_scale, current_scale, adc_min, adc_max, out_displacement, out_true,
                   out_current, out_true_current, shaped, sensor, filt_a, filt_bcd, filt_state, filt_scratch,
                   current_shaped, current_noisy, current_pole, current_state, rippled, ripple):
    """Fill the ADC readings for the current state (see simulator.measure).

    ``shaped`` False: the ideal sensor.  True: the sensor signal (displacement − runout) passes the
    anti-alias filter (state space A = ``filt_a``, [B, C, D] = ``filt_bcd``, one filter per channel,
    states ``filt_state[i]``; an empty filt_a means no filter), then the true gain ``sensor[0]`` and
    offset ``sensor[1]`` apply, then the noise adds.  ``filt_scratch`` (as long as the filter's order) is scratch
    space for the filter's new state (no allocation per call).

    ``current_shaped`` True: the current reading passes the current sensor's low-pass (pole ``current_pole``, 0 =
    none, states ``current_state``) and, with ``current_noisy``, gains the noise ``noise[5 + i]`` (the noise row
    then has 10 entries: displacement, current) before it is quantised (amb_plant.imperfections.CurrentSensor).
    ``rippled``: the hysteresis ripple ``ripple[0, i]`` (:func:`ripple_step`) adds to the coil current first.

    Returns a bitmask of the ADC channels at the end of their range: bits 0-4 displacement, 5-9 current.
    """
    clipped = 0
    n_states = state.shape[0]
    new = filt_scratch
    for i in range(5):      # the five sums first: independent chains of additions that run side by side
        acc = 0.0
        for j in range(n_states):
            acc += sensor_output[i, j] * state[j]
        out_true[i] = acc
    for i in range(5):
        acc = out_true[i]
        if not shaped:
            seen = acc + noise[i]
            if i < 4:
                for k in range(runout_order.shape[0]):
                    seen -= runout_amp[i, k] * math.cos(runout_order[k] * angle + runout_phase[i, k])
        else:
            signal = acc
            if i < 4:
                for k in range(runout_order.shape[0]):
                    signal -= runout_amp[i, k] * math.cos(runout_order[k] * angle + runout_phase[i, k])
            order = filt_a.shape[0]
            if order > 0:
                x = filt_state[i]
                out = filt_bcd[2 * order] * signal
                for r in range(order):
                    out += filt_bcd[order + r] * x[r]
                for r in range(order):
                    acc_f = filt_bcd[r] * signal
                    for c in range(order):
                        acc_f += filt_a[r, c] * x[c]
                    new[r] = acc_f
                for r in range(order):
                    x[r] = new[r]
                signal = out
            seen = sensor[0, i] * signal + sensor[1, i] + noise[i]
        raw = np.rint(seen * displacement_scale)
        if raw >= adc_max or raw <= adc_min or raw != raw:
            clipped |= 1 << i
        counts = min(max(raw, adc_min), adc_max)
        out_displacement[i] = counts / displacement_scale
    for i in range(5):
        current = state[CURRENT_INDICES[i]]
        out_true_current[i] = current
        if rippled:
            current = current + ripple[0, i]
        if current_shaped:
            if current_pole != 0.0:
                current = current_pole * current_state[i] + (1.0 - current_pole) * current
                current_state[i] = current
            if current_noisy:
                current = current + noise[5 + i]
        raw = np.rint(current * current_scale)
        if raw >= adc_max or raw <= adc_min or raw != raw:
            clipped |= 1 << (5 + i)
        counts = min(max(raw, adc_min), adc_max)
        out_current[i] = counts / current_scale
    return clipped


@njit
def _plane_xy(s, offset, z):
    """Radial (x, y) at axial position z of the positions (offset 0) or velocities (offset 4) in s."""
    return s[offset] + s[offset + 3] * z, s[offset + 1] - s[offset + 2] * z


@njit
def _linear_step(state, ad0, bd0, ad1, bd1, blend, work, out):
    """out = Ad·state + Bd·w, with (Ad, Bd) blended between two discretisations (simulator docstring).

    The matrices come TRANSPOSED (``ad0[j, i]`` = Ad0[i, j], C-contiguous; simulator._transposed).  Each out[i]
    sums its terms in the order j = 0, 1, … (state, then input); the loops run j outside and i inside over
    contiguous memory so that the n sums proceed side by side (vectorised) instead of as one chain of dependent
    additions: the same roundings, several times faster."""
    n = state.shape[0]
    m = bd0.shape[0]
    keep = 1.0 - blend
    for i in range(n):
        out[i] = 0.0
    if blend == 0.0:
        for j in range(n):
            x = state[j]
            for i in range(n):
                out[i] += ad0[j, i] * x
        for j in range(m):
            x = work[j]
            for i in range(n):
                out[i] += bd0[j, i] * x
    else:
        for j in range(n):
            x = state[j]
            for i in range(n):
                out[i] += (keep * ad0[j, i] + blend * ad1[j, i]) * x
        for j in range(m):
            x = work[j]
            for i in range(n):
                out[i] += (keep * bd0[j, i] + blend * bd1[j, i]) * x


@njit
def advance_kernel(state, ad0, bd0, ad1, bd1, blend, command, current_limit, gravity_q,
                   unbalance_force, unbalance_moment, angle_mid, omega_mid, alpha_mid,
                   backup_z, clearance, axial_clearance, period, work, free):
    """Advance one step in place when the rotor stays clear of the backup bearings.

    Fills ``work`` (length ≥ 10) with the held input w and ``free`` with the contact-free end state.
    Returns the saturation bits (``SATURATION_SHIFT``); with ``CONTACT_PENDING`` set the state is left
    unchanged and :func:`contact_kernel` must integrate the step.  ``unbalance_force``/``unbalance_moment``
    are (re, im) of ΣU and Σz·U [kg m, kg m²].
    """
    flags = 0
    for ch in range(5):
        c = command[ch]
        if c >= current_limit:
            c = current_limit
            flags |= 1 << (SATURATION_SHIFT + ch)
        elif c <= -current_limit:
            c = -current_limit
            flags |= 1 << (SATURATION_SHIFT + ch)
        if abs(state[CURRENT_INDICES[ch]]) >= current_limit:
            flags |= 1 << (SATURATION_SHIFT + ch)
        work[ch] = c
    # unbalance (simulator docstring): F = U·e^{jθ}·(Ω² − jΩ̇)
    ca = math.cos(angle_mid)
    sa = math.sin(angle_mid)
    rot_re = ca * omega_mid * omega_mid + sa * alpha_mid
    rot_im = sa * omega_mid * omega_mid - ca * alpha_mid
    f_re = unbalance_force[0] * rot_re - unbalance_force[1] * rot_im
    f_im = unbalance_force[0] * rot_im + unbalance_force[1] * rot_re
    m_re = unbalance_moment[0] * rot_re - unbalance_moment[1] * rot_im
    m_im = unbalance_moment[0] * rot_im + unbalance_moment[1] * rot_re
    work[5] = gravity_q[0] + f_re
    work[6] = gravity_q[1] + f_im
    work[7] = gravity_q[2] - m_im
    work[8] = gravity_q[3] + m_re
    work[9] = gravity_q[4]
    _linear_step(state, ad0, bd0, ad1, bd1, blend, work, free)
    # Could the rotor touch within the step?  A path with constant acceleration between the two ends
    # leaves the chord by at most T·|Δv|/8, so this bound catches a mid-step graze as well.
    for plane in range(2):
        z = backup_z[plane]
        x0, y0 = _plane_xy(state, 0, z)
        x1, y1 = _plane_xy(free, 0, z)
        vx0, vy0 = _plane_xy(state, 4, z)
        vx1, vy1 = _plane_xy(free, 4, z)
        reach = max(math.sqrt(x0 * x0 + y0 * y0), math.sqrt(x1 * x1 + y1 * y1)) + \
            0.125 * period * math.sqrt((vx1 - vx0) ** 2 + (vy1 - vy0) ** 2)
        if not reach <= clearance:     # also NaN: contact_kernel's guard reports it
            return flags | CONTACT_PENDING
    reach = max(abs(state[12]), abs(free[12])) + 0.125 * period * abs(free[13] - state[13])
    if not reach <= axial_clearance:
        return flags | CONTACT_PENDING
    for i in range(state.shape[0]):
        state[i] = free[i]
    return flags


@njit
def hertz_held_force(g0, g1, hertz, damping, substep):
    """(N̄, ∂N̄/∂g1) of the normal force held over a sub-step whose gap goes from g0 to g1 (module docstring).

    N̄ = max(0, S + η·(S/K)^(1/6)·(g1 − g0)/h), S = (U(g1) − U(g0))/(g1 − g0) the discrete gradient of the Hertz
    energy U(g) = (2/5)·K·max(g, 0)^2.5 (S = K·g^1.5 and (S/K)^(1/6) = g^(1/4) when g0 = g1), η the damping
    [N s/m^1.25].  Written in √g so that no difference of nearly equal numbers is formed."""
    if g0 <= 0.0 and g1 <= 0.0:
        return 0.0, 0.0
    if g0 > 0.0 and g1 > 0.0:
        a = math.sqrt(g0)
        b = math.sqrt(g1)
        ab = a + b
        spring = 0.4 * hertz * (b ** 4 + b ** 3 * a + b * b * a * a + b * a ** 3 + a ** 4) / ab
        slope = 0.2 * hertz * (3.0 * b ** 4 + 6.0 * b ** 3 * a + 4.0 * b * b * a * a + 2.0 * b * a ** 3) / (b * ab * ab)
    elif g1 > 0.0:                  # the contact starts inside the sub-step
        span = g1 - g0
        spring = 0.4 * hertz * g1 ** 2.5 / span
        slope = 0.4 * hertz * g1 ** 1.5 * (1.5 * g1 - 2.5 * g0) / (span * span)
    else:                           # it ends inside the sub-step
        span = g0 - g1
        spring = 0.4 * hertz * g0 ** 2.5 / span
        slope = 0.4 * hertz * g0 ** 2.5 / (span * span)
    if damping == 0.0:
        return spring, slope
    weight = (spring / hertz) ** (1.0 / 6.0)
    rate = (g1 - g0) / substep
    force = spring + damping * weight * rate
    if not force > 0.0:             # the damper never pulls: the rotor leaves faster than the race recovers
        return 0.0, 0.0
    return force, slope + damping * weight * (1.0 / substep + rate * slope / (6.0 * spring))


@njit
def _held_normal(g0, g_free, comp, hertz, damping, substep, guess):
    """The held force N ≥ 0 of one contact with N = N̄(g0, g_free + comp·N) (comp < 0: the gap per unit force).

    N − N̄(…) rises from ≤ 0 at N = 0 to ≥ 0 at N = N̄(g0, g_free), where N̄ does not fall as the gap grows:
    Newton inside that bracket from ``guess`` (the previous sub-step's force), bisecting when a step would leave
    it."""
    high, slope = hertz_held_force(g0, g_free, hertz, damping, substep)
    if high == 0.0:
        return 0.0
    low = 0.0
    force = min(max(guess, 0.0), high)
    for _iteration in range(100):
        held, slope = hertz_held_force(g0, g_free + comp * force, hertz, damping, substep)
        residual = force - held
        if residual == 0.0:
            return force
        if residual > 0.0:
            high = force
        else:
            low = force
        guess = force - residual / (1.0 - slope * comp)
        if not low <= guess <= high:
            guess = 0.5 * (low + high)
        if not abs(guess - force) > 1e-14 * high:
            return guess
        force = guess
    return force


@njit
def contact_kernel(state, ads0, bds0, ads1, bds1, blend, n_sub, work, backup_z, clearance, axial_clearance,
                   period, hertz, damping, friction, out_depth):
    """Integrate one step with backup-bearing contact in ``n_sub`` sub-steps (module docstring).

    (ads, bds) are the discretisations over T/n_sub, transposed (as _linear_step's), blended like the full step's;
    ``work`` is the held input of :func:`advance_kernel`; ``hertz`` K [N/m^1.5], ``damping`` η [N s/m^1.25] of
    :func:`hertz_held_force`.  Returns the contact bits (planes that carried load during the step) and puts the
    largest penetration of each plane (A, B, axial) [m] into ``out_depth``.
    """
    n = state.shape[0]
    m = bds0.shape[0]
    keep = 1.0 - blend
    substep = period / n_sub
    phi = np.empty((n, n))       # Φᵀ: phi[j, i] = Φ[i, j]
    gam = np.empty((n, m))       # Γ (not transposed)
    for j in range(n):
        for i in range(n):
            phi[j, i] = ads0[j, i] if blend == 0.0 else keep * ads0[j, i] + blend * ads1[j, i]
    for j in range(m):
        for i in range(n):
            gam[i, j] = bds0[j, i] if blend == 0.0 else keep * bds0[j, i] + blend * bds1[j, i]
    # state response to a unit force along x or y at each backup plane (Q = [F_x, F_y, −z·F_y, z·F_x])
    ex = np.empty((2, n))
    ey = np.empty((2, n))
    for plane in range(2):
        z = backup_z[plane]
        for i in range(n):
            ex[plane, i] = gam[i, 5] + z * gam[i, 8]
            ey[plane, i] = gam[i, 6] - z * gam[i, 7]
    pred = np.empty(n)
    resp = np.empty((2, n))
    normal = np.zeros(2)
    nx = np.zeros(2)
    ny = np.zeros(2)
    gap0 = np.zeros(2)
    gap_free = np.zeros(2)
    active = np.zeros(2, dtype=np.bool_)
    comp = np.zeros((2, 2))      # comp[p, q]: end gap at plane p per unit normal force at plane q
    flags = 0
    for k in range(3):
        out_depth[k] = 0.0
    for _ in range(n_sub):
        for i in range(n):          # pred = Φ·state + Γ·w, each row summed in order j (as _linear_step)
            pred[i] = 0.0
        for j in range(n):
            x = state[j]
            for i in range(n):
                pred[i] += phi[j, i] * x
        for j in range(m):
            x = work[j]
            for i in range(n):
                pred[i] += gam[i, j] * x
        # ---- radial: the normal of each plane is the direction of its contact-free end position; the gaps at the
        # sub-step's start and end are measured along it, so the held force does work N̄·(g⁰ − g⁺) exactly
        any_active = False
        for plane in range(2):
            z = backup_z[plane]
            x, y = _plane_xy(pred, 0, z)
            r = math.sqrt(x * x + y * y)
            x0, y0 = _plane_xy(state, 0, z)
            r0 = math.sqrt(x0 * x0 + y0 * y0)
            active[plane] = r > clearance or r0 > clearance
            if not active[plane]:
                normal[plane] = 0.0     # an active plane starts from the previous sub-step's force
            if active[plane]:
                any_active = True
                if r > 0.0:
                    nx[plane] = x / r
                    ny[plane] = y / r
                else:
                    nx[plane] = x0 / r0
                    ny[plane] = y0 / r0
                gap_free[plane] = x * nx[plane] + y * ny[plane] - clearance
                gap0[plane] = x0 * nx[plane] + y0 * ny[plane] - clearance
                for i in range(n):   # unit normal force, pushing the rotor back towards the centre
                    resp[plane, i] = -(nx[plane] * ex[plane, i] + ny[plane] * ey[plane, i])
        if any_active:
            for p in range(2):
                for q in range(2):
                    comp[p, q] = 0.0
                    if active[p] and active[q]:
                        px, py = _plane_xy(resp[q], 0, backup_z[p])
                        comp[p, q] = px * nx[p] + py * ny[p]
            # Gauss–Seidel over the planes of the one-plane solves (the other plane's force held): a force at one
            # plane moves the other less than itself (comp is a compliance: symmetric, positive on the diagonal)
            for _sweep in range(50):
                change = 0.0
                for p in range(2):
                    if not active[p]:
                        continue
                    q = 1 - p
                    force = _held_normal(gap0[p], gap_free[p] + comp[p, q] * normal[q], comp[p, p], hertz, damping,
                                         substep, normal[p])
                    change = max(change, abs(force - normal[p]))
                    normal[p] = force
                if not (active[0] and active[1]) or not change > 1e-13 * (normal[0] + normal[1]):
                    break
            for p in range(2):
                if normal[p] > 0.0:
                    flags |= 1 << p
                    for i in range(n):
                        pred[i] += normal[p] * resp[p, i]
            # ---- friction: the force that stops the tangential slip, limited to μ times the held normal force
            for p in range(2):
                if not normal[p] > 0.0 or friction == 0.0:
                    continue
                tx = -ny[p]
                ty = nx[p]
                z = backup_z[p]
                vx, vy = _plane_xy(pred, 4, z)
                slip = vx * tx + vy * ty
                for i in range(n):
                    resp[p, i] = tx * ex[p, i] + ty * ey[p, i]
                mvx, mvy = _plane_xy(resp[p], 4, z)
                tangential = -slip / (mvx * tx + mvy * ty)
                limit = friction * normal[p]
                tangential = min(max(tangential, -limit), limit)
                for i in range(n):
                    pred[i] += tangential * resp[p, i]
        # ---- axial, the same law along z (one unknown)
        if abs(pred[12]) > axial_clearance or abs(state[12]) > axial_clearance:
            sign = 1.0 if (pred[12] if pred[12] != 0.0 else state[12]) > 0.0 else -1.0
            start = sign * state[12] - axial_clearance
            free_gap = sign * pred[12] - axial_clearance
            push = _held_normal(start, free_gap, -gam[12, 9], hertz, damping, substep, 0.0)   # −sign·F_z pushes back
            if push > 0.0:
                flags |= 4
                for i in range(n):
                    pred[i] -= sign * push * gam[i, 9]
        for i in range(n):
            state[i] = pred[i]
        for plane in range(2):
            x, y = _plane_xy(state, 0, backup_z[plane])
            out_depth[plane] = max(out_depth[plane], math.sqrt(x * x + y * y) - clearance)
        out_depth[2] = max(out_depth[2], abs(state[12]) - axial_clearance)
    return flags


@njit
def guard_kernel(state, backup_z, air_gap, axial_air_gap):
    """GUARD_OK, or why the state cannot be a rotor inside its magnets (non-finite, radial, axial)."""
    for i in range(state.shape[0]):
        if not math.isfinite(state[i]):
            return GUARD_NON_FINITE
    for plane in range(2):
        x, y = _plane_xy(state, 0, backup_z[plane])
        if x * x + y * y >= air_gap * air_gap:
            return GUARD_RADIAL
    if abs(state[12]) >= axial_air_gap:
        return GUARD_AXIAL
    return GUARD_OK


@njit
def amplifier_step(i0, command, period, omega_a, inductance, resistance, supply):
    """Coil current after one step of the voltage-limited current loop, exactly (amb_plant.imperfections)."""
    return _amplifier_step(i0, command, period, omega_a, inductance, resistance, supply, 0.0,
                           math.exp(-omega_a * period))


@njit
def coil_step(i0, command, period, omega_a, inductance, resistance, supply, emf):
    """:func:`amplifier_step` with a back-EMF ``emf`` [V] held over the step: L·di/dt = sat(u) − R·i − e."""
    return _amplifier_step(i0, command, period, omega_a, inductance, resistance, supply, emf,
                           math.exp(-omega_a * period))


@njit
def _amplifier_step(i0, command, period, omega_a, inductance, resistance, supply, emf, decay):
    """:func:`coil_step` with ``decay`` = exp(−ω_a·period) given (the same for every channel and step).

    L·di/dt = sat(u) − R·i − e, u = L·ω_a·(c − i) + R·i decreasing in i: the bridge is saturated at +V_s below
    i_sw+ = (L·ω_a·c − V_s)/(L·ω_a − R), at −V_s above i_sw−, linear between, where the current relaxes with ω_a to
    c − e/(L·ω_a); saturated at v it relaxes with R/L to (v − e)/R (ramps at (v − e)/L if R = 0).  The right-hand
    side is continuous and does not increase with i, so i moves monotonically and crosses each switch point at
    most once: at most three exact exponential segments, each left where its demand reaches ±V_s."""
    lw = inductance * omega_a
    target = command - emf / lw     # the linear loop's end point (= command without EMF)
    demand = lw * (command - i0) + resistance * i0
    region = 0
    if demand > supply:
        region = 1
    elif demand < -supply:
        region = -1
    i = i0
    left = period
    for _segment in range(3):
        if region == 0:
            fall = decay if left == period else math.exp(-omega_a * left)
            end = target + (i - target) * fall
            if emf == 0.0:          # its demand ends at R·c, inside ±V_s (validated): it never saturates
                return end
            end_demand = lw * (command - end) + resistance * end
            if abs(end_demand) <= supply:
                return end
            # the demand crosses ±V_s on the way to the linear end point: saturated from there on
            region = 1 if end_demand > 0.0 else -1
            v = supply if region > 0 else -supply
            i_switch = (lw * command - v) / (lw - resistance)
            ratio = (i - target) / (i_switch - target)
            t_in = math.log(ratio) / omega_a if ratio > 1.0 else 0.0
            i = i_switch
            left = left - t_in
            continue
        v = supply if region > 0 else -supply
        drive = v - emf
        i_switch = (lw * command - v) / (lw - resistance)
        # it leaves saturation only if it moves towards its switch point (up at +V_s, down at −V_s); without EMF
        # always (i_∞ = ±V_s/R lies beyond any commanded current)
        if resistance > 0.0:
            rate = resistance / inductance
            i_inf = drive / resistance
            ratio = (i_switch - i_inf) / (i - i_inf)
            leaves = i_inf > i_switch if region > 0 else i_inf < i_switch
            t_switch = -math.log(ratio) / rate if leaves and ratio > 0.0 else math.inf
            if t_switch >= left:
                return i_inf + (i - i_inf) * math.exp(-rate * left)
        else:
            leaves = drive > 0.0 if region > 0 else drive < 0.0
            t_switch = (i_switch - i) * inductance / drive if leaves else math.inf
            if t_switch >= left:
                return i + drive / inductance * left
        i = i_switch
        left = left - t_switch
        region = 0
    return i


@njit
def ripple_step(ripple, ch, band, rise, fall, dt):
    """Advance channel ``ch``'s hysteresis ripple (``ripple[0]`` value, ``ripple[1]`` +1 rising / −1 falling)
    exactly over ``dt``: a triangle between ∓band/2 rising at ``rise`` and falling at ``fall`` [A/s] (both > 0),
    period band/rise + band/fall, advanced by its phase modulo the period (amb_plant.imperfections)."""
    half = 0.5 * band
    t_rise = band / rise
    cycle = t_rise + band / fall
    r = ripple[0, ch]
    if ripple[1, ch] >= 0.0:
        tau = (r + half) / rise
    else:
        tau = t_rise + (half - r) / fall
    tau = (tau + dt) % cycle
    if tau < t_rise:
        ripple[0, ch] = -half + rise * tau
        ripple[1, ch] = 1.0
    else:
        ripple[0, ch] = half - fall * (tau - t_rise)
        ripple[1, ch] = -1.0


@njit
def imperfection_kernel(state, command, amp, delay, fifo, fifo_pos, bearing_velocity, ripple, channel, tones, t_mid,
                        broadband, bearing_output, force_current, unbalance_planes, correction_shapes, motion, inputs,
                        out_command, work):
    """The plant's imperfections for one step, before :func:`advance_kernel` (amb_plant.imperfections).

    ``amp`` = [current_limit, T, ω_a, L, R, V_s, delayed (0/1), back-EMF (0/1), hysteresis band h (0: none)];
    ``delay`` rows (per channel) of
    the command latency τ = (d + f)·T: d, α (imperfections.command_delay_weights), f·T, T − f·T, e^{−ω_a·f·T},
    e^{−ω_a·(T − f·T)}; ``fifo`` (depth ≥ d + 2, 5) the last commands, the newest at row ``fifo_pos[0]``
    (advanced here when delayed); ``bearing_velocity`` (5, n) gives ẋ_b = C_b·A·s, the back-EMF k_i·ẋ_b of each
    channel is held over the step; ``ripple`` (2, 5) the hysteresis ripple (:func:`ripple_step`), advanced over the
    step from the averaged current's e_tot = R·ī + e + L·(i_end − i0)/T when h > 0; ``channel`` rows (per
    channel xa, xb, ya, yb, z): k_x, k_i, air gap g0 (0: linear force), bias current i0, force constant k;
    ``tones`` rows (frequency, amplitude, phase, channel) of the disturbance forces, ``broadband`` this step's
    random forces; ``motion`` = [θ, Ω, Ω̇] at t_mid; ``inputs`` = [first bearing-plane force input, first modal
    input] (−1: the model has none).  Fills:

    * ``out_command``: the command clipped to ±current_limit; when delayed, the amplifier sees the command of
      step k − d − 1 for f·T, then that of k − d; with L > 0 (or a delay) replaced by the constant command that
      makes the linear amplifier end the step where the voltage-limited (delayed, EMF-loaded) one does;
    * ``work[inputs[0]:+5]``: forces at the bearing planes held over the step: the nonlinear-force residual
      F(x_b, i_f) − k_x·x_b − k_i·i_f of each channel with g0 > 0, plus the disturbance forces;
    * ``work[inputs[1] + 2n + d]``: the unbalance's force on mode n in direction d (x, y):
      Σ_p φ_n(z_p)·F_p, F_p = U_p·e^{jθ}·(Ω² − jΩ̇) at correction plane p (``unbalance_planes`` (2, 2)
      holds (re, im) of U_A, U_B).
    Returns the saturation bits of the command (bits 3-7, as advance_kernel's).
    """
    current_limit = amp[0]
    period = amp[1]
    omega_a = amp[2]
    inductance = amp[3]
    delayed = amp[6] != 0.0
    emf_on = amp[7] != 0.0
    band = amp[8]
    n = state.shape[0]
    flags = 0
    decay = math.exp(-omega_a * period)
    coil = (8, 9, 10, 11, 14)
    depth = fifo.shape[0]
    head = fifo_pos[0]
    for ch in range(5):
        c = command[ch]
        if c > current_limit:
            c = current_limit
            flags |= 1 << (3 + ch)
        elif c < -current_limit:
            c = -current_limit
            flags |= 1 << (3 + ch)
        old = c
        first = 0.0                 # f·T: how long the older command still acts
        if delayed:
            fifo[head, ch] = c
            lag = int(delay[0, ch])
            c = fifo[(head - lag) % depth, ch]
            old = fifo[(head - lag - 1) % depth, ch]
            first = delay[2, ch]
        if inductance > 0.0:
            i0 = state[coil[ch]]
            emf = 0.0
            if emf_on:
                for j in range(n):
                    emf += bearing_velocity[ch, j] * state[j]
                emf *= channel[1, ch]
            if first > 0.0:
                i_mid = _amplifier_step(i0, old, first, omega_a, inductance, amp[4], amp[5], emf, delay[4, ch])
                i_end = _amplifier_step(i_mid, c, delay[3, ch], omega_a, inductance, amp[4], amp[5], emf,
                                        delay[5, ch])
            else:
                i_end = _amplifier_step(i0, c, period, omega_a, inductance, amp[4], amp[5], emf, decay)
            c = (i_end - i0 * decay) / (1.0 - decay)
            if band > 0.0:
                e_tot = amp[4] * 0.5 * (i0 + i_end) + emf + inductance * (i_end - i0) / period
                if abs(e_tot) < amp[5]:     # else the bridge sits on one rail all step: the ripple holds
                    ripple_step(ripple, ch, band, (amp[5] - e_tot) / inductance, (amp[5] + e_tot) / inductance,
                                period)
        elif first > 0.0:
            alpha = delay[1, ch]
            c = alpha * old + (1.0 - alpha) * c
        out_command[ch] = c
    if delayed:
        fifo_pos[0] = (head + 1) % depth
    force_input = inputs[0]
    if force_input < 0:
        return flags
    for ch in range(5):     # the bearing displacements first (independent sums side by side), parked in work
        if channel[2, ch] > 0.0:
            x = 0.0
            for j in range(n):
                x += bearing_output[ch, j] * state[j]
            work[force_input + ch] = x
    for ch in range(5):
        f = broadband[ch]
        for k in range(tones.shape[0]):
            if int(tones[k, 3]) == ch:
                f += tones[k, 1] * math.sin(2.0 * math.pi * tones[k, 0] * t_mid + tones[k, 2])
        g = channel[2, ch]
        if g > 0.0:
            x = work[force_input + ch]
            i_f = state[force_current[ch]]
            i0 = channel[3, ch]
            f += (channel[4, ch] * ((i0 + i_f) ** 2 / (g - x) ** 2 - (i0 - i_f) ** 2 / (g + x) ** 2)
                  - channel[0, ch] * x - channel[1, ch] * i_f)
        work[force_input + ch] = f
    n_modes = correction_shapes.shape[0]
    if n_modes > 0:
        modal_input = inputs[1]
        ca = math.cos(motion[0])
        sa = math.sin(motion[0])
        omega = motion[1]
        rot_re = ca * omega * omega + sa * motion[2]
        rot_im = sa * omega * omega - ca * motion[2]
        for mode in range(n_modes):
            fx = 0.0
            fy = 0.0
            for plane in range(2):
                u_re = unbalance_planes[plane, 0]
                u_im = unbalance_planes[plane, 1]
                fx += correction_shapes[mode, plane] * (u_re * rot_re - u_im * rot_im)
                fy += correction_shapes[mode, plane] * (u_re * rot_im + u_im * rot_re)
            work[modal_input + 2 * mode] = fx
            work[modal_input + 2 * mode + 1] = fy
    return flags


# ------------------------------------------------------------------------------ drive speed (one step)
# ``wander_params`` = [active (0/1), ripple_fraction, ripple_hz, ripple_phase_rad];
# ``wander_state`` = [Δθ at t_k, ε_j over the current step, Ω_s·ε at t_mid] (simulator._speed).
WANDER_ANGLE, WANDER_JITTER, WANDER_MID = 0, 1, 2


@njit
def drive_motion(times, angles, omegas, slopes, segment, t, into_step, wander_params, wander_state, out):
    """out ← (θ, Ω, Ω̇) of the drive at t: the piecewise-linear schedule (amb_common.disturbances.SpeedSchedule,
    angle integrated exactly), scaled by the steady error 1 + δ, plus ripple and jitter
    (amb_plant.imperfections.SpeedWander; wander_params = [on, ripple fraction, ripple Hz, ripple phase, δ]).

    ``segment[0]`` caches the schedule segment of the last call.  ``into_step`` > 0 (t = t_mid) also stores
    Ω_s·ε in ``wander_state[WANDER_MID]`` for :func:`wander_advance`.
    """
    j = segment[0]
    n = times.shape[0]
    if not (times[j] <= t and (j + 1 >= n or t < times[j + 1])):
        j = 0
        while j + 1 < n and times[j + 1] <= t:
            j += 1
        segment[0] = j
    tau = t - times[j]
    slope = slopes[j]
    omega = omegas[j]
    angle = angles[j] + omega * tau + 0.5 * slope * tau * tau
    omega = omega + slope * tau
    if wander_params[0] == 0.0:
        out[0] = angle
        out[1] = omega
        out[2] = slope
        return
    if wander_params[4] != 0.0:      # the drive's steady error δ: Ω_s·(1 + δ), its angle alike
        scale = 1.0 + wander_params[4]
        angle *= scale
        omega *= scale
        slope *= scale
    ripple = 0.0
    ripple_rate = 0.0
    if wander_params[1] != 0.0:
        w = 2.0 * math.pi * wander_params[2]
        arg = w * t + wander_params[3]
        ripple = wander_params[1] * math.sin(arg)
        ripple_rate = wander_params[1] * w * math.cos(arg)
    eps = ripple + wander_state[WANDER_JITTER]
    if into_step > 0.0:
        wander_state[WANDER_MID] = omega * eps
        angle += wander_state[WANDER_ANGLE] + into_step * omega * eps
    else:
        angle += wander_state[WANDER_ANGLE]
    out[0] = angle
    out[1] = omega * (1.0 + eps)
    out[2] = slope * (1.0 + eps) + omega * ripple_rate


@njit
def wander_advance(wander_state, period, jitter_decay, jitter_drive, jitter_draw, jittered):
    """Δθ(t_{k+1}) = Δθ(t_k) + T·Ω_s(t_mid)·ε(t_mid); with ``jittered`` the jitter's next (Ornstein-Uhlenbeck)
    step from the standard normal ``jitter_draw``."""
    wander_state[WANDER_ANGLE] += period * wander_state[WANDER_MID]
    if jittered:
        wander_state[WANDER_JITTER] = jitter_decay * wander_state[WANDER_JITTER] + jitter_drive * jitter_draw


@njit
def _impact_rate(u, v, ratio):
    """u'' of the impact in the contact's own units (simulator._impact_in_units_of_the_contact)."""
    depth = max(u, 0.0)
    return -depth ** 1.5 - ratio * depth ** 0.25 * v


@njit
def hertz_impact_kernel(ratio, dt):
    """(restitution, deepest u) of u'' = −u^1.5 − ζ·u^(1/4)·u', u(0) = 0, u'(0) = 1, until the force
    u^1.5 + ζ·u^(1/4)·u' vanishes; classical Runge–Kutta with step ``dt``, the events interpolated in their step."""
    u = 0.0
    v = 1.0
    deepest = 0.0
    for _ in range(int(100.0 / dt)):
        k1u, k1v = v, _impact_rate(u, v, ratio)
        k2u, k2v = v + 0.5 * dt * k1v, _impact_rate(u + 0.5 * dt * k1u, v + 0.5 * dt * k1v, ratio)
        k3u, k3v = v + 0.5 * dt * k2v, _impact_rate(u + 0.5 * dt * k2u, v + 0.5 * dt * k2v, ratio)
        k4u, k4v = v + dt * k3v, _impact_rate(u + dt * k3u, v + dt * k3v, ratio)
        u1 = u + dt / 6.0 * (k1u + 2.0 * k2u + 2.0 * k3u + k4u)
        v1 = v + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        if v > 0.0 >= v1:           # deepest: u' = 0, u'' ≈ constant over the step
            deepest = u + 0.5 * v * v / (v - v1) * dt
        leave0 = max(u, 0.0) ** 1.25 + ratio * v     # the force over u^(1/4)
        leave1 = max(u1, 0.0) ** 1.25 + ratio * v1
        if v1 < 0.0 and leave1 <= 0.0:
            share = leave0 / (leave0 - leave1)
            return -(v + share * (v1 - v)), deepest
        u = u1
        v = v1
    return math.nan, deepest
