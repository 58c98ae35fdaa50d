"""The viewer's wiring without a window: its loader's environment driven by its policy (the scripted
agent, one action a step) ends each episode as the scripted agent's own row says, a restart moves on to
the next episode, and without a display the command says so in one line and exits 2."""

import pytest

from eval.env.objnav_env import ObjNavEnvironment
from eval.env.scripted_agent import ScriptedAgent
from eval.env.view import display_problem, main, viewer_session
from eval.methods import build_method


@pytest.fixture(scope="module")
def method(data_root):
    return build_method("freqprior", 1, data_root, [data_root])


@pytest.fixture(scope="module")
def rows(data_root, method):
    """The scripted agent's rows of the first three episodes, stepping the environment itself."""
    env = ObjNavEnvironment(data_root, 1, images=False)
    agent = ScriptedAgent(method)
    result = [agent.run(env, spec).to_row() for spec in env.episodes[:3]]
    env.close()
    return result


def drive(env, policy, timestep):
    """Step `env` with `policy` as dm-control's viewer does, to the episode's last step; the row and the end."""
    steps_when_done = None
    while not timestep.last():
        timestep = env.step(policy(timestep))
        if policy.result is not None and steps_when_done is None:
            steps_when_done = env.steps - 1  # the agent gave up on the step before: the robot stands since
    row = policy.finish(timestep)
    return row.to_row(), timestep, steps_when_done


def test_the_policy_drives_an_episode_to_the_scripted_agents_row(data_root, method, rows):
    loader, policy = viewer_session(data_root, 1, method, episode=1)
    env = loader()
    assert loader() is env  # a restart reloads the same environment: its reset starts the next episode
    row, last, gave_up_at = drive(env, policy, env.reset())
    expected = rows[1]
    assert row == {**expected, "wall_time_s": row["wall_time_s"]}
    if expected["found_depth"] is not None:
        assert last.discount == 0.0 and env.steps == expected["steps"] and gave_up_at is None
    elif expected["failure"] == "step_budget":
        assert last.discount == 1.0 and env.steps == expected["steps"] == env.budget
    else:  # the search ran out of goals: the robot stood until the budget
        assert gave_up_at == expected["steps"] and last.discount == 1.0 and env.steps == env.budget
    env.close()


def test_a_restart_mid_episode_stops_the_agent_and_the_next_episode_runs_whole(data_root, method, rows):
    loader, policy = viewer_session(data_root, 1, method, episode=0)
    env = loader()
    timestep = env.reset()
    for _ in range(5):
        timestep = env.step(policy(timestep))
    policy.reset()  # the viewer's Backspace: the loader again, then a reset
    row, _, _ = drive(env, policy, loader().reset())
    assert env.spec == env.episodes[1] and row == {**rows[1], "wall_time_s": row["wall_time_s"]}
    env.close()


def test_an_episode_outside_the_list_is_refused(data_root, method):
    with pytest.raises(ValueError, match=r"--episode must be in 0\.\.\d+"):
        viewer_session(data_root, 1, method, episode=10**6)


def test_without_a_display_the_command_says_what_it_needs_in_one_line(data_root, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert "DISPLAY is not set" in display_problem()
    assert main(["--habit", "1", "--data", str(data_root)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.startswith("error: the viewer needs a display") and err.count("\n") == 1
