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
(GRID_STEP apart, plus the centres pushed against an obstacle, so no free region is missed). The box rests on
the surface: cz = z + sz / 2. An object keeps its box while it stays on the
same receptacle.

Room comes from the per-home `sim.surfaces.surface_plan`: an object keeps out of the slots it gives
the other objects admitted on its surface.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

from sim.homespec import HomeSpec
from sim.surfaces import PlacementError, SurfacePlan, _rect, footprint_on, surface_plan

import numpy as np
from scipy.special import ndtr, ndtri

SPREAD = 0.2  # weight of the uniform part of every field
MAX_HOTSPOTS = 3
HOTSPOT_SIGMA = (0.06, 0.18)  # hotspot standard deviation as a fraction of the surface side
REJECTION_TRIES = 32
GRID_STEP = 0.02  # metres
_HOTSPOT_STREAM = 0x40750  # keeps the hotspot draws apart from any other use of the home seed


@dataclass(frozen=True)
class PlacementField:
    """The potential field of one receptacle's top surface (see the module docstring)."""

    surface: tuple[float, float, float, float, float]  # (x0, y0, x1, y1, z)
    centres: np.ndarray  # mu_k [H, 2]
    sigmas: np.ndarray  # s_k [H, 2]
    weights: np.ndarray  # w_k [H], summing to 1
    _samplers: dict = field(default_factory=dict, init=False, repr=False, compare=False)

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
        gauss = np.exp(-0.5 * (z**2).sum(-1)) / (2 * np.pi * np.prod(self.sigmas, axis=1))
        g = SPREAD / ((x1 - x0) * (y1 - y0)) + (1 - SPREAD) * gauss @ self.weights
        inside = (xy[..., 0] >= rect[0]) & (xy[..., 0] <= rect[2]) & (xy[..., 1] >= rect[1]) & (xy[..., 1] <= rect[3])
        total = self.component_masses(rect).sum()
        return np.where(inside & (total > 0), g / max(total, 1e-300), 0.0)

    def sample(self, footprint: tuple[float, float], rng: np.random.Generator, n: int = 1) -> np.ndarray:
        """n independent centres [n, 2] from f (ignoring other objects)."""
        return self.sampler(footprint).sample(rng, n)

    def sampler(self, footprint: tuple[float, float]) -> FootprintSampler:
        """The constants of f for one footprint, computed once per footprint (generation draws ~10^5 times)."""
        sampler = self._samplers.get(footprint)
        if sampler is None:
            sampler = self._samplers[footprint] = FootprintSampler.build(self, footprint)
        return sampler


@dataclass(frozen=True)
class FootprintSampler:
    """Draws from f for one footprint: F, the components' CDF and each hotspot's truncation on F.

    Everything that does not depend on the draw is computed once; a draw is then the same arithmetic,
    in the same order and on the same random numbers, as computing it afresh. The component is picked
    by inverting the CDF exactly as `Generator.choice(p=...)` does. The grid density and the grown
    rectangles of the overlap test agree with the direct formulas up to rounding; the data sets they
    generate are byte-identical to those before (tests/sim/test_dataset.py pins them by digest).
    """

    lo: np.ndarray  # F's lower and upper corners, and hi - lo [2]
    hi: np.ndarray
    span: np.ndarray
    cdf: np.ndarray | None  # [H + 1] over [uniform, hotspots], ending in 1; None when F is one centre
    table: np.ndarray  # [1 + H, 7, 2] per component: a, b, Phi(a), Phi(b) - Phi(a), mu, s, sign (one gather a draw)
    mu: np.ndarray  # [H, 2] hotspot centres and standard deviations
    s: np.ndarray
    rect: tuple[float, float, float, float]  # F
    uniform_density: float  # SPREAD / |surface|
    coef: np.ndarray  # [H] (1 - SPREAD) w_k / (2 pi s_kx s_ky)
    total: float  # Z, f's normaliser on F
    grid_x: np.ndarray  # the GRID_STEP grid over F, per axis
    grid_y: np.ndarray

    @functools.cached_property
    def grid_ex(self) -> np.ndarray:
        """[nx, H] coef-weighted x factors of the Gaussians on grid_x (computed when a fallback first needs them)."""
        return _gauss(self.grid_x, self.mu[:, 0], self.s[:, 0]) * self.coef

    @functools.cached_property
    def grid_ey(self) -> np.ndarray:
        """[ny, H] y factors of the Gaussians on grid_y."""
        return _gauss(self.grid_y, self.mu[:, 1], self.s[:, 1])

    @staticmethod
    def build(fld: PlacementField, footprint: tuple[float, float]) -> FootprintSampler:
        rect = np.array(fld.feasible(footprint))
        lo, hi = rect[:2], rect[2:]
        masses = fld.component_masses(tuple(rect))
        cdf = None
        if masses.sum() > 0:
            cdf = (masses / masses.sum()).cumsum()  # as Generator.choice(p=...) builds it
            cdf /= cdf[-1]
        mu, s = fld.centres, fld.sigmas
        zlo, zhi = (lo - mu) / s, (hi - mu) / s
        flip = zlo > 0  # sample -X on (-hi, -lo), where the CDF values are not all close to 1
        a, b = np.where(flip, -zhi, zlo), np.where(flip, -zlo, zhi)
        ca, cb = ndtr(a), ndtr(b)
        table = np.stack([a, b, ca, cb - ca, mu, s, np.where(flip, -1.0, 1.0)], axis=1)
        table = np.concatenate([table[:1], table])  # indexed by component: 0 is the uniform part
        x0, y0, x1, y1, _ = fld.surface
        fx0, fy0, fx1, fy1 = rect
        grid_x = np.linspace(fx0, fx1, max(2, int(math.ceil((fx1 - fx0) / GRID_STEP)) + 1))
        grid_y = np.linspace(fy0, fy1, max(2, int(math.ceil((fy1 - fy0) / GRID_STEP)) + 1))
        coef = (1 - SPREAD) * fld.weights / (2 * np.pi * np.prod(s, axis=1))
        return FootprintSampler(
            lo,
            hi,
            hi - lo,
            cdf,
            table,
            mu,
            s,
            tuple(float(v) for v in rect),
            SPREAD / ((x1 - x0) * (y1 - y0)),
            coef,
            float(masses.sum()),
            grid_x,
            grid_y,
        )

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        if self.cdf is None:  # the footprint exactly fills the surface: one centre left
            return np.tile((self.lo + self.hi) / 2, (n, 1))
        # One draw of the 5n numbers that random(n), random((n, 2)), random((n, 2)) take in turn.
        u = rng.random(5 * n)
        comp = self.cdf.searchsorted(u[:n], side="right")  # choice_index on a cached CDF
        # table row k is hotspot k's (row 0 repeats hotspot 1 for the uniform draws, whose normal is unused)
        a, b, ca, dc, mu, s, sign = self.table[comp].transpose(1, 0, 2)
        # min(max(.)) is np.clip without its Python wrapper, value for value
        x = np.minimum(np.maximum(ndtri(ca + dc * u[n : 3 * n].reshape(n, 2)), a), b)
        normal = mu + s * (sign * x)  # sign * x is exactly where(flip, -x, x)
        uniform = self.lo + self.span * u[3 * n :].reshape(n, 2)
        return np.minimum(np.maximum(np.where((comp == 0)[:, None], uniform, normal), self.lo), self.hi)

    def grid_density(self, extra_x: np.ndarray, extra_y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(xs, ys, f [nx, ny]) on the product of xs = (grid_x, extra_x) and ys = (grid_y, extra_y).

        The Gaussians factor per axis, so f is an outer product (equal to `density` up to rounding);
        the factors on the fixed grid are computed once.
        """
        xs, ys = np.concatenate([self.grid_x, extra_x]), np.concatenate([self.grid_y, extra_y])
        ex = np.concatenate([self.grid_ex, _gauss(extra_x, self.mu[:, 0], self.s[:, 0]) * self.coef])
        ey = np.concatenate([self.grid_ey, _gauss(extra_y, self.mu[:, 1], self.s[:, 1])])
        g = self.uniform_density + ex @ ey.T
        fx0, fy0, fx1, fy1 = self.rect
        inside = ((xs >= fx0) & (xs <= fx1))[:, None] & ((ys >= fy0) & (ys <= fy1))[None, :]
        return xs, ys, np.where(inside & (self.total > 0), g / max(self.total, 1e-300), 0.0)


def _gauss(c: np.ndarray, mu: np.ndarray, s: np.ndarray) -> np.ndarray:
    """[n, H] exp(-z^2 / 2) of coordinates c [n] along one axis, for hotspots of centres mu and deviations s [H]."""
    return np.exp(-0.5 * ((c[:, None] - mu) / s) ** 2)


def _normal_mass(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """P(lo < N(0, 1) < hi), computed on the side of the tail that keeps precision."""
    upper = lo > 0
    return np.where(upper, ndtr(-lo) - ndtr(-hi), ndtr(hi) - ndtr(lo))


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


def rest_on_nearest_surface(points, size, surfaces) -> np.ndarray:
    """Each point [N, 3] moved to the nearest centre where an object of `size` could rest: on one of
    the `surfaces` [R, 5] (x0, y0, x1, y1, z) its footprint fits on, footprint inside the top, box
    standing on it (cz = z + sz / 2). Points are returned unchanged when the object fits on none."""
    points = np.asarray(points, dtype=np.float64)
    lows, highs = [], []
    for surface in np.asarray(surfaces, dtype=np.float64):
        try:
            w, d = footprint_on(size, surface)
        except PlacementError:
            continue
        x0, y0, x1, y1, z = surface
        low = np.array([x0 + w / 2, y0 + d / 2, z + size[2] / 2])
        lows.append(low)
        highs.append(np.maximum(low, [x1 - w / 2, y1 - d / 2, low[2]]))
    if not lows:
        return points.copy()
    candidates = np.clip(points[:, None, :], np.array(lows)[None], np.array(highs)[None])  # [N, R', 3]
    nearest = np.linalg.norm(candidates - points[:, None, :], axis=2).argmin(axis=1)
    return candidates[np.arange(len(points)), nearest]


def placement_density(home: HomeSpec, rec_index: int, size, xy) -> np.ndarray:
    """Density of an object's centre xy [..., 2] on receptacle `rec_index` (per m^2, free surface)."""
    field = placement_fields(home)[rec_index]
    return field.density(footprint_on(size, field.surface), xy)


def sample_on_receptacle(
    home: HomeSpec, rec_index: int, size, rng: np.random.Generator, occupied=(), keep_clear=()
) -> tuple[float, float, float, float, float, float]:
    """A box for an object of `size` (sx, sy, sz) on receptacle `rec_index`, drawn from its field.

    `occupied` are the boxes of the objects already there and `keep_clear` floor rectangles reserved
    for others; the small receptacles standing on it are added here. Draws from the field, rejecting
    overlaps, then draws from the field restricted to a grid of free centres that misses no free region.
    """
    surf = _surfaces(home)
    blocked = [_rect(b) for b in occupied] + list(keep_clear) + list(surf.children[rec_index])
    return _sample_box(surf, rec_index, size, rng, np.asarray(blocked, dtype=float).reshape(-1, 4))


@dataclass(frozen=True)
class _Surfaces:
    """Per-home lookups placement needs on every call (fetched once: hashing a HomeSpec is not free)."""

    seed: int
    classes: tuple[str, ...]
    receptacle_classes: tuple[str, ...]
    fields: tuple[PlacementField, ...]
    children: tuple[tuple[tuple[float, float, float, float], ...], ...]  # small receptacles on each
    plan: SurfacePlan
    _reserved: dict = field(default_factory=dict, repr=False, compare=False)
    _footprints: dict = field(default_factory=dict, repr=False, compare=False)

    def footprint(self, rec_index: int, size) -> tuple:
        """(sampler, w, d, z, grow) of an object of `size` on a receptacle: its field's sampler for the
        footprint, the footprint, the box centre's height and the half footprint less 1e-9 that the
        overlap test grows blocked rectangles by."""
        key = (rec_index, size if isinstance(size, tuple) else tuple(map(float, size)))
        out = self._footprints.get(key)
        if out is None:
            fld = self.fields[rec_index]
            w, d = footprint_on(size, fld.surface)
            grow = np.array([-w / 2 + 1e-9, -d / 2 + 1e-9, w / 2 - 1e-9, d / 2 - 1e-9])
            out = self._footprints[key] = (fld.sampler((w, d)), w, d, fld.surface[4] + size[2] / 2, grow)
        return out

    def reserved(self, i: int, rec_index: int) -> np.ndarray:
        """[R, 4] what object i must keep off on a surface: the other admitted objects' slots, the small receptacles."""
        out = self._reserved.get((i, rec_index))
        if out is None:
            rects = [self.plan.slots[j, rec_index] for j in self.plan._admitted[rec_index] if j != i]
            out = self._reserved[i, rec_index] = np.asarray(
                rects + list(self.children[rec_index]), dtype=float
            ).reshape(-1, 4)
        return out


@functools.lru_cache(maxsize=64)
def _surfaces(home: HomeSpec) -> _Surfaces:
    children = tuple(
        tuple(_rect(r.box) for r in home.receptacles if r.parent == j) for j in range(len(home.receptacles))
    )
    return _Surfaces(
        home.seed,
        tuple(o.cls for o in home.objects),
        tuple(r.cls for r in home.receptacles),
        placement_fields(home),
        children,
        surface_plan(home),
    )


def _sample_box(surf: _Surfaces, rec_index: int, size, rng: np.random.Generator, blocked: np.ndarray):
    """A box on `rec_index` clear of the floor rectangles `blocked` [R, 4] (the small receptacles on it included)."""
    sampler, w, d, z, grow = surf.footprint(rec_index, size)
    # A centre (cx, cy) puts the footprint's interior into blocked rectangle r's iff it lies inside r
    # grown by the half footprint less 1e-9 (touching is allowed): open intervals per axis, [R, 2] each.
    grown = blocked + grow
    centres = sampler.sample(rng, REJECTION_TRIES)
    hit = ((centres[:, None, :] > grown[:, :2]) & (centres[:, None, :] < grown[:, 2:])).all(axis=2).any(axis=1)
    first = int(hit.argmin())  # the first free centre, if any
    if hit[first]:  # none free: draw from a grid of free centres
        cx, cy = _grid_centre(surf, rec_index, sampler, (w, d), blocked, grown, rng)
    else:
        cx, cy = centres[first]
    return (float(cx), float(cy), z, w, d, float(size[2]))


def _grid_centre(
    surf: _Surfaces,
    rec_index: int,
    sampler: FootprintSampler,
    footprint: tuple[float, float],
    blocked: np.ndarray,
    grown: np.ndarray,
    rng: np.random.Generator,
) -> tuple[float, float]:
    """The fallback: a centre drawn from the field restricted to a GRID_STEP grid of centres clear of
    `blocked` [R, 4] (`grown`: the same rectangles grown by the half footprint), plus the centres
    pushed against something."""
    w, d = footprint
    lo, hi = grown[:, :2], grown[:, 2:]

    def across(c: np.ndarray, axis: int) -> np.ndarray:
        """[n, R]: coordinates c [n] on `axis` that fall in each grown rectangle's open interval."""
        c = c[:, None]
        return (c > lo[:, axis]) & (c < hi[:, axis])

    # Sliding any free centre left, then down, stops at x in {fx0, o.x1 + w/2}, y in {fy0, o.y1 + d/2}
    # and stays free, so the grid plus those centres misses no free region.
    extra_x, extra_y = blocked[:, 2] + w / 2, blocked[:, 3] + d / 2
    extra_x, extra_y = extra_x[extra_x <= sampler.rect[2] + 1e-12], extra_y[extra_y <= sampler.rect[3] + 1e-12]
    xs, ys, density = sampler.grid_density(extra_x, extra_y)
    # The grid is a product, so a centre (x, y) is blocked iff some rectangle spans both: a count by matmul.
    hits = across(xs, 0).astype(np.float32) @ across(ys, 1).T.astype(np.float32)
    weights = np.where(hits > 0, 0.0, density).ravel()
    if weights.sum() <= 0:
        raise PlacementError(
            f"no free spot for a {w:.2f} x {d:.2f} m object on receptacle {rec_index} "
            f"({surf.receptacle_classes[rec_index]}) of home {surf.seed}: {len(blocked)} "
            f"things block it; send only objects that surface_plan admitted there"
        )
    k = int(choice_index(rng, weights / weights.sum()))
    return float(xs[k // len(ys)]), float(ys[k % len(ys)])


def choice_index(rng: np.random.Generator, p: np.ndarray, n: int | None = None):
    """`rng.choice(len(p), size=n, p=p)` without its checks: the same inverse-CDF draw on the same number."""
    cdf = p.cumsum()
    cdf /= cdf[-1]
    return cdf.searchsorted(rng.random(n), side="right")


def place_objects(
    home: HomeSpec, assignment_t, rng: np.random.Generator, previous_assignment=None, previous_boxes=None
) -> np.ndarray:
    """Boxes [N_obj, 6] of every object given its receptacle at one hour.

    Objects on the same receptacle as in `previous_assignment` keep their `previous_boxes`; the others
    are placed in object order on what is left free, clear of the slots reserved for other objects.
    """
    assignment_t = np.asarray(assignment_t)
    n = len(home.objects)
    if assignment_t.shape != (n,):
        raise ValueError(
            f"assignment_t must hold one receptacle index per object ({n}), got shape {assignment_t.shape}"
        )
    return _place(
        _surfaces(home), [o.size for o in home.objects], assignment_t, rng, previous_assignment, previous_boxes
    )


def _place(surf: _Surfaces, sizes, assignment_t, rng, previous_assignment, previous_boxes) -> np.ndarray:
    boxes = np.zeros((len(sizes), 6))
    keep = np.zeros(len(sizes), dtype=bool)
    if previous_assignment is not None:
        keep = np.asarray(previous_assignment) == assignment_t
        boxes[keep] = np.asarray(previous_boxes)[keep]
    _move(surf, sizes, assignment_t, rng, boxes, _rects(boxes), keep, np.flatnonzero(~keep))
    return boxes


def _rects(boxes: np.ndarray) -> np.ndarray:
    """Floor rectangles [N, 4] of boxes [N, 6], row by row equal to `_rect`."""
    return np.stack(
        [
            boxes[:, 0] - boxes[:, 3] / 2,
            boxes[:, 1] - boxes[:, 4] / 2,
            boxes[:, 0] + boxes[:, 3] / 2,
            boxes[:, 1] + boxes[:, 4] / 2,
        ],
        axis=1,
    )


def _move(surf: _Surfaces, sizes, assignment_t, rng, boxes, rects, placed, moving) -> None:
    """Place objects `moving` (in order) onto their receptacles, updating boxes, rects and placed in place.

    `placed` marks the objects whose box holds at this hour (kept ones); each placed object joins it.
    """
    for i in moving:
        rec = int(assignment_t[i])
        if (i, rec) not in surf.plan.slots:
            raise PlacementError(
                f"{surf.classes[i]} is on receptacle {rec}, which surface_plan did not "
                f"admit it to; assignments must come from sim.trajectory"
            )
        occupied = rects[placed & (assignment_t == rec)]
        box = _sample_box(surf, rec, sizes[i], rng, np.concatenate([occupied, surf.reserved(i, rec)]))
        boxes[i], rects[i], placed[i] = box, _rect(box), True
