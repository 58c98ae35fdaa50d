"""What a result was made from: the checkpoints a run loaded (path, content hash, configuration,
training step), the code version, the options and the machine (CPU model, library versions: physics and
sampling agree to the last bit on one machine, not between CPUs). `run.json`, `summary.json` and every
MCAP log carry it, so a number can always be traced to the model behind it."""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import subprocess
from importlib import metadata
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[2]
# The packages whose versions a result depends on (physics, sampling, clustering, data generation,
# rendering, the environments); constraints.txt pins each of them.
MEASURED_STACK = (
    "mujoco",
    "dm-control",
    "torch",
    "numpy",
    "scipy",
    "scikit-learn",
    "scikit-image",
    "numba",
    "opencv-python-headless",
    "dm-env",
    "gymnasium",
)


def content_hash(path: Path) -> str:
    """SHA-256 over a file, or over a folder's files (sorted by name, each name then its bytes)."""
    path = Path(path)
    digest = hashlib.sha256()
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    for file in files:
        digest.update(file.relative_to(path).as_posix().encode() if file != path else b"")
        digest.update(file.read_bytes())
    return digest.hexdigest()


def checkpoint_record(path: Path) -> dict:
    """A checkpoint folder (checkpoint.json beside its tensors) or a single file (a prior's table)."""
    path = Path(path)
    record = {"path": str(path), "sha256": content_hash(path)}
    metadata = path / "checkpoint.json"
    if metadata.is_file():
        stored = json.loads(metadata.read_text())
        record.update(config=stored.get("config", {}).get("name"), step=stored.get("step"))
    return record


def describe(record: dict) -> str:
    """One line for the console: path, configuration, step and the hash's first 12 digits."""
    parts = [
        f"config {record['config']}" if record.get("config") else None,
        f"step {record['step']}" if record.get("step") is not None else None,
        f"sha256 {record['sha256'][:12]}",
    ]
    return f"{record['path']} ({', '.join(p for p in parts if p)})"


def code_version() -> dict:
    """The git commit of the code and whether the working tree had changes; None fields outside git."""

    def git(*args: str) -> str | None:
        try:
            run = subprocess.run(["git", *args], cwd=REPOSITORY, capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return run.stdout.strip() if run.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--untracked-files=no") if commit else None
    return {"git_commit": commit, "dirty": None if status is None else bool(status)}


def cpu_model() -> str:
    """The CPU's model name (Linux: /proc/cpuinfo; else the platform's name for it)."""
    try:
        return next(
            line.split(":", 1)[1].strip()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("model name")
        )
    except (OSError, StopIteration):
        return platform.processor() or platform.machine()


def machine() -> dict:
    """The CPU model (`cpu_model`), its core count, Python and the versions of the libraries whose
    arithmetic the results depend on."""
    versions = {}
    for package in MEASURED_STACK:
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "python": platform.python_version(), **versions}


def stamp() -> dict:
    """What a benchmark's result file records of where it was measured: the code version and the machine."""
    return {"code": code_version(), "machine": machine()}


def write_result(path: Path, result: dict, *, one_line: tuple[str, ...] = ()) -> Path:
    """Write a benchmark's result as JSON (indent 1, a final newline), with `stamp()` under the key
    "stamp" (beside whatever the result holds, a run's own "provenance" included); the folder is made
    if missing, and the file replaced whole (written beside it, then renamed), so a reader never sees half
    of it. Each key in `one_line` holds a dict whose entries are written one a line (long per-episode
    lists stay readable). Returns the path."""
    path = Path(path)
    result = {**result, "stamp": stamp()}
    text = json.dumps({k: None if k in one_line else v for k, v in result.items()}, indent=1)
    for key in one_line:
        entries = ",\n  ".join(f"{json.dumps(k)}: {json.dumps(v)}" for k, v in result[key].items())
        text = text.replace(f"{json.dumps(key)}: null", f"{json.dumps(key)}: {{\n  {entries}\n }}", 1)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.partial")
    partial.write_text(text + "\n")
    os.replace(partial, path)
    return path


def options(args: argparse.Namespace) -> dict:
    """Every command-line option, paths as strings."""

    def plain(value):
        if isinstance(value, Path):
            return str(value)
        if isinstance(value, (list, tuple)):
            return [plain(v) for v in value]
        return value

    return {key: plain(value) for key, value in sorted(vars(args).items())}


def provenance(args: argparse.Namespace, checkpoints: list[Path]) -> dict:
    return {
        "checkpoints": [checkpoint_record(p) for p in checkpoints],
        "code": code_version(),
        "options": options(args),
        "machine": machine(),
    }


def shipped_inputs(data: Path, habit: int, split: str, homes, checkpoints, loaded) -> tuple:
    """What Ray workers read, packed to travel with the run's settings (`sim.parallel.ship`): the data set's
    files of the homes the run uses (`homes`, seeds of `split`), the habit's FreqPrior table and, on minival,
    its minival list; and under each checkpoint root the files the methods loaded (`loaded`, their
    `checkpoints`). Returns (data, [checkpoint roots]) to pass in place of the paths."""
    from sim.dataset import home_path
    from sim.parallel import ship

    folder = Path(data) / f"habit{habit}"
    wanted = [folder / "freq_prior.json", *([folder / "minival.json"] if split == "minival" else [])]
    wanted += [home_path(data, habit, split, seed) for seed in homes]
    roots = [checkpoints] if isinstance(checkpoints, (str, Path)) else list(checkpoints)
    return ship(data, wanted), [ship(root, loaded) for root in roots]
