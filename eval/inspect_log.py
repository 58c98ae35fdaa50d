"""Inspect an episode log: topics, message counts, sim-time span, episode metadata and outcome.

    python eval/inspect_log.py EPISODE.mcap [--video episode.mp4 [--fps F] [--camera-only]] [--plot topdown.png] [--llm]

`--video` writes the episode video (eval/logs/episode_video.py: the camera view beside the top-down map, one
frame per camera message, played at the log's own rate unless --fps is given); with `--camera-only` it
is the plain camera topic. `--plot` draws the top-down scene with the executed trajectory, the logged
paths, the method's samples and its ranked goals. `--llm` prints an LLM method's exchanges (each prompt,
reply and the repairs made to it). Unreadable input exits with status 2, with one line; so does an output
that is the log itself (also through a link), an existing folder, or another output's file: the log and
what is there stay as they were.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from eval.cli import CommandParser
from eval.logs.episode_plot import plot_episode
from eval.logs.episode_video import episode_video, write_camera_video
from eval.logs.reader import LogReadError, LogSummary, read_messages, read_summary
from eval.logs.salvage import salvage


def format_summary(summary: LogSummary) -> str:
    lines = [
        str(summary.path),
        f"  {summary.message_count} messages, {summary.duration:.2f} s of sim time "
        f"({summary.start:.2f} - {summary.end:.2f} s)",
        f"  {'topic':<24}{'schema':<28}{'messages':>8}",
    ]
    lines += [f"  {topic:<24}{schema:<28}{count:>8}" for topic, (schema, count) in summary.topics.items()]
    for title, info in (("metadata", summary.metadata), ("outcome", summary.outcome)):
        lines.append(f"  {title}:" + ("" if info else " (none logged)"))
        lines += [f"    {key}: {value}" for key, value in (info or {}).items()]
    return "\n".join(lines)


def format_llm(path: Path) -> str:
    """The log's LLM exchanges in order: time, step, choices, the system prompt (TAP-LGX's memory is in
    it), the user prompt, the reply and its repairs."""
    lines = []
    for _, t, exchange in read_messages(path, ["/llm"]):
        step = exchange.get("step")
        lines.append(
            f"  [{t:.1f} s]"
            + (f" step {step}" if step is not None else "")
            + ("" if exchange.get("asked", True) else " (no request)")
        )
        if exchange.get("choices"):
            lines.append(f"    choices: {', '.join(exchange['choices'])}")
        asked = exchange.get("asked", True)  # False: a search step's repairs only (TAP-LGX's nothing_visible)
        for key in ("system", "prompt", "reply"):
            if key in exchange or (asked and key != "system"):
                lines.append(f"    {key}: " + exchange.get(key, "").replace("\n", "\n      "))
        repairs = {kind: n for kind, n in exchange.get("repairs", {}).items() if n}
        lines.append(f"    repairs: {repairs or 'none'}")
    return "llm:\n" + ("\n".join(lines) if lines else "  no LLM exchanges logged")


def _same_file(a: Path, b: Path) -> bool:
    """Whether paths `a` and `b` name one file: equal once resolved (links followed) or the same inode."""
    if a.resolve() == b.resolve():
        return True
    try:
        return a.exists() and b.exists() and a.samefile(b)
    except OSError:
        return False


def _output_problem(args: argparse.Namespace) -> str | None:
    """Why the outputs asked for cannot be written without harm (None when they can)."""
    outputs = [(option, getattr(args, option)) for option in ("salvage", "video", "plot") if getattr(args, option)]
    for k, (option, out) in enumerate(outputs):
        if _same_file(out, args.log):
            return f"--{option} {out} is the log being read ({args.log}); name a new file"
        if out.is_dir():
            return f"--{option} {out} is an existing folder; name a file (--{option} {out / ('out' + _SUFFIX[option])})"
        for other, earlier in outputs[:k]:
            if _same_file(out, earlier):
                return f"--{option} {out} and --{other} {earlier} are the same file; name two files"
    return None


_SUFFIX = {"salvage": ".mcap", "video": ".mp4", "plot": ".png"}


def main(argv: list[str] | None = None) -> int:
    parser = CommandParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", type=Path, help="an episode's .mcap file")
    parser.add_argument(
        "--video", type=Path, metavar="OUT.mp4", help="write the episode video: camera view beside the top-down map"
    )
    parser.add_argument("--camera-only", action="store_true", help="with --video: the plain camera topic")
    parser.add_argument(
        "--fps",
        type=float,
        help="frames per second of simulated time, played in real time "
        "(default 10; with --camera-only: the log's camera rate)",
    )
    parser.add_argument("--plot", type=Path, metavar="OUT.png", help="write a top-down plot of the episode")
    parser.add_argument("--llm", action="store_true", help="print the LLM's prompts and replies (LLM methods)")
    parser.add_argument(
        "--salvage",
        type=Path,
        metavar="OUT.mcap",
        help="copy the complete messages of a truncated or damaged log into a new, readable file",
    )
    args = parser.parse_args(argv)
    if args.fps is not None and not args.fps > 0:
        parser.error(f"--fps must be positive, got {args.fps}")
    if args.camera_only and not args.video:
        parser.error("--camera-only needs --video OUT.mp4")
    problem = _output_problem(args)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    try:
        if args.salvage:
            kept = salvage(args.log, args.salvage)
            print(f"salvaged {kept} messages into {args.salvage}")
            args.log = args.salvage
        print(format_summary(read_summary(args.log)))
        if args.llm:
            print(format_llm(args.log))
        if args.video:
            write = write_camera_video if args.camera_only else episode_video
            frames = write(args.log, args.video, args.fps)
            print(f"video: {args.video} ({frames} frames)")
        if args.plot:
            plot_episode(args.log, args.plot)
            print(f"plot: {args.plot}")
    except (LogReadError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
