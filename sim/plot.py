"""Top-down figures of a home: a labelled plan (matplotlib) beside MuJoCo's own render."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
from sim.mjcf import RECEPTACLE_COLOURS, ROOM_COLOURS  # noqa: E402
from sim.raster import footprint, wall_rect  # noqa: E402

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

_DOOR_STYLE = {"door": ("#b5651d", "-"), "open": ("#888888", ":"), "exterior": ("#2ca02c", "-")}
_FRONT = {0: (1, 0), 90: (0, 1), 180: (-1, 0), 270: (0, -1)}


def draw_plan(ax, home, object_boxes: np.ndarray | None = None, labels: bool = True) -> None:
    """Rooms, walls, doors, receptacles (front edge marked) and objects, labelled."""
    for room in home.rooms:
        for x0, y0, x1, y1 in room.rects:
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color=ROOM_COLOURS[room.type], lw=0))
        x0, y0, x1, y1 = max(room.rects, key=lambda r: (r[2] - r[0]) * (r[3] - r[1]))
        ax.text(
            (x0 + x1) / 2,
            y1 - 0.25,
            f"{room.index} {room.type} ({room.area:.0f} m²)",
            ha="center",
            va="top",
            fontsize=7,
            color="#333333",
            style="italic",
        )
    for wall in home.walls:
        if wall.bottom == 0:
            x0, y0, x1, y1 = wall_rect(wall)
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="#222222", lw=0))
    for door in home.doors:
        colour, style = _DOOR_STYLE[door.kind]
        (x, y), h = door.center, door.width / 2
        xs, ys = ([x - h, x + h], [y, y]) if door.axis == "x" else ([x, x], [y - h, y + h])
        ax.plot(xs, ys, color=colour, ls=style, lw=3, solid_capstyle="butt")
    for rec in home.receptacles:
        x0, y0, x1, y1 = footprint(rec.box)
        small = rec.parent != -1
        ax.add_patch(
            Rectangle(
                (x0, y0),
                x1 - x0,
                y1 - y0,
                facecolor=RECEPTACLE_COLOURS[rec.cls],
                edgecolor="black",
                lw=0.4,
                alpha=0.9,
                zorder=3 if small else 2,
            )
        )
        if not small:
            dx, dy = _FRONT[rec.facing]
            cx, cy = (x0 + x1) / 2 + dx * (x1 - x0) / 2, (y0 + y1) / 2 + dy * (y1 - y0) / 2
            hx, hy = (0, (y1 - y0) / 2) if dx else ((x1 - x0) / 2, 0)
            ax.plot([cx - hx, cx + hx], [cy - hy, cy + hy], color="white", lw=1.2, zorder=3)
        if labels:
            ax.text(
                rec.box[0],
                rec.box[1],
                f"{rec.index} {rec.cls}",
                fontsize=4.5,
                ha="center",
                va="center",
                zorder=4,
                color="black",
            )
    if object_boxes is not None:
        for obj, box in zip(home.objects, object_boxes):
            ax.plot(box[0], box[1], "o", ms=3.5, color="#d62728", mec="white", mew=0.5, zorder=5)
            if labels:
                ax.text(box[0] + 0.08, box[1] + 0.08, obj.cls, fontsize=4.5, color="#d62728", zorder=5)
    ax.set_aspect("equal")
    ax.autoscale_view()


def save_home_figure(home, path: Path, object_boxes: np.ndarray | None = None, render: bool = True) -> None:
    """The plan, and beside it MuJoCo's orthographic top-down render of the compiled model."""
    panels = 2 if render else 1
    fig, axes = plt.subplots(1, panels, figsize=(8 * panels, 8), squeeze=False)
    draw_plan(axes[0, 0], home, object_boxes)
    axes[0, 0].set_title(
        f"home {home.seed}: {home.room_spec}, {home.area:.0f} m², "
        f"{len(home.receptacles)} receptacles, {len(home.objects)} objects",
        fontsize=9,
    )
    if render:
        from sim.mjcf import compile_home
        from sim.render import render_top_down

        import mujoco

        model = compile_home(home, object_boxes)
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        image, (x0, x1, y0, y1) = render_top_down(model, data, home)
        axes[0, 1].imshow(image, extent=(x0, x1, y0, y1), origin="upper")
        axes[0, 1].set_title("compiled MJCF, MuJoCo offscreen render (EGL, orthographic)", fontsize=9)
        axes[0, 1].set_xlim(axes[0, 0].get_xlim())
        axes[0, 1].set_ylim(axes[0, 0].get_ylim())
    for ax in axes[0]:
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)
