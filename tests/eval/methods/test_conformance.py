"""Every method keeps the contract of what it answers (eval.core.protocol.ANSWERS): each registered method
that needs no LLM server, with the shipped checkpoints, and the plug-in example docs/examples/hour_prior.

On three queries of one minival home, each kind a method declares (`answer_kinds`) is asked; the same seed
gives the same answer (two fresh generators); probabilities are finite, >= 0 and sum to 1 over valid,
distinct receptacles; samples are finite and inside the home's bounds; a goal with a receptacle stands on
that receptacle's top, any other inside the home's outline."""

from __future__ import annotations

import sys
from pathlib import Path

from sim.dataset import home_path, load_home

import numpy as np
import pytest

from eval.core.protocol import Belief, Goal, answer_kinds, query_at, query_pairs
from eval.methods import build_method, method_options
from eval.methods.base import Prediction
from eval.methods.registry import method_names

REPOSITORY = Path(__file__).resolve().parents[3]
CHECKPOINTS = [REPOSITORY / "checkpoints"]
EXAMPLE_SRC = REPOSITORY / "docs" / "examples" / "hour_prior" / "src"
METHODS = [name for name in method_names(plugins=False) if name not in method_names(tag="llm")] + ["hour_prior:build"]
K, SEED = 8, 11
TOP = 1e-3  # m: on a top (the data set stores boxes in float32)
WALL = 0.15  # m: a goal between two rooms' floors may stand in the wall line (half a wall and a margin)


@pytest.fixture(scope="module")
def queries(data_root):
    """Three queries of the first minival home: three objects, early, middle and late (tau, tau_f) pairs."""
    record = load_home(home_path(data_root, 1, "val", 1_000_000))
    pairs = query_pairs(len(record.assignment))
    chosen = [pairs[0], pairs[len(pairs) // 2], pairs[-1]]
    return [
        query_at(record.home, 1, record.assignment, record.boxes, target % len(record.home.objects), tau, tau_f)
        for target, (tau, tau_f) in enumerate(chosen)
    ]


@pytest.fixture(scope="module")
def built(data_root):
    """build(name) -> the method, built once for the module (the example's source on sys.path)."""
    sys.path.insert(0, str(EXAMPLE_SRC))
    cache = {}

    def build(name: str):
        if name not in cache:
            try:
                cache[name] = build_method(name, 1, data_root, CHECKPOINTS, method_options())
            except FileNotFoundError as exc:  # a checkpoint not shipped: nothing to check
                cache[name] = exc
        if isinstance(cache[name], FileNotFoundError):
            pytest.skip(str(cache[name]))
        return cache[name]

    yield build
    sys.path.remove(str(EXAMPLE_SRC))


def bounds(home) -> tuple[np.ndarray, np.ndarray]:
    """The home's box: its rooms' floor rectangles in x, y; the floor to the ceiling in z."""
    rects = np.array([rect for room in home.rooms for rect in room.rects])
    return (
        np.array([rects[:, 0].min(), rects[:, 1].min(), 0.0]),
        np.array([rects[:, 2].max(), rects[:, 3].max(), home.ceiling_height]),
    )


def check_probabilities(home, receptacles, p, label: str) -> None:
    receptacles, p = np.asarray(receptacles), np.asarray(p, dtype=float)
    assert receptacles.shape == p.shape and len(p), label
    assert np.all(np.isfinite(p)) and np.all(p >= 0) and abs(p.sum() - 1) < 1e-6, f"{label}: {p}"
    assert len(set(receptacles.tolist())) == len(receptacles), label
    assert all(0 <= int(r) < len(home.receptacles) for r in receptacles), label


def check_samples(home, samples, k: int, label: str) -> None:
    samples = np.asarray(samples, dtype=float)
    low, high = bounds(home)
    assert samples.shape == (k, 3) and np.all(np.isfinite(samples)), label
    assert np.all(samples >= low - 1e-6) and np.all(samples <= high + 1e-6), f"{label}: outside {low}..{high}"


def check_goal(query, goal: Goal, label: str) -> None:
    point = np.asarray(goal.point, dtype=float)
    assert point.shape == (3,) and np.all(np.isfinite(point)), label
    # its mass ranks it: a share of samples, a probability, a rank weight (random) or None (last_seen)
    assert goal.mass is None or (np.isfinite(goal.mass) and goal.mass >= 0), label
    if goal.receptacle is not None:
        assert 0 <= goal.receptacle < len(query.home.receptacles), f"{label}: receptacle {goal.receptacle}"
        x0, y0, x1, y1, z = query.home.receptacles[goal.receptacle].surface
        assert x0 - TOP <= point[0] <= x1 + TOP and y0 - TOP <= point[1] <= y1 + TOP, f"{label}: {point} off its top"
        assert abs(point[2] - z - query.target_size[2] / 2) < TOP, f"{label}: not on receptacle {goal.receptacle}"
    else:
        x, y = point[:2]
        assert any(
            x0 - WALL <= x <= x1 + WALL and y0 - WALL <= y <= y1 + WALL
            for room in query.home.rooms
            for x0, y0, x1, y1 in room.rects
        ), f"{label}: goal {point} outside the home"


def same(a, b) -> bool:
    """Equal answers: arrays, goals, beliefs and predictions compared field by field."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b))
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (Goal, Belief, Prediction)):
        return type(a) is type(b) and same(vars(a), vars(b))
    return a == b


def answer(method, kind: str, query, seed: int | None):
    """The method's answer of `kind` to `query`, with a fresh generator of `seed`."""
    rng = np.random.default_rng(seed)
    if kind == "samples":
        return method.sample(query, K, rng)
    if kind == "goals":
        return method.goals(query, query.object_boxes[query.target, :2] + 1.0, rng)
    if kind == "belief":
        return method.belief(query, rng)
    if kind == "receptacles":
        return method.receptacle_probabilities(query)
    if kind == "online":  # from a point beside the object, straight-line distances
        start = query.object_boxes[query.target, :2] + 1.0
        return method.next_goal(query, [], lambda point: float(np.linalg.norm(np.asarray(point)[:2] - start)))
    raise AssertionError(kind)


@pytest.mark.parametrize("name", METHODS)
def test_each_declared_answer_keeps_the_contract(built, queries, name):
    method = built(name)
    kinds = answer_kinds(method)
    assert kinds, f"{name} answers nothing"
    for number, query in enumerate(queries):
        for kind in sorted(kinds - {"explores"}):  # an exploring method needs an episode's world (test_objnav)
            label = f"{name} {kind} query {number} (tau {query.tau}, tau_f {query.tau_f})"
            first = answer(method, kind, query, SEED)
            assert same(first, answer(method, kind, query, SEED)), f"{label}: the same seed, another answer"
            if kind == "samples":
                check_samples(query.home, first, K, label)
            elif kind == "goals":
                assert isinstance(first, Prediction) and first.goals, label
                for goal in first.goals:
                    check_goal(query, goal, label)
                if first.samples is not None:
                    check_samples(query.home, first.samples, len(first.samples), label)
            elif kind == "belief":
                assert isinstance(first, Belief), label
                check_probabilities(query.home, first.receptacles, first.mass, label)
                for points in first.points.values():
                    check_samples(query.home, points, len(points), label)
            elif kind == "receptacles":
                check_probabilities(query.home, *first, label)
            elif kind == "online":
                assert first is not None, f"{label}: no first goal"
                check_goal(query, first, label)


@pytest.mark.parametrize("name", METHODS)
def test_the_batch_keeps_the_contract(built, queries, name):
    """sample_many (what the distributional protocol asks) gives K finite samples inside the home per
    query, the same for the same seed."""
    method = built(name)
    if "samples" not in answer_kinds(method):
        pytest.skip(f"{name} draws no samples")
    first = method.sample_many(queries, K, np.random.default_rng(SEED))
    assert same(first, method.sample_many(queries, K, np.random.default_rng(SEED)))
    assert len(first) == len(queries)
    for query, samples in zip(queries, first):
        check_samples(query.home, samples, K, f"{name} sample_many")
