"""The world: catalog, procedural homes, MJCF compilation, habits, data set, runtime."""

import os

# Offscreen rendering through EGL (Mesa's llvmpipe without a GPU); must be set before mujoco loads.
os.environ.setdefault("MUJOCO_GL", "egl")
