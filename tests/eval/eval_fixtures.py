"""A tiny data set for the evaluation tests: 2 train homes and 1 validation (= minival) home."""

from pathlib import Path

from sim.dataset import build


def tiny_data(root: Path, habit: int = 1) -> Path:
    build(root, habit, n_train=2, n_val=1)
    return root
