"""Navigation on an occupancy grid: inflation by the robot radius, reachability, geodesic
distances and shortest paths (scikit-image's minimum-cost-path routines on an 8-connected grid),
paths shortened by line-of-sight string pulling, the nearest free cell (a k-d tree over free cell
centres) and the pose from which a goal point can be viewed.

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

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree
from skimage.graph import MCP_Geometric

from sim.raster import Raster, obstacle_mask, room_index_raster, wall_rect

ROBOT_RADIUS = 0.275  # PMB2 navigation radius (m)
SAFETY_MARGIN = 0.05
COMFORT = 0.15  # m of clearance beyond the inflation that driving paths keep where there is room
COMFORT_WEIGHT = 2.0
VIEWING_DISTANCE = 1.0  # m, robot axis to goal: a margin under the 1.25 m visibility distance


@dataclass
class OccupancyGrid:
    """Free space for the robot centre: cells farther than radius + margin from any obstacle.

    `view_blockers` are the cells that hide a goal from the robot (walls, outside the house); None:
    nothing hides. `interior` are the cells inside the house; None: the whole raster. The main
    component is the largest free component: where the robot lives.
    """

    raster: Raster
    obstacles: np.ndarray  # bool [nx, ny]
    inflation: float = ROBOT_RADIUS + SAFETY_MARGIN
    view_blockers: np.ndarray | None = None
    interior: np.ndarray | None = None
    free: np.ndarray = field(init=False)
    clearance: np.ndarray = field(init=False)  # distance (m) from each cell centre to the nearest obstacle
    components: np.ndarray = field(init=False)  # label per free cell, 0 = not free
    main_component: int = field(init=False)  # label of the largest free component, 0 if none

    def __post_init__(self):
        self.clearance = ndimage.distance_transform_edt(~self.obstacles) * self.raster.resolution
        self.free = self.clearance > self.inflation
        self.components, count = ndimage.label(self.free, structure=np.ones((3, 3), dtype=bool))
        sizes = np.bincount(self.components.ravel(), minlength=count + 1)[1:]
        self.main_component = int(np.argmax(sizes)) + 1 if count else 0
        self._main_cells = np.argwhere(self.components == self.main_component) if count else np.zeros((0, 2), int)
        self._main_tree = cKDTree(self.raster.centres(self._main_cells)) if count else None

    @staticmethod
    def from_home(home, resolution: float = 0.05, inflation: float = ROBOT_RADIUS + SAFETY_MARGIN) -> "OccupancyGrid":
        raster, obstacles = obstacle_mask(home, resolution)
        interior = room_index_raster(home, raster) >= 0
        blockers = ~interior
        for wall in home.walls:
            if wall.bottom == 0:
                blockers[raster.slices(wall_rect(wall))] = True
        return OccupancyGrid(raster, obstacles, inflation, blockers, interior)

    def is_free(self, xy) -> bool:
        cell = self.raster.cell_of(xy)
        return self.raster.contains(cell) and bool(self.free[cell])

    def component_of(self, xy) -> int:
        """Free-space component label of a point, 0 when the point is not free."""
        cell = self.raster.cell_of(xy)
        return int(self.components[cell]) if self.raster.contains(cell) else 0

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

    def nearest_free(self, xy) -> np.ndarray:
        """Centre of the free cell of the main component nearest to `xy` (anywhere, even off the raster)."""
        xy = np.asarray(xy, dtype=float)[:2]
        if not np.isfinite(xy).all():
            raise ValueError(f"point {xy} is not finite; pass world coordinates in metres")
        if self._main_tree is None:
            raise ValueError("the occupancy grid has no free cell; check the home and the inflation radius")
        _, index = self._main_tree.query(xy)
        return self.raster.centres(self._main_cells[index])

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


APPROACH_DISTANCE = ROBOT_RADIUS + SAFETY_MARGIN + 0.1  # robot centre to the receptacle's front face

_DIRECTIONS = {0: (1.0, 0.0), 90: (0.0, 1.0), 180: (-1.0, 0.0), 270: (0.0, -1.0)}


def approach_points(rec, distance: float = APPROACH_DISTANCE) -> np.ndarray:
    """Where the robot can stand to face a receptacle: points in front of its front face.

    A chair's front is often under a table, so a chair may be approached from any side.
    """
    cx, cy, _, sx, sy, _ = rec.box
    sides = (0, 90, 180, 270) if rec.cls == "Chair" else (rec.facing,)
    points = []
    for yaw in sides:
        dx, dy = _DIRECTIONS[yaw]
        depth, half = (sx / 2, sy / 2) if dx else (sy / 2, sx / 2)
        base = np.array([cx + dx * (depth + distance), cy + dy * (depth + distance)])
        lateral = np.array([-dy, dx])
        offsets = (0.0, half - 0.15, -(half - 0.15)) if half > 0.3 else (0.0,)
        points += [base + o * lateral for o in offsets]
    return np.array(points)


def reachable_receptacles(home, grid: OccupancyGrid | None = None) -> np.ndarray:
    """For each receptacle, whether its front is reachable within the main free-space component.

    The main component is the one that reaches the most floor furniture; small receptacles
    (plates, pots, boxes) share their parent's answer.
    """
    grid = grid or OccupancyGrid.from_home(home)
    labels = []
    for rec in home.receptacles:
        found = {grid.component_of(p) for p in approach_points(rec)} - {0} if rec.parent == -1 else set()
        labels.append(found)
    counts: dict[int, int] = {}
    for found in labels:
        for label in found:
            counts[label] = counts.get(label, 0) + 1
    if not counts:
        return np.zeros(len(home.receptacles), dtype=bool)
    main = max(sorted(counts), key=lambda k: counts[k])
    ok = np.array([main in found for found in labels], dtype=bool)
    for rec in home.receptacles:
        if rec.parent != -1:
            ok[rec.index] = ok[rec.parent]
    return ok
