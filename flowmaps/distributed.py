"""Data-parallel training over torch.distributed, as torch DDP does it: every rank holds the whole
model, trains on its own shard of the homes, and the gradients are averaged over the ranks before each
optimiser step, so the ranks stay identical and R ranks x batch B train as one rank x batch R B.
Rank 0 alone writes metrics, validations and checkpoints.

    torchrun --nproc-per-node 2 -m flowmaps.train --habit 1 --config cpu     # gloo on CPU
    torchrun --nproc-per-node 4 -m flowmaps.train --habit 1 --config paper --device cuda   # NCCL

Without torchrun's environment (WORLD_SIZE unset) everything is one rank and nothing is initialised.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import torch
import torch.distributed as dist
from torch import nn


@dataclass(frozen=True)
class Ranks:
    rank: int = 0
    world: int = 1

    @property
    def main(self) -> bool:
        return self.rank == 0

    def rng(self, seed) -> np.random.Generator:
        """A data stream's generator: the single-process one (`seed`, an int or a list) on one rank, one of
        each rank's own on several."""
        return np.random.default_rng(seed if self.world == 1 else [*np.atleast_1d(seed).tolist(), self.rank])

    @property
    def shard(self) -> tuple[int, int]:
        """(rank, world): which homes this rank streams (`sim.dataset.stream_samples`)."""
        return self.rank, self.world


SINGLE = Ranks()


def resolve_device(option: str) -> torch.device:
    """`auto`: CUDA when available, else CPU; `cpu`, `cuda`; under torchrun each rank takes its local GPU."""
    if option == "auto":
        option = "cuda" if torch.cuda.is_available() else "cpu"
    if option == "cuda":
        if not torch.cuda.is_available():
            raise ValueError("--device cuda, but torch sees no CUDA device; use --device cpu or auto")
        return torch.device("cuda", int(os.environ.get("LOCAL_RANK", 0)))
    return torch.device(option)


def init_ranks(device: torch.device) -> Ranks:
    """The ranks of a torchrun launch (env:// rendezvous; NCCL on CUDA, gloo on CPU), or SINGLE."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return SINGLE
    if not dist.is_initialized():
        if device.type == "cuda":
            torch.cuda.set_device(device)
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo", init_method="env://")
    return Ranks(dist.get_rank(), dist.get_world_size())


def average_gradients(model: nn.Module, ranks: Ranks) -> None:
    """Every rank's gradients replaced by their mean over the ranks (one all-reduce of one flat buffer;
    a parameter without a gradient counts as zero on that rank)."""
    if ranks.world <= 1:
        return
    parameters = [p for p in model.parameters() if p.requires_grad]
    flat = torch.cat([(p.grad if p.grad is not None else torch.zeros_like(p)).reshape(-1) for p in parameters])
    dist.all_reduce(flat)
    flat /= ranks.world
    offset = 0
    for p in parameters:
        n = p.numel()
        p.grad = flat[offset : offset + n].view_as(p).clone()
        offset += n


def barrier(ranks: Ranks) -> None:
    if ranks.world > 1:
        dist.barrier()


def gather(value, ranks: Ranks) -> list:
    """Every rank's `value` (picklable), on every rank, in rank order."""
    if ranks.world <= 1:
        return [value]
    values = [None] * ranks.world
    dist.all_gather_object(values, value)
    return values
