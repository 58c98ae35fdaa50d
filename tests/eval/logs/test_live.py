"""The live stream: the episode log's channels on Foxglove's WebSocket server, the file unchanged by it, a
late viewer given each channel's latest message, one session per episode, a port in use refused in one
line (the synthetic episode is written in tests/eval/conftest.py)."""

import json
import socket

import pytest

from eval.logs.live import LiveError, LiveStream
from eval.logs.schemas import TOPICS
from eval.logs.writer import EpisodeLogger


def test_the_log_file_is_the_same_byte_for_byte_with_a_stream(tmp_path, write_synthetic, foxglove_viewer):
    alone, streamed = tmp_path / "alone.mcap", tmp_path / "streamed.mcap"
    write_synthetic(alone, destination="episode.mcap")  # the outcome names the file
    with LiveStream(port=0) as stream, foxglove_viewer(stream.url) as viewer:
        for _ in range(2):  # the second episode through the same stream too
            write_synthetic(streamed, live=stream, overwrite=True, destination="episode.mcap")
        # The synthetic episode logs on every topic; a subscription the server refused at first (see
        # FoxgloveViewer) is asked again and then given the channel's latest message.
        assert viewer.wait(lambda: set(viewer.received()) == set(TOPICS)), sorted(viewer.received())
    assert streamed.read_bytes() == alone.read_bytes()


def test_a_late_viewer_gets_each_channels_latest_message(tmp_path, home, object_boxes, foxglove_viewer):
    with LiveStream(port=0) as stream, EpisodeLogger(tmp_path / "episode.mcap", live=stream) as log:
        log.metadata({"home": home.seed, "method": "random"})
        log.scene(home, object_boxes, 1)
        log.pose(0.0, 1.0, 2.0, 0.0)
        log.pose(0.2, 1.1, 2.0, 0.0)
        viewer = foxglove_viewer(stream.url)  # it subscribes after all of it is sent
        assert viewer.wait(lambda: len(viewer.advertised) == len(TOPICS))
        assert {c["topic"]: c["schemaName"] for c in viewer.advertised} == TOPICS
        sent = {"/episode/metadata", "/scene", "/tf"}
        assert viewer.wait(lambda: set(viewer.received()) == sent)  # sent again as the viewer subscribes
        log.pose(0.4, 1.2, 2.0, 0.0)
        assert viewer.wait(lambda: viewer.received().get("/tf") == 2)
        viewer.close()
    first = {}
    for topic, log_time, payload in viewer.messages:
        first.setdefault(topic, (log_time, payload))
    assert json.loads(first["/episode/metadata"][1]) == {"home": home.seed, "method": "random"}
    assert first["/scene"][0] == 0 and first["/tf"][0] == 200_000_000  # the latest pose, at its own log time
    assert set(viewer.received()) == sent


def test_each_episode_is_a_session_of_its_own(tmp_path, foxglove_viewer):
    with LiveStream(port=0) as stream, foxglove_viewer(stream.url) as viewer:
        assert viewer.wait(lambda: len(viewer.sessions) == 1)
        for episode in range(2):
            with EpisodeLogger(tmp_path / f"episode_{episode}.mcap", live=stream) as log:
                assert viewer.wait(lambda: len(viewer.advertised) == len(TOPICS) * (episode + 1))
                log.outcome({"episode": episode})  # perhaps before the viewer subscribed: sent again then
                assert viewer.wait(lambda: "/episode/outcome" in viewer.received())
            if episode == 0:  # the episode's channels stay until the next one begins
                assert viewer.unadvertised == []
                viewer.messages.clear()
    assert len(set(viewer.sessions)) == 3  # the server's first, then one for each episode
    assert sorted(viewer.unadvertised) == sorted(c["id"] for c in viewer.advertised[: len(TOPICS)])
    outcomes = [json.loads(payload) for topic, _, payload in viewer.messages if topic == "/episode/outcome"]
    assert outcomes and all(o["episode"] == 1 for o in outcomes)


def test_a_port_in_use_is_one_line():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(LiveError) as refused:
            LiveStream(port=port)
    message = str(refused.value)
    assert f"127.0.0.1:{port}" in message and "in use" in message and "\n" not in message
