"""Continuous placement: where on a receptacle's top surface an object stands.

Every receptacle instance j has a potential field over its top surface (x0, y0, x1, y1, z): a few stable
hotspots (Gaussians, fixed by the home seed and j) plus a uniform spread,
    g_j(p) = SPREAD / |surface| + (1 - SPREAD) sum_k w_k N(p; mu_k, diag(s_k^2)).
An object of footprint (w, d) stands with its centre p in the feasible rectangle F (the surface shrunk
by w/2, d/2), so its density is g_j restricted to F and normalised:
    f(p) = g_j(p) 1[p in F] / Z,   Z = SPREAD |F| / |surface| + (1 - SPREAD) sum_k w_k N_k(F),
with N_k(F) a product of two normal CDF differences. Sampling picks a component with probability
proportional to its mass on F, then draws inside F (uniform, or a truncated normal per axis). Objects on
one surface never overlap each other nor the small receptacles (Plate, Pot, Box) standing on it: a draw
that would is rejected, and after REJECTION_TRIES the field is drawn from on a grid of free centres
(GRID_STEP apart, plus the centres pushed against an obstacle, so no free region is missed). The box rests on the surface: cz = z + sz / 2. An object keeps its box while it stays on the
same receptacle.

Room is guaranteed by a per-home `surface_plan`: every surface admits a set of objects whose footprints
pack (bottom-left) around its small receptacles, and each admitted object owns its packed slot. An
object keeps out of the other admitted objects' slots, so its own slot is free whenever it arrives,
whatever the others do; the habits never send an object to a surface that did not admit it.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.special import ndtr, ndtri

from sim import catalog
from sim.homespec import HomeSpec

SPREAD = 0.2  # weight of the uniform part of every field
MAX_HOTSPOTS = 3
HOTSPOT_SIGMA = (0.06, 0.18)  # hotspot standard deviation as a fraction of the surface side
REJECTION_TRIES = 32
GRID_STEP = 0.02  # metres
_HOTSPOT_STREAM = 0x40750  # keeps the hotspot draws apart from any other use of the home seed


class PlacementError(RuntimeError):
    """No free spot is left on a surface for an object."""


@dataclass(frozen=True)
class PlacementField:
    """The potential field of one receptacle's top surface (see the module docstring)."""

    surface: tuple[float, float, float, float, float]  # (x0, y0, x1, y1, z)
    centres: np.ndarray  # mu_k [H, 2]
    sigmas: np.ndarray  # s_k [H, 2]
    weights: np.ndarray  # w_k [H], summing to 1

    def feasible(self, footprint: tuple[float, float]) -> tuple[float, float, float, float]:
        """F: the rectangle of centres that keep a (w, d) footprint on the surface."""
        x0, y0, x1, y1, _ = self.surface
        w, d = footprint
        return (x0 + w / 2, y0 + d / 2, x1 - w / 2, y1 - d / 2)

    def component_masses(self, rect) -> np.ndarray:
        """Unnormalised mass of [uniform, hotspot_1..H] on a rectangle of centres, [H + 1]."""
        x0, y0, x1, y1, _ = self.surface
        fx0, fy0, fx1, fy1 = rect
        uniform = SPREAD * max(fx1 - fx0, 0.0) * max(fy1 - fy0, 0.0) / ((x1 - x0) * (y1 - y0))
        lo = (np.array([fx0, fy0]) - self.centres) / self.sigmas
        hi = (np.array([fx1, fy1]) - self.centres) / self.sigmas
        hot = (1 - SPREAD) * self.weights * np.prod(_normal_mass(lo, hi), axis=1)
        return np.concatenate([[uniform], hot])

    def density(self, footprint: tuple[float, float], xy: np.ndarray) -> np.ndarray:
        """f(p) for centres xy [..., 2] of a (w, d) footprint; 0 outside F."""
        x0, y0, x1, y1, _ = self.surface
        rect = self.feasible(footprint)
        xy = np.asarray(xy, dtype=np.float64)
        z = (xy[..., None, :] - self.centres) / self.sigmas
        gauss = np.exp(-0.5 * (z ** 2).sum(-1)) / (2 * np.pi * np.prod(self.sigmas, axis=1))
        g = SPREAD / ((x1 - x0) * (y1 - y0)) + (1 - SPREAD) * gauss @ self.weights
        inside = ((xy[..., 0] >= rect[0]) & (xy[..., 0] <= rect[2]) & (xy[..., 1] >= rect[1])
                  & (xy[..., 1] <= rect[3]))
        total = self.component_masses(rect).sum()
        return np.where(inside & (total > 0), g / max(total, 1e-300), 0.0)

    def sample(self, footprint: tuple[float, float], rng: np.random.Generator, n: int = 1) -> np.ndarray:
        """n independent centres [n, 2] from f (ignoring other objects)."""
        rect = np.array(self.feasible(footprint))
        lo_xy, hi_xy = rect[:2], rect[2:]
        masses = self.component_masses(tuple(rect))
        if masses.sum() <= 0:  # the footprint exactly fills the surface: one centre left
            return np.tile((lo_xy + hi_xy) / 2, (n, 1))
        comp = rng.choice(len(masses), size=n, p=masses / masses.sum())
        hot = np.maximum(comp - 1, 0)
        mu, s = self.centres[hot], self.sigmas[hot]
        normal = mu + s * _truncated_normal((lo_xy - mu) / s, (hi_xy - mu) / s, rng.random((n, 2)))
        uniform = lo_xy + (hi_xy - lo_xy) * rng.random((n, 2))
        return np.clip(np.where((comp == 0)[:, None], uniform, normal), lo_xy, hi_xy)


def _normal_mass(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """P(lo < N(0, 1) < hi), computed on the side of the tail that keeps precision."""
    upper = lo > 0
    return np.where(upper, ndtr(-lo) - ndtr(-hi), ndtr(hi) - ndtr(lo))


def _truncated_normal(lo: np.ndarray, hi: np.ndarray, u: np.ndarray) -> np.ndarray:
    """N(0, 1) conditioned on (lo, hi) from uniforms u, inverting the CDF on the precise side."""
    flip = lo > 0  # sample -X on (-hi, -lo), where the CDF values are not all close to 1
    a, b = np.where(flip, -hi, lo), np.where(flip, -lo, hi)
    ca, cb = ndtr(a), ndtr(b)
    x = np.clip(ndtri(ca + (cb - ca) * u), a, b)
    return np.where(flip, -x, x)


@functools.lru_cache(maxsize=64)
def placement_fields(home: HomeSpec) -> tuple[PlacementField, ...]:
    """The field of every receptacle; hotspots are a pure function of (home.seed, receptacle index)."""
    fields = []
    for rec in home.receptacles:
        rng = np.random.default_rng([home.seed, rec.index, _HOTSPOT_STREAM])
        x0, y0, x1, y1, _ = rec.surface
        n = int(rng.integers(1, MAX_HOTSPOTS + 1))
        side = np.array([x1 - x0, y1 - y0])
        centres = np.array([x0, y0]) + side * rng.uniform(0.1, 0.9, size=(n, 2))
        sigmas = side * rng.uniform(*HOTSPOT_SIGMA, size=(n, 2))
        fields.append(PlacementField(rec.surface, centres, sigmas, rng.dirichlet(np.full(n, 2.0))))
    return tuple(fields)


def footprint_on(size, surface) -> tuple[float, float]:
    """(w, d) of an object of `size` on `surface`: as it lies, else turned by 90 degrees."""
    w, d = surface[2] - surface[0], surface[3] - surface[1]
    if size[0] <= w and size[1] <= d:
        return float(size[0]), float(size[1])
    if size[1] <= w and size[0] <= d:
        return float(size[1]), float(size[0])
    raise PlacementError(f"an object of footprint {size[0]:.2f} x {size[1]:.2f} m does not fit on a "
                         f"{w:.2f} x {d:.2f} m surface either way round; it is not compatible with it")


def placement_density(home: HomeSpec, rec_index: int, size, xy) -> np.ndarray:
    """Density of an object's centre xy [..., 2] on receptacle `rec_index` (per m^2, free surface)."""
    field = placement_fields(home)[rec_index]
    return field.density(footprint_on(size, field.surface), xy)


def _overlaps(rect, others) -> bool:
    """Interior overlap of a floor rectangle with any of `others` (touching is allowed)."""
    return any(rect[0] < o[2] - 1e-9 and o[0] < rect[2] - 1e-9 and rect[1] < o[3] - 1e-9 and o[1] < rect[3] - 1e-9
               for o in others)


def _rect(box) -> tuple[float, float, float, float]:
    return (box[0] - box[3] / 2, box[1] - box[4] / 2, box[0] + box[3] / 2, box[1] + box[4] / 2)


def sample_on_receptacle(home: HomeSpec, rec_index: int, size, rng: np.random.Generator, occupied=(),
                         keep_clear=()) -> tuple[float, float, float, float, float, float]:
    """A box for an object of `size` (sx, sy, sz) on receptacle `rec_index`, drawn from its field.

    `occupied` are the boxes of the objects already there and `keep_clear` floor rectangles reserved
    for others; the small receptacles standing on it are added here. Draws from the field, rejecting
    overlaps, then draws from the field restricted to a grid of free centres that misses no free region.
    """
    return _sample_box(_surfaces(home), rec_index, size, rng, [_rect(b) for b in occupied] + list(keep_clear))


@dataclass(frozen=True)
class _Surfaces:
    """Per-home lookups placement needs on every call (fetched once: hashing a HomeSpec is not free)."""

    seed: int
    classes: tuple[str, ...]
    receptacle_classes: tuple[str, ...]
    fields: tuple[PlacementField, ...]
    children: tuple[tuple[tuple[float, float, float, float], ...], ...]  # small receptacles on each
    plan: "SurfacePlan"


@functools.lru_cache(maxsize=64)
def _surfaces(home: HomeSpec) -> _Surfaces:
    children = tuple(tuple(_rect(r.box) for r in home.receptacles if r.parent == j) for j in range(len(home.receptacles)))
    return _Surfaces(home.seed, tuple(o.cls for o in home.objects), tuple(r.cls for r in home.receptacles),
                     placement_fields(home), children, surface_plan(home))


def _sample_box(surf: _Surfaces, rec_index: int, size, rng: np.random.Generator, blocked):
    fld = surf.fields[rec_index]
    w, d = footprint_on(size, fld.surface)
    blocked = list(blocked) + list(surf.children[rec_index])
    z = fld.surface[4] + size[2] / 2

    def box(cx, cy):
        return (cx, cy, z, w, d, float(size[2]))

    rects = np.asarray(blocked, dtype=float).reshape(-1, 4)
    x0, y0, x1, y1 = (rects[:, k] for k in range(4))

    def clear(cx: np.ndarray, cy: np.ndarray) -> np.ndarray:
        """Which centres keep the footprint off every blocked rectangle (touching is allowed)."""
        cx, cy = np.asarray(cx)[..., None], np.asarray(cy)[..., None]
        overlap = ((cx - w / 2 < x1 - 1e-9) & (x0 < cx + w / 2 - 1e-9)
                   & (cy - d / 2 < y1 - 1e-9) & (y0 < cy + d / 2 - 1e-9))
        return ~overlap.any(axis=-1)

    centres = fld.sample((w, d), rng, REJECTION_TRIES)
    ok = np.flatnonzero(clear(centres[:, 0], centres[:, 1]))
    if len(ok):
        return box(float(centres[ok[0], 0]), float(centres[ok[0], 1]))
    # A GRID_STEP grid plus the centres pushed against something: sliding any free centre left, then
    # down, stops at x in {fx0, o.x1 + w/2}, y in {fy0, o.y1 + d/2} and stays free, so none is missed.
    fx0, fy0, fx1, fy1 = fld.feasible((w, d))
    xs = np.concatenate([np.linspace(fx0, fx1, max(2, int(math.ceil((fx1 - fx0) / GRID_STEP)) + 1)),
                         [o[2] + w / 2 for o in blocked]])
    ys = np.concatenate([np.linspace(fy0, fy1, max(2, int(math.ceil((fy1 - fy0) / GRID_STEP)) + 1)),
                         [o[3] + d / 2 for o in blocked]])
    xs, ys = xs[xs <= fx1 + 1e-12], ys[ys <= fy1 + 1e-12]
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    weights = np.where(clear(gx, gy), fld.density((w, d), np.stack([gx, gy], axis=-1)), 0.0).ravel()
    if weights.sum() <= 0:
        raise PlacementError(f"no free spot for a {w:.2f} x {d:.2f} m object on receptacle {rec_index} "
                             f"({surf.receptacle_classes[rec_index]}) of home {surf.seed}: {len(blocked)} "
                             f"things block it; send only objects that surface_plan admitted there")
    k = int(rng.choice(weights.size, p=weights / weights.sum()))
    return box(float(gx.ravel()[k]), float(gy.ravel()[k]))


@dataclass(frozen=True)
class SurfacePlan:
    """Which objects each surface admits, and the slot (floor rectangle) each admitted object owns."""

    slots: dict[tuple[int, int], tuple[float, float, float, float]] = field(default_factory=dict)

    def admitted(self, rec_index: int) -> list[int]:
        return sorted(i for i, rec in self.slots if rec == rec_index)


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
        spot = next(((x, y) for y in ys for x in xs
                     if x + w <= x1 + 1e-9 and y + d <= y1 + 1e-9 and not _overlaps((x, y, x + w, y + d), placed)),
                    None)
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
        return catalog.compatibility(cls, recs[rec].cls) * catalog.room_weight(catalog.OBJECT_ROOM_WEIGHTS, cls, room_type)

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
            raise PlacementError(f"{home.objects[i].cls} fits on none of its receptacles in home {home.seed} "
                                 f"next to the objects admitted before it; the home needs more surfaces")
    pairs = sorted((-preference(i, rec), i, rec) for i in range(len(sizes)) for rec in candidates[i])
    for _, i, rec in pairs:
        admit(i, rec)
    return SurfacePlan(slots)


def place_objects(home: HomeSpec, assignment_t, rng: np.random.Generator, previous_assignment=None,
                  previous_boxes=None) -> np.ndarray:
    """Boxes [N_obj, 6] of every object given its receptacle at one hour.

    Objects on the same receptacle as in `previous_assignment` keep their `previous_boxes`; the others
    are placed in object order on what is left free, clear of the slots reserved for other objects.
    """
    assignment_t = np.asarray(assignment_t)
    n = len(home.objects)
    if assignment_t.shape != (n,):
        raise ValueError(f"assignment_t must hold one receptacle index per object ({n}), "
                         f"got shape {assignment_t.shape}")
    return _place(_surfaces(home), [o.size for o in home.objects], assignment_t, rng, previous_assignment, previous_boxes)


def _place(surf: _Surfaces, sizes, assignment_t, rng, previous_assignment, previous_boxes) -> np.ndarray:
    boxes = np.zeros((len(sizes), 6))
    keep = np.zeros(len(sizes), dtype=bool)
    if previous_assignment is not None:
        keep = np.asarray(previous_assignment) == assignment_t
        boxes[keep] = np.asarray(previous_boxes)[keep]
    for i in np.flatnonzero(~keep):
        rec = int(assignment_t[i])
        if (i, rec) not in surf.plan.slots:
            raise PlacementError(f"{surf.classes[i]} is on receptacle {rec}, which surface_plan did not "
                                 f"admit it to; assignments must come from sim.habits")
        occupied = [_rect(boxes[j]) for j in range(len(sizes))
                    if j != i and assignment_t[j] == rec and (keep[j] or j < i)]
        others = [surf.plan.slots[j, rec] for j in surf.plan.admitted(rec) if j != i]
        boxes[i] = _sample_box(surf, rec, sizes[i], rng, occupied + others)
    return boxes


def trajectory_boxes(home: HomeSpec, assignment: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Boxes [T, N_obj, 6] along an assignment [T, N_obj]; a box changes only when its object moves."""
    assignment = np.asarray(assignment)
    surf, sizes = _surfaces(home), [o.size for o in home.objects]
    out = np.zeros(assignment.shape + (6,))
    out[0] = place_objects(home, assignment[0], rng)
    for t in range(1, len(assignment)):
        if np.array_equal(assignment[t], assignment[t - 1]):
            out[t] = out[t - 1]
        else:
            out[t] = _place(surf, sizes, assignment[t], rng, assignment[t - 1], out[t - 1])
    return out
