"""The environments keep to their APIs: Gymnasium's step after the end (or before a reset) raises
ResetNeeded, close() is final in both, flat ndarray and list actions act as the dict, and an episode
index outside the list is refused with the valid range."""

import gymnasium
import numpy as np
import pytest
from gymnasium.error import ClosedEnvironmentError, ResetNeeded

import eval.env.gym_env  # noqa: F401  (registers the environment)
from eval.env.episodes import episode_specs
from eval.env.objnav_env import EnvironmentClosedError, ObjNavEnvironment

STILL = {"base": [0.0, 0.0], "head": [0.0, -0.45], "torso": [0.35]}
FLAT = [0.0, 0.0, 0.0, -0.45, 0.35]


@pytest.fixture(scope="module")
def specs(data_root):
    return episode_specs(data_root, 1, seed=0, episodes=3)


@pytest.fixture
def gym_env(data_root, specs):
    env = gymnasium.make(eval.env.gym_env.ENV_ID, data=data_root, habit=1, episodes=specs, budget=3, images=False)
    yield env.unwrapped
    env.close()


@pytest.fixture
def dm_env_(data_root, specs):
    env = ObjNavEnvironment(data_root, 1, episodes=specs, budget=3, images=False)
    yield env
    env.close()


def test_gym_step_after_truncation_raises_reset_needed_and_reset_continues(gym_env):
    gym_env.reset(options={"index": 0})
    ends = [gym_env.step(STILL)[3] for _ in range(3)]
    assert ends == [False, False, True]
    with pytest.raises(ResetNeeded, match=r"Cannot call env\.step\(\) after the episode was truncated.*env\.reset\(\)"):
        gym_env.step(STILL)
    _, info = gym_env.reset(options={"index": 1})
    assert info["steps"] == 0
    _, reward, terminated, truncated, info = gym_env.step(STILL)
    assert info["steps"] == 1 and isinstance(reward, float)


def test_gym_step_before_reset_raises_reset_needed(gym_env):
    with pytest.raises(ResetNeeded, match=r"Cannot call env\.step\(\) before calling env\.reset\(\)"):
        gym_env.step(STILL)


@pytest.mark.parametrize("action", [np.array(FLAT), FLAT, tuple(FLAT), {k: np.array(v) for k, v in STILL.items()}])
def test_gym_and_dm_env_take_flat_arrays_and_lists_as_the_dict(gym_env, dm_env_, specs, action):
    gym_env.reset(options={"index": 0})
    by_dict = gym_env.env.step(STILL).observation
    gym_env.reset(options={"index": 0})
    observation, *_ = gym_env.step(action)
    for name in ("base_pose", "posture"):
        np.testing.assert_array_equal(observation[name], by_dict[name])
    dm_env_.reset(specs[0])
    np.testing.assert_array_equal(dm_env_.step(action).observation["posture"], by_dict["posture"])


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.zeros(4), r"shape \(5,\)"),
        ([0.0, 0.0, "x", 0.0, 0.0], "array of 5 numbers"),
        (np.zeros((5, 1)), r"shape \(5,\)"),
    ],
)
def test_a_flat_action_of_the_wrong_size_is_refused(dm_env_, specs, action, message):
    dm_env_.reset(specs[0])
    with pytest.raises(ValueError, match=message):
        dm_env_.step(action)
    assert dm_env_.steps == 0


@pytest.mark.parametrize("index", [10**12, -1, 3, 1.5, True, "0"])
def test_an_episode_index_outside_the_list_is_refused(gym_env, index):
    with pytest.raises(ValueError, match=r"options\['index'\] must be an episode index in 0\.\.2 \(3 episodes\)"):
        gym_env.reset(options={"index": index})


def test_the_last_index_and_numpy_integers_are_fine(gym_env, specs):
    assert gym_env.reset(options={"index": np.int64(2)})[1]["spec"] == specs[2]


def test_close_is_final_in_both(gym_env, dm_env_, specs):
    gym_env.reset(options={"index": 0})
    gym_env.close()
    gym_env.close()  # twice is fine
    for call in (lambda: gym_env.step(STILL), lambda: gym_env.reset(), gym_env.render):
        with pytest.raises(ClosedEnvironmentError, match="closed environment"):
            call()
    dm_env_.reset(specs[0])
    dm_env_.close()
    for call in (lambda: dm_env_.step(STILL), dm_env_.reset, lambda: dm_env_.reset(specs[1])):
        with pytest.raises(EnvironmentClosedError, match=r"close\(\) is final"):
            call()
