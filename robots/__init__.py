"""The robot: TIAGo-like model, planner (occupancy grid, shortest paths), controller."""

import sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
