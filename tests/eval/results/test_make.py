"""The README's tables' driver: its plan lists every table's runs, a run whose result is of the same run is
skipped, an ObjNav run continues in its output folder, and each finished run's compute is recorded."""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import time

import pytest

from eval.core.provenance import content_hash
from eval.results import make, readme_tables, result_files, runs
from eval.results.runs import ComputeRecord, Run, Settings


def test_the_plan_holds_every_tables_runs_of_the_methods_that_need_no_server(tmp_path, capsys):
    planned = runs.plan(result_files.TABLES, (1, 2, 3), split="test")
    by_table = {table: sorted({run.method for run in planned if run.table == table}) for table in result_files.TABLES}
    assert by_table == {
        "distributional": sorted(["flowmaps", "mean_flowmaps", "freqprior", "empirical_mean", "oracle_posterior"]),
        "objnav": sorted(
            ["flowmaps", "homer", "sgm", "freqprior", "last_seen", "ceg_sp", "osg_sp", "random", "oracle_posterior"]
        ),
        "belief": sorted(["flowmaps", "homer", "sgm", "freqprior", "last_seen", "random", "oracle_posterior"]),
        "receptacle": ["homer", "sgm"],
    }
    assert len(planned) == 3 * (5 + 9 + 7 + 2) and {run.split for run in planned} == {"test"}

    argv = ["--split", "test", "--list", "--results", str(tmp_path / "results"), "--outputs", str(tmp_path / "outputs")]
    assert make.main(argv) == 0
    out = capsys.readouterr().out
    assert "69 runs, 0 done, 69 to run" in out and out.count("\n  to do ") == 69
    for name in (
        "distributional_habit3_test.json",
        "objnav_habit2_flowmaps_test.json",
        "objnav_belief_lookahead_habit1_sgm_test.json",
        "receptacle_accuracy_habit2_homer_test.json",
    ):
        assert name in out
    assert "python -m eval.objnav --habit 2 --method homer --split test --workers 2" in out
    belief_out = f"--out {tmp_path}/outputs/test/objnav_belief_lookahead_"
    assert f"--search belief --planner lookahead --no-mcap {belief_out}" in out
    assert not list(tmp_path.iterdir())  # --list runs and writes nothing


def test_the_shipped_minival_results_are_recognised_as_done(capsys):
    """Every shipped minival result is done but those that record no provenance (older ObjNav files, whose
    checkpoints and MuJoCo release are unknown): those are to do, and say why."""
    assert make.main(["--split", "minival", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "69 runs" in lines[0]
    planned = [line for line in lines if line.startswith(("  done ", "  to do ", "  resume "))]
    assert len(planned) == 69
    for line in planned:
        if not line.startswith("  done "):
            assert " objnav habit " in line and "it records no provenance" in line, line


def test_a_result_without_provenance_is_to_do(tmp_path):
    run = Run("objnav", 1, "random", "minival")
    record = {"method": "random", "habit": 1, "seed": 0, "summary": {}}
    run.result(tmp_path).write_text(json.dumps(record))
    settings = Settings(results=tmp_path, outputs=tmp_path / "outputs", workers=1, data=tmp_path / "data")
    held = runs.state(run, settings)
    assert held.status == "to do" and "records no provenance" in held.detail


def test_a_run_is_measured_once_recorded_and_continued_in_its_folder(data_root, tmp_path, capsys):
    results, outputs = tmp_path / "results", tmp_path / "outputs"
    argv = ["--split", "minival", "--habits", "1", "--tables", "objnav", "--methods", "random", "--homes", "1"]
    argv += ["--episodes", "1", "--workers", "1", "--data", str(data_root)]
    argv += ["--results", str(results), "--outputs", str(outputs)]
    assert make.main(argv) == 0
    out = capsys.readouterr().out
    assert "[1/1] objnav habit 1 random: started" in out and "[1/1] objnav habit 1 random: finished in" in out
    result = results / "objnav_habit1_random.json"
    record = json.loads(result.read_text())
    assert record["summary"]["episodes"] == 1 and record["per_episode"]["index"] == [0]
    compute = json.loads((results / "make_results_minival.json").read_text())
    entry = compute["runs"]["objnav_habit1_random"]
    assert entry["finished"] and entry["wall_s"] > 0 and entry["cpu_s"] > 0 and entry["homes"] == 1
    assert compute["tables"]["objnav"] == {"runs": 1, "wall_s": entry["wall_s"], "cpu_s": entry["cpu_s"]}
    assert compute["stamp"]["machine"]["cores"] >= 1

    written = result.read_bytes()
    assert make.main(argv) == 0  # the second call: the run is done
    out = capsys.readouterr().out
    assert "1 runs, 1 done, 0 to run" in out and "started" not in out and result.read_bytes() == written

    result.unlink()  # as if stopped before its result was written: its folder holds its row
    assert make.main([*argv, "--list"]) == 0
    out = capsys.readouterr().out
    assert (
        "resume  objnav habit 1 random" in out
        and "--out " + str(outputs / "minival" / "objnav_habit1_random") + " --resume" in out
    )
    assert (
        make.main([*argv[:-6], "--episodes", "2", *argv[-6:], "--list"]) == 0
    )  # more episodes: the same run, continued
    assert "--resume" in capsys.readouterr().out
    argv[argv.index("--homes") + 1] = "2"  # other homes: another run, which replaces the one in the folder
    assert make.main([*argv, "--list"]) == 0
    out = capsys.readouterr().out
    assert "holds another run (homes 1 (asked 2)), replaced" in out and out.rstrip().endswith("--overwrite")


def _summary(method: str, habit: int, homes, minfde: float) -> dict:
    """A distributional summary.json of one method on one habit (the fields the driver reads)."""
    values = {"minFDE": minfde, "Rec@1": 0.9, "intervals": {"homes": 25, "bounds": None}}
    return {
        "habits": [habit],
        "seed": 0,
        "flowmaps_config": "cpu",
        "split": "minival",
        "homes": 25 if homes is None else homes,
        "methods": {method: {**values, "per_habit": {str(habit): values}}},
        "config": {"habits": [habit], "methods": [method], "split": "minival", "seeds": None, "homes": homes},
    }


def test_each_distributional_run_joins_its_habits_result_file_in_the_tables_order(tmp_path):
    settings = Settings(results=tmp_path / "results", outputs=tmp_path / "outputs")
    for method, minfde in (("freqprior", 0.2), ("flowmaps", 0.1)):
        run = Run("distributional", 2, method)
        run.out(settings).mkdir(parents=True)
        (run.out(settings) / "summary.json").write_text(json.dumps(_summary(method, 2, None, minfde)))
        rows = [  # two objects in each of four homes, the first home's a little worse
            {"method": method, "habit": 2, "home": home, "object": name, "minFDE": minfde + 0.01 * (home == 10)}
            for home in range(10, 14)
            for name in ("Apple", "Book")
        ]
        (run.out(settings) / "rows.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
        assert runs.state(run, settings).status == "to do"
        runs.finish(run, settings)
        assert runs.state(run, settings).status == "done"
    held = json.loads(result_files.distributional(settings.results, 2).read_text())
    assert list(held["methods"]) == list(held["runs"]) == ["flowmaps", "freqprior"]
    rows = readme_tables.distributional(settings.results, 2)
    assert rows["freqprior"]["minFDE"] == 0.2
    assert rows["flowmaps"]["per_object"] == {
        "home": [10, 10, 11, 11, 12, 12, 13, 13],
        "object": ["Apple", "Book"] * 4,
        "minFDE": [0.11] * 2 + [0.1] * 6,
    }  # no LogLoss: the rows hold none
    assert readme_tables.object_verdict(
        "flowmaps", rows["flowmaps"], "freqprior", rows["freqprior"], "minFDE", 2, "minival"
    ) == (", difference to freqprior -0.100 [-0.100, -0.100] m over 4 homes: better")
    assert (
        readme_tables.object_verdict(
            "flowmaps", rows["flowmaps"], "freqprior", rows["freqprior"], "LogLoss", 2, "minival"
        )
        == ""
    )
    assert runs.state(Run("distributional", 2, "freqprior", homes=3), settings).detail.endswith("homes all (asked 3)")
    assert runs.state(Run("distributional", 1, "freqprior"), settings).status == "to do"


def test_an_unfinished_attempt_adds_its_time_to_the_next_and_only_finished_runs_count(tmp_path):
    record, run = ComputeRecord(tmp_path, "test"), Run("objnav", 2, "random", "test")
    record.add(run, ["python", "-m", "eval.objnav"], 10.0, 8.0, False, 2)
    assert record.totals() == ({}, {"runs": 0, "wall_s": 0, "cpu_s": 0})
    record.add(run, ["python", "-m", "eval.objnav"], 5.0, 4.0, True, 2)
    record.write()
    held = json.loads((tmp_path / "make_results_test.json").read_text())
    assert (
        held["runs"]["objnav_habit2_random"] | {"attempts": 2, "wall_s": 15.0, "cpu_s": 12.0}
        == held["runs"]["objnav_habit2_random"]
    )
    assert held["tables"] == {"objnav": {"runs": 1, "wall_s": 15.0, "cpu_s": 12.0}} and held["split"] == "test"


def test_two_makes_of_one_split_at_once_keep_each_others_runs(tmp_path):
    """Each write merges its own runs into the file's, so a second `make results` (another habit) writing between
    the first's writes loses nothing of either."""
    first, second = ComputeRecord(tmp_path, "test"), ComputeRecord(tmp_path, "test")
    habit3, habit1 = Run("objnav", 3, "homer", "test"), Run("objnav", 1, "homer", "test")
    first.add(habit3, ["python", "-m", "eval.objnav"], 10.0, 9.0, False, 1)
    first.write()
    second.add(habit1, ["python", "-m", "eval.objnav"], 4.0, 3.0, True, 1)
    second.write()
    first.add(habit3, ["python", "-m", "eval.objnav"], 20.0, 18.0, True, 1, (0.0, 0.0, 0))
    first.write()
    held = json.loads((tmp_path / "make_results_test.json").read_text())
    assert sorted(held["runs"]) == ["objnav_habit1_homer", "objnav_habit3_homer"]
    assert held["tables"] == {"objnav": {"runs": 2, "wall_s": 24.0, "cpu_s": 21.0}}
    assert [path.name for path in tmp_path.iterdir() if not path.name.startswith(".")] == ["make_results_test.json"]


def test_a_running_attempt_is_recorded_as_it_goes_so_a_killed_one_leaves_its_time(tmp_path):
    """While a command runs, its times so far (its child's CPU among them) are written as an unfinished
    entry; an attempt killed then (no last write) leaves them, and the next attempt adds its own once."""
    record, run = ComputeRecord(tmp_path, "test"), Run("objnav", 2, "random", "test")
    spin = "import time; t = time.process_time(); exec('while time.process_time() - t < 0.6: pass')"
    command = [sys.executable, "-c", f"import subprocess, sys; subprocess.run([sys.executable, '-c', {spin!r}])"]
    carried, seen = record.carried(run), []

    def progress(wall: float, cpu: float) -> None:
        seen.append((wall, cpu))
        record.add(run, command, wall, cpu, False, 1, carried)

    assert make.wait_recording(subprocess.Popen(command), progress, every_s=0.25) == 0
    assert len(seen) >= 2 and seen[-1][1] > seen[0][1] > 0 and seen[-1][1] >= 0.3  # the grandchild's CPU
    record.write()  # the attempt is killed here: its last progress is what stays
    held = ComputeRecord(tmp_path, "test")
    assert held.carried(run) == (round(seen[-1][0], 1), round(seen[-1][1], 1), 1)
    again = held.carried(run)
    held.add(run, command, 2.0, 1.0, False, 1, again)  # the next attempt's own progress, twice
    held.add(run, command, 3.0, 2.0, True, 1, again)
    entry = held.runs[run.stem]
    assert entry["attempts"] == 2 and entry["finished"]
    assert entry["cpu_s"] == round(round(seen[-1][1], 1) + 2.0, 1)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the child subreaper is Linux's")
def test_the_cpu_time_of_processes_a_command_leaves_behind_is_counted():
    """The command starts a process that outlives it and spins for 0.5 s: through eval.results.reap its
    time is among this process's children's; without, it is lost to the orphan's reaper."""
    spin = "import time; t = time.process_time(); exec('while time.process_time() - t < 0.5: pass')"
    command = [sys.executable, "-c", f"import subprocess, sys; subprocess.Popen([sys.executable, '-c', {spin!r}])"]

    def cpu_of(argv) -> float:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run(argv, check=True)
        time.sleep(1.0)  # the orphan ends meanwhile
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        return after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime

    assert cpu_of([sys.executable, "-m", "eval.results.reap", *command]) >= 0.45
    assert cpu_of(command) < 0.45


def test_a_result_is_done_only_while_what_it_loaded_is_unchanged(tmp_path):
    table = tmp_path / "freq_prior.json"
    table.write_text('{"prior": 1}')
    record = {"method": "freqprior", "habit": 1, "search": "paper", "summary": {}}
    record["provenance"] = {"options": {}, "checkpoints": [{"path": str(table), "sha256": content_hash(table)}]}
    settings = Settings(results=tmp_path / "results", outputs=tmp_path / "outputs")
    settings.results.mkdir()
    (settings.results / "objnav_habit1_freqprior.json").write_text(json.dumps(record))
    run = Run("objnav", 1, "freqprior")
    assert runs.state(run, settings) == runs.State("done", "in objnav_habit1_freqprior.json")
    table.write_text('{"prior": 22}')
    assert runs.state(run, settings) == runs.State("to do", f"its result is of another run: {table} changed since")
    assert runs.state(Run("objnav", 1, "freqprior", "test"), settings).detail == "no result yet"


def test_a_result_of_one_habit_does_not_wait_on_another_habits_checkpoints(tmp_path):
    """A run of several habits records every habit's models; a changed habit-2 model leaves habit 1's result done."""
    tables = {}
    for habit in (1, 2):
        tables[habit] = tmp_path / "checkpoints" / f"habit{habit}" / "freq_prior.json"
        tables[habit].parent.mkdir(parents=True)
        tables[habit].write_text('{"prior": 1}')
    loaded = [{"path": str(t), "sha256": content_hash(t)} for t in tables.values()]
    tables[2].write_text('{"prior": 2}')
    assert runs.changed_input(loaded, habit=1) is None
    assert runs.changed_input(loaded, habit=2) == str(tables[2])
    assert runs.changed_input(loaded) == str(tables[2])
