"""The belief sweep's result files: the per-episode record round-trips, and the README's paired
comparison of two methods is eval.compare's (the difference episode by episode, its interval over homes,
the verdict)."""

import json
from pathlib import Path

import pytest

from eval.core.comparison import CompareError
from eval.core.metrics import per_episode_record
from eval.results.readme_tables import paired_verdict, standing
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


def _results(tmp_path: Path, runs: dict) -> dict:
    """Result files of fake runs: name -> (found depths, split, first home); two episodes a home."""
    records = {}
    for name, (depths, split, first_home) in runs.items():
        folder = fake_run(tmp_path / name, depths, [2.0] * len(depths), split, first_home)
        write_objnav_result(tmp_path / f"{name}.json", folder)
        records[name] = json.loads((tmp_path / f"{name}.json").read_text())
    return records


def test_paired_verdict_of_a_run_against_itself_is_zero_and_not_distinguishable(tmp_path):
    run = _results(tmp_path, {"a": ([1, 3, None, 1, 2, 1], None, 1_000_000)})["a"]
    for column in ("SR@1", "mSR", "mSPL"):
        assert paired_verdict("a", run, "a", run, column) == (
            ", difference to a +0.0 [+0.0, +0.0] pts over 3 homes: not distinguishable at 95 %"
        )


def test_paired_verdict_tells_a_better_run_from_a_worse_one_by_homes(tmp_path):
    """Found at the first goal in every episode against never: better (and the reverse worse), the difference
    the per-episode mean, the interval over the 10 homes."""
    runs = _results(tmp_path, {"good": ([1] * 20, None, 1_000_000), "poor": ([None] * 20, None, 1_000_000)})
    assert paired_verdict("good", runs["good"], "poor", runs["poor"], "SR@1") == (
        ", difference to poor +100.0 [+100.0, +100.0] pts over 10 homes: better"
    )
    assert paired_verdict("poor", runs["poor"], "good", runs["good"], "mSR").endswith("pts over 10 homes: worse")
    mixed = _results(tmp_path, {"mixed": ([1, None] * 10, None, 1_000_000)})["mixed"]  # half found, in every home
    assert paired_verdict("mixed", mixed, "poor", runs["poor"], "SR@1") == (
        ", difference to poor +50.0 [+50.0, +50.0] pts over 10 homes: better"
    )


def test_standing_ranks_flowmaps_and_pairs_it_with_the_best_other_row(tmp_path):
    runs = _results(
        tmp_path,
        {
            "flowmaps": ([1, 2] * 6, None, 1_000_000),
            "homer": ([1, 1] * 6, None, 1_000_000),
            "random": ([None, 4] * 6, None, 1_000_000),
            "oracle_posterior": ([1, 1] * 6, None, 1_000_000),
        },
    )
    for record in runs.values():  # the summary's SR@1, as eval/objnav.py writes it
        depths = record["per_episode"]["found_depth"]
        record["summary"] = {"SR@1": sum(d == 1 for d in depths) / len(depths)}
    line = standing(runs, "flowmaps", "SR@1")
    assert line.startswith("- SR@1: flowmaps 50.0 vs best non-oracle homer 100.0 -> ranks 2 of 3 non-oracle methods")
    assert line.endswith(", difference to homer -50.0 [-50.0, -50.0] pts over 6 homes: worse")


def test_files_without_their_homes_or_of_one_home_get_the_rank_alone(tmp_path):
    runs = _results(tmp_path, {"a": ([1, 2, None, 1], None, 1_000_000), "b": ([2, 1, 1, 4], None, 1_000_000)})
    older = {"summary": runs["a"]["summary"], "per_episode": dict(runs["a"]["per_episode"])}
    del older["per_episode"]["home_seed"]
    assert paired_verdict("a", older, "b", runs["b"], "SR@1") == ""
    assert paired_verdict("a", {"summary": {}}, "b", runs["b"], "SR@1") == ""
    one_home = _results(tmp_path, {"c": ([1, 2], None, 1_000_000), "d": ([2, 1], None, 1_000_000)})  # a quick look
    assert paired_verdict("c", one_home["c"], "d", one_home["d"], "SR@1") == ""


def test_runs_on_other_splits_or_other_homes_do_not_pair(tmp_path):
    """A minival run and a test run, or two runs on other homes (one on a seed file's homes), are refused in one
    line; a record written without a split is minival's."""
    runs = _results(
        tmp_path,
        {
            "minival": ([1, 2, None, 1], None, 1_000_000),
            "test": ([1, 2, None, 1], "test", 2_000_000),
            "val100": ([1, 2, None, 1], None, 1_000_025),
        },
    )
    assert runs["test"]["per_episode"]["split"] == "test"
    with pytest.raises(CompareError, match="test is split test, minival split minival"):
        paired_verdict("minival", runs["minival"], "test", runs["test"], "SR@1")
    with pytest.raises(CompareError, match="hold different episodes"):
        paired_verdict("minival", runs["minival"], "val100", runs["val100"], "SR@1")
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
