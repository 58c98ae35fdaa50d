"""A run's output folder, one rule for every command that writes one: a folder that holds another run's
rows is refused unless the run continues it (`--resume`, which refuses when anything that changes rows
differs, naming the first difference) or replaces it (`--overwrite`). `run_episodes` fills a claimed
folder's episodes.jsonl: the episodes not yet in it, over the workers, each row written as it finishes."""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Callable
from pathlib import Path

from sim.dataset import home_path, load_home
from sim.parallel import parallel_map_grouped

import numpy as np
from tqdm import tqdm

from eval.core.records import DEFAULT_SPLIT


class RunError(ValueError):
    """A run that cannot start or go on; the message is one line (the rows written so far stay)."""


# What a run's key holds for the entries a run.json may lack: runs that record no split ran on minival's homes.
KEY_DEFAULTS = {"split": DEFAULT_SPLIT, "seeds": None}


def homes_label(split: str, seeds=None) -> str:
    """The part of a run's default output name that says which homes it ran on: nothing for minival's, "_test"
    for the test split's, and for the homes of a seed file "_seeds" and 8 hex digits of their list's SHA-256,
    so that runs on other homes never share a default output."""
    label = "" if split == DEFAULT_SPLIT else f"_{split}"
    if seeds is not None:
        label += "_seeds" + hashlib.sha256(json.dumps(list(seeds)).encode()).hexdigest()[:8]
    return label


def _episode_row(line: bytes) -> dict:
    row = json.loads(line)
    if not isinstance(row, dict) or "index" not in row:
        raise ValueError("not an episode row")
    return row


def rows_to_resume(out: Path, run_key: dict) -> dict[int, dict]:
    """The finished rows of an earlier run in `out`, by episode index; a ValueError when `out` holds
    another run (another method, habit, seed, split, homes or FlowMaps configuration). A torn last line
    (what a kill or a full disk leaves) is cut off with a warning: its episode runs again."""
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
        else {k: rows[0][k] for k in ("method", "habit", "split") if k in rows[0]}
        if rows
        else {}
    )
    before = {**KEY_DEFAULTS, **before} if before else {}
    differs = [f"{k} {before[k]!r} (asked {run_key[k]!r})" for k in run_key if k in before and before[k] != run_key[k]]
    if differs:
        raise ValueError(
            f"{out} holds another run ({differs[0]}); --resume continues only the same run (method, habit, seed, "
            f"split and homes, checkpoints, search and options that change rows): pick another --out or pass "
            "--overwrite"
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


def claim(out: Path, run_key: dict, resume: bool, overwrite: bool, rows_name: str = "episodes.jsonl") -> dict:
    """The rows a run into `out` starts from: those of the run it continues (`resume`), else none. A folder
    that holds rows is refused (a ValueError in one line) unless `resume` or `overwrite`, which removes
    the earlier run's rows and records first, so nothing of two runs is ever mixed."""
    rows_file = out / rows_name
    held = rows_file.is_file() and rows_file.stat().st_size > 0
    if resume and overwrite:
        raise ValueError("--resume continues a run and --overwrite replaces it: pass one of them")
    if resume:
        return rows_to_resume(out, run_key)
    if held and not overwrite:
        raise ValueError(
            f"{out} holds another run's rows ({rows_name}); pass --resume to continue that run, --overwrite to "
            "replace it, or choose another --out"
        )
    if held:
        for name in (rows_name, "run.json", "summary.json", "table.md"):
            (out / name).unlink(missing_ok=True)
    return {}


def expected_cost(data: Path, group: list) -> float:
    """A home's episodes' relative cost: their number times the home's open floor (its rooms' floor less
    the receptacles' tops), which grows with the paths driven (benchmarks/README.md, "Speed")."""
    home = load_home(home_path(data, group[0].habit, group[0].split, group[0].home_seed)).home
    tops = sum((x1 - x0) * (y1 - y0) for x0, y0, x1, y1, _ in (r.surface for r in home.receptacles))
    return len(group) * (home.area - tops)


def run_episodes(
    work: Callable,
    setup: Callable,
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
    """Every episode not in `done`, home by home over the workers (`work(setup(*setup_args), spec)` is an
    episode's row; with the data set root `data`, the homes expected to take longest first); each row is
    appended to `episodes_file` and flushed as its episode finishes (on Ray, as its home's task finishes,
    with the episode files the worker returned). All rows (done and new), by episode index."""
    by_home: dict[int, list] = {}
    for spec in specs:
        if spec.index not in done:
            by_home.setdefault(spec.home_seed, []).append(spec)
    rows = list(done.values())
    # The homes that take longest first, so that the last ones to run are short and no worker idles long
    # at the end (a home's episodes always run in order on one worker, so the rows are the same).
    groups = sorted(by_home.values(), key=lambda group: -expected_cost(data, group)) if data else list(by_home.values())
    with open(episodes_file, "a") as sink, tqdm(total=len(specs), initial=len(done), desc=desc, unit="episode") as bar:
        for row in parallel_map_grouped(work, groups, workers, setup, setup_args, backend, address):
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
