"""Floorplans: room specs, grid outline with corner chops, room growth, walls and doors.

Follows ProcTHOR's generator in spirit (see docs/reference/procthor.md): a grid outline whose sides
are randint(max(2, 3 sqrt(n) - 1), 3 sqrt(n) + 2) cells, round(Beta(0.5 n, 6) * 10) corner chops,
rooms grown from seed cells as rectangles and then L-shapes, doors between rooms along a spanning
tree of their adjacency (preferring the pairs homes usually connect), exactly one exterior door.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim.homespec import Door, Room, Wall

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import minimum_spanning_tree

OUTSIDE = -1
WALL_THICKNESS = 0.1
DOOR_HEIGHT = 2.1

# (name, sampling weight, room types). ProcTHOR's two kitchen-living-bedroom variants (weight 1
# each) differ only in their door tree, which this generator derives from the layout, so they are
# one spec of weight 2 here. The 12-room specs have 10 leaf rooms.
ROOM_SPECS: tuple[tuple[str, float, tuple[str, ...]], ...] = (
    ("4-room", 5, ("Kitchen", "LivingRoom", "Bedroom", "Bathroom")),
    ("bedroom-bathroom", 2, ("Bedroom", "Bathroom")),
    ("kitchen-living-room", 2, ("Kitchen", "LivingRoom")),
    ("kitchen", 1, ("Kitchen",)),
    ("living-room", 1, ("LivingRoom",)),
    ("bedroom", 1, ("Bedroom",)),
    ("bathroom", 1, ("Bathroom",)),
    ("kitchen-living-bedroom", 2, ("Kitchen", "LivingRoom", "Bedroom")),
    ("2-bed-1-bath", 1, ("Kitchen", "LivingRoom", "Bedroom", "Bedroom", "Bathroom")),
    ("5-room", 1, ("Kitchen", "LivingRoom", "LivingRoom", "Bedroom", "Bathroom")),
    ("2-bed-2-bath", 1, ("Kitchen", "LivingRoom", "Bedroom", "Bedroom", "Bathroom", "Bathroom")),
    ("7-room-3-bed", 1, ("Kitchen", "LivingRoom", "Bedroom", "Bedroom", "Bedroom", "Bathroom", "Bathroom")),
    (
        "8-room-3-bed",
        1,
        ("Kitchen", "LivingRoom", "LivingRoom", "Bedroom", "Bedroom", "Bedroom", "Bathroom", "Bathroom"),
    ),
    (
        "12-room",
        1,
        (
            "Kitchen",
            "LivingRoom",
            "LivingRoom",
            "Bedroom",
            "Bedroom",
            "Bedroom",
            "Bedroom",
            "Bathroom",
            "Bathroom",
            "Bathroom",
        ),
    ),
    (
        "12-room-3-bed",
        1,
        (
            "Kitchen",
            "Kitchen",
            "LivingRoom",
            "LivingRoom",
            "Bedroom",
            "Bedroom",
            "Bedroom",
            "Bathroom",
            "Bathroom",
            "Bathroom",
        ),
    ),
)

# Target share of the floor area, and the fewest grid cells a room of each type may have.
AREA_RATIO = {"Kitchen": 1.0, "LivingRoom": 1.4, "Bedroom": 1.0, "Bathroom": 0.5}
MIN_CELLS = {"Kitchen": 2, "LivingRoom": 3, "Bedroom": 2, "Bathroom": 1}
# Cost of a door between two room types when choosing the door tree (lower = preferred).
_DOOR_COST = {
    ("Kitchen", "LivingRoom"): 1.0,
    ("Bedroom", "LivingRoom"): 2.0,
    ("Bathroom", "Bedroom"): 2.0,
    ("LivingRoom", "LivingRoom"): 2.0,
    ("Bathroom", "LivingRoom"): 3.0,
    ("Bedroom", "Bedroom"): 4.0,
    ("Kitchen", "Kitchen"): 2.0,
    ("Bedroom", "Kitchen"): 5.0,
    ("Bathroom", "Kitchen"): 6.0,
    ("Bathroom", "Bathroom"): 8.0,
}
OPEN_KITCHEN_PROBABILITY = 0.75
CANDIDATES = 8


@dataclass(frozen=True)
class Floorplan:
    """Rooms, walls and doors of a home, plus the grid they came from."""

    spec_name: str
    cell_size: float
    ceiling_height: float
    grid: np.ndarray  # [nx, ny] room index per cell, OUTSIDE = -1
    rooms: tuple[Room, ...]
    walls: tuple[Wall, ...]
    doors: tuple[Door, ...]


def sample_room_spec(rng: np.random.Generator) -> tuple[str, tuple[str, ...]]:
    weights = np.array([w for _, w, _ in ROOM_SPECS], dtype=float)
    name, _, types = ROOM_SPECS[rng.choice(len(ROOM_SPECS), p=weights / weights.sum())]
    return name, types


def sample_outline(rng: np.random.Generator, n_rooms: int) -> np.ndarray:
    """Boolean [nx, ny] grid of the house cells: a rectangle with corner chops."""
    low, high = max(2, int(3 * math.sqrt(n_rooms) - 1)), int(3 * math.sqrt(n_rooms) + 2)
    nx, ny = int(rng.integers(low, high + 1)), int(rng.integers(low, high + 1))
    outline = np.ones((nx, ny), dtype=bool)
    n_chops = round(rng.beta(0.5 * n_rooms, 6) * 10)
    for _ in range(n_chops):
        cx, cy = int(rng.integers(1, max(2, nx // 2))), int(rng.integers(1, max(2, ny // 2)))
        if cx * cy > 6:
            continue
        corner_x, corner_y = int(rng.integers(2)), int(rng.integers(2))
        xs = slice(0, cx) if corner_x == 0 else slice(nx - cx, nx)
        ys = slice(0, cy) if corner_y == 0 else slice(ny - cy, ny)
        trial = outline.copy()
        trial[xs, ys] = False
        if trial.sum() >= 0.6 * nx * ny and _connected(trial):
            outline = trial
    return outline


def _connected(mask: np.ndarray) -> bool:
    from scipy.ndimage import label

    return label(mask)[1] == 1


def grow_rooms(rng: np.random.Generator, outline: np.ndarray, room_types: tuple[str, ...]) -> np.ndarray | None:
    """Assign every outline cell to a room: seeds, rectangular growth, then L-shaped growth.

    Returns the [nx, ny] room-index grid, or None when a room ends below its minimum size.
    """
    n = len(room_types)
    grid = np.where(outline, -2, OUTSIDE)  # -2 = unassigned house cell
    cells = np.argwhere(outline)
    if len(cells) < sum(MIN_CELLS[t] for t in room_types):
        return None
    # Seeds spread out k-means++ style so that rooms start apart.
    seeds = [cells[rng.integers(len(cells))]]
    for _ in range(1, n):
        d2 = np.min([((cells - s) ** 2).sum(1) for s in seeds], axis=0).astype(float)
        seeds.append(cells[rng.choice(len(cells), p=d2 / d2.sum())] if d2.sum() > 0 else cells[0])
    rects = []
    for i, (x, y) in enumerate(seeds):
        if grid[x, y] != -2:
            return None
        grid[x, y] = i
        rects.append([x, x, y, y])
    target = np.array([AREA_RATIO[t] for t in room_types])
    target = target / target.sum() * len(cells)

    def area(i: int) -> int:
        return int((grid == i).sum())

    # Phase 1: grow whole rectangles by one row or column at a time, neediest room first.
    while True:
        options = []
        for i, (x0, x1, y0, y1) in enumerate(rects):
            for strip, new in _rect_strips(grid, x0, x1, y0, y1):
                if all(grid[c] == -2 for c in strip):
                    options.append((area(i) / target[i], rng.random(), i, strip, new))
        if not options:
            break
        _, _, i, strip, new = min(options)
        for c in strip:
            grid[c] = i
        rects[i] = new
    # Phase 2: L-shapes: a room claims the free cells next to one of its sides.
    for i in np.argsort([area(i) / target[i] for i in range(n)]):
        x0, x1, y0, y1 = rects[i]
        best = []
        for strip, _ in _rect_strips(grid, x0, x1, y0, y1):
            run = [c for c in strip if grid[c] == -2]
            if len(run) > len(best):
                best = run
        for c in best:
            grid[c] = i
    # Phase 3: leftover cells go to the neediest neighbouring room.
    while (grid == -2).any():
        progress = False
        for x, y in np.argwhere(grid == -2):
            neighbours = {int(grid[a, b]) for a, b in _neighbours(grid, x, y) if grid[a, b] >= 0}
            if neighbours:
                grid[x, y] = min(neighbours, key=lambda r: (area(r) / target[r], r))
                progress = True
        if not progress:
            return None
    if any(area(i) < MIN_CELLS[t] for i, t in enumerate(room_types)):
        return None
    return grid


def _rect_strips(grid, x0, x1, y0, y1):
    nx, ny = grid.shape
    if x0 > 0:
        yield [(x0 - 1, y) for y in range(y0, y1 + 1)], [x0 - 1, x1, y0, y1]
    if x1 < nx - 1:
        yield [(x1 + 1, y) for y in range(y0, y1 + 1)], [x0, x1 + 1, y0, y1]
    if y0 > 0:
        yield [(x, y0 - 1) for x in range(x0, x1 + 1)], [x0, x1, y0 - 1, y1]
    if y1 < ny - 1:
        yield [(x, y1 + 1) for x in range(x0, x1 + 1)], [x0, x1, y0, y1 + 1]


def _neighbours(grid, x, y):
    nx, ny = grid.shape
    for a, b in ((x - 1, y), (x + 1, y), (x, y - 1), (x, y + 1)):
        if 0 <= a < nx and 0 <= b < ny:
            yield a, b


def area_mismatch(grid: np.ndarray, room_types: tuple[str, ...]) -> float:
    """L1 distance between the rooms' shares of the floor and their target shares."""
    target = np.array([AREA_RATIO[t] for t in room_types])
    share = np.array([(grid == i).sum() for i in range(len(room_types))], dtype=float)
    return float(np.abs(share / share.sum() - target / target.sum()).sum())


def room_rects(grid: np.ndarray, index: int, cell: float) -> tuple[tuple[float, float, float, float], ...]:
    """The room's cells merged into disjoint rectangles (runs along y, then equal runs along x)."""
    runs: dict[tuple[int, int], list[int]] = {}
    for x in range(grid.shape[0]):
        column = grid[x] == index
        y = 0
        while y < len(column):
            if column[y]:
                start = y
                while y < len(column) and column[y]:
                    y += 1
                runs.setdefault((start, y), []).append(x)
            else:
                y += 1
    rects = []
    for (y0, y1), xs in sorted(runs.items()):
        start = xs[0]
        for a, b in zip(xs, xs[1:] + [None]):
            if b != a + 1:
                rects.append((start * cell, y0 * cell, (a + 1) * cell, y1 * cell))
                start = b
    return tuple(sorted(rects))


@dataclass(frozen=True)
class _Boundary:
    """A maximal straight piece of grid line between the same two rooms."""

    axis: str  # "x": the line runs along x (a horizontal line at y = pos); "y": along y
    pos: float
    lo: float
    hi: float
    rooms: tuple[int, int]  # (room below/left, room above/right)


def boundaries(grid: np.ndarray, cell: float) -> list[_Boundary]:
    nx, ny = grid.shape
    padded = np.full((nx + 2, ny + 2), OUTSIDE)
    padded[1:-1, 1:-1] = grid
    found = []
    for i in range(nx + 1):  # vertical lines x = i * cell, between columns i-1 and i
        pairs = [(int(padded[i, j + 1]), int(padded[i + 1, j + 1])) for j in range(ny)]
        found += _merge_runs(pairs, "y", i * cell, cell)
    for j in range(ny + 1):  # horizontal lines y = j * cell
        pairs = [(int(padded[i + 1, j]), int(padded[i + 1, j + 1])) for i in range(nx)]
        found += _merge_runs(pairs, "x", j * cell, cell)
    return found


def _merge_runs(pairs, axis, pos, cell):
    out, k = [], 0
    while k < len(pairs):
        a, b = pairs[k]
        start = k
        while k < len(pairs) and pairs[k] == (a, b):
            k += 1
        if a != b:
            out.append(_Boundary(axis, pos, start * cell, k * cell, (a, b)))
    return out


def _door_cost(types, a: int, b: int) -> float:
    return _DOOR_COST[tuple(sorted((types[a], types[b])))]


def make_floorplan(rng: np.random.Generator) -> Floorplan:
    """Sample a spec, an outline and rooms (best of a few candidates), then walls and doors."""
    spec_name, room_types = sample_room_spec(rng)
    cell = float(rng.uniform(1.6, 2.2))
    ceiling = float(2.5 + 4.5 * rng.beta(1.25, 5.5))
    best = None
    while best is None:
        outline = sample_outline(rng, len(room_types))
        order = tuple(room_types[k] for k in rng.permutation(len(room_types)))
        for _ in range(CANDIDATES):
            grid = grow_rooms(rng, outline, order)
            if grid is None:
                continue
            score = area_mismatch(grid, order) + 0.25 * sum(
                max(0, len(room_rects(grid, i, 1.0)) - 2) for i in range(len(order))
            )
            if best is None or score < best[0]:
                best = (score, grid, order)
    _, grid, room_types = best
    rooms = tuple(Room(i, t, _round_rects(room_rects(grid, i, cell))) for i, t in enumerate(room_types))
    walls, doors = _walls_and_doors(rng, grid, room_types, cell, ceiling)
    return Floorplan(spec_name, round(cell, 4), round(ceiling, 4), grid, rooms, walls, doors)


def _round_rects(rects):
    return tuple(tuple(round(v, 4) for v in r) for r in rects)


def _walls_and_doors(rng, grid, room_types, cell, ceiling):
    lines = boundaries(grid, cell)
    n = len(room_types)
    # Door tree: minimum spanning tree over room adjacency, door costs plus a little jitter.
    cost = np.zeros((n, n))
    for line in lines:
        a, b = line.rooms
        if a >= 0 and b >= 0:
            cost[a, b] = cost[b, a] = _door_cost(room_types, a, b) + 0.1 * rng.random()
    connected = set()
    if n > 1:
        tree = minimum_spanning_tree(csr_matrix(np.triu(cost))).tocoo()
        connected = {tuple(sorted((int(a), int(b)))) for a, b in zip(tree.row, tree.col)}
    open_pairs = {
        pair
        for pair in connected
        if sorted(room_types[k] for k in pair) == ["Kitchen", "LivingRoom"] and rng.random() < OPEN_KITCHEN_PROBABILITY
    }
    # One door per connected pair, on the longest shared line.
    door_line: dict[tuple[int, int], _Boundary] = {}
    for line in lines:
        pair = tuple(sorted(line.rooms))
        if pair in connected and pair not in open_pairs:
            if pair not in door_line or line.hi - line.lo > door_line[pair].hi - door_line[pair].lo:
                door_line[pair] = line
    # Exterior door: on an outside line of a living room (else kitchen, else any room).
    exterior = [ln for ln in lines if OUTSIDE in ln.rooms and ln.hi - ln.lo >= 1.4]
    preference = {"LivingRoom": 0, "Kitchen": 1, "Bedroom": 2, "Bathroom": 3}
    exterior.sort(key=lambda ln: preference[room_types[max(ln.rooms)]])
    exterior = [ln for ln in exterior if room_types[max(ln.rooms)] == room_types[max(exterior[0].rooms)]]
    exterior_line = exterior[rng.integers(len(exterior))]

    walls, doors = [], []
    for line in lines:
        pair = tuple(sorted(line.rooms))
        if pair in open_pairs:
            doors.append(_door(line, (line.lo + line.hi) / 2, line.hi - line.lo, "open", ceiling))
            continue
        gaps = []
        if door_line.get(pair) is line or line is exterior_line:
            length = line.hi - line.lo
            width = float(rng.uniform(1.0, min(1.6, length - 0.4)))
            centre = float(rng.uniform(line.lo + 0.2 + width / 2, line.hi - 0.2 - width / 2))
            kind = "exterior" if line is exterior_line else "door"
            doors.append(_door(line, centre, width, kind, DOOR_HEIGHT))
            gaps.append((centre - width / 2, centre + width / 2))
        walls += _wall_pieces(line, gaps, ceiling)
    return tuple(walls), tuple(doors)


def _door(line: _Boundary, centre: float, width: float, kind: str, height: float) -> Door:
    xy = (centre, line.pos) if line.axis == "x" else (line.pos, centre)
    return Door((round(xy[0], 4), round(xy[1], 4)), round(width, 4), line.axis, line.rooms, kind, height)


def _wall_pieces(line: _Boundary, gaps, ceiling: float) -> list[Wall]:
    """Solid pieces of a line around its gaps; a lintel above each door closes the wall to the ceiling."""
    pieces, start = [], line.lo
    for g0, g1 in sorted(gaps):
        pieces.append((start, g0, 0.0, ceiling))
        pieces.append((g0, g1, DOOR_HEIGHT, ceiling))
        start = g1
    pieces.append((start, line.hi, 0.0, ceiling))
    walls = []
    for a, b, z0, z1 in pieces:
        if b - a < 1e-6:
            continue
        # Full-height walls reach half a thickness past the line's ends so corners close.
        a -= WALL_THICKNESS / 2 if a == line.lo else 0.0
        b += WALL_THICKNESS / 2 if b == line.hi else 0.0
        p0 = (a, line.pos) if line.axis == "x" else (line.pos, a)
        p1 = (b, line.pos) if line.axis == "x" else (line.pos, b)
        walls.append(
            Wall(
                (round(p0[0], 4), round(p0[1], 4)),
                (round(p1[0], 4), round(p1[1], 4)),
                WALL_THICKNESS,
                round(z1 - z0, 4),
                line.rooms,
                round(z0, 4),
            )
        )
    return walls
