"""The README's results tables are the rendering of benchmarks/results/ and nothing typed by hand."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from eval.results import readme_tables

REPO = Path(__file__).resolve().parents[1]


def test_every_generated_block_of_the_readme_equals_its_rendering(capsys):
    assert readme_tables.main(["--readme", str(REPO / "README.md"), "--check"]) == 0, capsys.readouterr().err


def test_a_block_is_rewritten_between_its_markers_and_one_without_results_is_kept():
    module = readme_tables
    text = (
        "intro\n<!-- begin generated: a (note) -->\nold a\n<!-- end generated: a -->\nmiddle\n"
        "<!-- begin generated: b -->\nold b\n<!-- end generated: b -->\n"
    )
    new, missing = module.rewrite(text, {"a": "| new |"})
    assert new == (
        "intro\n<!-- begin generated: a (note) -->\n\n| new |\n\n<!-- end generated: a -->\nmiddle\n"
        "<!-- begin generated: b -->\nold b\n<!-- end generated: b -->\n"
    )
    assert missing == ["b"]
    assert module.rewrite(new, {"a": "| new |"})[0] == new  # rendering twice changes nothing


def test_check_fails_on_a_changed_number_and_names_the_block(tmp_path, capsys):
    readme = tmp_path / "README.md"
    text = (REPO / "README.md").read_text()
    start = text.index("<!-- begin generated: habit1 ")
    row = text.index("| flowmaps |", start)
    cell = text.index("|", row + 12)
    readme.write_text(text[: cell + 2] + "9" + text[cell + 3 :])  # the first digit of flowmaps' first number
    module = readme_tables
    assert module.main(["--readme", str(readme), "--check"]) == 1
    assert "block habit1 differs" in capsys.readouterr().err
    assert module.main(["--readme", str(readme)]) == 0
    assert readme.read_text() == text


def test_a_table_names_the_mujoco_release_of_its_result_files():
    measured = {"provenance": {"machine": {"mujoco": "4.2.0"}}}
    stamped = {"stamp": {"machine": {"mujoco": "4.2.0"}}}
    assert readme_tables.mujoco_release(measured) == readme_tables.mujoco_release(stamped) == "4.2.0"
    assert readme_tables.mujoco_release({}) == readme_tables.UNRECORDED_MUJOCO  # files that predate the record
    assert readme_tables.release_label({"a": measured, "b": stamped}) == (", MuJoCo 4.2.0", "")
    header, note = readme_tables.release_label({"a": measured, "b": {}, "c": stamped})
    assert header == "" and note == "Physics: MuJoCo 4.0.0 (b); MuJoCo 4.2.0 (a, c)"
    table = readme_tables.nav_table({"flowmaps": {"summary": _SUMMARY, **measured}}, 2)
    assert table.startswith("| habit 2, MuJoCo 4.2.0 | SR@1 |")


_SUMMARY = {
    "episodes": 1,
    **{f"{c}@{k}": 0.5 for c in ("SR", "SPL") for k in (1, 5, 10)},
    "mSR": 0.5,
    "mSPL": 0.5,
    "path_length_m": 1.0,
    "steps": 10.0,
}


def test_a_cell_shows_its_interval_where_the_result_file_records_one():
    bounds = {c: [0.4, 0.6] for c in _SUMMARY if c != "episodes"}
    measured = {"summary": _SUMMARY, "intervals": {"interval": "95% percentile bootstrap over homes", "bounds": bounds}}
    table = readme_tables.nav_table({"flowmaps": measured, "random": {"summary": _SUMMARY}}, 2)
    assert "| flowmaps | 50.0 [40.0, 60.0] | 50.0 [40.0, 60.0] |" in table and "| 1.0 [0.4, 0.6] |" in table
    assert "| random | 50.0 | 50.0 |" in table  # a file of means only: its cells carry no interval
    values = {"minFDE": 0.15, "Rec@1": 0.9, "intervals": {"bounds": {"minFDE": [0.12, 0.19]}}}
    row = readme_tables.dist_table({"flowmaps": values}, 2).splitlines()[2]
    assert row.startswith("| flowmaps | 0.150 [0.120, 0.190] | 0.900 |")


def _pages(folder: Path) -> tuple[Path, Path]:
    """Copies of README.md and docs/results.md in `folder`, as the tables command writes them, the results
    page without its development split's section (which the command writes where a block is missing)."""
    readme, page = folder / "README.md", folder / "docs" / "results.md"
    page.parent.mkdir(parents=True)
    readme.write_text((REPO / "README.md").read_text())
    text = (REPO / "docs" / "results.md").read_text()
    page.write_text(text.split("\n" + readme_tables.DEVELOPMENT_HEADING)[0])
    return readme, page


def _minival_results(folder: Path) -> Path:
    """A copy of benchmarks/results without the test split's files (and without figures and trials)."""
    shutil.copytree(
        readme_tables.RESULTS, folder, ignore=shutil.ignore_patterns("*.png", "ablations", "trials", "*_test.json")
    )
    return folder


def _block(text: str, name: str) -> str:
    return next(m["body"] for m in readme_tables.BLOCK.finditer(text) if m["name"] == name)


def _test_split_run(summary_value: float, homes: int = 100, found: int | None = None) -> dict:
    """A synthetic ObjNav result of the test split: every rate `summary_value`, intervals over `homes` homes,
    and two episodes a home, the first found at goal `found` (None: neither found)."""
    summary = {**_SUMMARY, **{c: summary_value for c in _SUMMARY if "SR" in c or "SPL" in c}}
    per_episode = {
        "split": "test",
        "index": list(range(2 * homes)),
        "home_seed": [2_000_000 + i // 2 for i in range(2 * homes)],
        "found_depth": [found, None] * homes,
        "spl_found": [1.0] * (2 * homes),
    }
    return {
        "habit": 2,
        "split": "test",
        "summary": summary,
        "intervals": {"homes": homes, "bounds": None},
        "failures": {},
        "per_episode": per_episode,
    }


def test_without_test_split_files_the_headline_is_minival_unlabelled_and_no_development_block(tmp_path):
    results = _minival_results(tmp_path / "results")
    readme, page = _pages(tmp_path / "pages")
    assert readme_tables.main(["--readme", str(readme), "--results", str(results)]) == 0
    assert "dev-habit" not in page.read_text()
    for habit in (1, 2, 3):
        headline = _block(readme.read_text(), f"habit{habit}")
        assert f"| habit {habit} | minFDE |" in headline and "test split" not in headline
    written = readme.read_bytes(), page.read_bytes()
    assert readme_tables.main(["--readme", str(readme), "--results", str(results)]) == 0
    assert (readme.read_bytes(), page.read_bytes()) == written


def test_test_split_files_take_the_headline_and_move_minival_to_the_development_block(tmp_path, capsys):
    results = _minival_results(tmp_path / "results")
    readme, page = _pages(tmp_path / "pages")
    assert readme_tables.main(["--readme", str(readme), "--results", str(results)]) == 0
    original = readme.read_text()  # every headline block on minival, whichever habits the checkout has on test
    for method, rate, found in (("flowmaps", 0.123, 1), ("random", 0.045, None)):
        (results / f"objnav_habit2_{method}_test.json").write_text(json.dumps(_test_split_run(rate, found=found)))
    minival = f"{100 * json.loads((results / 'objnav_habit2_flowmaps.json').read_text())['summary']['SR@1']:.1f}"
    assert readme_tables.main(["--readme", str(readme), "--results", str(results), "--check"]) == 1
    assert "block dev-habit2 is missing" in capsys.readouterr().err
    assert readme_tables.main(["--readme", str(readme), "--results", str(results)]) == 0

    headline = _block(readme.read_text(), "habit2")
    assert "| habit 2, test split, 100 homes, MuJoCo 4.0.0 | SR@1 |" in headline
    assert "| flowmaps | 12.3 |" in headline and "| random | 4.5 |" in headline
    assert "| homer |" not in headline and f"| flowmaps | {minival}" not in headline  # no minival row
    assert "| habit 2 |" not in headline  # the distributional and receptacle tables have no test files yet
    assert (  # the claim is the comparison's: the paired difference, its interval over homes, the verdict
        "- SR@1: flowmaps 12.3 vs best non-oracle random 4.5 -> ranks 1 of 2 non-oracle methods, difference to "
        "random +50.0 [+50.0, +50.0] pts over 100 homes: better"
    ) in headline
    development = _block(page.read_text(), "dev-habit2")
    assert "| habit 2, minival split, 25 homes, MuJoCo 4.2.0 | SR@1 |" in development
    assert f"| flowmaps | {minival} [" in development and "| habit 2, minival split, 25 homes | minFDE |" in development
    assert page.read_text().count("## The development split (minival)") == 1
    for habit in (1, 3):  # the habits without test files keep their minival blocks, unlabelled
        assert _block(readme.read_text(), f"habit{habit}") == _block(original, f"habit{habit}")
        assert f"dev-habit{habit}" not in page.read_text()

    written = readme.read_text(), page.read_text()
    assert readme_tables.main(["--readme", str(readme), "--results", str(results), "--check"]) == 0
    assert readme_tables.main(["--readme", str(readme), "--results", str(results)]) == 0
    assert (readme.read_text(), page.read_text()) == written  # rendering again changes nothing


def test_the_compute_table_counts_finished_runs_by_table_against_the_plan(tmp_path):
    record = {
        "split": "test",
        "runs": {
            "objnav_habit2_homer": {"table": "objnav", "wall_s": 3600.0, "cpu_s": 1800.0, "finished": True},
            "objnav_habit2_sgm": {"table": "objnav", "wall_s": 360.0, "cpu_s": 300.0, "finished": False},
            "distributional_habit2_flowmaps": {
                "table": "distributional",
                "wall_s": 720.0,
                "cpu_s": 720.0,
                "finished": True,
            },
        },
    }
    for entry in record["runs"].values():
        entry |= {"cpu": "AMD EPYC", "cores": 2, "workers": 1}
    assert readme_tables.compute_table(tmp_path) == ""  # no record, no table
    (tmp_path / "make_results_test.json").write_text(json.dumps(record))
    lines = readme_tables.compute_table(tmp_path).splitlines()
    assert "| objnav | 1 of 27 | 1.00 | 0.50 |" in lines  # the unfinished attempt does not count
    assert "| distributional | 1 of 15 | 0.20 | 0.20 |" in lines and "| receptacle | 0 of 6 | 0.00 | 0.00 |" in lines
    assert "| all | 2 of 69 | 1.20 | 0.70 |" in lines
    assert "AMD EPYC, 2 cores; workers: 2 runs on 1" in lines[-1]


def test_the_shipped_models_table_reads_each_habits_checkpoint(tmp_path):
    """Each habit's row names the recipe its checkpoint holds, value for value, and its steps and losses; a habit
    without a shipped checkpoint has no row."""
    for habit in (1, 3):
        (tmp_path / f"habit{habit}" / "cpu").mkdir(parents=True)
        shutil.copy(
            REPO / "checkpoints" / f"habit{habit}" / "cpu" / "checkpoint.json", tmp_path / f"habit{habit}" / "cpu"
        )
    held = tmp_path / "habit3" / "cpu" / "checkpoint.json"
    metadata = json.loads(held.read_text())
    metadata["step"] = 1234
    metadata["config"]["network"]["query_box"] = True  # habit 3's recipe with the box: the `cpu` recipe
    metadata["info"]["validation"]["network"]["validation_loss"] = 0.5
    metadata["info"]["exported"] = "2030-01-01"
    held.write_text(json.dumps(metadata))
    rows = readme_tables.shipped_models_table(tmp_path).splitlines()[2:]
    assert [row.split(" | ")[0] for row in rows] == ["| 1", "| 3"]
    assert rows[0].startswith("| 1 | `cpu_long` | 27000 | 8000 | ")
    assert rows[1].startswith("| 3 | `cpu` | 1234 | 8000 | 0.5000 | ") and rows[1].endswith(" | 2030-01-01 |")
