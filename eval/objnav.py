"""Object navigation: the FlowMaps protocol in MuJoCo, one method at a time.

    python eval/objnav.py --habit 2 --method flowmaps

Defaults reproduce the paper's protocol: the 25 minival homes x 5 target objects x 5 (tau, tau_f)
pairs (625 episodes), K = 10 ranked goals, a 1000-step budget (one step = one 0.2 s control tick),
success when the target is seen (rendered pixels + ray check) within 1.25 m. The world is set to
tau_f; the method sees the scene at tau (and the history up to tau where its definition allows).
Writes into --out (default outputs/objnav/habit<h>_<method>_<date-time>/): episodes.jsonl,
summary.json, table.md, failures.png, mcap/episode_<i>.mcap (one per episode) and, with --video,
videos/episode_<i>.mp4.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import asdict
from multiprocessing import get_context
from pathlib import Path

if __package__ in (None, ""):  # run as a script: python eval/objnav.py
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np
from tqdm import tqdm

from eval import metrics
from eval.methods import OBJNAV_METHODS, build_method
from flowmaps.configs import CONFIGS
from eval.env.episode import episode_specs
from eval.protocol import protocol_values
from sim.dataset import HABIT_IDS, home_path, load_home

DEFAULT_IMAGE_EVERY, VIDEO_IMAGE_EVERY = 25, 5  # head-camera frames logged every N control ticks
TABLE_COLUMNS = ("SR@1", "SR@5", "SR@10", "mSR", "SPL@1", "SPL@5", "SPL@10", "mSPL", "path_length_m", "steps")


_WORKER: dict = {}


def _init_worker(method_name, habit, data, checkpoints, out, seed, mcap, video, image_every, flowmaps_config="cpu"):
    import torch

    torch.set_num_threads(1)
    _WORKER.update(method=build_method(method_name, habit, data, checkpoints, flowmaps_config, OBJNAV_METHODS), data=data, out=out, seed=seed,
                   mcap=mcap, video=video, image_every=image_every)


def _run_home(specs) -> list[dict]:
    """All episodes of one home in this worker (the world and grid are built once)."""
    from eval.env.episode import EpisodeRunner
    from eval.mcap_log import EpisodeLogger

    w = _WORKER
    record = load_home(home_path(w["data"], specs[0].habit, "val", specs[0].home_seed))
    runner = EpisodeRunner(record)
    rows = []
    try:
        for spec in specs:
            rng = np.random.default_rng([w["seed"], spec.habit, spec.index])
            if w["mcap"]:
                path = Path(w["out"]) / "mcap" / f"episode_{spec.index:04d}.mcap"
                with EpisodeLogger(path, image_every=w["image_every"], overwrite=True) as logger:
                    result = runner.run(spec, w["method"], rng, logger=logger)
                result.mcap = str(path)
                if w["video"]:
                    from eval.episode_video import episode_video

                    episode_video(path, Path(w["out"]) / "videos" / f"episode_{spec.index:04d}.mp4")
            else:
                result = runner.run(spec, w["method"], rng)
            rows.append(result.to_row())
    finally:
        runner.close()
    return rows


def outcomes_of(rows) -> list[metrics.EpisodeOutcome]:
    return [metrics.EpisodeOutcome(r["found_depth"], r["shortest_path"], r["path_length"], r["steps"]) for r in rows]


def markdown_table(summaries: dict[str, dict], title: str) -> str:
    header = "| method | episodes | " + " | ".join(TABLE_COLUMNS) + " |"
    lines = [f"### {title}", "", header, "|---" * (len(TABLE_COLUMNS) + 2) + "|"]
    for name, s in summaries.items():
        cells = [f"{s[c]:.1f}" if c in ("path_length_m", "steps") else f"{100 * s[c]:.1f}" for c in TABLE_COLUMNS]
        lines.append(f"| {name} | {s['episodes']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n\nSR and SPL in %, path in metres, steps = 0.2 s control ticks.\n"


def failure_figure(rows, path: Path, title: str) -> None:
    """Sankey-style decomposition: episodes -> found at depth 1 / 2-5 / 6-10, mode exhaustion, step budget."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.sankey import Sankey

    n = len(rows)
    parts = {
        "found @1": sum(r["found_depth"] == 1 for r in rows),
        "found @2-5": sum(r["found_depth"] is not None and 2 <= r["found_depth"] <= 5 for r in rows),
        "found @6-10": sum(r["found_depth"] is not None and r["found_depth"] >= 6 for r in rows),
        "mode exhaustion": sum(r["failure"] == "mode_exhaustion" for r in rows),
        "step budget": sum(r["failure"] == "step_budget" for r in rows),
    }
    shown = {k: v for k, v in parts.items() if v}
    fig, ax = plt.subplots(figsize=(8, 5))
    # Flows are shares of the episodes, so a branch's width is its share (scale 1).
    sankey = Sankey(ax=ax, unit=None, scale=1.0, gap=0.5, shoulder=0.03)
    flows = [1.0] + [-v / n for v in shown.values()]
    labels = [f"{n} episodes"] + [f"{k if k.startswith('found') else k.replace(' ', chr(10))}\n{v} ({100 * v / n:.0f}%)"
                                    for k, v in shown.items()]
    orientations = [0] + [1 if k.startswith("found") else -1 for k in shown]
    sankey.add(flows=flows, labels=labels, orientations=orientations, facecolor="#8fbcd4")
    sankey.finish()
    ax.set_aspect("equal", adjustable="box")  # Sankey's datalim + fixed limits makes matplotlib warn
    ax.set_title(title)
    ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python eval/objnav.py", description=__doc__.split("\n")[0])
    parser.add_argument("--habit", type=int, default=2, help="1, 2 or 3 (default 2)")
    parser.add_argument("--method", default="flowmaps", help=f"one of {', '.join(OBJNAV_METHODS)}")
    parser.add_argument("--episodes", type=int, help="run only the first N episodes of the protocol")
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                        help="worker processes (default: 2, or 1 on a single core); results do not depend on it")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--data", type=Path, default=Path("data"))
    parser.add_argument("--checkpoints", type=Path, action="append",
                        help="where FlowMaps checkpoints are (default: checkpoints/, then runs/)")
    parser.add_argument("--flowmaps-config", default="cpu", choices=sorted(CONFIGS),
                        help="which trained FlowMaps configuration (<checkpoints>/habit<h>/<config>; default cpu)")
    parser.add_argument("--out", type=Path, help="output folder (default outputs/objnav/habit<h>_<method>_<date>)")
    parser.add_argument("--video", action="store_true",
                        help="also write an mp4 per episode: camera view beside the top-down map (from the MCAP log)")
    parser.add_argument("--no-mcap", action="store_true", help="do not write MCAP episode logs")
    parser.add_argument("--image-every", type=int,
                        help="log a camera image every N ticks (default 25, or 5 with --video; an RGB render "
                             "costs ~5 ms on llvmpipe, so dense images dominate the logging overhead)")
    parser.add_argument("--resume", action="store_true", help="skip episodes already in --out/episodes.jsonl")
    args = parser.parse_args(argv)
    if args.habit not in HABIT_IDS:
        print(f"error: unknown habit {args.habit}; use 1, 2 or 3", file=sys.stderr)
        return 2
    if args.method not in OBJNAV_METHODS:
        print(f"error: unknown method {args.method!r}; choose from {', '.join(OBJNAV_METHODS)}", file=sys.stderr)
        return 2
    if args.video and args.no_mcap:
        print("error: --video is made from the MCAP camera topic; drop --no-mcap", file=sys.stderr)
        return 2
    if args.resume and args.out is None:
        print("error: --resume needs the --out folder of the run to continue", file=sys.stderr)
        return 2
    if (args.episodes is not None and args.episodes < 1) or args.workers < 1:
        print("error: --episodes and --workers must be positive", file=sys.stderr)
        return 2
    checkpoints = args.checkpoints or [Path("checkpoints"), Path("runs")]
    image_every = args.image_every or (VIDEO_IMAGE_EVERY if args.video else DEFAULT_IMAGE_EVERY)
    label = args.method if args.method != "flowmaps" or args.flowmaps_config == "cpu" else f"flowmaps_{args.flowmaps_config}"
    out = args.out or Path("outputs") / "objnav" / f"habit{args.habit}_{label}_{time.strftime('%Y%m%d-%H%M%S')}"
    try:
        build_method(args.method, args.habit, args.data, checkpoints, args.flowmaps_config, OBJNAV_METHODS)  # fail fast
        specs = episode_specs(args.data, args.habit, args.seed, args.episodes)
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    episodes_file = out / "episodes.jsonl"
    run_file = out / "run.json"
    run_key = {"method": args.method, "habit": args.habit, "seed": args.seed,
               "flowmaps_config": args.flowmaps_config if "flowmaps" in args.method else None}
    done = {}
    if args.resume and episodes_file.is_file():
        rows_before = [json.loads(line) for line in episodes_file.read_text().splitlines() if line.strip()]
        before = (json.loads(run_file.read_text()) if run_file.is_file() else
                  {k: rows_before[0][k] for k in ("method", "habit")} if rows_before else {})
        differs = [f"{k} {before[k]!r} (asked {run_key[k]!r})" for k in run_key if k in before and before[k] != run_key[k]]
        if differs:
            print(f"error: {out} holds another run ({', '.join(differs)}); --resume continues only the same "
                  f"method, habit, seed and FlowMaps configuration, so pick a new --out", file=sys.stderr)
            return 2
        done = {row["index"]: row for row in rows_before}
    run_file.write_text(json.dumps(run_key) + "\n")
    todo = [s for s in specs if s.index not in done]
    by_home: dict[int, list] = {}
    for spec in todo:
        by_home.setdefault(spec.home_seed, []).append(spec)
    init = (args.method, args.habit, args.data, checkpoints, out, args.seed, not args.no_mcap, args.video,
            image_every, args.flowmaps_config)
    started = time.perf_counter()
    rows = list(done.values())
    with open(episodes_file, "a") as sink, tqdm(total=len(specs), initial=len(done), desc=f"{args.method} habit {args.habit}",
                                                 unit="episode") as bar:
        def consume(home_rows):
            for row in home_rows:
                sink.write(json.dumps(row) + "\n")
                rows.append(row)
            sink.flush()
            bar.update(len(home_rows))
            bar.set_postfix(SR=f"{np.mean([r['found_depth'] is not None for r in rows]):.2f}")

        if args.workers > 1:
            with get_context("spawn").Pool(args.workers, initializer=_init_worker, initargs=init) as pool:
                for home_rows in pool.imap_unordered(_run_home, list(by_home.values())):
                    consume(home_rows)
        else:
            _init_worker(*init)
            for home_specs in by_home.values():
                consume(_run_home(home_specs))
    rows.sort(key=lambda r: r["index"])
    summary = metrics.objnav_summary(outcomes_of(rows))
    title = f"ObjNav, habit {args.habit}"
    (out / "summary.json").write_text(json.dumps({
        "method": args.method, "flowmaps_config": args.flowmaps_config, "habit": args.habit, "seed": args.seed,
        "summary": summary,
        "failures": {k: sum(r["failure"] == k for r in rows) for k in ("mode_exhaustion", "step_budget")},
        "wall_time_s": round(time.perf_counter() - started, 1), "workers": args.workers,
        "protocol": protocol_values(),
        "first_spec": asdict(specs[0])}, indent=1) + "\n")
    table = markdown_table({args.method: summary}, title)
    (out / "table.md").write_text(table)
    failure_figure(rows, out / "failures.png", f"{title}, {args.method}: where episodes end")
    print(table)
    print(f"episodes, summary, table and failure figure in {out}")
    if not args.no_mcap:
        print(f"MCAP episode logs in {out / 'mcap'} (inspect: python eval/inspect_log.py {out / 'mcap'}/episode_0000.mcap)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
