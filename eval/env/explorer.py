"""The body an exploring method (TAP-LGX) drives in an episode: a 360-degree scan that reports what the
head camera sees, an advance of a few metres toward a point, and a direct visit of a point. Every tick
goes through the episode's track (path, logs, the success check), so the protocol's rules hold as for
the ranked-goal methods; each action is one exploration step, which is what `found_depth` counts."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from eval.core.protocol import Goal, nearest_receptacle
from robots.navigation import navigate, turn_to

SCAN_VIEWS = 8  # headings 45 degrees apart: the head camera's ~58-degree field of view overlaps between them
VIEW_TURN_TICKS = 25  # at most per 45-degree turn (the base needs about 8)


@dataclass(frozen=True)
class Sighting:
    """What one 360-degree scan saw: object and receptacle indices with their centres, nearest first."""

    pose: tuple[float, float, float]
    objects: dict[int, np.ndarray]
    receptacles: dict[int, np.ndarray]


class Explorer:
    """The actions of an exploring method, over the episode's world, grid and track."""

    def __init__(self, world, grid, track, visit: Callable[[np.ndarray, int], None], view: Callable, tick=None):
        """`visit(point, depth)`: the runner's drive-turn-scan at a point; `view(point)`: its viewing pose;
        `tick`: the runner's control tick (None: `advance_tick`)."""
        self.world, self.grid, self.track = world, grid, track
        self._visit, self._view, self._tick = visit, view, tick
        self.goals: list[Goal] = []  # one per action: where it went
        self.found_depth: int | None = None

    @property
    def over(self) -> bool:
        return self.track.over()

    def pose(self) -> np.ndarray:
        return self.world.robot.base_pose(self.world.data).copy()

    def note(self, name: str, entry: dict) -> None:
        """An entry of the episode's notes under `name` (an LLM exchange), logged at the current time."""
        self.track.notes.setdefault(name, []).append(entry)
        self.track.logger.llm(self.track.time, entry)

    def set_note(self, name: str, value) -> None:
        """A value of the episode's notes (the row's `notes`), e.g. what the search did."""
        self.track.notes[name] = value

    def scan(self) -> Sighting:
        """Turn in place through SCAN_VIEWS headings, 360 degrees, and collect what each view shows."""
        model, data, robot = self.world.model, self.world.data, self.world.robot
        start = self.pose()
        objects: set[int] = set()
        receptacles: set[int] = set()
        for view in range(SCAN_VIEWS):
            if view:
                yaw = start[2] + view * 2 * math.pi / SCAN_VIEWS
                turn_to(
                    model,
                    data,
                    robot,
                    math.atan2(math.sin(yaw), math.cos(yaw)),
                    max_ticks=min(VIEW_TURN_TICKS, self.track.left()),
                    until=self.track.tick,
                    tick=self._tick,
                )
            seen_objects, seen_receptacles = self.world.in_view()
            objects.update(seen_objects)
            receptacles.update(seen_receptacles)
            if self.over:
                break
        if self.track.seen and self.found_depth is None:
            self.found_depth = len(self.goals) + 1  # seen during this step's scan
        here = self.pose()[:2]

        def by_distance(centres: dict[int, np.ndarray]) -> dict[int, np.ndarray]:
            return dict(sorted(centres.items(), key=lambda item: (float(np.linalg.norm(item[1][:2] - here)), item[0])))

        surfaces = {}
        for r in receptacles:
            x0, y0, x1, y1, z = self.world.home.receptacles[r].surface
            surfaces[r] = np.array([(x0 + x1) / 2, (y0 + y1) / 2, z])
        return Sighting(
            tuple(float(v) for v in start),
            by_distance({k: self.world.object_boxes[k, :3].copy() for k in objects}),
            by_distance(surfaces),
        )

    def advance(self, point, metres: float) -> None:
        """Drive up to `metres` along the planned path toward the pose that views `point`; where that pose
        is closer, drive there and face the point."""
        self._record(point)
        goal = self._view(point)
        path = self.grid.plan(self.pose()[:2], goal[:2])
        lengths = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        if lengths[-1] <= metres:
            self._visit(np.asarray(point, dtype=float), len(self.goals))
        else:
            k = int(np.searchsorted(lengths, metres))  # path[k - 1] before, path[k] past `metres`
            share = (metres - lengths[k - 1]) / (lengths[k] - lengths[k - 1])
            waypoint = path[k - 1] + share * (path[k] - path[k - 1])
            model, data, robot = self.world.model, self.world.data, self.world.robot
            self.track.logger.event(self.track.time, "info", f"step {len(self.goals)}: advance {metres:g} m")
            navigate(
                model,
                data,
                robot,
                self.grid,
                waypoint,
                max_ticks=self.track.left(),
                until=self.track.tick,
                tick=self._tick,
            )
        self._settle()

    def go_to(self, point) -> None:
        """Drive to the pose that views `point`, face it and scan there (the lock-on)."""
        self._record(point)
        self._visit(np.asarray(point, dtype=float), len(self.goals))
        self._settle()

    def _record(self, point) -> None:
        point = np.asarray(point, dtype=float)
        self.goals.append(Goal(point, None, nearest_receptacle(self.world.home, point)))
        self.track.logger.predictions(self.track.time, np.zeros((0, 3)), self.goals)

    def _settle(self) -> None:
        if self.track.seen and self.found_depth is None:
            self.found_depth = len(self.goals)
