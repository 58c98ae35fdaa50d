"""A user's Gymnasium agent, named package.module:factory, evaluated beside the random and scripted agents."""

from __future__ import annotations

import textwrap

import pytest

from eval import gym_agents

AGENTS = """
import numpy as np


class StandStill:
    def __init__(self, env, seed):
        self.resets = 0

    def reset(self):
        self.resets += 1

    def act(self, observation):
        return np.zeros(5)


def still(env, seed):
    return StandStill(env, seed)


def no_act(env, seed):
    return object()


def fails(env, seed):
    raise RuntimeError("no weights found")


class Raising(StandStill):
    def act(self, observation):
        raise KeyError("camera")


def raising(env, seed):
    return Raising(env, seed)
"""


@pytest.fixture
def agents_module(tmp_path, monkeypatch):
    (tmp_path / "my_agents.py").write_text(textwrap.dedent(AGENTS))
    monkeypatch.syspath_prepend(str(tmp_path))
    return "my_agents"


def test_a_users_agent_gets_its_row_in_the_table(data_root, agents_module, capsys):
    args = ["--habit", "1", "--episodes", "2", "--data", str(data_root), "--agent", f"{agents_module}:still"]
    assert gym_agents.main(args) == 0
    table = capsys.readouterr().out
    row = next(line for line in table.splitlines() if line.startswith(f"| {agents_module}:still |"))
    assert row.split("|")[2].strip() == "2"  # its episodes
    assert "| random |" in table and "| scripted (freqprior) |" in table


@pytest.mark.parametrize(
    "factory, message",
    [
        ("missing_module:agent", "ModuleNotFoundError"),
        ("my_agents", "write it as package.module:factory"),
        ("my_agents:nothing", "AttributeError"),
        ("my_agents:no_act", "has no act(observation) method"),
        ("my_agents:fails", "RuntimeError: no weights found"),
        ("my_agents:raising", "act raised KeyError"),
    ],
)
def test_a_broken_agent_is_one_line_and_exit_2(data_root, agents_module, capsys, factory, message):
    args = ["--habit", "1", "--episodes", "1", "--data", str(data_root), "--agent", factory]
    assert gym_agents.main(args) == 2
    captured = capsys.readouterr()
    errors = [line for line in captured.err.splitlines() if "error" in line]  # beside the progress bars
    assert len(errors) == 1 and errors[0].startswith("error: ") and message in errors[0]
    assert captured.err.rstrip().endswith(errors[0]) and "###" not in captured.out  # the last word, no table
