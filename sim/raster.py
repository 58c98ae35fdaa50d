"""A floor raster: a regular grid over the house in which rectangles are stamped and tested.

Arrays are indexed [ix, iy] (x first); cell (ix, iy) has its centre at
origin + (ix + 0.5, iy + 0.5) * resolution. A rectangle covers the cells whose centres lie inside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Raster:
    origin: tuple[float, float]
    resolution: float
    shape: tuple[int, int]

    @staticmethod
    def covering(x0: float, y0: float, x1: float, y1: float, resolution: float, pad: float = 0.5) -> Raster:
        ox, oy = x0 - pad, y0 - pad
        nx = int(math.ceil((x1 + pad - ox) / resolution))
        ny = int(math.ceil((y1 + pad - oy) / resolution))
        return Raster((ox, oy), resolution, (nx, ny))

    def slices(self, rect) -> tuple[slice, slice]:
        """Index slices of the cells whose centres lie inside rect = (x0, y0, x1, y1)."""
        r, (ox, oy) = self.resolution, self.origin
        i0 = max(0, math.ceil((rect[0] - ox) / r - 0.5 - 1e-9))
        i1 = min(self.shape[0], math.floor((rect[2] - ox) / r - 0.5 + 1e-9) + 1)
        j0 = max(0, math.ceil((rect[1] - oy) / r - 0.5 - 1e-9))
        j1 = min(self.shape[1], math.floor((rect[3] - oy) / r - 0.5 + 1e-9) + 1)
        return slice(i0, max(i0, i1)), slice(j0, max(j0, j1))

    def cell_of(self, xy) -> tuple[int, int]:
        return (int((xy[0] - self.origin[0]) // self.resolution), int((xy[1] - self.origin[1]) // self.resolution))

    def centres(self, cells: np.ndarray) -> np.ndarray:
        """World (x, y) of cell centres; `cells` is [N, 2] integer indices."""
        return np.asarray(self.origin) + (np.asarray(cells, dtype=float) + 0.5) * self.resolution

    def contains(self, cell) -> bool:
        return 0 <= cell[0] < self.shape[0] and 0 <= cell[1] < self.shape[1]


def wall_rect(wall) -> tuple[float, float, float, float]:
    """Floor footprint of a wall piece."""
    (x0, y0), (x1, y1), h = wall.start, wall.end, wall.thickness / 2
    if y0 == y1:
        return (min(x0, x1), y0 - h, max(x0, x1), y0 + h)
    return (x0 - h, min(y0, y1), x0 + h, max(y0, y1))


def footprint(box) -> tuple[float, float, float, float]:
    cx, cy, _, sx, sy, _ = box
    return (cx - sx / 2, cy - sy / 2, cx + sx / 2, cy + sy / 2)


def room_index_raster(home, raster: Raster) -> np.ndarray:
    """Room index of every cell, -1 outside the house."""
    rooms = np.full(raster.shape, -1, dtype=np.int16)
    for room in home.rooms:
        for rect in room.rects:
            rooms[raster.slices(rect)] = room.index
    return rooms


def obstacle_mask(home, resolution: float = 0.05) -> tuple[Raster, np.ndarray]:
    """Cells a robot cannot occupy: outside the house, walls, floor furniture."""
    xs = [v for room in home.rooms for r in room.rects for v in (r[0], r[2])]
    ys = [v for room in home.rooms for r in room.rects for v in (r[1], r[3])]
    raster = Raster.covering(min(xs), min(ys), max(xs), max(ys), resolution)
    blocked = room_index_raster(home, raster) < 0
    for wall in home.walls:
        if wall.bottom == 0:
            blocked[raster.slices(wall_rect(wall))] = True
    for rec in home.receptacles:
        if rec.parent == -1:
            blocked[raster.slices(footprint(rec.box))] = True
    return raster, blocked
