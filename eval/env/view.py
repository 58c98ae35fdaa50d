"""Watch the scripted agent search in dm-control's viewer: `ObjNavEnvironment` on a habit's protocol
episodes, the robot driven through the environment by the scripted agent of a method, one action a step.

    python -m eval.env.view --habit 2 --method flowmaps [--episode N]

The viewer opens paused on the protocol's episode N (default 0): Space runs and pauses it, Backspace
starts the next episode, the mouse moves the free camera. An episode ends as its `eval/objnav.py` row
does: the target seen, or the step budget spent; where the agent gives up first (its search has no goal
left), the robot stands until the budget ends the episode. Needs a display (GLFW); without one the
command says so in one line and exits 2.

`viewer_session` builds what `dm_control.viewer.launch` takes (an environment loader and a policy) and
runs without a window: the tests drive its policy through its environment.
"""

from __future__ import annotations

import contextlib
import os
import queue
import sys
import threading
import warnings

if __name__ == "__main__" and (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
    # dm-control's viewer draws with GLFW, so every renderer of this process must (chosen when mujoco loads);
    # GLFW's own warnings when it cannot start are left to `display_problem`, which says it in one line.
    os.environ["MUJOCO_GL"] = "glfw"
    warnings.filterwarnings("ignore", module="glfw")

from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

from sim.dataset import HABIT_IDS  # noqa: E402

import dm_env  # noqa: E402
import glfw  # noqa: E402

from eval.cli import CommandParser, FlowMapsOptions, add_checkpoint_options, add_data_option, bounded_int  # noqa: E402
from eval.core.records import EpisodeResult  # noqa: E402
from eval.env.episodes import episode_specs  # noqa: E402
from eval.env.objnav_env import ObjNavEnvironment  # noqa: E402
from eval.env.scripted_agent import ScriptedAgent  # noqa: E402
from eval.methods import CHECKPOINT_ROOTS, REFERENCE_METHOD, build_method, method_options  # noqa: E402
from eval.methods.registry import describe_methods  # noqa: E402
from robots.stepping import BaseCommand  # noqa: E402

NO_DISPLAY_REMEDY = "run it on a desktop, or watch a run in Foxglove with eval/objnav.py --live"


def display_problem(environ=os.environ) -> str | None:
    """Why dm-control's viewer cannot open a window here, in one line; None where it can."""
    if not (environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY")):
        return f"the viewer needs a display (DISPLAY is not set); {NO_DISPLAY_REMEDY}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # GLFW's warning repeats what get_error says
        started = glfw.init()
    if not started:
        _, reason = glfw.get_error()
        reason = reason.decode() if isinstance(reason, bytes) else reason or "glfw.init() failed"
        return f"the viewer needs a display GLFW can open ({reason}); {NO_DISPLAY_REMEDY}"
    return None


class _Stop(BaseException):
    """Ends a scripted agent's episode that the viewer left (a restart, a new episode)."""


class ScriptedPolicy:
    """The scripted agent as `policy(timestep) -> action`: its episode runner works in a thread of its own
    and hands over each control tick's command as the action of one step; the caller steps the environment
    and passes the next timestep back. One of the two threads runs at a time, so the runner reads the state
    the last step left, as it does when it steps the environment itself (`ScriptedAgent.run`). The first
    timestep of an episode starts the runner, `reset()` (the viewer's restart) stops it."""

    def __init__(self, agent: ScriptedAgent, env: ObjNavEnvironment):
        self.agent, self.env = agent, env
        self.result: EpisodeResult | None = None  # the episode's row once the agent has finished it
        self._actions: queue.Queue = queue.Queue(maxsize=1)  # runner -> caller: an action, or the end
        self._timesteps: queue.Queue = queue.Queue(maxsize=1)  # caller -> runner: the step's timestep
        self._worker: threading.Thread | None = None

    def __call__(self, timestep: dm_env.TimeStep) -> dict:
        # The runner's renders (visibility, what the camera sees) find this frame already made, here: GL
        # contexts belong to the thread that renders.
        self.env.world.render("segmentation")
        if timestep.first():
            self.reset()
            self.result = None
            self._worker = threading.Thread(target=self._follow, name="scripted-agent", daemon=True)
            self._worker.start()
        elif self._worker is not None:
            self._timesteps.put(timestep)
        else:  # the agent has finished: the robot stands
            return self.env.command_action(BaseCommand(), None)
        kind, value = self._actions.get()
        if kind == "action":
            return value
        self._worker = None
        if kind == "error":
            raise value
        self.result = value
        return self.env.command_action(BaseCommand(), None)

    def finish(self, timestep: dm_env.TimeStep) -> EpisodeResult:
        """Hand the episode's last timestep to the runner and return its row (the viewer stops at the last
        step; a test asks for the row)."""
        if self._worker is not None:
            self(timestep)
        return self.result

    def reset(self) -> None:
        """Stop the runner of the episode under way, if any."""
        if self._worker is not None:
            self._timesteps.put(None)
            self._worker.join()
            self._worker = None
            with contextlib.suppress(queue.Empty):
                self._actions.get_nowait()

    def _follow(self) -> None:
        try:
            self._actions.put(("done", self.agent.follow(self.env, self._tick)))
        except _Stop:
            self._actions.put(("stopped", None))
        except Exception as error:  # the caller raises it: the viewer shows it
            self._actions.put(("error", error))

    def _tick(self, base, head) -> None:
        self._actions.put(("action", self.env.command_action(base, head)))
        if self._timesteps.get() is None:
            raise _Stop


def viewer_session(
    data: Path, habit: int, method, episode: int = 0, seed: int = 0
) -> tuple[Callable[[], ObjNavEnvironment], ScriptedPolicy]:
    """(environment loader, policy) for `dm_control.viewer.launch`: the protocol's episodes of `habit` from the
    `episode`-th on, the scripted agent of `method` acting through them. The loader makes the environment
    once and returns it on every call (the viewer calls it again on a restart, whose reset starts the next
    episode)."""
    specs = episode_specs(data, habit, seed)
    if not 0 <= episode < len(specs):
        raise ValueError(f"--episode must be in 0..{len(specs) - 1} (habit {habit} has {len(specs)} episodes)")
    env = ObjNavEnvironment(data, habit, episodes=specs[episode:] + specs[:episode], images=False)
    policy = ScriptedPolicy(ScriptedAgent(method, seed), env)
    return (lambda: env), policy


def main(argv=None) -> int:
    parser = CommandParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--habit", type=int, default=2, choices=HABIT_IDS, help="the habit (default 2)")
    parser.add_argument(
        "--method",
        default=REFERENCE_METHOD,
        help=f"whose goals the scripted agent follows: one of {describe_methods('objnav')} (default "
        f"{REFERENCE_METHOD}), or your own as package.module:factory",
    )
    parser.add_argument(
        "--episode", type=bounded_int("--episode", 0), default=0, help="the protocol episode to start at (default 0)"
    )
    parser.add_argument("--seed", type=bounded_int("--seed", 0), default=0, help="as eval/objnav.py's (default 0)")
    add_data_option(parser)
    add_checkpoint_options(parser)
    args = parser.parse_or_exit_code(argv)
    if isinstance(args, int):
        return args
    problem = display_problem()
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    warnings.filterwarnings("default", module="glfw")
    from dm_control import viewer  # imported once a display is known: importing it starts GLFW

    try:
        method = build_method(
            args.method,
            args.habit,
            args.data,
            args.checkpoints or list(CHECKPOINT_ROOTS),
            method_options(**FlowMapsOptions.fields_of(args)),
            protocol="objnav",
        )
        loader, policy = viewer_session(args.data, args.habit, method, args.episode, args.seed)
    except (FileNotFoundError, ValueError) as exc:  # a PluginError is a ValueError
        print(f"error: {exc}", file=sys.stderr)
        return 2
    viewer.launch(environment_loader=loader, policy=policy, title=f"ObjNav habit {args.habit}: {args.method}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
