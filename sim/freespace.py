"""Free space for a round robot's centre on a floor raster: obstacles inflated by its radius, the
connected components of what is left (the main one is where the robot lives), the nearest free cell,
where the robot stands to face a receptacle and which receptacles it can reach.

The home generator uses it to drop furniture the robot could not reach; the robot's planner
(`robots.planner.OccupancyGrid`) adds paths and viewing poses on top of it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from sim.raster import Raster, obstacle_mask, room_index_raster, wall_rect

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

ROBOT_RADIUS = 0.275  # PMB2 navigation radius (m), the robot the homes are built for (docs/reference/tiago.md)
SAFETY_MARGIN = 0.05


@dataclass
class FreeSpace:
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

    @classmethod
    def from_home(cls, home, resolution: float = 0.05, inflation: float = ROBOT_RADIUS + SAFETY_MARGIN) -> FreeSpace:
        raster, obstacles = obstacle_mask(home, resolution)
        interior = room_index_raster(home, raster) >= 0
        blockers = ~interior
        for wall in home.walls:
            if wall.bottom == 0:
                blockers[raster.slices(wall_rect(wall))] = True
        return cls(raster, obstacles, inflation, blockers, interior)

    def is_free(self, xy) -> bool:
        cell = self.raster.cell_of(xy)
        return self.raster.contains(cell) and bool(self.free[cell])

    def component_of(self, xy) -> int:
        """Free-space component label of a point, 0 when the point is not free."""
        cell = self.raster.cell_of(xy)
        return int(self.components[cell]) if self.raster.contains(cell) else 0

    def nearest_free(self, xy) -> np.ndarray:
        """Centre of the free cell of the main component nearest to `xy` (anywhere, even off the raster)."""
        xy = np.asarray(xy, dtype=float)[:2]
        if not np.isfinite(xy).all():
            raise ValueError(f"point {xy} is not finite; pass world coordinates in metres")
        if self._main_tree is None:
            raise ValueError("the occupancy grid has no free cell; check the home and the inflation radius")
        _, index = self._main_tree.query(xy)
        return self.raster.centres(self._main_cells[index])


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


def reachable_receptacles(home, grid: FreeSpace | None = None) -> np.ndarray:
    """For each receptacle, whether its front is reachable within the main free-space component.

    The main component is the one that reaches the most floor furniture; small receptacles
    (plates, pots, boxes) share their parent's answer.
    """
    grid = grid or FreeSpace.from_home(home)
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
