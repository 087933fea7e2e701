"""The single-rigid-body reduction (:class:`SRBModel`; the theory in :mod:`invopt.models`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from invopt.errors import LogSchemaError, ShapeError
from invopt.log import LogMeta, field_columns
from invopt.rewards import Group
from invopt.robot_data import FEET, MPC_STATE_NAMES
from invopt.rotations import rot_z, skew

if TYPE_CHECKING:  # pandas loads on first use: the fit path streams Arrow batches
    import pandas as pd
from invopt.models.base import (
    CONTACT_PLAN_PREFIX,
    FORCE_AXES,
    MPC_PREFIX,
    REF_PREFIX,
    LinearModel,
    _Block,
)

__all__ = ["SRBModel", "SRBRows", "SRBSamples"]


def _rot_rows(q: np.ndarray) -> np.ndarray:
    """:func:`quat_to_rot` of quaternion rows (4, N): rotation entries (3, 3, N)."""
    w, x, y, z = q
    R = np.empty((3, 3, q.shape[1]))
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    R[0, 0], R[0, 1], R[0, 2] = 1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)
    R[1, 0], R[1, 1], R[1, 2] = 2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)
    R[2, 0], R[2, 1], R[2, 2] = 2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)
    return R


def _cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:math:`a \\times b` of vector rows (3, N)."""
    return np.stack(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


@dataclasses.dataclass(frozen=True, eq=False)
class SRBRows:
    """:class:`SRBSamples` of a batch stored by rows (the sample index last):
    ``e`` (12, N), ``rho`` (n_feet, 4, N), ``F`` (n_feet, 3, N), ``contact``
    (n_feet, N) bool, ``yaw`` (N,). What the streaming statistics consume."""

    e: np.ndarray
    rho: np.ndarray
    F: np.ndarray
    contact: np.ndarray
    yaw: np.ndarray

    def samples(self) -> SRBSamples:
        """The same arrays with the sample index first."""
        return SRBSamples(
            np.ascontiguousarray(self.e.T),
            np.ascontiguousarray(self.rho.transpose(2, 0, 1)),
            np.ascontiguousarray(self.F.transpose(2, 0, 1)),
            np.ascontiguousarray(self.contact.T),
            self.yaw,
        )


@dataclasses.dataclass(frozen=True, eq=False)
class SRBSamples:
    """Per-sample SRB quantities of a batch.

    Attributes
    ----------
    e : ndarray (N, 12)
        State error :math:`x - x_d` in model coordinates :math:`(\\Theta, r, L, P)`.
    rho : ndarray (N, 4, 4)
        :math:`c_f (r_f, 1)`: lever arm foot - CoM and a one, zero for swing feet.
    F : ndarray (N, 4, 3)
        Commanded ground-reaction forces, zero for swing feet.
    contact : ndarray (N, 4) bool
    yaw : ndarray (N,)
        Yaw of the state (not of the error), rad: the nominal linearisation yaw.
    """

    e: np.ndarray
    rho: np.ndarray
    F: np.ndarray
    contact: np.ndarray
    yaw: np.ndarray


@dataclasses.dataclass(frozen=True, eq=False)
class SRBModel:
    """Single-rigid-body reduction of a legged robot (see the module docstring).

    Attributes
    ----------
    mass : float
        kg.
    inertia_body : ndarray (3, 3)
        About the CoM, base frame, kg m^2.
    com_offset_body : ndarray (3,)
        CoM in the base frame, m.
    feet : tuple of str
        Foot names, in the log's order.
    """

    mass: float
    inertia_body: np.ndarray
    com_offset_body: np.ndarray
    feet: tuple[str, ...] = FEET

    @classmethod
    def from_meta(cls, meta: LogMeta) -> SRBModel:
        """Mass, inertia and CoM offset from the log's metadata.

        Raises
        ------
        LogSchemaError
            When ``mass`` or ``inertia_body`` is missing or not physical.
        """
        if meta.mass is None or not meta.mass > 0:
            raise LogSchemaError(
                f"the SRB model needs meta.mass > 0, found {meta.mass}; add the robot's "
                "total mass to the log metadata or use --model joint",
                column="mass",
            )
        if meta.inertia_body is None or len(meta.inertia_body) != 9:
            raise LogSchemaError(
                "the SRB model needs meta.inertia_body (9 values, row-major 3x3 about the CoM), "
                f"found {meta.inertia_body}; add it to the log metadata",
                column="inertia_body",
            )
        I_b = np.asarray(meta.inertia_body, dtype=float).reshape(3, 3)
        if np.linalg.eigvalsh(0.5 * (I_b + I_b.T)).min() <= 0:
            raise LogSchemaError(
                "meta.inertia_body is not positive definite; check its units (kg m^2) and order",
                column="inertia_body",
            )
        c = np.zeros(3) if meta.com_offset_body is None else np.asarray(meta.com_offset_body, float)
        return cls(float(meta.mass), I_b, c, tuple(meta.feet))

    # -- names and groups -----------------------------------------------------------
    @property
    def force_names(self) -> tuple[str, ...]:
        """``f.<foot>.{x,y,z}`` in foot order."""
        return tuple(f"f.{f}.{a}" for f in self.feet for a in "xyz")

    def groups(self) -> tuple[tuple[Group, ...], tuple[Group, ...]]:
        """Default state groups (orientation, position, angular and linear velocity)
        and the force group (x, y, z weights shared by the feet)."""
        names = ("orientation", "position", "angular_velocity", "linear_velocity")
        sg = tuple(
            Group(g, (tuple(range(3 * i, 3 * i + 3)),), MPC_STATE_NAMES[3 * i : 3 * i + 3])
            for i, g in enumerate(names)
        )
        copies = tuple(tuple(range(3 * f, 3 * f + 3)) for f in range(len(self.feet)))
        return sg, (Group("f", copies, FORCE_AXES),)

    def columns(self, frame_columns: Sequence[str] = ()) -> list[str]:
        """Log columns the model reads (reference columns when the log has them)."""
        meta = LogMeta(robot="", joint_names=(), feet=self.feet)
        cols = [
            "base_pos",
            "base_quat",
            "base_lin_vel",
            "base_ang_vel",
            "foot_pos",
            "contact",
            "grf",
        ]
        out = [c for f in cols for c in field_columns(f, meta)]
        for opt in ("com_pos", "com_vel"):
            extra = field_columns(opt, meta)
            if all(c in frame_columns for c in extra):
                out += extra
        ref = [REF_PREFIX + s for s in MPC_STATE_NAMES]
        if all(c in frame_columns for c in ref):
            out += ref
        plan = [CONTACT_PLAN_PREFIX + f for f in self.feet]
        if all(c in frame_columns for c in plan):
            out += plan
        mpc = self._mpc_columns()
        if all(c in frame_columns for c in mpc):
            out += mpc
        return out

    def _mpc_columns(self) -> list[str]:
        """The convex MPC's solve inputs (``controllers.convex_mpc`` log columns)."""
        p = MPC_PREFIX
        return (
            [f"{p}x0.{s}" for s in MPC_STATE_NAMES]
            + [f"{p}r.{f}.{a}" for f in self.feet for a in "xyz"]
            + [f"{p}contact.0.{f}" for f in self.feet]
            + [f"{p}inertia_w.{i}{j}" for i in range(3) for j in range(3)]
            + [f"{p}mass"]
        )

    def _mpc_rows(self, blk: _Block) -> SRBRows:
        """Samples from the MPC's own solve inputs: its state ``x0`` at the latest solve,
        the lever arms and the planned contact it used, its inertia and mass. The
        logged force is the first step of that solve's plan, held until the next
        solve, so it is a function of ``x0``, not of the current state."""
        p, nf = MPC_PREFIX, len(self.feet)
        x0 = blk([f"{p}x0.{s}" for s in MPC_STATE_NAMES])
        ref = blk([REF_PREFIX + s for s in MPC_STATE_NAMES])
        I_w = blk([f"{p}inertia_w.{i}{j}" for i in range(3) for j in range(3)]).reshape(3, 3, -1)
        mass = blk([f"{p}mass"])

        def momentum(x: np.ndarray) -> np.ndarray:
            L = (I_w * x[None, 6:9]).sum(1)
            return np.concatenate([x[:6], L, mass * x[9:]])

        e = momentum(x0) - momentum(ref)
        e[:3] = (e[:3] + np.pi) % (2 * np.pi) - np.pi
        contact = blk([f"{p}contact.0.{f}" for f in self.feet]) > 0.5
        r = blk([f"{p}r.{f}.{a}" for f in self.feet for a in "xyz"]).reshape(nf, 3, -1)
        return self._feet_rows(blk, e, r, contact, x0[2])

    def _feet_rows(self, blk: _Block, e, r: np.ndarray, contact: np.ndarray, yaw) -> SRBRows:
        """:math:`\\rho_f = c_f (r_f, 1)` and :math:`F_f = c_f \\, \\mathrm{grf}_f`, by rows."""
        nf, N = len(self.feet), contact.shape[1]
        rho = np.empty((nf, 4, N))
        np.multiply(r, contact[:, None], out=rho[:, :3])
        rho[:, 3] = contact
        meta = LogMeta(robot="", joint_names=(), feet=self.feet)
        F = blk(field_columns("grf", meta)).reshape(nf, 3, N) * contact[:, None]
        return SRBRows(e, rho, F, contact, yaw)

    # -- per-sample quantities ------------------------------------------------------
    def samples(self, frame: pd.DataFrame) -> SRBSamples:
        """State errors, lever arms and forces of a batch of log rows.

        A convex-MPC log (``ctrl.mpc.x0.*``, ``r.*``, ``contact.0.*``, ``inertia_w.*``,
        ``mass``) is read from the MPC's own solve inputs (:meth:`_mpc_rows`).
        Otherwise stance is the controller's contact plan (``ctrl.contact_plan.<foot>``)
        when the log has it (the commanded forces follow the plan, not the measured
        contact), else the ``contact`` flags.

        The reference is the MPC's (``ctrl.mpc.ref.0.<roll..vz>`` columns, the convex
        MPC's first-step reference) when the
        log has it, else zero (the fit's affine term then absorbs the set point).
        """
        return self.sample_rows(frame).samples()

    def sample_rows(self, frame) -> SRBRows:
        """:meth:`samples` by rows (sample index last; the streaming statistics' input).
        ``frame``: a DataFrame or a decoded Parquet batch of :mod:`invopt.streaming`."""
        meta = LogMeta(robot="", joint_names=(), feet=self.feet)
        blk = _Block(frame, self.columns(list(frame.columns)))
        if all(c in blk.idx for c in self._mpc_columns()):
            return self._mpc_rows(blk)
        R = _rot_rows(blk(field_columns("base_quat", meta)))
        Theta = np.stack(
            [
                np.arctan2(R[2, 1], R[2, 2]),
                -np.arcsin(np.clip(R[2, 0], -1.0, 1.0)),
                np.arctan2(R[1, 0], R[0, 0]),
            ]
        )
        off_w = (R * self.com_offset_body[None, :, None]).sum(1)
        w = blk(field_columns("base_ang_vel", meta))
        com_cols = field_columns("com_pos", meta)
        com = blk(com_cols) if all(c in blk.idx for c in com_cols) else None
        if com is None:
            com = blk(field_columns("base_pos", meta)) + off_w
        vcols = field_columns("com_vel", meta)
        if all(c in blk.idx for c in vcols):
            v = blk(vcols)
        else:
            v = blk(field_columns("base_lin_vel", meta)) + _cross_rows(w, off_w)

        def I_w(vec: np.ndarray) -> np.ndarray:  # R I_b R^T vec, without forming I_w
            body = self.inertia_body @ (R * vec[:, None]).sum(0)
            return (R * body[None]).sum(1)

        x = np.concatenate([Theta, com, I_w(w), self.mass * v])
        ref_cols = [REF_PREFIX + s for s in MPC_STATE_NAMES]
        if all(c in blk.idx for c in ref_cols):
            ref = blk(ref_cols)
            x -= np.concatenate([ref[:6], I_w(ref[6:9]), self.mass * ref[9:]])
            x[:3] = (x[:3] + np.pi) % (2 * np.pi) - np.pi
        plan = [CONTACT_PLAN_PREFIX + f for f in self.feet]
        if all(c in blk.idx for c in plan):  # commanded forces follow the planned stance
            contact = blk(plan) > 0.5
        else:
            contact = blk(field_columns("contact", meta)) > 0.5
        feet = blk(field_columns("foot_pos", meta)).reshape(len(self.feet), 3, -1)
        return self._feet_rows(blk, x, feet - com[None], contact, Theta[2])

    # -- linearisation --------------------------------------------------------------
    @staticmethod
    def J_axes() -> np.ndarray:
        """:math:`J_a` (3, 6, 4): :math:`b_{fa} = J_a (r_f, 1)`."""
        J = np.zeros((3, 6, 4))
        for a in range(3):
            e = np.eye(3)[a]
            J[a, :3, :3] = -skew(e)
            J[a, 3 + a, 3] = 1.0
        return J

    def B_momentum(self, r: np.ndarray, contact: np.ndarray | None = None) -> np.ndarray:
        """:math:`B_0 = [[r_1]_\\times \\dots; I \\dots]` (6, 3 n_feet), columns scaled by
        ``contact`` (flags or contact fractions)."""
        r = np.asarray(r, dtype=float)
        nf = len(self.feet)
        if r.shape != (nf, 3):
            raise ShapeError(f"expected ({nf}, 3), found {r.shape} for the lever arms r")
        c = np.ones(nf) if contact is None else np.asarray(contact, dtype=float)
        return np.vstack(
            [
                np.hstack([skew(ri) * ci for ri, ci in zip(r, c, strict=True)]),
                np.hstack([np.eye(3) * ci for ci in c]),
            ]
        )

    def linearise(
        self, r: np.ndarray, contact: np.ndarray | None = None, yaw: float = 0.0
    ) -> LinearModel:
        """The SRB linearised at zero roll and pitch and yaw ``yaw``.

        Parameters
        ----------
        r : ndarray (n_feet, 3)
            Nominal lever arms foot - CoM, world frame, m.
        contact : ndarray (n_feet,), optional
            Contact flags or average contact fractions (default all in stance).
        yaw : float
            Nominal yaw, rad.
        """
        Rz = rot_z(yaw)
        I_w = Rz @ self.inertia_body @ Rz.T
        I_w_inv = np.linalg.inv(I_w)
        A0 = np.zeros((6, 6))
        A0[:3, :3] = Rz.T @ I_w_inv
        A0[3:, 3:] = np.eye(3) / self.mass
        A = np.zeros((12, 12))
        A[:6, 6:] = A0
        B = np.zeros((12, 3 * len(self.feet)))
        B[6:] = self.B_momentum(r, contact)
        T = np.eye(12)
        T[6:9, 6:9] = I_w_inv
        T[9:, 9:] = np.eye(3) / self.mass
        sg, fg = self.groups()
        return LinearModel(A, B, T, MPC_STATE_NAMES, self.force_names, sg, fg, name="srb")
