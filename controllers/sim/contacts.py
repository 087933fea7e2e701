"""Foot contacts measured in MuJoCo: flags and contact forces on the robot (world frame).

Two equal readings (bit for bit on the Go2's flat, slope, stairs and rough runs): the feet's
MuJoCo contact sensors (:func:`controllers.robots.mjcf.build_mj_model`; MuJoCo computes them
at every physics step, the harness copies their 16 values with the tick's other MuJoCo
values and converts the run at its end, :meth:`FootContacts.from_sensor_rows`), and the
contact list walked in Python (:meth:`FootContacts.read`, for models without the sensors).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.robots.mjcf import foot_geom_name, foot_sensor_name

__all__ = ["FootContacts"]


class FootContacts:
    """Per-foot contact flag and force, from MuJoCo's active contacts.

    A foot is in contact when its sphere touches any geom that is not part of the
    robot (the floor or a terrain). Its contact force is the sum, over those
    contacts, of ``mj_contactForce`` (normal and friction, contact frame) rotated
    into the world frame, with the sign of the force the ground exerts on the foot.

    Parameters
    ----------
    model : mujoco.MjModel
        The world of :meth:`controllers.robots.Robot.mj_model`.
    feet : tuple of str
        Canonical foot names.
    """

    def __init__(self, model: Any, feet: tuple[str, ...]) -> None:
        import mujoco

        self._contact_force = mujoco.mj_contactForce
        foot_of_geom = np.full(model.ngeom, -1, dtype=int)
        for i, foot in enumerate(feet):
            foot_of_geom[model.geom(foot_geom_name(foot)).id] = i
        ground = model.body_rootid[model.geom_bodyid] == 0
        self._foot_of_geom = foot_of_geom.tolist()  # Python lists: ~4 lookups per tick
        self._ground = ground.tolist()
        self._f6 = np.zeros(6)
        self.sensors = self._sensor_block(model, feet)

    @staticmethod
    def _sensor_block(model: Any, feet: tuple[str, ...]) -> slice | None:
        """The ``sensordata`` entries of the feet's contact sensors, ``(found, fx, fy, fz)``
        per foot in the order of ``feet``, or ``None`` when the model lacks them."""
        try:
            ids = [model.sensor(foot_sensor_name(f)).id for f in feet]
        except KeyError:
            return None
        start = int(model.sensor_adr[ids[0]])
        if (model.sensor_adr[ids] != start + 4 * np.arange(len(feet))).any() or (
                model.sensor_dim[ids] != 4).any():
            return None
        return slice(start, start + 4 * len(feet))

    def sensor_view(self, data: Any) -> np.ndarray:
        """The feet's contact-sensor values in ``data`` (a view, 16 values; see
        :meth:`from_sensor_rows`). Requires :attr:`sensors`."""
        return data.sensordata[self.sensors]

    @staticmethod
    def from_sensor_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Flags ``(n, 4)`` and forces on the feet ``(n, 4, 3)``, N, world, of ``n`` recorded
        :meth:`sensor_view` rows ``(n, 16)``.

        A foot is in contact when its sensor found a contact; MuJoCo's net force is the
        force the foot exerts on the ground, so the force on the foot is its negative.
        """
        r = np.asarray(rows, float).reshape(len(rows), -1, 4)
        return r[:, :, 0] > 0, -r[:, :, 1:]

    def read(self, model: Any, data: Any) -> tuple[list[bool], list[float]]:
        """The flags (4 bools) and forces (12 floats, foot-major) of the current ``data``
        as Python lists (the harness keeps them and converts the whole run at its end)."""
        if data.ncon == 0:
            return [False] * 4, [0.0] * 12
        contact = data.contact
        frames, f6 = None, self._f6
        foot_of, ground = self._foot_of_geom, self._ground
        on, total = [False] * 4, [0.0] * 12
        for k, (a, b) in enumerate(contact.geom.tolist()):
            if foot_of[b] >= 0 and ground[a]:
                foot, sign = foot_of[b], 1.0
            elif foot_of[a] >= 0 and ground[b]:
                foot, sign = foot_of[a], -1.0
            else:
                continue
            if frames is None:
                frames = contact.frame.tolist()
            self._contact_force(model, data, k, f6)
            fn, ft1, ft2 = f6.tolist()[:3]
            n0, n1, n2, a0, a1, a2, b0, b1, b2 = frames[k]  # rows: normal, tangents
            on[foot] = True  # world force = frame^T f
            i = 3 * foot
            total[i] += sign * (fn * n0 + ft1 * a0 + ft2 * b0)
            total[i + 1] += sign * (fn * n1 + ft1 * a1 + ft2 * b1)
            total[i + 2] += sign * (fn * n2 + ft1 * a2 + ft2 * b2)
        return on, total
