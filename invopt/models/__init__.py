"""Reduced models: the single rigid body (SRB) and the joint-space reduction.

Both have the mechanical form of theory.md sec. 1, state :math:`x = (q, p)`,

.. math::

    \\dot q = A(q)\\, p , \\qquad \\dot p = B(q)\\, F + F_{ext} ,

and linearise about a nominal state to :math:`\\dot x = \\bar A x + \\bar B F + d`.

**SRB.** :math:`q = (\\Theta, r)` (roll, pitch, yaw (ZYX); CoM position),
:math:`p = (L, P)` (angular and linear momentum, world frame),
:math:`A(q) = \\mathrm{blkdiag}(E(\\Theta)^{-1} I_w(q)^{-1}, I/m)` with
:math:`\\omega = E(\\Theta)\\dot\\Theta`, :math:`I_w = R I_b R^T`;
:math:`B(q) = [[r_1]_\\times \\dots [r_4]_\\times ; I \\dots I]` with
:math:`r_i` = foot - CoM (world), a swing foot's columns zero;
:math:`F_{ext} = (0, m g)`. The column of foot :math:`f`, axis :math:`a`, is
:math:`b_{fa} = J_a \\rho_f` with :math:`\\rho_f = (r_f, 1)` and
:math:`J_a = [[-[e_a]_\\times, 0], [0, e_a]]`, which is what makes the policy
regression's sufficient statistics small (see :mod:`invopt.stats`). Weights
are reported in the coordinates of an MPC's ``state_weights``,
:math:`z = T x = (\\Theta, r, \\omega, v)` with :math:`\\omega = I_w^{-1} L`,
:math:`v = P/m`, so a reported :math:`W` is :math:`H_X = T^T W T` internally
(a weight on :math:`v` is a weight on :math:`P` scaled by :math:`1/m^2`).
:math:`\\bar A = [[0, A_0], [0, 0]]` at zero roll and pitch and the mean yaw
(the CoM dependence of :math:`r_i` is not linearised, as in MIT's convex MPC).

**Joint space.** From a :class:`pinocchio.Model`: :math:`A = M(q_0)^{-1}`,
:math:`B = I`, :math:`F = \\tau`, :math:`F_{ext} = -g(q)`, linearised
:math:`\\bar A = [[0, M^{-1}], [-\\partial g/\\partial q, 0]]`; reported coordinates
:math:`(q, \\dot q)`. For a floating-base model the actuated-joint block is used
(fixed-base approximation).
"""

from invopt.models.base import (
    CONTACT_PLAN_PREFIX,
    FORCE_AXES,
    MPC_PREFIX,
    REF_PREFIX,
    LinearModel,
)
from invopt.models.joint import JointModel
from invopt.models.srb import SRBModel, SRBRows, SRBSamples
from invopt.robot_data import MPC_STATE_NAMES

__all__ = [
    "CONTACT_PLAN_PREFIX",
    "FORCE_AXES",
    "MPC_PREFIX",
    "MPC_STATE_NAMES",
    "REF_PREFIX",
    "JointModel",
    "LinearModel",
    "SRBModel",
    "SRBRows",
    "SRBSamples",
]
