"""The example figures under docs/examples/: three episodes of the main job (habit 2, FlowMaps) - a
success, a mode-exhaustion failure and a step-budget failure - each logged to MCAP with the video's
camera images, then drawn as the inspector's plot and as frames of the episode video.

    python benchmarks/episode_examples.py [--episodes 165 546 255] [--out docs/examples]

Writes <out>/episode_<i>_plot.png, <out>/episode_<i>_video.jpg (a frame mid-episode) and
<out>/episode_<i>_card.jpg (the closing outcome card); the MCAP logs and mp4s go to outputs/examples/.
"""

from __future__ import annotations

from pathlib import Path

from sim.dataset import home_path, load_home

import av
import cv2
import numpy as np
from harness import add_data_option, add_out_option
from harness import parser as benchmark_parser

from eval.env.episodes import episode_specs
from eval.env.runner import EpisodeRunner
from eval.logs.episode_plot import plot_episode
from eval.logs.episode_video import episode_video
from eval.logs.writer import EpisodeLogger
from eval.methods import CHECKPOINT_ROOTS, build_method
from eval.objnav import VIDEO_CAMERA_WIDTH, VIDEO_IMAGE_EVERY

HABIT, METHOD, SEED = 2, "flowmaps", 0


def video_frames(mp4: Path, picks: list[float]) -> list[np.ndarray]:
    """RGB frames at the given shares (0..1) of the video's length."""
    with av.open(str(mp4)) as container:
        frames = [frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)]
    return [frames[min(int(share * len(frames)), len(frames) - 1)] for share in picks]


def main() -> None:
    parser = benchmark_parser(__doc__)
    parser.add_argument(
        "--episodes",
        type=int,
        nargs="+",
        default=[165, 546, 255],
        help="episode indices of the main job (default: a success, a mode exhaustion, a step budget)",
    )
    add_data_option(parser)
    add_out_option(
        parser, Path(__file__).resolve().parents[1] / "docs" / "examples", "the figures' folder (default docs/examples)"
    )
    args = parser.parse_args()

    specs = {s.index: s for s in episode_specs(args.data, HABIT, SEED)}
    method = build_method(METHOD, HABIT, args.data, list(CHECKPOINT_ROOTS), protocol="objnav")
    logs = Path("outputs") / "examples"
    args.out.mkdir(parents=True, exist_ok=True)
    for index in args.episodes:
        spec = specs[index]
        runner = EpisodeRunner(
            load_home(home_path(args.data, HABIT, "val", spec.home_seed)), view_width=VIDEO_CAMERA_WIDTH
        )
        mcap = logs / f"episode_{index:04d}.mcap"
        try:
            with EpisodeLogger(mcap, image_every=VIDEO_IMAGE_EVERY, overwrite=True) as logger:
                result = runner.run(spec, method, np.random.default_rng([SEED, spec.habit, spec.index]), logger=logger)
        finally:
            runner.close()
        plot_episode(mcap, args.out / f"episode_{index:04d}_plot.png")
        mp4 = logs / f"episode_{index:04d}.mp4"
        episode_video(mcap, mp4)
        middle, card = video_frames(mp4, [0.45, 0.99])
        for name, frame in (("video", middle), ("card", card)):
            cv2.imwrite(
                str(args.out / f"episode_{index:04d}_{name}.jpg"), frame[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 85]
            )
        print(
            f"episode {index}: {result.failure or f'found at goal {result.found_depth}'}, {result.steps} steps "
            f"-> {args.out}/episode_{index:04d}_*.png|jpg ({mp4})"
        )


if __name__ == "__main__":
    main()
