"""The README's tables on a split, measured table by table: every run, resumable, with its compute recorded.

    python -m eval.results.make --split test --list          # the plan: each run done or to do, with its command
    python -m eval.results.make --split test --habits 2 --tables objnav belief --workers 2
    make results SPLIT=test HABITS="1 2 3" WORKERS=2          # every table, then benchmarks/tables.py --readme

The runs (`eval.results.runs`): the distributional protocol, ObjNav under the paper's search and under the
belief search (lookahead planner), and receptacle accuracy, for each habit and each method of the table that
needs no LLM server (the method registry's tags, `python -m eval.methods --tag objnav --exclude llm`), one
protocol command each, run one after the other with --workers. Each result goes to benchmarks/results/ under
the name the tables read, `_<split>` ending the names of the splits other than minival
(`objnav_habit2_flowmaps_test.json`). A run whose result file is of the same run (method, habit, split, homes,
search, options, the checkpoints it loaded unchanged) is skipped; an ObjNav run that was stopped continues with
`--resume` in its output folder (outputs/results/<split>/<run>/); each command's output goes to
outputs/results/<split>/logs/<run>.log. Each finished run's wall and CPU time (the command and every process
it started) goes to benchmarks/results/make_results_<split>.json, with totals by table and the machine.
"""

from __future__ import annotations

import resource
import subprocess
import sys
import time
from pathlib import Path

from sim.dataset import EVALUATION_SPLITS, HABIT_IDS

from eval.cli import DEFAULT_WORKERS, CommandParser, add_data_option, positive_int
from eval.methods.registry import method_names
from eval.results import runs as runs_module
from eval.results.reap import tree_cpu_s
from eval.results.result_files import RESULTS, TABLES, table_methods
from eval.results.runs import ComputeRecord, Run, Settings, State, short, shown

PROGRESS_S = 60.0  # how often a running command's times so far are written to the compute record


def parse_args(argv=None):
    parser = CommandParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--split",
        choices=EVALUATION_SPLITS,
        default="test",
        help="the homes the tables are measured on (default test, the reported tables; minival: the development split)",
    )
    parser.add_argument("--habits", type=int, nargs="+", choices=HABIT_IDS, default=list(HABIT_IDS), help="default all")
    parser.add_argument(
        "--tables", nargs="+", choices=TABLES, default=list(TABLES), help=f"default all: {' '.join(TABLES)}"
    )
    parser.add_argument(
        "--methods", nargs="+", metavar="METHOD", help="only these methods' runs (default every table's)"
    )
    parser.add_argument(
        "--workers",
        type=positive_int("--workers"),
        default=DEFAULT_WORKERS,
        help=f"the worker processes of each run (default {DEFAULT_WORKERS})",
    )
    parser.add_argument(
        "--homes", type=positive_int("--homes"), metavar="N", help="only the first N homes (a quick look)"
    )
    parser.add_argument(
        "--episodes", type=positive_int("--episodes"), metavar="N", help="only the first N episodes of each ObjNav run"
    )
    add_data_option(parser)
    parser.add_argument(
        "--results",
        type=Path,
        default=RESULTS,
        metavar="DIR",
        help="where the result files go (default benchmarks/results)",
    )
    parser.add_argument(
        "--outputs",
        type=Path,
        default=Path("outputs/results"),
        metavar="DIR",
        help="where the runs' output folders and logs go, under <split>/ (default outputs/results)",
    )
    parser.add_argument(
        "--list", action="store_true", help="print the plan (each run done or to do, its command) and stop"
    )
    return parser.parse_or_exit_code(argv)


def argument_error(args) -> str | None:
    """What is wrong with the options together, in one line; None when they are fine."""
    known = {name for table in TABLES for name in table_methods(table)}
    unknown = [name for name in args.methods or () if name not in known]
    if unknown and unknown[0] in method_names(tag="llm"):
        return f"{unknown[0]} needs an LLM server: run its protocol's command with --llm-url (docs/methods.md)"
    if unknown:
        return f"unknown method {unknown[0]!r} for the tables; choose from {', '.join(sorted(known))}"
    chosen = {name for table in args.tables for name in table_methods(table)}
    if args.methods and not chosen & set(args.methods):
        return f"--methods {' '.join(args.methods)} has no run in --tables {' '.join(args.tables)}"
    if (args.homes or args.episodes) and args.results.resolve() == RESULTS.resolve():
        return "--homes and --episodes make partial runs: give them a --results folder of their own"
    return None


def print_plan(planned: list[tuple[Run, State]], settings: Settings) -> None:
    for table in dict.fromkeys(run.table for run, _ in planned):
        mine = [(run, st) for run, st in planned if run.table == table]
        print(f"{table}: {len(mine)} runs, {sum(st.status == 'done' for _, st in mine)} done")
        for run, st in mine:
            print(f"  {st.status:7} {run.name} -> {short(run.result(settings.results))} ({st.detail})")
            print(f"          {shown(run.command(settings, st.continues))}")


def wait_recording(process: subprocess.Popen, progress, every_s: float = PROGRESS_S) -> int:
    """Wait for `process`, calling progress(wall_s, cpu_s) with its time so far every `every_s` seconds."""
    started = time.perf_counter()
    while True:
        try:
            return process.wait(timeout=every_s)
        except subprocess.TimeoutExpired:
            progress(time.perf_counter() - started, tree_cpu_s(process.pid))


def execute(run: Run, st: State, settings: Settings, record: ComputeRecord, label: str) -> int:
    """Run one command, its output into its log; record its times; write its result. 0, or its exit status."""
    command, log = run.command(settings, st.continues), run.log(settings)
    log.parent.mkdir(parents=True, exist_ok=True)
    print(f"{label} {run.name}: started ({st.detail}; log {short(log)})", flush=True)
    before, started = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
    carried = record.carried(run)

    def progress(wall: float, cpu: float) -> None:  # a killed attempt leaves its times up to the last of these
        record.add(run, command, wall, cpu, False, settings.workers, carried)
        record.write()

    with open(log, "a") as sink:
        sink.write(f"$ {shown(command)}\n")
        sink.flush()
        # through eval.results.reap, which waits for the worker processes too: their CPU time counts
        process = subprocess.Popen(
            [sys.executable, "-m", "eval.results.reap", *command], stdout=sink, stderr=subprocess.STDOUT
        )
        try:
            code = wait_recording(process, progress)
        except KeyboardInterrupt:  # the command got the interrupt too: let it stop, keep its time
            try:
                process.wait(timeout=60)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
            code = None
    after, wall = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter() - started
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    result, problem = None, None
    if code == 0:
        try:
            result = runs_module.finish(run, settings)
        except (OSError, ValueError, KeyError) as exc:  # the command wrote no usable output
            problem = f"its output cannot be read ({exc})"
    record.add(run, command, wall, cpu, result is not None, settings.workers, carried)
    record.write()
    if code is None:
        print(f"{label} {run.name}: interrupted after {wall:.0f} s; run the same command again to go on", flush=True)
        return 130
    if result is None:
        last = next((line for line in reversed(log.read_text().splitlines()) if line.strip()), "")
        problem = problem or f"exit {code}: {last}"
        print(f"{label} {run.name}: failed after {wall:.0f} s ({problem}; log {short(log)})", flush=True)
        return 1
    print(f"{label} {run.name}: finished in {wall:.0f} s, CPU {cpu:.0f} s -> {short(result)}", flush=True)
    return 0


def main(argv=None) -> int:
    args = parse_args(argv)
    if isinstance(args, int):  # --help, or a bad option (one line)
        return args
    error = argument_error(args)
    if error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    settings = Settings(args.results, args.outputs, args.data, args.workers)
    planned = runs_module.plan(args.tables, args.habits, args.methods, args.split, args.homes, args.episodes)
    planned = [(run, runs_module.state(run, settings)) for run in planned]
    todo = [(run, st) for run, st in planned if st.status != "done"]
    record = ComputeRecord(settings.results, args.split)
    print(
        f"{args.split} split, habits {' '.join(map(str, args.habits))}: {len(planned)} runs, "
        f"{len(planned) - len(todo)} done, {len(todo)} to run; compute record {short(record.path)}"
    )
    if args.list:
        print_plan(planned, settings)
        return 0
    for number, (run, st) in enumerate(todo, 1):
        code = execute(run, st, settings, record, f"[{number}/{len(todo)}]")
        if code:
            return code
    tables, total = record.totals()
    for table, spent in {**tables, "in all": total}.items():
        print(f"{table}: {spent['runs']} runs recorded, {spent['wall_s']:.0f} s wall, {spent['cpu_s']:.0f} s CPU")
    return 0


if __name__ == "__main__":
    sys.exit(main())
