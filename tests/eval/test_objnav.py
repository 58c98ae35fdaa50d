"""The ObjNav command line: runs, logs, resuming, workers, one-line errors."""

import json

import pytest

from eval import objnav
from eval.env.episodes import episode_specs
from eval.logs.reader import read_summary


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


@pytest.mark.parametrize(
    "args, message",
    [
        (["--method", "homerr"], "unknown method 'homerr'"),
        (["--habit", "4"], "argument --habit: invalid choice: 4"),
        (["--method", "flowmaps"], "no FlowMaps checkpoint for habit 1"),
        (["--method", "flowmaps", "--flowmaps-config", "paper"], "python -m flowmaps.train --habit 1 --config paper"),
        (["--resume"], "--resume needs the --out folder"),
        (["--flowmaps-solver", "rk5"], "argument --flowmaps-solver: invalid choice: 'rk5'"),
        (["--flowmaps-nfe", "0"], "--flowmaps-nfe must be a positive integer, got '0'"),
        (
            ["--flowmaps-solver", "rk4", "--flowmaps-nfe", "10"],
            "--flowmaps-solver rk4 with --flowmaps-nfe 10: rk4 evaluates the velocity 4 times a step",
        ),
        (["--flowmaps-nfe", "5", "--flowmaps-solver", "heun"], "so nfe must be a positive multiple of 2; got 5"),
    ],
)
def test_bad_input_is_one_line(data_root, tmp_path, capsys, args, message):
    base = ["--habit", "1", "--data", str(data_root), "--checkpoints", str(tmp_path)]
    assert objnav.main(base + args) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_missing_data_is_one_line(tmp_path, capsys):
    """No data set and no shipped FreqPrior table under the checkpoint roots: say what to run."""
    assert (
        objnav.main(
            ["--habit", "2", "--method", "freqprior", "--data", str(tmp_path), "--checkpoints", str(tmp_path / "none")]
        )
        == 2
    )
    assert "python -m sim.dataset --habit 2" in capsys.readouterr().err


def _rows_on(workers: int, out, data_root, episodes: int | None = None) -> list[dict]:
    """The rows of a freqprior run without logs, wall times left out, by episode index."""
    extra = [] if episodes is None else ["--episodes", str(episodes)]
    assert (
        objnav.main(
            [
                "--habit",
                "1",
                "--method",
                "freqprior",
                "--no-mcap",
                "--workers",
                str(workers),
                "--data",
                str(data_root),
                "--out",
                str(out),
                *extra,
            ]
        )
        == 0
    )
    lines = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    return sorted(({k: v for k, v in r.items() if k != "wall_time_s"} for r in lines), key=lambda r: r["index"])


def test_results_do_not_depend_on_workers(data_root, tmp_path, monkeypatch):
    """Two episodes of one home and one of the other: on two workers each home has its own, on one the
    second home's episode follows the first home's in the same process; the rows are the same."""
    specs = episode_specs(data_root, 1, seed=0)
    other = next(s for s in specs if s.home_seed != specs[0].home_seed)
    monkeypatch.setattr(objnav, "episode_specs", lambda *args, **homes: [specs[0], specs[1], other])
    one, two = _rows_on(1, tmp_path / "w1", data_root), _rows_on(2, tmp_path / "w2", data_root)
    assert [r["index"] for r in one] == [0, 1, other.index] and one == two


@pytest.mark.slow
def test_results_of_28_episodes_do_not_depend_on_workers(data_root, tmp_path):
    """The first 28 episodes as the command line picks them: 25 of one home, 3 of the other."""
    one, two = _rows_on(1, tmp_path / "w1", data_root, 28), _rows_on(2, tmp_path / "w2", data_root, 28)
    assert len(one) == 28 and one == two


def test_a_model_trained_into_the_default_place_is_the_one_evaluated(data_root, tmp_path, monkeypatch, capsys):
    """HOMER trained with the defaults lands in runs/, which evaluation reads before the shipped
    checkpoints/; run.json names the checkpoint and its content hash."""
    from eval.core.provenance import REPOSITORY, content_hash
    from eval.methods.homer.__main__ import main as homer_main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "checkpoints").symlink_to(REPOSITORY / "checkpoints")  # the shipped models, as in a clone
    assert homer_main(["train", "--habit", "1", "--data", str(data_root), "--steps", "3", "--batch", "2"]) == 0
    trained = tmp_path / "runs" / "habit1" / "homer"
    assert (trained / "checkpoint.json").is_file()
    capsys.readouterr()
    assert (
        objnav.main(
            [
                "--habit",
                "1",
                "--method",
                "homer",
                "--episodes",
                "1",
                "--data",
                str(data_root),
                "--no-mcap",
                "--out",
                "out",
            ]
        )
        == 0
    )
    assert "homer loads runs/habit1/homer (step 3, sha256 " in capsys.readouterr().out
    record = json.loads((tmp_path / "out" / "run.json").read_text())["provenance"]["checkpoints"]
    assert record == [
        {"path": "runs/habit1/homer", "sha256": content_hash(trained), "config": record[0]["config"], "step": 3}
    ]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["provenance"]["checkpoints"] == record


def test_resume_after_a_torn_last_row_gives_the_clean_run(data_root, tmp_path, capsys):
    args = [
        "--habit",
        "1",
        "--method",
        "freqprior",
        "--episodes",
        "4",
        "--data",
        str(data_root),
        "--no-mcap",
        "--workers",
        "1",
    ]
    assert objnav.main(args + ["--out", str(tmp_path / "clean")]) == 0
    clean = (tmp_path / "clean" / "episodes.jsonl").read_text().splitlines()
    torn = tmp_path / "torn"
    torn.mkdir()
    (torn / "run.json").write_text((tmp_path / "clean" / "run.json").read_text())
    (torn / "episodes.jsonl").write_text("\n".join(clean[:2]) + "\n" + clean[2][: len(clean[2]) // 2])
    capsys.readouterr()
    assert objnav.main(args + ["--out", str(torn), "--resume"]) == 0
    assert "the last line is torn" in capsys.readouterr().err

    def by_index(lines):
        rows = [json.loads(line) for line in lines]
        return {r["index"]: {k: v for k, v in r.items() if k != "wall_time_s"} for r in rows}

    resumed = (torn / "episodes.jsonl").read_text().splitlines()
    assert len(resumed) == 4 and by_index(resumed) == by_index(clean)


def test_rows_are_written_as_episodes_finish(data_root, tmp_path, monkeypatch):
    """A run killed after its second episode keeps the two finished rows (they were flushed)."""
    out, written = tmp_path / "killed", []
    real = objnav._run_spec

    def run_then_die(w, spec):
        if spec.index == 2:
            written.extend((out / "episodes.jsonl").read_text().splitlines())
            raise KeyboardInterrupt
        return real(w, spec)

    monkeypatch.setattr(objnav, "_run_spec", run_then_die)
    with pytest.raises(KeyboardInterrupt):
        objnav.main(
            [
                "--habit",
                "1",
                "--method",
                "freqprior",
                "--episodes",
                "4",
                "--data",
                str(data_root),
                "--no-mcap",
                "--workers",
                "1",
                "--out",
                str(out),
            ]
        )
    assert [json.loads(line)["index"] for line in written] == [0, 1]


@pytest.mark.parametrize("problem", ["a file", "inside a file", "read-only", "disk full"])
def test_an_unwritable_output_folder_is_one_line(data_root, tmp_path, capsys, monkeypatch, problem):
    target = tmp_path / "out"
    if problem == "a file":
        target.write_text("not a folder")
    elif problem == "inside a file":
        (tmp_path / "file").write_text("")
        target = tmp_path / "file" / "out"
    elif problem == "read-only":  # what a read-only filesystem answers (root ignores chmod, so it is simulated)

        def refuse(self, *args, **kwargs):
            raise PermissionError(13, "Read-only file system", str(self))

        monkeypatch.setattr(type(target), "mkdir", refuse)
    else:
        import builtins

        real_open = builtins.open

        def full_disk(path, mode="r", *args, **kwargs):
            if "episodes.jsonl" in str(path) and "a" in mode:
                raise OSError(28, "No space left on device", str(path))
            return real_open(path, mode, *args, **kwargs)

        monkeypatch.setattr(builtins, "open", full_disk)
    assert (
        objnav.main(
            [
                "--habit",
                "1",
                "--method",
                "freqprior",
                "--episodes",
                "1",
                "--data",
                str(data_root),
                "--no-mcap",
                "--workers",
                "1",
                "--out",
                str(target),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert err.startswith("error: cannot write the results under") and err.count("\n") == 1


def test_a_killed_two_worker_run_keeps_its_finished_rows_and_resumes_to_the_clean_run(data_root, tmp_path):
    """kill -9 of the whole run (driver and workers) once rows exist: the rows on disk are whole, and
    --resume completes them to exactly what an uninterrupted run writes."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from eval.core.provenance import REPOSITORY

    args = ["--habit", "1", "--method", "freqprior", "--episodes", "10", "--data", str(data_root), "--no-mcap"]
    assert objnav.main(args + ["--workers", "1", "--out", str(tmp_path / "clean")]) == 0
    out = tmp_path / "killed"
    run = subprocess.Popen(
        [sys.executable, "eval/objnav.py", *args, "--workers", "2", "--out", str(out)],
        cwd=REPOSITORY,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    rows_file = out / "episodes.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline and run.poll() is None:
        if rows_file.is_file() and len(rows_file.read_text().splitlines()) >= 2:
            break
        time.sleep(0.05)
    os.killpg(run.pid, signal.SIGKILL)
    run.wait()
    kept = rows_file.read_text().splitlines()
    assert 2 <= len(kept) < 10 and all(json.loads(line)["index"] >= 0 for line in kept)  # whole rows, run cut short
    assert objnav.main(args + ["--workers", "2", "--out", str(out), "--resume"]) == 0

    def rows(path):
        return sorted(
            (
                {k: v for k, v in json.loads(line).items() if k != "wall_time_s"}
                for line in path.read_text().splitlines()
            ),
            key=lambda r: r["index"],
        )

    assert rows(rows_file) == rows(tmp_path / "clean" / "episodes.jsonl")


def test_an_llm_method_runs_replays_from_its_cache_and_fails_in_one_line(data_root, tmp_path, llm_server, capsys):
    """naive_llm against the stand-in server; the same run replayed from the cache with no server; no
    server and no cached reply: one line that says how to start one."""
    url, server = llm_server
    server.reply = lambda messages: "\n".join(
        line.split(":")[0].lstrip("- ") for line in messages[-1]["content"].splitlines() if line.startswith("- ")
    )[::-1]  # reversed ids: half are unknown
    cache = tmp_path / "cache.jsonl"
    args = [
        "--habit",
        "1",
        "--method",
        "naive_llm",
        "--episodes",
        "2",
        "--data",
        str(data_root),
        "--no-mcap",
        "--workers",
        "1",
        "--llm-cache",
        str(cache),
    ]
    assert objnav.main(args + ["--llm-url", url, "--out", str(tmp_path / "live")]) == 0
    asked = len(server.requests)
    assert asked == 2 and len(cache.read_text().splitlines()) == 2
    stopped = "http://127.0.0.1:9"  # nothing listens there
    assert objnav.main(args + ["--llm-url", stopped, "--out", str(tmp_path / "replay")]) == 0

    def rows(name):
        return [
            {k: v for k, v in json.loads(line).items() if k != "wall_time_s"}
            for line in (tmp_path / name / "episodes.jsonl").read_text().splitlines()
        ]

    assert rows("replay") == rows("live") and len(server.requests) == asked
    [note] = rows("live")[0]["notes"]["llm"]
    assert note["prompt"].startswith("You are an agent") and note["reply"] and note["repairs"]["unknown_id"] > 0
    summary = json.loads((tmp_path / "live" / "summary.json").read_text())
    assert (
        summary["llm_repairs"]["unknown_id"] >= note["repairs"]["unknown_id"] and summary["llm_replies_repaired"] == 2
    )
    assert summary["llm_replies"] == 2
    capsys.readouterr()
    assert (
        objnav.main(
            args[:-2]
            + ["--llm-cache", str(tmp_path / "empty.jsonl"), "--llm-url", stopped, "--out", str(tmp_path / "none")]
        )
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()[-1]  # after the progress bar: one line, no traceback
    assert err.startswith("error: no LLM server answers at http://127.0.0.1:9") and "ollama serve" in err


def test_ceg_llm_drives_an_episode(data_root, tmp_path, llm_server):
    url, server = llm_server
    server.reply = lambda messages: "\n".join(
        f"{line.split(':')[0].lstrip('- ')}\t1"
        for line in messages[-1]["content"].splitlines()
        if line.startswith("- ")
    )
    assert (
        objnav.main(
            [
                "--habit",
                "1",
                "--method",
                "ceg_llm",
                "--episodes",
                "1",
                "--data",
                str(data_root),
                "--no-mcap",
                "--workers",
                "1",
                "--llm-url",
                url,
                "--llm-cache",
                str(tmp_path / "c.jsonl"),
                "--out",
                str(tmp_path / "out"),
            ]
        )
        == 0
    )
    row = json.loads((tmp_path / "out" / "episodes.jsonl").read_text())
    assert row["method"] == "ceg_llm" and row["goals_visited"] >= 1 and len(server.requests) == 1
    [exchange] = row["notes"]["llm"]  # asked once; the re-plans reuse the reply
    assert exchange["prompt"].startswith("Behavioral context:") and exchange["repairs"]["missing"] == 0


def test_tap_lgx_runs_with_its_exchanges_in_the_row_the_summary_and_the_log(data_root, tmp_path, llm_server):
    from eval.logs.reader import read_messages

    url, server = llm_server
    server.reply = lambda messages: json.dumps({"object": messages[-1]["content"].split("[", 1)[1].split(",")[0]})
    assert (
        objnav.main(
            [
                "--habit",
                "1",
                "--method",
                "tap_lgx",
                "--episodes",
                "1",
                "--data",
                str(data_root),
                "--workers",
                "1",
                "--llm-url",
                url,
                "--llm-cache",
                str(tmp_path / "c.jsonl"),
                "--out",
                str(tmp_path / "out"),
            ]
        )
        == 0
    )
    row = json.loads((tmp_path / "out" / "episodes.jsonl").read_text())
    exchanges = row["notes"]["llm"]
    assert row["method"] == "tap_lgx" and len(exchanges) == len(server.requests) >= 1
    search = row["notes"]["search"]
    # one action per step: an advance after each LLM choice, a visit on lock-on, an advance when nothing is seen
    assert row["goals_visited"] == len(exchanges) + search["lock_on"] + search["nothing_visible"]
    assert search["steps"] - row["goals_visited"] in (0, 1)  # 1: the last step's scan ended the episode
    assert row["failure"] in (None, "step_budget") and (row["found_depth"] is None) == (row["failure"] is not None)
    logged = [message for _, _, message in read_messages(row["mcap"], ["/llm"])]
    assert [m["prompt"] for m in logged] == [e["prompt"] for e in exchanges] and logged[0]["step"] == 1
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["llm_replies"] == len(exchanges) and summary["llm_replies_repaired"] == 0


def test_the_belief_search_gives_the_same_rows_on_any_worker_count_and_resumes(data_root, tmp_path):
    args = [
        "--habit",
        "1",
        "--method",
        "freqprior",
        "--episodes",
        "4",
        "--data",
        str(data_root),
        "--no-mcap",
        "--search",
        "belief",
    ]
    assert objnav.main(args + ["--workers", "1", "--out", str(tmp_path / "one")]) == 0
    assert objnav.main(args + ["--workers", "2", "--out", str(tmp_path / "two")]) == 0

    def rows(name):
        return sorted(
            (
                {k: v for k, v in json.loads(line).items() if k != "wall_time_s"}
                for line in (tmp_path / name / "episodes.jsonl").read_text().splitlines()
            ),
            key=lambda r: r["index"],
        )

    assert rows("one") == rows("two") and all("belief_search" in r["notes"] for r in rows("one"))
    lines = (tmp_path / "one" / "episodes.jsonl").read_text().splitlines()
    (tmp_path / "one" / "episodes.jsonl").write_text("\n".join(lines[:2]) + "\n")
    assert objnav.main(args + ["--workers", "1", "--out", str(tmp_path / "one"), "--resume"]) == 0
    assert rows("one") == rows("two")
    summary = json.loads((tmp_path / "one" / "summary.json").read_text())
    assert summary["search"] == "belief" and summary["planner"] == "lookahead"


def test_a_point_miss_share_is_recorded_and_a_resume_must_ask_the_same(data_root, tmp_path, capsys):
    args = [
        "--habit",
        "1",
        "--method",
        "oracle_posterior",
        "--episodes",
        "2",
        "--data",
        str(data_root),
        "--no-mcap",
        "--search",
        "belief",
        "--workers",
        "1",
        "--out",
        str(tmp_path / "soft"),
    ]
    assert objnav.main(args + ["--point-miss", "0.3"]) == 0
    summary = json.loads((tmp_path / "soft" / "summary.json").read_text())
    assert summary["point_miss"] == 0.3
    rows = [json.loads(line) for line in (tmp_path / "soft" / "episodes.jsonl").read_text().splitlines()]
    assert all(r["notes"]["belief_search"]["point_miss"] == 0.3 for r in rows)
    capsys.readouterr()
    assert objnav.main(args + ["--resume"]) == 2  # the default hard zero is another run
    assert "point_miss 0.3 (asked 0.0)" in capsys.readouterr().err


def test_a_spread_run_is_named_recorded_and_another_run_than_the_rule_in_use(data_root, tmp_path, capsys):
    args = [
        "--habit",
        "1",
        "--method",
        "flowmaps",
        "--episodes",
        "1",
        "--data",
        str(data_root),
        "--no-mcap",
        "--search",
        "belief",
        "--workers",
        "1",
        "--out",
        str(tmp_path / "spread"),
    ]
    assert objnav.main(args + ["--spread", "0.25"]) == 0
    summary = json.loads((tmp_path / "spread" / "summary.json").read_text())
    assert summary["spread"] == 0.25 and "point_miss" not in summary
    rows = [json.loads(line) for line in (tmp_path / "spread" / "episodes.jsonl").read_text().splitlines()]
    assert rows[0]["notes"]["belief_search"]["spread"] == 0.25
    capsys.readouterr()
    assert objnav.main(args + ["--resume"]) == 2
    assert "spread 0.25 (asked 0.2)" in capsys.readouterr().err


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--search", "belief", "--point-miss", "1"], "--point-miss must be in [0, 1), got 1.0"),
        (["--point-miss", "0.2"], "--point-miss applies to the belief search; add --search belief"),
        (["--search", "belief", "--spread", "1.5"], "--spread must be in [0, 1), got 1.5"),
        (["--spread", "0"], "--spread applies to the belief search; add --search belief"),
    ],
)
def test_a_bad_trial_rule_is_one_line(data_root, capsys, extra, message):
    assert objnav.main(["--habit", "1", "--method", "freqprior", "--data", str(data_root)] + extra) == 2
    assert capsys.readouterr().err.strip() == f"error: {message}"


def test_an_exploring_method_under_the_belief_search_is_one_line(data_root, capsys):
    assert objnav.main(["--habit", "1", "--method", "tap_lgx", "--search", "belief", "--data", str(data_root)]) == 2
    assert capsys.readouterr().err.strip() == (
        "error: tap_lgx explores by itself and has no belief over receptacles; use --search paper"
    )


def test_a_missing_model_is_one_line_and_exit_2(data_root, tmp_path, llm_server, capsys):
    url, _ = llm_server
    assert (
        objnav.main(
            [
                "--habit",
                "1",
                "--method",
                "naive_llm",
                "--episodes",
                "1",
                "--data",
                str(data_root),
                "--no-mcap",
                "--workers",
                "1",
                "--llm-url",
                url,
                "--llm-model",
                "nope:1b",
                "--llm-cache",
                str(tmp_path / "c.jsonl"),
                "--out",
                str(tmp_path / "out"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith(f"error: the LLM server at {url} has no model 'nope:1b'") and "ollama pull nope:1b" in err


def test_the_homes_expected_to_take_longest_run_first(data_root, tmp_path, monkeypatch):
    """run_episodes hands the homes to the workers by expected cost (episodes x open floor), largest first."""
    from sim.dataset import home_path, load_home

    from eval.core import run_folder

    specs = episode_specs(data_root, 1, 0)
    handed = []

    def record(work, groups, *args):
        handed.extend(groups)
        return iter(())

    monkeypatch.setattr(run_folder, "parallel_map_grouped", record)
    run_folder.run_episodes(None, None, specs, {}, (), 2, tmp_path / "episodes.jsonl", "test", data=data_root)
    costs = [run_folder.expected_cost(data_root, group) for group in handed]
    assert len(handed) == len({s.home_seed for s in specs}) >= 2 and costs == sorted(costs, reverse=True)
    assert all(group == [s for s in specs if s.home_seed == group[0].home_seed] for group in handed)
    home = load_home(home_path(data_root, 1, "val", handed[0][0].home_seed)).home
    assert costs[0] < len(handed[0]) * home.area  # the receptacles' tops are taken off the floor
    handed.clear()
    run_folder.run_episodes(None, None, specs, {}, (), 2, tmp_path / "again.jsonl", "test")  # no data root: in order
    assert [g[0].home_seed for g in handed] == list(dict.fromkeys(s.home_seed for s in specs))


def test_the_flowmaps_solver_reaches_the_method_and_is_recorded_as_a_row_changing_option():
    """--flowmaps-solver / --flowmaps-nfe go into the configuration (and back from run.json), the method's
    options and the key a --resume must match; a method without FlowMaps options keys None."""
    args = objnav.parse_args(["--method", "flowmaps", "--flowmaps-solver", "midpoint", "--flowmaps-nfe", "10"])
    args.checkpoints = []
    config = objnav.config_of(args)
    assert (config.flowmaps_config, config.flowmaps_solver, config.flowmaps_nfe) == ("cpu", "midpoint", 10)
    assert config.options()["flowmaps"] == {"config": "cpu", "solver": "midpoint", "nfe": 10}
    assert objnav.ObjNavConfig.from_json(config.to_json()) == config
    key = objnav.run_key(config, ("flowmaps",), [])
    assert key["flowmaps_solver"] == "midpoint" and key["flowmaps_nfe"] == 10
    other = objnav.run_key(config, (), [])
    assert other["flowmaps_config"] is other["flowmaps_solver"] is other["flowmaps_nfe"] is None
    default = objnav.parse_args(["--method", "flowmaps"])
    assert (default.flowmaps_solver, default.flowmaps_nfe) == ("euler", 20)


def test_resuming_a_flowmaps_run_with_another_solver_is_refused(tmp_path):
    from eval.core.run_folder import rows_to_resume

    args = objnav.parse_args(["--method", "flowmaps", "--flowmaps-solver", "heun", "--flowmaps-nfe", "8"])
    args.checkpoints = []
    config = objnav.config_of(args)
    (tmp_path / "episodes.jsonl").write_text(json.dumps({"index": 0}) + "\n")
    (tmp_path / "run.json").write_text(json.dumps(objnav.run_key(config, ("flowmaps",), [])))
    assert list(rows_to_resume(tmp_path, objnav.run_key(config, ("flowmaps",), []))) == [0]
    config.flowmaps_solver = "rk4"
    with pytest.raises(ValueError, match=r"flowmaps_solver 'heun' \(asked 'rk4'\)"):
        rows_to_resume(tmp_path, objnav.run_key(config, ("flowmaps",), []))


def test_a_test_split_run_records_its_split_and_never_continues_a_minival_run(data_root, tmp_path, monkeypatch, capsys):
    """--split test --homes 1: the first test home alone is generated, every row, run.json and the summary name
    the split, the default output is named by it; a minival run's rows name none, and a run.json without a
    split (older runs) is minival's: a test run does not continue it."""
    from eval.core.provenance import REPOSITORY

    monkeypatch.chdir(tmp_path)
    base = ["--habit", "1", "--method", "freqprior", "--episodes", "2", "--no-mcap", "--workers", "1"]
    base += ["--checkpoints", str(REPOSITORY / "checkpoints")]
    assert objnav.main(base + ["--split", "test", "--homes", "1", "--data", "data"]) == 0
    assert sorted(p.relative_to(tmp_path).as_posix() for p in (tmp_path / "data").rglob("*.npz")) == [
        "data/habit1/test/2000000.npz"
    ]
    (out,) = (tmp_path / "outputs" / "objnav").iterdir()
    assert out.name.startswith("habit1_freqprior_test_")
    rows = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert [(r["split"], r["home_seed"]) for r in rows] == [("test", 2_000_000)] * 2
    run = json.loads((out / "run.json").read_text())
    assert run["split"] == "test" and objnav.ObjNavConfig.from_json(run["config"]).split == "test"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["split"] == "test" and summary["first_spec"]["split"] == "test"
    assert "ObjNav, habit 1, test split" in (out / "table.md").read_text()

    minival = tmp_path / "minival"
    assert objnav.main(base + ["--data", str(data_root), "--out", str(minival)]) == 0
    assert not any("split" in json.loads(line) for line in (minival / "episodes.jsonl").read_text().splitlines())
    older = json.loads((minival / "run.json").read_text())
    for record in (older, older["config"]):
        del record["split"], record["seeds"]
    (minival / "run.json").write_text(json.dumps(older))
    assert objnav.ObjNavConfig.from_json(older["config"]).split == "minival"
    resumed = base + ["--out", str(minival), "--resume", "--episodes", "3"]
    capsys.readouterr()
    assert objnav.main(resumed + ["--split", "test", "--homes", "1", "--data", "data"]) == 2
    assert "split 'minival' (asked 'test')" in capsys.readouterr().err
    assert objnav.main(resumed + ["--data", str(data_root)]) == 0
    assert len((minival / "episodes.jsonl").read_text().splitlines()) == 3


def test_a_seed_file_picks_the_homes_and_is_part_of_the_run(data_root, tmp_path, capsys):
    """--seeds FILE: the episodes of the listed homes of the split, the same as those homes' in the split's
    own run; the seeds are in the run's key (a resume on other homes is refused) and its record."""
    seeds = tmp_path / "seeds.json"
    seeds.write_text(json.dumps({"seeds": [1_000_001]}))
    out = tmp_path / "run"
    base = ["--habit", "1", "--method", "freqprior", "--no-mcap", "--workers", "1", "--data", str(data_root)]
    assert objnav.main(base + ["--seeds", str(seeds), "--episodes", "2", "--out", str(out)]) == 0
    rows = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    own = [s for s in episode_specs(data_root, 1, 0) if s.home_seed == 1_000_001][:2]
    assert [(r["home_seed"], r["target"], r["tau"], r["tau_f"]) for r in rows] == [
        (s.home_seed, s.target, s.tau, s.tau_f) for s in own
    ]
    assert json.loads((out / "summary.json").read_text())["seeds"] == [1_000_001]
    capsys.readouterr()
    assert objnav.main(base + ["--episodes", "3", "--out", str(out), "--resume"]) == 2
    assert "seeds [1000001] (asked None)" in capsys.readouterr().err
