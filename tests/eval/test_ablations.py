"""The ablation tables: summaries per row, paired differences to the base, the two tables."""

import json

import numpy as np
import pytest

from eval import ablations
from eval.core.tables import claims, seed_noise_table


def fake_rows(rng, shift: float, found_rate: float):
    dist = [
        {
            "home": home,
            "object": obj,
            "minFDE": 0.2 + shift + 0.01 * rng.normal(),
            "Rec@1": 0.9,
            "Density": 1.0,
            "Coverage": 1.0,
            "TV": 0.5,
            "JS": 0.2,
        }
        for home in range(3)
        for obj in ("Apple", "Book", "Mug")
    ]
    nav = [
        {
            "index": i,
            "found_depth": 1 if rng.random() < found_rate else None,
            "shortest_path": 5.0,
            "path_length": 6.0,
            "steps": 100,
        }
        for i in range(40)
    ]
    return dist, nav


def fake_records(rng):
    return {
        row: {
            habit: ablations.record(*fake_rows(rng, 0.05 * (row != "ablation"), 0.8 if row == "ablation" else 0.5))
            for habit in ("1", "2")
        }
        for row in ablations.ROWS
    }


def test_rows_are_compared_with_the_base_on_the_same_objects_and_episodes():
    result = ablations.compare(fake_records(np.random.default_rng(0)))
    assert list(result) == list(ablations.ROWS) and "minus_base" not in result["ablation"]
    worse = result["ablation+no_query_class"]
    assert worse["label"] == "no query class" and set(worse["per_habit"]) == {"1", "2"}
    assert worse["minus_base"]["minFDE"]["n"] == 18 and worse["minus_base"]["SR@1"]["n"] == 80
    assert worse["minus_base"]["minFDE"]["mean"] == pytest.approx(0.05, abs=0.01)
    assert worse["minus_base"]["minFDE"]["standard_error"] < 0.01
    expected = np.mean([worse["per_habit"][h]["objnav"]["SR@1"] for h in "12"])
    assert worse["objnav"]["SR@1"] == pytest.approx(expected)
    assert worse["minus_base"]["SR@1"]["mean"] == pytest.approx(
        worse["objnav"]["SR@1"] - result["ablation"]["objnav"]["SR@1"]
    )
    text = ablations.tables(result)
    assert "### Ablations, distributional (mean over habits 1, 2)" in text and "| full model |" in text
    assert "| no query class |" in text and "+0.05" in text and " ± " in text
    assert "\nHabit 1:\n" in text and "\nHabit 2:\n" in text


def test_habits_written_apart_combine_into_one_table(tmp_path):
    records = fake_records(np.random.default_rng(1))
    for habit in ("1", "2"):
        rows = {row: json.loads(json.dumps(habits[habit])) for row, habits in records.items()}
        (tmp_path / f"habit{habit}.json").write_text(json.dumps(rows))
    loaded = ablations.load_records(tmp_path)
    assert ablations.compare(loaded) == ablations.compare(json.loads(json.dumps(records)))
    (tmp_path / "habit2.json").unlink()
    only_one = ablations.compare(ablations.load_records(tmp_path))
    assert set(only_one["ablation"]["per_habit"]) == {"1"}
    assert only_one["ablation+no_scene_class"]["minus_base"]["SR@1"]["n"] == 40


def test_missing_runs_are_one_line(tmp_path, data_root, capsys):
    assert (
        ablations.main(
            [
                "--habits",
                "1",
                "--data",
                str(data_root),
                "--checkpoints",
                str(tmp_path / "none"),
                "--out",
                str(tmp_path / "out"),
                "--workers",
                "1",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: the distributional run of ablation on habit 1 failed")
    assert any("--config ablation" in line for line in err)


def test_the_papers_claims_are_checked_one_at_a_time():
    rng = np.random.default_rng(2)
    harm = {
        "ablation": (0.0, 0.9),
        "ablation+no_query_class": (0.10, 0.2),
        "ablation+no_scene_class": (0.06, 0.6),
        "ablation+no_type_emb": (0.03, 0.8),
        "ablation+no_scene_encoder": (0.01, 0.85),
        "ablation+linear_bbox_emb": (0.01, 0.85),
    }

    def records(harm):
        out = {}
        for row, (shift, rate) in harm.items():
            out[row] = {}
            for habit in ("1", "2"):
                dist, nav = fake_rows(rng, shift, rate)
                nav = [{**r, "found_depth": 1 if r["index"] < int(rate * 40) else None} for r in nav]
                out[row][habit] = ablations.record(dist, nav)
        return out

    lines = claims(ablations.compare(records(harm)))
    assert len(lines) == 5
    assert lines[0].startswith("- Removing the query class hurts most, especially ObjNav") and ": confirmed" in lines[0]
    assert ": confirmed" in lines[1] and ": confirmed" in lines[2]
    assert all(": confirmed" in line and "worse on every habit: yes" in line for line in lines[3:])
    harm["ablation+no_type_emb"] = (0.10, 0.5)  # worse than the scene classes: not mild
    harm["ablation+linear_bbox_emb"] = (-0.02, 0.9)  # no harm at all
    lines = claims(ablations.compare(records(harm)))
    assert "type embedding hurts mildly (less than the scene classes): not confirmed" in lines[2]
    assert "Linear bbox emb hurts less but consistently" in lines[4] and ": not confirmed" in lines[4]


def test_a_habit_joins_the_tables_once_all_its_rows_are_recorded():
    records = fake_records(np.random.default_rng(1))
    del records["ablation+no_type_emb"]["2"]
    assert ablations.complete_habits(records) == ["1"]
    result = ablations.compare(records)
    assert all(set(entry["per_habit"]) == {"1"} for entry in result.values())


def test_rows_evaluated_in_separate_runs_join_the_habits_file(tmp_path, monkeypatch, capsys):
    rng = np.random.default_rng(2)
    evaluated = []

    def run_row(row, habit, args, out):
        evaluated.append(row)
        return fake_rows(rng, 0.05 * (row != "ablation"), 0.7)

    monkeypatch.setattr(ablations, "run_row", run_row)
    out = tmp_path / "out"
    assert ablations.main(["--habits", "2", "--rows", "base", "no_query_class", "--out", str(out)]) == 0
    assert "habit 2: 2 of 6 rows recorded (full model, no query class)" in capsys.readouterr().out
    assert not (out / "ablations.json").exists()
    rest = [name for name in ablations.ROW_NAMES if name not in ("base", "no_query_class")]
    assert ablations.main(["--habits", "2", "--rows", *rest, "--out", str(out)]) == 0
    assert evaluated == list(ablations.ROWS)  # each row evaluated once, over the two runs
    assert list(json.loads((out / "habit2.json").read_text())) == list(ablations.ROWS)
    result = json.loads((out / "ablations.json").read_text())
    assert set(result) == set(ablations.ROWS) and set(result["ablation+no_query_class"]["per_habit"]) == {"2"}


def test_the_retrained_base_is_shown_beside_the_ablations_paired_against_the_base():
    rng = np.random.default_rng(3)
    base, seeded, ablated = (
        ablations.record(*fake_rows(rng, shift, rate)) for shift, rate in ((0.0, 0.8), (0.001, 0.8), (0.05, 0.5))
    )
    noise = {
        "habit": 3,
        "seed": 1,
        "seed_minus_base": ablations.paired({"3": seeded}, {"3": base}),
        "ablation_minus_base": {"no query class": ablations.paired({"3": ablated}, {"3": base})},
    }
    assert noise["seed_minus_base"]["minFDE"]["mean"] == pytest.approx(0.001, abs=0.01)
    lines = seed_noise_table(noise).splitlines()
    assert lines[0] == "| habit 3 | minFDE - base (SE) | SR@1 - base (SE, pts) | SR@10 - base (SE, pts) |"
    assert lines[2].startswith("| full model, seed 1 (retrained) | ") and lines[3].startswith("| no query class | +0.0")
