"""Provenance: the content hash of what a run loaded, its configuration and step, the code version, and the
stamp on a benchmark's result file."""

import argparse
import json
from importlib import metadata
from pathlib import Path

import mujoco
import numpy

from eval.core.provenance import (
    MEASURED_STACK,
    REPOSITORY,
    checkpoint_record,
    code_version,
    content_hash,
    cpu_model,
    describe,
    machine,
    provenance,
    shipped_inputs,
    write_result,
)

SHIPPED = Path(__file__).resolve().parents[3] / "checkpoints" / "habit2" / "cpu"


def test_the_hash_follows_the_content(tmp_path):
    folder = tmp_path / "model"
    folder.mkdir()
    (folder / "a.bin").write_bytes(b"weights")
    first = content_hash(folder)
    assert content_hash(folder) == first
    (folder / "a.bin").write_bytes(b"other weights")
    assert content_hash(folder) != first
    (folder / "a.bin").write_bytes(b"weights")
    (folder / "b.bin").write_bytes(b"")
    assert content_hash(folder) != first  # a new file counts even when empty


def test_a_checkpoint_record_names_its_configuration_and_step():
    record = checkpoint_record(SHIPPED)
    stored = json.loads((SHIPPED / "checkpoint.json").read_text())
    assert record["config"] == stored["config"]["name"] == "cpu" and record["step"] == stored["step"]
    assert len(record["sha256"]) == 64 and record["sha256"][:12] in describe(record)


def test_a_run_records_its_options_and_code(tmp_path):
    table = tmp_path / "freq_prior.json"
    table.write_text("{}")
    args = argparse.Namespace(habit=2, out=tmp_path / "out", checkpoints=[Path("checkpoints")])
    record = provenance(args, [table])
    assert record["options"] == {"checkpoints": ["checkpoints"], "habit": 2, "out": str(tmp_path / "out")}
    assert record["checkpoints"] == [{"path": str(table), "sha256": content_hash(table)}]
    machine = record["machine"]  # results agree to the last bit on one machine, not between CPUs: say which
    assert machine["cpu"] and machine["cores"] >= 1 and machine["numpy"] == numpy.__version__
    assert machine["mujoco"] == mujoco.__version__
    # every package constraints.txt pins for the results is recorded with its version
    pinned = dict(
        line.split("==") for line in (REPOSITORY / "constraints.txt").read_text().splitlines() if "==" in line
    )
    for package in MEASURED_STACK:
        assert package in pinned, f"constraints.txt does not pin {package}"
        assert machine[package] == metadata.version(package)
    code = code_version()
    assert code["git_commit"] is None or len(code["git_commit"]) == 40


def test_a_result_file_is_stamped_with_the_commit_and_the_machine(tmp_path):
    path = write_result(
        tmp_path / "sub" / "result.json",
        {"a": 1, "per_episode": {"index": [0, 1], "x": [None, 2.5]}},
        one_line=("per_episode",),
    )
    text = path.read_text()
    assert text.endswith("}\n") and '\n  "index": [0, 1],\n  "x": [null, 2.5]\n' in text  # a list a line
    result = json.loads(text)
    assert result["a"] == 1 and result["per_episode"] == {"index": [0, 1], "x": [None, 2.5]}
    assert result["stamp"] == {"code": code_version(), "machine": machine()}
    assert result["stamp"]["machine"]["cpu"] == cpu_model() != ""


def test_the_code_version_is_read_in_the_repository():
    assert (REPOSITORY / "pyproject.toml").is_file()


def test_ray_workers_get_the_files_of_the_homes_the_run_uses(tmp_path):
    """The split's homes that the run uses, the FreqPrior table, and on minival the minival list."""
    from sim.dataset import home_path

    for split, seed in (("minival", 1_000_003), ("minival", 1_000_004), ("test", 2_000_001), ("test", 2_000_002)):
        home_path(tmp_path, 1, split, seed).parent.mkdir(parents=True, exist_ok=True)
        home_path(tmp_path, 1, split, seed).write_bytes(b"a home")
    (tmp_path / "habit1" / "minival.json").write_text("{}")
    (tmp_path / "habit1" / "freq_prior.json").write_text("{}")
    shipped = {
        split: shipped_inputs(tmp_path, 1, split, [seed], [], [])[0]
        for split, seed in (("minival", 1_000_003), ("test", 2_000_001))
    }
    assert [name for name, _ in shipped["test"].files] == ["habit1/freq_prior.json", "habit1/test/2000001.npz"]
    assert [name for name, _ in shipped["minival"].files] == [
        "habit1/freq_prior.json",
        "habit1/minival.json",
        "habit1/val/1000003.npz",
    ]
