"""The episode video of the paper's appendix figures, from an episode's MCAP log.

    frames = episode_video("mcap/episode_0007.mcap", "videos/episode_0007.mp4")

Each frame: on the left the head camera, re-rendered for that frame; on the right the top-down map with
the method's samples, its ranked goals numbered by rank, the target box at tau (dashed) and at tau_f
(solid), the executed trajectory up to the frame's time coloured by attempt (attempt k runs from the
event "goal k started" to "goal k+1 started"), the robot's current pose, receptacle labels placed
without overlaps and a scale bar.

The camera panel (`CameraReplay`) is rendered from the log, not taken from its few JPEG frames: the
home is rebuilt from its seed (`sim.homes.generate_home`, checked against the logged scene), the
objects put at their logged boxes (/scene, at tau_f), the robot's base at the frame's pose and a
camera at the logged head-camera pose (/tf base -> camera; both interpolated between the ticks), so
the view moves on every frame in which the robot does. Where the home cannot be rebuilt (no home seed
in the metadata, another generator) the video falls back to the logged camera frames, with a warning.

Matplotlib draws the map once per state of the predictions (once for a one-shot method, once per goal
for an online planner); every frame then copies that image and draws the trajectory and the robot with
OpenCV through the map's data-to-pixel transform, then puts the receptacle labels back over the path.
A 170-tick episode (366 frames) takes 10-17 s on two shared cores with llvmpipe (about 12 ms a camera
render at 800 x 600 without multisampling, 20 ms a frame's H.264 encoding), a 1000-tick one 75-100 s.
"""

from __future__ import annotations

import bisect
import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import sim  # noqa: F401  (MUJOCO_GL before mujoco loads)

import cv2
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the headless backend)
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from eval.logs.camera_replay import CameraReplay, pose_at  # noqa: E402
from eval.logs.episode_plot import (  # noqa: E402
    BELIEF_COLOR,
    GOAL_STYLE,
    SAMPLE_COLOR,
    apply_scene_update,
    draw_belief,
    draw_goals,
    draw_samples,
    draw_scene,
    draw_target,
    goal_discs,
    marker_box,
    path_lengths_text,
    place_labels,
    scene_extent,
    target_marks,
)
from eval.logs.reader import LogReadError, read_messages  # noqa: E402
from eval.logs.schemas import BASE, CAMERA, WORLD  # noqa: E402
from eval.logs.video import write_mp4  # noqa: E402
from robots.stepping import TICK_S  # noqa: E402

CAMERA_TOPIC = "/camera/image"
HEIGHT = 600  # both panels, pixels (the camera panel is rendered at this height)
DEFAULT_FPS = 10.0  # video frames per second of simulated time, played in real time
_DPI = 100
_TITLE_PX = 62  # the strip above the map with the title, the key and the scale bar
_MARGIN_M = 0.3
_GOAL_STARTED = re.compile(r"goal (\d+) started")
# Attempt k's colour (RGB): matplotlib's tab10 without its red, which marks the target.
_ATTEMPT_COLORS = [tuple(int(255 * c) for c in plt.get_cmap("tab10")(i)[:3]) for i in (0, 1, 2, 4, 5, 6, 8, 9, 7)]
_ROBOT = (20, 20, 20)


def camera_rate(times: list[float]) -> float:
    """Frames per second of camera messages logged at `times` (1 for a single frame)."""
    span = times[-1] - times[0]
    return (len(times) - 1) / span if span > 0 else 1.0


def no_camera_error(path: Path) -> LogReadError:
    return LogReadError(
        f"{path}: no {CAMERA_TOPIC} messages to make a video from (the episode was logged without camera images)"
    )


def decode_camera_frame(path: Path, index: int, data: bytes) -> np.ndarray:
    """Camera message `index` (JPEG bytes) as an HxWx3 uint8 RGB array."""
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise LogReadError(f"{path}: camera message {index} is not a decodable JPEG")
    return bgr[:, :, ::-1]


def write_camera_video(path: Path, out: Path, fps: float | None = None) -> int:
    """The camera topic as an mp4, one frame per message; `fps` defaults to the log's camera rate."""
    images = [(t, message["data"]) for _, t, message in read_messages(path, [CAMERA_TOPIC])]
    if not images:
        raise no_camera_error(path)
    fps = camera_rate([t for t, _ in images]) if fps is None else fps
    return write_mp4(out, (decode_camera_frame(path, k, data) for k, (_, data) in enumerate(images)), fps)


def attempt_color(attempt: int) -> tuple[int, int, int]:
    """RGB of attempt `attempt` (1 = the first goal; 0 = before any goal started)."""
    return (110, 110, 110) if attempt < 1 else _ATTEMPT_COLORS[(attempt - 1) % len(_ATTEMPT_COLORS)]


@dataclass
class EpisodeTrack:
    """What the video needs from a log, in log-time order."""

    path: Path
    scene: dict[str, dict] = field(default_factory=dict)  # entity id -> entity (the last /scene state)
    metadata: dict | None = None
    outcome: dict | None = None
    # (time, samples, goals, belief states) after each change of /predictions/samples, /predictions/goals or /belief
    predictions: list[tuple[float, dict, dict, dict]] = field(default_factory=list)
    poses: list[tuple[float, float, float, float]] = field(default_factory=list)  # (t, x, y, yaw) world -> base
    # (t, translation [3], quaternion (w, x, y, z)) base -> camera, optical axes (z forward, y down)
    cameras: list[tuple[float, tuple, tuple]] = field(default_factory=list)
    goal_starts: list[tuple[float, int]] = field(default_factory=list)  # (t, k) of "goal k started"
    images: list[tuple[float, bytes]] = field(default_factory=list)  # (t, JPEG)

    @classmethod
    def read(cls, path: str | Path) -> EpisodeTrack:
        track = cls(Path(path))
        samples: dict[str, dict] = {}
        goals: dict[str, dict] = {}
        belief: dict[str, dict] = {}
        for topic, t, message in read_messages(
            track.path,
            [
                "/scene",
                "/predictions/samples",
                "/predictions/goals",
                "/belief",
                "/tf",
                "/events",
                CAMERA_TOPIC,
                "/episode/metadata",
                "/episode/outcome",
            ],
        ):
            if topic == CAMERA_TOPIC:
                track.images.append((t, message["data"]))
            elif topic == "/tf":
                for tf in message["transforms"]:
                    q, p = tf["rotation"], tf["translation"]
                    if tf["parent_frame_id"] == WORLD and tf["child_frame_id"] == BASE:
                        track.poses.append((t, p["x"], p["y"], 2 * math.atan2(q["z"], q["w"])))
                    elif tf["parent_frame_id"] == BASE and tf["child_frame_id"] == CAMERA:
                        track.cameras.append(((t), (p["x"], p["y"], p["z"]), (q["w"], q["x"], q["y"], q["z"])))
            elif topic == "/events":
                started = _GOAL_STARTED.fullmatch(message["message"])
                if started:
                    track.goal_starts.append((t, int(started.group(1))))
            elif topic == "/episode/metadata":
                track.metadata = message
            elif topic == "/episode/outcome":
                track.outcome = message
            elif topic == "/scene":
                apply_scene_update(track.scene, message)
            else:
                apply_scene_update(
                    {"/predictions/samples": samples, "/predictions/goals": goals}.get(topic, belief), message
                )
                state = (t, dict(samples), dict(goals), dict(belief))
                if track.predictions and track.predictions[-1][0] == t:
                    track.predictions[-1] = state  # samples and goals logged together: one state
                else:
                    track.predictions.append(state)
        if not track.scene:
            raise LogReadError(
                f"{track.path}: no /scene message to draw the map from (log the scene with EpisodeLogger.scene)"
            )
        return track

    def attempt_at(self, t: float) -> int:
        """The attempt a pose logged at `t` belongs to: the last goal started strictly before `t` (a goal
        starts right after the previous attempt's last tick, at that tick's time)."""
        k = bisect.bisect_left([s for s, _ in self.goal_starts], t)
        return self.goal_starts[k - 1][1] if k else 0


class MapCanvas:
    """The top-down map as RGB images at a fixed size and a fixed data-to-pixel transform."""

    def __init__(self, track: EpisodeTrack, height: int = HEIGHT):
        x0, y0, x1, y1 = scene_extent(track.scene, _MARGIN_M)
        map_px = height - _TITLE_PX
        width = int(np.clip(round(map_px * (x1 - x0) / (y1 - y0)), 0.8 * height, 2.0 * height)) // 2 * 2
        self.fig = plt.figure(figsize=(width / _DPI, height / _DPI), dpi=_DPI)
        self.ax = self.fig.add_axes((0.0, 0.0, 1.0, map_px / height))
        self.ax.set_axis_off()
        labels = draw_scene(self.ax, track.scene)
        target_handles = draw_target(self.ax, track.scene, track.metadata)
        self.ax.set_xlim(x0, x1)
        self.ax.set_ylim(y0, y1)
        self.ax.set_aspect("equal", adjustable="box")
        title = self.fig.text(0.5, 1 - 4 / height, _title(track), ha="center", va="top", fontsize=9)
        has_samples = any(e["spheres"] for _, samples, *_ in track.predictions for e in samples.values())
        has_belief = any(e["cubes"] for *_, belief in track.predictions for e in belief.values())
        key = (
            [Line2D([], [], marker="o", linestyle="none", color=SAMPLE_COLOR, alpha=0.5, label="samples")] * has_samples
            + [Patch(label="belief", color=BELIEF_COLOR, alpha=0.6)] * has_belief
            + [Patch(label="goals (rank)", **GOAL_STYLE), *target_handles]
        )
        legend = self.fig.legend(
            handles=key,
            loc="upper left",
            bbox_to_anchor=(0.0, 1 - 22 / height),
            ncol=len(key),
            fontsize=8,
            frameon=False,
            handlelength=1.5,
            columnspacing=0.8,
            handletextpad=0.4,
        )
        self.fig.canvas.draw()
        # Wide enough for the title and for the key beside the scale bar: a tall home's map is narrow.
        renderer = self.fig.canvas.get_renderer()
        needed = max(title.get_window_extent(renderer).width, legend.get_window_extent(renderer).width + 110) + 16
        if needed > width:
            width = int(math.ceil(needed / 2)) * 2
            self.fig.set_size_inches(width / _DPI, height / _DPI)
            self.fig.canvas.draw()
        # x_px = a x + b, y_px = c y + d in image rows (down), from matplotlib's display (up) coordinates.
        (px0, py0), (px1, py1) = self.ax.transData.transform([(0.0, 0.0), (1.0, 1.0)])
        self.scale = np.array([px1 - px0, py0 - py1])
        self.offset = np.array([px0, height - py0])
        self.height, self.width = height, width
        self.metres_to_px = float(px1 - px0)
        self._scale_bar(height)
        # Receptacle labels, placed once for the whole video: clear of every goal disc of every prediction
        # state and of the target's rings; a label with no free spot is left out rather than overlapping.
        obstacles = [
            marker_box(self.ax, x, y, r) for _, _, goals, _ in track.predictions for x, y, r, *_ in goal_discs(goals)
        ]
        obstacles += [marker_box(self.ax, x, y, r) for x, y, r in target_marks(track.metadata, track.scene)]
        self.fig.canvas.draw()
        unlabelled = np.asarray(self.fig.canvas.buffer_rgba())[:, :, :3].copy()
        placed = place_labels(
            self.ax,
            labels,
            obstacles,
            fontsize=7.5,
            drop=True,
            zorder=11,
            color="#4a2f12",
            bbox=dict(boxstyle="square,pad=0.08", facecolor="white", edgecolor="none"),
        )
        self.dropped_labels = place_labels.last_overlaps
        # The labels' pixels, to put back over the trajectory each frame (`overlay_labels`).
        self.fig.canvas.draw()
        labelled = np.asarray(self.fig.canvas.buffer_rgba())[:, :, :3]
        self._label_mask = (labelled != unlabelled).any(axis=2)
        self._label_pixels = labelled[self._label_mask]
        self.labels = [a for a in placed if hasattr(a, "get_text")]

    def overlay_labels(self, image: np.ndarray) -> None:
        """Put the receptacle labels (and their leaders) back on top of what was drawn over them."""
        image[self._label_mask] = self._label_pixels

    def _scale_bar(self, height: int) -> None:
        """A 1, 2 or 5 m bar at the top right of the strip above the map, labelled."""
        metres = next(m for m in (1, 2, 5, 10, 20) if m * self.metres_to_px >= 40)
        length = metres * self.metres_to_px / self.width  # figure fraction
        right, y = 1 - 12 / self.width, 1 - 46 / height
        self.fig.add_artist(Line2D([right - length, right], [y, y], color="black", linewidth=3, solid_capstyle="butt"))
        for end in (right - length, right):
            self.fig.add_artist(Line2D([end, end], [y - 4 / height, y + 4 / height], color="black", linewidth=1))
        self.fig.text(right - length - 6 / self.width, y, f"{metres} m", ha="right", va="center", fontsize=8)

    def pixels(self, xy) -> np.ndarray:
        """World points [N, 2] (metres) as OpenCV pixel coordinates [N, 2] (int32)."""
        return np.rint(np.asarray(xy, dtype=float) * self.scale + self.offset).astype(np.int32)

    def render(self, samples: dict, goals: dict, belief: dict | None = None) -> np.ndarray:
        """The map with these samples, goals and belief, HxWx3 uint8 RGB."""
        artists = (
            draw_belief(self.ax, belief or {})
            + draw_samples(self.ax, samples, size=4)
            + draw_goals(self.ax, goals, fontsize=8)
        )
        self.fig.canvas.draw()
        image = np.asarray(self.fig.canvas.buffer_rgba())[:, :, :3].copy()
        for artist in artists:
            artist.remove()
        return image

    def close(self) -> None:
        plt.close(self.fig)


def _title(track: EpisodeTrack) -> str:
    meta = track.metadata or {}
    parts = [str(meta.get(key)) for key in ("method",) if key in meta]
    parts += [
        f"{name} {meta[key]}"
        for key, name in (("habit", "habit"), ("home_seed", "home"), ("target_class", "target"))
        if key in meta
    ]
    if "tau" in meta and "tau_f" in meta:
        parts.append(rf"$\tau$ {meta['tau']} $\to$ $\tau_f$ {meta['tau_f']}")
    return "  ·  ".join(parts) or track.path.name


def _goal_pixels(canvas: MapCanvas, goals: dict) -> dict[int, tuple[np.ndarray, int]]:
    """rank -> (pixel centre, pixel radius) of each goal disc."""
    out = {}
    for entity in goals.values():
        rank = {pair["key"]: pair["value"] for pair in entity["metadata"]}.get("rank", "")
        for sphere in entity["spheres"]:
            if rank.isdigit():
                p = sphere["pose"]["position"]
                out[int(rank)] = (
                    canvas.pixels([(p["x"], p["y"])])[0],
                    max(int(sphere["size"]["x"] / 2 * canvas.metres_to_px), 3),
                )
    return out


def _label(image: np.ndarray, text: str, origin: tuple[int, int], color, scale: float = 0.55) -> None:
    """Text on a dark translucent band, readable on the camera image and on the map."""
    (width, height), baseline = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    x, y = origin
    x0, y0, x1, y1 = (
        max(x - 5, 0),
        max(y - height - 5, 0),
        min(x + width + 5, image.shape[1]),
        min(y + baseline + 3, image.shape[0]),
    )
    image[y0:y1, x0:x1] = (image[y0:y1, x0:x1] * 0.35).astype(np.uint8)
    cv2.putText(image, text, origin, cv2.FONT_HERSHEY_SIMPLEX, scale, color, 1, cv2.LINE_AA)


def outcome_lines(outcome: dict | None, metadata: dict | None = None, end_xy=None) -> list[str]:
    """The closing card's text: found or not, at which goal; steps and time; the path lengths (one
    measure for both, `path_lengths_text`)."""
    if not outcome:
        return ["episode not finished", "(the log has no outcome)"]
    steps = outcome.get("steps", 0)
    lines = [f"{steps} steps ({steps * TICK_S:.1f} s)", path_lengths_text(outcome, metadata, end_xy)]
    if outcome.get("failure") is None:
        return [f"FOUND the {outcome.get('target_class', 'target')} at goal {outcome.get('found_depth')}", *lines]
    why = {
        "mode_exhaustion": f"the {outcome.get('goals_visited')} goals ran out",
        "step_budget": "the step budget ran out",
    }.get(outcome["failure"], outcome["failure"])
    return [f"NOT FOUND: {why}", *lines]


def _card(image: np.ndarray, lines: list[str], found: bool) -> np.ndarray:
    """The last frame dimmed, with the outcome written across it."""
    card = (image * 0.3).astype(np.uint8)
    color = (120, 230, 120) if found else (255, 140, 110)
    for k, line in enumerate(lines):
        scale = 1.0 if k == 0 else 0.55
        (width, _), _ = cv2.getTextSize(line, cv2.FONT_HERSHEY_SIMPLEX, scale, 2 if k == 0 else 1)
        origin = ((card.shape[1] - width) // 2, card.shape[0] // 2 - 30 + 36 * k)
        cv2.putText(
            card,
            line,
            origin,
            cv2.FONT_HERSHEY_SIMPLEX,
            scale,
            color if k == 0 else (235, 235, 235),
            2 if k == 0 else 1,
            cv2.LINE_AA,
        )
    return card


def episode_video(
    mcap_path: str | Path,
    mp4_path: str | Path,
    fps: float | None = None,
    height: int = HEIGHT,
    card_seconds: float = 2.5,
) -> int:
    """Write the episode video of `mcap_path` to `mp4_path` (H.264, both panels `height` px high) and
    return its frame count. Frames are `fps` per second of simulated time (default 10), played in
    real time from the start to the episode's end: the robot moves between the logged ticks on the map
    and in the camera panel, which is re-rendered for every frame (`CameraReplay`; the logged camera
    frames where the home cannot be rebuilt); a card with the outcome closes it."""
    track = EpisodeTrack.read(mcap_path)
    try:
        replay = CameraReplay(track, height)
    except LogReadError as error:
        if not track.images:
            raise LogReadError(f"{error}; and {no_camera_error(track.path)}") from None
        warnings.warn(f"{error}: the camera panel shows the logged frames instead", stacklevel=2)
        replay = None
    fps = DEFAULT_FPS if fps is None else fps
    try:
        canvas = MapCanvas(track, height)
    except BaseException:
        if replay is not None:
            replay.close()
        raise
    try:
        bases: dict[int, tuple[np.ndarray, dict]] = {}  # prediction state -> (map image, goal pixels)
        pose_times = [t for t, *_ in track.poses]
        pose_px = canvas.pixels([(x, y) for _, x, y, _ in track.poses]) if track.poses else np.zeros((0, 2), int)
        runs = []  # (first pose, end pose, attempt) of each attempt's stretch of the trajectory
        for k, t in enumerate(pose_times):
            attempt = track.attempt_at(t)
            if runs and runs[-1][2] == attempt:
                runs[-1][1] = k + 1
            else:
                runs.append([k, k + 1, attempt])
        prediction_times = [t for t, *_ in track.predictions]
        image_times = [t for t, _ in track.images]
        budget = (track.metadata or {}).get("budget")
        end = max(pose_times[-1] if pose_times else 0.0, image_times[-1] if image_times else 0.0)
        decoded: dict[int, np.ndarray] = {}

        def camera_at(t: float) -> np.ndarray:
            if replay is not None:
                return replay.render(t)
            index = max(bisect.bisect_right(image_times, t) - 1, 0)
            if index not in decoded:
                decoded.clear()
                camera = decode_camera_frame(track.path, index, track.images[index][1])
                decoded[index] = cv2.resize(
                    camera,
                    (round(camera.shape[1] * height / camera.shape[0]) // 2 * 2, height),
                    interpolation=cv2.INTER_AREA if camera.shape[0] > height else cv2.INTER_CUBIC,
                )
            return decoded[index].copy()

        def frame(t: float) -> np.ndarray:
            state = bisect.bisect_right(prediction_times, t) - 1
            if state not in bases:
                samples, goals, belief = track.predictions[state][1:] if state >= 0 else ({}, {}, {})
                bases[state] = canvas.render(samples, goals, belief), _goal_pixels(canvas, goals)
            base, goal_px = bases[state]
            image = base.copy()
            n = bisect.bisect_right(pose_times, t + 1e-9)  # poses logged up to this frame
            for first, stop, run_attempt in runs:  # joined to the previous attempt's last point
                if first < n:
                    cv2.polylines(
                        image,
                        [pose_px[max(first - 1, 0) : min(stop, n)]],
                        False,
                        attempt_color(run_attempt),
                        2,
                        cv2.LINE_AA,
                    )
            canvas.overlay_labels(image)  # labels over the trajectory, the robot over both
            attempt = track.attempt_at(t)
            if attempt in goal_px:  # ring the goal being visited
                centre, radius = goal_px[attempt]
                cv2.circle(image, tuple(map(int, centre)), radius + 4, attempt_color(attempt), 2, cv2.LINE_AA)
            if track.poses:
                x, y, yaw = pose_at(track.poses, pose_times, t)
                at, tip = canvas.pixels([(x, y), (x + 0.45 * math.cos(yaw), y + 0.45 * math.sin(yaw))])
                cv2.line(image, tuple(map(int, at)), tuple(map(int, tip)), _ROBOT, 2, cv2.LINE_AA)
                cv2.circle(image, tuple(map(int, at)), max(int(0.2 * canvas.metres_to_px), 4), _ROBOT, -1, cv2.LINE_AA)
            camera = camera_at(t)
            step = sum(1 for s in pose_times[:n] if s > 0)  # the start pose is logged at t = 0, before any tick
            _label(camera, f"t {t:5.1f} s  step {step}" + (f"/{budget}" if budget else ""), (10, 24), (255, 255, 255))
            _label(camera, f"goal {attempt}" if attempt else "start", (10, 52), attempt_color(attempt))
            return np.hstack([camera, image])

        times = list(np.arange(0.0, end, 1.0 / fps)) + [end]

        def frames():
            last = None
            for t in times:
                last = frame(float(t))
                yield last
            end_xy = track.poses[-1][1:3] if track.poses else None
            card = _card(
                last,
                outcome_lines(track.outcome, track.metadata, end_xy),
                bool(track.outcome) and track.outcome.get("failure") is None,
            )
            for _ in range(max(1, round(card_seconds * fps))):
                yield card

        return write_mp4(mp4_path, frames(), fps)
    finally:
        canvas.close()
        if replay is not None:
            replay.close()
