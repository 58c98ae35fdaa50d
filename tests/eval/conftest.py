"""Fixtures of the eval tests: a home, its objects' boxes, camera poses, a synthetic episode log and a
stand-in LLM server."""

from __future__ import annotations

import json
import math
import re
import struct
import threading
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from sim.homes import generate_home

import numpy as np
import pytest

from eval.llm.standin import running_standin
from eval.logs.writer import EpisodeLogger

# The head camera's MuJoCo axes in the base frame (robots/tiago.py): x = -y_base, y = z_base, -z = forward.
CAMERA_AXES = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


@pytest.fixture(scope="session")
def home():
    return generate_home(0)


@pytest.fixture(scope="session")
def object_boxes(home) -> np.ndarray:
    """Every object of `home` on top of a receptacle, in `home.objects` order: [N_obj, 6]."""
    boxes = []
    for k, obj in enumerate(home.objects):
        x0, y0, x1, y1, z = home.receptacles[k % len(home.receptacles)].surface
        boxes.append(((x0 + x1) / 2, (y0 + y1) / 2, z + obj.size[2] / 2, *obj.size))
    return np.array(boxes)


@pytest.fixture(scope="session")
def camera_pose():
    """camera_pose(x, y, yaw) -> (position [3], rotation [9]): the head camera of a robot at that base pose."""

    def pose(x, y, yaw):
        c, s = math.cos(yaw), math.sin(yaw)
        rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return rotation @ np.array([0.1, 0.0, 1.2]) + [x, y, 0.0], (rotation @ CAMERA_AXES).reshape(9)

    return pose


@dataclass(frozen=True)
class SyntheticEpisode:
    """A short episode log of every topic: `ticks` poses `tick` s apart, a camera frame every `image_every`
    ticks (`renders` frames, each 48 x 64), an event at tick 10 and at the end, target object `target`."""

    path: Path
    renders: int
    tick: float = 0.2
    ticks: int = 23
    image_every: int = 5
    target: int = 1

    @property
    def duration(self) -> float:
        return (self.ticks - 1) * self.tick

    @staticmethod
    def base_pose(k: int) -> tuple[float, float, float]:
        """The robot's (x, y, yaw) at tick k."""
        return 1.0 + 0.1 * k, 2.0 + 0.05 * k, 0.1 * k


@pytest.fixture(scope="session")
def write_synthetic(home, object_boxes, camera_pose):
    """write_synthetic(path, **logger_options) -> renders: the synthetic episode (`SyntheticEpisode`'s
    defaults) written to `path` by an `EpisodeLogger` (`live=` a stream, ...); the frames rendered."""
    spec = SyntheticEpisode(Path(), renders=0)

    def write(path: Path, **options) -> int:
        renders = []

        def render():
            renders.append(1)
            return np.full((48, 64, 3), 10 * len(renders), np.uint8)

        with EpisodeLogger(path, image_every=spec.image_every, **options) as log:
            log.metadata(
                {
                    "home": home.seed,
                    "method": "flowmaps",
                    "target": home.objects[spec.target].cls,
                    "tau": np.int64(5),
                    "goal_points": np.zeros((2, 3)),
                }
            )
            log.scene(home, object_boxes, spec.target, t=0.0)
            goals = [
                (np.array([3.0, 4.0, 0.8]), 0.6),
                (np.array([6.0, 2.0, 0.5]), 0.3),
                (np.array([1.0, 1.0, 0.4]), None),
            ]
            log.predictions(0.0, np.random.default_rng(0).uniform(0, 8, (25, 3)), goals)
            log.belief(0.0, home, {0: 0.7, 1: 0.3})
            log.path(0.0, "planned", [[1.0, 2.0], [3.0, 4.0]])
            for k in range(spec.ticks):
                x, y, yaw = spec.base_pose(k)
                log.pose(k * spec.tick, x, y, yaw, camera_pose(x, y, yaw))
                log.image(k * spec.tick, render)
                if k == 10:
                    log.event(k * spec.tick, "info", "goal 1 reached")
            log.path(spec.duration, "executed", [spec.base_pose(k)[:2] for k in range(spec.ticks)])
            log.llm(
                spec.duration,
                {
                    "step": None,
                    "system": "s",
                    "prompt": "where is it?",
                    "reply": "CounterTop_3",
                    "repairs": {"unknown_id": 0},
                },
            )
            log.event(spec.duration, "info", "target seen")
            log.outcome({"success": True, "found_depth": 1, "steps": spec.ticks})
        return len(renders)

    return write


@pytest.fixture(scope="session")
def episode(tmp_path_factory, write_synthetic) -> SyntheticEpisode:
    path = tmp_path_factory.mktemp("log") / "episode.mcap"
    return SyntheticEpisode(path, renders=write_synthetic(path))


class FoxgloveViewer:
    """A Foxglove WebSocket client, as the Foxglove app is one: it subscribes to every channel the server
    advertises and keeps what arrives (on a thread of its own, until the connection closes); a context
    manager that closes the connection."""

    def __init__(self, url: str):
        from websockets.sync.client import connect

        self._connection = connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None, open_timeout=10)
        self.socket = self._connection.__enter__()
        self.advertised: list[dict] = []  # every channel advertised, in order
        self.unadvertised: list[int] = []
        self.sessions: list[str] = []  # the session IDs of the server's Server Info messages, in order
        self.statuses: list[str] = []  # the server's Status messages
        self.messages: list[tuple[str, int, bytes]] = []  # (topic, log time in ns, payload), in arrival order
        self._topics: dict[int, str] = {}
        self._thread = threading.Thread(target=self._receive, daemon=True)
        self._thread.start()

    def _receive(self) -> None:
        from websockets.exceptions import ConnectionClosed

        try:
            for frame in self.socket:
                if isinstance(frame, bytes):
                    if frame[0] == 1:  # Message Data: opcode, subscription id (u32), log time (u64), payload
                        subscription, log_time = struct.unpack_from("<IQ", frame, 1)
                        self.messages.append((self._topics[subscription], log_time, frame[13:]))
                    continue
                op = json.loads(frame)
                if op["op"] == "serverInfo":
                    self.sessions.append(op["sessionId"])
                elif op["op"] == "advertise":
                    self.advertised += op["channels"]
                    self._topics.update({c["id"]: c["topic"] for c in op["channels"]})
                    self._subscribe([c["id"] for c in op["channels"]])
                elif op["op"] == "unadvertise":
                    self.unadvertised += op["channelIds"]
                elif op["op"] == "status":
                    self.statuses.append(op["message"])
                    # The SDK's server sends an advertisement before it records the channel as advertised to
                    # the client, so a subscription that answers it at once can be refused: ask again.
                    refused = re.fullmatch(r"Unknown channel ID: (\d+)", op["message"])
                    if refused and int(refused[1]) in self._topics and int(refused[1]) not in self.unadvertised:
                        time.sleep(0.01)
                        self._subscribe([int(refused[1])])
        except ConnectionClosed:
            pass

    def _subscribe(self, channel_ids: list[int]) -> None:
        subscriptions = [{"id": channel, "channelId": channel} for channel in channel_ids]
        self.socket.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))

    def received(self) -> dict[str, int]:
        """Messages received, by topic."""
        return dict(Counter(topic for topic, _, _ in self.messages))

    def wait(self, until, timeout: float = 20.0) -> bool:
        """Whether `until()` held within `timeout` seconds (checked every 20 ms)."""
        deadline = time.monotonic() + timeout
        while not until():
            if time.monotonic() > deadline:
                return False
            time.sleep(0.02)
        return True

    def close(self, wait: float = 0.0) -> None:
        """Close the connection, after waiting up to `wait` s for the server to close it."""
        self._thread.join(wait)
        self._connection.__exit__(None, None, None)
        self._thread.join(5.0)

    def __enter__(self) -> FoxgloveViewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@pytest.fixture(scope="session")
def foxglove_viewer():
    """The `FoxgloveViewer` class: `foxglove_viewer(url)` connects one."""
    return FoxgloveViewer


@pytest.fixture
def llm_server():
    """(url, state) of a running stand-in LLM server (eval.llm.standin); stopped after the test. Its
    answers are test fixtures, never results."""
    with running_standin() as (url, state):
        yield url, state
