"""A run's output folder: the rows an earlier run left in it, for `--resume`."""

from __future__ import annotations

import json
import sys
from pathlib import Path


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
