"""`eval/objnav.py --live`: a viewer connected during a short run receives every topic its MCAP logs
hold, the logs are written as without the stream, refusals are one line; the Foxglove layout in docs/
names only topics and schemas that the logs and the stream carry."""

import json
import re
import socket
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from eval import objnav
from eval.logs.reader import read_summary
from eval.logs.schemas import TOPICS

REPO = Path(__file__).resolve().parents[2]
LAYOUT = REPO / "docs" / "foxglove_layout.json"


@dataclass
class LiveRun:
    output: str  # the command's stdout and stderr
    logged: dict[str, str]  # topic -> schema name, over the run's MCAP logs
    advertised: dict[str, str]  # topic -> schema name, over the channels the stream advertised
    received: dict[str, int]  # messages the viewer received, by topic


@pytest.fixture(scope="module")
def live_run(data_root, tmp_path_factory, foxglove_viewer) -> LiveRun:
    """A one-episode belief-search run (the belief search logs /belief as well) streamed on a free port,
    watched from the moment it prints its URL to its end."""
    out = tmp_path_factory.mktemp("live") / "run"
    command = [sys.executable, "-m", "eval.objnav", "--habit", "1", "--method", "freqprior", "--search", "belief"]
    command += ["--episodes", "1", "--data", str(data_root), "--out", str(out), "--live", "0"]
    run = subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    for line in run.stdout:  # up to the URL line
        lines.append(line)
        if line.startswith("live: "):
            break
    url = re.match(r"live: (ws://127\.0\.0\.1:\d+) \(Foxglove: Open connection -> Foxglove WebSocket\)$", lines[-1])
    assert url, "".join(lines)
    with foxglove_viewer(url[1]) as viewer:
        lines += run.stdout.readlines()
        assert run.wait(timeout=300) == 0, "".join(lines)
        viewer.close(wait=30)  # the server closes the connection when the run ends
    logs = sorted((out / "mcap").glob("episode_*.mcap"))
    assert len(logs) == 1
    logged = {topic: schema for log in logs for topic, (schema, _) in read_summary(log).topics.items()}
    advertised = {c["topic"]: c["schemaName"] for c in viewer.advertised}
    return LiveRun("".join(lines), logged, advertised, viewer.received())


def test_a_viewer_receives_every_topic_the_logs_hold(live_run):
    assert live_run.output.count("live: ws://") == 1
    assert live_run.advertised == TOPICS  # the channels advertised: every topic of the logs, with its schema
    assert set(live_run.logged) == set(TOPICS) - {"/llm"}  # all but the LLM's, for a method without one
    assert set(live_run.received) == set(live_run.logged), live_run.received  # at least one message of each
    assert "MCAP episode logs in" in live_run.output


def _named(layout) -> tuple[set[str], set[str]]:
    """The topics and the schema names a Foxglove layout names: topic keys of a 3D panel, and every string
    that is a topic or a message path (`/topic.field[0]...`) or a schema name."""
    topics, schemas = set(), set()

    def walk(value, key=None):
        if isinstance(value, dict):
            if key == "topics":
                topics.update(value)
            for k, v in value.items():
                walk(v, k)
        elif isinstance(value, list):
            for v in value:
                walk(v)
        elif isinstance(value, str) and value.startswith("/"):
            topics.add(re.split(r"[.\[{]", value, maxsplit=1)[0])
        elif isinstance(value, str) and key != "layerId" and re.fullmatch(r"(foxglove|flowmaps)\.[A-Z]\w*", value):
            schemas.add(value)

    walk(layout)
    return topics, schemas


def test_the_layout_names_only_what_the_logs_and_the_stream_carry(live_run):
    layout = json.loads(LAYOUT.read_text())
    assert set(layout) >= {"configById", "layout", "globalVariables", "userNodes", "playbackConfig"}
    panels = set()

    def leaves(node):  # the layout tree: a panel id, or a split with `first` and `second`
        if isinstance(node, str):
            panels.add(node)
        else:
            assert node["direction"] in ("row", "column") and 0 < node.get("splitPercentage", 50) < 100
            leaves(node["first"]), leaves(node["second"])

    leaves(layout["layout"])
    assert panels == set(layout["configById"])  # every panel placed once, and configured
    assert {panel.split("!")[0] for panel in panels} == {"3D", "Image", "RawMessages", "RosOut"}
    topics, schemas = _named(layout)
    assert {"/camera/image", "/scene", "/belief", "/episode/outcome"} <= topics
    assert topics <= set(live_run.logged) and topics <= set(live_run.received), topics
    assert schemas and schemas <= set(live_run.logged.values()) & set(live_run.advertised.values()), schemas
    image = layout["configById"]["Image!camera"]["imageMode"]
    assert live_run.logged[image["imageTopic"]] == image["imageSchemaName"]


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--live", "--workers", "2"], "--live streams the MCAP logs of one worker here"),
        (["--live", "--no-mcap"], "drop --workers, --backend ray and --no-mcap"),
        (["--live", "65536"], "--live must be a port number, 0 to 65535"),
    ],
)
def test_a_live_run_it_cannot_stream_is_one_line(data_root, capsys, extra, message):
    assert objnav.main(["--habit", "1", "--method", "random", "--data", str(data_root), *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_a_port_in_use_is_one_line_and_exit_2(data_root, tmp_path, capsys):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        args = ["--habit", "1", "--method", "random", "--data", str(data_root), "--out", str(tmp_path / "run")]
        assert objnav.main([*args, "--live", str(port)]) == 2
    err = capsys.readouterr().err
    assert f"127.0.0.1:{port}" in err and "in use" in err and err.count("\n") == 1
    assert not (tmp_path / "run").exists()  # refused before anything is written
