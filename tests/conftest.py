"""Fixtures shared by the test packages."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def tiny_data():
    """Builds a tiny data set into a folder: 2 train homes and 2 validation (= minival) homes of a habit."""
    from sim.dataset import build

    def make(root: Path, habit: int = 1) -> Path:
        build(root, habit, n_train=2, n_val=2)
        return root

    return make
