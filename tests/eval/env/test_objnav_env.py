"""The environment interfaces: dm_env's own test mixin, Gymnasium's env checker, bad actions, the
end-of-episode contract, the shaped reward, and the scripted agent through the environment equal to
the episode runner row for row."""

from sim.dataset import home_path, load_home

import numpy as np
import pytest
from absl.testing import absltest
from dm_env import test_utils

from eval.env.episodes import episode_specs
from eval.env.objnav_env import ObjNavEnvironment
from eval.env.runner import EpisodeRunner
from eval.env.scripted_agent import ScriptedAgent
from eval.methods import build_method


@pytest.fixture(scope="module")
def specs(data_root):
    return episode_specs(data_root, 1, seed=0, episodes=6)


@pytest.fixture
def env(data_root, specs):
    environment = ObjNavEnvironment(data_root, 1, episodes=specs, budget=30)
    yield environment
    environment.close()


STILL = {"base": [0.0, 0.0], "head": [0.0, -0.45], "torso": [0.35]}


@pytest.fixture(scope="class")
def mixin_env(request, data_root, specs):
    request.cls.data_root, request.cls.specs = data_root, specs


@pytest.mark.usefixtures("mixin_env")
class TestDmEnvContract(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return ObjNavEnvironment(self.data_root, 1, episodes=self.specs, budget=8)  # 20 steps cross a truncation

    def make_action_sequence(self):
        for _ in range(20):
            yield STILL


def test_gymnasium_env_checker_passes(data_root, specs):
    import gymnasium
    from gymnasium.utils.env_checker import check_env

    import eval.env.gym_env  # noqa: F401  (registers the id)

    env = gymnasium.make("FlowMapsSuite/ObjNav-v0", data=data_root, habit=1, episodes=specs, budget=30)
    check_env(env.unwrapped, skip_render_check=False)
    observation, info = env.reset(seed=3)
    again, _ = env.reset(seed=3)
    assert info["spec"] == env.unwrapped.env.spec and np.array_equal(observation["rgb"], again["rgb"])
    assert env.render().shape == (120, 160, 3) and observation["depth"].shape == (120, 160)
    env.close()


@pytest.mark.parametrize(
    "action, message",
    [
        ({"base": [0.1, 0.0], "head": [0.0, 0.0]}, "keys"),
        ({"base": [0.1, 0.0, 0.0], "head": [0.0, 0.0], "torso": [0.2]}, r"shape \(2,\)"),
        ({"base": [np.nan, 0.0], "head": [0.0, 0.0], "torso": [0.2]}, "not finite"),
        ({"base": [0.1, 0.0], "head": [np.inf, 0.0], "torso": [0.2]}, "not finite"),
        ([0.1, 0.0], "dict"),
    ],
)
def test_a_bad_action_is_refused_and_leaves_the_physics_alone(env, action, message):
    env.reset()
    env.step(STILL)
    before = env.world.data.qpos.copy(), env.world.data.time, env.steps
    with pytest.raises(ValueError, match=message):
        env.step(action)
    assert (
        np.array_equal(env.world.data.qpos, before[0]) and env.world.data.time == before[1] and env.steps == before[2]
    )


def test_out_of_bound_actions_are_clipped_to_the_spec(env):
    env.reset()
    for _ in range(15):
        env.step({"base": [5.0, 0.0], "head": [9.0, -9.0], "torso": [1.0]})
    spec = env.action_spec()
    v, omega = env.world.robot.base_ctrl(env.world.data)
    assert v == pytest.approx(spec["base"].maximum[0]) and omega == 0.0  # reached the v_max setpoint
    assert env.world.robot.head_ctrl(env.world.data) == pytest.approx(
        tuple(spec["head"].maximum * [1, 0] + spec["head"].minimum * [0, 1])
    )


def test_the_budget_truncates_with_discount_one_and_the_next_step_starts_a_new_episode(env, specs):
    first = env.reset(specs[0])
    assert first.first() and env.seen is False
    steps = [env.step(STILL) for _ in range(30)]
    assert all(s.mid() for s in steps[:-1]) and steps[-1].last() and steps[-1].discount == 1.0
    assert steps[-1].reward == 0.0 and int(steps[-1].observation["steps"]) == 30
    after = env.step(STILL)
    assert after.first() and env.steps == 0 and env.spec == specs[0]  # reset() without a spec: the list's first


def test_success_terminates_with_reward_one_and_shaped_rewards_add_up(data_root, specs):
    env = ObjNavEnvironment(data_root, 1, episodes=specs, images=False, shaped=True)
    agent = ScriptedAgent(build_method("freqprior", 1, data_root, [data_root]))
    rewards = []
    original = env.step

    def recording(action):
        timestep = original(action)
        rewards.append(timestep.reward)
        return timestep

    env.step = recording
    spec = specs[0]
    env.reset(spec)
    start_distance = env.task.distance
    result = agent.run(env, spec)
    last = agent.last
    assert result.found_depth is not None and last.last() and last.discount == 0.0
    # Telescoping: the shaped terms sum to the geodesic progress; success adds 1.
    assert sum(rewards) == pytest.approx(start_distance - env.task.distance + 1.0)
    env.close()


def test_the_scripted_agent_through_the_environment_equals_the_runner_row_for_row(data_root, specs):
    method = build_method("freqprior", 1, data_root, [data_root])
    env = ObjNavEnvironment(data_root, 1, episodes=specs, images=False)
    agent = ScriptedAgent(method, seed=0)
    runners = {}
    for spec in specs:
        through_env = agent.run(env, spec).to_row()
        assert env.steps == through_env["steps"] and env.seen == (through_env["found_depth"] is not None)
        assert agent.last.last() == (env.seen or env.steps >= env.budget)
        if spec.home_seed not in runners:
            runners[spec.home_seed] = EpisodeRunner(load_home(home_path(data_root, 1, "val", spec.home_seed)))
        direct = runners[spec.home_seed].run(spec, method, np.random.default_rng([0, spec.habit, spec.index])).to_row()
        for key in ("found_depth", "steps", "path_length", "shortest_path", "failure", "goals"):
            assert through_env[key] == direct[key], key
    for runner in runners.values():
        runner.close()
    env.close()


def test_a_logged_agent_episode_reads_like_an_objnav_log(data_root, specs, tmp_path):
    from eval.logs.env_log import LoggedEnvironment
    from eval.logs.episode_plot import plot_episode
    from eval.logs.reader import read_summary
    from eval.logs.schemas import TOPICS

    env = LoggedEnvironment(ObjNavEnvironment(data_root, 1, episodes=specs, budget=12), tmp_path, image_every=4)
    timestep = env.reset()
    while not timestep.last():
        timestep = env.step({"base": [0.4, 0.3], "head": [0.0, -0.45], "torso": [0.35]})
    env.close()
    [log] = env.logs
    summary = read_summary(log)
    logged = {"/tf", "/camera/image", "/scene", "/paths", "/events", "/episode/metadata", "/episode/outcome"}
    assert logged <= set(summary.topics) <= set(TOPICS)  # a learned agent has no predictions to log
    assert summary.topics["/tf"][1] == 13 and summary.topics["/camera/image"][1] == 4
    assert summary.outcome["steps"] == 12 and summary.outcome["failure"] == "step_budget"
    assert summary.outcome["path_length"] > 0.1 and summary.metadata["home_seed"] == specs[0].home_seed
    plot_episode(log, tmp_path / "plot.png")
    assert (tmp_path / "plot.png").stat().st_size > 1000


def test_a_methods_ranked_goals_are_in_the_observation(data_root, specs):
    method = build_method("freqprior", 1, data_root, [data_root])
    env = ObjNavEnvironment(
        data_root,
        1,
        episodes=specs,
        images=False,
        goals=lambda query, start: method.goals(query, start, np.random.default_rng(0)).goals,
    )
    timestep = env.reset(specs[0])
    expected = method.goals(env.query, np.array(specs[0].start[:2]), np.random.default_rng(0)).goals
    observation = timestep.observation
    count = int(observation["goal_count"])
    assert count == min(len(expected), 10) > 0
    assert np.allclose(observation["goals"][:count, :3], [g.point for g in expected[:count]])
    assert np.allclose(observation["goals"][count:], 0.0)
    for name, spec in env.observation_spec().items():
        spec.validate(observation[name])
    env.close()


def test_an_episode_given_by_home_target_and_hours(env, specs):
    spec = env.make_spec(specs[0].home_seed, 2, 30, 90)
    assert spec == env.make_spec(specs[0].home_seed, 2, 30, 90)  # the start pose is a function of the arguments
    timestep = env.reset(spec)
    assert timestep.first() and int(timestep.observation["tau"]) == 30 and int(timestep.observation["tau_f"]) == 90
    assert env.grid.is_free(spec.start[:2]) and env.query.target == 2
