"""Browser-playable videos: H.264 (yuv420p) mp4 from RGB frames, through PyAV.

OpenCV's wheels cannot encode H.264, hence PyAV. yuv420p halves the chroma resolution, so both sides
must be even: frames with an odd width or height get one edge row/column repeated.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable
from fractions import Fraction
from pathlib import Path

import av
import numpy as np


def even_frame(frame: np.ndarray) -> np.ndarray:
    """`frame` (HxWx3 uint8) padded by repeating its last row/column to an even height and width."""
    height, width = frame.shape[:2]
    return np.pad(frame, ((0, height % 2), (0, width % 2), (0, 0)), mode="edge")


def _checked(frame, index: int, size: tuple[int, int] | None) -> np.ndarray:
    frame = np.asarray(frame)
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise ValueError(f"frame {index}: expected an HxWx3 uint8 RGB array, got {frame.dtype} {frame.shape}")
    if size is not None and frame.shape[:2] != size:
        raise ValueError(
            f"frame {index} is {frame.shape[1]}x{frame.shape[0]}, the first was {size[1]}x{size[0]}: "
            "resize the frames to one size"
        )
    return frame


def write_mp4(
    path: str | Path, frames: Iterable[np.ndarray], fps: float, crf: int = 23, preset: str = "veryfast"
) -> int:
    """Encode RGB frames (HxWx3 uint8, all of one size) as an H.264 mp4 at `fps`; returns the frame count.
    `preset`: x264's speed preset (veryfast: a third of the default's time for a slightly larger file).
    On an error no partial file is left behind."""
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    frames = iter(frames)
    first = next(frames, None)
    if first is None:
        raise ValueError(f"no frames to write to {path}")
    first = _checked(first, 0, None)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        # faststart moves the index to the front, so browsers start playing before the download ends.
        with av.open(str(path), mode="w", options={"movflags": "faststart"}) as container:
            stream = container.add_stream("libx264", rate=Fraction(fps).limit_denominator(1001))
            stream.pix_fmt = "yuv420p"
            stream.options = {"crf": str(crf), "preset": preset}
            stream.height, stream.width = even_frame(first).shape[:2]
            count = 0
            for frame in itertools.chain([first], frames):
                frame = _checked(frame, count, first.shape[:2])
                container.mux(stream.encode(av.VideoFrame.from_ndarray(even_frame(frame), format="rgb24")))
                count += 1
            container.mux(stream.encode())
    except BaseException:
        path.unlink(missing_ok=True)
        raise
    return count
