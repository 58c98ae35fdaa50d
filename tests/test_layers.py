"""The import contracts of pyproject.toml ([tool.importlinter]): the packages' layers and no cycles."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("sim", "robots", "flowmaps", "eval")
LINT_IMPORTS = Path(sys.executable).parent / "lint-imports"


def lint_imports(root: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(LINT_IMPORTS), "--config", str(root / "pyproject.toml"), "--no-cache"],
        cwd=root,
        capture_output=True,
        text=True,
        timeout=300,
        env={"PYTHONPATH": str(root), "PATH": ""},
    )


def test_the_tree_keeps_every_contract():
    run = lint_imports(REPO)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "BROKEN" not in run.stdout and "KEPT" in run.stdout


def copy_of_the_packages(tmp_path: Path) -> Path:
    shutil.copy(REPO / "pyproject.toml", tmp_path)
    for package in PACKAGES:
        shutil.copytree(REPO / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__"))
    return tmp_path


@pytest.mark.parametrize(
    "module, line, broken",
    [
        ("sim/homes.py", "from robots.planner import OccupancyGrid", "sim <- robots <- eval"),
        ("robots/planner.py", "import eval.env.world", "sim <- robots <- eval"),
        ("flowmaps/predict.py", "from eval.core.protocol import Goal", "flowmaps depends on sim only"),
        (
            "eval/logs/writer.py",
            "import eval.env.world",
            "inside eval: the commands <- methods, env <- cli <- logs, llm <- core",
        ),
        ("sim/habits.py", "from sim import habit_stats", "no import cycles between sibling modules"),
    ],
)
def test_a_forbidden_import_breaks_a_contract(tmp_path, module, line, broken):
    root = copy_of_the_packages(tmp_path)
    path = root / module
    path.write_text(path.read_text() + f"\n{line}  # noqa\n")
    run = lint_imports(root)
    assert run.returncode != 0
    assert f"{broken} BROKEN" in run.stdout, run.stdout
