"""Foot contacts measured in MuJoCo: flags and contact forces on the robot (world frame)."""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.robots.mjcf import foot_geom_name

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

        self._mujoco = mujoco
        self._foot_of_geom = np.full(model.ngeom, -1, dtype=int)
        for i, foot in enumerate(feet):
            self._foot_of_geom[model.geom(foot_geom_name(foot)).id] = i
        self._ground = model.body_rootid[model.geom_bodyid] == 0
        self._f6 = np.zeros(6)

    def measure(self, model: Any, data: Any, flags: np.ndarray, forces: np.ndarray) -> None:
        """Fill ``flags`` (4,) bool and ``forces`` (4, 3) N for the current ``data``."""
        flags[:] = False
        forces[:] = 0.0
        ncon = data.ncon
        if ncon == 0:
            return
        contact = data.contact
        g1, g2 = contact.geom1, contact.geom2
        frames = contact.frame
        for k in range(ncon):
            a, b = g1[k], g2[k]
            if self._foot_of_geom[b] >= 0 and self._ground[a]:
                foot, sign = self._foot_of_geom[b], 1.0
            elif self._foot_of_geom[a] >= 0 and self._ground[b]:
                foot, sign = self._foot_of_geom[a], -1.0
            else:
                continue
            self._mujoco.mj_contactForce(model, data, k, self._f6)
            flags[foot] = True
            forces[foot] += sign * (frames[k].reshape(3, 3).T @ self._f6[:3])
