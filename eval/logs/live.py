"""Watching episodes as they run: the episode logs' channels streamed through Foxglove's WebSocket server.

Usage (one process runs the episodes; every `EpisodeLogger` given the stream logs each message to its
MCAP file and to the stream, and the file is the same byte for byte as without one):

    with LiveStream(port=8765) as stream:
        print(stream.url)   # Foxglove: Open connection -> Foxglove WebSocket -> this URL
        for each episode:
            with EpisodeLogger(path, live=stream) as log:
                ...

Each episode is one session of the server: when the next begins, the last one's channels are closed, the
viewers are told to reset (the server's session ID changes) and the episode's channels
(`eval.logs.schemas.TOPICS`) are advertised, so every episode starts on an empty timeline at simulated time 0.
The last episode's channels stay advertised until the stream closes. A viewer receives what is logged after it
subscribed; as the metadata, the scene and the first goals are logged before any viewer can have subscribed to
an episode's channels, the latest message of each channel is sent again whenever a viewer subscribes to it
(the viewers already subscribed receive it twice). The server sends only what its clients subscribe to; a
stream that no one watches costs the encoding of each message a second time.
"""

from __future__ import annotations

import threading

import foxglove
from foxglove.websocket import ChannelView, Client, ServerListener

from eval.logs.schemas import episode_channels

DEFAULT_PORT = 8765  # Foxglove's default for a Foxglove WebSocket connection


class LiveError(RuntimeError):
    """A stream that cannot start (the port is in use); the message is one line."""


class _Subscriptions(ServerListener):
    """Sends a channel's latest message again when a viewer subscribes to it; the server calls it from its
    own thread once the subscription is in place."""

    def __init__(self, stream: LiveStream) -> None:
        self.stream = stream

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.stream.resend(channel.id)


class _Paired:
    """An episode file's channel and the stream's channel of the same topic: a message goes to both."""

    __slots__ = ("file", "twin", "stream")

    def __init__(self, file, twin, stream: LiveStream) -> None:
        self.file, self.twin, self.stream = file, twin, stream

    def log(self, message, *, log_time: int | None = None) -> None:
        self.file.log(message, log_time=log_time)
        self.stream.send(self.twin, message, log_time)


class LiveStream:
    """Foxglove's WebSocket server on `host:port` (port 0: any free port, `port` says which), with the
    channels of the episode being logged; a context manager that stops the server."""

    def __init__(self, port: int = DEFAULT_PORT, host: str = "127.0.0.1"):
        self.host = host
        self.context = foxglove.Context()
        self._lock = threading.Lock()  # the logging thread and the server's: a channel's messages in order
        self._channels: list = []  # the current episode's channels
        self._latest: dict[int, tuple] = {}  # channel id -> (channel, message, log time): the last one sent
        try:
            self.server = foxglove.start_server(
                name="flowmaps-suite", host=host, port=port, context=self.context, server_listener=_Subscriptions(self)
            )
        except RuntimeError as exc:  # FoxgloveError: Failed to bind port: Address already in use (os error 98)
            reason = str(exc).removeprefix("FoxgloveError: ")
            raise LiveError(f"cannot serve the live stream on {host}:{port}: {reason}") from None

    @property
    def port(self) -> int:
        return self.server.port

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def episode(self, channels: dict) -> dict[str, _Paired]:
        """The next episode, with the file's `channels` (by topic): the viewers reset and the episode's channels
        are advertised; each returned channel logs to the file's and to the stream's of its topic."""
        with self._lock:
            for channel in self._channels:
                channel.close()
            self._latest.clear()
            self.server.clear_session()
            twins = episode_channels(self.context)
            self._channels = list(twins.values())
        return {topic: _Paired(channels[topic], twins[topic], self) for topic in channels}

    def send(self, channel, message, log_time: int | None) -> None:
        """Log `message` on the stream's `channel` (one of the episode's)."""
        with self._lock:
            channel.log(message, log_time=log_time)
            self._latest[channel.id()] = (channel, message, log_time)

    def resend(self, channel_id: int) -> None:
        """Log the latest message of the episode's channel `channel_id` again, if it has one."""
        with self._lock:
            if channel_id in self._latest:
                channel, message, log_time = self._latest[channel_id]
                channel.log(message, log_time=log_time)

    def close(self) -> None:
        """Stop the server (the viewers keep what they received); safe to call twice."""
        self.server.stop()

    def __enter__(self) -> LiveStream:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
