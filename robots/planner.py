"""Navigation on the robot's free space (`sim.freespace.FreeSpace`): geodesic distances and shortest
paths (scikit-image's minimum-cost-path routines on an 8-connected grid), paths shortened by
line-of-sight string pulling and the pose from which a goal point can be viewed.

Paths for driving (`plan`) come from a cost map: a free cell within COMFORT of the inflated boundary
costs up to 1 + COMFORT_WEIGHT times a cell in the open, so where there is room the path keeps off
the boundary, which pure pursuit would otherwise cut at corners (measured: 6 cm on a right angle,
more than the 5 cm safety margin). String pulling then shortens it: from each kept vertex, the next
kept vertex is the farthest later vertex it sees along a straight segment whose clearance stays at
least min(COMFORT over the inflation, the clearance the path had between them). The result is a short
polyline whose length is close to the true geodesic (the 8-connected grid path alone runs up to 8 %
longer).
"""

from __future__ import annotations

import numpy as np
from skimage.graph import MCP_Geometric

from sim.freespace import FreeSpace

COMFORT = 0.15  # m of clearance beyond the inflation that driving paths keep where there is room
COMFORT_WEIGHT = 2.0
VIEWING_DISTANCE = 1.0  # m, robot axis to goal: a margin under the 1.25 m visibility distance


class OccupancyGrid(FreeSpace):
    """The robot's free space with what driving needs: geodesic distance fields, shortest and
    simplified paths, line-of-sight tests and viewing poses."""

    def distance_field(self, start_xy) -> np.ndarray:
        """Geodesic distance (m) from `start_xy` to every cell; inf where unreachable."""
        costs = np.where(self.free, 1.0, np.inf)
        mcp = MCP_Geometric(costs, fully_connected=True)
        cumulative, _ = mcp.find_costs([self.raster.cell_of(start_xy)])
        return cumulative * self.raster.resolution

    def shortest_path(self, start_xy, goal_xy, costs: np.ndarray | None = None) -> np.ndarray | None:
        """World (x, y) points from start to goal through free cells, None when unreachable; the
        geodesic by default, or the cheapest path under per-cell `costs` (inf = blocked)."""
        start, goal = self.raster.cell_of(start_xy), self.raster.cell_of(goal_xy)
        if self.component_of(start_xy) == 0 or self.component_of(start_xy) != self.component_of(goal_xy):
            return None
        mcp = MCP_Geometric(np.where(self.free, 1.0, np.inf) if costs is None else costs, fully_connected=True)
        mcp.find_costs([start], [goal])
        return self.raster.centres(np.array(mcp.traceback(goal)))

    def driving_costs(self) -> np.ndarray:
        """Per-cell cost for `plan`: 1 in the open, up to 1 + COMFORT_WEIGHT at the inflated boundary."""
        closeness = np.clip(1.0 - (self.clearance - self.inflation) / COMFORT, 0.0, 1.0)
        return np.where(self.free, 1.0 + COMFORT_WEIGHT * closeness, np.inf)

    def _segment_cells(self, a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        """Cells under the straight segment a -> b, sampled every quarter cell; None if it leaves the raster."""
        samples = max(2, int(np.ceil(np.linalg.norm(b - a) / (self.raster.resolution / 4))) + 1)
        points = a + np.linspace(0.0, 1.0, samples)[:, None] * (b - a)
        cells = np.floor((points - self.raster.origin) / self.raster.resolution).astype(int)
        return cells if (cells >= 0).all() and (cells < self.raster.shape).all() else None

    def _segment_clearance(self, a: np.ndarray, b: np.ndarray) -> float:
        """Least clearance (m) along the straight segment a -> b; 0 when it leaves the raster."""
        cells = self._segment_cells(a, b)
        return 0.0 if cells is None else float(self.clearance[cells[:, 0], cells[:, 1]].min())

    def segment_clear(self, a_xy, b_xy, mask: np.ndarray | None = None) -> bool:
        """No cell of `mask` (default: the non-free cells) under the straight segment a -> b; a
        segment leaving the raster is blocked."""
        a, b = np.asarray(a_xy, dtype=float), np.asarray(b_xy, dtype=float)
        if mask is None:
            return self._segment_clearance(a, b) > self.inflation
        cells = self._segment_cells(a, b)
        return cells is not None and not mask[cells[:, 0], cells[:, 1]].any()

    def simplify(self, path: np.ndarray) -> np.ndarray:
        """String pulling of a path through free cells: keep only the vertices needed for straight
        segments that keep min(inflation + COMFORT, the path's own clearance there) of clearance."""
        path = np.asarray(path, dtype=float)
        cells = np.floor((path - self.raster.origin) / self.raster.resolution).astype(int)
        vertex_clearance = self.clearance[cells[:, 0], cells[:, 1]]
        kept, anchor = [0], 0
        while anchor < len(path) - 1:
            reach = anchor + 1
            while reach + 1 < len(path):
                needed = min(self.inflation + COMFORT, vertex_clearance[anchor:reach + 2].min())
                if self._segment_clearance(path[anchor], path[reach + 1]) < needed - 1e-9:
                    break
                reach += 1
            kept.append(reach)
            anchor = reach
        return path[kept]

    def plan(self, start_xy, goal_xy) -> np.ndarray:
        """A simplified shortest path from the robot to a goal, both in the main component.

        A start off it (the robot pressed against furniture) is joined straight to the nearest free
        cell, so the path still begins at the robot; a goal off it is replaced by the nearest free
        cell, which is then the path's end."""
        start, goal = np.asarray(start_xy, dtype=float)[:2], np.asarray(goal_xy, dtype=float)[:2]
        start_ok = self.component_of(start) == self.main_component
        goal_ok = self.component_of(goal) == self.main_component
        entry = start if start_ok else self.nearest_free(start)
        path = self.shortest_path(entry, goal if goal_ok else self.nearest_free(goal), self.driving_costs())
        path = self.simplify(path)
        path = path if len(path) > 1 else np.vstack([path, path])  # start and goal in one cell
        path[0] = entry
        if goal_ok:
            path[-1] = goal
        return path if start_ok else np.vstack([start, path])

    def viewing_pose(self, goal_xyz, from_xy=None, distance: float = VIEWING_DISTANCE) -> np.ndarray:
        """A free pose [x, y, yaw] in the main component, facing the goal point, from which it can be viewed.

        Candidates: main-component free cells within `distance` (horizontal) of the goal whose straight
        line to it crosses no view blocker (wall). Among them the nearest by geodesic distance from
        `from_xy` (the robot; snapped to the nearest free cell), or the nearest to the goal without
        `from_xy`. No candidate (the goal deep inside large furniture): the nearest free cell.
        A goal outside the house raises a ValueError.
        """
        goal = np.asarray(goal_xyz, dtype=float)
        if goal.shape not in ((2,), (3,)) or not np.isfinite(goal).all():
            raise ValueError(f"goal must be a finite (x, y) or (x, y, z) point in metres, got {goal_xyz!r}")
        goal_xy = goal[:2]
        cell = self.raster.cell_of(goal_xy)
        if not self.raster.contains(cell) or (self.interior is not None and not self.interior[cell]):
            (x0, y0), (nx, ny), r = self.raster.origin, self.raster.shape, self.raster.resolution
            x1, y1 = x0 + nx * r, y0 + ny * r
            raise ValueError(f"goal ({goal_xy[0]:.2f}, {goal_xy[1]:.2f}) is outside the home (raster extent "
                             f"x {x0:.2f}..{x1:.2f}, y {y0:.2f}..{y1:.2f}); give a point inside a room")
        if self._main_tree is None:
            raise ValueError("the occupancy grid has no free cell; check the home and the inflation radius")
        near = self._main_tree.query_ball_point(goal_xy, distance)
        candidates = self.raster.centres(self._main_cells[near]) if near else np.zeros((0, 2))
        if self.view_blockers is not None:
            sees = [self.segment_clear(c, goal_xy, self.view_blockers) for c in candidates]
            candidates = candidates[np.array(sees, dtype=bool)] if len(candidates) else candidates
        if not len(candidates):
            stand = self.nearest_free(goal_xy)
        elif from_xy is None:
            stand = candidates[np.argmin(np.linalg.norm(candidates - goal_xy, axis=1))]
        else:
            start = np.asarray(from_xy, dtype=float)[:2]
            start = start if self.component_of(start) == self.main_component else self.nearest_free(start)
            field_ = self.distance_field(start)
            cells = np.floor((candidates - self.raster.origin) / self.raster.resolution).astype(int)
            stand = candidates[np.argmin(field_[cells[:, 0], cells[:, 1]])]
        yaw = float(np.arctan2(goal_xy[1] - stand[1], goal_xy[0] - stand[0]))
        return np.array([stand[0], stand[1], yaw])
