"""Furniture: per-room layouts of receptacles, placed against walls or as free-standing groups.

A layout *template* is a few pieces and the free zones the robot needs in front of them, written in
a local frame: x along the wall, y away from it (into the room), the wall face at y = 0. Placing a
template = choosing a wall face (or a free spot and a rotation) and checking on the floor raster
that every piece lies inside the room, clear of walls, of other furniture and of the zones kept
free (door clearances, other pieces' fronts), and that its own zones are clear of furniture.
Priority pieces go first (ProcTHOR's order), then pieces drawn by the catalog's room weights.
"""

from __future__ import annotations

from dataclasses import dataclass

from sim import catalog
from sim.homespec import Receptacle
from sim.raster import Raster, wall_rect

import numpy as np

WALL_GAP = 0.05  # from the wall face to the back of a piece
ACCESS_DEPTH = 0.8  # free depth kept in front of a piece for the robot (diameter 0.55 m + margin)
DOOR_CLEARANCE = 1.0  # depth kept free on each side of a door
ATTEMPTS = 40


@dataclass(frozen=True)
class Piece:
    """One receptacle of a template, in the template's local frame."""

    cls: str
    rect: tuple[float, float, float, float]
    height: float
    facing: int  # local yaw of its front: 90 = into the room, 270 = towards the wall
    surface: tuple[float, float, float, float, float]  # local (x0, y0, x1, y1, z)


@dataclass(frozen=True)
class Template:
    pieces: tuple[Piece, ...]
    zones: tuple[tuple[float, float, float, float], ...]  # local rects to keep free of furniture
    against_wall: bool


def piece_size(rng: np.random.Generator, cls: str) -> tuple[float, float, float]:
    """Width, depth, height of one instance: the median size with a little spread, or a range."""
    w, d, h = (v * rng.uniform(0.92, 1.08) for v in catalog.RECEPTACLE_SIZES[cls])
    if cls in catalog.RECEPTACLE_WIDTH_RANGE:
        lo, hi = catalog.RECEPTACLE_WIDTH_RANGE[cls]
        w = rng.uniform(max(lo, 0.9), min(hi, 2.0))
    if cls in catalog.RECEPTACLE_HEIGHT_RANGE:
        h = rng.uniform(*catalog.RECEPTACLE_HEIGHT_RANGE[cls])
    return round(w, 3), round(d, 3), round(h, 3)


def surface_of(cls: str, w: float, d: float, h: float) -> tuple[float, float, float, float, float]:
    """Local top surface of a piece spanning x in [-w/2, w/2], y in [0, d], front at y = d."""
    x0, x1, y0, y1 = -w / 2, w / 2, 0.0, d
    if cls == "Chair":
        return (x0 + 0.03, y0 + 0.08, x1 - 0.03, y1 - 0.03, 0.46)
    if cls == "ArmChair":
        return (x0 + 0.15, y0 + 0.22, x1 - 0.15, y1 - 0.03, 0.45)
    if cls == "Sofa":
        return (x0 + 0.18, y0 + 0.25, x1 - 0.18, y1 - 0.03, 0.45)
    if cls == "Bed":
        return (x0 + 0.03, y0 + 0.08, x1 - 0.03, y1 - 0.03, 0.55)
    if cls == "Sink":
        return (x0 + 0.08, y0 + 0.08, x1 - 0.08, y1 - 0.08, h - 0.14)
    if cls == "ShelvingUnit":
        return (x0 + 0.03, y0 + 0.02, x1 - 0.03, y1 - 0.02, shelf_heights(h)[-1 if h <= 1.1 else surface_shelf(h)])
    return (x0 + 0.03, y0 + 0.03, x1 - 0.03, y1 - 0.03, h)


def shelf_heights(h: float) -> list[float]:
    """Shelf board heights of a shelving unit of height h (the top board included)."""
    n = max(2, round(h / 0.42))
    return [round(h * k / n, 3) for k in range(1, n + 1)]


def surface_shelf(h: float) -> int:
    """Index of the shelf objects stand on: the highest at most 1.1 m high."""
    heights = shelf_heights(h)
    return max(k for k, z in enumerate(heights) if z <= 1.1 or k == 0)


def single(rng, cls: str, against_wall: bool = True) -> Template:
    w, d, h = piece_size(rng, cls)
    piece = Piece(cls, (-w / 2, WALL_GAP, w / 2, WALL_GAP + d), h, 90, _shift(surface_of(cls, w, d, h), WALL_GAP))
    zones = [(-w / 2, WALL_GAP + d, w / 2, WALL_GAP + d + ACCESS_DEPTH)]
    if not against_wall:
        zones += _ring(piece.rect)
    return Template((piece,), tuple(zones), against_wall)


def _shift(surface, dy: float):
    x0, y0, x1, y1, z = surface
    return (x0, y0 + dy, x1, y1 + dy, z)


def _ring(rect, depth: float = ACCESS_DEPTH):
    x0, y0, x1, y1 = rect
    return [
        (x0 - depth, y0 - depth, x1 + depth, y0),
        (x0 - depth, y1, x1 + depth, y1 + depth),
        (x0 - depth, y0, x0, y1),
        (x1, y0, x1 + depth, y1),
    ]


def bed_group(rng) -> Template:
    w, d, h = piece_size(rng, "Bed")
    pieces = [
        Piece("Bed", (-w / 2, WALL_GAP, w / 2, WALL_GAP + d), h, 90, _shift(surface_of("Bed", w, d, h), WALL_GAP))
    ]
    zones = [(-w / 2, WALL_GAP + d, w / 2, WALL_GAP + d + ACCESS_DEPTH)]
    for side in (-1, 1):
        zones.append(
            (
                w / 2 if side > 0 else -w / 2 - ACCESS_DEPTH,
                WALL_GAP + 0.45,
                w / 2 + ACCESS_DEPTH if side > 0 else -w / 2,
                WALL_GAP + d,
            )
        )
        if rng.random() < 0.8:
            sw, sd, sh = piece_size(rng, "SideTable")
            cx = side * (w / 2 + 0.1 + sw / 2)
            surface = _shift(surface_of("SideTable", sw, sd, sh), WALL_GAP)
            pieces.append(
                Piece(
                    "SideTable",
                    (cx - sw / 2, WALL_GAP, cx + sw / 2, WALL_GAP + sd),
                    sh,
                    90,
                    (surface[0] + cx, surface[1], surface[2] + cx, surface[3], surface[4]),
                )
            )
            zones.append((cx - sw / 2, WALL_GAP + sd, cx + sw / 2, WALL_GAP + sd + ACCESS_DEPTH))
    return Template(tuple(pieces), tuple(zones), True)


def desk_group(rng) -> Template:
    w, d, h = piece_size(rng, "Desk")
    desk = Piece("Desk", (-w / 2, WALL_GAP, w / 2, WALL_GAP + d), h, 90, _shift(surface_of("Desk", w, d, h), WALL_GAP))
    cw, cd, ch = piece_size(rng, "Chair")
    cx = (1 if rng.random() < 0.5 else -1) * (w / 4)
    y0 = WALL_GAP + d + 0.05
    # The chair faces the desk; its seat surface is written in its own frame turned by 180 degrees.
    seat = surface_of("Chair", cw, cd, ch)
    chair = Piece(
        "Chair",
        (cx - cw / 2, y0, cx + cw / 2, y0 + cd),
        ch,
        270,
        (cx - seat[2], y0 + cd - seat[3], cx - seat[0], y0 + cd - seat[1], seat[4]),
    )
    zones = [(-w / 2, WALL_GAP + d, w / 2, y0 + cd + ACCESS_DEPTH)]
    return Template((desk, chair), tuple(zones), True)


def dining_group(rng) -> Template:
    """A table with chairs on its long sides, free-standing; its front is one (chair-free) end."""
    w, d, h = piece_size(rng, "DiningTable")
    d = min(d, 1.0)
    table = Piece(
        "DiningTable",
        (-w / 2, -d / 2, w / 2, d / 2),
        h,
        0,
        (-w / 2 + 0.03, -d / 2 + 0.03, w / 2 - 0.03, d / 2 - 0.03, h),
    )
    pieces = [table]
    per_side = 1 if w < 1.3 else 2
    cw, cd, ch = piece_size(rng, "Chair")
    seat = surface_of("Chair", cw, cd, ch)
    for k in range(per_side):
        cx = -w / 2 + w * (k + 0.5) / per_side
        for side in (-1, 1):
            if side > 0:  # above the table, facing down (-y)
                y0, facing = d / 2 + 0.05, 270
                s = (cx - seat[2], y0 + cd - seat[3], cx - seat[0], y0 + cd - seat[1], seat[4])
            else:
                y0, facing = -d / 2 - 0.05 - cd, 90
                s = (cx + seat[0], y0 + seat[1], cx + seat[2], y0 + seat[3], seat[4])
            pieces.append(Piece("Chair", (cx - cw / 2, y0, cx + cw / 2, y0 + cd), ch, facing, s))
    group = (-w / 2, -d / 2 - 0.05 - cd, w / 2, d / 2 + 0.05 + cd)
    return Template(tuple(pieces), tuple(_ring(group)), False)


def living_group(rng) -> Template:
    """TV stand against the wall, a coffee table and a sofa facing the TV."""
    tw, td, th = piece_size(rng, "TVStand")
    kw, kd, kh = piece_size(rng, "CoffeeTable")
    sw, sd, sh = piece_size(rng, "Sofa")
    gap = 0.8
    tv = Piece(
        "TVStand",
        (-tw / 2, WALL_GAP, tw / 2, WALL_GAP + td),
        th,
        90,
        _shift(surface_of("TVStand", tw, td, th), WALL_GAP),
    )
    k0 = WALL_GAP + td + gap
    coffee = Piece(
        "CoffeeTable", (-kw / 2, k0, kw / 2, k0 + kd), kh, 90, _shift(surface_of("CoffeeTable", kw, kd, kh), k0)
    )
    s0 = k0 + kd + gap
    seat = surface_of("Sofa", sw, sd, sh)
    sofa = Piece(
        "Sofa",
        (-sw / 2, s0, sw / 2, s0 + sd),
        sh,
        270,
        (-seat[2], s0 + sd - seat[3], -seat[0], s0 + sd - seat[1], seat[4]),
    )
    width = max(tw, kw, sw) / 2
    zones = (
        (-width, WALL_GAP + td, width, k0),
        (-width, k0 + kd, width, s0),
        (-kw / 2 - ACCESS_DEPTH, k0, -kw / 2, k0 + kd),
        (kw / 2, k0, kw / 2 + ACCESS_DEPTH, k0 + kd),
        (-width, s0 + sd, width, s0 + sd + ACCESS_DEPTH),
    )
    return Template((tv, coffee, sofa), zones, True)


def counter_run(rng, with_sink: bool) -> Template:
    """Counter modules along a wall; the kitchen sink is a module set into the run."""
    depth, height = 0.61, 0.94
    lengths = [round(rng.uniform(0.7, 1.5), 3) for _ in range(2 if with_sink else 1)]
    widths = lengths[:1] + ([0.8] if with_sink else []) + lengths[1:]
    classes = ["CounterTop"] + (["Sink", "CounterTop"] if with_sink else [])
    x, total, pieces = 0.0, sum(widths), []
    for cls, w in zip(classes, widths):
        x0 = x - total / 2
        surface = (
            (x0 + 0.1, WALL_GAP + 0.1, x0 + w - 0.1, WALL_GAP + depth - 0.1, height - 0.15)
            if cls == "Sink"
            else (x0 + 0.03, WALL_GAP + 0.03, x0 + w - 0.03, WALL_GAP + depth - 0.03, height)
        )
        pieces.append(Piece(cls, (x0, WALL_GAP, x0 + w, WALL_GAP + depth), height, 90, surface))
        x += w
    zones = ((-total / 2, WALL_GAP + depth, total / 2, WALL_GAP + depth + ACCESS_DEPTH),)
    return Template(tuple(pieces), zones, True)


def island(rng) -> Template:
    w, d, h = round(rng.uniform(1.2, 2.0), 3), round(rng.uniform(0.7, 1.0), 3), 0.94
    piece = Piece(
        "CounterTop",
        (-w / 2, -d / 2, w / 2, d / 2),
        h,
        90,
        (-w / 2 + 0.03, -d / 2 + 0.03, w / 2 - 0.03, d / 2 - 0.03, h),
    )
    return Template((piece,), tuple(_ring(piece.rect)), False)


# Priority layouts per room type (ProcTHOR places these first), then optional single pieces.
def priority_templates(rng, room_type: str) -> list[list]:
    """Alternatives per priority slot: the first that fits is used."""
    if room_type == "Kitchen":
        slots = [[counter_run(rng, True), counter_run(rng, True)]]
        if rng.random() < 0.6:
            slots.append([counter_run(rng, False)])
        if rng.random() < 0.3:
            slots.append([island(rng)])
        if rng.random() < 0.4:
            slots.append([dining_group(rng)])
        return slots
    if room_type == "LivingRoom":
        slots = [[living_group(rng), single(rng, "TVStand")], [single(rng, "Sofa")]]
        if rng.random() < 0.5:
            slots.append([dining_group(rng)])
        return slots
    if room_type == "Bedroom":
        return [[bed_group(rng), bed_group(rng)], [single(rng, "Dresser")]]
    return [[single(rng, "Sink")]]


OPTIONAL_CLASSES = (
    "ShelvingUnit",
    "Chair",
    "Dresser",
    "ArmChair",
    "Sofa",
    "GarbageCan",
    "SideTable",
    "Desk",
    "CoffeeTable",
    "TVStand",
)


def optional_template(rng, room_type: str) -> Template | None:
    weights = np.array(
        [catalog.room_weight(catalog.RECEPTACLE_ROOM_WEIGHTS, c, room_type) for c in OPTIONAL_CLASSES], dtype=float
    )
    if weights.sum() == 0:
        return None
    cls = OPTIONAL_CLASSES[rng.choice(len(OPTIONAL_CLASSES), p=weights / weights.sum())]
    if cls == "Desk":
        return desk_group(rng)
    free_standing = cls == "CoffeeTable"
    return single(rng, cls, against_wall=not free_standing)


@dataclass
class FloorState:
    """Rasters the placement checks against, shared by all rooms of a home."""

    raster: Raster
    rooms: np.ndarray  # room index per cell, -1 outside
    walls: np.ndarray  # bool
    furniture: np.ndarray  # bool
    kept_free: np.ndarray  # bool: door clearances and the fronts of placed pieces


def wall_faces(walls, room_index: int):
    """(x, y, normal_yaw, length) of each wall face seen from inside a room (ground pieces only)."""
    faces = []
    for wall in walls:
        if wall.bottom != 0 or room_index not in wall.rooms:
            continue
        x0, y0, x1, y1 = wall_rect(wall)
        side = 0 if wall.rooms[0] == room_index else 1
        if wall.start[1] == wall.end[1]:  # along x: room below (side 0) looks at the wall's -y face
            faces.append(((x0 + x1) / 2, y0 if side == 0 else y1, 270 if side == 0 else 90, x1 - x0))
        else:
            faces.append((x0 if side == 0 else x1, (y0 + y1) / 2, 180 if side == 0 else 0, y1 - y0))
    return faces


def _to_world(local, x: float, y: float, yaw: int):
    """Map a local point: local +y becomes the direction `yaw` (the wall's inward normal)."""
    lx, ly = local
    turn = (yaw - 90) % 360
    c, s = {0: (1, 0), 90: (0, 1), 180: (-1, 0), 270: (0, -1)}[turn]
    return (x + c * lx - s * ly, y + s * lx + c * ly)


def _rect_to_world(rect, x, y, yaw):
    a = _to_world(rect[:2], x, y, yaw)
    b = _to_world(rect[2:4], x, y, yaw)
    return (min(a[0], b[0]), min(a[1], b[1]), max(a[0], b[0]), max(a[1], b[1]))


def try_place(state: FloorState, template: Template, room_index: int, x: float, y: float, yaw: int):
    """World pieces [(cls, rect, height, facing, surface)] if the template fits at (x, y, yaw), else None."""
    placed = []
    for piece in template.pieces:
        rect = _rect_to_world(piece.rect, x, y, yaw)
        sl = state.raster.slices(rect)
        # Grown by more than a cell so that no overlap can slip between cell centres.
        grow = state.raster.resolution + 0.001
        grown = state.raster.slices((rect[0] - grow, rect[1] - grow, rect[2] + grow, rect[3] + grow))
        if (
            (state.rooms[sl] != room_index).any()
            or state.walls[grown].any()
            or state.furniture[grown].any()
            or state.kept_free[sl].any()
        ):
            return None
        surface = (*_rect_to_world(piece.surface[:4], x, y, yaw), piece.surface[4])
        placed.append((piece.cls, rect, piece.height, (piece.facing + yaw - 90) % 360, surface))
    zones = [_rect_to_world(z, x, y, yaw) for z in template.zones]
    for zone in zones:
        sl = state.raster.slices(zone)
        if (state.rooms[sl] < 0).any() or state.walls[sl].any() or state.furniture[sl].any():
            return None
    for _, rect, *_ in placed:
        state.furniture[state.raster.slices(rect)] = True
    for zone in zones:
        state.kept_free[state.raster.slices(zone)] = True
    return placed


def place_template(rng, state: FloorState, template: Template, room, walls) -> list | None:
    if template.against_wall:
        faces = [f for f in wall_faces(walls, room.index) if f[3] > 0.3]
        if not faces:
            return None
        lengths = np.array([f[3] for f in faces])
        for _ in range(ATTEMPTS):
            fx, fy, yaw, length = faces[rng.choice(len(faces), p=lengths / lengths.sum())]
            offset = rng.uniform(-length / 2, length / 2)
            x, y = (fx + offset, fy) if yaw in (90, 270) else (fx, fy + offset)
            placed = try_place(state, template, room.index, x, y, yaw)
            if placed:
                return placed
        return None
    areas = np.array([(r[2] - r[0]) * (r[3] - r[1]) for r in room.rects])
    for _ in range(ATTEMPTS):
        r = room.rects[rng.choice(len(room.rects), p=areas / areas.sum())]
        x, y = rng.uniform(r[0], r[2]), rng.uniform(r[1], r[3])
        placed = try_place(state, template, room.index, x, y, int(rng.choice([0, 90, 180, 270])))
        if placed:
            return placed
    return None


def furnish_rooms(rng, state: FloorState, rooms, walls, budget: int) -> list[list]:
    """Pieces placed per room, at most `budget` in all (a scene must fit the model's 32 tokens).

    Priority slots go first, round by round across rooms (every room's first slot, then every
    room's second...), then optional pieces round by round, so a large home stays evenly furnished.
    """
    placed: list[list] = [[] for _ in rooms]

    def place(room, alternatives) -> None:
        for template in alternatives:
            if len(template.pieces) > budget - sum(map(len, placed)):
                continue
            pieces = place_template(rng, state, template, room, walls)
            if pieces:
                placed[room.index] += pieces
                return

    slots = [priority_templates(rng, room.type) for room in rooms]
    for k in range(max(map(len, slots))):
        for room, room_slots in zip(rooms, slots):
            if k < len(room_slots):
                place(room, room_slots[k])
    wishes = [int(np.clip(rng.poisson(room.area / 8.0), 0, 6)) for room in rooms]
    for k in range(max(wishes)):
        for room, wish in zip(rooms, wishes):
            template = optional_template(rng, room.type) if k < wish else None
            if template is not None:
                place(room, [template])
    return placed


def door_zones(door) -> list[tuple[float, float, float, float]]:
    """Floor rectangles kept free on both sides of a door (a corridor for open boundaries)."""
    half = (min(door.width, 1.4) + 0.2) / 2
    x, y = door.center
    if door.axis == "x":
        return [(x - half, y - DOOR_CLEARANCE, x + half, y + DOOR_CLEARANCE)]
    return [(x - DOOR_CLEARANCE, y - half, x + DOOR_CLEARANCE, y + half)]


def to_receptacle(
    index: int, room: int, cls: str, rect, height: float, facing: int, surface, parent: int = -1, base: float = 0.0
) -> Receptacle:
    x0, y0, x1, y1 = rect
    box = ((x0 + x1) / 2, (y0 + y1) / 2, base + height / 2, x1 - x0, y1 - y0, height)
    return Receptacle(
        index,
        cls,
        room,
        tuple(round(float(v), 4) for v in box),
        tuple(round(float(v), 4) for v in surface),
        int(facing),
        parent,
    )


# Small receptacles stand only on furniture whose surface is its top (not on seats or shelves).
FLAT_TOPPED = ("CounterTop", "DiningTable", "Dresser", "TVStand", "SideTable", "Desk", "CoffeeTable")


def place_small_receptacles(rng, home_rooms, receptacles: list[Receptacle], limit: int) -> list[Receptacle]:
    """Plates, pots and boxes on furniture, each with the catalog's chance per furniture instance,
    until the home holds `limit` receptacles."""
    out = list(receptacles)
    for parent in receptacles:
        if parent.cls not in FLAT_TOPPED or len(out) >= limit:
            continue
        room_type = home_rooms[parent.room].type
        taken: list[tuple[float, float, float, float]] = []
        for cls in catalog.SMALL_RECEPTACLES:
            p = catalog.SMALL_RECEPTACLE_SUPPORT[cls].get(parent.cls, 0.0)
            if (
                catalog.room_weight(catalog.RECEPTACLE_ROOM_WEIGHTS, cls, room_type) == 0
                or rng.random() >= p
                or len(out) >= limit
            ):
                continue
            w, d, h = piece_size(rng, cls)
            sx0, sy0, sx1, sy1, z = parent.surface
            if sx1 - sx0 < w + 0.02 or sy1 - sy0 < d + 0.02:
                continue
            for _ in range(10):
                x = rng.uniform(sx0 + w / 2 + 0.01, sx1 - w / 2 - 0.01)
                y = rng.uniform(sy0 + d / 2 + 0.01, sy1 - d / 2 - 0.01)
                rect = (x - w / 2, y - d / 2, x + w / 2, y + d / 2)
                if all(
                    rect[2] + 0.03 <= t[0] or t[2] + 0.03 <= rect[0] or rect[3] + 0.03 <= t[1] or t[3] + 0.03 <= rect[1]
                    for t in taken
                ):
                    taken.append(rect)
                    inset = 0.02
                    surface = (rect[0] + inset, rect[1] + inset, rect[2] - inset, rect[3] - inset, z + 0.02)
                    out.append(
                        to_receptacle(len(out), parent.room, cls, rect, h, parent.facing, surface, parent.index, base=z)
                    )
                    break
    return out
