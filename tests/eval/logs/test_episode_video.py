"""The composed episode video: camera view beside the top-down map, from a synthetic and a real episode log."""

import json
import math

import av
import numpy as np
import pytest

from eval import objnav
from eval.logs.camera_replay import CameraReplay, pose_at
from eval.logs.episode_video import (
    HEIGHT,
    EpisodeTrack,
    MapCanvas,
    decode_camera_frame,
    episode_video,
    outcome_lines,
)
from eval.logs.reader import LogReadError, read_summary
from eval.logs.writer import EpisodeLogger

TICK = 0.2
TICKS = 40
IMAGE_EVERY = 4
CAMERA = (48, 64)  # height, width
STARTS = {0: 1, 15: 2, 28: 3}  # tick -> goal started after it (goal 1 before the first tick)


def pose(k: int):
    return 1.0 + 0.08 * k, 2.0 + 0.04 * k, 0.05 * k


def write_episode(path, home, boxes, camera_pose, camera: bool = True, seed: bool = True) -> None:
    with EpisodeLogger(path, image_every=IMAGE_EVERY) as log:
        log.metadata(
            {
                "method": "flowmaps",
                "habit": 1,
                **({"home_seed": home.seed} if seed else {}),
                "target": 1,
                "tau": 3,
                "tau_f": 9,
                "target_class": home.objects[1].cls,
                "budget": 1000,
                "target_box_tau": (boxes[1] + [1.5, 0.5, 0, 0, 0, 0]).tolist(),
                "target_box_tau_f": boxes[1].tolist(),
            }
        )
        log.scene(home, boxes, 1, t=0.0)
        goals = [(np.array([3.0, 4.0, 0.8]), 0.6), (np.array([4.0, 2.5, 0.5]), 0.3), (np.array([2.0, 3.0, 0.4]), None)]
        log.predictions(0.0, np.random.default_rng(0).uniform(1, 6, (40, 3)), goals)
        log.event(0.0, "info", "goal 1 started")
        for k in range(1, TICKS + 1):
            x, y, yaw = pose(k)
            log.pose(k * TICK, x, y, yaw, camera_pose(x, y, yaw))
            if camera:
                log.image(k * TICK, np.full((*CAMERA, 3), 4 * k, np.uint8))
            if k in STARTS:
                log.event(k * TICK, "info", f"goal {STARTS[k] - 1} reached")
                log.event(k * TICK, "info", f"goal {STARTS[k]} started")
        log.event(TICKS * TICK, "info", "target seen at depth 3")
        log.outcome({"success": True, "found_depth": 3, "steps": TICKS})


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory, home, object_boxes, camera_pose):
    path = tmp_path_factory.mktemp("video") / "episode.mcap"
    write_episode(path, home, object_boxes, camera_pose)
    return path


def decoded(path):
    with av.open(str(path)) as container:
        return [frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)]


def frame_count(end: float, fps: float = 10.0, card_seconds: float = 2.5) -> int:
    """Frames of a video of an episode ending at `end` s: a uniform grid to the end, then the card."""
    return len(np.arange(0.0, end, 1.0 / fps)) + 1 + round(card_seconds * fps)


def base_moved(track, times, k: int) -> bool:
    """Whether the base moved between video frames k and k + 1 (10 per second): 1 cm or 0.3 degrees."""
    (x0, y0, a0), (x1, y1, a1) = (pose_at(track.poses, times, j / 10) for j in (k, k + 1))
    return bool(np.hypot(x1 - x0, y1 - y0) > 0.01 or abs(math.remainder(a1 - a0, 2 * math.pi)) > 0.005)


def panel_changed(a: np.ndarray, b: np.ndarray) -> bool:
    """At least 0.1 % of the panel's pixels changed by more than the encoder's noise."""
    return bool((np.abs(a.astype(int) - b).max(axis=2) > 12).mean() > 0.001)


def camera_width(frames, track) -> int:
    canvas = MapCanvas(track)
    try:
        return frames[0].shape[1] - canvas.width
    finally:
        canvas.close()


def test_the_video_runs_to_the_episode_end_and_closes_on_the_outcome(synthetic, tmp_path):
    out = tmp_path / "episode.mp4"
    assert episode_video(synthetic, out) == frame_count(TICKS * TICK)
    frames = decoded(out)
    assert len(frames) == frame_count(TICKS * TICK)
    height, width = frames[0].shape[:2]
    assert height == HEIGHT >= 480 and height % 2 == 0 and width % 2 == 0
    assert camera_width(frames, EpisodeTrack.read(synthetic)) == round(HEIGHT * 4 / 3)  # rendered, not upscaled
    last_episode_frame = frames[-round(2.5 * 10) - 1]
    card = frames[-1]  # the closing card: the last frame dimmed, the outcome written on it
    assert card.mean() < 0.5 * last_episode_frame.mean() and (card > 150).any()


def test_the_camera_panel_changes_on_every_frame_the_robot_moves(synthetic, tmp_path):
    """The head camera is re-rendered from the logged poses for every frame, not held between the few
    logged images (one every IMAGE_EVERY ticks = 8 video frames here)."""
    out = tmp_path / "episode.mp4"
    episode_video(synthetic, out)
    frames = decoded(out)
    track = EpisodeTrack.read(synthetic)
    panel = camera_width(frames, track)
    times = [t for t, *_ in track.poses]
    moved = [k for k in range(len(frames) - round(2.5 * 10) - 2) if base_moved(track, times, k)]
    assert len(moved) > 70
    assert all(panel_changed(frames[k][:, :panel], frames[k + 1][:, :panel]) for k in moved)


def test_the_replayed_camera_sits_at_the_logged_camera_pose(synthetic, home, camera_pose):
    track = EpisodeTrack.read(synthetic)
    replay = CameraReplay(track, HEIGHT)
    try:
        for k in (1, 17, 40):
            t = k * TICK
            replay.render(t)
            position, rotation = camera_pose(*pose(k))
            np.testing.assert_allclose(replay.data.cam_xpos[replay.camera], position, atol=1e-6)
            np.testing.assert_allclose(replay.data.cam_xmat[replay.camera], rotation, atol=1e-6)
    finally:
        replay.close()


def test_robot_is_drawn_at_its_pose_between_the_ticks(synthetic, tmp_path):
    out = tmp_path / "episode.mp4"
    episode_video(synthetic, out)
    track = EpisodeTrack.read(synthetic)
    canvas = MapCanvas(track)
    frames = decoded(out)
    panel = frames[0].shape[1] - canvas.width
    canvas.close()
    times = [t for t, *_ in track.poses]
    for k in range(3, 80, 7):  # frame k is at t = k / 10 s, mid-tick for odd k
        x, y, _ = pose_at(track.poses, times, k / 10)
        column, row = canvas.pixels([(x, y)])[0]
        assert frames[k][row - 1 : row + 2, panel + column - 1 : panel + column + 2].max() < 80, k


def test_poses_are_interpolated_along_the_shorter_turn():
    poses = [(0.0, 0.0, 0.0, 3.0), (0.2, 1.0, 2.0, -3.0)]
    x, y, yaw = pose_at(poses, [0.0, 0.2], 0.1)
    assert (x, y) == pytest.approx((0.5, 1.0))
    assert abs(np.sin(yaw) - np.sin(np.pi)) < 0.2 and np.cos(yaw) < -0.95  # through pi, not through 0
    assert pose_at(poses, [0.0, 0.2], 5.0) == (1.0, 2.0, -3.0)


def test_the_card_says_how_the_episode_ended():
    found = outcome_lines(
        {
            "failure": None,
            "found_depth": 2,
            "steps": 171,
            "target_class": "Book",
            "path_length": 12.3,
            "shortest_path": 9.8,
        }
    )
    assert found[0] == "FOUND the Book at goal 2" and found[1] == "171 steps (34.2 s)"
    assert "driven 12.3 m, shortest 9.8 m" in found[2]
    assert (
        outcome_lines({"failure": "mode_exhaustion", "goals_visited": 3, "steps": 300})[0]
        == "NOT FOUND: the 3 goals ran out"
    )
    assert (
        outcome_lines({"failure": "step_budget", "goals_visited": 5, "steps": 1000})[0]
        == "NOT FOUND: the step budget ran out"
    )


def test_attempts_follow_the_goal_started_events(synthetic):
    track = EpisodeTrack.read(synthetic)
    attempts = [track.attempt_at(t) for t, *_ in track.poses]
    # A goal starts after its previous attempt's last tick: tick 15 is still attempt 1, tick 16 is attempt 2.
    assert attempts == [1] * 15 + [2] * 13 + [3] * 12
    assert [k for _, k in track.goal_starts] == [1, 2, 3]
    assert len(track.predictions) == 1 and len(track.predictions[0][2]) == 3  # samples and goals: one state


def test_a_log_without_camera_images_still_makes_the_video(tmp_path, home, object_boxes, camera_pose):
    path = tmp_path / "blind.mcap"
    write_episode(path, home, object_boxes, camera_pose, camera=False)
    assert episode_video(path, tmp_path / "blind.mp4") == frame_count(TICKS * TICK)


def test_without_the_home_seed_the_logged_frames_are_shown(tmp_path, home, object_boxes, camera_pose):
    path = tmp_path / "seedless.mcap"
    write_episode(path, home, object_boxes, camera_pose, seed=False)
    with pytest.warns(UserWarning, match="no home_seed"):
        assert episode_video(path, tmp_path / "seedless.mp4") == frame_count(TICKS * TICK)
    path = tmp_path / "seedless_blind.mcap"
    write_episode(path, home, object_boxes, camera_pose, camera=False, seed=False)
    with pytest.raises(LogReadError, match="without camera images"):
        episode_video(path, tmp_path / "blind.mp4")
    assert not (tmp_path / "blind.mp4").exists()


def test_objnav_video_of_a_real_episode(tmp_path, data_root):
    out = tmp_path / "run"
    assert (
        objnav.main(
            [
                "--habit",
                "1",
                "--method",
                "random",
                "--episodes",
                "1",
                "--workers",
                "1",
                "--data",
                str(data_root),
                "--out",
                str(out),
                "--video",
            ]
        )
        == 0
    )
    row = json.loads((out / "episodes.jsonl").read_text().splitlines()[0])
    summary = read_summary(row["mcap"])
    frames = decoded(out / "videos" / "episode_0000.mp4")
    assert len(frames) == frame_count(row["steps"] * TICK) and summary.topics["/camera/image"][1] > 0
    height, width = frames[0].shape[:2]
    assert height == HEIGHT and width % 2 == 0 and width > height * 4 / 3 + 200
    track = EpisodeTrack.read(row["mcap"])
    # The camera panel moves with the robot on every frame, between the logged images too.
    panel, times = camera_width(frames, track), [t for t, *_ in track.poses]
    # Rendered frames, before the encoder (which smooths away the few pixels a small step changes).
    moved = [k for k in range(len(frames) - round(2.5 * 10) - 2) if base_moved(track, times, k)]
    assert len(moved) > 20
    replay = CameraReplay(track, HEIGHT)
    try:
        renders = {k: replay.render(k / 10) for k in sorted({j + d for j in moved for d in (0, 1)})}
    finally:
        replay.close()
    # A wall filling the whole view is one colour, the same a few centimetres closer; any other view changes.
    uniform = {k for k, image in renders.items() if (image == image[0, 0]).all()}
    assert all((renders[k] != renders[k + 1]).any() for k in moved if not {k, k + 1} <= uniform)
    assert len([k for k in moved if k not in uniform]) > 20
    assert renders[moved[0]].shape == (HEIGHT, panel, 3)
    camera = decode_camera_frame(track.path, 0, track.images[0][1])
    assert camera.shape == (360, 480, 3)  # rendered for viewing, not the 160 x 120 visibility render
