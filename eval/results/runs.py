"""The runs behind the README's tables on a split: one per table, habit and method, each a protocol command
whose result goes to benchmarks/results/ under the name the tables read (`eval.results.result_files`).
A run is done when its result file is of the same run (`recorded_key` against `Run.key`: method, habit,
split, homes, episodes, search, seed, FlowMaps options, and the checkpoints it loaded unchanged); an ObjNav
run whose output folder holds rows of the same run continues there (`--resume`); the others are to do.
`ComputeRecord` keeps each finished run's wall and CPU time, by table, in make_results_<split>.json."""

from __future__ import annotations

import dataclasses
import fcntl
import functools
import json
import os
import re
import shlex
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from eval.cli import FlowMapsOptions
from eval.core.metrics import per_episode_record
from eval.core.provenance import content_hash, cpu_model, write_result
from eval.core.records import DEFAULT_SPLIT, split_of
from eval.env.belief_search import POINT_MISS, SPREAD
from eval.results import result_files
from eval.results.result_files import BELIEF_PLANNER, SPLIT_HOMES, table_methods

# The protocol command of each table, run as a module.
COMMANDS = {
    "distributional": "eval.distributional",
    "objnav": "eval.objnav",
    "belief": "eval.objnav",
    "receptacle": "eval.receptacle_accuracy",
}
FLOWMAPS_DEFAULTS = dataclasses.asdict(FlowMapsOptions())
RULE_DEFAULTS = {"point_miss": POINT_MISS, "spread": SPREAD}  # the belief search's evidence rule in use


@dataclass(frozen=True)
class Settings:
    """Where a plan's runs read and write: the result files, the protocols' output folders (one per split
    under `outputs`), the data set root, and the workers each run gets."""

    results: Path = result_files.RESULTS
    outputs: Path = Path("outputs/results")
    data: Path = Path("data")
    workers: int = 2


@dataclass(frozen=True)
class Run:
    """One run of a table: `table` (result_files.TABLES) of `method` on `habit`'s homes of `split`; `homes`
    and `episodes` (ObjNav only) make a partial run (a quick look), None a full one."""

    table: str
    habit: int
    method: str
    split: str = DEFAULT_SPLIT
    homes: int | None = None
    episodes: int | None = None

    @property
    def name(self) -> str:
        return f"{self.table} habit {self.habit} {self.method}"

    @property
    def stem(self) -> str:
        """The run's output folder's name (and its log's, and its entry's in the compute record)."""
        kind = {"belief": f"objnav_belief_{BELIEF_PLANNER}", "receptacle": "receptacle_accuracy"}
        return f"{kind.get(self.table, self.table)}_habit{self.habit}_{self.method}"

    def result(self, results: Path) -> Path:
        if self.table == "distributional":
            return result_files.distributional(results, self.habit, self.split)
        if self.table == "objnav":
            return result_files.objnav(results, self.habit, self.method, self.split)
        if self.table == "belief":
            return result_files.belief(results, BELIEF_PLANNER, self.habit, self.method, self.split)
        return result_files.receptacle(results, self.habit, self.method, self.split)

    def out(self, settings: Settings) -> Path:
        return settings.outputs / self.split / self.stem

    def log(self, settings: Settings) -> Path:
        return settings.outputs / self.split / "logs" / f"{self.stem}.log"

    def key(self) -> dict:
        """What a result must record to be this run's (`recorded_key` reads it back)."""
        return run_key(
            self.method,
            self.habit,
            self.split,
            homes=self.homes,
            episodes=self.episodes,
            search={"objnav": "paper", "belief": "belief"}.get(self.table),
            planner=BELIEF_PLANNER if self.table == "belief" else None,
        )

    def command(self, settings: Settings, continues: str | None = None) -> list[str]:
        """The protocol command of the run; `continues`: "--resume" into its output folder, or "--overwrite"
        to replace the other run there."""
        command = [sys.executable, "-m", COMMANDS[self.table], "--habit", str(self.habit)]
        command += ["--methods" if self.table == "distributional" else "--method", self.method]
        command += ["--split", self.split, "--workers", str(settings.workers), "--data", str(settings.data)]
        command += ["--homes", str(self.homes)] if self.homes else []
        if self.table == "receptacle":  # the command writes its result file itself
            return command + ["--out", str(short(self.result(settings.results)))]
        if self.table == "distributional":  # no resume: a run starts over
            return command + ["--out", str(self.out(settings)), "--overwrite"]
        command += ["--episodes", str(self.episodes)] if self.episodes else []
        command += ["--search", "belief", "--planner", BELIEF_PLANNER] if self.table == "belief" else []
        # MCAP logs for FlowMaps' paper-protocol runs only; the rows are the same without (benchmarks/README.md)
        command += [] if (self.table, self.method) == ("objnav", "flowmaps") else ["--no-mcap"]
        return command + ["--out", str(self.out(settings))] + ([continues] if continues else [])


def short(path: Path) -> Path:
    """`path` relative to the working folder where it lies inside it."""
    try:
        return Path(path).resolve().relative_to(Path.cwd())
    except ValueError:
        return Path(path)


def shown(command: list[str]) -> str:
    """A command as the user would type it."""
    return shlex.join(["python", *command[1:]] if command[0] == sys.executable else command)


def plan(
    tables, habits, methods=None, split: str = DEFAULT_SPLIT, homes: int | None = None, episodes: int | None = None
) -> list[Run]:
    """Every run of `tables` on `habits`, table by table, of the tables' methods (`table_methods`), or of
    those among `methods`."""
    return [
        Run(table, habit, method, split, homes, episodes if table in ("objnav", "belief") else None)
        for table in tables
        for habit in habits
        for method in table_methods(table)
        if methods is None or method in methods
    ]


def full_as_none(homes: int | None, split: str) -> int | None:
    """A run's --homes as its key holds it: None for every home of the split."""
    return None if homes is None or homes >= SPLIT_HOMES.get(split, homes + 1) else homes


def run_key(
    method,
    habit,
    split,
    *,
    seeds=None,
    homes=None,
    episodes=None,
    search=None,
    planner=None,
    rule=None,
    seed=0,
    flowmaps=None,
) -> dict:
    """What tells two runs of a table apart: a run's own (`Run.key`) or a result's (`recorded_key`). `homes`:
    the --homes of the run; `flowmaps`: its FlowMaps options, each the default where missing or None."""
    flowmaps = flowmaps or {}
    return {
        "method": method,
        "habit": habit,
        "split": split,
        "seeds": seeds,
        "homes": full_as_none(homes, split),
        "episodes": episodes,
        "search": search,
        "planner": planner,
        "trial rule": rule or {},
        "seed": seed,
        **{name: flowmaps.get(name) or default for name, default in FLOWMAPS_DEFAULTS.items()},
    }


def _objnav_key(record: dict) -> dict:
    """The key of an ObjNav run's summary.json (or of its run.json's configuration, given as both)."""
    options = (record.get("provenance") or {}).get("options") or {}
    split, search = split_of(record), record.get("search", "paper")
    return run_key(
        record.get("method"),
        record.get("habit"),
        split,
        seeds=record.get("seeds"),
        homes=options.get("homes"),
        episodes=options.get("episodes"),
        search=search,
        planner=record.get("planner", BELIEF_PLANNER) if search == "belief" else None,
        rule={k: record[k] for k, v in RULE_DEFAULTS.items() if record.get(k, v) != v},
        seed=record.get("seed", 0),
        flowmaps=record,
    )


def _distributional_key(entry: dict, method: str, habit: int) -> dict | None:
    """The key of `method`'s run on `habit` in a distributional summary (a whole run's, or one method's run
    as the habit's result file keeps it under "runs"); None when it holds none."""
    config = entry.get("config") or {}
    if method not in config.get("methods", [method]) or habit not in entry.get("habits", config.get("habits", [])):
        return None
    homes = config["homes"] if "homes" in config else entry.get("homes")  # the option, else the count of a full run
    return run_key(
        method,
        habit,
        split_of(entry),
        seeds=config.get("seeds"),
        homes=homes,
        seed=entry.get("seed", 0),
        flowmaps=entry,
    )


def _receptacle_key(record: dict) -> dict:
    config = record.get("run_config") or record.get("options") or {}
    return run_key(
        record.get("method"),
        record.get("habit"),
        split_of(record),
        seeds=config.get("seeds"),
        homes=config.get("homes"),
    )


def _read(path: Path) -> dict | None:
    """A result file's record; None where there is none or it cannot be read (its run is then to do)."""
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None


def recorded_key(run: Run, results: Path) -> tuple[dict, list[dict], Path] | None:
    """The key of the result of `run`'s table, habit and method, the checkpoint records of what that result
    loaded (None for an ObjNav result that records no provenance), and the file that holds it; None when
    there is none (no file, or none of this method)."""
    path = run.result(results)
    if run.table == "distributional":
        for source in (path, result_files.distributional_all(results, run.split)):
            record = _read(source) or {}
            entry = record.get("runs", {}).get(run.method, record)
            key = _distributional_key(entry, run.method, run.habit) if run.method in record.get("methods", {}) else None
            if key is not None:
                return key, (entry.get("provenance") or {}).get("checkpoints", []), source
        return None
    record = _read(path)
    if record is None:
        return None
    if run.table == "receptacle":
        return _receptacle_key(record), record.get("loaded", []), path
    provenance = record.get("provenance")
    return _objnav_key(record), None if provenance is None else provenance.get("checkpoints", []), path


@functools.cache
def _hash(path: Path, fingerprint: tuple) -> str:
    """`content_hash` of `path`, once a process while its files' sizes and times (`fingerprint`) stay."""
    return content_hash(path)


def _fingerprint(path: Path) -> tuple:
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    return tuple((str(f), f.stat().st_size, f.stat().st_mtime_ns) for f in files)


def changed_input(checkpoints: list[dict], habit: int | None = None) -> str | None:
    """The first checkpoint (or table) a result loaded whose content differs now; None when none does. A
    recorded path that is not there (another machine's) is not compared, nor, given the run's `habit`, one of
    another habit (<root>/habit<k>/...: a run of several habits loaded them all, and one habit's result does
    not depend on another's models)."""
    for record in checkpoints:
        path = Path(record.get("path", "")).resolve()
        habits = {part for part in Path(record.get("path", "")).parts if re.fullmatch(r"habit\d+", part)}
        if habit is not None and habits and f"habit{habit}" not in habits:
            continue
        if record.get("sha256") and path.exists() and _hash(path, _fingerprint(path)) != record["sha256"]:
            return record["path"]
    return None


def difference(recorded: dict, wanted: dict) -> str | None:
    """The first entry of a run's key that differs, in words ("homes all (asked 2)"); None when none does."""

    def words(name: str, value) -> str:
        return "all" if name == "homes" and value is None else str(value)

    for name, value in wanted.items():
        if recorded.get(name) != value:
            return f"{name} {words(name, recorded.get(name))} (asked {words(name, value)})"
    return None


@dataclass(frozen=True)
class State:
    """Where a run stands: "done", "resume" (its output folder holds rows of it) or "to do"; `detail` says why
    in a few words; `continues` the option its command then takes (--resume, --overwrite, or None)."""

    status: str
    detail: str = ""
    continues: str | None = None


def state(run: Run, settings: Settings) -> State:
    """Whether `run` is done, continues in its output folder, or is to do."""
    found = recorded_key(run, settings.results)
    if found is not None:
        key, loaded, source = found
        why = difference(key, run.key())
        if loaded is None and not why:  # an older result: what it loaded, and on which release, is unknown
            why = "it records no provenance (the checkpoints it loaded and the MuJoCo release are unknown)"
        changed = None if why or loaded is None else changed_input(loaded, run.habit)
        if not why and not changed:
            return State("done", f"in {source.name}")
        why = why or f"{changed} changed since"
        detail = f"its result is of another run: {why}"
    else:
        detail = "no result yet"
    if run.table not in ("objnav", "belief"):
        return State("to do", detail)
    return _folder_state(run, settings, detail)


def _folder_state(run: Run, settings: Settings, detail: str) -> State:
    """An ObjNav run's state from its output folder: rows of the same run are continued, another run's replaced."""
    out = run.out(settings)
    rows_file, run_file = out / "episodes.jsonl", out / "run.json"
    if not rows_file.is_file() or rows_file.stat().st_size == 0:
        return State("to do", detail)
    rows = sum(1 for line in rows_file.read_bytes().splitlines() if line.strip())
    try:
        held = json.loads(run_file.read_text())
    except (OSError, ValueError):
        return State("to do", f"{detail}; {out} holds rows of an unknown run, replaced", "--overwrite")
    config = held.get("config", {})
    record = {**config, "provenance": {"options": config}}  # run.json's config has a record's fields
    why = difference({**_objnav_key(record), "episodes": run.key()["episodes"]}, run.key())
    changed = None if why else changed_input((held.get("provenance") or {}).get("checkpoints", []), run.habit)
    why = why or (changed and f"{changed} changed since")
    if why:
        return State("to do", f"{detail}; {out} holds another run ({why}), replaced", "--overwrite")
    return State("resume", f"{rows} episodes in {out}", "--resume")


def write_objnav_result(target: Path, run: Path) -> Path:
    """An ObjNav run's result file: its summary.json, one key a line, with its per-episode record
    (`per_episode_record`: found depth and SPL at the find, for paired comparisons), one line a list."""
    rows = [json.loads(line) for line in (run / "episodes.jsonl").read_text().splitlines() if line.strip()]
    return write_result(
        target,
        {**json.loads((run / "summary.json").read_text()), "per_episode": per_episode_record(rows)},
        one_line=("per_episode",),
    )


# The per-object values a distributional result file keeps of each method, for paired comparisons.
PER_OBJECT = ("minFDE", "LogLoss")


def per_object_record(rows: list[dict]) -> dict:
    """A distributional run's objects (rows.jsonl of one method and habit) as what pairs them with another
    run's (eval.core.comparison.object_run): in row order each object's home and name, and its `PER_OBJECT`
    values (5 decimals) where every row has them."""
    record = {"home": [r["home"] for r in rows], "object": [r["object"] for r in rows]}
    return record | {c: [round(r[c], 5) for r in rows] for c in PER_OBJECT if all(c in r for r in rows)}


def add_distributional_result(target: Path, run: Path, method: str, habit: int) -> Path:
    """Add `method`'s run of the distributional protocol on `habit` (its output folder `run`) to the habit's
    result file: its means under "methods" (in the table's order), the rest of its summary under "runs", its
    objects under "per_object" (`per_object_record`, one line a method)."""
    summary = json.loads((run / "summary.json").read_text())
    held = json.loads(target.read_text()) if target.is_file() else {}
    methods = {**held.get("methods", {}), method: summary["methods"][method]}
    runs = {**held.get("runs", {}), method: {k: v for k, v in summary.items() if k != "methods"}}
    rows = [json.loads(line) for line in (run / "rows.jsonl").read_text().splitlines() if line.strip()]
    rows = [r for r in rows if r["method"] == method and r["habit"] == habit]
    per_object = {**held.get("per_object", {}), **({method: per_object_record(rows)} if rows else {})}
    order = {name: i for i, name in enumerate(table_methods("distributional"))}

    def ordered(entries: dict) -> dict:
        return dict(sorted(entries.items(), key=lambda item: order.get(item[0], len(order))))

    record = {"habits": [habit], "split": summary.get("split", DEFAULT_SPLIT), "methods": ordered(methods)}
    extra = {"per_object": ordered(per_object)} if per_object else {}
    return write_result(target, {**record, "runs": ordered(runs), **extra}, one_line=tuple(extra))


def finish(run: Run, settings: Settings) -> Path:
    """Write a finished run's result file from its output folder (receptacle accuracy wrote its own)."""
    target, out = run.result(settings.results), run.out(settings)
    if run.table == "distributional":
        return add_distributional_result(target, out, run.method, run.habit)
    if run.table in ("objnav", "belief"):
        write_objnav_result(target, out)
        if run.table == "objnav" and (out / "failures.png").is_file() and run.method == "flowmaps":
            shutil.copyfile(
                out / "failures.png", result_files.failures_figure(settings.results, run.habit, run.method, run.split)
            )
    return target


class ComputeRecord:
    """make_results_<split>.json: each run's wall and CPU time (its command and every process it started),
    summed by table and in all over the finished runs, with the machine's stamp; written whole after each run.
    Two `make results` of one split may run at once (other habits): each write takes the file's lock and
    merges this record's runs into those the file holds, so neither loses the other's."""

    def __init__(self, results: Path, split: str):
        self.path = results / f"make_results_{split}.json"
        held = _read(self.path) or {}
        self.split, self.runs = split, held.get("runs", {})
        self._mine: set[str] = set()  # the runs this record added, which its writes merge in

    def carried(self, run: Run) -> tuple[float, float, int]:
        """(wall_s, cpu_s, attempts) of `run`'s earlier unfinished attempts, which the next attempt adds to."""
        before = self.runs.get(run.stem, {})
        if before.get("finished", True):
            return 0.0, 0.0, 0
        return before.get("wall_s", 0.0), before.get("cpu_s", 0.0), before.get("attempts", 0)

    def add(
        self,
        run: Run,
        command: list[str],
        wall_s: float,
        cpu_s: float,
        finished: bool,
        workers: int,
        carried: tuple[float, float, int] | None = None,
    ) -> None:
        """Record an attempt at `run`: an unfinished entry (an interrupted attempt) adds its times to the next.
        `carried` is what the earlier attempts spent (`carried(run)` taken when this attempt began), for an
        attempt recorded while it runs; by default the entry held now."""
        carried_wall, carried_cpu, attempts = self.carried(run) if carried is None else carried
        self._mine.add(run.stem)
        self.runs[run.stem] = {
            "table": run.table,
            "habit": run.habit,
            "method": run.method,
            "homes": run.homes,
            "episodes": run.episodes,
            "workers": workers,
            "wall_s": round(wall_s + carried_wall, 1),
            "cpu_s": round(cpu_s + carried_cpu, 1),
            "attempts": 1 + attempts,
            "finished": finished,
            "date": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "cpu": cpu_model(),
            "cores": os.cpu_count(),
            "command": shown(command),
        }

    def totals(self) -> tuple[dict, dict]:
        """(per table, in all): runs, wall_s and cpu_s of the finished runs."""
        tables: dict[str, dict] = {}
        for entry in (e for e in self.runs.values() if e["finished"]):
            total = tables.setdefault(entry["table"], {"runs": 0, "wall_s": 0.0, "cpu_s": 0.0})
            total["runs"] += 1
            total["wall_s"] = round(total["wall_s"] + entry["wall_s"], 1)
            total["cpu_s"] = round(total["cpu_s"] + entry["cpu_s"], 1)
        every = {k: round(sum(t[k] for t in tables.values()), 1) for k in ("wall_s", "cpu_s")}
        return tables, {"runs": sum(t["runs"] for t in tables.values()), **every}

    def write(self) -> Path:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path.with_name(f".{self.path.name}.lock"), "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            held = (_read(self.path) or {}).get("runs", {})
            self.runs = {**held, **{stem: self.runs[stem] for stem in self._mine}}
            tables, total = self.totals()
            return write_result(self.path, {"split": self.split, "tables": tables, "total": total, "runs": self.runs})
