"""One search procedure for every method: a belief over the home's receptacles, the next receptacle
chosen to minimise the expected time to find the object, and evidence from what the camera shows
(docs/reference/search.md).

Belief: the method's masses over receptacles, and a floor (`FLOOR` of the total, spread evenly) on
the compatible receptacles it gives none, so the search never runs out before they do. Each
receptacle's mass sits on points of its top: the method's own (FlowMaps' samples) or a grid over the
top (`GRID` x `GRID`); each point carries an equal share of its receptacle's mass. Where a method has
points of its own, `spread` (`EvidenceRule.spread`, default 0.2) of the top's mass sits on the grid
beside them, so that a part of the right top seen empty does not take the whole top's mass with it.

Evidence: after every control tick, the points of every top that the head camera shows unoccluded
(the segmentation pixel a point projects to belongs to that receptacle) within the success distance
are empty, since the target was not seen; the first time a point is seen it keeps `point_miss` of
its mass (`EvidenceRule.point_miss`, default 0: the hard zero), and is not tested again. A completed visit
multiplies what its top has left by `VISIT_MISS`.

Planner: expected time in control ticks, with travel at `TICKS_PER_M` along the geodesic between
viewing poses plus `SERVICE_TICKS` for the turn and scan of a visit. `greedy` takes the largest
mass / time (CEG's ratio rule); `lookahead` orders the `LOOKAHEAD` heaviest receptacles exactly by
dynamic programming over subsets (legs weighted by the mass still unfound when they are driven) and
visits the first.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass, fields

from sim.homespec import HomeSpec, fits_on_surface

import numpy as np

from eval.core.protocol import SUCCESS_DISTANCE, Belief
from robots.stepping import TICK_S

FLOOR = 0.02
GRID = 4
VISIT_MISS = 0.25
POINT_MISS = 0.0  # the share of its mass a point keeps when first seen empty (--point-miss)
SPREAD = 0.2  # the share of a top's mass a method's own points leave to the grid over the top (--spread);
# measured against 0 on every habit (benchmarks/README.md#belief-search-evidence)
MAX_VISITS_PER_RECEPTACLE = 2
LOOKAHEAD = 7
DRIVE_SPEED = 0.5  # m/s, a typical cruise of the pure-pursuit controller
TICKS_PER_M = 1.0 / (DRIVE_SPEED * TICK_S)
SERVICE_TICKS = 80.0  # turning to face a goal and scanning there
PLANNERS = ("lookahead", "greedy")


def grid_points(surface, size, n: int = GRID) -> np.ndarray:
    """n x n points over a top, inset by half the object's footprint, at the top's height."""
    x0, y0, x1, y1, z = surface
    xs = np.linspace(x0, x1, 2 * n + 1)[1::2]
    ys = np.linspace(y0, y1, 2 * n + 1)[1::2]
    return np.array([(x, y, z) for x in xs for y in ys])


def floored(home: HomeSpec, belief: Belief, size, floor: float = FLOOR) -> dict[int, float]:
    """The belief's masses (receptacle -> mass, summing to 1) with `floor` of the total spread evenly on
    the compatible receptacles it gives none."""
    compatible = [r.index for r in home.receptacles if fits_on_surface(size, r.surface)]
    given = {int(r): float(m) for r, m in zip(belief.receptacles, belief.mass) if m > 0}
    missing = [r for r in compatible if r not in given]
    total = sum(given.values())
    masses = {r: m / total * (1.0 - (floor if missing else 0.0)) for r, m in given.items()}
    for r in missing:
        masses[r] = floor / len(missing)
    return masses


@dataclass(frozen=True)
class EvidenceRule:
    """How what the camera shows changes the belief. The defaults are the rule in use; the others are
    trials, measured against it (`--point-miss`, `--spread`)."""

    point_miss: float = POINT_MISS  # the share of its mass a point keeps when first seen empty
    spread: float = SPREAD  # the share of a top's mass a method's own points leave to the grid over the top

    def __post_init__(self):
        for f in fields(self):
            if not 0.0 <= getattr(self, f.name) < 1.0:
                raise ValueError(f"{f.name} must be in [0, 1), got {getattr(self, f.name)}")

    def trial(self) -> dict[str, float]:
        """The settings that differ from the rule in use (what a run's records name)."""
        return {k: v for k, v in asdict(self).items() if v != getattr(EvidenceRule(), k)}

    def label(self) -> str:
        """A file-name suffix naming the trial settings: '' for the rule in use, else e.g. '_miss0.2'."""
        short = {"point_miss": "miss", "spread": "spread"}
        return "".join(f"_{short[k]}{v:g}" for k, v in self.trial().items())

    def options(self) -> list[str]:
        """The command-line options that select this rule (`eval/objnav.py --search belief`): none for
        the rule in use."""
        return [part for k, v in self.trial().items() for part in (f"--{k.replace('_', '-')}", f"{v:g}")]


class SearchBelief:
    """The belief of one search: per receptacle, points on its top and their masses."""

    def __init__(self, home: HomeSpec, belief: Belief, size, floor: float = FLOOR, rule: EvidenceRule = EvidenceRule()):
        self.home, self.rule = home, rule
        masses = floored(home, belief, size, floor)
        self.points: dict[int, np.ndarray] = {}
        self.weights: dict[int, np.ndarray] = {}
        for r, mass in masses.items():
            surface = home.receptacles[r].surface
            grid = grid_points(surface, size)
            own = r in belief.points
            points = np.asarray(belief.points[r] if own else grid, dtype=float).reshape(-1, 3)
            weights = np.full(len(points), mass / len(points))
            if own and rule.spread > 0:  # a share of the mass on the grid, beside the method's points
                weights = np.concatenate(
                    [weights * (1.0 - rule.spread), np.full(len(grid), mass * rule.spread / len(grid))]
                )
                points = np.concatenate([points, grid])
            points = points.copy()
            points[:, 2] = surface[4]  # on the top itself: what the camera must see to call it empty
            self.points[r] = points
            self.weights[r] = weights
        self.unseen = {r: np.ones(len(p), bool) for r, p in self.points.items()}
        self.initial = self.masses()
        self.visits: dict[int, int] = {}

    def masses(self) -> dict[int, float]:
        """Unnormalised mass left per receptacle."""
        return {r: float(w.sum()) for r, w in self.weights.items()}

    def mass(self, r: int) -> float:
        return float(self.weights[r].sum())

    def normalised(self) -> dict[int, float]:
        masses = self.masses()
        total = sum(masses.values())
        return {r: m / total for r, m in masses.items()} if total > 0 else masses

    def candidates(self) -> list[int]:
        """Receptacles with mass left that have not had their visits; once every one has had them, every
        receptacle with mass left (a visit only lowers the mass, so the belief never runs out)."""
        left = [r for r, m in self.masses().items() if m > 1e-12]
        return [r for r in left if self.visits.get(r, 0) < MAX_VISITS_PER_RECEPTACLE] or left

    def point(self, r: int) -> np.ndarray:
        """Where to look on a top: the mass-weighted mean of its points still unseen."""
        w = self.weights[r]
        return (self.points[r] * w[:, None]).sum(axis=0) / w.sum() if w.sum() > 0 else self.points[r].mean(axis=0)

    def all_seen(self, r: int) -> bool:
        return not self.unseen[r].any()

    def observe(self, seen: dict[int, np.ndarray]) -> float:
        """Points seen empty (receptacle -> bool mask) for the first time keep `point_miss` of their mass;
        returns the mass removed."""
        removed = 0.0
        for r, mask in seen.items():
            new = mask & self.unseen[r]
            removed += float(self.weights[r][new].sum()) * (1.0 - self.rule.point_miss)
            self.weights[r][new] *= self.rule.point_miss
            self.unseen[r][new] = False
        return removed

    def visited(self, r: int) -> None:
        self.visits[r] = self.visits.get(r, 0) + 1
        self.weights[r] *= VISIT_MISS


def visible_points(
    world, points: dict[int, np.ndarray], segmentation=None, untested: dict[int, np.ndarray] | None = None
) -> dict[int, np.ndarray]:
    """For each receptacle, which of its top's points the head camera shows now, unoccluded and within the
    success distance of the robot (horizontal): the pixel a point projects to belongs to that receptacle.
    `segmentation`: the head camera's segmentation image (rendered here when needed and not given);
    `untested`: per receptacle, a mask of the points to test (default: all; the search passes those
    not yet seen, `SearchBelief.unseen`).
    Nothing is rendered when no point to test is within the success distance."""
    model, data, robot = world.model, world.data, world.robot
    base = robot.base_pose(data)[:2]
    near = {}
    for r, p in points.items():
        close = np.hypot(p[:, 0] - base[0], p[:, 1] - base[1]) <= SUCCESS_DISTANCE
        if untested is not None:
            close &= untested[r]
        if close.any():
            near[r] = close
    if not near:
        return {}
    segmentation = world.render("segmentation") if segmentation is None else segmentation
    height, width = segmentation.shape
    position = data.cam_xpos[robot.camera]
    rotation = data.cam_xmat[robot.camera].reshape(3, 3)
    focal = (height / 2) / math.tan(math.radians(model.cam_fovy[robot.camera]) / 2)
    pixel_body = np.where(segmentation >= 0, model.geom_bodyid[np.maximum(segmentation, 0)], -1)
    seen = {}
    for r, close in near.items():
        p = points[r]
        local = (p - position) @ rotation  # camera frame: x right, y up, looking along -z
        ahead = local[:, 2] < -1e-6
        depth = np.where(ahead, -local[:, 2], 1.0)
        cols = np.floor(width / 2 + focal * local[:, 0] / depth).astype(int)
        rows = np.floor(height / 2 - focal * local[:, 1] / depth).astype(int)
        inside = close & ahead & (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height)
        mask = np.zeros(len(p), bool)
        mask[inside] = pixel_body[rows[inside], cols[inside]] == world.receptacle_bodies[r]
        if mask.any():
            seen[r] = mask
    return seen


def expected_time(order, start_costs: np.ndarray, pair_costs: np.ndarray, masses: np.ndarray, rest: float) -> float:
    """Expected ticks to find the object when visiting `order` (indices into masses), each visit certain
    to find it if it is there; `rest` is the mass outside these receptacles, which pays every leg."""
    total, left = 0.0, float(masses.sum()) + rest
    previous = None
    for j in order:
        leg = start_costs[j] if previous is None else pair_costs[previous, j]
        total += leg * left
        left -= masses[j]
        previous = j
    return total


def best_order(start_costs: np.ndarray, pair_costs: np.ndarray, masses: np.ndarray, rest: float = 0.0) -> list[int]:
    """The order of all n receptacles that minimises `expected_time`, by dynamic programming over subsets:
    a leg into a new receptacle costs its time times the mass still unfound, which depends only on the set
    visited so far, so (set, last) is a sufficient state. O(2^n n^2)."""
    n = len(masses)
    if n == 0:
        return []
    total = float(masses.sum()) + rest
    subset_mass = np.zeros(1 << n)
    for s in range(1, 1 << n):
        low = (s & -s).bit_length() - 1
        subset_mass[s] = subset_mass[s & (s - 1)] + masses[low]
    cost = np.full((1 << n, n), np.inf)
    parent = np.full((1 << n, n), -1, dtype=int)
    for j in range(n):
        cost[1 << j, j] = start_costs[j] * total
    for s in range(1, 1 << n):
        left = total - subset_mass[s]
        for last in range(n):
            if not (s >> last) & 1 or not np.isfinite(cost[s, last]):
                continue
            for j in range(n):
                if (s >> j) & 1:
                    continue
                value = cost[s, last] + pair_costs[last, j] * left
                t = s | (1 << j)
                if value < cost[t, j]:
                    cost[t, j], parent[t, j] = value, last
    s, last = (1 << n) - 1, int(np.argmin(cost[(1 << n) - 1]))
    order = []
    while last >= 0:
        order.append(last)
        s, last = s & ~(1 << last), parent[s, last]
    return order[::-1]


def brute_force_order(start_costs, pair_costs, masses, rest: float = 0.0) -> list[int]:
    """The same minimum by trying every order (for tests on small cases)."""
    return list(
        min(
            itertools.permutations(range(len(masses))),
            key=lambda order: expected_time(order, start_costs, pair_costs, masses, rest),
        )
    )


def choose(planner: str, start_costs: np.ndarray, pair_costs, masses: np.ndarray, rest: float) -> int:
    """Index of the next receptacle to visit among those given."""
    if planner == "greedy":
        return int(np.argmax(masses / np.maximum(start_costs, 1e-9)))
    if planner == "lookahead":
        return best_order(start_costs, pair_costs, masses, rest)[0]
    raise ValueError(f"unknown planner {planner!r}; use one of {', '.join(PLANNERS)}")
