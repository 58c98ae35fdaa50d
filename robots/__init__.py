"""The robot: TIAGo-like model, planner (occupancy grid, shortest paths), control ticks, path following, the scan."""

import sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
