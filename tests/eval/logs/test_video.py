"""H.264 mp4 writing: browser-playable stream, frame count and size, odd sizes, bad frames."""

import av
import numpy as np
import pytest

from eval.logs.video import write_mp4


def gradient_frames(n: int, height: int, width: int):
    for k in range(n):
        frame = np.zeros((height, width, 3), np.uint8)
        frame[..., 0] = np.linspace(0, 255, width, dtype=np.uint8)
        frame[..., 1] = 8 * k
        yield frame


def decode(path):
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        info = (stream.codec_context.name, stream.codec_context.pix_fmt, stream.average_rate)
        return info, [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]


def test_writes_h264_yuv420p_with_every_frame(tmp_path):
    path = tmp_path / "v.mp4"
    assert write_mp4(path, gradient_frames(24, 64, 96), fps=12) == 24
    (codec, pix_fmt, rate), frames = decode(path)
    assert (codec, pix_fmt, rate) == ("h264", "yuv420p", 12)
    assert len(frames) == 24 and frames[0].shape == (64, 96, 3)
    expected = list(gradient_frames(24, 64, 96))
    assert np.abs(frames[20].astype(int) - expected[20]).mean() < 4  # lossy, but the same picture


def test_odd_sizes_are_padded_to_even(tmp_path):
    path = tmp_path / "odd.mp4"
    assert write_mp4(path, gradient_frames(5, 61, 81), fps=2.5) == 5
    (_, _, rate), frames = decode(path)
    assert rate == 2.5 and len(frames) == 5 and frames[0].shape == (62, 82, 3)


@pytest.mark.parametrize(
    "frames, message",
    [
        ([], "no frames"),
        ([np.zeros((8, 8, 3), np.uint8), np.zeros((8, 10, 3), np.uint8)], "frame 1 is 10x8"),
        ([np.zeros((8, 8), np.uint8)], "HxWx3 uint8"),
        ([np.zeros((8, 8, 3), np.float32)], "HxWx3 uint8"),
    ],
)
def test_bad_frames_are_refused_and_leave_no_file(tmp_path, frames, message):
    path = tmp_path / "bad.mp4"
    with pytest.raises(ValueError, match=message):
        write_mp4(path, frames, fps=5)
    assert not path.exists()
