"""`HomeSpec`: the data contract of a procedural home, its JSON form and its validation.

Conventions: z-up, metres. A box is `(cx, cy, cz, sx, sy, sz)`, axis-aligned, centre-size.
A rectangle is `(x0, y0, x1, y1)` with x0 < x1, y0 < y1. Furniture is rotated only by multiples of
90 degrees, so its box stays axis-aligned; `facing` is the yaw (degrees) of the direction its front
looks at (0 = +x, 90 = +y, 180 = -x, 270 = -y).
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

from sim import catalog

Box = tuple[float, float, float, float, float, float]
Rect = tuple[float, float, float, float]

BOUND_MIN, BOUND_MAX = -0.5, 34.0  # the FlowMaps paper's fixed centre bound, metres
MAX_OBJECTS = 15
MAX_TOKENS = 32  # receptacles + objects: the scene must fit the model's S = 32 tokens
FACINGS = (0, 90, 180, 270)
DOOR_KINDS = ("door", "open", "exterior")


class HomeSpecError(ValueError):
    """A HomeSpec (or its JSON) that breaks the contract; the message names the field."""


@dataclass(frozen=True)
class Room:
    index: int
    type: str
    rects: tuple[Rect, ...]  # disjoint rectangles whose union is the floor of the room

    @property
    def area(self) -> float:
        return sum((x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in self.rects)


@dataclass(frozen=True)
class Wall:
    """A solid, axis-aligned wall piece (door openings are already cut out)."""

    start: tuple[float, float]
    end: tuple[float, float]
    thickness: float
    height: float
    rooms: tuple[int, int]  # room indices on either side, -1 = outside
    bottom: float = 0.0  # lintels above doors start at the door height


@dataclass(frozen=True)
class Door:
    """An opening in a wall line: a door, an open boundary (no wall at all), or the exterior door."""

    center: tuple[float, float]
    width: float
    axis: str  # "x" when the wall line runs along x, "y" when it runs along y
    rooms: tuple[int, int]  # -1 = outside
    kind: str  # one of DOOR_KINDS
    height: float


@dataclass(frozen=True)
class Receptacle:
    index: int
    cls: str
    room: int
    box: Box
    surface: tuple[float, float, float, float, float]  # (x0, y0, x1, y1, z): where objects stand
    facing: int
    parent: int = -1  # the furniture a Plate/Pot/Box stands on, -1 for floor furniture


@dataclass(frozen=True)
class DynamicObject:
    cls: str
    size: tuple[float, float, float]  # (sx, sy, sz) as it lies on a surface


@dataclass(frozen=True)
class HomeSpec:
    seed: int
    room_spec: str
    cell_size: float
    ceiling_height: float
    rooms: tuple[Room, ...]
    walls: tuple[Wall, ...]
    doors: tuple[Door, ...]
    receptacles: tuple[Receptacle, ...]
    objects: tuple[DynamicObject, ...]

    @property
    def area(self) -> float:
        return sum(room.area for room in self.rooms)

    def receptacle_boxes(self):
        import numpy as np

        return np.array([r.box for r in self.receptacles], dtype=np.float64).reshape(-1, 6)

    def compatible_receptacles(self, object_class: str) -> list[int]:
        """Indices of the receptacle instances that can hold `object_class` in this home."""
        size = next(o.size for o in self.objects if o.cls == object_class)
        return [r.index for r in self.receptacles if is_compatible(self, object_class, size, r)]

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), indent=1, sort_keys=True) + "\n"

    @staticmethod
    def from_json(text: str) -> HomeSpec:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise HomeSpecError(f"not a HomeSpec JSON file: {exc.msg} at line {exc.lineno}") from None
        home = _build(HomeSpec, data, "home")
        validate(home)
        return home

    @staticmethod
    def load(path: str | Path) -> HomeSpec:
        path = Path(path)
        if not path.is_file():
            raise HomeSpecError(f"{path}: no such file")
        try:
            return HomeSpec.from_json(path.read_text())
        except UnicodeDecodeError:
            raise HomeSpecError(f"{path}: not a text (JSON) file") from None
        except HomeSpecError as exc:
            raise HomeSpecError(f"{path}: {exc}") from None

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.to_json())


def fits_on_surface(size: tuple[float, float, float], surface) -> bool:
    """An object fits if its footprint (either way round) lies within the surface rectangle."""
    w, d = surface[2] - surface[0], surface[3] - surface[1]
    sx, sy = size[0], size[1]
    return (sx <= w and sy <= d) or (sy <= w and sx <= d)


def is_compatible(home: HomeSpec, object_class: str, size, rec: Receptacle) -> bool:
    room_type = home.rooms[rec.room].type
    return (
        catalog.compatibility(object_class, rec.cls) > 0
        and catalog.room_weight(catalog.OBJECT_ROOM_WEIGHTS, object_class, room_type) > 0
        and fits_on_surface(size, rec.surface)
    )


def _build(cls, data, where: str):
    """Build dataclass `cls` from parsed JSON, naming the field on any mismatch."""
    if not isinstance(data, dict):
        raise HomeSpecError(f"{where}: expected an object, got {type(data).__name__}")
    kwargs = {}
    for field in dataclasses.fields(cls):
        name = f"{where}.{field.name}"
        if field.name not in data:
            if field.default is not dataclasses.MISSING:
                continue
            raise HomeSpecError(f"{name}: missing field")
        kwargs[field.name] = _convert(field.type, data[field.name], name)
    unknown = sorted(set(data) - {f.name for f in dataclasses.fields(cls)})
    if unknown:
        raise HomeSpecError(f"{where}.{unknown[0]}: unknown field")
    return cls(**kwargs)


_ELEMENT_TYPES = {f"tuple[{c.__name__}, ...]": c for c in (Room, Wall, Door, Receptacle, DynamicObject)}


def _convert(type_name: str, value, where: str):
    if type_name in _ELEMENT_TYPES:
        if not isinstance(value, list):
            raise HomeSpecError(f"{where}: expected a list")
        return tuple(_build(_ELEMENT_TYPES[type_name], v, f"{where}[{i}]") for i, v in enumerate(value))
    if type_name == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise HomeSpecError(f"{where}: expected an integer, got {value!r}")
        return value
    if type_name == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise HomeSpecError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if type_name == "str":
        if not isinstance(value, str):
            raise HomeSpecError(f"{where}: expected a string, got {value!r}")
        return value
    # Tuples of numbers (points, boxes, rectangles), possibly nested (room rectangles).
    if not isinstance(value, list):
        raise HomeSpecError(f"{where}: expected a list of numbers, got {value!r}")
    inner = "int" if type_name == "tuple[int, int]" else "float"
    return tuple(
        _convert("tuple", v, f"{where}[{i}]") if isinstance(v, list) else _convert(inner, v, f"{where}[{i}]")
        for i, v in enumerate(value)
    )


def _expect_len(value, n: int, where: str) -> None:
    if len(value) != n:
        raise HomeSpecError(f"{where}: expected {n} numbers, got {len(value)}")


def boxes_overlap(a: Box, b: Box, tol: float = 1e-6) -> bool:
    """True when two boxes share interior volume (touching faces do not count)."""
    return all(abs(a[k] - b[k]) < (a[k + 3] + b[k + 3]) / 2 - tol for k in range(3))


def validate(home: HomeSpec) -> None:
    """Check the contract; raise HomeSpecError naming the first offending field."""
    n_rooms = len(home.rooms)
    for i, room in enumerate(home.rooms):
        where = f"home.rooms[{i}]"
        if room.type not in catalog.ROOM_TYPES:
            raise HomeSpecError(
                f"{where}.type: unknown room type {room.type!r} (known: {', '.join(catalog.ROOM_TYPES)})"
            )
        if room.index != i:
            raise HomeSpecError(f"{where}.index: is {room.index}, expected {i}")
        for k, rect in enumerate(room.rects):
            _expect_len(rect, 4, f"{where}.rects[{k}]")
            _check_in_bound(rect, f"{where}.rects[{k}]")
    for i, wall in enumerate(home.walls):
        for end in ("start", "end"):
            _expect_len(getattr(wall, end), 2, f"home.walls[{i}].{end}")
            _check_in_bound(getattr(wall, end), f"home.walls[{i}].{end}")
        _check_rooms(wall.rooms, n_rooms, f"home.walls[{i}].rooms")
    for i, door in enumerate(home.doors):
        if door.kind not in DOOR_KINDS:
            raise HomeSpecError(
                f"home.doors[{i}].kind: unknown door kind {door.kind!r} (known: {', '.join(DOOR_KINDS)})"
            )
        if door.axis not in ("x", "y"):
            raise HomeSpecError(f"home.doors[{i}].axis: expected 'x' or 'y', got {door.axis!r}")
        _check_rooms(door.rooms, n_rooms, f"home.doors[{i}].rooms")
    recs = home.receptacles
    for i, rec in enumerate(recs):
        where = f"home.receptacles[{i}]"
        if rec.cls not in catalog.RECEPTACLE_ID:
            raise HomeSpecError(f"{where}.cls: unknown receptacle class {rec.cls!r}")
        if rec.index != i:
            raise HomeSpecError(f"{where}.index: is {rec.index}, expected {i}")
        if not 0 <= rec.room < n_rooms:
            raise HomeSpecError(f"{where}.room: {rec.room} is not a room index (0..{n_rooms - 1})")
        if rec.facing not in FACINGS:
            raise HomeSpecError(f"{where}.facing: {rec.facing} is not one of {FACINGS}")
        _expect_len(rec.box, 6, f"{where}.box")
        _expect_len(rec.surface, 5, f"{where}.surface")
        if min(rec.box[3:]) <= 0:
            raise HomeSpecError(f"{where}.box: sizes must be positive, got {rec.box[3:]}")
        lo = [rec.box[k] - rec.box[k + 3] / 2 for k in range(3)]
        hi = [rec.box[k] + rec.box[k + 3] / 2 for k in range(3)]
        _check_in_bound((*lo, *hi), f"{where}.box")
        if rec.parent != -1:
            if not 0 <= rec.parent < len(recs) or recs[rec.parent].parent != -1:
                raise HomeSpecError(f"{where}.parent: {rec.parent} is not a floor-furniture index")
            if rec.cls not in catalog.SMALL_RECEPTACLES:
                raise HomeSpecError(f"{where}.parent: only {', '.join(catalog.SMALL_RECEPTACLES)} stand on furniture")
    for i in range(len(recs)):
        for j in range(i + 1, len(recs)):
            if boxes_overlap(recs[i].box, recs[j].box):
                raise HomeSpecError(
                    f"home.receptacles[{j}].box: overlaps receptacles[{i}] ({recs[j].cls} and {recs[i].cls})"
                )
    if len(recs) + len(home.objects) > MAX_TOKENS:
        raise HomeSpecError(
            f"home.receptacles: {len(recs)} receptacles + {len(home.objects)} objects exceed "
            f"the scene's {MAX_TOKENS} tokens"
        )
    if len(home.objects) > MAX_OBJECTS:
        raise HomeSpecError(f"home.objects: {len(home.objects)} objects, at most {MAX_OBJECTS}")
    seen = set()
    for i, obj in enumerate(home.objects):
        where = f"home.objects[{i}]"
        if obj.cls not in catalog.OBJECT_ID:
            raise HomeSpecError(f"{where}.cls: unknown object class {obj.cls!r}")
        if obj.cls in seen:
            raise HomeSpecError(f"{where}.cls: {obj.cls} appears twice (one object per class)")
        seen.add(obj.cls)
        _expect_len(obj.size, 3, f"{where}.size")
        if len(home.compatible_receptacles(obj.cls)) < 2:
            raise HomeSpecError(f"{where}.cls: {obj.cls} has fewer than 2 compatible receptacles in this home")


def _check_rooms(rooms, n_rooms: int, where: str) -> None:
    _expect_len(rooms, 2, where)
    for r in rooms:
        if not -1 <= r < n_rooms:
            raise HomeSpecError(f"{where}: {r} is not a room index (-1..{n_rooms - 1})")


def _check_in_bound(values, where: str) -> None:
    """Floor coordinates must lie in the bound: points (x, y), rects (x0, y0, x1, y1), box corners."""
    xy = list(values) if len(values) in (2, 4) else [values[0], values[1], values[3], values[4]]
    if any(not (BOUND_MIN <= v <= BOUND_MAX) for v in xy):
        raise HomeSpecError(f"{where}: {tuple(values)} lies outside the bound [{BOUND_MIN}, {BOUND_MAX}] m")
