"""Local workers: forked from the fork server, which imports what `preload` names once."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

from sim.parallel import worker_context

import pytest

PROBE = textwrap.dedent("""
    import sys

    def setup(name):
        return name in sys.modules  # imported before the worker did anything

    def work(state, item):
        return state

    if __name__ == "__main__":
        from sim.parallel import parallel_map, preload

        if sys.argv[1] == "preload":
            preload(["tabnanny"])
        print(list(parallel_map(work, [0, 1], 2, setup, ("tabnanny",))))
""")


@pytest.mark.skipif(worker_context().get_start_method() != "forkserver", reason="no fork server on this platform")
def test_workers_start_with_the_preloaded_modules_imported(tmp_path):
    (tmp_path / "probe.py").write_text(PROBE)

    def run(mode):
        env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
        done = subprocess.run(
            [sys.executable, str(tmp_path / "probe.py"), mode],
            capture_output=True,
            text=True,
            timeout=120,
            env=env,
            cwd=tmp_path,
        )
        assert done.returncode == 0, done.stderr
        return done.stdout.strip()

    assert run("preload") == "[True, True]"
    assert run("plain") == "[False, False]"
