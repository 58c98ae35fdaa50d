"""The Ray backend: a local Ray cluster of 2 CPUs gives the rows (and the MCAP logs, message by message)
of the local backend, the distributional protocol's results likewise, and a worker killed mid-run costs
no episode and duplicates none."""

import json
import os
import signal
import threading
import time
from pathlib import Path

import pytest
import ray  # noqa: E402  (the cluster extra, which the test command installs: a missing Ray fails here)

from eval import distributional, objnav
from eval.logs.reader import read_messages


@pytest.fixture(scope="module")
def cluster():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()


def _rows(path):
    return sorted(
        (
            {k: v for k, v in json.loads(line).items() if k not in ("wall_time_s", "mcap")}
            for line in path.read_text().splitlines()
        ),
        key=lambda r: r["index"],
    )


def _messages(path):
    """The log's messages without what names the run's options and files (provenance, paths, wall time)."""
    kept = []
    for topic, t, message in read_messages(path):
        if topic == "/episode/metadata":
            message = {k: v for k, v in message.items() if k != "provenance"}
        elif topic == "/episode/outcome":
            message = {k: v for k, v in message.items() if k not in ("wall_time_s", "mcap")}
        kept.append((topic, t, message))
    return kept


def test_objnav_on_ray_equals_local(cluster, data_root, tmp_path):
    args = ["--habit", "1", "--method", "freqprior", "--episodes", "6", "--data", str(data_root), "--workers", "2"]
    assert objnav.main(args + ["--out", str(tmp_path / "local")]) == 0
    assert objnav.main(args + ["--backend", "ray", "--out", str(tmp_path / "ray")]) == 0
    assert _rows(tmp_path / "ray" / "episodes.jsonl") == _rows(tmp_path / "local" / "episodes.jsonl")
    for k in range(6):
        name = f"episode_{k:04d}.mcap"
        assert _messages(tmp_path / "ray" / "mcap" / name) == _messages(tmp_path / "local" / "mcap" / name)
    row = json.loads((tmp_path / "ray" / "episodes.jsonl").read_text().splitlines()[0])
    assert row["mcap"].startswith(str(tmp_path / "ray"))  # the driver's folder, not the worker's scratch


def test_distributional_on_ray_equals_local(cluster, data_root, tmp_path):
    args = ["--habit", "1", "--methods", "freqprior,oracle_posterior", "--data", str(data_root), "--workers", "2"]
    assert distributional.main(args + ["--out", str(tmp_path / "local")]) == 0
    assert distributional.main(args + ["--backend", "ray", "--out", str(tmp_path / "ray")]) == 0
    local, on_ray = (json.loads((tmp_path / name / "summary.json").read_text())["methods"] for name in ("local", "ray"))
    assert local == on_ray
    assert (tmp_path / "local" / "rows.jsonl").read_text() == (tmp_path / "ray" / "rows.jsonl").read_text()


def _task_processes() -> list[int]:
    """The Ray worker processes running a task of `sim.parallel` now (Ray titles them ray::_run_group)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if b"_run_group" in (entry / "cmdline").read_bytes():
                    found.append(int(entry.name))
            except OSError:
                continue
    return found


def test_a_killed_worker_costs_no_episode_and_duplicates_none(cluster, data_root, tmp_path):
    out = tmp_path / "killed"
    args = [
        "--habit",
        "1",
        "--method",
        "freqprior",
        "--episodes",
        "10",
        "--data",
        str(data_root),
        "--workers",
        "2",
        "--no-mcap",
        "--backend",
        "ray",
        "--out",
        str(out),
    ]
    result = {}
    run = threading.Thread(target=lambda: result.update(code=objnav.main(args)))
    run.start()
    killed = None
    deadline = time.time() + 60
    while killed is None and time.time() < deadline and run.is_alive():
        for pid in _task_processes():
            os.kill(pid, signal.SIGKILL)  # the worker process running a home's task dies once
            killed = pid
            break
        time.sleep(0.05)
    run.join(timeout=300)
    assert killed is not None and result["code"] == 0
    indices = [json.loads(line)["index"] for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert sorted(indices) == list(range(10))
    assert objnav.main(args[:-2] + ["--backend", "local", "--out", str(out), "--resume"]) == 0  # across backends
    assert len((out / "episodes.jsonl").read_text().splitlines()) == 10


def test_the_data_set_on_ray_is_byte_identical(cluster, tmp_path):
    from sim.dataset import build

    build(tmp_path / "local", 1, n_train=3, n_val=2, workers=1)
    build(tmp_path / "ray", 1, n_train=3, n_val=2, workers=2, backend="ray")
    local = sorted(p.relative_to(tmp_path / "local") for p in (tmp_path / "local").rglob("*") if p.is_file())
    on_ray = sorted(p.relative_to(tmp_path / "ray") for p in (tmp_path / "ray").rglob("*") if p.is_file())
    assert local == on_ray and len(local) == 5 + 2  # 5 homes, the minival list and the FreqPrior table
    for name in local:
        assert (tmp_path / "local" / name).read_bytes() == (tmp_path / "ray" / name).read_bytes(), name


def test_receptacle_accuracy_on_ray_equals_one_worker(cluster, data_root):
    from eval.receptacle_accuracy import accuracy

    one = accuracy("freqprior", 1, data_root, [data_root], progress=False, workers=1)
    on_ray = accuracy("freqprior", 1, data_root, [data_root], progress=False, workers=2, backend="ray")
    strip = lambda result: {
        name: {k: v for k, v in m.items() if k != "seconds"} for name, m in result["methods"].items()
    }
    assert strip(one) == strip(on_ray) and one["by_horizon"] == on_ray["by_horizon"] and one["queries"] > 0


def test_shipped_inputs_unpack_to_a_local_copy_of_exactly_those_files(tmp_path):
    from sim.parallel import _unpacked, ship

    root = tmp_path / "data"
    (root / "habit1" / "val").mkdir(parents=True)
    (root / "habit1" / "val" / "a.npz").write_bytes(b"home a")
    (root / "habit1" / "val" / "b.npz").write_bytes(b"home b")
    (root / "habit1" / "minival.json").write_text("{}")
    (tmp_path / "elsewhere.txt").write_text("outside the root")
    shipped = ship(
        root,
        [
            root / "habit1" / "val" / "a.npz",
            root / "habit1" / "minival.json",
            tmp_path / "elsewhere.txt",
            root / "missing.json",
        ],
    )
    local = _unpacked(shipped)
    assert local != root and sorted(str(p.relative_to(local)) for p in local.rglob("*") if p.is_file()) == [
        "habit1/minival.json",
        "habit1/val/a.npz",
    ]
    assert (local / "habit1" / "val" / "a.npz").read_bytes() == b"home a"
    assert _unpacked([shipped, 3]) == [local, 3]  # once per process, inside lists too
    folder = ship(root, [root / "habit1"])
    assert [name for name, _ in folder.files] == ["habit1/minival.json", "habit1/val/a.npz", "habit1/val/b.npz"]
