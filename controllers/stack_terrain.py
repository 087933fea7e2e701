"""The locomotion stack's perception and contact detection (both off by default).

:class:`TerrainAware` is the part of :class:`controllers.stack.LocomotionController` that
uses :mod:`controllers.perception` (the elevation map: footholds, swing apex and ground
plane) and :mod:`controllers.contact` (follow detected touchdowns, search for late
ones); with neither switched on, none of it runs and the stack is the blind one.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.contact import EARLY, SEARCH

__all__ = ["TerrainAware"]


class TerrainAware:
    """Mixin of :class:`controllers.stack.LocomotionController` (uses its attributes)."""

    config: Any
    robot: Any

    def _init_terrain(self) -> None:
        """The contact detector and the terrain map the config switches on (else ``None``)."""
        c = self.config
        self.contacts = None
        if c.contact_detection.enabled:
            from controllers.contact import ContactDetector
            from controllers.swing import leg_inertias

            self.contacts = ContactDetector(c.contact_detection, self.dt,
                                            leg_inertias(self.robot), self._lift)
        self.terrain_map = None
        if c.perception.enabled:
            from controllers.perception.terrain_map import TerrainMap

            self.terrain_map = TerrainMap(c.perception, self.control_hz,
                                          float(self.robot.nominal_height))

    def attach_world(self, model: Any, data: Any, base_body: int, seed: int = 0) -> None:
        """The simulated world to scan (:class:`controllers.sim.Simulator` calls this before
        a run; nothing to do without perception)."""
        if self.terrain_map is not None:
            self.terrain_map.attach(model, data, base_body, seed)

    def _reset_terrain(self) -> None:
        if self.terrain_map is not None:
            self.terrain_map.reset()
        if self.contacts is not None:
            self.contacts.reset()
        self._swing_h[:] = self.config.swing.height
        self._lifts[:] = self._lift

    def _follow_contacts(self, stance: list[bool], swing_phase: Any, kin: Any, R: np.ndarray,
                         new_solve: bool) -> tuple[np.ndarray, list[bool], bool]:
        """The detected contacts instead of the schedule's, and whether to solve the MPC
        now (a touchdown event with ``resolve``)."""
        stance, event = self.contacts.update(stance, list(swing_phase), kin.foot_pos_w,
                                             kin.foot_vel_w, self.p0, self.pf, self._swing_h,
                                             self._lifts, R, self.leg_force)
        return np.array(stance), stance, new_solve or (event and self.contacts.config.resolve)

    def _early_horizon(self, contacts: np.ndarray) -> None:
        """An early stance lasts in the MPC's horizon until the scheduled stance."""
        N = contacts.shape[0]
        for i, mode in enumerate(self.contacts.mode):
            if mode == EARLY:
                first = np.flatnonzero(contacts[1:, i])
                contacts[1 : 1 + (first[0] if first.size else N - 1), i] = True

    def _map_plane(self, s: Any) -> tuple[float, float, float] | None:
        """The elevation map's plane around the base (perception with ``plane``), else
        ``None`` (the feet's plane)."""
        tm = self.terrain_map
        if tm is None or not tm.config.plane:
            return None
        bx, by, _ = s.base_pos.tolist()
        return tm.plane(bx, by, self.yaw)

    def _search_targets(self, swing_phase: Any) -> list[float]:
        """Searching legs (a late touchdown): the end of the swing (phase 1) at the target
        going down from where the search began."""
        phase = list(swing_phase)
        cd = self.contacts
        for i, mode in enumerate(cd.mode):
            if mode == SEARCH:
                phase[i] = 1.0
                self.pf[i] = (*cd.search_xy[i], cd.search_z[i])
        return phase

    def _terrain_footholds(self, s: Any, R: np.ndarray, swing_phase: Any) -> None:
        """Terrain-aware footholds (safe cells) and apex heights over the map's path."""
        tm = self.terrain_map
        swing = [not c for c in self._prev_stance]
        if tm.config.footholds:
            tm.footholds(self.pf, swing, list(swing_phase), self.robot.foot_radius)
        if tm.config.apex:
            hip_z = (s.base_pos[2] + self.hips_b @ R[2]).tolist()
            tm.apex(self.p0, self.pf, swing, list(swing_phase), self.config.swing.height,
                    self._lift, self.robot.foot_radius, hip_z, self._swing_h)
