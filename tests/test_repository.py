"""What every clone carries: no committed file outside checkpoints/ over 1 MB (a committed binary stays in
every clone's history forever; trial models, data sets and outputs are not committed)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LIMIT = 1_000_000  # bytes


@pytest.mark.skipif(shutil.which("git") is None or not (REPO / ".git").exists(), reason="needs the git checkout")
def test_no_committed_file_outside_checkpoints_exceeds_one_megabyte():
    files = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, check=True).stdout.split(b"\0")
    large = {
        name: size
        for name in (f.decode() for f in files if f)
        if not name.startswith("checkpoints/")
        and (REPO / name).is_file()
        and (size := (REPO / name).stat().st_size) > LIMIT
    }
    assert not large, f"committed files over 1 MB outside checkpoints/: {large}"
