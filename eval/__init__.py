"""Evaluation: scripts, metrics, methods, MCAP logging, video."""

import sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
