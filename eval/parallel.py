"""Per-home work over worker processes: each worker is set up once (a method, a world), then maps
items. Results do not depend on the worker count: every item draws from its own seeded generator."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from multiprocessing import get_context

_WORKER: dict = {}


def _start(setup: Callable, setup_args: tuple, work: Callable) -> None:
    import torch

    torch.set_num_threads(1)  # workers x one thread each use the cores best
    _WORKER.update(state=setup(*setup_args), work=work)


def _do(item):
    return _WORKER["work"](_WORKER["state"], item)


def parallel_map(work: Callable, items: Iterable, workers: int, setup: Callable, setup_args: tuple = (),
                 ordered: bool = True) -> Iterator:
    """Yield `work(state, item)` for every item, where `state = setup(*setup_args)` once per worker
    (spawned processes; `workers` == 1 runs in this process). `ordered=False` yields results as they
    finish. `work` and `setup` must be module-level functions (they are sent to the workers)."""
    items = list(items)
    if workers > 1:
        with get_context("spawn").Pool(workers, initializer=_start, initargs=(setup, setup_args, work)) as pool:
            yield from (pool.imap(_do, items) if ordered else pool.imap_unordered(_do, items))
    else:
        _start(setup, setup_args, work)
        for item in items:
            yield _do(item)
