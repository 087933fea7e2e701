"""The convex MPC's problem: the stance-reduced condensed QP and its logged columns.

Shared by the controller (:mod:`controllers.convex_mpc`, which solves it) and the
inverse KKT estimator (:mod:`invopt.inverse.kkt`, which recovers its weights from
logged solutions), so both use one definition.

With :math:`X = A_{qp} x_0 + B_{qp} U`, state weights
:math:`S = \\mathrm{blkdiag}(\\mathrm{diag}(Q, 0), \\dots)` (no weight on the gravity
state) and force weight :math:`\\alpha`, the MPC solves

.. math::

    \\min_U \\; (X - X_{ref})^T S (X - X_{ref}) + \\alpha \\lVert U \\rVert^2
    \\quad \\text{s.t.} \\quad |f_x|, |f_y| \\le \\mu f_z ,\\; 0 \\le f_z \\le f_{max}

over the force variables of the feet in stance at each step only (swing-foot
forces are zero and their columns are removed). In the solver's form
:math:`\\min \\tfrac12 U^T H U + g^T U`:

.. math::

    H = 2 (B_{qp}^T S B_{qp} + \\alpha I) ,\\qquad
    g = 2 B_{qp}^T S (A_{qp} x_0 - X_{ref}) ,

constant :math:`c = (A_{qp} x_0 - X_{ref})^T S (A_{qp} x_0 - X_{ref})`, so the
cost equals :math:`\\tfrac12 U^T H U + g^T U + c`. :math:`H` is formed from the block
structure of :math:`B_{qp}` (two 12 x 12 products, see ``_hessian``), not by the
:math:`13 N \\times n` product. Constraints: simple bounds
:math:`0 \\le f_z \\le f_{max}` and four pyramid rows :math:`C U \\le 0` per foot.
KKT (DAQP's sign convention, one multiplier per bound and row):
:math:`H U + g + \\lambda_b + C^T \\lambda_C = 0`, :math:`\\lambda \\ge 0` on active
upper bounds and rows, :math:`\\le 0` on active lower bounds.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping
from typing import Any

import numpy as np

from invopt.errors import ConfigError
from invopt.robot_data import FEET as LEGS
from invopt.robot_data import MPC_STATE_NAMES as STATE_NAMES
from invopt.srb import N_STATE, _toeplitz_index, condensed_srb_parts

__all__ = [
    "LEGS",
    "STATE_NAMES",
    "StanceQP",
    "build_qp",
    "logged_inputs",
    "plan_columns",
    "rebuild_qp",
]

_INF = 1e30


@dataclasses.dataclass
class StanceQP:
    """One MPC problem in condensed, stance-reduced form.

    Attributes
    ----------
    H, g, c : ndarray (n, n), ndarray (n,), float
        Cost :math:`\\tfrac12 U^T H U + g^T U + c`.
    C : ndarray (4 n_f, n)
        Friction-pyramid rows, :math:`C U \\le 0`.
    lb, ub : ndarray (n,)
        Variable bounds (:math:`\\pm 10^{30}` on tangential components).
    columns : ndarray (n,) of int
        Index of each variable in the full force vector ``(N, 4, 3)`` flattened.
    A_qp, B_qp : ndarray
        Condensed prediction matrices (full, 12 N columns; both ``None`` when built with
        ``build_qp(..., full=False)``).
    x0, X_ref : ndarray (13,), (N, 12)
        Initial state and reference.
    horizon : int
    """

    H: np.ndarray
    g: np.ndarray
    c: float
    C: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    columns: np.ndarray
    A_qp: np.ndarray | None
    B_qp: np.ndarray | None
    x0: np.ndarray
    X_ref: np.ndarray
    horizon: int
    # A_qp x0 and B_qp[:, columns] of build_qp, kept for predict (not part of the problem)
    _free: np.ndarray | None = dataclasses.field(default=None, repr=False, compare=False)
    _B_c: np.ndarray | None = dataclasses.field(default=None, repr=False, compare=False)

    @property
    def n(self) -> int:
        """Number of force variables."""
        return self.columns.size

    def expand(self, u: np.ndarray) -> np.ndarray:
        """Full plan ``(N, 4, 3)`` from the reduced variables (zeros on swing feet)."""
        full = np.zeros(self.horizon * 12)
        full[self.columns] = u
        return full.reshape(self.horizon, 4, 3)

    def predict(self, u: np.ndarray) -> np.ndarray:
        """Predicted states :math:`X`, shape ``(N, 13)``."""
        free = self._free if self._free is not None else self.A_qp @ self.x0
        B_c = self._B_c if self._B_c is not None else self.B_qp[:, self.columns]
        return (free + B_c @ u).reshape(self.horizon, N_STATE)

    def objective(self, u: np.ndarray) -> float:
        """Cost :math:`\\tfrac12 u^T H u + g^T u + c` (the MPC's full objective)."""
        return float(0.5 * u @ self.H @ u + self.g @ u + self.c)


def build_qp(
    x0: np.ndarray,
    X_ref: np.ndarray,
    contacts: np.ndarray,
    mass: float,
    inertia_w: np.ndarray,
    r: np.ndarray,
    yaw: float,
    dt: float,
    weights: np.ndarray,
    alpha: float,
    mu: float,
    f_max: float,
    full: bool = True,
) -> StanceQP:
    """Build the condensed stance-reduced QP (see the module docstring).

    Parameters
    ----------
    x0 : ndarray (13,)
        Initial state (MIT order, last entry the gravity state).
    X_ref : ndarray (N, 12)
        Reference of steps 1..N (without the gravity state).
    contacts : ndarray (N, 4) of bool
        Stance schedule.
    mass, inertia_w, r, yaw, dt
        SRB model pieces (:func:`invopt.srb.discrete_srb`).
    weights : ndarray (12,)
        Diagonal state weights :math:`Q`.
    alpha, mu, f_max : float
        Force weight, friction coefficient, normal-force limit (N).
    full : bool
        Form the problem with NumPy and keep the full :math:`A_{qp}`, :math:`B_{qp}`
        (``StanceQP.A_qp``, ``B_qp``); ``False``: the compiled build of
        :func:`invopt.mpc_qp_kernel.stance_qp` (the controller's solves, which need the
        stance columns only), ``A_qp`` and ``B_qp`` left ``None``.
    """
    X_ref = np.ascontiguousarray(X_ref, float)
    x0 = np.ascontiguousarray(x0, float)
    N = X_ref.shape[0]
    if not full:
        return _build_compiled(x0, X_ref, contacts, mass, inertia_w, r, yaw, dt, weights,
                               alpha, mu, f_max)
    A_qp, G, Q, P = condensed_srb_parts(mass, inertia_w, r, yaw, dt, N)
    key = np.asarray(contacts, bool).tobytes()
    cols = _stance_columns(key)
    sw = _sqrt_weights(np.asarray(weights, float).tobytes(), N)
    B_qp = G.reshape(-1)[_toeplitz_index(N)]
    B_c = B_qp[:, cols]
    ref = np.zeros((N, N_STATE))
    ref[:, :12] = X_ref
    free = A_qp @ x0
    e = sw * (free - ref.reshape(-1))
    n = cols.size
    H = _hessian(key, N, float(dt), sw[:6, None] * Q, sw[6:12, None] * P)
    H.flat[:: n + 1] += 2.0 * alpha
    g = 2.0 * B_c.T @ (sw * e)
    C, lb, ub = _constraints(n // 3, float(mu), float(f_max))
    qp = StanceQP(H, g, float(e @ e), C, lb, ub, cols, A_qp, B_qp, x0, X_ref, N)
    qp._free, qp._B_c = free, B_c
    return qp


def _build_compiled(x0: np.ndarray, X_ref: np.ndarray, contacts: np.ndarray, mass: float,
                    inertia_w: np.ndarray, r: np.ndarray, yaw: float, dt: float,
                    weights: np.ndarray, alpha: float, mu: float, f_max: float) -> StanceQP:
    """:func:`build_qp` with ``full=False``: cost and prediction by the compiled kernel."""
    from invopt.mpc_qp_kernel import stance_qp

    cols = _stance_columns(np.asarray(contacts, bool).tobytes())
    sw = _sqrt_weights(np.asarray(weights, float).tobytes(), 1)
    H, g, c, free, B_c = stance_qp(x0, X_ref, cols, float(mass),
                                   np.ascontiguousarray(inertia_w, float),
                                   np.ascontiguousarray(r, float), float(yaw), float(dt), sw,
                                   float(alpha))
    C, lb, ub = _constraints(cols.size // 3, float(mu), float(f_max))
    qp = StanceQP(H, g, c, C, lb, ub, cols, None, None, x0, X_ref, X_ref.shape[0])
    qp._free, qp._B_c = free, B_c
    return qp


def _hessian(contacts: bytes, N: int, dt: float, Qs: np.ndarray, Ps: np.ndarray) -> np.ndarray:
    """:math:`2 B_c^T S B_c` (n, n) from the block structure of :math:`B_{qp}`.

    With :math:`A_d^m B_d = P + c_m Q` (:func:`invopt.srb.condensed_srb_parts`), P and Q in
    disjoint rows (so :math:`P^T S Q = 0`), the block of steps :math:`(j, l)` is

    .. math::

        \\sum_{k \\ge \\max(j, l)}^{N-1} (A_d^{k-j} B_d)^T S (A_d^{k-l} B_d)
        = (N - \\max(j, l))\\, P^T S P
        + \\Big(\\sum_{k \\ge \\max(j, l)} c_{k-j} c_{k-l}\\Big) Q^T S Q ,

    two (12, 12) products and a gather to the stance columns instead of the (13 N, n)
    product. ``Qs``, ``Ps``: Q and P with their rows scaled by :math:`\\sqrt{S}`.
    """
    index, steps, coupling = _hessian_layout(contacts, N, dt)
    H = steps * (Ps.T @ Ps).reshape(-1)[index]
    H += coupling * (Qs.T @ Qs).reshape(-1)[index]
    H *= 2.0
    return H


@functools.lru_cache(maxsize=1024)
def _hessian_layout(contacts: bytes, N: int, dt: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For the stance columns of ``contacts``: the flat (12, 12) index of each pair of their
    force components, :math:`N - \\max(j, l)` and :math:`\\sum_{k \\ge \\max(j, l)}
    c_{k-j} c_{k-l}` of their steps, each (n, n); shared, never modified."""
    cols = _stance_columns(contacts)
    step, comp = cols // 12, cols % 12
    index = comp[:, None] * 12 + comp[None, :]
    top = np.maximum(step[:, None], step[None, :])
    c = (np.arange(N) + 0.5) * (dt * dt)  # c_m, m = 0..N-1
    k = np.arange(N)
    lag = k[None, :] - np.arange(N)[:, None]  # lag[j, k] = k - j
    ck = np.where(lag >= 0, c[np.clip(lag, 0, N - 1)], 0.0)  # c_{k-j}, 0 for k < j
    coupling_steps = ck @ ck.T  # [j, l] = sum_k c_{k-j} c_{k-l} over k >= max(j, l)
    out = (index, (N - top).astype(float), coupling_steps[step[:, None], step[None, :]])
    for a in out:
        a.flags.writeable = False
    return out


@functools.lru_cache(maxsize=4096)
def _stance_columns(contacts: bytes) -> np.ndarray:
    """Indices of the stance feet's force variables in the flattened ``(N, 4, 3)`` forces
    (``contacts``: the bool schedule's bytes, row-major); shared, never modified."""
    cols = np.flatnonzero(np.repeat(np.frombuffer(contacts, dtype=bool), 3))
    cols.flags.writeable = False
    return cols


@functools.lru_cache(maxsize=64)
def _sqrt_weights(weights: bytes, horizon: int) -> np.ndarray:
    """:math:`\\sqrt{\\mathrm{diag}(S)}` over the horizon (0 on the gravity state); shared."""
    sw = np.sqrt(np.tile(np.append(np.frombuffer(weights, dtype=float), 0.0), horizon))
    sw.flags.writeable = False
    return sw


@functools.lru_cache(maxsize=256)
def _constraints(n_f: int, mu: float, f_max: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    pyramid = np.array([[1.0, 0, -mu], [-1.0, 0, -mu], [0, 1.0, -mu], [0, -1.0, -mu]])
    out = (np.kron(np.eye(n_f), pyramid), np.tile([-_INF, -_INF, 0.0], n_f),
           np.tile([_INF, _INF, f_max], n_f))
    for a in out:
        a.flags.writeable = False
    return out  # shared between calls (read-only)


def plan_columns(horizon: int) -> list[str]:
    """Names of the per-solve ``ctrl.mpc.`` columns.

    In the order of :meth:`controllers.convex_mpc.ConvexMPC.plan_values`.
    """
    p = "ctrl.mpc."
    cols = [f"{p}ref.{k}.{s}" for k in range(horizon) for s in STATE_NAMES]
    cols += [f"{p}pred.{k}.{s}" for k in range(horizon) for s in STATE_NAMES]
    cols += [f"{p}force.{k}.{leg}.{a}" for k in range(horizon) for leg in LEGS for a in "xyz"]
    cols += [f"{p}contact.{k}.{leg}" for k in range(horizon) for leg in LEGS]
    cols += [f"{p}x0.{s}" for s in (*STATE_NAMES, "g")]
    cols += [f"{p}r.{leg}.{a}" for leg in LEGS for a in "xyz"]
    cols += [f"{p}inertia_w.{i}{j}" for i in range(3) for j in range(3)]
    cols += [f"{p}{s}" for s in ("yaw", "dt", "mass", "mu", "f_max", "solve_time", "status",
                                 "fallback", "fallback_count", "solve_index")]
    return cols


def logged_inputs(row: Mapping[str, float], horizon: int = 10) -> dict[str, Any]:
    """The model pieces of a logged solve: keyword arguments of
    :func:`build_qp` except ``weights`` and ``alpha``.

    Parameters
    ----------
    row : mapping
        One log row (e.g. ``log.frame.iloc[i]``) with the ``ctrl.mpc.`` columns.
    horizon : int
        The MPC horizon of the log.

    Raises
    ------
    ConfigError
        If a ``ctrl.mpc.`` column is missing.
    """
    p = "ctrl.mpc."
    names = plan_columns(horizon)
    missing = [n for n in names if n not in row]
    if missing:
        raise ConfigError(
            f"log row lacks MPC column {missing[0]!r}; rebuilding the QP needs a log written "
            "by the mpc or leg-utility controller (ctrl.mpc.* columns)", key=missing[0])
    values = dict(zip(names, np.array([row[n] for n in names], float).tolist(), strict=True))

    def get(cols: list[str]) -> np.ndarray:
        return np.array([values[c] for c in cols])

    X_ref = get([f"{p}ref.{k}.{s}" for k in range(horizon) for s in STATE_NAMES])
    contacts = get([f"{p}contact.{k}.{leg}" for k in range(horizon) for leg in LEGS]) > 0.5
    yaw, dt, mass, mu, f_max = get([p + s for s in ("yaw", "dt", "mass", "mu", "f_max")])
    return {
        "x0": get([f"{p}x0.{s}" for s in (*STATE_NAMES, "g")]),
        "X_ref": X_ref.reshape(horizon, 12),
        "contacts": contacts.reshape(horizon, 4),
        "mass": float(mass),
        "inertia_w": get([f"{p}inertia_w.{i}{j}" for i in range(3) for j in range(3)]
                         ).reshape(3, 3),
        "r": get([f"{p}r.{leg}.{a}" for leg in LEGS for a in "xyz"]).reshape(4, 3),
        "yaw": float(yaw), "dt": float(dt), "mu": float(mu), "f_max": float(f_max),
    }


def rebuild_qp(row: Mapping[str, float], state_weights: np.ndarray, force_weight: float,
               horizon: int = 10):
    """The exact :class:`StanceQP` of a logged solve.

    Parameters
    ----------
    row : mapping
        One log row with the ``ctrl.mpc.`` columns (see :func:`logged_inputs`).
    state_weights, force_weight
        Weights to build the cost with (the logged config's, or candidates).
    horizon : int
        The MPC horizon of the log.

    Raises
    ------
    ConfigError
        If a ``ctrl.mpc.`` column is missing.
    """
    return build_qp(**logged_inputs(row, horizon), weights=np.asarray(state_weights, float),
                    alpha=float(force_weight))
