"""Inspect an episode log: topics, message counts, sim-time span, episode metadata and outcome.

    python eval/inspect_log.py EPISODE.mcap [--video episode.mp4 [--fps F] [--camera-only]] [--plot topdown.png]

`--video` writes the episode video (eval/episode_video.py: the camera view beside the top-down map, one
frame per camera message, played at the log's own rate unless --fps is given); with `--camera-only` it
is the plain camera topic. `--plot` draws the top-down scene with the executed trajectory, the logged
paths, the method's samples and its ranked goals. Unreadable input exits with status 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

if __package__ in (None, ""):  # run as `python eval/inspect_log.py`: import from the repo root, not eval/
    sys.path[0] = str(Path(__file__).resolve().parent.parent)

import cv2
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the headless backend)
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch, Rectangle  # noqa: E402

from eval.mcap_log import BASE, WORLD, LogReadError, LogSummary, read_messages, read_summary  # noqa: E402
from eval.video import write_mp4  # noqa: E402

CAMERA_TOPIC = "/camera/image"
SCENE_STYLES = {"floor": dict(facecolor="#eeeeee", edgecolor="none"),
                "walls": dict(facecolor="#555555", edgecolor="none"),
                "receptacles": dict(facecolor="#d9b38c", edgecolor="#8c6239", linewidth=0.6),
                "objects": dict(facecolor="#3573d9", edgecolor="none"),
                "target": dict(facecolor="#e31a1c", edgecolor="#67000d", linewidth=1.0, zorder=5)}
TARGET_COLOR = "#e31a1c"
SAMPLE_COLOR = "#7b2cbf"
GOAL_STYLE = dict(facecolor="#ffd60a", edgecolor="#b35c00")


def format_summary(summary: LogSummary) -> str:
    lines = [str(summary.path),
             f"  {summary.message_count} messages, {summary.duration:.2f} s of sim time "
             f"({summary.start:.2f} - {summary.end:.2f} s)",
             f"  {'topic':<24}{'schema':<28}{'messages':>8}"]
    lines += [f"  {topic:<24}{schema:<28}{count:>8}" for topic, (schema, count) in summary.topics.items()]
    for title, info in (("metadata", summary.metadata), ("outcome", summary.outcome)):
        lines.append(f"  {title}:" + ("" if info else " (none logged)"))
        lines += [f"    {key}: {value}" for key, value in (info or {}).items()]
    return "\n".join(lines)


def camera_rate(times: list[float]) -> float:
    """Frames per second of camera messages logged at `times` (1 for a single frame)."""
    span = times[-1] - times[0]
    return (len(times) - 1) / span if span > 0 else 1.0


def no_camera_error(path: Path) -> LogReadError:
    return LogReadError(f"{path}: no {CAMERA_TOPIC} messages to make a video from "
                        "(the episode was logged without camera images)")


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


def apply_scene_update(entities: dict[str, dict], message: dict) -> None:
    """Update `entities` (id -> entity) in place as a SceneUpdate `message` leaves them."""
    if message["deletions"]:
        entities.clear()  # this logger only deletes everything before re-sending a ranked list
    entities.update({entity["id"]: entity for entity in message["entities"]})


def _rect(ax, cube: dict, **style):
    position, size = cube["pose"]["position"], cube["size"]
    return ax.add_patch(Rectangle((position["x"] - size["x"] / 2, position["y"] - size["y"] / 2), size["x"],
                                  size["y"], **style))


def draw_scene(ax, scene: dict[str, dict]) -> None:
    """Floor, walls, receptacles (labelled by class), objects and the target of a /scene state."""
    for name, style in SCENE_STYLES.items():
        entity = scene.get(name)
        for cube in entity["cubes"] if entity else ():
            _rect(ax, cube, **style)
    for text in scene.get("receptacles", {}).get("texts", []):
        position = text["pose"]["position"]
        ax.text(position["x"], position["y"], text["text"], fontsize=5, ha="center", va="center", color="#5a3b1c")


def draw_target(ax, scene: dict[str, dict], metadata: dict | None) -> list:
    """Ring the (small) target: dashed at tau and solid at tau_f where the metadata has both boxes
    ("target_box_tau", "target_box_tau_f" as [cx, cy, cz, sx, sy, sz]), else solid around the scene's
    target. Returns legend handles."""
    boxes = [(metadata or {}).get(key) for key in ("target_box_tau", "target_box_tau_f")]
    if None in boxes:
        for cube in scene.get("target", {}).get("cubes", []):
            ax.scatter(cube["pose"]["position"]["x"], cube["pose"]["position"]["y"], s=180, facecolor="none",
                       edgecolor=TARGET_COLOR, linewidth=1.5, zorder=5)
        return []
    handles = []
    for box, linestyle, label in zip(boxes, ("--", "-"), (r"target at $\tau$", r"target at $\tau_f$")):
        style = dict(facecolor="none", edgecolor=TARGET_COLOR, linewidth=1.5, linestyle=linestyle, zorder=9)
        _rect(ax, {"pose": {"position": dict(zip("xyz", box[:3]))}, "size": dict(zip("xyz", box[3:]))}, **style)
        ax.add_patch(plt.Circle(box[:2], 0.3, **style))
        handles.append(Line2D([], [], color=TARGET_COLOR, linestyle=linestyle, label=label))
    return handles


def draw_samples(ax, samples: dict[str, dict], size: float = 6) -> list:
    """The method's samples (a /predictions/samples state) as dots; returns the artists."""
    points = [s["pose"]["position"] for e in samples.values() for s in e["spheres"]]
    if not points:
        return []
    return [ax.scatter([p["x"] for p in points], [p["y"] for p in points], s=size, color=SAMPLE_COLOR, alpha=0.5,
                       label="samples", zorder=6)]


def draw_goals(ax, goals: dict[str, dict], fontsize: float = 7) -> list:
    """The ranked goals (a /predictions/goals state): discs sized by mass, numbered by rank; returns the artists."""
    artists = []
    for entity in goals.values():
        info = {pair["key"]: pair["value"] for pair in entity["metadata"]}
        for sphere in entity["spheres"]:
            position, diameter = sphere["pose"]["position"], sphere["size"]["x"]
            artists.append(ax.add_patch(plt.Circle((position["x"], position["y"]), diameter / 2, alpha=0.85,
                                                   zorder=7, **GOAL_STYLE)))
            artists.append(ax.text(position["x"], position["y"], info.get("rank", ""), fontsize=fontsize,
                                   ha="center", va="center", zorder=8))
    return artists


def plot_episode(path: Path, out: Path) -> None:
    """Top-down figure: floor, walls, receptacles, objects, target, trajectory, paths, samples, goals."""
    latest: dict[str, dict] = {}  # topic -> entity id -> entity, as the latest SceneUpdates leave them
    trajectory, metadata = [], None
    for topic, _, message in read_messages(path, ["/scene", "/predictions/samples", "/predictions/goals",
                                                  "/paths", "/tf", "/episode/metadata"]):
        if topic == "/tf":
            trajectory += [(tf["translation"]["x"], tf["translation"]["y"]) for tf in message["transforms"]
                           if tf["parent_frame_id"] == WORLD and tf["child_frame_id"] == BASE]
        elif topic == "/episode/metadata":
            metadata = message
        else:
            apply_scene_update(latest.setdefault(topic, {}), message)
    if "/scene" not in latest:
        raise LogReadError(f"{path}: no /scene message to plot (log the scene with EpisodeLogger.scene)")

    fig, ax = plt.subplots(figsize=(9, 9))
    draw_scene(ax, latest["/scene"])
    target_handles = draw_target(ax, latest["/scene"], metadata)
    for name, entity in latest.get("/paths", {}).items():
        for line in entity["lines"]:
            color = line["color"]
            ax.plot([p["x"] for p in line["points"]], [p["y"] for p in line["points"]], linewidth=1.5,
                    color=(color["r"], color["g"], color["b"]), label=f"path: {name}", zorder=3)
    if trajectory:
        xy = np.array(trajectory)
        ax.plot(xy[:, 0], xy[:, 1], color="black", linewidth=0.8, label="executed (base pose)", zorder=4)
        ax.plot(*xy[0], marker="o", color="black", zorder=4)
        ax.plot(*xy[-1], marker="x", color="black", markersize=8, zorder=4)
    draw_samples(ax, latest.get("/predictions/samples", {}))
    draw_goals(ax, latest.get("/predictions/goals", {}))
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(path.name)
    handles = ax.get_legend_handles_labels()[0] + [Patch(label="target", **SCENE_STYLES["target"])] + \
        target_handles + [Patch(label="goals (rank; size ~ mass)", **GOAL_STYLE)]
    ax.legend(handles=handles, loc="upper right", fontsize=7)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=150, bbox_inches="tight")
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    from eval.episode_video import episode_video  # here: eval.episode_video draws with this module's pieces

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", type=Path, help="an episode's .mcap file")
    parser.add_argument("--video", type=Path, metavar="OUT.mp4",
                        help="write the episode video: camera view beside the top-down map")
    parser.add_argument("--camera-only", action="store_true", help="with --video: the plain camera topic")
    parser.add_argument("--fps", type=float, help="video frame rate (default: the log's camera rate)")
    parser.add_argument("--plot", type=Path, metavar="OUT.png", help="write a top-down plot of the episode")
    args = parser.parse_args(argv)
    if args.fps is not None and not args.fps > 0:
        parser.error(f"--fps must be positive, got {args.fps}")
    if args.camera_only and not args.video:
        parser.error("--camera-only needs --video OUT.mp4")
    try:
        print(format_summary(read_summary(args.log)))
        if args.video:
            write = write_camera_video if args.camera_only else episode_video
            frames = write(args.log, args.video, args.fps)
            print(f"video: {args.video} ({frames} frames)")
        if args.plot:
            plot_episode(args.log, args.plot)
            print(f"plot: {args.plot}")
    except (LogReadError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
