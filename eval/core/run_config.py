"""Typed run configurations as JSON, for run.json: a dataclass's fields with paths as strings and nested
dataclasses as dicts, and back (`to_json`, `from_json`)."""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path


def _plain(value):
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    return value


def to_json(config) -> dict:
    """Every field of `config` in JSON's types."""
    return {f.name: _plain(getattr(config, f.name)) for f in dataclasses.fields(config)}


def _typed(hint, value):
    if value is None:
        return None
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (types.UnionType, typing.Union):
        return _typed(next(a for a in args if a is not type(None)), value)
    if hint is Path:
        return Path(value)
    if origin is tuple:
        return tuple(_typed(args[0], v) for v in value)
    if dataclasses.is_dataclass(hint):
        return from_json(hint, value)
    return value


def from_json(cls, values: dict):
    """A `cls` from `to_json`'s output; keys that are not fields of `cls` are left out."""
    hints = typing.get_type_hints(cls)
    known = {f.name for f in dataclasses.fields(cls)}
    return cls(**{k: _typed(hints[k], v) for k, v in values.items() if k in known})
