"""TAP-LGX: the loop's mechanics against a scripted body (scan, choice, memory, budget, lock-on,
repairs) and the real body's actions in a MuJoCo home (a 360-degree scan, a 2 m advance). The stand-in
server's answers are fixtures."""

import json
import math

import numpy as np
import pytest

from eval.core.records import EpisodeSpec
from eval.env.explorer import SCAN_VIEWS, Sighting
from eval.env.runner import EpisodeRunner
from eval.llm.client import LLMClient, LLMSettings
from eval.llm.prompts import lgx_prior_memory
from eval.methods.base import ExploringMethod
from eval.methods.lgx import ADVANCE_M, LGX_STEPS, MEMORY_ENTRIES, TapLGX
from eval.methods.priors import FreqPrior


class ScriptedBody:
    """An explorer whose scans return what the test says; it records what the method asked of it."""

    def __init__(self, sightings, over_after: int | None = None):
        self.sightings, self.over_after = sightings, over_after
        self.scans, self.advances, self.visits, self.notes, self.values = 0, [], [], [], {}

    @property
    def over(self) -> bool:
        return self.over_after is not None and self.scans >= self.over_after and not self.visits

    def pose(self):
        return np.array([1.0 + len(self.advances), 2.0, 0.0])

    def scan(self):
        sighting = self.sightings(self.scans)
        self.scans += 1
        return sighting

    def advance(self, point, metres):
        self.advances.append((np.asarray(point), metres))

    def go_to(self, point):
        self.visits.append(np.asarray(point))

    def note(self, name, entry):
        self.notes.append(entry)

    def set_note(self, name, value):
        self.values[name] = value


def _sighting(query, objects=(), receptacles=(0, 1)):
    home = query.home
    return Sighting(
        (1.0, 2.0, 0.0),
        {k: np.array(home.objects[k].size) * 0 + k for k in objects},
        {r: np.array([*home.receptacles[r].surface[:2], home.receptacles[r].surface[4]]) for r in receptacles},
    )


@pytest.fixture
def lgx(data_root, llm_server, tmp_path):
    url, server = llm_server
    client = LLMClient(LLMSettings(url=url, cache=str(tmp_path / "cache.jsonl")))
    return TapLGX(client, FreqPrior(data_root, 1)), server


def _other_objects(query, n):
    return [k for k in range(len(query.home.objects)) if k != query.target][:n]


def test_each_step_asks_with_the_memory_and_the_visible_set_and_advances_2_m(lgx, minival_query):
    method, server = lgx
    _, query = minival_query
    others = _other_objects(query, 2)
    server.reply = lambda messages: json.dumps({"object": query.home.receptacles[1].cls})
    body = ScriptedBody(lambda s: _sighting(query, others), over_after=3)
    method.explore(query, body, np.random.default_rng(0))
    assert body.scans == 3 and len(server.requests) == 2 and len(body.advances) == 2
    first, second = (r["messages"] for r in server.requests)
    schema = server.requests[0]["response_format"]["json_schema"]["schema"]
    names = schema["properties"]["object"]["enum"]
    assert set(names) == {query.home.objects[k].cls for k in others} | {query.home.receptacles[r].cls for r in (0, 1)}
    assert f"Which object from [{', '.join(names)}] should I go towards? Reply in ONE word." in first[1]["content"]
    memory = first[0]["content"].split("Memory:\n", 1)[1].splitlines()
    assert memory == lgx_prior_memory(query)[-MEMORY_ENTRIES:] and len(memory) == MEMORY_ENTRIES  # tau = 100 h
    later = second[0]["content"].split("Memory:\n", 1)[1].splitlines()
    assert len(later) == MEMORY_ENTRIES and later[:-1] == memory[1:]  # rolling: the oldest entry drops out
    assert later[-1].startswith("[step 1] near (1.0, 2.0) heading 0 deg observed [") and later[-1].endswith(
        f"-> went toward {query.home.receptacles[1].cls}"
    )
    point, metres = body.advances[0]
    assert metres == ADVANCE_M == 2.0 and np.allclose(point, _sighting(query).receptacles[1])
    assert [n["step"] for n in body.notes] == [1, 2] and body.values["search"]["lock_on"] is False


def test_the_budget_is_30_steps(lgx, minival_query):
    method, server = lgx
    _, query = minival_query
    server.reply = lambda messages: json.dumps({"object": query.home.receptacles[0].cls})
    body = ScriptedBody(lambda s: _sighting(query))
    method.explore(query, body, np.random.default_rng(0))
    assert body.scans == LGX_STEPS == 30 and len(body.advances) == 30 and body.values["search"]["steps"] == 30


def test_seeing_the_target_locks_on_without_asking(lgx, minival_query):
    method, server = lgx
    _, query = minival_query
    server.reply = lambda messages: json.dumps({"object": query.home.receptacles[0].cls})
    body = ScriptedBody(lambda s: _sighting(query, [query.target] if s == 2 else []))
    method.explore(query, body, np.random.default_rng(0))
    assert body.scans == 3 and len(server.requests) == 2 and len(body.advances) == 2
    assert len(body.visits) == 1 and np.allclose(body.visits[0], query.target)  # the sighting's target centre
    assert body.values["search"] == {"steps": 3, "lock_on": True, "nothing_visible": 0}


@pytest.mark.parametrize(
    "reply, repairs",
    [
        ("Spaceship", {"not_json": 1, "unknown_object": 1}),
        ('{"object": "Spaceship"}', {"not_json": 0, "unknown_object": 1}),
        ("", {"not_json": 1, "unknown_object": 1}),
    ],
)
def test_a_reply_outside_the_set_takes_the_fallback_and_is_counted(lgx, minival_query, reply, repairs):
    method, server = lgx
    _, query = minival_query
    server.reply = lambda messages: reply
    body = ScriptedBody(lambda s: _sighting(query, receptacles=(0, 1)), over_after=2)  # one step
    method.explore(query, body, np.random.default_rng(0))
    assert body.notes[0]["repairs"] == repairs and method.repairs["unknown_object"] == 1
    receptacles, p = method.prior.receptacle_probabilities(query)
    prior = dict(zip(receptacles.tolist(), p))
    best = max((0, 1), key=lambda r: (prior.get(r, 0.0), -r))  # FreqPrior's pick among the visible receptacles
    assert np.allclose(body.advances[0][0], _sighting(query).receptacles[best])


def test_a_bare_word_reply_is_accepted(lgx, minival_query):
    method, server = lgx
    _, query = minival_query
    name = query.home.receptacles[1].cls
    server.reply = lambda messages: f" {name.lower()}."
    body = ScriptedBody(lambda s: _sighting(query), over_after=2)
    method.explore(query, body, np.random.default_rng(0))
    assert body.notes[0]["repairs"] == {"not_json": 1, "unknown_object": 0}
    assert np.allclose(body.advances[0][0], _sighting(query).receptacles[1])


class _ScanThenAdvance(ExploringMethod):
    name = "scan_then_advance"

    def __init__(self, point):
        self.point, self.sightings, self.poses = point, [], []

    def explore(self, query, explorer, rng):
        self.poses.append(explorer.pose())
        self.sightings.append(explorer.scan())
        self.poses.append(explorer.pose())
        explorer.advance(self.point, 2.0)
        self.poses.append(explorer.pose())


def test_the_real_body_scans_360_degrees_and_advances_2_m(data_root):
    from sim.dataset import home_path, load_home

    record = load_home(home_path(data_root, 1, "val", 1_000_000))
    runner = EpisodeRunner(record)
    grid = runner.grid
    free = np.argwhere(grid.components == grid.main_component)
    centres = grid.raster.centres(free)
    start, far = centres[0], centres[np.argmax(np.linalg.norm(centres - centres[0], axis=1))]
    target = int(np.argmax(np.linalg.norm(record.boxes[5, :, :2] - start, axis=1)))  # far from the start
    method = _ScanThenAdvance(np.array([far[0], far[1], 0.8]))
    spec = EpisodeSpec(0, 1, 1_000_000, target, 2, 5, (float(start[0]), float(start[1]), 0.0))
    result = runner.run(spec, method, np.random.default_rng(0))
    runner.close()
    sighting = method.sightings[0]
    assert sighting.receptacles and all(0 <= r < len(record.home.receptacles) for r in sighting.receptacles)
    turned = method.poses[1][2] - method.poses[0][2]
    assert math.isclose(math.remainder(turned, 2 * math.pi), -2 * math.pi / SCAN_VIEWS, abs_tol=0.1)  # 7 of 8 turns
    # The advance ends on the planned path, 2 m along it from where the scan left the robot.
    path = grid.plan(method.poses[1][:2], runner.view(method.point)[:2])
    arcs = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    assert arcs[-1] > 2.5  # far enough that the advance stops short of the goal
    k = int(np.searchsorted(arcs, 2.0))
    expected = path[k - 1] + (2.0 - arcs[k - 1]) / (arcs[k] - arcs[k - 1]) * (path[k] - path[k - 1])
    assert np.linalg.norm(method.poses[2][:2] - expected) < 0.3, (method.poses[2], expected)
    assert result.goals_visited == 1 and result.goals[0]["visited"]


def test_scans_that_see_nothing_reach_the_runs_repair_summary_on_the_next_exchange(lgx, minival_query):
    """Steps 1-2 see nothing, step 3 asks, steps 4-5 see nothing: the exchange carries all four (two
    before it, two after the last request), the summary counts them and no reply is counted repaired."""
    from eval.llm.prompts import repair_summary

    method, server = lgx
    _, query = minival_query
    server.reply = lambda messages: json.dumps({"object": query.home.receptacles[1].cls})
    body = ScriptedBody(lambda s: _sighting(query, receptacles=(0, 1) if s == 2 else ()), over_after=6)
    method.explore(query, body, np.random.default_rng(0))
    assert body.values["search"]["nothing_visible"] == 4 and len(server.requests) == 1
    [exchange] = body.notes
    assert exchange["repairs"]["nothing_visible"] == 4 and exchange["system"].startswith("I am a smart robot")
    summary = repair_summary(body.notes)
    assert summary["llm_repairs"]["nothing_visible"] == 4
    assert summary["llm_replies"] == 1 and summary["llm_replies_repaired"] == 0


def test_an_episode_that_never_asks_still_reports_its_empty_scans(lgx, minival_query):
    from eval.llm.prompts import repair_summary

    method, server = lgx
    _, query = minival_query
    body = ScriptedBody(lambda s: _sighting(query, receptacles=()), over_after=4)
    method.explore(query, body, np.random.default_rng(0))
    assert not server.requests and body.notes == [
        {"step": None, "asked": False, "choices": [], "repairs": {"nothing_visible": 3}}
    ]
    assert repair_summary(body.notes) == {
        "llm_replies": 0,
        "llm_repairs": {"nothing_visible": 3},
        "llm_replies_repaired": 0,
    }
