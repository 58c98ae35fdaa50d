"""Object navigation: the FlowMaps protocol in MuJoCo, one method at a time.

    python eval/objnav.py --habit 2 --method flowmaps      # or: python -m eval.objnav, flowmaps-objnav

Defaults reproduce the paper's protocol (eval.core.protocol): the 25 minival homes x 5 target objects x 5
(tau, tau_f) pairs (625 episodes; --split test: the 100 test homes, 2500 episodes), K = 10 ranked goals,
a 1000-step budget (one step = one 0.2 s control tick), success when the target is seen within 1.25 m
(at least 10 of its pixels in the head camera's 160x120 segmentation render; eval.env.world). The world
is set to tau_f; the method sees the scene at tau (and the history up to tau where its definition allows).
Writes into --out (default outputs/objnav/habit<h>_<method>[_test]_<date-time>/): episodes.jsonl,
summary.json (each mean with its 95 % interval by the bootstrap over homes, eval.core.bootstrap), table.md,
failures.png, mcap/episode_<i>.mcap (one per episode) and, with --video, videos/episode_<i>.mp4. With
--live [PORT] Foxglove shows the episodes as they run (eval/logs/live.py).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from sim.dataset import HABIT_IDS, home_path, load_home, missing_homes
from sim.parallel import preload

import numpy as np

from eval.cli import (
    DEFAULT_WORKERS,
    CommandParser,
    FlowMapsOptions,
    add_checkpoint_options,
    add_data_option,
    add_homes_options,
    add_llm_options,
    add_workers_option,
    bounded_int,
    llm_settings,
    output_error,
    output_is_input,
    port_number,
    positive_int,
)
from eval.core import bootstrap, metrics, run_config
from eval.core.protocol import protocol_values
from eval.core.provenance import describe, provenance, shipped_inputs
from eval.core.run_folder import RunError, claim, homes_label, run_episodes
from eval.core.tables import objnav_table
from eval.env.belief_search import PLANNERS, POINT_MISS, SPREAD, EvidenceRule
from eval.env.episodes import episode_specs
from eval.env.search import belief_refusal, search_for
from eval.llm.client import LLMError, LLMSettings
from eval.llm.prompts import repair_warning, row_repairs
from eval.logs.failure_figure import failure_figure
from eval.logs.live import DEFAULT_PORT, LiveError, LiveStream
from eval.methods import CHECKPOINT_ROOTS, REFERENCE_METHOD, build_method, method_options
from eval.methods.registry import PluginError, describe_methods, entry

DEFAULT_IMAGE_EVERY, VIDEO_IMAGE_EVERY = 25, 5  # head-camera frames logged every N control ticks
VIDEO_CAMERA_WIDTH = 480  # px of the logged camera images with --video (visibility renders at 160 x 120)
# What the local workers import for their episodes (about 3 s: torch, which every worker sets up, and
# scikit-learn, which clusters sampled goals), made once in the fork server while this process loads
# the method and the episodes (sim.parallel.preload); FlowMaps' code is added for FlowMaps runs, and
# the compiled placement loop when the workers first generate missing homes.
WORKER_MODULES = ("eval.env.runner", "eval.logs.writer", "torch", "sklearn.cluster")


@dataclass
class ObjNavConfig(FlowMapsOptions):
    """One ObjNav run, as `python eval/objnav.py` runs it: written to run.json (`to_json`) and loadable from
    it (`from_json`). `method`: a registered name, an installed plug-in's name, `package.module:factory`,
    or (from Python) a method object itself."""

    habit: int = 2
    method: object = REFERENCE_METHOD
    episodes: int | None = None  # the protocol's first N episodes; None: all 625
    split: str = "minival"  # or "test" (sim.dataset.EVALUATION_SPLITS)
    seeds: tuple[int, ...] | None = None  # homes of the split to run on instead of its own list
    homes: int | None = None  # the first N homes; None: all
    seed: int = 0
    search: str = "paper"  # or "belief"
    planner: str = "lookahead"
    point_miss: float = POINT_MISS
    spread: float = SPREAD
    llm: LLMSettings | None = None
    data: Path = Path("data")
    checkpoints: tuple[Path, ...] = CHECKPOINT_ROOTS
    out: Path | None = None
    mcap: bool = True
    video: bool = False
    image_every: int | None = None  # default 25, with video 5
    workers: int = 2
    backend: str = "local"
    ray_address: str | None = None
    resume: bool = False
    overwrite: bool = False
    live: int | None = None  # the port the episodes are streamed on to Foxglove (one worker); None: not streamed

    @property
    def method_name(self) -> str:
        return self.method if isinstance(self.method, str) else self.method.name

    @property
    def rule(self) -> EvidenceRule:
        return EvidenceRule(point_miss=self.point_miss, spread=self.spread)

    @property
    def frames_every(self) -> int:
        return self.image_every or (VIDEO_IMAGE_EVERY if self.video else DEFAULT_IMAGE_EVERY)

    def options(self) -> dict:
        """The method's namespaced options (`eval.methods.method_options`)."""
        return method_options(llm_settings=self.llm, **FlowMapsOptions.fields_of(self))

    def to_json(self) -> dict:
        return {**run_config.to_json(self), "method": self.method_name}

    @classmethod
    def from_json(cls, values: dict) -> ObjNavConfig:
        return run_config.from_json(cls, values)


@dataclass
class ObjNavResult:
    """What a run returns: every episode's row (by index), the summary and the table it wrote into `out`."""

    rows: list[dict]
    summary: dict
    table: str
    out: Path


class _Worker:
    """A worker's state: the run's method and search, and the world of the home it is in. `ship`: write
    the episode files (MCAP, video) into a local scratch folder and return them as bytes with the row,
    for a driver that alone writes the output folder (Ray). `live`: the stream the logs also go to."""

    def __init__(self, config: ObjNavConfig, data: Path, checkpoints, run_provenance: dict, ship=False, live=None):
        import tempfile

        self.config, self.data, self.provenance, self.ship, self.live = config, data, run_provenance, ship, live
        self.hashes = [record["sha256"] for record in run_provenance.get("checkpoints", [])]  # in every row
        self.method = config.method
        if isinstance(self.method, str):
            self.method = build_method(self.method, config.habit, data, checkpoints, config.options(), "objnav")
        self.search = search_for(self.method, config.search, planner=config.planner, rule=config.rule)
        self.destination = config.out
        self.out = Path(tempfile.mkdtemp(prefix="objnav_")) if ship else config.out
        self.home, self.runner = None, None

    def run(self, spec) -> dict:
        """One episode's row; the worker keeps its home's world and grid until the home changes."""
        from eval.env.runner import EpisodeRunner

        if self.home != spec.home_seed:
            if self.runner is not None:
                self.runner.close()
            self.runner = EpisodeRunner(
                load_home(home_path(self.data, spec.habit, spec.split, spec.home_seed)),
                view_width=VIDEO_CAMERA_WIDTH if self.config.video else None,
            )
            self.home = spec.home_seed
        row = {**self._episode(spec).to_row(), "checkpoints": self.hashes}
        if self.ship:  # the files travel with the row; the driver writes them where the row says
            files = {}
            for kind, suffix in (("mcap", "mcap"), ("videos", "mp4")):
                path = Path(self.out) / kind / f"episode_{spec.index:04d}.{suffix}"
                if path.is_file():
                    files[f"{kind}/{path.name}"] = path.read_bytes()
                    path.unlink()
            row["_files"] = files
        return row

    def _episode(self, spec):
        rng = np.random.default_rng([self.config.seed, spec.habit, spec.index])
        if not self.config.mcap:
            return self.runner.run(spec, self.method, rng, search=self.search)
        from eval.logs.writer import EpisodeLogger

        path = Path(self.out) / "mcap" / f"episode_{spec.index:04d}.mcap"
        destination = Path(self.destination) / "mcap" / path.name
        with EpisodeLogger(
            path, image_every=self.config.frames_every, overwrite=True, destination=destination, live=self.live
        ) as log:
            result = self.runner.run(
                spec, self.method, rng, logger=log, metadata={"provenance": self.provenance}, search=self.search
            )
        result.mcap = str(destination)
        if self.config.video:
            from eval.logs.episode_video import episode_video

            episode_video(path, Path(self.out) / "videos" / f"episode_{spec.index:04d}.mp4")
        return result


def _run_spec(worker: _Worker, spec) -> dict:
    return worker.run(spec)


def parse_args(argv=None) -> argparse.Namespace:
    parser = CommandParser(description=__doc__.split("\n")[0])
    parser.add_argument("--habit", type=int, default=2, choices=HABIT_IDS, help="the habit (default 2, the main job)")
    parser.add_argument(
        "--method",
        default=REFERENCE_METHOD,
        help=f"one of {describe_methods('objnav')} (default {REFERENCE_METHOD}), or your own as package.module:factory",
    )
    parser.add_argument(
        "--episodes", type=positive_int("--episodes"), help="run only the first N episodes of the protocol"
    )
    add_homes_options(parser)
    add_workers_option(parser)
    parser.set_defaults(workers=None)  # DEFAULT_WORKERS, or 1 with --live (main)
    parser.add_argument(
        "--seed",
        type=bounded_int("--seed", 0),
        default=0,
        help="seed of the episodes (targets, (tau, tau_f) pairs, start poses) and of the methods' "
        "sampling (default 0, the shipped results)",
    )
    add_data_option(parser)
    add_checkpoint_options(parser)
    add_llm_options(parser)
    parser.add_argument("--out", type=Path, help="output folder (default outputs/objnav/habit<h>_<method>_<date>)")
    parser.add_argument(
        "--video",
        action="store_true",
        help="also write an mp4 per episode: camera view beside the top-down map (from the MCAP log)",
    )
    parser.add_argument("--no-mcap", action="store_true", help="do not write MCAP episode logs")
    parser.add_argument(
        "--live",
        nargs="?",
        const=DEFAULT_PORT,
        type=port_number("--live"),
        metavar="PORT",
        help=f"also stream the episodes' log topics to Foxglove on ws://127.0.0.1:PORT (default {DEFAULT_PORT}; "
        "0: any free port) as they run, with one worker (docs/logs.md)",
    )
    parser.add_argument(
        "--image-every",
        type=positive_int("--image-every"),
        help="log a camera image every N ticks (default 25, or 5 with --video; an RGB render "
        "costs ~5 ms on llvmpipe, so dense images dominate the logging overhead)",
    )
    parser.add_argument(
        "--resume", action="store_true", help="continue the run in --out: skip the episodes in its episodes.jsonl"
    )
    parser.add_argument("--overwrite", action="store_true", help="replace the run in --out (its rows and records)")
    parser.add_argument(
        "--search",
        choices=("paper", "belief"),
        default="paper",
        help="paper: the method's ranked goals in order (the paper's protocol, default); belief: the "
        "method's belief over receptacles searched by the shared planner, with evidence from "
        "every frame (eval/env/belief_search.py)",
    )
    parser.add_argument(
        "--planner",
        choices=PLANNERS,
        default="lookahead",
        help="with --search belief: lookahead (exact order of the heaviest receptacles, default) or "
        "greedy (mass / time)",
    )
    parser.add_argument(
        "--point-miss",
        type=float,
        default=POINT_MISS,
        help="with --search belief: the share of its mass a point of a top keeps when first seen "
        f"empty, in [0, 1) (default {POINT_MISS}: seen empty is empty)",
    )
    parser.add_argument(
        "--spread",
        type=float,
        default=SPREAD,
        help="with --search belief: the share of a top's mass a method's own points (FlowMaps' samples, "
        f"last_seen's sighting) leave to a grid over the top, in [0, 1) (default {SPREAD}; 0: all on "
        "its points)",
    )
    return parser.parse_or_exit_code(argv)


def argument_error(args) -> str | None:
    """What is wrong with the options, in one line; None when they are fine."""
    try:
        method = entry(args.method)
    except PluginError as exc:
        return str(exc)
    if args.search == "belief" and method.kinds and belief_refusal(args.method, method.kinds):
        return belief_refusal(args.method, method.kinds)
    try:  # the rule checks its own ranges; its messages name the fields, the options use dashes
        trial = EvidenceRule(point_miss=args.point_miss, spread=args.spread).trial()
    except ValueError as exc:
        return "--" + str(exc).replace("_", "-")
    if trial and args.search != "belief":
        return f"--{next(iter(trial)).replace('_', '-')} applies to the belief search; add --search belief"
    if args.video and args.no_mcap:
        return "--video is made from the MCAP camera topic; drop --no-mcap"
    if args.resume and args.out is None:
        return "--resume needs the --out folder of the run to continue"
    return output_is_input(args)


def write_results(
    config: ObjNavConfig, out: Path, rows: list[dict], first_spec, seconds, run_provenance
) -> ObjNavResult:
    """summary.json, table.md and failures.png."""
    outcomes = metrics.outcomes_of(rows)
    summary = metrics.objnav_summary(outcomes)
    intervals = bootstrap.interval_record(metrics.episode_columns(outcomes), [r["home_seed"] for r in rows])
    name = config.method_name
    title = f"ObjNav, habit {config.habit}" + (
        "" if config.search == "paper" else f", belief search ({config.planner})"
    )
    title += "" if config.split == "minival" else f", {config.split} split"
    repairs = row_repairs(rows)
    record = {
        "method": name,
        **FlowMapsOptions.fields_of(config),
        "habit": config.habit,
        "seed": config.seed,
        "split": config.split,
        **({"seeds": list(config.seeds)} if config.seeds is not None else {}),
        "search": config.search,
        **({"planner": config.planner} if config.search == "belief" else {}),
        **config.rule.trial(),
        "summary": summary,
        "intervals": intervals,
        "failures": {k: sum(r["failure"] == k for r in rows) for k in ("mode_exhaustion", "step_budget")},
        "ticks_to_find": metrics.ticks_to_find(rows),
        **repairs,
        "wall_time_s": round(seconds, 1),
        "workers": config.workers,
        "protocol": protocol_values(),
        "first_spec": asdict(first_spec),
        "provenance": run_provenance,
    }
    (out / "summary.json").write_text(json.dumps(record, indent=1) + "\n")
    table = objnav_table({name: summary}, title, {name: intervals["bounds"]})
    (out / "table.md").write_text(table)
    failure_figure(rows, out / "failures.png", f"{title}, {name}: where episodes end")
    if repairs and (warning := repair_warning(repairs)):
        print(warning, file=sys.stderr)
    return ObjNavResult(rows, record, table, out)


def run_key(config: ObjNavConfig, options: tuple[str, ...], loaded: list[dict]) -> dict:
    """What a resumed run must share with the one it continues (`loaded`: the checkpoint records)."""
    return {
        "method": config.method_name,
        "habit": config.habit,
        "seed": config.seed,
        "split": config.split,
        "seeds": None if config.seeds is None else list(config.seeds),
        "checkpoints": [record["sha256"] for record in loaded],
        **FlowMapsOptions.fields_of(config, "flowmaps" in options),
        **({"llm_model": (config.llm or LLMSettings()).model} if "llm" in options else {}),
        "search": config.search,
        **(
            {"planner": config.planner, "point_miss": config.point_miss, "spread": config.spread}
            if config.search == "belief"
            else {}
        ),
    }


def objnav(config: ObjNavConfig, recorded: argparse.Namespace | None = None) -> ObjNavResult:
    """Run the ObjNav protocol as `config` says: the CLI's code path. `recorded`: the options to record in
    the provenance (the command line's; default the configuration's fields). With `config.live`, the episodes are
    streamed on that port while the run lasts (`eval.logs.live`). Errors: `RunError`, one line."""
    if config.live is None:
        return _run(config, recorded)
    if config.workers != 1 or config.backend != "local" or not config.mcap:
        raise RunError("--live streams the MCAP logs of one worker here: drop --workers, --backend ray and --no-mcap")
    try:
        stream = LiveStream(config.live)
    except LiveError as exc:
        raise RunError(f"--live: {exc}; choose another port (--live PORT)") from None
    with stream:
        print(f"live: {stream.url} (Foxglove: Open connection -> Foxglove WebSocket)", flush=True)
        return _run(config, recorded, stream)


def _run(config: ObjNavConfig, recorded: argparse.Namespace | None, stream: LiveStream | None = None) -> ObjNavResult:
    options = () if not isinstance(config.method, str) else entry(config.method).options
    label = config.method_name.rpartition(":")[2]
    label += f"_{config.flowmaps_config}" if "flowmaps" in options and config.flowmaps_config != "cpu" else ""
    label += "" if config.search == "paper" else f"_belief_{config.planner}"
    label += config.rule.label() + homes_label(config.split, config.seeds)
    out = config.out = (
        config.out or Path("outputs") / "objnav" / f"habit{config.habit}_{label}_{time.strftime('%Y%m%d-%H%M%S')}"
    )
    try:
        if config.backend == "local" and config.workers > 1:
            missing = missing_homes(config.data, config.habit, config.split, config.seeds, config.homes)
            preload(
                WORKER_MODULES
                + ((entry(config.method).build.__module__,) if isinstance(config.method, str) else ())
                + (("sim.placement_kernel",) if missing else ())
            )  # generation first
        method = config.method
        if isinstance(method, str):
            method = build_method(method, config.habit, config.data, config.checkpoints, config.options(), "objnav")
        search_for(method, config.search, planner=config.planner, rule=config.rule)
        specs = episode_specs(
            config.data,
            config.habit,
            config.seed,
            config.episodes,
            config.workers,
            split=config.split,
            seeds=config.seeds,
            homes=config.homes,
        )
        recorded = recorded or argparse.Namespace(**config.to_json())
        run_provenance = provenance(recorded, list(getattr(method, "checkpoints", ())))
        key = run_key(config, options, run_provenance["checkpoints"])
        done = claim(out, key, config.resume, config.overwrite)
    except (FileNotFoundError, ValueError) as exc:
        raise RunError(str(exc)) from None
    for record in run_provenance["checkpoints"]:
        print(f"{config.method_name} loads {describe(record)}")
    data, roots = config.data, config.checkpoints
    if config.backend == "ray":  # the workers get the run's homes and the loaded checkpoints with the settings
        homes = list(dict.fromkeys(spec.home_seed for spec in specs))
        data, roots = shipped_inputs(
            config.data, config.habit, config.split, homes, config.checkpoints, method.checkpoints
        )
    started = time.perf_counter()
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "run.json").write_text(
            json.dumps({**key, "config": config.to_json(), "provenance": run_provenance}, indent=1) + "\n"
        )
        rows = run_episodes(
            _run_spec,
            _Worker,
            specs,
            done,
            (config, data, roots, run_provenance, config.backend == "ray", stream),
            config.workers,
            out / "episodes.jsonl",
            f"{config.method_name} habit {config.habit}" + ("" if config.split == "minival" else f" {config.split}"),
            config.backend,
            config.ray_address,
            config.data,
        )
        return write_results(config, out, rows, specs[0], time.perf_counter() - started, run_provenance)
    except (LLMError, PluginError) as exc:  # the rows written so far stay, --resume continues
        raise RunError(str(exc)) from None
    except OSError as exc:  # read-only, not a folder, disk full: the rows written so far stay, --resume continues
        raise RunError(output_error(out, exc).removeprefix("error: ")) from None


def config_of(args: argparse.Namespace) -> ObjNavConfig:
    """The run the command line asks for."""
    return ObjNavConfig(
        habit=args.habit,
        method=args.method,
        episodes=args.episodes,
        split=args.split,
        seeds=args.seeds,
        homes=args.homes,
        seed=args.seed,
        search=args.search,
        planner=args.planner,
        point_miss=args.point_miss,
        spread=args.spread,
        **FlowMapsOptions.fields_of(args),
        llm=llm_settings(args),
        data=args.data,
        checkpoints=tuple(args.checkpoints),
        out=args.out,
        mcap=not args.no_mcap,
        video=args.video,
        image_every=args.image_every,
        workers=args.workers,
        backend=args.backend,
        ray_address=args.ray_address,
        resume=args.resume,
        overwrite=args.overwrite,
        live=args.live,
    )


def main(argv=None) -> int:
    args = parse_args(argv)
    if isinstance(args, int):  # --help, or a bad option (one line)
        return args
    error = argument_error(args)
    if error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    args.checkpoints = args.checkpoints or list(CHECKPOINT_ROOTS)  # the options record the roots used
    args.workers = args.workers or (1 if args.live is not None else DEFAULT_WORKERS)  # and the workers
    try:
        result = objnav(config_of(args), recorded=args)
    except RunError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = result.out
    print(result.table)
    print(f"episodes, summary, table and failure figure in {out}")
    if args.video:
        print(f"episode videos in {out / 'videos'} (episode_<index>.mp4)")
    if not args.no_mcap:
        print(
            f"MCAP episode logs in {out / 'mcap'} "
            f"(inspect: python -m eval.inspect_log {out / 'mcap'}/episode_0000.mcap)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
