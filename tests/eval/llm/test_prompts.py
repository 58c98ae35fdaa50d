"""The paper's prompts, filled from a query, and the forgiving parse of a ranking reply."""

import dataclasses
import math
from pathlib import Path

from sim.dataset import home_path, load_home, load_minival

import numpy as np
import pytest

from eval.core.protocol import query_at
from eval.llm.prompts import (
    elapsed,
    habit_hint,
    parse_probabilities,
    parse_ranking,
    probability_prompt,
    ranking_prompt,
    timestamp,
)

GOLDEN = Path(__file__).with_name("golden_llm_prior_prompt.txt")


@pytest.fixture(scope="module")
def query(data_root):
    record = load_home(home_path(data_root, 1, "val", load_minival(data_root, 1)[0]))
    return query_at(record.home, 1, record.assignment, record.boxes, 0, 10, 40)


def test_the_prompt_is_the_papers_template_filled_in(query):
    """The golden file is the template of docs/reference/llm_baselines.md filled for this query."""
    system, user = ranking_prompt(query, 5)
    assert f"{system}\n---\n{user}\n" == GOLDEN.read_text()
    assert "the top 5 most likely receptacles" in user and user.count("\n- ") == len(query.home.receptacles)


def test_an_object_on_no_receptacle_is_said_so(query):
    away = dataclasses.replace(query, assignment=np.where(np.arange(len(query.assignment)) == 0, -1, query.assignment))
    assert "the Apple is not on any of the listed receptacles." in ranking_prompt(away, 10)[1]


def test_timestamps_and_elapsed_time():
    assert timestamp(0) == "Week 1, Monday 00:00"
    assert timestamp(24 * 7 + 24 * 5 + 13) == "Week 2, Saturday 13:00"
    assert (
        elapsed(1) == "0 days and 1 hour" and elapsed(49) == "2 days and 1 hour" and elapsed(48) == "2 days and 0 hours"
    )


@pytest.mark.parametrize(
    "reply, ranked, repairs",
    [
        ("Sofa_1\nBed_2\nDesk_3", ["Sofa_1", "Bed_2", "Desk_3"], {}),
        ("- Sofa_1\n2. Bed_2\n`Desk_3`", ["Sofa_1", "Bed_2", "Desk_3"], {"numbered": 1}),
        ("1. Sofa_1\n2) Bed_2\n(3) Desk_3", ["Sofa_1", "Bed_2", "Desk_3"], {"numbered": 3}),
        ("**Sofa_1**\n__Bed_2__\n* Desk_3", ["Sofa_1", "Bed_2", "Desk_3"], {"markup": 2}),
        ("Sofa_1:\nBed_2 (most likely)\nDesk_3 - it is often there", ["Sofa_1", "Bed_2", "Desk_3"], {"annotated": 3}),
        ("sofa_1\nBED_2\nDesk_3.", ["Sofa_1", "Bed_2", "Desk_3"], {"case": 2}),
        ("Sofa_1, bed_2; Desk_3", ["Sofa_1", "Bed_2", "Desk_3"], {"comma_separated": 1, "case": 1}),
        (
            "Here are the top 3:\n1. **Sofa_1**: it sits there, mostly\n2. Bed_2",
            ["Sofa_1", "Bed_2", "Desk_3"],
            {"unknown_id": 1, "numbered": 2, "markup": 1, "annotated": 1, "completed": 1},
        ),
        ("Sofa_1\nSofa_1\nBed_2\nDesk_3", ["Sofa_1", "Bed_2", "Desk_3"], {"duplicate": 1}),
        ("", ["Desk_3", "Bed_2", "Sofa_1"], {"completed": 3}),
        ("Sofa_1\nBed_2\nDesk_3\nTable_4", ["Sofa_1", "Bed_2", "Desk_3"], {"truncated": 1}),
    ],
)
def test_replies_are_repaired_and_every_repair_counted(reply, ranked, repairs):
    ids, fallback = ["Sofa_1", "Bed_2", "Desk_3", "Table_4"], ["Desk_3", "Bed_2", "Sofa_1", "Table_4"]
    got, counted = parse_ranking(reply, ids, fallback, top=3)
    assert got == ranked
    assert {k: v for k, v in counted.items() if v} == repairs


def test_the_probability_prompt_carries_the_habit_hint_and_the_papers_wording(query):
    system, user = probability_prompt(query)
    assert system.startswith("You are an expert assistant that estimates where household objects")
    assert user.startswith("Behavioral context: This Apple has a few favorite places. Most often on ")
    assert user.split("\n")[0].endswith("%).") and ". Also, on Week 1, Monday 10:00, the Apple is on" in user.replace(
        "\n", " "
    )
    assert user.endswith("Use every receptacle id from the list, no extra commentary or numbering.")
    assert "`<receptacle_id>\\t<probability>`" in user


def test_the_habit_hints_follow_the_history(query):
    history = query.history_assignment[:, query.target]
    favourite = np.bincount(history[history >= 0]).argmax()
    assert f"Most often on {query.home.receptacles[favourite].cls}_{favourite} (" in habit_hint(query)
    balanced = dataclasses.replace(query, habit=2)
    assert habit_hint(balanced) == (
        "This Apple doesn't have a favorite spot. It is equally likely to be on any receptacle it can sit on"
    )
    moved = dataclasses.replace(query, habit=3, history_assignment=np.array([[4], [2], [2], [7], [2]]), target=0)
    names = [f"{query.home.receptacles[r].cls}_{r}" for r in (2, 7, 4)]
    assert habit_hint(moved).endswith(f"Recently seen at {', '.join(names)}")


def test_probability_replies_are_repaired_and_counted():
    ids = ["Sofa_1", "Bed_2", "Desk_3"]
    weights, repairs = parse_probabilities("Sofa_1\t0.5\nBed_2: 30%\nTable_9\t0.2\nSofa_1\t0.9\nDesk_3\t-1", ids)
    assert weights == {"Sofa_1": 0.5, "Bed_2": 30.0, "Desk_3": 0.0}
    assert {k: v for k, v in repairs.items() if v} == {"unknown_id": 1, "duplicate": 1, "bad_number": 1}
    weights, repairs = parse_probabilities("Bed_2 lots", ids)
    assert (
        weights == {"Sofa_1": 0.0, "Bed_2": 0.0, "Desk_3": 0.0}
        and repairs["missing"] == 2
        and repairs["bad_number"] == 1
    )


LGX_GOLDEN = Path(__file__).with_name("golden_tap_lgx_prompt.txt")


def test_the_lgx_prompt_is_the_papers_template_filled_in(query):
    """The golden file is the TAP-LGX template of docs/reference/llm_baselines.md for this query's memory
    seed (the last 3 hours up to tau) and one step entry."""
    from eval.llm.prompts import lgx_prior_memory, lgx_prompt, lgx_step_memory

    memory = lgx_prior_memory(query)[-3:] + [
        lgx_step_memory(1, (1.04, 2.51, -math.pi / 2), ["Sink", "Mug"], "went toward Sink")
    ]
    system, user = lgx_prompt(query, memory, ["CounterTop", "Chair"])
    assert f"{system}\n---\n{user}\n" == LGX_GOLDEN.read_text()
    assert len(lgx_prior_memory(query)) == query.tau + 1


def test_probability_replies_in_list_formats_are_read_and_counted():
    ids = ["Sofa_1", "Bed_2", "Desk_3"]
    weights, repairs = parse_probabilities("1. **sofa_1**: 0.5\n2) Bed_2 = 1e-1\n- Desk_3\t0.4", ids)
    assert weights == {"Sofa_1": 0.5, "Bed_2": 0.1, "Desk_3": 0.4}
    assert {k: v for k, v in repairs.items() if v} == {"numbered": 2, "markup": 1, "case": 1}


def test_a_target_never_on_a_receptacle_gets_a_hint_not_an_error(query):
    never = dataclasses.replace(query, history_assignment=np.full_like(query.history_assignment, -1))
    assert habit_hint(never) == (
        "This Apple has a few favorite places, but it has not been seen on a listed receptacle before"
    )
    assert habit_hint(dataclasses.replace(never, habit=3)).endswith(
        "It has not been seen on a listed receptacle before"
    )
    assert probability_prompt(never)[1].startswith("Behavioral context: This Apple has a few favorite places, but")


def test_a_mostly_repaired_run_gets_a_console_warning_and_a_clean_one_none():
    from eval.llm.prompts import merge_repair_summaries, repair_summary, repair_warning

    clean = {"repairs": {"unknown_id": 0}}
    numbered = {"repairs": {"numbered": 10, "unknown_id": 1}}
    assert repair_warning(repair_summary([clean, clean, numbered])) is None
    assert repair_warning({}) is None
    line = repair_warning(merge_repair_summaries([repair_summary([numbered, numbered]), repair_summary([clean])]))
    assert line.startswith("warning: 2 of 3 LLM replies (67%) were not in the asked format") and "\n" not in line
    assert "numbered 20, unknown_id 2" in line and "inspect_log.py" in line


def test_search_repairs_count_in_the_summary_but_repair_no_reply():
    from eval.llm.prompts import repair_summary

    summary = repair_summary(
        [
            {"repairs": {"not_json": 0, "nothing_visible": 2}},
            {"asked": False, "repairs": {"nothing_visible": 1}},
        ]
    )
    assert summary == {
        "llm_replies": 1,
        "llm_repairs": {"not_json": 0, "nothing_visible": 3},
        "llm_replies_repaired": 0,
    }
