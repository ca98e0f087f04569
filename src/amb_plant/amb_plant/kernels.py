"""Compiled per-step kernels of the plant simulator (numba).

These are the inner loops of :mod:`amb_plant.simulator`: one call measures, one call advances a step.
Both the node and the in-process loop call exactly these functions, so their floating-point results
are identical.  Loops are written out (no BLAS) because the matrices are tiny (15×15); ``fastmath`` is
off so results are reproducible.  ``NUMBA_DISABLE_JIT=1`` runs the same code as plain Python.
"""
from __future__ import annotations

import math

import numba
import numpy as np

_JIT = numba.njit(cache=True, fastmath=False, nogil=True)

# State layout (rotor_model): q = s[0:4] = [x, y, α, β], v = s[4:8], radial currents s[8:12], z = s[12],
# ż = s[13], i_z = s[14].


@_JIT
def measure_kernel(state, sensor_output, runout_amp, runout_phase, runout_order, angle, noise,
                   displacement_scale, current_scale, adc_min, adc_max, out_displacement, out_true,
                   out_current):
    """Fill the ADC readings for the current state (see simulator.measure)."""
    n_states = state.shape[0]
    for i in range(5):
        acc = 0.0
        for j in range(n_states):
            acc += sensor_output[i, j] * state[j]
        out_true[i] = acc
        seen = acc + noise[i]
        if i < 4:
            for k in range(runout_order.shape[0]):
                seen -= runout_amp[i, k] * math.cos(runout_order[k] * angle + runout_phase[i, k])
        counts = min(max(np.rint(seen * displacement_scale), adc_min), adc_max)
        out_displacement[i] = counts / displacement_scale
    for i, index in enumerate((8, 9, 10, 11, 14)):
        counts = min(max(np.rint(state[index] * current_scale), adc_min), adc_max)
        out_current[i] = counts / current_scale


@_JIT
def advance_kernel(state, ad0, bd0, ad1, bd1, blend, command, current_limit, gravity_q,
                   unbalance_force, unbalance_moment, angle_mid, omega_mid, alpha_mid,
                   backup_z, clearance, axial_clearance, contact_stiffness, contact_damping,
                   friction, work):
    """Advance one step in place; return a bitmask: bits 0-2 contact A, B, z; bits 3-7 saturation.

    ``unbalance_force``/``unbalance_moment`` are (re, im) of ΣU and Σz·U [kg m, kg m²];
    ``work`` is a scratch vector of length ≥ 10 (the held input w).
    """
    flags = 0
    for ch in range(5):
        c = command[ch]
        if c > current_limit:
            c = current_limit
            flags |= 1 << (3 + ch)
        elif c < -current_limit:
            c = -current_limit
            flags |= 1 << (3 + ch)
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
    q0 = gravity_q[0] + f_re
    q1 = gravity_q[1] + f_im
    q2 = gravity_q[2] - m_im
    q3 = gravity_q[3] + m_re
    q4 = gravity_q[4]
    for plane in range(2):
        z = backup_z[plane]
        x = state[0] + state[3] * z
        y = state[1] - state[2] * z
        r = math.sqrt(x * x + y * y)
        if r > clearance:
            flags |= 1 << plane
            nx = x / r
            ny = y / r
            vx = state[4] + state[7] * z
            vy = state[5] - state[6] * z
            normal = contact_stiffness * (r - clearance) + contact_damping * (vx * nx + vy * ny)
            if normal < 0.0:
                normal = 0.0
            fric = friction * normal if omega_mid > 0.0 else 0.0
            # friction on the rotor opposes its surface velocity (+θ direction: tangent (−ny, nx))
            fx = -normal * nx + fric * ny
            fy = -normal * ny - fric * nx
            q0 += fx
            q1 += fy
            q2 += -z * fy
            q3 += z * fx
    zpos = state[12]
    if abs(zpos) > axial_clearance:
        flags |= 4
        sign = 1.0 if zpos > 0.0 else -1.0
        normal = contact_stiffness * (abs(zpos) - axial_clearance) + contact_damping * state[13] * sign
        if normal < 0.0:
            normal = 0.0
        q4 += -sign * normal
    work[5] = q0
    work[6] = q1
    work[7] = q2
    work[8] = q3
    work[9] = q4
    n = state.shape[0]
    m = bd0.shape[1]
    new = np.empty(n)
    keep = 1.0 - blend
    for i in range(n):
        acc = 0.0
        if blend == 0.0:
            for j in range(n):
                acc += ad0[i, j] * state[j]
            for j in range(m):
                acc += bd0[i, j] * work[j]
        else:
            for j in range(n):
                acc += (keep * ad0[i, j] + blend * ad1[i, j]) * state[j]
            for j in range(m):
                acc += (keep * bd0[i, j] + blend * bd1[i, j]) * work[j]
        new[i] = acc
    for i in range(n):
        state[i] = new[i]
    return flags
