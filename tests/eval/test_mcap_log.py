"""Episode logs: Foxglove topics and schemas, sim-time log times, crash safety, the inspector."""

import math
import subprocess
import sys
from pathlib import Path

import av
import numpy as np
import pytest
from foxglove.messages import LinePrimitive, LinePrimitiveLineType, Log, LogLevel, Point3, Timestamp
from mcap.reader import make_reader

from eval import inspect_log
from eval.mcap_log import TOPICS, EpisodeLogger, FoxgloveDecoder, read_messages, read_summary
from sim.homes import generate_home

REPO = Path(__file__).resolve().parents[2]
TICK = 0.2
TICKS = 23
IMAGE_EVERY = 5
TARGET = 1
# The head camera's MuJoCo axes in the base frame (robots/tiago.py): x = -y_base, y = z_base, -z = forward.
CAMERA_AXES = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


@pytest.fixture(scope="module")
def home():
    return generate_home(0)


def object_boxes(home) -> np.ndarray:
    """Every object on top of a receptacle, in `home.objects` order."""
    boxes = []
    for k, obj in enumerate(home.objects):
        x0, y0, x1, y1, z = home.receptacles[k % len(home.receptacles)].surface
        boxes.append(((x0 + x1) / 2, (y0 + y1) / 2, z + obj.size[2] / 2, *obj.size))
    return np.array(boxes)


def camera_pose(x, y, yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return rotation @ np.array([0.1, 0.0, 1.2]) + [x, y, 0.0], (rotation @ CAMERA_AXES).reshape(9)


def base_pose(k: int):
    return 1.0 + 0.1 * k, 2.0 + 0.05 * k, 0.1 * k


def write_episode(path: Path, home) -> int:
    """A short synthetic episode; returns how many frames were rendered."""
    renders = []

    def render():
        renders.append(1)
        return np.full((48, 64, 3), 10 * len(renders), np.uint8)

    with EpisodeLogger(path, image_every=IMAGE_EVERY) as log:
        log.metadata({"home": home.seed, "method": "flowmaps", "target": home.objects[TARGET].cls,
                      "tau": np.int64(5), "goal_points": np.zeros((2, 3))})
        log.scene(home, object_boxes(home), TARGET, t=0.0)
        goals = [(np.array([3.0, 4.0, 0.8]), 0.6), (np.array([6.0, 2.0, 0.5]), 0.3), (np.array([1.0, 1.0, 0.4]), None)]
        log.predictions(0.0, np.random.default_rng(0).uniform(0, 8, (25, 3)), goals)
        log.path(0.0, "planned", [[1.0, 2.0], [3.0, 4.0]])
        for k in range(TICKS):
            x, y, yaw = base_pose(k)
            log.pose(k * TICK, x, y, yaw, camera_pose(x, y, yaw))
            log.image(k * TICK, render)
            if k == 10:
                log.event(k * TICK, "info", "goal 1 reached")
        log.path((TICKS - 1) * TICK, "executed", [base_pose(k)[:2] for k in range(TICKS)])
        log.event((TICKS - 1) * TICK, "info", "target seen")
        log.outcome({"success": True, "found_depth": 1, "steps": TICKS})
    return len(renders)


@pytest.fixture(scope="module")
def episode(tmp_path_factory, home):
    path = tmp_path_factory.mktemp("log") / "episode.mcap"
    return path, write_episode(path, home)


def test_topics_schemas_counts_and_sim_log_times(episode):
    path, renders = episode
    with open(path, "rb") as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        assert reader.get_header().profile == "foxglove"
        channels = {c.topic: c for c in summary.channels.values()}
        assert {t: summary.schemas[c.schema_id].name for t, c in channels.items()} == TOPICS
        for topic, channel in channels.items():
            encoding = "json" if topic.startswith("/episode/") else "protobuf"
            assert channel.message_encoding == encoding
            assert summary.schemas[channel.schema_id].encoding == ("jsonschema" if encoding == "json" else "protobuf")
        counts = {t: summary.statistics.channel_message_counts[c.id] for t, c in channels.items()}
        images = math.ceil(TICKS / IMAGE_EVERY)
        assert renders == images  # frames that are not logged are never rendered
        assert counts == {"/tf": TICKS, "/camera/image": images, "/scene": 1, "/predictions/samples": 1,
                          "/predictions/goals": 1, "/paths": 2, "/events": 2, "/episode/metadata": 1,
                          "/episode/outcome": 1}
        times = [m.log_time for _, _, m in reader.iter_messages(log_time_order=False)]
        assert times == sorted(times)  # written in sim-time order
        tf_times = [m.log_time for _, _, m in reader.iter_messages(topics=["/tf"])]
        assert tf_times == [round(k * TICK * 1e9) for k in range(TICKS)]
        assert summary.statistics.message_end_time == round((TICKS - 1) * TICK * 1e9)


def test_decoded_scene_goals_and_transforms(episode, home):
    path, _ = episode
    messages = {}
    for topic, t, message in read_messages(path):
        messages.setdefault(topic, []).append((t, message))
    scene = {e["id"]: e for e in messages["/scene"][0][1]["entities"]}
    assert len(scene["walls"]["cubes"]) == len(home.walls)
    assert len(scene["receptacles"]["cubes"]) == len(home.receptacles)
    assert len(scene["objects"]["cubes"]) == len(home.objects) - 1
    target = scene["target"]["cubes"][0]
    assert [target["pose"]["position"][a] for a in "xyz"] == pytest.approx(object_boxes(home)[TARGET][:3])
    assert {p["key"]: p["value"] for p in scene["target"]["metadata"]}["class"] == home.objects[TARGET].cls

    goals = messages["/predictions/goals"][0][1]
    assert [{p["key"]: p["value"] for p in e["metadata"]}["rank"] for e in goals["entities"]] == ["1", "2", "3"]
    assert [{p["key"]: p["value"] for p in e["metadata"]}["mass"] for e in goals["entities"]] == ["0.6000", "0.3000", ""]
    assert len(messages["/predictions/samples"][0][1]["entities"][0]["spheres"]) == 25

    k = 7
    t, tf = messages["/tf"][k]
    assert t == pytest.approx(k * TICK)
    world_base, base_camera = tf["transforms"]
    assert (world_base["parent_frame_id"], world_base["child_frame_id"]) == ("world", "base")
    assert (base_camera["parent_frame_id"], base_camera["child_frame_id"]) == ("base", "camera")
    x, y, yaw = base_pose(k)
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
    assert len(messages["/paths"][1][1]["entities"][0]["lines"][0]["points"]) == TICKS


def test_summary_has_metadata_outcome_and_duration(episode, home):
    path, _ = episode
    summary = read_summary(path)
    assert summary.metadata == {"home": 0, "method": "flowmaps", "target": home.objects[TARGET].cls, "tau": 5,
                                "goal_points": [[0.0] * 3] * 2}
    assert summary.outcome == {"success": True, "found_depth": 1, "steps": TICKS}
    assert summary.duration == pytest.approx((TICKS - 1) * TICK)
    assert summary.topics["/tf"] == ("foxglove.FrameTransforms", TICKS)


def test_decoder_reads_what_the_sdk_encodes():
    """Packed repeated fields, enums and nested messages decode as the SDK wrote them."""
    line = LinePrimitive(type=LinePrimitiveLineType.LineList, thickness=0.5, points=[Point3(x=1.5, y=-2.0, z=0.0)],
                         indices=[0, 7, 3])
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

    from eval.mcap_log import LogReadError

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


def test_crash_inside_the_episode_still_leaves_a_readable_file(tmp_path, home):
    path = tmp_path / "crashed.mcap"
    with pytest.raises(RuntimeError, match="controller diverged"):
        with EpisodeLogger(path) as log:
            log.metadata({"home": 0})
            log.scene(home, object_boxes(home), TARGET, t=0.0)
            log.pose(0.4, 1.0, 2.0, 0.0)
            raise RuntimeError("controller diverged")
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[FoxgloveDecoder()])
        assert reader.get_summary().statistics.message_count == 4
        (_, _, message, event), = reader.iter_decoded_messages(topics=["/events"])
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


def test_inspector_prints_summary_and_writes_video_and_plot(episode, tmp_path):
    path, renders = episode
    video, plot = tmp_path / "camera.mp4", tmp_path / "top.png"
    run = subprocess.run([sys.executable, "eval/inspect_log.py", str(path), "--video", str(video), "--plot", str(plot)],
                         cwd=REPO, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    for line in ("/camera/image", "foxglove.CompressedImage", f"{(TICKS - 1) * TICK:.2f} s of sim time",
                 "method: flowmaps", "success: True", f"video: {video} ({renders} frames)"):
        assert line in run.stdout
    with av.open(str(video)) as container:
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    assert len(frames) == renders and frames[0].shape[0] == 480 and frames[0].shape[1] > 640  # camera + map
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_inspector_camera_only_video(episode, tmp_path, capsys):
    path, renders = episode
    video = tmp_path / "camera.mp4"
    assert inspect_log.main([str(path), "--video", str(video), "--camera-only"]) == 0
    assert f"video: {video} ({renders} frames)" in capsys.readouterr().out
    with av.open(str(video)) as container:
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    assert len(frames) == renders and frames[0].shape == (48, 64, 3)


@pytest.mark.parametrize("content", [None, b"not an mcap file at all", "truncated"])
def test_inspector_rejects_bad_input_with_one_line(content, episode, tmp_path, capsys):
    path = tmp_path / "bad.mcap"
    if content == "truncated":
        path.write_bytes(episode[0].read_bytes()[:3000])
    elif content is not None:
        path.write_bytes(content)
    assert inspect_log.main([str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: {path}: ")


def test_inspector_script_exits_2_without_traceback(episode, tmp_path):
    path = tmp_path / "killed.mcap"
    path.write_bytes(episode[0].read_bytes()[:-100])  # a writer killed before it finished the file
    run = subprocess.run([sys.executable, "eval/inspect_log.py", str(path)], cwd=REPO, capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 2
    assert run.stderr.strip().count("\n") == 0 and "truncated" in run.stderr and "Traceback" not in run.stderr
