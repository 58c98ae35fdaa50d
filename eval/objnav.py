"""Object navigation: the FlowMaps protocol in MuJoCo, one method at a time.

    python eval/objnav.py --habit 2 --method flowmaps      # or: python -m eval.objnav, flowmaps-objnav

Defaults reproduce the paper's protocol (eval.core.protocol): the 25 minival homes x 5 target objects x 5
(tau, tau_f) pairs (625 episodes), K = 10 ranked goals, a 1000-step budget (one step = one 0.2 s
control tick), success when the target is seen within 1.25 m (at least 10 of its pixels in the head
camera's 160x120 segmentation render; eval.env.world). The world is set to tau_f; the method sees the
scene at tau (and the history up to tau where its definition allows).
Writes into --out (default outputs/objnav/habit<h>_<method>_<date-time>/): episodes.jsonl,
summary.json, table.md, failures.png, mcap/episode_<i>.mcap (one per episode) and, with --video,
videos/episode_<i>.mp4.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

from sim.dataset import HABIT_IDS, home_path, load_home, minival_ready
from sim.parallel import parallel_map_grouped, preload

import numpy as np
from tqdm import tqdm

from eval.cli import (
    add_checkpoint_options,
    add_data_option,
    add_llm_options,
    add_workers_option,
    llm_settings,
    output_error,
)
from eval.core import metrics
from eval.core.protocol import STEP_BUDGET, protocol_values
from eval.core.provenance import describe, provenance, shipped_inputs
from eval.core.tables import OBJNAV_COLUMNS, markdown_table, objnav_cells
from eval.env.belief_search import PLANNERS, POINT_MISS, SPREAD, EvidenceRule
from eval.env.episodes import episode_specs
from eval.env.search import belief_refusal, search_for
from eval.llm.client import LLMError
from eval.llm.prompts import repair_summary
from eval.logs.failure_figure import failure_figure
from eval.methods import CHECKPOINT_ROOTS, REFERENCE_METHOD, build_method, method_options
from eval.methods.registry import PluginError, describe_methods, entry

DEFAULT_IMAGE_EVERY, VIDEO_IMAGE_EVERY = 25, 5  # head-camera frames logged every N control ticks
VIDEO_CAMERA_WIDTH = 480  # px of the logged camera images with --video (visibility renders at 160 x 120)
# What the local workers import for their episodes (about 3 s: torch, which every worker sets up, and
# scikit-learn, which clusters sampled goals), made once in the fork server while this process loads
# the method and the episodes (sim.parallel.preload); FlowMaps' code is added for FlowMaps runs, and
# the compiled placement loop when the workers first generate missing minival homes.
WORKER_MODULES = ("eval.env.runner", "eval.logs.writer", "torch", "sklearn.cluster")


def _setup_worker(
    method_name,
    habit,
    data,
    checkpoints,
    out,
    seed,
    mcap,
    video,
    image_every,
    flowmaps_config,
    run_provenance,
    llm,
    search="paper",
    planner="lookahead",
    ship=False,
    rule=EvidenceRule(),
) -> dict:
    """A worker's state. `ship`: write the episode files (MCAP, video) into a local scratch folder and
    return them as bytes with the row, for a driver that alone writes the output folder (Ray)."""
    import tempfile

    method = build_method(method_name, habit, data, checkpoints, method_options(flowmaps_config, llm), "objnav")
    return dict(
        method=method,
        data=data,
        out=Path(tempfile.mkdtemp(prefix="objnav_")) if ship else out,
        destination=out,
        seed=seed,
        mcap=mcap,
        video=video,
        image_every=image_every,
        provenance=run_provenance,
        search=search_for(method, search, planner=planner, rule=rule),
        ship=ship,
    )


def _run_spec(w: dict, spec) -> dict:
    """One episode's row; the worker keeps its home's world and grid until the home changes."""
    from eval.env.runner import EpisodeRunner

    if w.get("home") != spec.home_seed:
        if "runner" in w:
            w.pop("runner").close()
        w["runner"] = EpisodeRunner(
            load_home(home_path(w["data"], spec.habit, "val", spec.home_seed)),
            view_width=VIDEO_CAMERA_WIDTH if w["video"] else None,
        )
        w["home"] = spec.home_seed
    row = _run_episode(w, w["runner"], spec).to_row()
    if w["ship"]:  # the files travel with the row; the driver writes them where the row says
        files = {}
        for kind, suffix in (("mcap", "mcap"), ("videos", "mp4")):
            path = Path(w["out"]) / kind / f"episode_{spec.index:04d}.{suffix}"
            if path.is_file():
                files[f"{kind}/{path.name}"] = path.read_bytes()
                path.unlink()
        row["_files"] = files
    return row


def _run_episode(w: dict, runner, spec):
    rng = np.random.default_rng([w["seed"], spec.habit, spec.index])
    if not w["mcap"]:
        return runner.run(spec, w["method"], rng, search=w["search"])
    from eval.logs.writer import EpisodeLogger

    path = Path(w["out"]) / "mcap" / f"episode_{spec.index:04d}.mcap"
    destination = Path(w["destination"]) / "mcap" / path.name
    with EpisodeLogger(path, image_every=w["image_every"], overwrite=True, destination=destination) as logger:
        result = runner.run(
            spec, w["method"], rng, logger=logger, metadata={"provenance": w["provenance"]}, search=w["search"]
        )
    result.mcap = str(destination)
    if w["video"]:
        from eval.logs.episode_video import episode_video

        episode_video(path, Path(w["out"]) / "videos" / f"episode_{spec.index:04d}.mp4")
    return result


def outcomes_of(rows) -> list[metrics.EpisodeOutcome]:
    return [metrics.EpisodeOutcome(r["found_depth"], r["shortest_path"], r["path_length"], r["steps"]) for r in rows]


def llm_repairs(rows: list[dict]) -> dict:
    """The repairs made to the LLM's replies over the run, by kind (empty for other methods)."""
    exchanges = [entry for row in rows for entry in row.get("notes", {}).get("llm", [])]
    return repair_summary(exchanges) if exchanges else {}


def objnav_table(summaries: dict[str, dict], title: str) -> str:
    rows = ([name, str(s["episodes"]), *objnav_cells(s)] for name, s in summaries.items())
    return (
        f"### {title}\n\n"
        + markdown_table(["method", "episodes", *OBJNAV_COLUMNS], rows)
        + "\n\nSR and SPL in %, path in metres, steps = 0.2 s control ticks.\n"
    )


def ticks_to_find(rows: list[dict]) -> dict:
    """Control ticks to find the target: the mean over the episodes that found it, and over all with a
    failure counted at the step budget (a lower bound of the expected time to find)."""
    found = [r["steps"] for r in rows if r["found_depth"] is not None]
    return {
        "found_mean": float(np.mean(found)) if found else None,
        "censored_mean": float(np.mean([r["steps"] if r["found_depth"] is not None else STEP_BUDGET for r in rows])),
    }


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python eval/objnav.py", description=__doc__.split("\n")[0])
    parser.add_argument("--habit", type=int, default=2, help="1, 2 or 3 (default 2, the main job)")
    parser.add_argument(
        "--method",
        default=REFERENCE_METHOD,
        help=f"one of {describe_methods('objnav')} (default {REFERENCE_METHOD}), or your own as package.module:factory",
    )
    parser.add_argument("--episodes", type=int, help="run only the first N episodes of the protocol")
    add_workers_option(parser)
    parser.add_argument(
        "--seed",
        type=int,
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
        "--image-every",
        type=int,
        help="log a camera image every N ticks (default 25, or 5 with --video; an RGB render "
        "costs ~5 ms on llvmpipe, so dense images dominate the logging overhead)",
    )
    parser.add_argument("--resume", action="store_true", help="skip episodes already in --out/episodes.jsonl")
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
    return parser.parse_args(argv)


def argument_error(args) -> str | None:
    """What is wrong with the options, in one line; None when they are fine."""
    if args.habit not in HABIT_IDS:
        return f"unknown habit {args.habit}; use 1, 2 or 3"
    try:
        method = entry(args.method)
    except PluginError as exc:
        return str(exc)
    if args.search == "belief" and method.kinds and belief_refusal(args.method, method.kinds):
        return belief_refusal(args.method, method.kinds)
    try:  # the rule checks its own ranges; its messages name the fields, the options use dashes
        trial = evidence_rule(args).trial()
    except ValueError as exc:
        return "--" + str(exc).replace("_", "-")
    if trial and args.search != "belief":
        return f"--{next(iter(trial)).replace('_', '-')} applies to the belief search; add --search belief"
    if args.video and args.no_mcap:
        return "--video is made from the MCAP camera topic; drop --no-mcap"
    if args.resume and args.out is None:
        return "--resume needs the --out folder of the run to continue"
    if (args.episodes is not None and args.episodes < 1) or args.workers < 1:
        return "--episodes and --workers must be positive"
    return None


def _episode_row(line: bytes) -> dict:
    row = json.loads(line)
    if not isinstance(row, dict) or "index" not in row:
        raise ValueError("not an episode row")
    return row


def rows_to_resume(out: Path, run_key: dict) -> dict[int, dict]:
    """The finished rows of an earlier run in `out`, by episode index; a ValueError when `out` holds
    another run (another method, habit, seed or FlowMaps configuration). A torn last line (what a
    kill or a full disk leaves) is cut off with a warning: its episode runs again."""
    episodes_file, run_file = out / "episodes.jsonl", out / "run.json"
    if not episodes_file.is_file():
        return {}
    lines = episodes_file.read_bytes().splitlines(keepends=True)
    rows, intact = [], 0  # intact: bytes of the file up to the last complete row
    for number, line in enumerate(lines, 1):
        try:
            rows += [_episode_row(line)] if line.strip() else []
        except ValueError:
            if number < len(lines):
                raise ValueError(
                    f"{episodes_file}: line {number} is not a JSON row; the file is damaged "
                    f"(move it away to start over)"
                ) from None
            break
        intact += len(line)
    before = (
        json.loads(run_file.read_text())
        if run_file.is_file()
        else {k: rows[0][k] for k in ("method", "habit")}
        if rows
        else {}
    )
    differs = [f"{k} {before[k]!r} (asked {run_key[k]!r})" for k in run_key if k in before and before[k] != run_key[k]]
    if differs:
        raise ValueError(
            f"{out} holds another run ({', '.join(differs)}); --resume continues only the same "
            f"method, habit, seed, FlowMaps configuration and search, so pick a new --out"
        )
    if intact < sum(map(len, lines)):
        print(
            f"warning: {episodes_file}: the last line is torn ({sum(map(len, lines)) - intact} bytes, no complete "
            f"row); dropping it, its episode runs again",
            file=sys.stderr,
        )
        with open(episodes_file, "r+b") as f:
            f.truncate(intact)
    elif lines and not lines[-1].endswith(b"\n"):  # a complete last row whose newline was lost
        with open(episodes_file, "ab") as f:
            f.write(b"\n")
    return {row["index"]: row for row in rows}


def _expected_cost(data: Path, group: list) -> float:
    """A home's episodes' relative cost: their number times the home's open floor (its rooms' floor less
    the receptacles' tops), which grows with the paths driven (benchmarks/README.md, "Speed")."""
    home = load_home(home_path(data, group[0].habit, "val", group[0].home_seed)).home
    tops = sum((x1 - x0) * (y1 - y0) for x0, y0, x1, y1, _ in (r.surface for r in home.receptacles))
    return len(group) * (home.area - tops)


def run_episodes(
    specs,
    done: dict[int, dict],
    setup_args: tuple,
    workers: int,
    episodes_file: Path,
    desc: str,
    backend: str = "local",
    address: str | None = None,
    data: Path | None = None,
) -> list[dict]:
    """Every episode not in `done`, home by home over the workers (with the data set root `data`, the
    homes expected to take longest first); each row is appended to
    `episodes_file` and flushed as its episode finishes (on Ray, as its home's task finishes, with the
    episode files the worker returned). All rows (done and new), by episode index."""
    by_home: dict[int, list] = {}
    for spec in specs:
        if spec.index not in done:
            by_home.setdefault(spec.home_seed, []).append(spec)
    rows = list(done.values())
    # The homes that take longest first, so that the last ones to run are short and no worker idles long
    # at the end (a home's episodes always run in order on one worker, so the rows are the same).
    groups = (
        sorted(by_home.values(), key=lambda group: -_expected_cost(data, group)) if data else list(by_home.values())
    )
    with open(episodes_file, "a") as sink, tqdm(total=len(specs), initial=len(done), desc=desc, unit="episode") as bar:
        for row in parallel_map_grouped(_run_spec, groups, workers, _setup_worker, setup_args, backend, address):
            for name, content in row.pop("_files", {}).items():
                target = episodes_file.parent / name
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_bytes(content)
            sink.write(json.dumps(row) + "\n")
            sink.flush()
            rows.append(row)
            bar.update()
            bar.set_postfix(SR=f"{np.mean([r['found_depth'] is not None for r in rows]):.2f}")
    return sorted(rows, key=lambda r: r["index"])


def evidence_rule(args) -> EvidenceRule:
    return EvidenceRule(point_miss=args.point_miss, spread=args.spread)


def write_results(out: Path, args, rows: list[dict], first_spec, seconds: float, run_provenance: dict) -> str:
    """summary.json, table.md and failures.png; returns the table."""
    summary = metrics.objnav_summary(outcomes_of(rows))
    title = f"ObjNav, habit {args.habit}" + ("" if args.search == "paper" else f", belief search ({args.planner})")
    (out / "summary.json").write_text(
        json.dumps(
            {
                "method": args.method,
                "flowmaps_config": args.flowmaps_config,
                "habit": args.habit,
                "seed": args.seed,
                "search": args.search,
                **({"planner": args.planner} if args.search == "belief" else {}),
                **evidence_rule(args).trial(),
                "summary": summary,
                "failures": {k: sum(r["failure"] == k for r in rows) for k in ("mode_exhaustion", "step_budget")},
                "ticks_to_find": ticks_to_find(rows),
                **llm_repairs(rows),
                "wall_time_s": round(seconds, 1),
                "workers": args.workers,
                "protocol": protocol_values(),
                "first_spec": asdict(first_spec),
                "provenance": run_provenance,
            },
            indent=1,
        )
        + "\n"
    )
    table = objnav_table({args.method: summary}, title)
    (out / "table.md").write_text(table)
    failure_figure(rows, out / "failures.png", f"{title}, {args.method}: where episodes end")
    return table


def main(argv=None) -> int:
    args = parse_args(argv)
    error = argument_error(args)
    if error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if args.backend == "local" and args.workers > 1:
        preload(
            WORKER_MODULES
            + (entry(args.method).build.__module__,)
            + (() if minival_ready(args.data, args.habit) else ("sim.placement_kernel",))
        )  # generation first
    checkpoints = args.checkpoints = args.checkpoints or list(CHECKPOINT_ROOTS)  # the options record the roots used
    image_every = args.image_every or (VIDEO_IMAGE_EVERY if args.video else DEFAULT_IMAGE_EVERY)
    options = entry(args.method).options
    label = args.method.rpartition(":")[2]
    label += f"_{args.flowmaps_config}" if "flowmaps" in options and args.flowmaps_config != "cpu" else ""
    label += "" if args.search == "paper" else f"_belief_{args.planner}"
    label += evidence_rule(args).label()
    out = args.out or Path("outputs") / "objnav" / f"habit{args.habit}_{label}_{time.strftime('%Y%m%d-%H%M%S')}"
    run_key = {
        "method": args.method,
        "habit": args.habit,
        "seed": args.seed,
        "flowmaps_config": args.flowmaps_config if "flowmaps" in options else None,
        **({"llm_model": args.llm_model} if "llm" in options else {}),
        **(
            {"search": "belief", "planner": args.planner, "point_miss": args.point_miss, "spread": args.spread}
            if args.search == "belief"
            else {}
        ),
    }
    try:
        method = build_method(
            args.method,
            args.habit,
            args.data,
            checkpoints,
            method_options(args.flowmaps_config, llm_settings(args)),
            "objnav",
        )
        search_for(method, args.search, planner=args.planner, rule=evidence_rule(args))
        specs = episode_specs(args.data, args.habit, args.seed, args.episodes, args.workers)
        done = rows_to_resume(out, run_key) if args.resume else {}
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    run_provenance = provenance(args, list(method.checkpoints))
    for record in run_provenance["checkpoints"]:
        print(f"{args.method} loads {describe(record)}")
    data, roots = args.data, checkpoints
    if args.backend == "ray":  # the workers get the minival homes and the loaded checkpoints with the settings
        data, roots = shipped_inputs(args.data, [args.habit], checkpoints, method.checkpoints)
    setup_args = (
        args.method,
        args.habit,
        data,
        roots,
        out,
        args.seed,
        not args.no_mcap,
        args.video,
        image_every,
        args.flowmaps_config,
        run_provenance,
        llm_settings(args),
        args.search,
        args.planner,
        args.backend == "ray",
        evidence_rule(args),
    )
    started = time.perf_counter()
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "run.json").write_text(json.dumps({**run_key, "provenance": run_provenance}, indent=1) + "\n")
        rows = run_episodes(
            specs,
            done,
            setup_args,
            args.workers,
            out / "episodes.jsonl",
            f"{args.method} habit {args.habit}",
            args.backend,
            args.ray_address,
            args.data,
        )
        print(write_results(out, args, rows, specs[0], time.perf_counter() - started, run_provenance))
    except LLMError as exc:  # the rows written so far stay, --resume continues
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # read-only, not a folder, disk full: the rows written so far stay, --resume continues
        print(output_error(out, exc), file=sys.stderr)
        return 2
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
