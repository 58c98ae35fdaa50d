"""Agents through the Gymnasium interface: a random agent and the scripted agent (FreqPrior's goals)
on the protocol's first episodes, with the ObjNav table of each.

    python -m eval.gym_agents --habit 1 --episodes 25

The random agent draws every action from the action space (seeded by --seed); it is the floor a
learned policy has to beat. The scripted agent is `eval/objnav.py`'s, acting only through the
environment's steps, so its row equals `python eval/objnav.py --method freqprior --episodes N`.
"""

from __future__ import annotations

import argparse
import sys

from sim.dataset import HABIT_IDS

import gymnasium
import numpy as np
from tqdm import tqdm

import eval.env.gym_env  # noqa: F401  (registers FlowMapsSuite/ObjNav-v0)
from eval.cli import add_data_option
from eval.core import metrics
from eval.core.tables import OBJNAV_COLUMNS, markdown_table, objnav_cells
from eval.env.episodes import episode_specs
from eval.env.scripted_agent import ScriptedAgent
from eval.methods import CHECKPOINT_ROOTS, build_method


def random_agent(env: gymnasium.Env, episodes: int, seed: int) -> list[metrics.EpisodeOutcome]:
    env.action_space.seed(seed)
    outcomes = []
    for index in tqdm(range(episodes), desc="random agent", unit="episode"):
        observation, info = env.reset(seed=seed if index == 0 else None, options={"index": index})
        poses, terminated, truncated = [observation["base_pose"][:2]], False, False
        while not (terminated or truncated):
            observation, _, terminated, truncated, info = env.step(env.action_space.sample())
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
    parser = argparse.ArgumentParser(prog="python -m eval.gym_agents", description=__doc__.split("\n")[0])
    parser.add_argument("--habit", type=int, default=1, choices=HABIT_IDS)
    parser.add_argument("--episodes", type=int, default=25, help="the protocol's first N episodes (default 25)")
    parser.add_argument("--seed", type=int, default=0)
    add_data_option(parser)
    args = parser.parse_args(argv)
    try:
        specs = episode_specs(args.data, args.habit, args.seed, args.episodes)
        method = build_method("freqprior", args.habit, args.data, list(CHECKPOINT_ROOTS))
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    rows = []
    for name, images in (("random", True), ("scripted (freqprior)", False)):
        env = gymnasium.make("FlowMapsSuite/ObjNav-v0", data=args.data, habit=args.habit, episodes=specs, images=images)
        outcomes = (
            random_agent(env, len(specs), args.seed)
            if name == "random"
            else scripted_agent(env, method, len(specs), args.seed)
        )
        env.close()
        rows.append([name, str(len(outcomes)), *objnav_cells(metrics.objnav_summary(outcomes))])
    print(f"### Agents through Gymnasium, habit {args.habit}\n")
    print(markdown_table(["agent", "episodes", *OBJNAV_COLUMNS], rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
