"""The belief sweep's result files: the per-episode record round-trips, and the README's paired
comparison of two methods is the mean and standard error of their per-episode differences."""

import json
from pathlib import Path

import numpy as np
import pytest

from eval.core.metrics import per_episode_record
from eval.results.readme_tables import paired_note
from eval.results.runs import write_objnav_result


def fake_run(folder: Path, depths: list, paths: list, split: str | None = None, first_home: int = 1_000_000) -> Path:
    """A run's folder with its summary and rows, two episodes a home from `first_home` on (`split`: the rows'
    split, None for minival's rows, which name none)."""
    folder.mkdir()
    (folder / "summary.json").write_text(json.dumps({"method": folder.name, "summary": {"episodes": len(depths)}}))
    rows = [
        {"index": i, "home_seed": first_home + i // 2, "found_depth": d, "shortest_path": 2.0, "path_length": p}
        | ({"split": split} if split else {})
        for i, (d, p) in enumerate(zip(depths, paths))
    ]
    (folder / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in reversed(rows)))  # any order
    return folder


def test_result_file_holds_the_summary_and_every_episode(tmp_path):
    run = fake_run(tmp_path / "a", [1, None, 3, 12], [2.0, 9.0, 4.0, 3.0])
    target = tmp_path / "result.json"
    write_objnav_result(target, run)
    text = target.read_text()
    result = json.loads(text)
    assert result["summary"] == {"episodes": 4}
    assert result["per_episode"] == {
        "split": "minival",
        "index": [0, 1, 2, 3],
        "home_seed": [1_000_000, 1_000_000, 1_000_001, 1_000_001],
        "found_depth": [1, None, 3, 12],
        "spl_found": [1.0, 0.2222, 0.5, 0.6667],
    }
    assert '\n  "found_depth": [1, null, 3, 12],\n' in text  # one line a list
    assert set(result["stamp"]) == {"code", "machine"} and result["stamp"]["machine"]["cpu"]


def test_paired_note_is_the_per_episode_difference(tmp_path):
    runs = {}
    for name, depths in (("a", [1, 1, 2, None, 1]), ("b", [2, 1, 1, 4, None])):
        write_objnav_result(tmp_path / f"{name}.json", fake_run(tmp_path / name, depths, [2.0] * 5))
        runs[name] = json.loads((tmp_path / f"{name}.json").read_text())
    difference = np.array([1, 0, -1, 0, 1], dtype=float)  # SR@1 of a minus b, episode by episode
    note = paired_note(runs["a"], runs["b"], "SR@1")
    assert note == (
        f" (difference {100 * difference.mean():+.1f} ± "
        f"{100 * difference.std(ddof=1) / np.sqrt(5):.1f} pts, paired over 5 episodes)"
    )
    msr = np.array([1.0 - 0.9, 0.0, 0.9 - 1.0, 0.0 - 0.7, 1.0 - 0.0])
    assert f"{100 * msr.mean():+.1f}" in paired_note(runs["a"], runs["b"], "mSR")
    assert paired_note({"summary": {}}, runs["b"], "SR@1") == ""
    write_objnav_result(tmp_path / "one.json", fake_run(tmp_path / "one", [1], [2.0]))  # a quick look's one episode
    assert paired_note(json.loads((tmp_path / "one.json").read_text()), runs["b"], "SR@1") == ""


@pytest.mark.parametrize("column", ["SR@1", "mSR", "mSPL"])
def test_paired_note_of_a_run_against_itself_is_zero(tmp_path, column):
    write_objnav_result(tmp_path / "a.json", fake_run(tmp_path / "a", [1, 3, None], [2.0, 5.0, 1.0]))
    run = json.loads((tmp_path / "a.json").read_text())
    assert paired_note(run, run, column) == " (difference +0.0 ± 0.0 pts, paired over 3 episodes)"


def test_runs_on_other_splits_or_other_homes_do_not_pair(tmp_path):
    """A minival run and a test run, or two runs whose episode of one index is in two homes (one on a seed
    file's homes), are refused; a record written without a split or homes is minival's and pairs by index."""
    runs = {}
    for name, split, first_home in (
        ("minival", None, 1_000_000),
        ("test", "test", 2_000_000),
        ("val100", None, 1_000_025),
    ):
        write_objnav_result(
            tmp_path / f"{name}.json", fake_run(tmp_path / name, [1, 2, None], [2.0] * 3, split, first_home)
        )
        runs[name] = json.loads((tmp_path / f"{name}.json").read_text())
    assert runs["test"]["per_episode"]["split"] == "test"
    with pytest.raises(ValueError, match="the minival split and one on the test split do not pair"):
        paired_note(runs["minival"], runs["test"], "SR@1")
    with pytest.raises(ValueError, match="episode 0 is in home 1000000 of one run and 1000025 of the other"):
        paired_note(runs["minival"], runs["val100"], "SR@1")
    older = {
        "per_episode": {k: v for k, v in runs["minival"]["per_episode"].items() if k not in ("split", "home_seed")}
    }
    assert "paired over 3 episodes" in paired_note(older, runs["minival"], "SR@1")
    with pytest.raises(ValueError, match="rows are of the minival and test splits"):
        per_episode_record(
            [
                {"index": 0, "home_seed": 1, "found_depth": 1, "shortest_path": 1.0, "path_length": 1.0},
                {
                    "index": 1,
                    "home_seed": 1,
                    "found_depth": 1,
                    "shortest_path": 1.0,
                    "path_length": 1.0,
                    "split": "test",
                },
            ]
        )
