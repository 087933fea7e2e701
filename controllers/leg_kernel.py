"""The legs' per-tick arithmetic of the locomotion stack, compiled with Numba.

For leg :math:`i` with base rotation :math:`R`, foot position :math:`p_i` and velocity
:math:`v_i` (world), leg Jacobian :math:`J_i` and the legs' gravity torques :math:`g`:

.. math::

    f_i = \\begin{cases}
        R\\, (-K_{d,st} R^T v_i) - f^{mpc}_i & \\text{stance} \\\\
        R\\, (K_p R^T (p_{d,i} - p_i) + K_d R^T (\\dot p_{d,i} - v_i)
              + \\Lambda_i R^T \\ddot p_{d,i}) & \\text{swing}
    \\end{cases}
    \\qquad
    \\tau_i = \\mathrm{clip}(J_i^T f_i + g_i, -\\tau_{max}, \\tau_{max})

with :math:`(p_{d,i}, \\dot p_{d,i})` the smoothstep swing of :mod:`controllers.swing`
(:func:`~controllers.swing.swing_trajectory` is the array form; the test suite holds
the two to each other), each leg with its own apex height and lift fraction.
The gains :math:`K` are diagonal in the body frame; :math:`\\Lambda_i` (body frame) is the
swing feedforward's inertia (:attr:`controllers.swing.SwingConfig.feedforward`; zero: none,
and the term is skipped).

Why compiled: the stack spends a control tick on a few legs and scalars, where each
NumPy call costs more than its arithmetic (about 18 us per tick in Python floats,
2 us here, ``bench/sim_mpc.py``). The expressions keep the operation order of the
Python-float implementation they replaced, so the closed loop is bit for bit the same.
Compiled once per machine (:func:`invopt.jit.compiled`: Numba's on-disk cache next to
this file, or in the user's cache directory when that is read-only).
"""

from __future__ import annotations

import numpy as np

from invopt.jit import compiled

__all__ = ["leg_torques"]


@compiled
def _clip01(x):
    """``x`` clipped to [0, 1]; NaN stays NaN (as Python's ``min(max(x, 0.0), 1.0)``)."""
    if x < 0.0:
        return 0.0
    if x > 1.0:
        return 1.0
    return x


@compiled
def leg_torques(R, p, v, J, f_mpc, stance, phase, p0, pf, T, h, lift, gains, g, leg_v,
                tau_max, inertia, f_out):
    """Joint torques of the four legs (module docstring) and the applied MPC forces.

    Parameters
    ----------
    R : ndarray (3, 3)
        Base-to-world rotation.
    p, v : ndarray (4, 3)
        Foot positions (m) and velocities (m/s), world.
    J : ndarray (4, 3, 3)
        Leg Jacobians ``d p[i] / d q_leg[i]``, world.
    f_mpc : ndarray (4, 3)
        The MPC's forces on the robot, N (read on stance legs only).
    stance : ndarray (4,) of bool
    phase : ndarray (4,)
        Swing phases in [0, 1] (read on swing legs only).
    p0, pf : ndarray (4, 3)
        Lift-off and touchdown points, m.
    T : float
        Swing duration (s, positive; not checked here).
    h : ndarray (4,)
        Apex heights above the lift-off points, m.
    lift : ndarray (4,)
        Fractions of the swings before the feet move in x, y (in [0, 1); 0: from the start).
    gains : ndarray (3, 3)
        Rows :math:`K_p`, :math:`K_d`, :math:`K_{d,st}` (body x, y, z).
    g : ndarray (nv,)
        Generalised gravity torques; ``g[leg_v[k]]`` is joint ``k``'s (canonical order).
    leg_v : ndarray (12,) of int
    tau_max : ndarray (12,)
        Motor torque limits, N m.
    inertia : ndarray (4, 3, 3) or (0, 3, 3)
        Swing feedforward inertias :math:`\\Lambda_i`, body frame, kg (empty: none).
    f_out : ndarray (4, 3)
        Filled with :math:`f_i`, the force each leg exerts at its foot, world, N (before the
        torque clip; read by contact detection, :mod:`controllers.contact`).

    Returns
    -------
    tau : ndarray (12,)
        Joint torques, N m, canonical order.
    grf : ndarray (4, 3)
        The MPC forces applied (zero on swing legs), N.
    """
    tau = np.empty(12)
    grf = np.zeros((4, 3))
    w = np.empty(3)
    acc = np.empty(3)
    for i in range(4):
        vx, vy, vz = v[i, 0], v[i, 1], v[i, 2]
        if stance[i]:
            for a in range(3):
                b = vx * R[0, a] + vy * R[1, a] + vz * R[2, a]  # R^T v
                w[a] = -b * gains[2, a]
                grf[i, a] = f_mpc[i, a]
        else:
            phi, li = phase[i], lift[i]
            x = _clip01((phi - li) / (1.0 - li))  # x, y: after the lift fraction
            s, ds = x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x)
            dx, dy, dz = pf[i, 0] - p0[i, 0], pf[i, 1] - p0[i, 1], pf[i, 2] - p0[i, 2]
            rate = ds / ((1.0 - li) * T)
            hi = h[i]
            if phi < 0.5:  # z rises by h from p0_z, then falls from p0_z + h to pf_z
                x = _clip01(2.0 * phi)
                base, span = p0[i, 2], hi
            else:
                x = _clip01(2.0 * phi - 1.0)
                base, span = p0[i, 2] + hi, dz - hi
            sz, dsz = x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x)
            ex = (p0[i, 0] + s * dx) - p[i, 0]
            ey = (p0[i, 1] + s * dy) - p[i, 1]
            ez = (base + sz * span) - p[i, 2]
            ux, uy, uz = rate * dx - vx, rate * dy - vy, 2.0 * dsz * span / T - vz
            for a in range(3):
                w[a] = ((ex * R[0, a] + ey * R[1, a] + ez * R[2, a]) * gains[0, a]
                        + (ux * R[0, a] + uy * R[1, a] + uz * R[2, a]) * gains[1, a])
            if inertia.shape[0]:  # feedforward: Lambda R^T a_d (smoothstep s'' = 6 - 12 u)
                u = _clip01((phi - li) / (1.0 - li))
                axy = (6.0 - 12.0 * u) / ((1.0 - li) * T) ** 2 if 0.0 < u < 1.0 else 0.0
                az = (6.0 - 12.0 * x) * 4.0 * span / (T * T) if 0.0 < x < 1.0 else 0.0
                for a in range(3):
                    acc[a] = axy * dx * R[0, a] + axy * dy * R[1, a] + az * R[2, a]
                for a in range(3):
                    w[a] += (inertia[i, a, 0] * acc[0] + inertia[i, a, 1] * acc[1]
                             + inertia[i, a, 2] * acc[2])
        fx = w[0] * R[0, 0] + w[1] * R[0, 1] + w[2] * R[0, 2] - grf[i, 0]  # R w - f
        fy = w[0] * R[1, 0] + w[1] * R[1, 1] + w[2] * R[1, 2] - grf[i, 1]
        fz = w[0] * R[2, 0] + w[1] * R[2, 1] + w[2] * R[2, 2] - grf[i, 2]
        f_out[i, 0], f_out[i, 1], f_out[i, 2] = fx, fy, fz
        for j in range(3):
            k = 3 * i + j
            t = g[leg_v[k]] + (J[i, 0, j] * fx + J[i, 1, j] * fy + J[i, 2, j] * fz)
            if t < -tau_max[k]:  # comparisons, not min/max: a NaN stays NaN (the harness
                t = -tau_max[k]  # refuses non-finite commands)
            elif t > tau_max[k]:
                t = tau_max[k]
            tau[k] = t
    return tau, grf
