"""The README's results tables are the rendering of benchmarks/results/ and nothing typed by hand."""

from __future__ import annotations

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
