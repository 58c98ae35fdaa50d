"""The top-down figure of an episode from its MCAP log: the scene at tau_f, the target, the method's
samples and ranked goals, the planned paths and the executed trajectory (`plot_episode`), and the
drawing pieces the episode video shares."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the headless backend)
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch, Rectangle  # noqa: E402

from eval.logs.reader import LogReadError, read_messages  # noqa: E402
from eval.logs.schemas import BASE, WORLD  # noqa: E402

SCENE_STYLES = {
    "floor": dict(facecolor="#eeeeee", edgecolor="none"),
    "walls": dict(facecolor="#555555", edgecolor="none"),
    "receptacles": dict(facecolor="#d9b38c", edgecolor="#8c6239", linewidth=0.6),
    "objects": dict(facecolor="#3573d9", edgecolor="none"),
    "target": dict(facecolor="#e31a1c", edgecolor="#67000d", linewidth=1.0, zorder=5),
}
TARGET_COLOR = "#e31a1c"
SAMPLE_COLOR = "#7b2cbf"
GOAL_STYLE = dict(facecolor="#ffd60a", edgecolor="#b35c00")
BELIEF_COLOR = "#1a73f2"  # receptacle tops under the belief search, opacity by mass


def apply_scene_update(entities: dict[str, dict], message: dict) -> None:
    """Update `entities` (id -> entity) in place as a SceneUpdate `message` leaves them."""
    if message["deletions"]:
        entities.clear()  # this logger only deletes everything before re-sending a ranked list
    entities.update({entity["id"]: entity for entity in message["entities"]})


def _rect(ax, cube: dict, **style):
    position, size = cube["pose"]["position"], cube["size"]
    return ax.add_patch(
        Rectangle((position["x"] - size["x"] / 2, position["y"] - size["y"] / 2), size["x"], size["y"], **style)
    )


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
            ax.scatter(
                cube["pose"]["position"]["x"],
                cube["pose"]["position"]["y"],
                s=180,
                facecolor="none",
                edgecolor=TARGET_COLOR,
                linewidth=1.5,
                zorder=5,
            )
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
    return [
        ax.scatter(
            [p["x"] for p in points],
            [p["y"] for p in points],
            s=size,
            color=SAMPLE_COLOR,
            alpha=0.5,
            label="samples",
            zorder=6,
        )
    ]


def draw_belief(ax, belief: dict[str, dict]) -> list:
    """The belief search's masses (a /belief state): each receptacle top shaded by its mass."""
    artists = []
    for entity in belief.values():
        for cube in entity["cubes"]:
            position, size = cube["pose"]["position"], cube["size"]
            artists.append(
                ax.add_patch(
                    Rectangle(
                        (position["x"] - size["x"] / 2, position["y"] - size["y"] / 2),
                        size["x"],
                        size["y"],
                        color=BELIEF_COLOR,
                        lw=0,
                        alpha=cube["color"]["a"],
                        zorder=4,
                    )
                )
            )
    return artists


def draw_goals(ax, goals: dict[str, dict], fontsize: float = 7, masses: bool = False) -> list:
    """The ranked goals (a /predictions/goals state): discs sized by mass, numbered by rank (with
    `masses`, "rank (mass)"); returns the artists."""
    artists = []
    for entity in goals.values():
        info = {pair["key"]: pair["value"] for pair in entity["metadata"]}
        label = info.get("rank", "")
        if masses and info.get("mass"):
            label = f"{label} ({float(info['mass']):.2f})"
        for sphere in entity["spheres"]:
            position, diameter = sphere["pose"]["position"], sphere["size"]["x"]
            artists.append(
                ax.add_patch(
                    plt.Circle((position["x"], position["y"]), diameter / 2, alpha=0.85, zorder=7, **GOAL_STYLE)
                )
            )
            artists.append(
                ax.text(position["x"], position["y"], label, fontsize=fontsize, ha="center", va="center", zorder=8)
            )
    return artists


def episode_title(metadata: dict | None, outcome: dict | None) -> str:
    """Method, habit, home, target and hours; then how the episode ended."""
    if not metadata:
        return ""
    m = metadata
    head = (
        f"{m.get('method', '?')}, habit {m.get('habit', '?')}, home {m.get('home_seed', '?')}: find the "
        f"{m.get('target_class', '?')}, tau {m.get('tau', '?')} -> tau_f {m.get('tau_f', '?')}"
    )
    if not outcome:
        return head + "\n(no outcome logged: the episode did not finish)"
    o = outcome
    travelled = (
        f"{o.get('steps', 0)} steps, {o.get('path_length', 0):.1f} m (shortest {o.get('shortest_path', 0):.1f} m)"
    )
    if o.get("failure") is None:
        return head + f"\nfound at goal {o.get('found_depth')} after {travelled}"
    failure = {
        "mode_exhaustion": f"the goals ran out after {o.get('goals_visited')}",
        "step_budget": f"the step budget ran out at goal {o.get('goals_visited')}",
    }.get(o["failure"], o["failure"])
    return head + f"\nnot found: {failure}, {travelled}"


def plot_episode(path: Path, out: Path) -> None:
    """Top-down figure: floor, walls, receptacles, objects, target, trajectory, paths, samples, goals."""
    latest: dict[str, dict] = {}  # topic -> entity id -> entity, as the latest SceneUpdates leave them
    trajectory, metadata, outcome = [], None, None
    for topic, _, message in read_messages(
        path,
        [
            "/scene",
            "/predictions/samples",
            "/predictions/goals",
            "/belief",
            "/paths",
            "/tf",
            "/episode/metadata",
            "/episode/outcome",
        ],
    ):
        if topic == "/tf":
            trajectory += [
                (tf["translation"]["x"], tf["translation"]["y"])
                for tf in message["transforms"]
                if tf["parent_frame_id"] == WORLD and tf["child_frame_id"] == BASE
            ]
        elif topic == "/episode/metadata":
            metadata = message
        elif topic == "/episode/outcome":
            outcome = message
        else:
            apply_scene_update(latest.setdefault(topic, {}), message)
    if "/scene" not in latest:
        raise LogReadError(f"{path}: no /scene message to plot (log the scene with EpisodeLogger.scene)")

    fig, ax = plt.subplots(figsize=(9, 9.6))
    draw_scene(ax, latest["/scene"])
    target_handles = draw_target(ax, latest["/scene"], metadata)
    if trajectory:
        xy = np.array(trajectory)
        ax.plot(xy[:, 0], xy[:, 1], color="black", linewidth=2.4, alpha=0.35, label="executed", zorder=3)
    planned = sorted(
        (name for name in latest.get("/paths", {}) if name.startswith("planned")),
        key=lambda name: int(name.rsplit("_", 1)[-1]) if name.rsplit("_", 1)[-1].isdigit() else 0,
    )
    colors = plt.get_cmap("tab10")
    for k, name in enumerate(planned):
        for line in latest["/paths"][name]["lines"]:
            ax.plot(
                [p["x"] for p in line["points"]],
                [p["y"] for p in line["points"]],
                linewidth=1.3,
                linestyle=(0, (4, 2)),
                color=colors(k % 10),
                zorder=4,
                label=f"planned to goal {name.rsplit('_', 1)[-1]}",
            )
    if trajectory:
        ax.plot(*xy[0], marker="o", color="black", markersize=7, linestyle="none", zorder=10, label="start")
        ax.plot(*xy[-1], marker="X", color="black", markersize=9, linestyle="none", zorder=10, label="end")
    draw_belief(ax, latest.get("/belief", {}))  # the last belief: what the search had left
    draw_samples(ax, latest.get("/predictions/samples", {}))
    draw_goals(ax, latest.get("/predictions/goals", {}), masses=True)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(episode_title(metadata, outcome) or path.name, fontsize=9)
    handles = (
        ax.get_legend_handles_labels()[0]
        + [Patch(label="target", **SCENE_STYLES["target"])]
        + target_handles
        + [
            Patch(label="goals: rank (mass); size ~ mass", **GOAL_STYLE),
            Patch(label="objects", **SCENE_STYLES["objects"]),
            Patch(label="receptacles", **SCENE_STYLES["receptacles"]),
        ]
    )
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=150, bbox_inches="tight")
    plt.close(fig)
