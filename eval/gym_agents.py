"""Agents through the Gymnasium interface: a random agent, the scripted agent (FreqPrior's goals) and
your own, on the protocol's first episodes, with the ObjNav table of each.

    python -m eval.gym_agents --habit 1 --episodes 25
    python -m eval.gym_agents --habit 1 --agent my_package.agents:make_agent   # your agent beside them

An agent (habitat's `Agent`): `reset()` at the start of each episode (optional) and `act(observation) ->
action`; `--agent package.module:factory` names a callable `factory(env, seed)` that returns one.

The random agent draws every action from the action space (seeded by --seed); it is the floor a
learned policy has to beat. The scripted agent is `eval/objnav.py`'s, acting only through the
environment's steps, so its row equals `python eval/objnav.py --method freqprior --episodes N`.
"""

from __future__ import annotations

import importlib
import sys

from sim.dataset import HABIT_IDS

import gymnasium
import numpy as np
from tqdm import tqdm

import eval.env.gym_env  # noqa: F401  (registers FlowMapsSuite/ObjNav-v0)
from eval.cli import CommandParser, add_data_option, bounded_int, positive_int
from eval.core import metrics
from eval.core.tables import OBJNAV_COLUMNS, markdown_table, objnav_cells
from eval.env.episodes import episode_specs
from eval.env.scripted_agent import ScriptedAgent
from eval.methods import CHECKPOINT_ROOTS, PRIOR_METHOD, build_method


class RandomAgent:
    """Every action drawn from the action space (seeded): the floor a learned policy has to beat."""

    def __init__(self, env: gymnasium.Env, seed: int):
        self.space = env.action_space
        self.space.seed(seed)

    def act(self, observation):
        return self.space.sample()


def load_agent(reference: str, env: gymnasium.Env, seed: int):
    """The agent `package.module:factory` names, built for `env`; a ValueError in one line naming it."""
    module_name, _, attribute = reference.partition(":")
    if not module_name or not attribute:
        raise ValueError(f"--agent {reference!r}: write it as package.module:factory")
    try:
        factory = getattr(importlib.import_module(module_name), attribute)
        agent = factory(env, seed)
    except Exception as exc:  # the agent's own failure, whatever it is: one line naming it
        raise ValueError(f"--agent {reference!r}: {type(exc).__name__}: {exc}") from None
    if not callable(getattr(agent, "act", None)):
        raise ValueError(f"--agent {reference!r}: {type(agent).__name__} has no act(observation) method")
    return agent


def gym_agent(env: gymnasium.Env, agent, episodes: int, seed: int, name: str) -> list[metrics.EpisodeOutcome]:
    """`agent` acting on the first `episodes` episodes through Gymnasium's reset and step."""
    outcomes = []
    for index in tqdm(range(episodes), desc=name, unit="episode"):
        observation, info = env.reset(seed=seed if index == 0 else None, options={"index": index})
        if callable(getattr(agent, "reset", None)):
            agent.reset()
        poses, terminated, truncated = [observation["base_pose"][:2]], False, False
        while not (terminated or truncated):
            try:
                action = agent.act(observation)
            except Exception as exc:  # the agent's own failure: one line naming it
                raise ValueError(f"agent {name}: act raised {type(exc).__name__}: {exc}") from None
            observation, _, terminated, truncated, info = env.step(action)
            poses.append(observation["base_pose"][:2])
        travelled = float(np.linalg.norm(np.diff(np.array(poses), axis=0), axis=1).sum())
        outcomes.append(
            metrics.EpisodeOutcome(1 if terminated else None, env.unwrapped.env.shortest_path, travelled, info["steps"])
        )
    return outcomes


def scripted_agent(env: gymnasium.Env, method, episodes: int, seed: int) -> list[metrics.EpisodeOutcome]:
    agent, inner = ScriptedAgent(method, seed), env.unwrapped.env
    outcomes = []
    for spec in tqdm(inner.episodes[:episodes], desc="scripted agent", unit="episode"):
        result = agent.run(inner, spec)
        outcomes.append(
            metrics.EpisodeOutcome(result.found_depth, result.shortest_path, result.path_length, result.steps)
        )
    return outcomes


def main(argv=None) -> int:
    parser = CommandParser(description=__doc__.split("\n")[0])
    parser.add_argument("--habit", type=int, default=1, choices=HABIT_IDS, help="the habit (default 1)")
    parser.add_argument(
        "--episodes", type=positive_int("--episodes"), default=25, help="the protocol's first N episodes (default 25)"
    )
    parser.add_argument(
        "--seed", type=bounded_int("--seed", 0), default=0, help="seed of the agents and the episodes (default 0)"
    )
    parser.add_argument(
        "--method",
        default=PRIOR_METHOD,
        help=f"the method whose goals the scripted agent follows (default {PRIOR_METHOD})",
    )
    parser.add_argument("--agent", metavar="MODULE:FACTORY", help="your agent, evaluated beside the two (see above)")
    add_data_option(parser)
    args = parser.parse_or_exit_code(argv)
    if isinstance(args, int):
        return args
    try:
        specs = episode_specs(args.data, args.habit, args.seed, args.episodes)
        method = build_method(args.method, args.habit, args.data, list(CHECKPOINT_ROOTS), protocol="objnav")
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    def make_env(images: bool) -> gymnasium.Env:
        return gymnasium.make(
            "FlowMapsSuite/ObjNav-v0", data=args.data, habit=args.habit, episodes=specs, images=images
        )

    agents = [("random", None, None), (f"scripted ({args.method})", None, None)]  # (name, its env, the agent)
    if args.agent:  # built first, so a broken agent is refused before any episode runs
        env = make_env(True)
        try:
            agents.append((args.agent, env, load_agent(args.agent, env, args.seed)))
        except ValueError as exc:
            env.close()
            print(f"error: {exc}", file=sys.stderr)
            return 2
    rows = []
    for name, env, agent in agents:
        env = env or make_env(images=not name.startswith("scripted"))
        try:
            if name.startswith("scripted"):
                outcomes = scripted_agent(env, method, len(specs), args.seed)
            else:
                agent = RandomAgent(env, args.seed) if name == "random" else agent
                outcomes = gym_agent(env, agent, len(specs), args.seed, name)
        except (ValueError, gymnasium.error.Error) as exc:  # a bad agent or action: one line, no table
            print(f"error: {exc}", file=sys.stderr)
            return 2
        finally:
            env.close()
        rows.append([name, str(len(outcomes)), *objnav_cells(metrics.objnav_summary(outcomes))])
    print(f"### Agents through Gymnasium, habit {args.habit}\n")
    print(markdown_table(["agent", "episodes", *OBJNAV_COLUMNS], rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
