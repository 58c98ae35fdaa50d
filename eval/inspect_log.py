"""Inspect an episode log: topics, message counts, sim-time span, episode metadata and outcome.

    python eval/inspect_log.py EPISODE.mcap [--video camera.mp4 [--fps F]] [--plot topdown.png]

`--video` turns the head-camera topic into an H.264 mp4 (one frame per camera message, played at the
log's own rate unless --fps is given); `--plot` draws the top-down scene with the executed trajectory,
the logged paths, the method's samples and its ranked goals. Unreadable input exits with status 2.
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
from matplotlib.patches import Patch, Rectangle  # noqa: E402

from eval.mcap_log import BASE, WORLD, LogReadError, LogSummary, read_messages, read_summary  # noqa: E402
from eval.video import write_mp4  # noqa: E402

CAMERA_TOPIC = "/camera/image"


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


def write_camera_video(path: Path, out: Path, fps: float | None = None) -> int:
    """The camera topic as an mp4, one frame per message; `fps` defaults to the log's camera rate."""
    images = [(t, message["data"]) for _, t, message in read_messages(path, [CAMERA_TOPIC])]
    if not images:
        raise LogReadError(f"{path}: no {CAMERA_TOPIC} messages to make a video from "
                           "(the episode was logged without camera images)")
    if fps is None:
        span = images[-1][0] - images[0][0]
        fps = (len(images) - 1) / span if span > 0 else 1.0

    def frames():
        for k, (_, data) in enumerate(images):
            bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
            if bgr is None:
                raise LogReadError(f"{path}: camera message {k} is not a decodable JPEG")
            yield bgr[:, :, ::-1]

    return write_mp4(out, frames(), fps)


def _rect(ax, cube: dict, **style) -> None:
    position, size = cube["pose"]["position"], cube["size"]
    ax.add_patch(Rectangle((position["x"] - size["x"] / 2, position["y"] - size["y"] / 2), size["x"], size["y"],
                           **style))


def plot_episode(path: Path, out: Path) -> None:
    """Top-down figure: floor, walls, receptacles, objects, target, trajectory, paths, samples, goals."""
    latest: dict[str, dict] = {}  # topic -> entity id -> entity, as the latest SceneUpdates leave them
    trajectory = []
    for topic, _, message in read_messages(path, ["/scene", "/predictions/samples", "/predictions/goals",
                                                  "/paths", "/tf"]):
        if topic == "/tf":
            trajectory += [(tf["translation"]["x"], tf["translation"]["y"]) for tf in message["transforms"]
                           if tf["parent_frame_id"] == WORLD and tf["child_frame_id"] == BASE]
            continue
        entities = latest.setdefault(topic, {})
        if message["deletions"]:
            entities.clear()  # this logger only deletes everything before re-sending a ranked list
        entities.update({entity["id"]: entity for entity in message["entities"]})
    if "/scene" not in latest:
        raise LogReadError(f"{path}: no /scene message to plot (log the scene with EpisodeLogger.scene)")

    fig, ax = plt.subplots(figsize=(9, 9))
    styles = {"floor": dict(facecolor="#eeeeee", edgecolor="none"),
              "walls": dict(facecolor="#555555", edgecolor="none"),
              "receptacles": dict(facecolor="#d9b38c", edgecolor="#8c6239", linewidth=0.6),
              "objects": dict(facecolor="#3573d9", edgecolor="none"),
              "target": dict(facecolor="#e31a1c", edgecolor="#67000d", linewidth=1.0, zorder=5)}
    for name, style in styles.items():
        entity = latest["/scene"].get(name)
        for cube in entity["cubes"] if entity else ():
            _rect(ax, cube, **style)
    for cube in latest["/scene"].get("target", {}).get("cubes", []):  # objects are small: ring the target
        ax.scatter(cube["pose"]["position"]["x"], cube["pose"]["position"]["y"], s=180, facecolor="none",
                   edgecolor="#e31a1c", linewidth=1.5, zorder=5)
    for text in latest["/scene"].get("receptacles", {}).get("texts", []):
        position = text["pose"]["position"]
        ax.text(position["x"], position["y"], text["text"], fontsize=5, ha="center", va="center", color="#5a3b1c")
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
    samples = [s["pose"]["position"] for e in latest.get("/predictions/samples", {}).values() for s in e["spheres"]]
    if samples:
        ax.scatter([p["x"] for p in samples], [p["y"] for p in samples], s=6, color="#7b2cbf", alpha=0.5,
                   label="samples", zorder=6)
    for entity in latest.get("/predictions/goals", {}).values():
        info = {pair["key"]: pair["value"] for pair in entity["metadata"]}
        for sphere in entity["spheres"]:
            position, diameter = sphere["pose"]["position"], sphere["size"]["x"]
            ax.add_patch(plt.Circle((position["x"], position["y"]), diameter / 2, facecolor="#ffd60a",
                                    edgecolor="#b35c00", alpha=0.85, zorder=7))
            ax.text(position["x"], position["y"], info.get("rank", ""), fontsize=7, ha="center", va="center",
                    zorder=8)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(path.name)
    handles = ax.get_legend_handles_labels()[0] + [
        Patch(label="target", **styles["target"]),
        Patch(facecolor="#ffd60a", edgecolor="#b35c00", label="goals (rank; size ~ mass)")]
    ax.legend(handles=handles, loc="upper right", fontsize=7)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=150, bbox_inches="tight")
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", type=Path, help="an episode's .mcap file")
    parser.add_argument("--video", type=Path, metavar="OUT.mp4", help="write the camera topic as an mp4")
    parser.add_argument("--fps", type=float, help="video frame rate (default: the log's camera rate)")
    parser.add_argument("--plot", type=Path, metavar="OUT.png", help="write a top-down plot of the episode")
    args = parser.parse_args(argv)
    if args.fps is not None and not args.fps > 0:
        parser.error(f"--fps must be positive, got {args.fps}")
    try:
        print(format_summary(read_summary(args.log)))
        if args.video:
            frames = write_camera_video(args.log, args.video, args.fps)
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
