"""The log inspector never writes over its input: --salvage, --plot and --video naming the log (also
through a link or a second name of the same file), an existing folder, or each other are refused with one
line and status 2, and the files stay as they were. The synthetic `episode` log: tests/eval/conftest.py."""

import os

import pytest

from eval import inspect_log
from eval.logs.reader import LogReadError
from eval.logs.salvage import salvage


@pytest.fixture
def half(episode, tmp_path):
    """A truncated copy of the episode log (a writer killed mid-episode)."""
    whole = episode.path.read_bytes()
    path = tmp_path / "half.mcap"
    path.write_bytes(whole[: len(whole) // 2])
    return path


def _links(half):
    folder = half.parent
    (folder / "link.mcap").symlink_to(half)
    os.link(half, folder / "hard.mcap")
    (folder / "folder").mkdir()
    return folder


@pytest.mark.parametrize(
    ("option", "target", "expected"),
    [
        ("--salvage", "half.mcap", "is the log being read"),
        ("--salvage", "./sub/../half.mcap", "is the log being read"),
        ("--salvage", "link.mcap", "is the log being read"),
        ("--salvage", "hard.mcap", "is the log being read"),
        ("--salvage", "folder", "is an existing folder"),
        ("--plot", "half.mcap", "is the log being read"),
        ("--plot", "link.mcap", "is the log being read"),
        ("--plot", "folder", "is an existing folder"),
        ("--video", "hard.mcap", "is the log being read"),
        ("--video", "folder", "is an existing folder"),
    ],
)
def test_an_output_over_the_log_or_a_folder_is_refused(half, option, target, expected, capsys):
    folder = _links(half)
    (folder / "sub").mkdir()
    before = half.read_bytes()
    assert inspect_log.main([str(half), option, str(folder / target)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: {option} {folder / target} ") and expected in err
    assert half.read_bytes() == before and (folder / "link.mcap").read_bytes() == before
    assert list((folder / "folder").iterdir()) == [] and not (folder / "folder.png").exists()


def test_two_outputs_on_one_file_are_refused(half, tmp_path, capsys):
    out = tmp_path / "out.mcap"
    assert inspect_log.main([str(half), "--salvage", str(out), "--plot", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--plot" in err and "--salvage" in err and not out.exists()


def test_salvage_itself_refuses_its_input_and_leaves_no_partial_output(half, tmp_path):
    before = half.read_bytes()
    with pytest.raises(LogReadError, match="is the log being salvaged"):
        salvage(half, half)
    assert half.read_bytes() == before
    kept = salvage(half, tmp_path / "saved.mcap")
    assert kept > 0 and [p.name for p in tmp_path.iterdir() if ".tmp" in p.name] == []


def test_salvage_into_a_missing_folder_is_one_line(half, tmp_path, capsys):
    assert inspect_log.main([str(half), "--salvage", str(tmp_path / "nowhere" / "saved.mcap")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: {tmp_path / 'nowhere' / 'saved.mcap'}: cannot be written")


def test_a_bad_option_is_one_line(half, capsys):
    with pytest.raises(SystemExit) as exit_:
        inspect_log.main([str(half), "--fps", "0"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--fps must be positive" in err
