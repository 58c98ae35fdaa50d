"""The belief search: the exact order against brute force, the belief's floor and evidence, what the
camera shows of a top, and episodes under the shared planner."""

from sim.dataset import home_path, load_home
from sim.homespec import fits_on_surface

import numpy as np
import pytest

from eval.core.protocol import Belief
from eval.core.records import EpisodeSpec
from eval.env.belief_search import (
    FLOOR,
    GRID,
    MAX_VISITS_PER_RECEPTACLE,
    EvidenceRule,
    SearchBelief,
    best_order,
    brute_force_order,
    choose,
    expected_time,
    grid_points,
    visible_points,
)
from eval.env.runner import EpisodeRunner
from eval.env.search import BeliefSearch
from eval.env.world import World
from eval.methods.priors import OraclePosterior
from robots.planner import OccupancyGrid


@pytest.mark.parametrize("seed", range(12))
def test_the_exact_order_equals_brute_force(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 7))
    points = rng.uniform(0, 10, (n + 1, 2))
    distance = np.linalg.norm(points[:, None] - points[None], axis=2) * 10 + 80  # ticks: travel + service
    masses = rng.dirichlet(np.ones(n)) * rng.uniform(0.5, 1.0)
    rest = 1.0 - masses.sum()
    start, pair = distance[0, 1:], distance[1:, 1:]
    exact, brute = best_order(start, pair, masses, rest), brute_force_order(start, pair, masses, rest)
    assert expected_time(exact, start, pair, masses, rest) == pytest.approx(
        expected_time(brute, start, pair, masses, rest)
    )
    assert sorted(exact) == list(range(n))
    assert choose("lookahead", start, pair, masses, rest) == exact[0]


def test_the_exact_order_can_beat_the_ratio_rule():
    """Two far receptacles side by side and a near one with a little less mass in the other direction:
    the ratio rule goes near first and pays the long way back; the exact order takes the pair first."""
    start = np.array([100.0, 100.0, 50.0])
    pair = np.array([[0.0, 5.0, 150.0], [5.0, 0.0, 150.0], [150.0, 150.0, 0.0]])
    masses = np.array([0.39, 0.39, 0.22])
    greedy = choose("greedy", start, pair, masses, 0.0)
    exact = best_order(start, pair, masses)
    assert greedy == 2 and exact[0] in (0, 1)
    greedy_order = [2, 0, 1]
    assert expected_time(exact, start, pair, masses, 0.0) < expected_time(greedy_order, start, pair, masses, 0.0)


@pytest.fixture(scope="module")
def record(data_root):
    return load_home(home_path(data_root, 1, "val", 1_000_000))


def test_the_belief_has_a_floor_on_every_compatible_receptacle_and_loses_what_is_seen(record):
    home = record.home
    size = home.objects[0].size
    compatible = [r.index for r in home.receptacles if fits_on_surface(size, r.surface)]
    belief = SearchBelief(home, Belief(np.array([compatible[0]]), np.array([1.0])), size)
    masses = belief.masses()
    assert set(masses) == set(compatible) and sum(masses.values()) == pytest.approx(1.0)
    assert masses[compatible[0]] == pytest.approx(1 - FLOOR)
    seen = {compatible[0]: np.ones(len(belief.points[compatible[0]]), bool)}
    assert belief.observe(seen) == pytest.approx(1 - FLOOR)
    assert belief.masses()[compatible[0]] == 0.0 and belief.normalised()[compatible[1]] == pytest.approx(
        1 / (len(compatible) - 1)
    )
    # The belief never runs out before the compatible receptacles do: each keeps mass until visited.
    for r in compatible:
        for _ in range(MAX_VISITS_PER_RECEPTACLE):
            assert r in belief.candidates() or r == compatible[0]
            belief.visited(r)
    # Once every receptacle has had its visits, those with mass left are candidates again (a visit
    # lowers the mass, it does not remove it); one seen empty never comes back.
    assert sorted(belief.candidates()) == sorted(compatible[1:])
    assert all(belief.mass(r) > 0 for r in compatible[1:])
    belief.observe({r: np.ones(len(belief.points[r]), bool) for r in compatible})
    assert belief.candidates() == []


def test_a_point_seen_empty_keeps_its_miss_share_once_and_is_not_tested_again(record):
    home = record.home
    size = home.objects[0].size
    compatible = [r.index for r in home.receptacles if fits_on_surface(size, r.surface)]
    hard = SearchBelief(home, Belief(np.array([compatible[0]]), np.array([1.0])), size)
    soft = SearchBelief(
        home, Belief(np.array([compatible[0]]), np.array([1.0])), size, rule=EvidenceRule(point_miss=0.2)
    )
    r, n = compatible[0], len(hard.points[compatible[0]])
    half = np.arange(n) < n // 2
    assert hard.observe({r: half}) == pytest.approx((1 - FLOOR) / 2)
    assert soft.observe({r: half}) == pytest.approx(0.8 * (1 - FLOOR) / 2)
    assert soft.mass(r) == pytest.approx((1 - FLOOR) * (0.5 + 0.5 * 0.2))
    # seen again: nothing more is taken, and the seen points are no longer tested
    assert soft.observe({r: half}) == 0.0 and soft.mass(r) == pytest.approx((1 - FLOOR) * 0.6)
    assert not soft.unseen[r][half].any() and soft.unseen[r][~half].all()
    assert not soft.all_seen(r)
    soft.observe({r: ~half})
    assert soft.all_seen(r) and soft.mass(r) == pytest.approx((1 - FLOOR) * 0.2) and r in soft.candidates()
    with pytest.raises(ValueError, match="point_miss must be in"):
        EvidenceRule(point_miss=1.0)


def test_a_spread_leaves_its_share_of_a_top_to_the_grid_beside_the_methods_points(record):
    home = record.home
    size = home.objects[0].size
    compatible = [r.index for r in home.receptacles if fits_on_surface(size, r.surface)]
    r, other = compatible[0], compatible[1]
    x0, y0, x1, y1, z = home.receptacles[r].surface
    own = np.array([[(x0 + x1) / 2, (y0 + y1) / 2, z]] * 3)  # three samples at the top's centre
    belief = Belief(np.array([r, other]), np.array([0.5, 0.5]), points={r: own})
    plain = SearchBelief(home, belief, size, rule=EvidenceRule(spread=0.0))
    spread = SearchBelief(home, belief, size, rule=EvidenceRule(spread=0.25))
    assert len(plain.points[r]) == 3 and len(spread.points[r]) == 3 + GRID * GRID
    assert spread.mass(r) == pytest.approx(plain.mass(r)) and spread.masses() == pytest.approx(plain.masses())
    assert spread.weights[r][:3].sum() == pytest.approx(0.75 * plain.mass(r))
    # a method without points on a top gets the grid either way: the spread changes nothing there
    assert np.array_equal(spread.points[other], plain.points[other])
    assert np.array_equal(spread.weights[other], plain.weights[other])
    # the samples seen empty take the method's share only; the grid's share stays until it is seen too
    samples = np.arange(len(spread.points[r])) < 3
    assert plain.observe({r: np.ones(3, bool)}) == pytest.approx(plain.masses()[other])
    assert spread.observe({r: samples}) == pytest.approx(0.75 * spread.masses()[other])
    assert spread.mass(r) == pytest.approx(0.25 * spread.masses()[other])
    spread.observe({r: ~samples})
    assert spread.mass(r) == 0.0 and spread.all_seen(r)


def test_an_evidence_rule_names_only_its_trial_settings():
    assert EvidenceRule().trial() == {} and EvidenceRule().label() == ""
    assert EvidenceRule(point_miss=0.2).label() == "_miss0.2"
    assert EvidenceRule(spread=0.25).trial() == {"spread": 0.25} and EvidenceRule(spread=0.25).label() == "_spread0.25"
    assert EvidenceRule().options() == []
    assert EvidenceRule(point_miss=0.2, spread=0.25).options() == ["--point-miss", "0.2", "--spread", "0.25"]
    with pytest.raises(ValueError, match="spread must be in"):
        EvidenceRule(spread=-0.1)


def test_a_top_in_view_is_seen_and_one_behind_the_robot_is_not(record):
    home = record.home
    grid = OccupancyGrid.from_home(home)
    size = home.objects[0].size
    target = next(r for r in home.receptacles if r.surface[4] < 1.0 and fits_on_surface(size, r.surface))
    centre = np.array(
        [(target.surface[0] + target.surface[2]) / 2, (target.surface[1] + target.surface[3]) / 2, target.surface[4]]
    )
    pose = grid.viewing_pose(centre)
    with World(home, (0.0, 0.0, 0.0)) as world:
        world.teleport_objects(np.tile([[-50.0, -50.0, -5.0, 0.1, 0.1, 0.1]], (len(home.objects), 1)))  # tops bare
        import mujoco

        world.robot.set_base_pose(world.data, *pose)
        world.robot.set_posture(world.data, 0.35, 0.0, -0.45)
        mujoco.mj_forward(world.model, world.data)
        points = {target.index: grid_points(target.surface, size)}
        seen = visible_points(world, points)
        assert target.index in seen and seen[target.index].mean() > 0.3
        world.robot.set_base_pose(world.data, pose[0], pose[1], pose[2] + np.pi)  # facing away
        mujoco.mj_forward(world.model, world.data)
        assert visible_points(world, points, world.render("segmentation")) == {}  # rendered: nothing in view


def test_the_oracle_under_the_belief_search_finds_its_target_and_logs_its_plans(record):
    runner = EpisodeRunner(record)
    tau, tau_f, target = 10, 12, 0
    start = runner.grid.raster.centres(np.argwhere(runner.grid.components == runner.grid.main_component)[:1])[0]
    spec = EpisodeSpec(0, 1, record.seed, target, tau, tau_f, (float(start[0]), float(start[1]), 0.0))
    first = runner.run(spec, OraclePosterior(), np.random.default_rng(0), search=BeliefSearch()).to_row()
    again = runner.run(spec, OraclePosterior(), np.random.default_rng(0), search=BeliefSearch()).to_row()
    runner.close()
    assert first["found_depth"] is not None and first["failure"] is None
    plans = first["notes"]["belief_search"]["plans"]
    assert len(plans) == first["goals_visited"] and plans[0]["goal"] == first["goals"][0]["receptacle"]
    assert sum(plans[0]["belief"].values()) == pytest.approx(1.0, abs=1e-3)
    assert {k: v for k, v in first.items() if k != "wall_time_s"} == {
        k: v for k, v in again.items() if k != "wall_time_s"
    }
