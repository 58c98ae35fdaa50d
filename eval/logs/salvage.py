"""Salvaging a truncated or damaged episode log: its complete messages copied into a new, indexed file."""

from __future__ import annotations

from pathlib import Path

from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

from eval.logs.reader import READ_ERRORS, open_log


def salvage(path: str | Path, out: str | Path) -> int:
    """Copy every complete message of a truncated or damaged log into a new, indexed MCAP file (the
    stream is read record by record until it breaks); returns the number of messages kept."""
    path, handle = open_log(path)
    kept, schemas, channels = 0, {}, {}
    with handle, open(out, "wb") as sink:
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
