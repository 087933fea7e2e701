"""Perception in simulation: a ray-cast height scanner and an elevation map fused over time.

* :mod:`controllers.perception.config` -- :class:`PerceptionConfig` (the ``[perception]``
  table of the locomotion config; importing it loads nothing heavy);
* :mod:`controllers.perception.scanner` -- rays cast in the MuJoCo world
  (``mujoco.mj_multiRay``) from a sensor on the robot: hit points in the robot's frame;
* :mod:`controllers.perception.elevation` -- a robot-centred rolling elevation map, each
  cell a height and a variance updated by a scalar Kalman filter with the points placed
  in the world by the controller's base-pose estimate;
* :mod:`controllers.perception.terrain_map` -- what the stack uses: the scanner and the
  map on their update rate, the logged height map, and the queries of terrain-aware
  stepping.
"""
