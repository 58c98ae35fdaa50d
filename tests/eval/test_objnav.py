"""The ObjNav command line: runs, logs, resuming, workers, one-line errors."""

import json

import pytest

from eval import objnav
from eval.env.episode import episode_specs
from eval.mcap_log import read_summary


def test_cli_runs_writes_logs_and_resumes(data_root, tmp_path, capsys):
    out = tmp_path / "run"
    args = ["--habit", "1", "--method", "ceg_sp", "--episodes", "3", "--data", str(data_root), "--out", str(out)]
    assert objnav.main(args) == 0
    rows = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert [r["index"] for r in rows] == [0, 1, 2]
    summary = json.loads((out / "summary.json").read_text())["summary"]
    assert summary["episodes"] == 3 and 0 <= summary["mSR"] <= 1
    assert (out / "failures.png").stat().st_size > 5000 and "SR@1" in (out / "table.md").read_text()
    log = read_summary(out / "mcap" / "episode_0000.mcap")
    assert log.outcome["index"] == 0 and "/camera/image" in log.topics
    assert "MCAP episode logs in" in capsys.readouterr().out
    assert objnav.main(args[:-2] + ["--episodes", "4", "--out", str(out), "--resume"]) == 0
    rows = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert sorted(r["index"] for r in rows) == [0, 1, 2, 3]
    capsys.readouterr()
    # resuming into the folder of another method (or seed) would mix rows: refused, nothing lost
    for other in (["--method", "osg_sp"], ["--method", "ceg_sp", "--seed", "3"]):
        resumed = ["--habit", "1", "--data", str(data_root), "--episodes", "5", "--out", str(out), "--resume"]
        assert objnav.main(resumed + other) == 2
        err = capsys.readouterr().err
        assert "holds another run" in err and err.count("\n") == 1
    assert len((out / "episodes.jsonl").read_text().splitlines()) == 4


@pytest.mark.parametrize("args, message", [
    (["--method", "homerr"], "unknown method 'homerr'"),
    (["--habit", "4"], "unknown habit 4"),
    (["--method", "flowmaps"], "no FlowMaps checkpoint for habit 1"),
    (["--method", "flowmaps", "--flowmaps-config", "paper"], "python -m flowmaps.train --habit 1 --config paper"),
    (["--resume"], "--resume needs the --out folder"),
])
def test_bad_input_is_one_line(data_root, tmp_path, capsys, args, message):
    base = ["--habit", "1", "--data", str(data_root), "--checkpoints", str(tmp_path)]
    assert objnav.main(base + args) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_missing_data_is_one_line(tmp_path, capsys):
    """No data set and no shipped FreqPrior table under the checkpoint roots: say what to run."""
    assert objnav.main(["--habit", "2", "--method", "freqprior", "--data", str(tmp_path),
                        "--checkpoints", str(tmp_path / "none")]) == 2
    assert "python -m sim.dataset --habit 2" in capsys.readouterr().err


def _rows_on(workers: int, out, data_root, episodes: int | None = None) -> list[dict]:
    """The rows of a freqprior run without logs, wall times left out, by episode index."""
    extra = [] if episodes is None else ["--episodes", str(episodes)]
    assert objnav.main(["--habit", "1", "--method", "freqprior", "--no-mcap", "--workers", str(workers),
                        "--data", str(data_root), "--out", str(out), *extra]) == 0
    lines = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    return sorted(({k: v for k, v in r.items() if k != "wall_time_s"} for r in lines), key=lambda r: r["index"])


def test_results_do_not_depend_on_workers(data_root, tmp_path, monkeypatch):
    """Two episodes of one home and one of the other: on two workers each home has its own, on one the
    second home's episode follows the first home's in the same process; the rows are the same."""
    specs = episode_specs(data_root, 1, seed=0)
    other = next(s for s in specs if s.home_seed != specs[0].home_seed)
    monkeypatch.setattr(objnav, "episode_specs", lambda *args: [specs[0], specs[1], other])
    one, two = _rows_on(1, tmp_path / "w1", data_root), _rows_on(2, tmp_path / "w2", data_root)
    assert [r["index"] for r in one] == [0, 1, other.index] and one == two


@pytest.mark.slow
def test_results_of_28_episodes_do_not_depend_on_workers(data_root, tmp_path):
    """The first 28 episodes as the command line picks them: 25 of one home, 3 of the other."""
    one, two = _rows_on(1, tmp_path / "w1", data_root, 28), _rows_on(2, tmp_path / "w2", data_root, 28)
    assert len(one) == 28 and one == two
