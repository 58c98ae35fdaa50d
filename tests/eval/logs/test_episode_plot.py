"""The top-down episode figure: labels placed without overlaps and readable, the executed path over the
planned ones, path lengths stated with one measure; and the failure figure's colours and shares."""

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from eval.logs.episode_plot import (  # noqa: E402
    Label,
    episode_title,
    marker_box,
    path_lengths_text,
    place_labels,
    plot_episode,
)
from eval.logs.failure_figure import FAILED_COLORS, FOUND_COLORS, failure_figure, share_text  # noqa: E402
from eval.logs.writer import EpisodeLogger  # noqa: E402


def boxes_of(artists) -> list:
    return [tuple(a.get_window_extent().extents) for a in artists if hasattr(a, "get_text")]


def overlap(a, b) -> float:
    return max(0.0, min(a[2], b[2]) - max(a[0], b[0])) * max(0.0, min(a[3], b[3]) - max(a[1], b[1]))


def test_crowded_labels_are_placed_apart_and_clear_of_the_marks():
    fig, ax = plt.subplots(figsize=(6, 6), dpi=100)
    ax.set_xlim(0, 10)
    ax.set_ylim(0, 10)
    fig.canvas.draw()
    # Three receptacles side by side along a wall, a goal disc on the middle one (the old figure's bottom row).
    labels = [Label(x, 0.4, name, (0.4, 0.25)) for x, name in ((3.0, "CounterTop"), (3.8, "Sink"), (4.6, "CounterTop"))]
    labels += [Label(5.0, 5.0, "SideTable", (0.2, 0.2)) for _ in range(6)]  # six on one spot
    obstacles = [marker_box(ax, 3.8, 0.4, 0.3)]
    artists = place_labels(ax, labels, obstacles, fontsize=7)
    boxes = boxes_of(artists)
    assert len(boxes) == len(labels) and place_labels.last_overlaps == 0
    assert all(overlap(a, b) == 0 for i, a in enumerate(boxes) for b in boxes[i + 1 :])
    assert all(overlap(box, obstacles[0]) == 0 for box in boxes)
    plt.close(fig)


def test_a_label_with_no_free_spot_is_dropped_when_asked():
    fig, ax = plt.subplots(figsize=(2, 2), dpi=100)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    fig.canvas.draw()
    whole = tuple(ax.get_window_extent().extents)
    assert place_labels(ax, [Label(0.5, 0.5, "Sofa")], [whole], drop=True) == []
    assert place_labels.last_overlaps == 1
    plt.close(fig)


def test_path_lengths_are_one_measure_and_say_where_each_ends():
    outcome = {"path_length": 10.52, "shortest_path": 10.70, "failure": None, "found_depth": 2, "steps": 170}
    metadata = {"target_box_tau_f": [0.42, 15.23, 1.06, 0.2, 0.2, 0.03]}
    text = path_lengths_text(outcome, metadata, (1.42, 14.64))
    assert text.startswith("floor-plane path: driven 10.5 m, shortest 10.7 m (to a pose 1.0 m from the target)")
    assert text.endswith("ended 1.16 m from it")
    title = episode_title({"method": "flowmaps", "habit": 2, **metadata}, outcome, (1.42, 14.64))
    assert "found at goal 2 after 170 steps (34.0 s)" in title and text in title


@pytest.fixture(scope="module")
def logged(tmp_path_factory, home, object_boxes, camera_pose):
    path = tmp_path_factory.mktemp("plot") / "episode.mcap"
    with EpisodeLogger(path) as log:
        log.metadata({"method": "flowmaps", "habit": 1, "home_seed": home.seed, "target_class": "Book"})
        log.scene(home, object_boxes, 1, t=0.0)
        goals = [(np.array([3.0, 4.0, 0.8]), 0.6), (np.array([4.0, 2.5, 0.5]), 0.3)]
        log.predictions(0.0, np.random.default_rng(0).uniform(1, 6, (40, 3)), goals)
        points = np.array([[1.0 + 0.1 * k, 2.0 + 0.05 * k] for k in range(30)])
        log.path(0.0, "planned_1", points)
        for k, (x, y) in enumerate(points):
            log.pose(0.2 * k, x, y, 0.0, camera_pose(x, y, 0.0))
        log.path(0.2 * 29, "executed", points)
        log.outcome({"failure": None, "found_depth": 1, "steps": 29, "path_length": 3.2, "shortest_path": 3.0})
    return path


def test_the_figure_reads_at_full_size(logged, tmp_path, monkeypatch):
    figures = []
    real_close = plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: figures.append(fig))  # keep the figure to inspect
    plot_episode(logged, tmp_path / "plot.png")
    (fig,) = figures
    ax = fig.axes[0]
    texts = [t for t in ax.texts if t.get_text()]
    assert texts and min(t.get_fontsize() for t in texts) >= 7
    boxes = [tuple(t.get_window_extent().extents) for t in texts]
    assert all(overlap(a, b) == 0 for i, a in enumerate(boxes) for b in boxes[i + 1 :])
    lines = {line.get_label(): line for line in ax.lines}
    assert lines["executed"].get_zorder() > lines["planned to goal 1"].get_zorder()
    assert lines["end"].get_zorder() > lines["executed"].get_zorder()
    assert "driven 3.2 m, shortest 3.0 m" in ax.get_title(loc="left")
    real_close(fig)
    assert (tmp_path / "plot.png").stat().st_size > 10_000


def test_share_text_never_reads_zero_for_a_few_episodes():
    assert share_text(3, 625) == "3 (0.5 %)"
    assert share_text(1, 2000) == "1 (<0.1 %)"
    assert share_text(17, 625) == "17 (2.7 %)" and share_text(317, 625) == "317 (51 %)"


def test_the_failure_figure_colours_successes_and_failures_apart(tmp_path, monkeypatch):
    rows = (
        [{"found_depth": 1, "failure": None}] * 317
        + [{"found_depth": 3, "failure": None}] * 203
        + [{"found_depth": 7, "failure": None}] * 3
        + [{"found_depth": None, "failure": "mode_exhaustion"}] * 85
        + [{"found_depth": None, "failure": "step_budget"}] * 17
    )
    figures = []
    real_close = plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: figures.append(fig))
    failure_figure(rows, tmp_path / "failures.png", "ObjNav, habit 2, flowmaps: where episodes end")
    (fig,) = figures
    ax = fig.axes[0]
    colours = {matplotlib.colors.to_hex(p.get_facecolor()) for p in ax.patches}
    assert set(FOUND_COLORS) <= colours and set(FAILED_COLORS) <= colours
    texts = [t for t in ax.texts if t.get_text()]
    labels = " | ".join(t.get_text() for t in texts)
    assert "625 episodes" in labels and "found @6-10: 3 (0.5 %)" in labels and "(0 %)" not in labels
    boxes = [tuple(t.get_window_extent().extents) for t in texts]
    assert all(overlap(a, b) == 0 for i, a in enumerate(boxes) for b in boxes[i + 1 :])
    assert not ax.lines  # no stray strokes: blocks and bands only
    real_close(fig)
    assert (tmp_path / "failures.png").read_bytes()[:4] == b"\x89PNG"
