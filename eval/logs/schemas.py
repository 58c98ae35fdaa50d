"""The episode logs' topics, frames and JSON schemas: what every MCAP episode log holds.

The outcome's schema is derived from `eval.core.records` (the episode row), so the log and
`episodes.jsonl` cannot drift apart; the metadata's from the episode spec plus what the runner adds.
"""

from __future__ import annotations

import dataclasses
import types
import typing

import foxglove
from foxglove.channels import CompressedImageChannel, FrameTransformsChannel, LogChannel, SceneUpdateChannel

from eval.core.records import EpisodeResult, EpisodeSpec

WORLD, BASE, CAMERA = "world", "base", "camera"
TOPICS = {
    "/tf": "foxglove.FrameTransforms",
    "/camera/image": "foxglove.CompressedImage",
    "/scene": "foxglove.SceneUpdate",
    "/predictions/samples": "foxglove.SceneUpdate",
    "/predictions/goals": "foxglove.SceneUpdate",
    "/belief": "foxglove.SceneUpdate",
    "/paths": "foxglove.SceneUpdate",
    "/events": "foxglove.Log",
    "/llm": "flowmaps.LLMExchange",
    "/episode/metadata": "flowmaps.EpisodeMetadata",
    "/episode/outcome": "flowmaps.EpisodeOutcome",
}
_NUMBER, _INT, _STRING = {"type": "number"}, {"type": "integer"}, {"type": "string"}
_NULLABLE_INT = {"type": ["integer", "null"]}
_VECTOR = {"type": "array", "items": _NUMBER}
_BOX = {
    "type": "array",
    "items": _NUMBER,
    "minItems": 6,
    "maxItems": 6,
    "description": "(cx, cy, cz, sx, sy, sz) in metres",
}
_SCALARS = {bool: "boolean", int: "integer", float: "number", str: "string", dict: "object", list: "array"}


def json_type(hint) -> dict:
    """The JSON schema of a field's type annotation: scalars, `X | None`, tuples and lists of numbers, dicts."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (types.UnionType, typing.Union):
        (inner,) = (json_type(arg) for arg in args if arg is not type(None))
        return {**inner, "type": [inner["type"], "null"]}
    if origin in (tuple, list):
        return {"type": "array", "items": json_type(args[0])} if args else {"type": "array"}
    if origin is dict:
        return {"type": "object"}
    if hint in _SCALARS:
        return {"type": _SCALARS[hint]}
    raise TypeError(f"no JSON schema for the annotation {hint!r}; extend eval.logs.schemas.json_type")


def _properties(cls, details: dict[str, dict], skip: tuple[str, ...] = ()) -> dict[str, dict]:
    hints = typing.get_type_hints(cls)
    return {
        f.name: {**json_type(hints[f.name]), **details.get(f.name, {})}
        for f in dataclasses.fields(cls)
        if f.name not in skip
    }


_SPEC_DETAILS = {
    "start": {"description": "(x, y, yaw) of the start pose"},
    "split": {"description": "the split of the home; an outcome without one is minival's"},
}
_OUTCOME_DETAILS = {
    "found_depth": {"description": "rank of the goal at which the target was seen; null: not found"},
    "failure": {"enum": [None, "mode_exhaustion", "step_budget"]},
    "goals": {
        "description": "the ranked goals, best first",
        "items": {
            "type": "object",
            "properties": {
                "rank": _INT,
                "point": _VECTOR,
                "mass": {"type": ["number", "null"]},
                "receptacle": _NULLABLE_INT,
                "visited": {"type": "boolean"},
            },
        },
    },
    "notes": {
        "description": "the method's notes on the episode (an LLM's prompt, reply, repairs; the belief search's plans)"
    },
}
# JSON schemas of the two episode records: every field the runner writes, so Foxglove and readers know them.
METADATA_SCHEMA = {
    "title": TOPICS["/episode/metadata"],
    "type": "object",
    "description": "episode configuration",
    "properties": {
        "method": _STRING,
        **_properties(EpisodeSpec, _SPEC_DETAILS),
        "target_class": _STRING,
        "shortest_path_m": _NUMBER,
        "budget": _INT,
        "target_box_tau": _BOX,
        "target_box_tau_f": _BOX,
        "provenance": {"type": "object", "description": "checkpoints (path, sha256, config, step), code, options"},
    },
}
OUTCOME_SCHEMA = {
    "title": TOPICS["/episode/outcome"],
    "type": "object",
    "description": "episode result and metrics",
    "properties": {
        **_properties(EpisodeResult, _OUTCOME_DETAILS, skip=("spec",)),
        **_properties(EpisodeSpec, _SPEC_DETAILS),
    },
}
LLM_SCHEMA = {
    "title": TOPICS["/llm"],
    "type": "object",
    "description": "one request to the LLM and its reply",
    "properties": {
        "step": {**_NULLABLE_INT, "description": "the exploration step that asked (TAP-LGX); null: once per episode"},
        "system": _STRING,
        "prompt": {**_STRING, "description": "the user prompt"},
        "reply": _STRING,
        "choices": {"type": "array", "items": _STRING, "description": "the set the reply must pick from, if any"},
        "repairs": {
            "type": "object",
            "description": "repairs made to the reply, by kind",
            "additionalProperties": _INT,
        },
    },
}


def episode_channels(context: foxglove.Context) -> dict[str, foxglove.Channel]:
    """The channels of an episode's topics (`TOPICS`) in `context`, by topic, created in this order (the
    order of their records in an MCAP file)."""
    scenes = ("/scene", "/predictions/samples", "/predictions/goals", "/belief", "/paths")
    return {
        "/tf": FrameTransformsChannel("/tf", context=context),
        "/camera/image": CompressedImageChannel("/camera/image", context=context),
        **{topic: SceneUpdateChannel(topic, context=context) for topic in scenes},
        "/events": LogChannel("/events", context=context),
        "/episode/metadata": foxglove.Channel("/episode/metadata", context=context, schema=METADATA_SCHEMA),
        "/episode/outcome": foxglove.Channel("/episode/outcome", context=context, schema=OUTCOME_SCHEMA),
        "/llm": foxglove.Channel("/llm", context=context, schema=LLM_SCHEMA),
    }
