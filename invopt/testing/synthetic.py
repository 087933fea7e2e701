"""Ground truth for the inverse engine: systems, true rewards, closed-loop data.

Used by the tests and by ``bench/ioc.py``:

* :func:`random_system`: a random controllable mechanical system, state
  :math:`x = (q, p)` (n = 2 n_dof), :math:`\\dot q = M^{-1} p`,
  :math:`\\dot p = -S q - C M^{-1} p + B_0 F` (random stiffness S with a few slightly
  unstable modes, damping C, m random forces), kept when controllable and when the
  discounted-LQR closed loop is also stable undiscounted.
* :func:`true_weights`: diagonal weights log-uniform over three decades.
* :func:`closed_loop`: samples of the discounted-LQR closed loop with process
  noise (exact discretisation :math:`x_{k+1} = e^{A_{cl} dt} x_k + w_k`) and the
  logged forces :math:`F = -K x + k` plus force noise (a fraction of each
  channel's standard deviation).
* :func:`go2_srb_log`: the Go2 single rigid body (mass and inertia from the
  example-robot-data URDF via Pinocchio) at stance or trotting, as an
  :class:`invopt.log.Log` whose forces follow the Q-gradient policy
  :math:`F_i = H_F^{-1} B_i^T (g - G e_i)` of the true reward, with :math:`G`
  from the CARE linearised exactly as :class:`invopt.inverse.InverseLQR` does
  (mean stance lever arms, contact fractions, mean yaw), so that recovery is an
  exact oracle.
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache

import numpy as np

from invopt.errors import ConfigError, ShapeError
from invopt.lqr import care, controllability_rank
from invopt.models import MPC_STATE_NAMES, REF_PREFIX, SRBModel
from invopt.robot_data import ROBOT_JOINTS, URDF_LEGS, urdf_path
from invopt.rotations import GRAVITY, quat_from_rot, rot_from_rpy, skew

__all__ = [
    "GO2_JOINTS",
    "System",
    "closed_loop",
    "go2_srb",
    "go2_srb_log",
    "joint_log",
    "random_system",
    "true_weights",
]

GO2_JOINTS = ROBOT_JOINTS["go2"]
GO2_STAND = (0.0, 0.8, -1.5)  # rad per leg (hip, thigh, calf), a standing pose of the Go2 URDF


@dataclasses.dataclass(frozen=True, eq=False)
class System:
    """A linear system with its true reward and optimal policy.

    Attributes
    ----------
    A, B : ndarray
    H_X, H_F : ndarray
        True weights (diagonal).
    tau : float
        True discount time constant, s.
    P, K : ndarray
        CARE solution and gain, :math:`F = -K x`.
    """

    A: np.ndarray
    B: np.ndarray
    H_X: np.ndarray
    H_F: np.ndarray
    tau: float
    P: np.ndarray
    K: np.ndarray

    @property
    def weights(self) -> np.ndarray:
        """Diagonal weights, state then force."""
        return np.concatenate([np.diag(self.H_X), np.diag(self.H_F)])


def true_weights(k: int, rng: np.random.Generator, decades: float = 3.0) -> np.ndarray:
    """``k`` weights log-uniform over ``decades`` decades (geometric mean 1)."""
    return 10.0 ** rng.uniform(-decades / 2, decades / 2, k)


def random_system(n: int, m: int | None = None, tau: float = 0.5, seed: int = 0) -> System:
    """A random controllable mechanical system with n states and m forces (default n/2).

    Raises
    ------
    ShapeError
        If ``n`` is odd or ``m`` is not in [1, n/2].
    """
    if n % 2 or n < 2:
        raise ShapeError(f"expected an even state dimension n >= 2 (q and p), found {n}")
    dof = n // 2
    m = dof if m is None else m
    if not 1 <= m <= dof:
        raise ShapeError(f"expected 1 <= m <= n/2 = {dof} forces, found {m}")
    rng = np.random.default_rng(seed)
    for _ in range(100):
        Q = np.linalg.qr(rng.standard_normal((dof, dof)))[0]
        M = Q @ np.diag(10.0 ** rng.uniform(-0.5, 0.5, dof)) @ Q.T
        Minv = np.linalg.inv(M)
        W = rng.standard_normal((dof, dof))
        S = W @ W.T / dof - 0.1 * np.eye(dof)  # stiffness: mostly stable, a few soft modes
        C = 0.1 * np.eye(dof)
        A = np.block([[np.zeros((dof, dof)), Minv], [-S, -C @ Minv]])
        B = np.vstack([np.zeros((dof, m)), rng.standard_normal((dof, m))])
        if controllability_rank(A, B) != n:
            continue
        H_X = np.diag(true_weights(n, rng))
        H_F = np.diag(true_weights(m, rng))
        P, K = care(A, B, H_X, H_F, tau)
        if np.linalg.eigvals(A - B @ K).real.max() < -1e-3:  # the undiscounted loop is stable
            return System(A, B, H_X, H_F, tau, P, K)
    raise ShapeError(f"no stable random system found for n = {n}, m = {m}, tau = {tau}")


def _ar1(Phi: np.ndarray, w: np.ndarray) -> np.ndarray:
    """:math:`x_{k+1} = \\Phi x_k + w_k` from :math:`x_0 = w_0`, vectorised over modes."""
    from scipy.signal import lfilter

    lam, V = np.linalg.eig(Phi)
    if np.linalg.cond(V) > 1e8:  # defective: plain recursion
        x = np.empty_like(w)
        x[0] = w[0]
        for k in range(1, len(w)):
            x[k] = Phi @ x[k - 1] + w[k]
        return x
    u = np.linalg.solve(V, w.T.astype(complex))
    y = np.stack([lfilter([1.0], [1.0, -lk], uk) for lk, uk in zip(lam, u, strict=True)])
    return (V @ y).real.T


def closed_loop(
    system: System,
    n_samples: int,
    force_noise: float = 0.0,
    seed: int = 0,
    dt: float | None = None,
    offset: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closed-loop samples of the optimal policy with process noise.

    Parameters
    ----------
    system : System
    n_samples : int
    force_noise : float
        Standard deviation of the logged force noise, as a fraction of each
        force channel's standard deviation (0, 0.05, 0.2 in the benchmark).
    seed : int
    dt : float, optional
        Sample period (default: inverse median closed-loop eigenvalue modulus).
    offset : bool
        Add a random constant force offset ``k`` (the policy is affine).

    Returns
    -------
    x : ndarray (N, n)
    F : ndarray (N, m)
        Logged forces :math:`-K x + k + \\text{noise}`.
    F_true : ndarray (N, m)
        Noise-free forces.
    """
    rng = np.random.default_rng(seed)
    Acl = system.A - system.B @ system.K
    if dt is None:
        dt = 1.0 / float(np.median(np.abs(np.linalg.eigvals(Acl))))
    from scipy.linalg import expm

    w = rng.standard_normal((n_samples, len(Acl))) * np.sqrt(dt)
    x = _ar1(expm(Acl * dt), w)
    k = rng.standard_normal(system.K.shape[0]) if offset else np.zeros(system.K.shape[0])
    F_true = k - x @ system.K.T
    F = F_true + force_noise * F_true.std(0) * rng.standard_normal(F_true.shape)
    return x, F, F_true


@lru_cache(maxsize=1)
def go2_srb() -> tuple[SRBModel, np.ndarray, float]:
    """The Go2 single rigid body at a standing pose, from the example-robot-data URDF.

    Returns the model (mass, inertia about the CoM, CoM offset in the base
    frame), the feet relative to the CoM (4, 3) in MIT order FR, FL, HR, HL, and
    the CoM height above the feet, m.
    """
    import pinocchio as pin

    from invopt.errors import LogSchemaError

    path = str(urdf_path("go2"))
    model = pin.buildModelFromUrdf(path, pin.JointModelFreeFlyer())
    data = model.createData()
    q = pin.neutral(model)
    for leg in ("FL", "FR", "RL", "RR"):
        for j, val in zip(("hip", "thigh", "calf"), GO2_STAND, strict=True):
            q[model.joints[model.getJointId(f"{leg}_{j}_joint")].idx_q] = val
    pin.ccrba(model, data, q, np.zeros(model.nv))
    com = np.array(pin.centerOfMass(model, data, q))
    pin.updateFramePlacements(model, data)
    feet = (
        np.array(
            [
                data.oMf[model.getFrameId(f"{leg}_foot")].translation
                for leg in URDF_LEGS
            ]
        )
        - com
    )
    if not np.all(np.isfinite(feet)):
        raise LogSchemaError("Go2 URDF gave non-finite foot positions", column=None)
    srb = SRBModel(float(data.Ig.mass), np.array(data.Ig.inertia), com.copy())
    return srb, feet, float(-feet[:, 2].mean())


def go2_srb_log(
    n_samples: int,
    weights: np.ndarray | None = None,
    tau: float = 0.5,
    force_noise: float = 0.0,
    gait: str = "stand",
    seed: int = 0,
    dt: float = 0.002,
    noise_scale: float = 1.0,
):
    """A synthetic Go2 log whose forces follow a known reward's Q-gradient policy.

    Parameters
    ----------
    n_samples : int
    weights : ndarray (15,), optional
        True weights in reported coordinates (12 MPC state weights roll..vz, then
        fx, fy, fz); default log-uniform over three decades.
    tau : float
        True discount time constant, s.
    force_noise : float
        Logged force noise as a fraction of each stance force channel's std.
    gait : {"stand", "trot"}
        All feet in stance, or diagonal pairs alternating every 0.13 s.
    seed : int
    dt : float
        Sample period, s (500 Hz default).
    noise_scale : float
        Scale of the process noise.

    Returns
    -------
    log : invopt.log.Log
    truth : dict
        ``weights`` (15,), ``tau``, ``G`` (6, 12), ``names``.
    """

    from invopt.log import Log

    if gait not in ("stand", "trot"):
        raise ConfigError(f"gait must be 'stand' or 'trot', found {gait!r}")
    rng = np.random.default_rng(seed)
    srb, feet_rel, z0 = go2_srb()
    w = true_weights(15, rng) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (15,):
        raise ShapeError(f"expected (15,), found {w.shape} for the true weights")
    contact = np.ones((n_samples, 4), dtype=bool)
    if gait == "trot":
        phase = (np.arange(n_samples) * dt // 0.13).astype(int) % 2 == 0
        contact[:, [0, 3]] = phase[:, None]
        contact[:, [1, 2]] = ~phase[:, None]
    e = _srb_states(srb, feet_rel, contact, w, dt, noise_scale, rng)
    x_ref = np.array([0, 0, 0, 0, 0, z0, 0, 0, 0, 0, 0, 0], dtype=float)
    com = x_ref[3:6] + e[:, 3:6]
    feet_w = np.broadcast_to(feet_rel + x_ref[3:6], (n_samples, 4, 3))
    rho = np.concatenate([feet_w - com[:, None], np.ones((n_samples, 4, 1))], -1)
    rho *= contact[..., None]
    F, G = _srb_forces(srb, e, rho, contact, w, tau, 4.0 if gait == "stand" else 2.0)
    std = np.array([F[contact[:, f], f].std(0) for f in range(4)])
    F = (F + force_noise * std * rng.standard_normal(F.shape)) * contact[..., None]
    meta, fields = _srb_fields(srb, e, com, feet_w, contact, F, dt)
    meta = dataclasses.replace(
        meta, seed=seed, extra={"gait": gait, "tau": tau, "force_noise": force_noise}
    )
    ref = {
        REF_PREFIX + s: np.full(n_samples, v0) for s, v0 in zip(MPC_STATE_NAMES, x_ref, strict=True)
    }
    truth = {"weights": w, "tau": tau, "G": G, "names": (*MPC_STATE_NAMES, "fx", "fy", "fz")}
    return Log.from_arrays(meta, fields, extra=ref), truth


def _srb_states(srb, feet_rel, contact, w, dt, noise_scale, rng) -> np.ndarray:
    """Model-coordinate states of a stiff undiscounted LQR loop with process noise (the
    excitation only: the logged forces follow the true policy, see :func:`_srb_forces`)."""
    from scipy.linalg import expm

    lin0 = srb.linearise(feet_rel, contact.mean(0), 0.0)
    H_sim = lin0.T.T @ np.diag(w[:12] + np.array([10.0] * 6 + [1.0] * 6)) @ lin0.T
    _, K0 = care(lin0.A, lin0.B, H_sim, np.kron(np.eye(4), np.diag(w[12:])), None)
    # process noise per sqrt(10 ms): rad, m, N m s, N s
    scale = noise_scale * np.array(
        [0.002, 0.002, 0.002, 0.001, 0.001, 0.001, 0.005, 0.01, 0.005, 0.2, 0.2, 0.2]
    )
    noise = rng.standard_normal((len(contact), 12)) * scale * np.sqrt(dt / 0.01)
    return _ar1(expm((lin0.A - lin0.B @ K0) * dt), noise)


def _srb_forces(srb, e, rho, contact, w, tau, feet_in_stance):
    """Forces of the true reward's Q-gradient policy, :math:`F_f = H_3^{-1} B_f^T (g - G e)`,
    with :math:`G` from the CARE linearised exactly as the estimator does (the mean
    stance lever arms, contact fractions and yaw of these samples)."""
    from invopt.stats import SRBStats

    n = len(e)
    H3 = np.diag(w[12:])
    stats = SRBStats.zeros().update_samples(e, rho, np.zeros((n, 4, 3)), contact, e[:, 2])
    lin = srb.linearise(*stats.nominal())
    P, _ = care(lin.A, lin.B, lin.T.T @ np.diag(w[:12]) @ lin.T, np.kron(np.eye(4), H3), tau)
    G = P[6:]
    g = np.zeros(6)
    g[5] = w[14] * srb.mass * GRAVITY / feet_in_stance
    Bf = np.concatenate([skew(rho[..., :3]), np.broadcast_to(np.eye(3), (n, 4, 3, 3))], -2)
    F = np.einsum("ab,nfcb,nc->nfa", np.linalg.inv(H3), Bf, g - e @ G.T, optimize=True)
    return F * contact[..., None], G


def _srb_fields(srb, e, com, feet_w, contact, F, dt):
    """Log metadata and fields of SRB states ``e`` (model coordinates)."""
    from invopt.log import LogMeta

    n = len(e)
    R = rot_from_rpy(e[:, :3])
    I_w = R @ srb.inertia_body @ np.swapaxes(R, 1, 2)
    omega = np.linalg.solve(I_w, e[:, 6:9][..., None])[..., 0]
    v = e[:, 9:] / srb.mass
    off_w = R @ srb.com_offset_body
    meta = LogMeta(
        robot="go2",
        joint_names=GO2_JOINTS,
        controller="synthetic-srb-lqr",
        source_format="synthetic",
        mass=srb.mass,
        inertia_body=tuple(srb.inertia_body.ravel()),
        com_offset_body=tuple(srb.com_offset_body),
        commands_grf=True,
        control_hz=1.0 / dt,
    )
    zeros = np.zeros((n, 12))
    fields = {
        "t": np.arange(n) * dt,
        "base_pos": com - off_w,
        "base_quat": quat_from_rot(R),
        "base_lin_vel": v - np.cross(omega, off_w),
        "base_ang_vel": omega,
        "q": zeros + np.tile(GO2_STAND, 4),
        "dq": zeros,
        "tau": zeros,
        "foot_pos": feet_w,
        "contact": contact,
        "grf": F,
    }
    return meta, fields


def joint_log(
    pin_model,
    n_samples: int,
    q0: np.ndarray | None = None,
    tau: float = 0.5,
    force_noise: float = 0.0,
    seed: int = 0,
    batch_size: int = 65536,
):
    """A synthetic joint-space log of a fixed-base Pinocchio model under a known reward.

    The torques follow :math:`\\tau = k - K e` with :math:`e = (q - q_0, M(q_0)\\dot q)`
    and :math:`K` the discounted LQR gain of the joint-space linearisation at
    :math:`q_0` = the mean joint angles of the first ``batch_size`` rows (exactly
    the linearisation :class:`invopt.inverse.InverseLQR` uses), so recovery is an
    exact oracle. Returns the log and ``{"weights", "tau", "names"}``.
    """
    from scipy.linalg import expm

    from invopt.log import Log, LogMeta
    from invopt.models import JointModel

    rng = np.random.default_rng(seed)
    jm = JointModel.from_pinocchio(pin_model, q0)
    lm = jm.linearise()
    n, m = lm.n, lm.m
    w = true_weights(n + m, rng)
    H_F = np.diag(w[n:])
    H_sim = lm.T.T @ np.diag(w[:n] + 10.0) @ lm.T
    _, K_sim = care(lm.A, lm.B, H_sim, H_F, None)
    Acl = lm.A - lm.B @ K_sim
    dt = 1.0 / float(np.median(np.abs(np.linalg.eigvals(Acl))))
    e = _ar1(expm(Acl * dt), rng.standard_normal((n_samples, n)) * np.sqrt(dt) * 0.1)
    q = jm.q0 + e[:, :m]
    dq = e[:, m:] @ np.linalg.inv(jm.M).T
    jm2 = JointModel.from_pinocchio(pin_model, q[:batch_size].mean(0), jm.joint_names)
    lm2 = jm2.linearise()
    _, K = care(lm2.A, lm2.B, lm2.T.T @ np.diag(w[:n]) @ lm2.T, H_F, tau)
    e2, _ = jm2.samples(_frame(jm.joint_names, q, dq))
    torque = rng.standard_normal(m) - e2 @ K.T
    torque = torque + force_noise * torque.std(0) * rng.standard_normal(torque.shape)
    meta = LogMeta(
        robot="synthetic",
        joint_names=jm.joint_names,
        feet=(),
        controller="synthetic-joint-lqr",
        seed=seed,
        source_format="synthetic",
        extra={"tau": tau, "force_noise": force_noise},
    )
    N = n_samples
    fields = {
        "t": np.arange(N) * dt,
        "base_pos": np.zeros((N, 3)),
        "base_quat": np.tile([1.0, 0.0, 0.0, 0.0], (N, 1)),
        "base_lin_vel": np.zeros((N, 3)),
        "base_ang_vel": np.zeros((N, 3)),
        "q": q,
        "dq": dq,
        "tau": torque,
        "foot_pos": np.zeros((N, 0, 3)),
        "contact": np.zeros((N, 0), bool),
        "grf": np.zeros((N, 0, 3)),
    }
    return Log.from_arrays(meta, fields), {
        "weights": w,
        "tau": tau,
        "names": lm.state_names + lm.force_names,
    }


def _frame(joints, q, dq):
    import pandas as pd

    cols = {f"q.{j}": q[:, i] for i, j in enumerate(joints)}
    cols.update({f"dq.{j}": dq[:, i] for i, j in enumerate(joints)})
    cols.update({f"tau.{j}": np.zeros(len(q)) for j in joints})
    return pd.DataFrame(cols)
