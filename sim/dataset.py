"""The data set: per habit, train and validation homes with their trajectories, the minival list,
the FreqPrior table, the test homes, and a loader that streams training samples.

    python -m sim.dataset --habit 1 --train 2706 --val 918 [--out data] [--workers 2]
    python -m sim.dataset --habit 1 --split test [--workers 2]     # only the 100 test homes

Layout under `--out` (default `data/`), one compressed NumPy file per home and habit:
    habit<h>/<split>/<seed:07d>.npz   home_json (str), assignment int16 [T, N_obj] (receptacle index),
                                      boxes float32 [T, N_obj, 6], receptacle_boxes float32 [N_rec, 6],
                                      receptacle_classes / object_classes int16, activity int8 [T]
                                      (latent; never shown to a method), habit, seed
    habit<h>/minival.json             the 25 validation seeds every evaluation uses by default
    habit<h>/freq_prior.json          P(receptacle class | object class) over the train split's hours
Train seeds are 0..n-1, validation seeds VAL_SEED_BASE + 0..m-1, test seeds TEST_SEED_BASE + 0..99
(disjoint). The test split's seeds are committed beside this module (splits/test.json), the same 100
homes for every habit; its homes go under habit<h>/test/. A home's trajectory is drawn from numpy's
Generator seeded by (habit, home seed), so any worker count gives the same files. A rerun skips the
files that exist (writes are atomic), so generation resumes after an interruption.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import sys
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from sim import catalog

import numpy as np
from tqdm import tqdm

VAL_SEED_BASE = 1_000_000
TEST_SEED_BASE = 2_000_000
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # fixed member timestamps: same data -> byte-identical files


class DataError(ValueError):
    """A data file that cannot be read; the message names the file and the remedy."""


MINIVAL_SIZE = 25
TEST_SIZE = 100
HABIT_IDS = (1, 2, 3)
# The splits an evaluation runs on: minival (validation homes) and test.
EVALUATION_SPLITS = ("minival", "test")
TEST_SEEDS_FILE = Path(__file__).resolve().parent / "splits" / "test.json"
_SEED_BASES = {"train": 0, "val": VAL_SEED_BASE, "test": TEST_SEED_BASE}
_SEED_ROOMS = {"train": VAL_SEED_BASE, "val": TEST_SEED_BASE - VAL_SEED_BASE}  # seeds before the next base


def split_seeds(split: str, n: int) -> list[int]:
    """The first n seeds of the train, val or test split (each split's seeds lie below the next one's)."""
    if split not in _SEED_BASES:
        raise ValueError(f"unknown split {split!r}; use 'train', 'val' or 'test'")
    if n > _SEED_ROOMS.get(split, n):
        raise ValueError(f"{n} {split} homes would reach the next split's seeds; at most {_SEED_ROOMS[split]}")
    return [_SEED_BASES[split] + k for k in range(n)]


def home_path(root: Path, habit: int, split: str, seed: int) -> Path:
    """A home's file; `split` train, val, test or minival (whose homes are validation homes, under val/)."""
    folder = "val" if split == "minival" else split
    return Path(root) / f"habit{habit}" / folder / f"{seed:07d}.npz"


def trajectory_rng(habit: int, seed: int) -> np.random.Generator:
    return np.random.default_rng([habit, seed])


def home_file(habit: int, seed: int) -> bytes:
    """The stored file of one home and its trajectory under `habit` (a deterministic .npz)."""
    from sim.homes import generate_home
    from sim.trajectory import simulate

    home = generate_home(seed)
    trajectory = simulate(home, habit, trajectory_rng(habit, seed))
    buffer = io.BytesIO()
    save_npz(
        buffer,
        {
            "home_json": np.array(home.to_json()),
            "assignment": trajectory.assignment.astype(np.int16),
            "boxes": trajectory.boxes.astype(np.float32),
            "receptacle_boxes": trajectory.receptacle_boxes.astype(np.float32),
            "receptacle_classes": np.array([catalog.RECEPTACLE_ID[r.cls] for r in home.receptacles], dtype=np.int16),
            "object_classes": np.array([catalog.OBJECT_ID[o.cls] for o in home.objects], dtype=np.int16),
            "activity": trajectory.activity.astype(np.int8),
            "habit": np.int16(habit),
            "seed": np.int64(seed),
        },
    )
    return buffer.getvalue()


def _write_atomic(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + f".tmp{os.getpid()}.npz")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def write_home(root: Path, habit: int, split: str, seed: int) -> Path:
    """Generate one home and its trajectory under `habit`; atomic write, skipped when present."""
    path = home_path(root, habit, split, seed)
    if not path.exists():
        _write_atomic(path, home_file(habit, seed))
    return path


def save_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """np.savez_compressed with fixed member timestamps, so that equal arrays give equal bytes."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, array in arrays.items():
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, np.asanyarray(array), allow_pickle=False)
            info = zipfile.ZipInfo(name + ".npy", date_time=_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            archive.writestr(info, buffer.getvalue())


def _write_job(job) -> int:
    write_home(*job)
    return job[3]


def _no_state():
    return None


def _file_job(state, job) -> tuple[tuple, bytes]:
    """A home's file, made on a worker and returned to the driver (the Ray backend)."""
    _, habit, _, seed = job
    return job, home_file(habit, seed)


@dataclass(frozen=True)
class HomeRecord:
    """One stored home under one habit, loaded."""

    seed: int
    home_json: str
    assignment: np.ndarray
    boxes: np.ndarray
    receptacle_boxes: np.ndarray
    receptacle_classes: np.ndarray
    object_classes: np.ndarray

    @property
    def home(self):
        from sim.homespec import HomeSpec

        return HomeSpec.from_json(self.home_json)


def load_home(path: Path) -> HomeRecord:
    if not Path(path).is_file():
        raise FileNotFoundError(f"{path}: no such data file; generate it with `python -m sim.dataset`")
    try:
        with np.load(path, allow_pickle=False) as f:
            return HomeRecord(
                int(f["seed"]),
                str(f["home_json"]),
                f["assignment"],
                f["boxes"],
                f["receptacle_boxes"],
                f["receptacle_classes"],
                f["object_classes"],
            )
    except (zipfile.BadZipFile, KeyError, ValueError, EOFError, OSError) as exc:
        raise DataError(
            f"{path}: corrupt or truncated data file ({type(exc).__name__}: {exc}); delete it "
            "and rerun `python -m sim.dataset` to regenerate it"
        ) from None


def split_files(root: Path, habit: int, split: str) -> list[Path]:
    folder = Path(root) / f"habit{habit}" / split
    files = sorted(folder.glob("*.npz")) if folder.is_dir() else []
    files = [f for f in files if ".tmp" not in f.name]
    if not files:
        raise FileNotFoundError(
            f"no {split} data for habit {habit} under {root}; run `python -m sim.dataset --habit {habit}` first"
        )
    return files


def freq_prior(root: Path, habit: int) -> np.ndarray:
    """P(receptacle class | object class) [41, 17] from the hours of the train split (rows sum to 1)."""
    counts = np.zeros((len(catalog.OBJECT_CLASSES), len(catalog.RECEPTACLE_CLASSES)))
    for path in split_files(root, habit, "train"):
        record = load_home(path)
        rec_class = record.receptacle_classes[record.assignment]  # [T, N_obj]
        for j, obj_class in enumerate(record.object_classes):
            counts[obj_class] += np.bincount(rec_class[:, j], minlength=counts.shape[1])
    totals = counts.sum(1, keepdims=True)
    return np.divide(counts, totals, out=np.zeros_like(counts), where=totals > 0)


def _json_of(path: Path, remedy: str):
    """The JSON in `path`; a DataError that names the file and `remedy` when it is not readable JSON."""
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: corrupt JSON ({exc}); {remedy}") from None
    except OSError as exc:
        raise DataError(f"{path}: cannot be read ({exc.strerror or exc}); {remedy}") from None


def _read_json(path: Path, habit: int, key: str, remedy: str = ""):
    """`key` of the JSON object in the data set's file `path`; a DataError that names the file and the
    remedy when it is not readable JSON or lacks `key`."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing; run `python -m sim.dataset --habit {habit}`")
    remedy = remedy or f"regenerate it with `python -m sim.dataset --habit {habit}`"
    data = _json_of(path, remedy)
    if not isinstance(data, dict) or key not in data:
        raise DataError(f"{path}: not a data set file (no {key!r} in it); {remedy}")
    return data[key]


def load_freq_prior(root: Path, habit: int) -> np.ndarray:
    path = Path(root) / f"habit{habit}" / "freq_prior.json"
    table = _read_json(path, habit, "table")
    shape = (len(catalog.OBJECT_CLASSES), len(catalog.RECEPTACLE_CLASSES))
    try:
        array = np.array(table, dtype=np.float64)
    except (TypeError, ValueError):
        array = None
    if array is None or array.shape != shape:
        raise DataError(
            f"{path}: 'table' is not a {shape[0]} x {shape[1]} table of numbers; "
            f"regenerate it with `python -m sim.dataset --habit {habit}`"
        )
    return array


def _seed_list(path: Path, seeds, remedy: str) -> list[int]:
    """`seeds` read from `path`, checked: a non-empty list of distinct non-negative integers."""
    if not isinstance(seeds, list) or not seeds or not all(type(seed) is int and seed >= 0 for seed in seeds):
        raise DataError(f"{path}: 'seeds' is not a list of home seeds; {remedy}")
    twice = next((seed for k, seed in enumerate(seeds) if seed in seeds[:k]), None)
    if twice is not None:
        raise DataError(f"{path}: home seed {twice} is listed twice; {remedy}")
    return seeds


def load_seeds(path: Path) -> list[int]:
    """The home seeds of a seed file: a JSON list of seeds, or an object with one under "seeds" (as
    splits/test.json and benchmarks/val100.json are); a DataError in one line that names the file."""
    path = Path(path)
    remedy = 'name a JSON list of home seeds, or an object with the list under "seeds"'
    if not path.is_file():
        raise DataError(f"{path}: no such file; {remedy}")
    data = _json_of(path, remedy)
    return _seed_list(path, data.get("seeds") if isinstance(data, dict) else data, remedy)


def load_minival(root: Path, habit: int) -> list[int]:
    path = Path(root) / f"habit{habit}" / "minival.json"
    remedy = f"delete it (evaluation writes it again) or regenerate it with `python -m sim.dataset --habit {habit}`"
    return _seed_list(path, _read_json(path, habit, "seeds", remedy), remedy)


def minival_ready(root: Path, habit: int) -> bool:
    """Whether a habit's minival list is there (its homes are written before it)."""
    return (Path(root) / f"habit{habit}" / "minival.json").is_file()


def home_split(seed: int) -> str:
    """Which split's seed range `seed` lies in: train, val or test."""
    return "train" if seed < VAL_SEED_BASE else "val" if seed < TEST_SEED_BASE else "test"


def evaluation_seeds(root: Path, habit: int, split: str = "minival", seeds=None) -> list[int]:
    """The homes an evaluation on `split` (minival or test) runs on: `seeds` when given, each a home of the
    split (minival: a validation home; test: one of the test list's), else the split's own list: the habit's
    minival.json (the first MINIVAL_SIZE validation homes while it is not written) or the committed test
    list (TEST_SEEDS_FILE, the same for every habit). A DataError (a ValueError) names a seed off the split."""
    if split not in EVALUATION_SPLITS:
        raise ValueError(f"unknown split {split!r}; use {' or '.join(EVALUATION_SPLITS)}")
    if seeds is None:
        if split == "test":
            return load_seeds(TEST_SEEDS_FILE)
        return load_minival(root, habit) if minival_ready(root, habit) else split_seeds("val", MINIVAL_SIZE)
    test = set(load_seeds(TEST_SEEDS_FILE)) if split == "test" else None
    for seed in seeds:
        if test is not None and seed not in test:
            raise DataError(f"home {seed} is not one of the test split's homes (sim/splits/test.json)")
        if test is None and home_split(seed) != "val":
            raise DataError(
                f"home {seed} is not a validation home (seeds {VAL_SEED_BASE}..{TEST_SEED_BASE - 1}), as the minival "
                f"split's homes are; it is a {home_split(seed)} home"
            )
    return list(seeds)


def missing_homes(root: Path, habit: int, split: str = "minival", seeds=None, homes: int | None = None) -> list[int]:
    """The homes of `evaluation_seeds` (the first `homes` of them) whose files are not written yet."""
    chosen = evaluation_seeds(root, habit, split, seeds)[:homes]
    return [seed for seed in chosen if not home_path(root, habit, split, seed).exists()]


def ensure_split(
    root: Path,
    habit: int,
    split: str = "minival",
    workers: int = 1,
    seeds=None,
    homes: int | None = None,
    backend: str = "local",
    address: str | None = None,
) -> list[int]:
    """The homes of an evaluation on `split` (`evaluation_seeds`; the first `homes` of them when given),
    generating those missing first (a fraction of a second each, on `workers` processes or Ray tasks):
    evaluation runs on a fresh clone without the full data set. The habit's minival.json is written once
    every home of the default minival list is there."""
    chosen = evaluation_seeds(root, habit, split, seeds)[:homes]
    if missing_homes(root, habit, split, seeds, homes):
        homes_of = [(split, seed) for seed in chosen]
        write_homes(root, habit, homes_of, f"habit {habit} {split} homes", workers, backend, address)
    if split == "minival" and seeds is None and not minival_ready(root, habit):
        if chosen == split_seeds("val", MINIVAL_SIZE):
            minival = json.dumps({"habit": habit, "seeds": chosen})
            (Path(root) / f"habit{habit}" / "minival.json").write_text(minival + "\n")
    return chosen


def write_homes(
    root: Path,
    habit: int,
    homes: list[tuple[str, int]],
    desc: str,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
) -> None:
    """Write the missing ones of `homes` ((split, seed) each) with a progress bar over all of them, on
    `workers` processes (sim.parallel), or with `backend="ray"` made by Ray tasks and written here."""
    jobs = [(root, habit, split, seed) for split, seed in homes if not home_path(root, habit, split, seed).exists()]
    with tqdm(total=len(homes), initial=len(homes) - len(jobs), desc=desc, unit="home") as bar:
        if backend == "ray":
            from sim.parallel import parallel_map

            for (_, _, split, seed), data in parallel_map(
                _file_job, jobs, workers, _no_state, backend="ray", address=address, ordered=False
            ):
                _write_atomic(home_path(root, habit, split, seed), data)
                bar.update()
        else:
            _write_homes(jobs, workers, bar)


def _write_homes(jobs: list[tuple], workers: int, bar) -> None:
    """Write the homes of `jobs` ((root, habit, split, seed) each), on `workers` processes (sim.parallel)."""
    if workers > 1 and len(jobs) > 1:
        from sim.parallel import die_with_driver, driver_link, pool_size, worker_context

        size = pool_size(workers, len(jobs))
        with worker_context().Pool(size, initializer=die_with_driver, initargs=(driver_link(),)) as pool:
            for _ in pool.imap_unordered(_write_job, jobs, chunksize=max(1, min(4, len(jobs) // (4 * size)))):
                bar.update()
    else:
        for job in jobs:
            _write_job(job)
            bar.update()


def build(
    root: Path,
    habit: int,
    n_train: int,
    n_val: int,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
) -> None:
    """Generate (or complete) a habit's train and validation homes, then its minival list and FreqPrior
    table. With `backend="ray"` the homes are made by Ray tasks and written here (sim.parallel)."""
    homes = [(split, seed) for split, n in (("train", n_train), ("val", n_val)) for seed in split_seeds(split, n)]
    write_homes(root, habit, homes, f"habit {habit} homes", workers, backend, address)
    folder = Path(root) / f"habit{habit}"
    minival = split_seeds("val", min(MINIVAL_SIZE, n_val))
    (folder / "minival.json").write_text(json.dumps({"habit": habit, "seeds": minival}) + "\n")
    table = freq_prior(root, habit)
    (folder / "freq_prior.json").write_text(
        json.dumps(
            {
                "habit": habit,
                "rows": "object classes (catalog.OBJECT_CLASSES order)",
                "columns": "receptacle classes (catalog.RECEPTACLE_CLASSES order)",
                "train_homes": n_train,
                "table": np.round(table, 6).tolist(),
            }
        )
        + "\n"
    )


@dataclass(frozen=True)
class Sample:
    """One training sample: the scene at tau, a query object and where it is at tau_f."""

    receptacle_boxes: np.ndarray  # [N_rec, 6]
    receptacle_classes: np.ndarray  # [N_rec]
    object_boxes: np.ndarray  # [N_obj, 6] at tau
    object_classes: np.ndarray  # [N_obj]
    tau: int
    query: int  # index into the objects
    tau_f: int
    target_box: np.ndarray  # [6], the query's box at tau_f


def samples_at_one_tau(record: HomeRecord, rng: np.random.Generator, n: int) -> list[Sample]:
    """n samples of one home sharing tau (so one scene): tau uniform in [0, T-2], then for each
    sample its own tau_f uniform in (tau, T-1] and its own uniformly chosen object; so each sample
    has the distribution of n = 1, and the n samples hold the same scene arrays."""
    T = record.assignment.shape[0]
    tau = int(rng.integers(0, T - 1))
    scene_boxes = record.boxes[tau]
    samples = []
    for _ in range(n):
        tau_f = int(rng.integers(tau + 1, T))
        query = int(rng.integers(record.assignment.shape[1]))
        samples.append(
            Sample(
                record.receptacle_boxes,
                record.receptacle_classes,
                scene_boxes,
                record.object_classes,
                tau,
                query,
                tau_f,
                record.boxes[tau_f, query],
            )
        )
    return samples


def stream_samples(
    root: Path,
    habit: int,
    split: str,
    rng: np.random.Generator,
    pool_size: int = 128,
    refresh_every: int = 16,
    queries_per_scene: int = 1,
    shard: tuple[int, int] = (0, 1),
) -> Iterator[Sample]:
    """Endless training samples from a pool of `pool_size` loaded homes; every `refresh_every`
    scenes one home of the pool is swapped for another random file, so memory stays bounded
    (about 250 kB a home) whatever the split's size, and a batch mixes many homes.

    With `queries_per_scene` = Q > 1 the samples come in runs of Q that share one home and one tau
    (`samples_at_one_tau`), so a trainer can encode the scene once for Q queries. `shard` = (k, n):
    only every n-th home file from the k-th (one rank of a data-parallel training)."""
    if queries_per_scene < 1:
        raise ValueError(f"queries_per_scene must be >= 1; got {queries_per_scene}")
    files = split_files(root, habit, split)[shard[0] :: shard[1]]
    if not files:
        raise FileNotFoundError(f"shard {shard[0]} of {shard[1]} of {root} habit {habit} {split} holds no home")
    pool = [load_home(files[int(k)]) for k in rng.integers(len(files), size=min(pool_size, len(files)))]
    while True:
        for _ in range(refresh_every):
            yield from samples_at_one_tau(pool[int(rng.integers(len(pool)))], rng, queries_per_scene)
        pool[int(rng.integers(len(pool)))] = load_home(files[int(rng.integers(len(files)))])


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, not the usage block
        self.exit(2, f"error: {message} (see --help)\n")


def main(argv=None) -> int:
    parser = _Parser(prog="python -m sim.dataset", description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--habit", required=True, help="1, 2, 3 or all")
    parser.add_argument("--train", type=int, help="train homes (default 2706)")
    parser.add_argument("--val", type=int, help="validation homes (default 918)")
    parser.add_argument(
        "--split",
        choices=EVALUATION_SPLITS,
        help="generate only the homes of one evaluation split: minival (the first 25 validation homes) or test "
        f"(the {TEST_SIZE} homes of sim/splits/test.json); default: the train and validation homes, the minival "
        "list and the FreqPrior table",
    )
    parser.add_argument("--out", type=Path, default=Path("data"), help="output folder (default data/)")
    parser.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="local: worker processes here (default); ray: Ray tasks that return the files",
    )
    parser.add_argument(
        "--ray-address",
        help="with --backend ray: the cluster to join (default $RAY_ADDRESS, else a local one of --workers CPUs)",
    )
    args = parser.parse_args(argv)
    habits = HABIT_IDS if args.habit == "all" else None
    if habits is None:
        if args.habit not in {str(h) for h in HABIT_IDS}:
            print(f"error: unknown habit {args.habit!r}; use 1, 2, 3 or all", file=sys.stderr)
            return 2
        habits = (int(args.habit),)
    if args.split and (args.train is not None or args.val is not None):
        print("error: --train and --val size the train and validation splits; drop them with --split", file=sys.stderr)
        return 2
    args.train = 2706 if args.train is None else args.train
    args.val = 918 if args.val is None else args.val
    for option in ("train", "val", "workers"):
        if getattr(args, option) < 1:
            print(f"error: --{option} must be a positive integer, got {getattr(args, option)}", file=sys.stderr)
            return 2
    blocked = next((p for p in (args.out, *args.out.parents) if p.exists() and not p.is_dir()), None)
    if blocked is not None:
        print(f"error: --out {args.out}: {blocked} is a file, not a folder; name a folder", file=sys.stderr)
        return 2
    try:
        for habit in habits:
            if args.split:
                seeds = ensure_split(
                    args.out, habit, args.split, args.workers, backend=args.backend, address=args.ray_address
                )
                folder = home_path(args.out, habit, args.split, seeds[0]).parent
                print(f"habit {habit}: {len(seeds)} {args.split} homes under {folder}")
                continue
            build(args.out, habit, args.train, args.val, args.workers, args.backend, args.ray_address)
            print(f"habit {habit}: {args.train} train + {args.val} val homes under {args.out / f'habit{habit}'}")
    except (ValueError, FileNotFoundError) as exc:  # DataError is a ValueError
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # read-only, disk full: the homes written so far stay, a rerun completes them
        where = f" ({exc.filename})" if exc.filename else ""
        print(f"error: --out {args.out}: cannot write the data set: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
