"""Local pools: never more processes than items or cores, and no worker outlives a killed driver."""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from sim.parallel import parallel_map, parallel_map_grouped, pool_size

import pytest

ROOT = Path(__file__).resolve().parents[2]

DRIVER = textwrap.dedent("""
    import os, sys, time
    from pathlib import Path

    def setup(folder):
        (Path(folder) / str(os.getpid())).write_text("")  # one file per worker process
        return None

    def work(state, item):
        time.sleep(float(sys.argv[4]))
        return item

    if __name__ == "__main__":
        from sim.parallel import parallel_map, parallel_map_grouped

        folder, kind, workers = sys.argv[1], sys.argv[2], int(sys.argv[3])
        if kind == "map":
            results = list(parallel_map(work, range(4), workers, setup, (folder,)))
        else:
            results = sorted(parallel_map_grouped(work, [[0, 1], [2, 3]], workers, setup, (folder,)))
        print(results)
""")


def _alive(pid: int) -> bool:
    try:
        state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")  # a zombie has exited


def _children(pid: int) -> set[int]:
    found = set()
    for task in (Path("/proc") / str(pid) / "task").iterdir():
        found |= {int(child) for child in (task / "children").read_text().split()}
    return found


def _driver(tmp_path, kind, workers, delay):
    (tmp_path / "driver.py").write_text(DRIVER)
    (tmp_path / "pids").mkdir()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        [sys.executable, str(tmp_path / "driver.py"), str(tmp_path / "pids"), kind, str(workers), str(delay)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=tmp_path,
    )


def test_pool_size_is_capped_by_the_jobs_and_the_cores():
    cores = os.cpu_count() or 1
    assert pool_size(999, 2) == min(2, cores)
    assert pool_size(999, 10**6) == cores
    assert pool_size(1, 5) == 1
    assert pool_size(4, 0) == 1


@pytest.mark.parametrize("kind", ["map", "grouped"])
def test_workers_999_start_no_more_processes_than_items_or_cores(tmp_path, kind):
    driver = _driver(tmp_path, kind, 999, 0.0)
    out, err = driver.communicate(timeout=120)
    assert driver.returncode == 0, err
    assert out.strip() == "[0, 1, 2, 3]"
    started = len(list((tmp_path / "pids").iterdir()))
    assert 1 <= started <= min(4 if kind == "map" else 2, os.cpu_count() or 1)


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs /proc")
@pytest.mark.parametrize("kind", ["map", "grouped"])
def test_a_killed_driver_leaves_no_worker_behind(tmp_path, kind):
    driver = _driver(tmp_path, kind, 2, 120.0)
    try:
        deadline = time.time() + 60
        while len(list((tmp_path / "pids").iterdir())) < min(2, os.cpu_count() or 1) and time.time() < deadline:
            assert driver.poll() is None, driver.stderr.read()
            time.sleep(0.05)
        workers = {int(path.name) for path in (tmp_path / "pids").iterdir()}
        assert workers
        processes = workers | _children(driver.pid)  # the workers and the fork server
        assert all(_alive(pid) for pid in workers)
        os.kill(driver.pid, signal.SIGKILL)
        driver.wait(timeout=10)
        deadline = time.time() + 10
        while any(_alive(pid) for pid in processes) and time.time() < deadline:
            time.sleep(0.1)
        assert not [pid for pid in processes if _alive(pid)]
    finally:
        if driver.poll() is None:
            driver.kill()
        for path in (tmp_path / "pids").iterdir():
            if _alive(int(path.name)):
                os.kill(int(path.name), signal.SIGKILL)


def test_results_in_process_and_on_capped_pools_are_the_same():
    items = list(range(6))
    assert list(parallel_map(_square, items, 1, _no_state)) == [k * k for k in items]
    assert list(parallel_map(_square, items, 999, _no_state)) == [k * k for k in items]
    assert sorted(parallel_map_grouped(_square, [[0, 1], [2], [3, 4, 5]], 999, _no_state)) == [k * k for k in items]


def _no_state():
    return None


def _square(state, item):
    return item * item
