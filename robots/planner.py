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

from sim.freespace import FreeSpace

import numpy as np
from skimage.graph import MCP_Geometric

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

    def _segments_cells(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The cells under straight segments a_k -> b_k ([K, 2] each), every one sampled every quarter
        cell: (cells [S, 2], starts [K] each segment's first row, inside [K] whether it stays on the raster).

        The samples are value for value those of `np.linspace(0, 1, n)` on each segment (k / (n - 1),
        the last one 1), with n from the segment's length as `np.linalg.norm` gives it (`vecdot` is
        the same dot product), so one call decides exactly what one call per segment would."""
        d = b - a
        samples = np.maximum(2, np.ceil(np.sqrt(np.vecdot(d, d)) / (self.raster.resolution / 4)).astype(int) + 1)
        starts = np.cumsum(samples) - samples
        owner = np.repeat(np.arange(len(samples)), samples)
        t = (np.arange(samples.sum()) - starts[owner]) * (1.0 / (samples - 1))[owner]
        t[starts + samples - 1] = 1.0
        points = a[owner] + t[:, None] * d[owner]
        cells = np.floor((points - self.raster.origin) / self.raster.resolution).astype(int)
        valid = ((cells >= 0) & (cells < self.raster.shape)).all(axis=1)
        inside = np.logical_and.reduceat(valid, starts)
        return np.where(valid[:, None], cells, 0), starts, inside

    def _segments_clearance(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Least clearance (m) along each straight segment a_k -> b_k; 0 where one leaves the raster."""
        cells, starts, inside = self._segments_cells(a, b)
        least = np.minimum.reduceat(self.clearance[cells[:, 0], cells[:, 1]], starts)
        return np.where(inside, least, 0.0)

    def segments_clear(self, a_xy, b_xy, mask: np.ndarray | None = None) -> np.ndarray:
        """`segment_clear` of each segment a_k -> b_k ([K, 2], or one point broadcast), [K] bool."""
        a, b = np.broadcast_arrays(
            np.asarray(a_xy, dtype=float).reshape(-1, 2), np.asarray(b_xy, dtype=float).reshape(-1, 2)
        )
        if not len(a):
            return np.zeros(0, dtype=bool)
        if mask is None:
            return self._segments_clearance(a, b) > self.inflation
        cells, starts, inside = self._segments_cells(a, b)
        return inside & ~np.logical_or.reduceat(mask[cells[:, 0], cells[:, 1]], starts)

    def segment_clear(self, a_xy, b_xy, mask: np.ndarray | None = None) -> bool:
        """No cell of `mask` (default: the non-free cells) under the straight segment a -> b; a
        segment leaving the raster is blocked."""
        return bool(self.segments_clear(a_xy, b_xy, mask)[0])

    def simplify(self, path: np.ndarray) -> np.ndarray:
        """String pulling of a path through free cells: keep only the vertices needed for straight
        segments that keep min(inflation + COMFORT, the path's own clearance there) of clearance.

        From each kept vertex (the anchor) the next is the last before the first later vertex whose
        segment from the anchor falls short; the later vertices are tested a growing batch at a time."""
        path = np.asarray(path, dtype=float)
        cells = np.floor((path - self.raster.origin) / self.raster.resolution).astype(int)
        vertex_clearance = self.clearance[cells[:, 0], cells[:, 1]]
        kept, anchor = [0], 0
        while anchor < len(path) - 1:
            reach, batch = len(path) - 1, 8  # every later vertex seen: the last one
            # needed[j - anchor] = min(inflation + COMFORT, least vertex clearance over anchor..j)
            needed = np.minimum(self.inflation + COMFORT, np.minimum.accumulate(vertex_clearance[anchor:]))
            first = anchor + 2
            while first < len(path):
                ends = np.arange(first, min(first + batch, len(path)))
                short = (
                    self._segments_clearance(np.broadcast_to(path[anchor], (len(ends), 2)), path[ends])
                    < needed[ends - anchor] - 1e-9
                )
                if short.any():
                    reach = int(ends[np.argmax(short)]) - 1
                    break
                first, batch = ends[-1] + 1, 2 * batch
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
            raise ValueError(
                f"goal ({goal_xy[0]:.2f}, {goal_xy[1]:.2f}) is outside the home (raster extent "
                f"x {x0:.2f}..{x1:.2f}, y {y0:.2f}..{y1:.2f}); give a point inside a room"
            )
        if self._main_tree is None:
            raise ValueError("the occupancy grid has no free cell; check the home and the inflation radius")
        near = self._main_tree.query_ball_point(goal_xy, distance)
        candidates = self.raster.centres(self._main_cells[near]) if near else np.zeros((0, 2))
        if self.view_blockers is not None:
            candidates = candidates[self.segments_clear(candidates, goal_xy, self.view_blockers)]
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
