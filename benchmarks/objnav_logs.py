"""Check every MCAP episode log of an ObjNav run: readable, the listed topics present, log times
monotonic in file order, and the inspector's video (on a sample): it decodes to the frames written,
and they reach the episode's end (10 frames per simulated second, then the outcome card).

    python benchmarks/objnav_logs.py outputs/objnav/<run>/mcap [--videos 3]
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import av
from harness import parser as benchmark_parser
from mcap.reader import make_reader

from eval.logs.episode_video import DEFAULT_FPS, episode_video
from eval.logs.reader import read_summary

TOPICS = {"/tf", "/camera/image", "/scene", "/paths", "/events", "/episode/metadata", "/episode/outcome"}


def main() -> int:
    parser = benchmark_parser(__doc__)
    parser.add_argument("folder", type=Path)
    parser.add_argument("--videos", type=int, default=3)
    args = parser.parse_args()
    files = sorted(args.folder.glob("*.mcap"))
    problems = []
    for path in files:
        with open(path, "rb") as f:
            reader = make_reader(f)
            last, seen = -1, set()
            for _schema, channel, message in reader.iter_messages(log_time_order=False):
                seen.add(channel.topic)
                if message.log_time < last:
                    problems.append(f"{path.name}: log time goes back on {channel.topic}")
                    break
                last = message.log_time
        if not TOPICS <= seen:
            problems.append(f"{path.name}: missing topics {sorted(TOPICS - seen)}")
    frames_ok = []
    with tempfile.TemporaryDirectory() as tmp:
        for path in files[: args.videos]:
            out = Path(tmp) / (path.stem + ".mp4")
            written = episode_video(path, out)
            with av.open(str(out)) as container:
                frames = sum(1 for _ in container.decode(video=0))
            frames_ok.append(frames == written >= read_summary(path).duration * DEFAULT_FPS)
    result = {
        "files": len(files),
        "problems": problems,
        "videos_checked": len(frames_ok),
        "videos_run_to_the_episode_end": all(frames_ok),
    }
    print(json.dumps(result, indent=1))
    return 0 if not problems and all(frames_ok) else 1


if __name__ == "__main__":
    sys.exit(main())
