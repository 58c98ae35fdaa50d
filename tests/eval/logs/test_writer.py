"""Episode logs: Foxglove topics and schemas, sim-time log times, crash safety (the synthetic `episode`
log is written in tests/eval/conftest.py)."""

import math

import numpy as np
import pytest
from foxglove.messages import LinePrimitive, LinePrimitiveLineType, Log, LogLevel, Point3, Timestamp
from mcap.reader import make_reader

from eval.logs.reader import FoxgloveDecoder, read_messages, read_summary
from eval.logs.schemas import TOPICS
from eval.logs.writer import EpisodeLogger


def test_topics_schemas_counts_and_sim_log_times(episode):
    path, renders, tick, ticks = episode.path, episode.renders, episode.tick, episode.ticks
    with open(path, "rb") as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        assert reader.get_header().profile == "foxglove"
        channels = {c.topic: c for c in summary.channels.values()}
        assert {t: summary.schemas[c.schema_id].name for t, c in channels.items()} == TOPICS
        for topic, channel in channels.items():
            encoding = "json" if topic.startswith("/episode/") or topic == "/llm" else "protobuf"
            assert channel.message_encoding == encoding
            assert summary.schemas[channel.schema_id].encoding == ("jsonschema" if encoding == "json" else "protobuf")
        counts = {t: summary.statistics.channel_message_counts[c.id] for t, c in channels.items()}
        images = math.ceil(ticks / episode.image_every)
        assert renders == images  # frames that are not logged are never rendered
        assert counts == {
            "/tf": ticks,
            "/camera/image": images,
            "/scene": 1,
            "/predictions/samples": 1,
            "/predictions/goals": 1,
            "/paths": 2,
            "/events": 2,
            "/episode/metadata": 1,
            "/episode/outcome": 1,
            "/llm": 1,
            "/belief": 1,
        }
        times = [m.log_time for _, _, m in reader.iter_messages(log_time_order=False)]
        assert times == sorted(times)  # written in sim-time order
        tf_times = [m.log_time for _, _, m in reader.iter_messages(topics=["/tf"])]
        assert tf_times == [round(k * tick * 1e9) for k in range(ticks)]
        assert summary.statistics.message_end_time == round((ticks - 1) * tick * 1e9)


def test_decoded_scene_goals_and_transforms(episode, home, object_boxes):
    path, tick, ticks, target = episode.path, episode.tick, episode.ticks, episode.target
    messages = {}
    for topic, t, message in read_messages(path):
        messages.setdefault(topic, []).append((t, message))
    scene = {e["id"]: e for e in messages["/scene"][0][1]["entities"]}
    assert len(scene["walls"]["cubes"]) == len(home.walls)
    assert len(scene["receptacles"]["cubes"]) == len(home.receptacles)
    assert len(scene["objects"]["cubes"]) == len(home.objects) - 1
    cube = scene["target"]["cubes"][0]
    assert [cube["pose"]["position"][a] for a in "xyz"] == pytest.approx(object_boxes[target][:3])
    assert {p["key"]: p["value"] for p in scene["target"]["metadata"]}["class"] == home.objects[target].cls

    goals = messages["/predictions/goals"][0][1]
    assert [{p["key"]: p["value"] for p in e["metadata"]}["rank"] for e in goals["entities"]] == ["1", "2", "3"]
    assert [{p["key"]: p["value"] for p in e["metadata"]}["mass"] for e in goals["entities"]] == [
        "0.6000",
        "0.3000",
        "",
    ]
    assert len(messages["/predictions/samples"][0][1]["entities"][0]["spheres"]) == 25

    k = 7
    t, tf = messages["/tf"][k]
    assert t == pytest.approx(k * tick)
    world_base, base_camera = tf["transforms"]
    assert (world_base["parent_frame_id"], world_base["child_frame_id"]) == ("world", "base")
    assert (base_camera["parent_frame_id"], base_camera["child_frame_id"]) == ("base", "camera")
    x, y, yaw = episode.base_pose(k)
    assert [world_base["translation"][a] for a in "xy"] == pytest.approx([x, y])
    assert 2 * math.atan2(world_base["rotation"]["z"], world_base["rotation"]["w"]) == pytest.approx(yaw)
    # The camera sits where the robot mounts it and, in Foxglove's optical convention, looks along +z = forward.
    assert [base_camera["translation"][a] for a in "xyz"] == pytest.approx([0.1, 0.0, 1.2])
    q = base_camera["rotation"]
    qx, qy, qz, qw = q["x"], q["y"], q["z"], q["w"]
    optical_z = [2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy)]
    optical_y = [2 * (qx * qy - qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz + qw * qx)]
    assert optical_z == pytest.approx([1, 0, 0], abs=1e-9)
    assert optical_y == pytest.approx([0, 0, -1], abs=1e-9)

    events = [m["message"] for _, m in messages["/events"]]
    assert events == ["goal 1 reached", "target seen"]
    assert messages["/paths"][1][1]["entities"][0]["id"] == "executed"
    assert len(messages["/paths"][1][1]["entities"][0]["lines"][0]["points"]) == ticks


def test_summary_has_metadata_outcome_and_duration(episode, home):
    summary = read_summary(episode.path)
    assert summary.metadata == {
        "home": 0,
        "method": "flowmaps",
        "target": home.objects[episode.target].cls,
        "tau": 5,
        "goal_points": [[0.0] * 3] * 2,
    }
    assert summary.outcome == {"success": True, "found_depth": 1, "steps": episode.ticks, "mcap": str(episode.path)}
    assert summary.duration == pytest.approx(episode.duration)
    assert summary.topics["/tf"] == ("foxglove.FrameTransforms", episode.ticks)


def test_decoder_reads_what_the_sdk_encodes():
    """Packed repeated fields, enums and nested messages decode as the SDK wrote them."""
    line = LinePrimitive(
        type=LinePrimitiveLineType.LineList, thickness=0.5, points=[Point3(x=1.5, y=-2.0, z=0.0)], indices=[0, 7, 3]
    )
    decoded = FoxgloveDecoder().decoder_for("protobuf", _record(line))(line.encode())
    assert decoded["type"] == 2 and decoded["thickness"] == 0.5 and decoded["indices"] == [0, 7, 3]
    assert decoded["points"] == [{"x": 1.5, "y": -2.0, "z": 0.0}] and decoded["color"] is None
    log = Log(timestamp=Timestamp(3, 250), level=LogLevel.Warning, message="héllo", line=42)
    decoded = FoxgloveDecoder().decoder_for("protobuf", _record(log))(log.encode())
    assert decoded["timestamp"] == {"seconds": 3, "nanos": 250}
    assert (decoded["level"], decoded["message"], decoded["line"], decoded["file"]) == (3, "héllo", 42, "")


def test_a_corrupt_message_is_a_clear_read_error(tmp_path):
    """A valid file whose protobuf payload is garbage: `read_messages` names the file, no traceback."""
    from mcap.writer import Writer

    from eval.logs.reader import LogReadError

    log = Log(timestamp=Timestamp(1, 0), level=LogLevel.Info, message="ok")
    record = _record(log)
    path = tmp_path / "corrupt.mcap"
    with open(path, "wb") as handle:
        writer = Writer(handle)
        writer.start()
        schema = writer.register_schema(record.name, record.encoding, record.data)
        channel = writer.register_channel("/events", "protobuf", schema)
        writer.add_message(channel, log_time=0, data=log.encode(), publish_time=0)
        writer.add_message(channel, log_time=1, data=b"\xff\xff\xff\xff", publish_time=1)
        writer.finish()
    with pytest.raises(LogReadError, match="corrupt.mcap"):
        list(read_messages(path))


def _record(message):
    from mcap.records import Schema

    schema = type(message).get_schema()
    return Schema(id=1, name=schema.name, encoding=schema.encoding, data=schema.data)


def test_crash_inside_the_episode_still_leaves_a_readable_file(tmp_path, home, object_boxes):
    path = tmp_path / "crashed.mcap"
    with pytest.raises(RuntimeError, match="controller diverged"):
        with EpisodeLogger(path) as log:
            log.metadata({"home": 0})
            log.scene(home, object_boxes, 1, t=0.0)
            log.pose(0.4, 1.0, 2.0, 0.0)
            raise RuntimeError("controller diverged")
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[FoxgloveDecoder()])
        assert reader.get_summary().statistics.message_count == 4
        ((_, _, message, event),) = reader.iter_decoded_messages(topics=["/events"])
    assert message.log_time == round(0.4e9)
    assert event["level"] == LogLevel.Fatal.value
    assert event["message"] == "episode crashed: RuntimeError: controller diverged"


def test_misuse_is_refused_with_the_remedy(tmp_path, home):
    path = tmp_path / "e.mcap"
    with EpisodeLogger(path) as log:
        log.pose(1.0, 0.0, 0.0, 0.0)
        with pytest.raises(ValueError, match="simulated time"):
            log.pose(0.8, 0.0, 0.0, 0.0)
        with pytest.raises(ValueError, match=r"\[15, 6\]|shape"):
            log.scene(home, np.zeros((2, 6)), 0, 1.0)
        with pytest.raises(ValueError, match="log level"):
            log.event(1.0, "loud", "x")
    with pytest.raises(RuntimeError, match="closed"):
        log.event(2.0, "info", "late")
    with pytest.raises(FileExistsError, match="overwrite=True"):
        EpisodeLogger(path)
    EpisodeLogger(path, overwrite=True).close()
    assert read_summary(path).message_count == 0
