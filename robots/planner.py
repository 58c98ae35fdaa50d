"""Navigation on an occupancy grid: inflation by the robot radius, reachability, geodesic
distances and shortest paths (scikit-image's minimum-cost-path routines on an 8-connected grid)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from skimage.graph import MCP_Geometric

from sim.raster import Raster, obstacle_mask

ROBOT_RADIUS = 0.275  # PMB2 navigation radius (m)
SAFETY_MARGIN = 0.05


@dataclass
class OccupancyGrid:
    """Free space for the robot centre: cells farther than radius + margin from any obstacle."""

    raster: Raster
    obstacles: np.ndarray  # bool [nx, ny]
    inflation: float = ROBOT_RADIUS + SAFETY_MARGIN
    free: np.ndarray = field(init=False)
    components: np.ndarray = field(init=False)  # label per free cell, 0 = not free

    def __post_init__(self):
        clearance = ndimage.distance_transform_edt(~self.obstacles) * self.raster.resolution
        self.free = clearance > self.inflation
        self.components, _ = ndimage.label(self.free, structure=np.ones((3, 3), dtype=bool))

    @staticmethod
    def from_home(home, resolution: float = 0.05, inflation: float = ROBOT_RADIUS + SAFETY_MARGIN) -> "OccupancyGrid":
        raster, obstacles = obstacle_mask(home, resolution)
        return OccupancyGrid(raster, obstacles, inflation)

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

    def shortest_path(self, start_xy, goal_xy) -> np.ndarray | None:
        """World (x, y) points from start to goal through free cells, None when unreachable."""
        start, goal = self.raster.cell_of(start_xy), self.raster.cell_of(goal_xy)
        if self.component_of(start_xy) == 0 or self.component_of(start_xy) != self.component_of(goal_xy):
            return None
        mcp = MCP_Geometric(np.where(self.free, 1.0, np.inf), fully_connected=True)
        mcp.find_costs([start], [goal])
        return self.raster.centres(np.array(mcp.traceback(goal)))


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
