"""Reading episode logs: every message decoded to a dict, or a log's summary; `LogReadError` names the
file and what is wrong with it. `mcap` with mcap-protobuf-support builds each Foxglove message class from
the descriptors its schema record carries (`FoxgloveDecoder`)."""

from __future__ import annotations

import json
import struct
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from google.protobuf.message import DecodeError
from mcap.decoder import DecoderFactory
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory


class LogReadError(Exception):
    """An episode log that cannot be read; the message names the file and the problem."""


def _as_dict(message) -> dict:
    """A protobuf message as a dict (field name -> value) with proto3 defaults for absent fields: nested
    messages as dicts (None when absent), repeated fields as lists, enums as ints, bytes as bytes."""
    out = {}
    for field in message.DESCRIPTOR.fields:
        value = getattr(message, field.name)
        if field.is_repeated:
            out[field.name] = [_as_dict(v) for v in value] if field.message_type else list(value)
        elif field.message_type:
            out[field.name] = _as_dict(value) if message.HasField(field.name) else None
        else:
            out[field.name] = value
    return out


class FoxgloveDecoder(DecoderFactory):
    """`mcap` decoder for these logs: Foxglove protobuf messages (classes built by mcap-protobuf-support
    from the FileDescriptorSet in their schema record) and JSON messages, both as dicts."""

    def __init__(self) -> None:
        self._protobuf = ProtobufDecoderFactory()

    def decoder_for(self, message_encoding: str, schema) -> Callable[[bytes], dict] | None:
        if message_encoding == "json":
            return json.loads
        decode = self._protobuf.decoder_for(message_encoding, schema)
        return None if decode is None else (lambda data: _as_dict(decode(data)))


@dataclass
class LogSummary:
    """What `inspect_log` prints: topics with schema and count, sim-time span, metadata and outcome."""

    path: Path
    topics: dict[str, tuple[str, int]]  # topic -> (schema name, message count)
    start: float  # seconds of simulated time
    end: float
    metadata: dict | None
    outcome: dict | None

    @property
    def duration(self) -> float:
        return self.end - self.start

    @property
    def message_count(self) -> int:
        return sum(count for _, count in self.topics.values())


_MAGIC = b"\x89MCAP0\r\n"
# What the mcap reader (and protobuf) raise on a file that is not an MCAP file, ends early or holds bad messages.
READ_ERRORS = (McapError, DecodeError, struct.error, ValueError, KeyError, IndexError, EOFError, RuntimeError, OSError)


def _open_reader(path: Path, handle):
    try:
        reader = make_reader(handle, decoder_factories=[FoxgloveDecoder()])
        summary = reader.get_summary()
    except READ_ERRORS as exc:
        raise LogReadError(_unreadable(path, handle, exc)) from None
    if summary is None or summary.statistics is None:
        raise LogReadError(
            f"{path}: the MCAP file has no summary section with statistics; "
            "write episode logs with eval.logs.writer.EpisodeLogger"
        )
    return reader, summary


def _unreadable(path: Path, handle: BinaryIO, exc: Exception) -> str:
    handle.seek(0)
    if handle.read(len(_MAGIC)) != _MAGIC:
        return f"{path}: not an MCAP file (it does not start with the MCAP magic bytes)"
    handle.seek(0, 2)
    size = handle.tell()
    handle.seek(max(size - len(_MAGIC), 0))
    if size < 2 * len(_MAGIC) or handle.read(len(_MAGIC)) != _MAGIC:
        return (
            f"{path}: truncated MCAP file (no end magic: its writer was killed before closing it); "
            f"rerun the episode, or salvage its messages: python -m eval.inspect_log {path} --salvage OUT.mcap"
        )
    return f"{path}: damaged MCAP file ({type(exc).__name__}: {exc}); rerun the episode"


def open_log(path: str | Path) -> tuple[Path, BinaryIO]:
    path = Path(path)
    if not path.exists():
        raise LogReadError(f"{path}: no such file")
    if not path.is_file():
        raise LogReadError(f"{path}: not a file (pass an .mcap episode log)")
    try:
        return path, open(path, "rb")
    except OSError as exc:
        raise LogReadError(f"{path}: cannot be opened ({exc.strerror})") from None


def read_messages(path: str | Path, topics: Iterable[str] | None = None) -> Iterator[tuple[str, float, dict]]:
    """(topic, sim time in seconds, decoded message) in log-time order, for `topics` (default all)."""
    path, handle = open_log(path)
    with handle:
        reader, _ = _open_reader(path, handle)
        try:
            for _, channel, message, decoded in reader.iter_decoded_messages(
                topics=None if topics is None else list(topics)
            ):
                yield channel.topic, message.log_time / 1e9, decoded
        except READ_ERRORS as exc:
            raise LogReadError(_unreadable(path, handle, exc)) from None


def read_summary(path: str | Path) -> LogSummary:
    """Topics, counts, sim-time span, the last metadata and outcome messages of an episode log."""
    path, handle = open_log(path)
    with handle:
        _, summary = _open_reader(path, handle)
    stats = summary.statistics
    topics = {}
    for channel_id, channel in sorted(summary.channels.items(), key=lambda item: item[1].topic):
        schema = summary.schemas.get(channel.schema_id)
        topics[channel.topic] = (schema.name if schema else "", stats.channel_message_counts.get(channel_id, 0))
    info = {topic: None for topic in ("/episode/metadata", "/episode/outcome")}
    for topic, _, message in read_messages(path, [t for t in info if t in topics]):
        info[topic] = message
    span = (stats.message_start_time / 1e9, stats.message_end_time / 1e9) if stats.message_count else (0.0, 0.0)
    return LogSummary(
        path=path,
        topics=topics,
        start=span[0],
        end=span[1],
        metadata=info["/episode/metadata"],
        outcome=info["/episode/outcome"],
    )
