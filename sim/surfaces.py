"""Receptacle top surfaces: how an object's footprint lies on one, and the per-home plan of room on them.

Room is guaranteed by a per-home `surface_plan`: every surface admits a set of objects whose footprints
pack (bottom-left) around its small receptacles, and each admitted object owns its packed slot. An
object keeps out of the other admitted objects' slots, so its own slot is free whenever it arrives,
whatever the others do; the habits never send an object to a surface that did not admit it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

from sim import catalog
from sim.homespec import HomeSpec


class PlacementError(RuntimeError):
    """No free spot is left on a surface for an object."""


def footprint_on(size, surface) -> tuple[float, float]:
    """(w, d) of an object of `size` on `surface`: as it lies, else turned by 90 degrees."""
    w, d = surface[2] - surface[0], surface[3] - surface[1]
    if size[0] <= w and size[1] <= d:
        return float(size[0]), float(size[1])
    if size[1] <= w and size[0] <= d:
        return float(size[1]), float(size[0])
    raise PlacementError(
        f"an object of footprint {size[0]:.2f} x {size[1]:.2f} m does not fit on a "
        f"{w:.2f} x {d:.2f} m surface either way round; it is not compatible with it"
    )


def _overlaps(rect, others) -> bool:
    """Interior overlap of a floor rectangle with any of `others` (touching is allowed)."""
    return any(
        rect[0] < o[2] - 1e-9 and o[0] < rect[2] - 1e-9 and rect[1] < o[3] - 1e-9 and o[1] < rect[3] - 1e-9
        for o in others
    )


def _rect(box) -> tuple[float, float, float, float]:
    return (box[0] - box[3] / 2, box[1] - box[4] / 2, box[0] + box[3] / 2, box[1] + box[4] / 2)


@dataclass(frozen=True)
class SurfacePlan:
    """Which objects each surface admits, and the slot (floor rectangle) each admitted object owns."""

    slots: dict[tuple[int, int], tuple[float, float, float, float]] = field(default_factory=dict)

    def admitted(self, rec_index: int) -> list[int]:
        return list(self._admitted.get(rec_index, ()))

    @functools.cached_property
    def _admitted(self) -> dict[int, tuple[int, ...]]:
        out: dict[int, list[int]] = {}
        for i, rec in sorted(self.slots):
            out.setdefault(rec, []).append(i)
        return {rec: tuple(members) for rec, members in out.items()}


def pack(home: HomeSpec, rec_index: int, sizes) -> list[tuple[float, float, float, float]] | None:
    """Bottom-left packing of footprints around the small receptacles on a surface, or None.

    Larger footprints go first; each takes the lowest, then leftmost, free position among the
    corners made by the surface edges and what is already there. Returns the rects in `sizes` order.
    """
    surface = home.receptacles[rec_index].surface
    x0, y0, x1, y1, _ = surface
    try:
        prints = [footprint_on(size, surface) for size in sizes]
    except PlacementError:
        return None
    placed = [_rect(r.box) for r in home.receptacles if r.parent == rec_index]
    out: list = [None] * len(prints)
    for i in sorted(range(len(prints)), key=lambda i: (-prints[i][0] * prints[i][1], i)):
        w, d = prints[i]
        xs = sorted({x0, *(o[2] for o in placed)})
        ys = sorted({y0, *(o[3] for o in placed)})
        spot = next(
            (
                (x, y)
                for y in ys
                for x in xs
                if x + w <= x1 + 1e-9 and y + d <= y1 + 1e-9 and not _overlaps((x, y, x + w, y + d), placed)
            ),
            None,
        )
        if spot is None:
            return None
        out[i] = (spot[0], spot[1], spot[0] + w, spot[1] + d)
        placed.append(out[i])
    return out


@functools.lru_cache(maxsize=64)
def surface_plan(home: HomeSpec) -> SurfacePlan:
    """Admit (object, receptacle) pairs while each surface's admitted footprints still `pack`.

    Pairs are ranked by the catalog's preference compat(cls, type) * roomweight(cls, room). First every
    object gets its most preferred place that still admits it (objects with the fewest candidates first,
    larger surfaces first among equals), so each keeps somewhere to be; then all other pairs in rank order.
    """
    recs = home.receptacles
    sizes = [o.size for o in home.objects]
    candidates = [home.compatible_receptacles(o.cls) for o in home.objects]

    def preference(i: int, rec: int) -> float:
        cls = home.objects[i].cls
        room_type = home.rooms[recs[rec].room].type
        return catalog.compatibility(cls, recs[rec].cls) * catalog.room_weight(
            catalog.OBJECT_ROOM_WEIGHTS, cls, room_type
        )

    def area(rec: int) -> float:
        x0, y0, x1, y1, _ = recs[rec].surface
        return (x1 - x0) * (y1 - y0)

    admitted: dict[int, list[int]] = {}
    slots: dict[tuple[int, int], tuple[float, float, float, float]] = {}

    def admit(i: int, rec: int) -> bool:
        if (i, rec) in slots:
            return False
        members = admitted.get(rec, []) + [i]
        rects = pack(home, rec, [sizes[j] for j in members])
        if rects is None:
            return False
        admitted[rec] = members
        slots.update({(j, rec): r for j, r in zip(members, rects)})
        return True

    def ranked(i: int) -> list[int]:
        return sorted(candidates[i], key=lambda rec: (-preference(i, rec), -area(rec), rec))

    for i in sorted(range(len(sizes)), key=lambda i: (len(candidates[i]), i)):
        if not any(admit(i, rec) for rec in ranked(i)):
            raise PlacementError(
                f"{home.objects[i].cls} fits on none of its receptacles in home {home.seed} "
                f"next to the objects admitted before it; the home needs more surfaces"
            )
    pairs = sorted((-preference(i, rec), i, rec) for i in range(len(sizes)) for rec in candidates[i])
    for _, i, rec in pairs:
        admit(i, rec)
    return SurfacePlan(slots)
