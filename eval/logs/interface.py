"""The logger interface: what the episode runner writes an episode to (`EpisodeLog`), declared once.
`eval.logs.writer.EpisodeLogger` writes it to an MCAP file; `NullLogger` drops it."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol, runtime_checkable

from sim.homespec import HomeSpec

import numpy as np


@runtime_checkable
class EpisodeLog(Protocol):
    """What the episode runner writes an episode to; `t` is simulated time in seconds. `EpisodeLogger`
    writes it to an MCAP file, `NullLogger` drops it."""

    def metadata(self, info: dict) -> None: ...

    def scene(self, home: HomeSpec, object_boxes, target_index: int, t: float = 0.0) -> None: ...

    def pose(self, t: float, x: float, y: float, yaw: float, camera_pose=None) -> None: ...

    def image(self, t: float, rgb: np.ndarray | Callable[[], np.ndarray]) -> bool: ...

    def predictions(self, t: float, samples, goals: Sequence) -> None: ...

    def belief(self, t: float, home: HomeSpec, masses: dict[int, float]) -> None: ...

    def path(self, t: float, name: str, points) -> None: ...

    def event(self, t: float, level: str, text: str) -> None: ...

    def llm(self, t: float, exchange: dict) -> None: ...

    def outcome(self, info: dict) -> None: ...


class NullLogger(EpisodeLog):
    """The log of an episode that is not logged: every record is dropped (no image is rendered)."""

    def metadata(self, info: dict) -> None:
        pass

    def scene(self, home: HomeSpec, object_boxes, target_index: int, t: float = 0.0) -> None:
        pass

    def pose(self, t: float, x: float, y: float, yaw: float, camera_pose=None) -> None:
        pass

    def image(self, t: float, rgb: np.ndarray | Callable[[], np.ndarray]) -> bool:
        return False

    def predictions(self, t: float, samples, goals: Sequence) -> None:
        pass

    def belief(self, t: float, home: HomeSpec, masses: dict[int, float]) -> None:
        pass

    def path(self, t: float, name: str, points) -> None:
        pass

    def event(self, t: float, level: str, text: str) -> None:
        pass

    def llm(self, t: float, exchange: dict) -> None:
        pass

    def outcome(self, info: dict) -> None:
        pass
