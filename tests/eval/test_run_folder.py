"""One rule for output folders: a folder holding another run's rows is refused unless the run continues it
(--resume, refused when anything that changes rows differs) or replaces it (--overwrite)."""

from __future__ import annotations

import json

from eval import distributional, objnav


def rows(path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_objnav_into_a_folder_with_rows_is_refused_unless_resume_or_overwrite(data_root, tmp_path, capsys):
    out = tmp_path / "run"
    base = ["--habit", "1", "--data", str(data_root), "--no-mcap", "--workers", "1", "--out", str(out)]
    assert objnav.main(base + ["--method", "freqprior", "--episodes", "3"]) == 0
    first = (out / "episodes.jsonl").read_bytes()
    capsys.readouterr()
    assert objnav.main(base + ["--method", "freqprior", "--episodes", "3"]) == 2  # again, no --resume
    err = capsys.readouterr().err
    assert "holds another run's rows" in err and "--overwrite" in err and err.count("\n") == 1
    assert (out / "episodes.jsonl").read_bytes() == first  # nothing appended
    assert objnav.main(base + ["--method", "random", "--episodes", "2", "--resume"]) == 2  # another method
    assert "method 'freqprior' (asked 'random')" in capsys.readouterr().err
    assert objnav.main(base + ["--method", "random", "--episodes", "2", "--overwrite"]) == 0
    replaced = rows(out / "episodes.jsonl")
    assert [r["method"] for r in replaced] == ["random", "random"]
    assert json.loads((out / "run.json").read_text())["method"] == "random"
    assert json.loads((out / "summary.json").read_text())["method"] == "random"


def test_resume_with_other_checkpoints_is_refused_naming_them(data_root, tmp_path, capsys):
    out = tmp_path / "run"
    base = ["--habit", "1", "--method", "freqprior", "--data", str(data_root), "--no-mcap", "--workers", "1"]
    assert objnav.main(base + ["--episodes", "2", "--out", str(out)]) == 0
    run = json.loads((out / "run.json").read_text())
    run["checkpoints"] = ["0" * 64]  # as if the rows came from another table
    (out / "run.json").write_text(json.dumps(run))
    capsys.readouterr()
    assert objnav.main(base + ["--episodes", "3", "--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "holds another run (checkpoints" in err and err.count("\n") == 1


def test_distributional_into_a_folder_with_rows_is_refused_unless_overwrite(data_root, tmp_path, capsys):
    out = tmp_path / "run"
    args = ["--habit", "1", "--methods", "oracle_posterior", "--homes", "1", "--data", str(data_root)]
    args += ["--workers", "1", "--out", str(out)]
    assert distributional.main(args) == 0
    first = (out / "rows.jsonl").read_bytes()
    capsys.readouterr()
    assert distributional.main(args) == 2
    err = capsys.readouterr().err
    assert "holds another run's rows (rows.jsonl)" in err and err.count("\n") == 1
    assert (out / "rows.jsonl").read_bytes() == first
    assert distributional.main(args + ["--overwrite"]) == 0
    assert (out / "rows.jsonl").read_bytes() == first  # the same run again, written anew
