"""Salvaging a truncated or damaged episode log: its complete messages copied into a new, indexed file."""

from __future__ import annotations

import os
from pathlib import Path

from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

from eval.logs.reader import READ_ERRORS, LogReadError, open_log


def salvage(path: str | Path, out: str | Path) -> int:
    """Copy every complete message of a truncated or damaged log into a new, indexed MCAP file (the
    stream is read record by record until it breaks); returns the number of messages kept. `out` is written
    whole or not at all (a temporary file beside it, renamed), and never over the log itself."""
    out = Path(out)
    if Path(path).resolve() == out.resolve() or (out.exists() and Path(path).exists() and out.samefile(path)):
        raise LogReadError(f"{out}: is the log being salvaged ({path}); write the salvaged copy to a new file")
    path, handle = open_log(path)
    tmp = out.with_name(f".{out.name}.tmp{os.getpid()}")
    try:
        with handle:
            try:
                sink = open(tmp, "wb")
            except OSError as exc:
                raise LogReadError(f"{out}: cannot be written ({exc.strerror or exc})") from None
            with sink:
                kept = _copy(handle, sink)
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return kept


def _copy(handle, sink) -> int:
    """The complete records of `handle` written to `sink` through a new MCAP writer; the messages copied."""
    kept, schemas, channels = 0, {}, {}
    writer = Writer(sink)
    writer.start()
    try:
        for record in StreamReader(handle, emit_chunks=False).records:
            if isinstance(record, Schema) and record.id not in schemas:
                schemas[record.id] = writer.register_schema(record.name, record.encoding, record.data)
            elif isinstance(record, Channel) and record.id not in channels:
                channels[record.id] = writer.register_channel(
                    record.topic, record.message_encoding, schemas.get(record.schema_id, 0), record.metadata
                )
            elif isinstance(record, Message) and record.channel_id in channels:
                writer.add_message(
                    channels[record.channel_id], record.log_time, record.data, record.publish_time, record.sequence
                )
                kept += 1
    except READ_ERRORS:
        pass  # the end of what survived
    writer.finish()
    return kept
