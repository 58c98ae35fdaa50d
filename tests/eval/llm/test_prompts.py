"""The paper's prompts, filled from a query, and the forgiving parse of a ranking reply."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from eval.llm.prompts import elapsed, parse_ranking, ranking_prompt, timestamp
from eval.protocol import query_at
from sim.dataset import home_path, load_home, load_minival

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
    away = dataclasses.replace(query, assignment=np.where(np.arange(len(query.assignment)) == 0, -1,
                                                          query.assignment))
    assert "the Apple is not on any of the listed receptacles." in ranking_prompt(away, 10)[1]


def test_timestamps_and_elapsed_time():
    assert timestamp(0) == "Week 1, Monday 00:00"
    assert timestamp(24 * 7 + 24 * 5 + 13) == "Week 2, Saturday 13:00"
    assert elapsed(1) == "0 days and 1 hour" and elapsed(49) == "2 days and 1 hour" and elapsed(48) == "2 days and 0 hours"


@pytest.mark.parametrize("reply, ranked, repairs", [
    ("Sofa_1\nBed_2\nDesk_3", ["Sofa_1", "Bed_2", "Desk_3"], {}),
    ("- Sofa_1\n2. Bed_2\n`Desk_3`", ["Sofa_1", "Desk_3", "Bed_2"], {"unknown_id": 1, "completed": 1}),
    ("Sofa_1\nSofa_1\nBed_2\nDesk_3", ["Sofa_1", "Bed_2", "Desk_3"], {"duplicate": 1}),
    ("", ["Desk_3", "Bed_2", "Sofa_1"], {"completed": 3}),
    ("Sofa_1\nBed_2\nDesk_3\nTable_4", ["Sofa_1", "Bed_2", "Desk_3"], {"truncated": 1}),
])
def test_replies_are_repaired_and_every_repair_counted(reply, ranked, repairs):
    ids, fallback = ["Sofa_1", "Bed_2", "Desk_3", "Table_4"], ["Desk_3", "Bed_2", "Sofa_1", "Table_4"]
    got, counted = parse_ranking(reply, ids, fallback, top=3)
    assert got == ranked
    assert {k: v for k, v in counted.items() if v} == repairs
