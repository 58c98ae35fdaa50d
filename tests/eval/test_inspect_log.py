"""The log inspector (`python eval/inspect_log.py`): summary, camera video, top-down plot, one-line errors.
The synthetic `episode` log is written in tests/eval/conftest.py."""

import subprocess
import sys
from pathlib import Path

import av
import numpy as np
import pytest

from eval import inspect_log
from eval.logs.episode_video import HEIGHT
from eval.logs.reader import read_summary

REPO = Path(__file__).resolve().parents[2]


def test_inspector_prints_summary_and_writes_video_and_plot(episode, tmp_path):
    path = episode.path
    frames_expected = len(np.arange(0.0, episode.duration, 0.1)) + 1 + 25  # 10 per sim second, then the card
    video, plot = tmp_path / "camera.mp4", tmp_path / "top.png"
    run = subprocess.run(
        [sys.executable, "eval/inspect_log.py", str(path), "--video", str(video), "--plot", str(plot)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 0, run.stderr
    for line in (
        "/camera/image",
        "foxglove.CompressedImage",
        f"{episode.duration:.2f} s of sim time",
        "method: flowmaps",
        "success: True",
        f"video: {video} ({frames_expected} frames)",
    ):
        assert line in run.stdout
    with av.open(str(video)) as container:
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    height, width = frames[0].shape[:2]
    assert len(frames) == frames_expected and height == HEIGHT and width > HEIGHT * 4 / 3  # camera + map
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_inspector_camera_only_video(episode, tmp_path, capsys):
    path, renders = episode.path, episode.renders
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
        path.write_bytes(episode.path.read_bytes()[:3000])
    elif content is not None:
        path.write_bytes(content)
    assert inspect_log.main([str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: {path}: ")


def test_inspector_script_exits_2_without_traceback(episode, tmp_path):
    path = tmp_path / "killed.mcap"
    path.write_bytes(episode.path.read_bytes()[:-100])  # a writer killed before it finished the file
    run = subprocess.run(
        [sys.executable, "eval/inspect_log.py", str(path)], cwd=REPO, capture_output=True, text=True, timeout=60
    )
    assert run.returncode == 2
    assert run.stderr.strip().count("\n") == 0 and "truncated" in run.stderr and "Traceback" not in run.stderr


def test_a_truncated_log_is_salvaged_into_a_readable_one(episode, tmp_path, capsys):
    """What the truncated-log message proposes works: the complete messages move to a new indexed file."""
    killed, saved = tmp_path / "killed.mcap", tmp_path / "saved.mcap"
    whole = episode.path.read_bytes()
    killed.write_bytes(whole[: len(whole) * 3 // 4])
    assert inspect_log.main([str(killed)]) == 2
    assert "--salvage OUT.mcap" in capsys.readouterr().err
    assert inspect_log.main([str(killed), "--salvage", str(saved)]) == 0
    kept = int(capsys.readouterr().out.split("salvaged ")[1].split()[0])
    full, salvaged = read_summary(episode.path), read_summary(saved)
    assert 0 < kept == salvaged.message_count <= full.message_count
    assert salvaged.metadata == full.metadata and set(salvaged.topics) <= set(full.topics)


def test_inspector_prints_the_llm_exchanges(episode, capsys):
    assert inspect_log.main([str(episode.path), "--llm"]) == 0
    out = capsys.readouterr().out
    assert "flowmaps.LLMExchange" in out and "prompt: where is it?" in out and "reply: CounterTop_3" in out
    assert "repairs: none" in out
