"""The evaluation commands run from the installed package both as files and as modules, from any folder."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
COMMANDS = ("objnav", "distributional", "inspect_log", "receptacle_accuracy", "ablations", "gym_agents", "compare")


@pytest.mark.parametrize("form", ["file", "module"])
@pytest.mark.parametrize("command", COMMANDS)
def test_a_command_runs_as_a_file_and_as_a_module(tmp_path, command, form):
    target = [str(REPO / "eval" / f"{command}.py")] if form == "file" else ["-m", f"eval.{command}"]
    run = subprocess.run([sys.executable, *target, "--help"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.startswith("usage:"), run.stdout


def test_no_command_edits_the_import_path():
    edits = [path.name for path in (REPO / "eval").glob("*.py") if "sys.path" in path.read_text()]
    assert not edits, f"these commands edit sys.path; the installed package makes it unnecessary: {edits}"
