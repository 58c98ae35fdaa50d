"""eval.compare: runs paired unit by unit, differences with their intervals over homes, verdicts, one-line
refusals of runs that do not pair."""

import json
from pathlib import Path

import numpy as np
import pytest

from eval import compare, distributional, objnav
from eval.core import comparison
from eval.env.episodes import episode_specs
from eval.results.runs import add_distributional_result, write_objnav_result

HOMES, EPISODES = 25, 25  # the protocol's numbers: 25 homes, 25 episodes a home


def write_objnav_run(folder: Path, method: str, depths, habit: int = 1, split: str | None = None) -> Path:
    """An ObjNav run folder from found depths [home, episode] (0: not found), as eval/objnav.py writes it."""
    folder.mkdir(parents=True)
    with open(folder / "episodes.jsonl", "w") as rows:
        for home, home_depths in enumerate(depths):
            for episode, depth in enumerate(home_depths):
                found = int(depth) or None
                row = {
                    "index": home * len(home_depths) + episode,
                    "habit": habit,
                    "home_seed": 1000 + home,
                    "target": episode % 5,
                    "tau": 7 * episode,
                    "tau_f": 7 * episode + 30,
                    "method": method,
                    "found_depth": found,
                    "shortest_path": 5.0,
                    "path_length": 5.0 * (found or 12),
                    "steps": 80 * (found or 12),
                    **({"split": split} if split else {}),
                }
                rows.write(json.dumps(row) + "\n")
    (folder / "summary.json").write_text(json.dumps({"method": method, "habit": habit}))
    return folder


def depths_of(seed: int, first_goal: float) -> np.ndarray:
    """Found depths of a method that finds the target at the first goal with probability `first_goal` (moved by
    each home's own difficulty, the same in every run), else at a uniform depth 2..12 (11, 12: not within the 10
    goals); `seed`: the method's draws."""
    ease = np.clip(first_goal + np.random.default_rng(0).normal(0, 0.15, size=(HOMES, 1)), 0, 1)
    rng = np.random.default_rng(seed)
    first = rng.random((HOMES, EPISODES)) < ease
    later = rng.integers(2, 13, size=(HOMES, EPISODES))
    return np.where(first, 1, np.where(later > 10, 0, later))


def verdicts(out: str) -> dict[str, list[str]]:
    """metric -> the verdict cells of the printed table."""
    table = {}
    for line in out.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if line.startswith("| ") and cells[0] not in ("metric", "---"):
            table[cells[0]] = cells[4::3]
    return table


def test_a_method_against_itself_with_another_seed_is_not_distinguishable(tmp_path, capsys):
    a = write_objnav_run(tmp_path / "seed0", "freqprior", depths_of(1, 0.4))
    b = write_objnav_run(tmp_path / "seed1", "freqprior", depths_of(2, 0.4))
    assert compare.main([str(a), str(b), "--plot", str(tmp_path / "same.png")]) == 0
    out = capsys.readouterr().out
    table = verdicts(out)
    assert set(table) == {"SR@1", "SR@5", "SR@10", "mSR", "SPL@1", "SPL@5", "SPL@10", "mSPL", "path (m)", "steps"}
    assert table["SR@1"] == table["mSR"] == table["mSPL"] == ["not distinguishable at 95 %"], out
    assert "| freqprior (seed0) | freqprior (seed1) |" in out and "625 episodes of 25 homes" in out


def test_a_method_against_itself_is_told_apart_in_about_5_percent_of_seeds(tmp_path):
    """Each metric's verdict holds at 95 % on its own: over 40 pairs of seeds of one method, SR@1 and mSR are
    called different in a few (over 300 pairs, 8 % of them: the percentile bootstrap over 25 homes covers a
    little under 95 %)."""
    told_apart = {"SR@1": 0, "mSR": 0}
    for pair in range(40):
        runs = [
            compare.read_run(
                str(write_objnav_run(tmp_path / f"{pair}_{seed}", "m", depths_of(100 + 2 * pair + seed, 0.4)))
            )
            for seed in (0, 1)
        ]
        result = comparison.compare(runs, resamples=1000)
        for metric in told_apart:
            told_apart[metric] += (
                comparison.verdict(metric, result.difference_bounds[0][metric]) != "not distinguishable at 95 %"
            )
    assert all(n <= 7 for n in told_apart.values()), told_apart


def test_a_good_method_against_random_is_better_and_a_worse_one_worse(tmp_path, capsys):
    weak = write_objnav_run(tmp_path / "random", "random", depths_of(3, 0.15))
    good = write_objnav_run(tmp_path / "good", "good", depths_of(4, 0.6))
    assert compare.main([str(weak), str(good), "--plot", str(tmp_path / "f.png")]) == 0
    table = verdicts(capsys.readouterr().out)
    assert table["SR@1"] == table["mSR"] == table["mSPL"] == ["better"] and table["steps"] == ["better"]
    assert compare.main([str(good), str(weak), "--plot", str(tmp_path / "f.png")]) == 0
    table = verdicts(capsys.readouterr().out)
    assert table["SR@1"] == ["worse"] and table["path (m)"] == ["worse"]  # longer paths are worse


def test_the_same_runs_and_seed_give_the_same_intervals_and_the_figure_goes_to_its_default(
    tmp_path, capsys, monkeypatch
):
    a = write_objnav_run(tmp_path / "a", "random", depths_of(5, 0.2))
    b = write_objnav_run(tmp_path / "b", "homer", depths_of(6, 0.3))
    c = write_objnav_run(tmp_path / "c", "sgm", depths_of(7, 0.35))
    monkeypatch.chdir(tmp_path)
    assert compare.main([str(a / "summary.json"), str(b), str(c)]) == 0
    first = capsys.readouterr().out
    assert compare.main([str(a), str(b), str(c), "--plot", "again.png"]) == 0
    second = capsys.readouterr().out
    assert first.split("\n\n")[:2] == second.split("\n\n")[:2]  # the title and the table
    figures = list((tmp_path / "outputs" / "compare").glob("random_vs_homer_*.png"))
    assert len(figures) == 1 and f"curves with their bands in {figures[0].relative_to(tmp_path)}" in first
    assert figures[0].stat().st_size > 20_000 and (tmp_path / "again.png").is_file()
    assert "| homer - random | verdict | sgm |" in first and len(verdicts(first)["SR@1"]) == 2
    # episodes are paired by what they are, not by where their rows stand
    shuffled = tmp_path / "shuffled"
    shuffled.mkdir()
    lines = (b / "episodes.jsonl").read_text().splitlines(keepends=True)
    (shuffled / "episodes.jsonl").write_text("".join(np.random.default_rng(0).permutation(lines)))
    assert compare.main([str(a), str(b), "--plot", "b.png"]) == 0
    in_order = capsys.readouterr().out.split("\n\n")[1]
    assert compare.main([str(a), str(shuffled), "--plot", "b.png"]) == 0
    assert capsys.readouterr().out.split("\n\n")[1] == in_order


@pytest.mark.parametrize(
    "change, message",
    [
        ({"habit": 2}, "random is habit 1, other habit 2"),
        ({"split": "test"}, "random is split minival, other split test"),
        ({"homes": 24}, "hold different episodes (625 and 600, 600 in common)"),
    ],
)
def test_runs_that_do_not_pair_are_one_line_and_exit_2(tmp_path, capsys, change, message):
    a = write_objnav_run(tmp_path / "a", "random", depths_of(8, 0.2))
    depths = depths_of(9, 0.5)[: change.get("homes", HOMES)]
    b = write_objnav_run(tmp_path / "b", "other", depths, change.get("habit", 1), change.get("split"))
    assert compare.main([str(a), str(b)]) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and message in captured.err and "Traceback" not in captured.err
    assert captured.out == ""


def test_a_file_without_rows_and_a_run_of_the_other_protocol_are_one_line(tmp_path, capsys):
    a = write_objnav_run(tmp_path / "a", "random", depths_of(8, 0.2))
    lone = tmp_path / "results" / "objnav_habit1_random.json"
    lone.parent.mkdir()
    lone.write_text(json.dumps({"method": "random", "summary": {}}))
    assert compare.main([str(a), str(lone)]) == 2
    assert "holds no per-unit rows (episodes.jsonl or rows.jsonl beside it)" in capsys.readouterr().err
    other = tmp_path / "d"
    other.mkdir()
    (other / "rows.jsonl").write_text(
        json.dumps({"method": "freqprior", "habit": 1, "home": 1, "object": "Mug"}) + "\n"
    )
    assert compare.main([str(a), str(other)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "random is an ObjNav run, freqprior a distributional one" in err
    assert compare.main([str(a)]) == 2 and "at least two runs" in capsys.readouterr().err


def test_result_files_compare_as_their_runs_do(tmp_path, capsys):
    """benchmarks/results files: an ObjNav result pairs episode by episode with the same differences as its run
    folders; a distributional file names its method after a colon; files without what pairing needs are
    refused in one line."""
    runs = {
        name: write_objnav_run(tmp_path / name, name, depths_of(seed, rate))
        for name, seed, rate in (("weak", 3, 0.15), ("good", 4, 0.6))
    }
    files = {name: write_objnav_result(tmp_path / f"{name}.json", folder) for name, folder in runs.items()}
    assert compare.main([str(runs["weak"]), str(runs["good"]), "--plot", str(tmp_path / "a.png")]) == 0
    from_folders = verdicts(capsys.readouterr().out)
    assert compare.main([str(files["weak"]), str(files["good"]), "--plot", str(tmp_path / "b.png")]) == 0
    from_files = verdicts(capsys.readouterr().out)
    assert from_files["SR@1"] == from_folders["SR@1"] == ["better"]
    assert all(from_files[m] == from_folders[m] for m in ("SR@5", "SR@10", "mSR", "mSPL"))
    assert compare.main([f"{files['weak']}:weak", str(files["good"])]) == 2
    assert "an ObjNav result holds one method" in capsys.readouterr().err
    older = json.loads(files["weak"].read_text())
    del older["per_episode"]["home_seed"]
    (tmp_path / "older.json").write_text(json.dumps(older))
    assert compare.main([str(tmp_path / "older.json"), str(files["good"])]) == 2
    assert "holds no homes of its episodes" in capsys.readouterr().err

    target = tmp_path / "distributional_habit1.json"
    for method, minfde in (("freqprior", 0.2), ("flowmaps", 0.1)):
        folder = tmp_path / f"d_{method}"
        folder.mkdir()
        (folder / "summary.json").write_text(
            json.dumps({"habits": [1], "split": "minival", "methods": {method: {"minFDE": minfde}}})
        )
        rows = [
            {"method": method, "habit": 1, "home": home, "object": "Apple", "minFDE": minfde + 0.01 * home}
            for home in range(HOMES)
        ]
        (folder / "rows.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
        add_distributional_result(target, folder, method, 1)
    assert compare.main([f"{target}:freqprior", f"{target}:flowmaps", "--plot", str(tmp_path / "c.png")]) == 0
    assert verdicts(capsys.readouterr().out)["minFDE"] == ["better"]
    assert compare.main([str(target), f"{target}:flowmaps"]) == 2
    assert "holds the methods flowmaps, freqprior; name one" in capsys.readouterr().err


def test_distributional_runs_pair_object_by_object_and_lower_minfde_is_better(data_root, tmp_path, capsys):
    """The real protocol on the tiny data set's two minival homes: FreqPrior against the point predictor
    EmpiricalMean (minFDE about 0.4 against 1.1 m), both methods of one run, named after a colon."""
    out = tmp_path / "d"
    args = ["--habit", "1", "--methods", "empirical_mean,freqprior", "--data", str(data_root), "--out", str(out)]
    assert distributional.main(args) == 0
    summary = json.loads((out / "summary.json").read_text())["methods"]["freqprior"]
    record = summary["per_habit"]["1"]["intervals"]
    assert record["interval"] == "95% percentile bootstrap over homes" and record["homes"] == 2
    low, high = record["bounds"]["minFDE"]
    assert low <= summary["minFDE"] <= high and summary["intervals"]["bounds"] == record["bounds"]
    capsys.readouterr()
    assert compare.main([f"{out}:empirical_mean", f"{out}:freqprior", "--plot", str(tmp_path / "d.png")]) == 0
    captured = capsys.readouterr()
    table = verdicts(captured.out)
    assert table["minFDE"] == ["better"] and table["Rec@1"] == ["better"] and "Density" not in table
    assert "warning: 2 homes a habit" in captured.err
    assert compare.main([str(out), f"{out}:freqprior"]) == 2
    assert "holds the methods empirical_mean, freqprior; name one" in capsys.readouterr().err


def test_objnav_runs_of_the_real_protocol_record_intervals_and_compare(data_root, tmp_path, monkeypatch, capsys):
    """Two episodes in each of the tiny data set's two minival homes, the oracle posterior against random."""
    specs = episode_specs(data_root, 1, seed=0)
    homes = list(dict.fromkeys(s.home_seed for s in specs))
    chosen = [s for home in homes for s in [s for s in specs if s.home_seed == home][:2]]
    monkeypatch.setattr(objnav, "episode_specs", lambda *args, **kwargs: chosen)
    runs = {}
    for method in ("random", "oracle_posterior"):
        runs[method] = tmp_path / method
        base = ["--habit", "1", "--method", method, "--no-mcap", "--workers", "1", "--data", str(data_root)]
        assert objnav.main(base + ["--out", str(runs[method])]) == 0
    record = json.loads((runs["random"] / "summary.json").read_text())["intervals"]
    assert record["homes"] == 2 and record["resamples"] == 2000 and record["seed"] == 0
    assert all(0 <= low <= high for low, high in record["bounds"].values())
    assert "[" in (runs["random"] / "table.md").read_text()  # the table shows the intervals
    capsys.readouterr()
    assert compare.main([str(runs["random"]), str(runs["oracle_posterior"]), "--plot", str(tmp_path / "o.png")]) == 0
    out = capsys.readouterr().out
    assert "ObjNav, habit 1 (minival): 4 episodes of 2 homes, paired" in out
    table = verdicts(out)  # over two homes: both homes' differences of one sign
    assert table["mSR"] == table["mSPL"] == table["steps"] == ["better"]
    assert (tmp_path / "o.png").stat().st_size > 20_000


def test_rows_that_are_not_a_runs_are_one_line(tmp_path, capsys):
    a = write_objnav_run(tmp_path / "a", "random", depths_of(8, 0.2))
    for name, text in (
        ("torn", '{"index": 0, "habit"\n'),
        ("foreign", '{"index": 0, "colour": "red"}\n'),
        ("empty", ""),
    ):
        (tmp_path / name).mkdir()
        (tmp_path / name / "episodes.jsonl").write_text(text)
        assert compare.main([str(a), str(tmp_path / name)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and str(tmp_path / name / "episodes.jsonl") in err and "Traceback" not in err
