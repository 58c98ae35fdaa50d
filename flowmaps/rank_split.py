"""Data-parallel training splits a batch over ranks and changes nothing else: `flowmaps.train`'s loop
on a deterministic regression, so that the only difference between two runs is how each step's batch
is split. Rank r of R takes rows [r B, (r + 1) B) of step s's 2B-row batch; one rank takes all of them.

    python -m flowmaps.rank_split OUT                              # one process, batch 16
    python -m torch.distributed.run --nproc-per-node 2 -m flowmaps.rank_split OUT   # 2 ranks x 8

Writes OUT/params.pt (the fitted parameters, from the main rank) beside the loop's checkpoints and
metrics; the two runs' parameters agree to rounding (tests/flowmaps/test_distributed.py,
benchmarks/cluster.py).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import torch

from flowmaps.configs import CONFIGS
from flowmaps.distributed import init_ranks
from flowmaps.train import _fit

TOTAL_BATCH = 16
STEPS = 20


class _Batch:
    def __init__(self, x, y):
        self.x, self.y, self.size = x, y, len(x)

    def to(self, device):
        return self


def fit(out: Path, total: int = TOTAL_BATCH, steps: int = STEPS) -> None:
    """Fit the regression for `steps` steps of `total` rows, split over this process's ranks."""
    ranks = init_ranks(torch.device("cpu"))
    per_rank = total // ranks.world
    torch.manual_seed(0)
    model = torch.nn.Sequential(torch.nn.Linear(8, 16), torch.nn.Tanh(), torch.nn.Linear(16, 1))
    config = CONFIGS["cpu"]()
    schedule = dataclasses.replace(
        config.vae_training,
        iterations=steps,
        batch_size=per_rank,
        warmup_steps=2,
        log_every=5,
        checkpoint_every=10,
        validation_every=100,
    )

    def batches():
        for step in range(10**6):
            g = torch.Generator().manual_seed(step)
            x = torch.randn(total, 8, generator=g)
            y = torch.sin(x.sum(dim=1, keepdim=True))
            rows = slice(ranks.rank * per_rank, (ranks.rank + 1) * per_rank)
            yield _Batch(x[rows], y[rows])

    def loss(m, batch, step, noise):
        return {"loss": ((m(batch.x) - batch.y) ** 2).mean()}

    _fit(
        model,
        "model",
        loss,
        config,
        schedule,
        batches(),
        out,
        torch.Generator().manual_seed(0),
        None,
        resume=False,
        progress=False,
        ranks=ranks,
    )
    if ranks.main:
        torch.save(model.state_dict(), out / "params.pt")


if __name__ == "__main__":
    fit(Path(sys.argv[1]))
