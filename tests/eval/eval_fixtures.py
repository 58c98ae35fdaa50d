"""A tiny data set for the evaluation tests: 2 train homes and 2 validation (= minival) homes."""

from pathlib import Path

from sim.dataset import build


def tiny_data(root: Path, habit: int = 1) -> Path:
    build(root, habit, n_train=2, n_val=2)
    return root
