import json

import numpy as np
import pytest

from eval import objnav
from eval.env.episode import EpisodeRunner, EpisodeSpec, episode_specs
from eval.mcap_log import read_summary
from eval.methods.priors import OraclePosterior
from sim.dataset import home_path, load_home


@pytest.fixture(scope="module")
def data_root(tmp_path_factory, tiny_data):
    return tiny_data(tmp_path_factory.mktemp("data"))


def test_protocol_episodes_are_deterministic(data_root):
    a = episode_specs(data_root, 1, seed=0)
    b = episode_specs(data_root, 1, seed=0)
    assert a == b and len(a) == 50  # two minival homes here: 5 targets x 5 pairs each
    assert all(0 <= s.tau < s.tau_f <= 671 for s in a)
    assert episode_specs(data_root, 1, seed=1) != a


def test_oracle_finds_a_visible_target_at_depth_one(data_root):
    """Start next to where the target is at tau_f, facing away: the oracle's first goal is that
    receptacle, and turning to it finds the target."""
    record = load_home(home_path(data_root, 1, "val", 1_000_000))
    runner = EpisodeRunner(record)
    tau, tau_f, target = 10, 12, 0  # two hours: the oracle is near-certain
    stand = runner._view(record.boxes[tau_f, target, :3])
    away = float(stand[2] + np.pi)
    spec = EpisodeSpec(0, 1, 1_000_000, target, tau, tau_f, (float(stand[0]), float(stand[1]), away))
    result = runner.run(spec, OraclePosterior(), np.random.default_rng(0))
    runner.close()
    assert result.found_depth == 1 and result.failure is None
    assert 0 < result.steps < 1000 and result.shortest_path < 1.5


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


def test_results_do_not_depend_on_workers(data_root, tmp_path):
    def rows(workers):
        out = tmp_path / f"w{workers}"
        assert objnav.main(["--habit", "1", "--method", "freqprior", "--episodes", "28", "--no-mcap",
                            "--workers", str(workers), "--data", str(data_root), "--out", str(out)]) == 0
        lines = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
        return sorted(({k: v for k, v in r.items() if k != "wall_time_s"} for r in lines), key=lambda r: r["index"])

    assert rows(1) == rows(2)


def test_a_predicted_goal_outside_the_house_goes_to_the_nearest_reachable_pose(data_root):
    record = load_home(home_path(data_root, 1, "val", 1_000_000))
    runner = EpisodeRunner(record)
    pose = runner._view(np.array([-20.0, 3.0, 0.8]))
    runner.close()
    assert runner.grid.is_free(pose[:2]) and runner.grid.component_of(pose[:2]) == runner.grid.main_component
