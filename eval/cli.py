"""Options shared by the evaluation commands, so the same thing has the same flag everywhere."""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from sim.dataset import EVALUATION_SPLITS, HABIT_IDS, DataError, load_seeds

from flowmaps.configs import ABLATIONS, CONFIGS
from flowmaps.flow import DEFAULT_NFE, DEFAULT_SOLVER, SOLVERS, solver_steps


def add_data_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--data",
        type=Path,
        default=Path("data"),
        help="data set root (python -m sim.dataset; default data/, where the run's homes are generated when missing)",
    )


def add_homes_options(parser: argparse.ArgumentParser) -> None:
    """Which homes an evaluation runs on: --split (minival, the default, or test), --seeds FILE (the homes a
    seed file lists instead, each a home of the split) and --homes N (the first N of them)."""
    parser.add_argument(
        "--split",
        choices=EVALUATION_SPLITS,
        default="minival",
        help="minival: the 25 validation homes (default), which options may be chosen on; test: the 100 homes "
        "of sim/splits/test.json, for the reported tables only, never for choosing (docs/protocols.md#splits)",
    )
    parser.add_argument(
        "--seeds",
        type=seed_file,
        metavar="FILE",
        help="the homes FILE lists instead of the split's own: a JSON list of home seeds or an object with one under "
        '"seeds" (as benchmarks/val100.json), validation homes with --split minival, test homes with --split test',
    )
    parser.add_argument(
        "--homes", type=positive_int("--homes"), metavar="N", help="only the first N homes of the split (a quick look)"
    )


def seed_file(value: str) -> tuple[int, ...]:
    """An argparse type: the home seeds of a seed file (`sim.dataset.load_seeds`), refused in one line."""
    try:
        return tuple(load_seeds(Path(value)))
    except DataError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_checkpoint_options(parser: CommandParser, flowmaps: bool = True) -> None:
    """--checkpoints (the roots), and with `flowmaps` FlowMaps' options (`FlowMapsOptions`): --flowmaps-config,
    --flowmaps-solver and --flowmaps-nfe, the two checked together once parsed."""
    parser.add_argument(
        "--checkpoints",
        type=Path,
        action="append",
        help="where trained checkpoints are read, <root>/habit<h>/<model> (repeatable; "
        "default: runs/, where training writes, then the shipped checkpoints/)",
    )
    if not flowmaps:
        return
    parser.add_argument(
        "--flowmaps-config",
        default="cpu",
        type=flowmaps_config_name,
        help=f"which trained FlowMaps configuration (<checkpoints>/habit<h>/<config>; default cpu): "
        f"{', '.join(sorted(CONFIGS))}, optionally with ablations (ablation+no_query_class)",
    )
    parser.add_argument(
        "--flowmaps-solver",
        default=DEFAULT_SOLVER,
        choices=SOLVERS,
        help="the ODE solver FlowMaps integrates its samples with, from noise at t = 0 to t = 1: euler, "
        f"midpoint, heun (both second order) or rk4 (fourth order); default {DEFAULT_SOLVER}; quality per solver in "
        "docs/cpu_recipe.md",
    )
    parser.add_argument(
        "--flowmaps-nfe",
        default=DEFAULT_NFE,
        type=positive_int("--flowmaps-nfe"),
        help=f"the velocity evaluations of a FlowMaps sample (default {DEFAULT_NFE}): a multiple of 2 for midpoint "
        "and heun, of 4 for rk4",
    )
    parser.checks.append(flowmaps_sampling_error)


@dataclass
class FlowMapsOptions:
    """FlowMaps' options in a run's configuration, as `add_checkpoint_options` parses them: the trained
    configuration and the ODE solver its samples are integrated by, with its velocity evaluations
    (`flowmaps.flow.ode_solve`). A command's configuration inherits the fields; `fields_of` reads them."""

    flowmaps_config: str = "cpu"
    flowmaps_solver: str = DEFAULT_SOLVER
    flowmaps_nfe: int = DEFAULT_NFE

    @staticmethod
    def fields_of(source, used: bool = True) -> dict:
        """The FlowMaps fields of `source` (a configuration or the parsed options) by name, as a configuration,
        a run's record and `eval.methods.method_options` take them; each None where `used` is false (a run
        whose method takes no FlowMaps options)."""
        return {f.name: getattr(source, f.name) if used else None for f in dataclasses.fields(FlowMapsOptions)}


def flowmaps_sampling_error(args: argparse.Namespace) -> str | None:
    """Why --flowmaps-nfe does not suit --flowmaps-solver, in one line; None when it does."""
    try:
        solver_steps(args.flowmaps_solver, args.flowmaps_nfe)
    except ValueError as exc:
        return f"--flowmaps-solver {args.flowmaps_solver} with --flowmaps-nfe {args.flowmaps_nfe}: {exc}"
    return None


def flowmaps_config_name(value: str) -> str:
    """A configuration's name, with the ablations its training turned on: cpu, ablation+no_scene_class."""
    base, *ablations = value.split("+")
    if base not in CONFIGS or not set(ablations) <= set(ABLATIONS):
        raise argparse.ArgumentTypeError(
            f"{value!r} is not {' or '.join(sorted(CONFIGS))}, optionally followed by "
            f"+<ablation> ({', '.join(ABLATIONS)})"
        )
    return value


def command_name() -> str:
    """How the running command was called, for its usage line: `python -m eval.objnav`, `python
    eval/objnav.py` or a console script's name (`flowmaps-objnav`)."""
    argv = getattr(sys, "orig_argv", sys.argv)
    if len(argv) > 2 and argv[1] == "-m":
        return f"python -m {argv[2]}"
    script = Path(sys.argv[0])
    return f"python {sys.argv[0]}" if script.suffix == ".py" else script.name


class CommandParser(argparse.ArgumentParser):
    """The commands' parser: its usage line names the command as it was called (`command_name`), and a bad
    option is one line, `error: ... (see --help)`, exit 2. `checks`: functions of the parsed options that say
    in one line what is wrong with them together (None when nothing is), refused the same way."""

    def __init__(self, **kwargs):
        super().__init__(**{"prog": command_name(), **kwargs})
        self.checks: list[Callable[[argparse.Namespace], str | None]] = []

    def parse_known_args(self, args=None, namespace=None):
        namespace, extras = super().parse_known_args(args, namespace)
        for check in self.checks:
            if problem := check(namespace):
                self.error(problem)
        return namespace, extras

    def error(self, message: str):
        self.exit(2, f"error: {message} (see {self.prog} --help)\n")

    def parse_or_exit_code(self, argv=None) -> argparse.Namespace | int:
        """The options, or the exit code where parsing ended (--help: 0, a bad option: 2)."""
        try:
            return self.parse_args(argv)
        except SystemExit as stop:
            return stop.code if isinstance(stop.code, int) else 2


def bounded_int(option: str, low: int = 1):
    """An argparse type: an integer >= `low` (a positive one by default), refused with a message that names
    `option`."""
    kind = "a positive integer" if low == 1 else "a non-negative integer" if low == 0 else f"an integer >= {low}"

    def parse(value: str) -> int:
        try:
            number = int(value)
        except ValueError:
            number = None
        if number is None or number < low:
            raise argparse.ArgumentTypeError(f"{option} must be {kind}, got {value!r}")
        return number

    parse.__name__ = kind.removeprefix("a ").removeprefix("an ")
    return parse


def positive_int(option: str):
    return bounded_int(option, 1)


def port_number(option: str):
    """An argparse type: a TCP port, 0 (any free port) to 65535, refused with a message that names `option`."""
    check = bounded_int(option, 0)

    def parse(value: str) -> int:
        number = check(value)
        if number > 65535:
            raise argparse.ArgumentTypeError(f"{option} must be a port number, 0 to 65535, got {value!r}")
        return number

    parse.__name__ = "port number"
    return parse


DEFAULT_WORKERS = min(2, os.cpu_count() or 1)


def add_workers_option(parser: argparse.ArgumentParser) -> None:
    """--workers (a positive integer; more than the homes or the cores start no more processes), and where
    they run: --backend local|ray, --ray-address."""
    parser.add_argument(
        "--workers",
        type=positive_int("--workers"),
        default=DEFAULT_WORKERS,
        help="worker processes (default: 2, or 1 on a single core; at most one a home or core); "
        "results do not depend on it",
    )
    parser.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="local: worker processes on this machine (default); ray: one Ray task per home, on a "
        "local Ray cluster of --workers CPUs or the one at --ray-address",
    )
    parser.add_argument(
        "--ray-address",
        default=None,
        help="with --backend ray: the cluster to join (default $RAY_ADDRESS, else a local one)",
    )


def add_train_options(parser: argparse.ArgumentParser, model: str, steps: int, batch: int, batch_help: str) -> None:
    """The options of the learned baselines' training commands (HOMER, SGM)."""
    parser.add_argument("--habit", type=int, required=True, choices=HABIT_IDS)
    parser.add_argument(
        "--data", type=Path, default=Path("data"), help="data set root with the habit's train split (default data/)"
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("runs"),
        help=f"checkpoint root (default runs/, where evaluation looks first); writes <out>/habit<h>/{model}/",
    )
    parser.add_argument("--steps", type=int, default=steps, help=f"optimiser steps (default {steps})")
    parser.add_argument("--batch", type=int, default=batch, help=f"{batch_help} per step (default {batch})")
    parser.add_argument("--seed", type=int, default=0, help="seed of the initialisation and the batches (default 0)")


def output_is_input(args: argparse.Namespace) -> str | None:
    """Why --out cannot be written, in one line, when it is one of the run's inputs (the --data root, a
    --checkpoints root) or lies inside one's habit<h> folders, where their files are; None otherwise."""
    if args.out is None:
        return None
    out = Path(args.out).resolve()
    lineage = [out, *out.parents]
    for option, root in [("--data", args.data), *(("--checkpoints", r) for r in args.checkpoints or ())]:
        folder = Path(root).resolve()
        if out == folder or any(p.parent == folder and p.name.startswith("habit") for p in lineage):
            return f"--out {args.out} would write into the run's input ({option} {root}); choose another folder"
    return None


def output_error(out: Path, exc: OSError) -> str:
    """The one line for an output folder that cannot be written (read-only, not a folder, disk full)."""
    return f"error: cannot write the results under {out}: {exc.strerror or exc}" + (
        f" ({exc.filename})" if exc.filename else ""
    )


def add_llm_options(parser: argparse.ArgumentParser) -> None:
    """The options every LLM method shares (llm_prior, naive_llm, osg_llm, ceg_llm, tap_lgx)."""
    from eval.llm.client import DEFAULT_MODEL, DEFAULT_TIMEOUT_S, DEFAULT_URL, RETRIES

    parser.add_argument(
        "--llm-url",
        default=DEFAULT_URL,
        help=f"the LLM server, Ollama or OpenAI-compatible (default {DEFAULT_URL}, Ollama's)",
    )
    parser.add_argument(
        "--llm-model", default=DEFAULT_MODEL, help=f"the model the server runs (default {DEFAULT_MODEL})"
    )
    parser.add_argument(
        "--llm-concurrency",
        type=_at_least_one,
        default=4,
        help="LLM requests in flight, >= 1 (default 4); batches the distributional ranking requests",
    )
    parser.add_argument(
        "--llm-timeout",
        type=_positive_seconds,
        default=DEFAULT_TIMEOUT_S,
        help=f"seconds an LLM request may take, > 0, each of its {1 + RETRIES} tries (default {DEFAULT_TIMEOUT_S:g})",
    )
    parser.add_argument(
        "--llm-cache",
        type=Path,
        default=Path("outputs") / "llm_cache.jsonl",
        help="every request and reply, by server URL and model, for replay without a server and resuming "
        "(default outputs/llm_cache.jsonl)",
    )


def _at_least_one(value: str) -> int:
    """argparse prefixes the option's name: `argument --llm-concurrency: must be >= 1, got 0`."""
    try:
        number = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {value!r}") from None
    if number < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {number}")
    return number


def _positive_seconds(value: str) -> float:
    try:
        seconds = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds > 0, got {value!r}") from None
    if not 0 < seconds < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a number of seconds > 0, got {value}")
    return seconds


def llm_settings(args: argparse.Namespace):
    from eval.llm.client import DEFAULT_TIMEOUT_S, LLMSettings

    return LLMSettings(
        url=args.llm_url,
        model=args.llm_model,
        concurrency=max(1, args.llm_concurrency),
        cache=str(args.llm_cache),
        seed=getattr(args, "seed", 0),
        timeout_s=getattr(args, "llm_timeout", DEFAULT_TIMEOUT_S),
    )
