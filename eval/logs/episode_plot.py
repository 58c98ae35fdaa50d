"""The top-down figure of an episode from its MCAP log: the scene at tau_f, the target, the method's
samples and ranked goals, the planned paths and the executed trajectory (`plot_episode`), and the
drawing pieces the episode video shares."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the headless backend)
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch, Rectangle  # noqa: E402

from eval.logs.reader import LogReadError, read_messages  # noqa: E402
from eval.logs.schemas import BASE, WORLD  # noqa: E402
from robots.planner import VIEWING_DISTANCE  # noqa: E402
from robots.stepping import TICK_S  # noqa: E402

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
PLOT_DPI = 120  # the episode figure's: 7 pt = 12 px
BELIEF_COLOR = "#1a73f2"  # receptacle tops under the belief search, opacity by mass


@dataclass
class Label:
    """A text to place near an anchor (data coordinates): on it where it fits, else beside the anchor's
    keep-out box (`half`: its half width and height in metres, e.g. a receptacle's box or a goal disc)
    with a leader line back to it."""

    x: float
    y: float
    text: str
    half: tuple[float, float] = (0.0, 0.0)
    centred: bool = True  # the anchor's own box is a candidate place (receptacles; not goal discs)
    style: dict = field(default_factory=dict)


_DIRECTIONS = [(0, 1), (0, -1), (1, 0), (-1, 0), (1, 1), (-1, 1), (1, -1), (-1, -1)]
_DIRECTIONS += [(ux * a, uy * b) for a, b in ((0.5, 1), (1, 0.5)) for ux in (1, -1) for uy in (1, -1)]
_STEPS_PX = (0, 4, 10, 18, 28, 40, 54, 70, 90, 115)  # distances beyond the keep-out box tried, in display pixels


def _overlap(a, b) -> float:
    """Overlap area of two boxes (x0, y0, x1, y1)."""
    return max(0.0, min(a[2], b[2]) - max(a[0], b[0])) * max(0.0, min(a[3], b[3]) - max(a[1], b[1]))


def marker_box(ax, x: float, y: float, radius_m: float = 0.0, radius_px: float = 0.0) -> tuple:
    """The display box (x0, y0, x1, y1) of a round mark of `radius_m` metres plus `radius_px` pixels at (x, y)."""
    (px, py), (qx, _) = ax.transData.transform([(x, y), (x + radius_m, y)])
    r = abs(qx - px) + radius_px
    return px - r, py - r, px + r, py + r


def place_labels(
    ax,
    labels: list[Label],
    obstacles: list[tuple] = (),
    fontsize: float = 7,
    drop: bool = False,
    pad_px: float = 2.0,
    **style,
) -> list:
    """Place `labels` in order (the first get the best spots) so that no two overlap and none covers an
    obstacle (display boxes, see `marker_box`): each goes on its anchor's box if free, else beside it at
    growing distances in sixteen directions, with a leader line when moved off; where nothing is free it
    takes the least-overlapping spot, or is left out with `drop`. The axes' limits must be final.
    Returns the artists; `place_labels.last_overlaps` counts the labels that overlap something."""
    fig = ax.figure
    renderer = fig.canvas.get_renderer()
    frame = ax.get_window_extent(renderer)
    bounds = (frame.x0, frame.y0, frame.x1, frame.y1)
    taken = [tuple(box) for box in obstacles]
    artists, overlapping = [], 0
    to_data = ax.transData.inverted()
    for label in labels:
        text = ax.text(
            label.x, label.y, label.text, ha="center", va="center", fontsize=fontsize, **{**style, **label.style}
        )
        extent = text.get_window_extent(renderer)
        w, h = extent.width / 2 + pad_px, extent.height / 2 + pad_px
        (ax_px, ay_px), (hx_px, hy_px) = ax.transData.transform(
            [(label.x, label.y), (label.x + label.half[0], label.y + label.half[1])]
        )
        hx, hy = abs(hx_px - ax_px), abs(hy_px - ay_px)
        candidates = [(0.0, 0.0, 0)] if label.centred else []
        for step in _STEPS_PX:
            for ux, uy in _DIRECTIONS:
                candidates.append((ux * (hx + w + step), uy * (hy + h + step), 1 + step))
        best, best_cost = None, None
        for dx, dy, moved in candidates:
            cx, cy = ax_px + dx, ay_px + dy
            box = (cx - w, cy - h, cx + w, cy + h)
            outside = box[0] < bounds[0] or box[1] < bounds[1] or box[2] > bounds[2] or box[3] > bounds[3]
            cost = sum(_overlap(box, other) for other in taken) + (1e9 if outside else 0.0)
            if cost == 0:
                best, best_cost = (cx, cy, box, moved), 0.0
                break
            if best_cost is None or cost < best_cost:
                best, best_cost = (cx, cy, box, moved), cost
        cx, cy, box, moved = best
        if best_cost > 0:
            overlapping += 1
            if drop:
                text.remove()
                continue
        text.set_position(to_data.transform((cx, cy)))
        taken.append(box)
        artists.append(text)
        if moved > 1 or (moved and not label.centred):
            # From the keep-out box's edge to the nearest point of the label's box.
            ex = min(max(ax_px, box[0]), box[2])
            ey = min(max(ay_px, box[1]), box[3])
            dx, dy = ex - ax_px, ey - ay_px
            scale = min(hx / abs(dx) if dx else np.inf, hy / abs(dy) if dy else np.inf, 1.0)
            start = to_data.transform((ax_px + dx * scale, ay_px + dy * scale))
            end = to_data.transform((ex, ey))
            artists += ax.plot(
                [start[0], end[0]],
                [start[1], end[1]],
                color=label.style.get("color", style.get("color", "#444444")),
                linewidth=0.6,
                alpha=0.8,
                zorder=text.get_zorder() - 0.1,
            )
    place_labels.last_overlaps = overlapping
    return artists


place_labels.last_overlaps = 0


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


def draw_scene(ax, scene: dict[str, dict]) -> list[Label]:
    """Floor, walls, receptacles, objects and the target of a /scene state; returns the receptacles'
    class labels (anchored on their boxes) for `place_labels`."""
    for name, style in SCENE_STYLES.items():
        entity = scene.get(name)
        for cube in entity["cubes"] if entity else ():
            _rect(ax, cube, **style)
    receptacles = scene.get("receptacles", {})
    labels = []
    for k, text in enumerate(receptacles.get("texts", [])):
        position = text["pose"]["position"]
        cubes = receptacles.get("cubes", [])
        size = cubes[k]["size"] if k < len(cubes) else {"x": 0.0, "y": 0.0}
        labels.append(Label(position["x"], position["y"], text["text"], (size["x"] / 2, size["y"] / 2)))
    return labels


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


def draw_goals(ax, goals: dict[str, dict], fontsize: float = 7, numbered: bool = True) -> list:
    """The ranked goals (a /predictions/goals state): discs sized by mass, with `numbered` their rank
    written on them; returns the artists (`goal_labels` gives the labels to place beside them instead)."""
    artists = []
    for entity in goals.values():
        rank = {pair["key"]: pair["value"] for pair in entity["metadata"]}.get("rank", "")
        for sphere in entity["spheres"]:
            position, diameter = sphere["pose"]["position"], sphere["size"]["x"]
            artists.append(
                ax.add_patch(
                    plt.Circle((position["x"], position["y"]), diameter / 2, alpha=0.85, zorder=7, **GOAL_STYLE)
                )
            )
            if numbered:
                artists.append(
                    ax.text(
                        position["x"],
                        position["y"],
                        rank,
                        fontsize=fontsize,
                        ha="center",
                        va="center",
                        zorder=8,
                        fontweight="bold",
                    )
                )
    return artists


def goal_discs(goals: dict[str, dict]) -> list[tuple[float, float, float, str, float | None]]:
    """(x, y, radius, rank, mass) of each goal disc of a /predictions/goals state, best rank first."""
    discs = []
    for entity in goals.values():
        info = {pair["key"]: pair["value"] for pair in entity["metadata"]}
        mass = float(info["mass"]) if info.get("mass") else None
        for sphere in entity["spheres"]:
            p = sphere["pose"]["position"]
            discs.append((p["x"], p["y"], sphere["size"]["x"] / 2, info.get("rank", ""), mass))
    return sorted(discs, key=lambda d: int(d[3]) if d[3].isdigit() else 1_000_000)


def goal_labels(goals: dict[str, dict]) -> list[Label]:
    """ "rank (mass)" beside each goal disc, best rank first."""
    return [
        Label(x, y, f"{rank} ({mass:.2f})" if mass is not None else rank, (r, r), centred=False)
        for x, y, r, rank, mass in goal_discs(goals)
    ]


def _distance_to_target(end_xy, metadata: dict | None) -> float | None:
    box = (metadata or {}).get("target_box_tau_f")
    if end_xy is None or box is None:
        return None
    return float(np.hypot(box[0] - end_xy[0], box[1] - end_xy[1]))


def path_lengths_text(outcome: dict, metadata: dict | None = None, end_xy=None) -> str:
    """The path lengths, one measure for both: the length in the floor plane of the base's path. Driven:
    from the start to the episode's end; shortest (the SPL reference): from the start to the nearest
    pose `VIEWING_DISTANCE` from the target. A success ends where the target was first seen, which can
    be up to `SUCCESS_DISTANCE` from it, so the driven path may be the shorter one; the end's distance
    says so."""
    text = (
        f"floor-plane path: driven {outcome.get('path_length', 0):.1f} m, shortest "
        f"{outcome.get('shortest_path', 0):.1f} m (to a pose {VIEWING_DISTANCE:.1f} m from the target)"
    )
    distance = _distance_to_target(end_xy, metadata)
    return text + (f"; ended {distance:.2f} m from it" if distance is not None else "")


def episode_title(metadata: dict | None, outcome: dict | None, end_xy=None) -> str:
    """Method, habit, home, target and hours; then how the episode ended and the path lengths."""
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
    steps = f"{o.get('steps', 0)} steps ({o.get('steps', 0) * TICK_S:.1f} s)"
    if o.get("failure") is None:
        ending = f"found at goal {o.get('found_depth')} after {steps}"
    else:
        ending = "not found: " + {
            "mode_exhaustion": f"the goals ran out after {o.get('goals_visited')}",
            "step_budget": f"the step budget ran out at goal {o.get('goals_visited')}",
        }.get(o["failure"], o["failure"])
        ending += f", {steps}"
    return head + f"\n{ending}\n{path_lengths_text(o, metadata, end_xy)}"


def scene_extent(scene: dict[str, dict], margin: float = 0.3) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) of the floor and walls, grown by `margin` metres."""
    corners = []
    for name in ("floor", "walls"):
        for cube in scene.get(name, {}).get("cubes", []):
            p, s = cube["pose"]["position"], cube["size"]
            corners += [(p["x"] - s["x"] / 2, p["y"] - s["y"] / 2), (p["x"] + s["x"] / 2, p["y"] + s["y"] / 2)]
    if not corners:
        raise LogReadError(
            "the /scene message has no floor or walls to size the map by; log the scene with EpisodeLogger.scene"
        )
    corners = np.array(corners)
    (x0, y0), (x1, y1) = corners.min(axis=0), corners.max(axis=0)
    return x0 - margin, y0 - margin, x1 + margin, y1 + margin


def target_marks(metadata: dict | None, scene: dict[str, dict]) -> list[tuple[float, float, float]]:
    """(x, y, radius) of the rings `draw_target` draws around the target."""
    boxes = [(metadata or {}).get(key) for key in ("target_box_tau", "target_box_tau_f")]
    if None not in boxes:
        return [(b[0], b[1], 0.3) for b in boxes]
    return [
        (c["pose"]["position"]["x"], c["pose"]["position"]["y"], 0.3) for c in scene.get("target", {}).get("cubes", [])
    ]


def plot_episode(path: Path, out: Path) -> None:
    """Top-down figure: floor, walls, receptacles, objects, target, trajectory, paths, samples, goals;
    labels placed without overlaps (goals first, then receptacles), the executed path on top."""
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

    scene = latest["/scene"]
    x0, y0, x1, y1 = scene_extent(scene)
    width_in = 7.5
    # Placed at the dpi it is saved at: text extents (hinted) do not scale exactly with the dpi.
    fig = plt.figure(figsize=(width_in + 2.6, width_in * (y1 - y0) / (x1 - x0) + 1.4), dpi=PLOT_DPI)
    ax = fig.add_axes((0.07, 0.06, width_in / (width_in + 2.6) - 0.02, 1 - 0.06 - 1.2 / fig.get_figheight()))
    receptacle_labels = draw_scene(ax, scene)
    target_handles = draw_target(ax, scene, metadata)
    xy = np.array(trajectory) if trajectory else None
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
                linewidth=2.6,
                linestyle=(0, (3, 2)),
                color=colors(k % 10),
                zorder=4,
                label=f"planned to goal {name.rsplit('_', 1)[-1]}",
            )
    if xy is not None:  # the executed path over the planned ones
        ax.plot(xy[:, 0], xy[:, 1], color="black", linewidth=1.2, label="executed", zorder=6.5)
        ax.plot(*xy[0], marker="o", color="black", markersize=7, linestyle="none", zorder=10, label="start")
        ax.plot(*xy[-1], marker="X", color="black", markersize=9, linestyle="none", zorder=10, label="end")
    draw_belief(ax, latest.get("/belief", {}))  # the last belief: what the search had left
    draw_samples(ax, latest.get("/predictions/samples", {}))
    goals = latest.get("/predictions/goals", {})
    draw_goals(ax, goals, numbered=False)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(episode_title(metadata, outcome, None if xy is None else xy[-1]) or path.name, fontsize=9, loc="left")
    fig.canvas.draw()  # final limits and layout: display coordinates for the labels
    obstacles = [marker_box(ax, x, y, r) for x, y, r, *_ in goal_discs(goals)]
    obstacles += [marker_box(ax, x, y, r) for x, y, r in target_marks(metadata, scene)]
    if xy is not None:
        obstacles += [marker_box(ax, *xy[0], radius_px=8), marker_box(ax, *xy[-1], radius_px=10)]
    placed = place_labels(
        ax,
        goal_labels(goals),
        obstacles,
        fontsize=8,
        zorder=12,
        color="#222222",
        fontweight="bold",
        bbox=dict(boxstyle="round,pad=0.15", facecolor="#fff3b0", edgecolor="#b35c00", linewidth=0.5),
    )
    obstacles += [tuple(a.get_window_extent().extents) for a in placed if hasattr(a, "get_text")]
    place_labels(
        ax,
        receptacle_labels,
        obstacles,
        fontsize=7,
        zorder=11,
        color="#5a3b1c",
        bbox=dict(boxstyle="square,pad=0.1", facecolor="white", edgecolor="none", alpha=0.7),
    )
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
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=PLOT_DPI, bbox_inches="tight")
    plt.close(fig)
