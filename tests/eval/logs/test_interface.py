"""The logger interface is declared once (`EpisodeLog`) and both loggers keep to it; the outcome's schema
is the episode row's fields."""

from __future__ import annotations

import inspect

import pytest

from eval.core.records import EpisodeResult, EpisodeSpec
from eval.logs.interface import EpisodeLog, NullLogger
from eval.logs.schemas import OUTCOME_SCHEMA, json_type
from eval.logs.writer import EpisodeLogger

RECORDS = [name for name, value in vars(EpisodeLog).items() if callable(value) and not name.startswith("_")]


def test_the_interface_names_every_record_the_runner_writes():
    assert set(RECORDS) == {
        "metadata",
        "scene",
        "pose",
        "image",
        "predictions",
        "belief",
        "path",
        "event",
        "llm",
        "outcome",
    }


@pytest.mark.parametrize("logger", [NullLogger, EpisodeLogger])
@pytest.mark.parametrize("record", RECORDS)
def test_each_logger_takes_every_record_with_the_interfaces_parameters(logger, record):
    declared = inspect.signature(getattr(EpisodeLog, record))
    implemented = inspect.signature(getattr(logger, record))
    assert list(implemented.parameters) == list(declared.parameters), f"{logger.__name__}.{record}"
    assert [p.default for p in implemented.parameters.values()] == [p.default for p in declared.parameters.values()]


def test_both_loggers_are_episode_logs(tmp_path):
    assert isinstance(NullLogger(), EpisodeLog)
    with EpisodeLogger(tmp_path / "episode.mcap") as logger:
        assert isinstance(logger, EpisodeLog)


def test_the_outcome_schema_has_exactly_the_rows_fields():
    """A test-split row has every field; a minival row names no split (rows without one are minival's)."""
    spec = EpisodeSpec(0, 2, 2_000_000, 0, 1, 2, (0.0, 0.0, 0.0), "test")
    row = EpisodeResult(spec, "random", "Apple", None, 3, 1.0, 2.0, "step_budget", 1, 0.1).to_row()
    assert set(OUTCOME_SCHEMA["properties"]) == set(row) and row["split"] == "test"
    minival = EpisodeResult(
        EpisodeSpec(0, 2, 1_000_000, 0, 1, 2, (0.0, 0.0, 0.0)), "random", "Apple", 1, 3, 1.0, 2.0, None, 1, 0.1
    )
    assert set(OUTCOME_SCHEMA["properties"]) - set(minival.to_row()) == {"split"}
    assert OUTCOME_SCHEMA["properties"]["found_depth"]["type"] == ["integer", "null"]


def test_an_annotation_without_a_json_type_is_named():
    with pytest.raises(TypeError, match="set"):
        json_type(set)
