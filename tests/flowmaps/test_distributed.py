"""Data-parallel training under torchrun (gloo on CPU): 2 ranks x batch B end with the parameters of
1 rank x batch 2B, and `python -m flowmaps.train` on 2 ranks records its effective batch and resumes
after a kill."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import torch

REPOSITORY = Path(__file__).resolve().parents[2]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _torchrun(ranks: int, *args, **kwargs) -> subprocess.CompletedProcess | subprocess.Popen:
    command = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc-per-node",
        str(ranks),
        "--master-addr",
        "127.0.0.1",
        "--master-port",
        str(_free_port()),
        *args,
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    if kwargs.pop("background", False):
        return subprocess.Popen(
            command, cwd=REPOSITORY, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
        )
    return subprocess.run(command, cwd=REPOSITORY, env=env, capture_output=True, text=True, timeout=600)


def _kill_all(marker: str) -> None:
    """SIGKILL every process whose command line holds `marker`."""
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and int(entry.name) != os.getpid():
            try:
                if marker.encode() in (entry / "cmdline").read_bytes():
                    os.kill(int(entry.name), signal.SIGKILL)
            except OSError:
                continue


def test_two_ranks_of_batch_b_train_as_one_rank_of_batch_2b(tmp_path):
    """flowmaps.rank_split: the training loop on a deterministic regression, one process against two ranks."""
    one, two = tmp_path / "one", tmp_path / "two"
    single = subprocess.run(
        [sys.executable, "-m", "flowmaps.rank_split", str(one)],
        cwd=REPOSITORY,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert single.returncode == 0, single.stderr[-2000:]
    double = _torchrun(2, "-m", "flowmaps.rank_split", str(two))
    assert double.returncode == 0, double.stderr[-2000:]
    a, b = torch.load(one / "params.pt"), torch.load(two / "params.pt")
    for name in a:
        torch.testing.assert_close(a[name], b[name], rtol=1e-5, atol=1e-6)
    assert not torch.equal(a["0.weight"], torch.zeros_like(a["0.weight"]))
    checkpoint = json.loads((two / "last" / "checkpoint.json").read_text())
    assert checkpoint["info"] == {"ranks": 2, "batch_per_rank": 8, "effective_batch": 16}
    assert [json.loads(line)["step"] for line in (two / "metrics.jsonl").read_text().splitlines()] == [5, 10, 15, 20]


def test_flowmaps_train_on_two_ranks_records_its_batch_and_resumes_after_a_kill(data_root, tmp_path):
    common = [
        "--habit",
        "1",
        "--config",
        "ablation",
        "--threads",
        "1",
        "--data",
        str(data_root),
        "--out",
        str(tmp_path),
    ]
    vae = _torchrun(2, "-m", "flowmaps.train_vae", *common, "--steps", "40")  # the flow checks the VAE's schedule
    assert vae.returncode == 0, vae.stderr[-2000:]
    run = tmp_path / "habit1" / "ablation"
    assert json.loads((run / "vae" / "last" / "checkpoint.json").read_text())["info"]["ranks"] == 2
    flow = _torchrun(2, "-m", "flowmaps.train", *common, "--steps", "40", background=True)
    metrics = run / "flow" / "metrics.jsonl"
    deadline = time.time() + 300
    while time.time() < deadline and flow.poll() is None:  # kill once the first checkpoint (step 10) is written
        if (run / "flow" / "last" / "checkpoint.json").is_file():
            break
        time.sleep(0.2)
    _kill_all(str(tmp_path))  # torchrun and its ranks (each rank runs in a session of its own)
    flow.wait()
    saved = json.loads((run / "flow" / "last" / "checkpoint.json").read_text())
    assert 10 <= saved["step"] < 40 and saved["info"] == {"ranks": 2, "batch_per_rank": 512, "effective_batch": 1024}
    before = len(metrics.read_text().splitlines())
    resumed = _torchrun(2, "-m", "flowmaps.train", *common, "--steps", "40")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    records = [json.loads(line) for line in metrics.read_text().splitlines()[before:]]
    steps = [r["step"] for r in records if "loss" in r]
    assert steps and steps[0] > saved["step"] and steps == sorted(steps) and steps[-1] == 40  # from the checkpoint on
    assert all(r["loss"] == r["loss"] for r in records if "loss" in r)  # finite, not NaN
    final = json.loads((run / "flow" / "last" / "checkpoint.json").read_text())
    assert final["step"] == 40


def test_homer_and_sgm_train_on_two_ranks(data_root, tmp_path):
    common = ["--habit", "1", "--data", str(data_root), "--out", str(tmp_path), "--steps", "4", "--batch", "2"]
    for model in ("homer", "sgm"):
        run = _torchrun(2, "-m", f"eval.methods.{model}", "train", *common)
        assert run.returncode == 0, run.stderr[-2000:]
        info = json.loads((tmp_path / "habit1" / model / "checkpoint.json").read_text())["info"]
        assert (info["ranks"], info["batch_per_rank"], info["effective_batch"]) == (2, 2, 4), model
        assert info["train_homes"] == 2
