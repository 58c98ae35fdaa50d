"""Per-home work over worker processes: each worker is set up once (a method, a world, nothing), then
maps items (the evaluations, the data set's homes). Results do not depend on the worker count: every item
draws from its own seeded generator.

Two backends: `local` (processes on this machine, `workers` of them but never more than the items or the
cores, `pool_size`, forked from a server process where the platform has one, else spawned: `worker_context`,
`preload`; a worker ends with its driver, `die_with_driver`) and `ray` (one Ray task
per group or item on a Ray cluster: a local one started for the run with `workers` CPUs, or the
cluster at `address` / RAY_ADDRESS). A Ray task whose worker process dies is retried by Ray; its
results reach the caller only when the task finishes, so nothing is yielded twice."""

from __future__ import annotations

import hashlib
import os
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from multiprocessing import get_all_start_methods, get_context
from pathlib import Path

BACKENDS = ("local", "ray")
TASK_RETRIES = 3  # a Ray task whose worker dies runs again, up to this many times

_WORKER: dict = {}
_UNPACKED: dict[str, Path] = {}  # shipment key -> its local copy, once per worker process


@dataclass(frozen=True)
class Shipped:
    """Files that travel with a run's settings (through Ray's object store, once), so that the workers need
    no shared filesystem: a setup argument that stands for the folder `root` of the driver; a worker gets a
    local copy of these files and the argument becomes its path."""

    root: str
    files: tuple[tuple[str, bytes], ...]  # (path relative to root, content)

    def key(self) -> str:
        digest = hashlib.sha256(self.root.encode())
        for name, data in self.files:
            digest.update(name.encode() + b"\0" + hashlib.sha256(data).digest())
        return digest.hexdigest()[:16]

    def local(self) -> Path:
        key = self.key()
        if key not in _UNPACKED:
            folder = Path(tempfile.mkdtemp(prefix=f"shipped_{key}_"))
            for name, data in self.files:
                (folder / name).parent.mkdir(parents=True, exist_ok=True)
                (folder / name).write_bytes(data)
            _UNPACKED[key] = folder
        return _UNPACKED[key]


def ship(root, paths) -> Shipped:
    """`paths` (files or folders, under `root`) packed for the workers; paths outside `root` are left out."""
    root = Path(root).resolve()
    files = {}
    for path in paths:
        path = Path(path).resolve()
        if not path.exists() or not path.is_relative_to(root):
            continue
        for file in sorted(path.rglob("*")) if path.is_dir() else [path]:
            if file.is_file():
                files[str(file.relative_to(root))] = file.read_bytes()
    return Shipped(str(root), tuple(sorted(files.items())))


def worker_context():
    """How local workers start: forked from multiprocessing's fork server where the platform has one
    (Linux, macOS), else spawned. Both give a worker a fresh process whose state comes from its setup
    alone; the fork server lets `preload` make the imports once instead of in every worker
    (docs/reference/multiprocessing.md)."""
    return get_context("forkserver" if "forkserver" in get_all_start_methods() else "spawn")


def preload(modules: Iterable[str]) -> None:
    """Start the fork server now, importing `modules` and the main script there, so that the local
    workers forked from it later start without importing them, and the imports run beside the caller's
    own start-up instead of after it. Call it before the first local workers start (a running server
    keeps what it imported, and the workers get the environment variables it started with); nothing
    where workers are spawned (Windows)."""
    if worker_context().get_start_method() != "forkserver":
        return
    from multiprocessing import forkserver

    forkserver.set_forkserver_preload(["__main__", *modules])
    forkserver.ensure_running()


def pool_size(workers: int, jobs: int) -> int:
    """How many local worker processes a pool of `workers` gets for `jobs` items or groups: never more
    than there are jobs or cores (`--workers 999` on two homes starts two processes, not 999)."""
    return max(1, min(workers, jobs, os.cpu_count() or 1))


_DRIVER_LINK: dict = {}  # this process's pid -> (reader, writer) of the pipe its workers watch


def driver_link():
    """The end of a pipe that this (driver) process holds open as long as it lives; give it to a worker's
    `die_with_driver`. Neither the fork server nor a worker holds the other end, so it reads end-of-file
    as soon as the driver is gone, even killed with SIGKILL. (The fork server itself is no signal: every
    worker holds the pipe that keeps it alive, so it outlives the driver as long as they do.)"""
    pid = os.getpid()
    if pid not in _DRIVER_LINK:
        _DRIVER_LINK.clear()  # a forked child's copy of its parent's pipe is not its own
        _DRIVER_LINK[pid] = worker_context().Pipe(duplex=False)
    return _DRIVER_LINK[pid][0]


def die_with_driver(link) -> None:
    """In a worker: end this process (at once, os._exit) when the driver that holds `link`'s other end is
    gone, so that a killed driver leaves no worker behind, busy or idle."""

    def watch() -> None:
        try:
            link.recv()
        except (EOFError, OSError):
            pass
        os._exit(1)

    threading.Thread(target=watch, name="die_with_driver", daemon=True).start()


def _unpacked(value):
    """A setup argument with every `Shipped` in it (or in a list or tuple) replaced by its local copy."""
    if isinstance(value, Shipped):
        return value.local()
    if isinstance(value, (list, tuple)):
        return type(value)(_unpacked(v) for v in value)
    return value


def _start(setup: Callable, setup_args: tuple, work: Callable) -> None:
    try:
        import torch

        torch.set_num_threads(1)  # workers x one thread each use the cores best
    except ImportError:
        pass
    _WORKER.update(state=setup(*(_unpacked(arg) for arg in setup_args)), work=work)


def _start_local(link, setup: Callable, setup_args: tuple, work: Callable) -> None:
    die_with_driver(link)
    _start(setup, setup_args, work)


def _do(item):
    return _WORKER["work"](_WORKER["state"], item)


def _run_group(setup: Callable, setup_args: tuple, work: Callable, items: list) -> list:
    _start(setup, setup_args, work)
    return [_do(item) for item in items]


def _ray(workers: int, address: str | None):
    """Ray, connected: to `address` (or RAY_ADDRESS) when given, else to a local cluster of `workers` CPUs
    (at most this machine's cores)."""
    import ray

    if not ray.is_initialized():
        address = address or os.environ.get("RAY_ADDRESS")
        options = {} if address else {"num_cpus": max(1, min(workers, os.cpu_count() or 1))}
        ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False, **options)
    return ray


def _ray_tasks(
    groups: list[list],
    workers: int,
    setup: Callable,
    setup_args: tuple,
    work: Callable,
    address: str | None,
    ordered: bool,
) -> Iterator[list]:
    """One Ray task per group; yields each group's results (in `groups` order, or as tasks finish)."""
    ray = _ray(workers, address)
    remote = ray.remote(num_cpus=1, max_retries=TASK_RETRIES, retry_exceptions=False)(_run_group)
    shared = ray.put(setup_args)  # one copy in the object store, whatever the number of tasks
    refs = [remote.remote(setup, shared, work, group) for group in groups]
    if ordered:
        for ref in refs:
            yield ray.get(ref)
        return
    while refs:
        done, refs = ray.wait(refs, num_returns=1)
        yield ray.get(done[0])


def parallel_map(
    work: Callable,
    items: Iterable,
    workers: int,
    setup: Callable,
    setup_args: tuple = (),
    ordered: bool = True,
    backend: str = "local",
    address: str | None = None,
) -> Iterator:
    """Yield `work(state, item)` for every item, where `state = setup(*setup_args)` once per worker
    (local worker processes, `worker_context`; `workers` == 1 runs in this process; with `backend="ray"`, once
    per item's task).
    `ordered=False` yields results as they finish. `work` and `setup` must be module-level functions
    (they are sent to the workers)."""
    items = list(items)
    if backend == "ray":
        for results in _ray_tasks([[item] for item in items], workers, setup, setup_args, work, address, ordered):
            yield from results
        return
    if workers > 1:
        size = pool_size(workers, len(items))
        with worker_context().Pool(
            size, initializer=_start_local, initargs=(driver_link(), setup, setup_args, work)
        ) as pool:
            yield from (pool.imap(_do, items) if ordered else pool.imap_unordered(_do, items))
    else:
        _start(setup, setup_args, work)
        for item in items:
            yield _do(item)


def parallel_map_grouped(
    work: Callable,
    groups: Iterable[Iterable],
    workers: int,
    setup: Callable,
    setup_args: tuple = (),
    backend: str = "local",
    address: str | None = None,
) -> Iterator:
    """Yield `work(state, item)` for every item of every group as each finishes. A group's items run in
    one worker, one at a time and in order, so the worker can keep what they share (a home's world);
    a free worker takes the next group. Locally each result reaches the caller as soon as it exists, so
    the caller can write it at once; on Ray a group is one task and its results come when it finishes."""
    groups = [list(group) for group in groups]
    groups = [group for group in groups if group]
    if backend == "ray":
        for results in _ray_tasks(groups, workers, setup, setup_args, work, address, ordered=False):
            yield from results
        return
    if workers <= 1 or len(groups) <= 1:
        _start(setup, setup_args, work)
        for group in groups:
            for item in group:
                yield _do(item)
        return
    context = worker_context()
    executors = [
        ProcessPoolExecutor(
            1, mp_context=context, initializer=_start_local, initargs=(driver_link(), setup, setup_args, work)
        )
        for _ in range(pool_size(workers, len(groups)))
    ]
    waiting = iter(groups)
    running: dict = {}  # future -> (executor index, the rest of its group)

    def submit(k: int, rest: Iterator) -> None:
        item = next(rest, None)
        if item is None:
            group = next(waiting, None)
            if group is None:
                return
            rest = iter(group)
            item = next(rest)
        running[executors[k].submit(_do, item)] = (k, rest)

    try:
        for k in range(len(executors)):
            submit(k, iter(()))
        while running:
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in finished:
                k, rest = running.pop(future)
                result = future.result()
                submit(k, rest)  # keep the worker busy before handing the result over
                yield result
    finally:
        for executor in executors:
            executor.shutdown(wait=True, cancel_futures=True)
