"""Bad input to the commands: exit status 2, one line on stderr that names the option or the file, and
nothing that was there before changed."""

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _run_main(main, argv, capsys) -> tuple[int, str]:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    return code, capsys.readouterr().err


def _snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() if p.is_file() else None for p in sorted(folder.rglob("*"))}


def _homes(argv):
    from sim.homes import main

    return main(argv)


def _dataset(argv):
    from sim.dataset import main

    return main(argv)


def _distributional(argv):
    from eval.distributional import main

    return main(argv)


def _objnav(argv):
    from eval.objnav import main

    return main(argv)


def _accuracy(argv):
    from eval.receptacle_accuracy import main

    return main(argv)


def _gym_agents(argv):
    from eval.gym_agents import main

    return main(argv)


def _compare(argv):
    from eval.compare import main

    return main(argv)


def _make_results(argv):
    from eval.results.make import main

    return main([*argv, "--list"])


# (command, arguments with {tmp} for the test's folder, what the one line must hold)
CASES = [
    (_homes, ["--seed", "-1"], "--seed must be a non-negative integer, got -1"),
    (_homes, ["--seed", "abc"], "--seed"),
    (_homes, ["--stats", "0"], "--stats must be a positive number of seeds, got 0"),
    (_homes, ["--json", "{tmp}/folder"], "--json {tmp}/folder is an existing folder"),
    (_homes, ["--png", "{tmp}/folder", "--no-render"], "--png {tmp}/folder is an existing folder"),
    (_dataset, ["--habit", "1", "--out", "{tmp}/a_file", "--train", "1", "--val", "1"], "--out {tmp}/a_file"),
    (_dataset, ["--habit", "1", "--out", "{tmp}/a_file/sub", "--train", "1", "--val", "1"], "is a file, not a folder"),
    (_dataset, ["--habit", "1", "--out", "{tmp}/new", "--workers", "0"], "--workers must be a positive integer"),
    (_dataset, ["--habit", "1", "--out", "{tmp}/new", "--train", "-3"], "--train must be a positive integer"),
    (_dataset, ["--habit", "7", "--out", "{tmp}/new"], "unknown habit '7'"),
    (_dataset, ["--habit", "1", "--workers", "x"], "--workers"),
    (_objnav, ["--image-every", "0", "--out", "{tmp}/run"], "--image-every must be a positive integer, got '0'"),
    (_objnav, ["--image-every", "-5", "--out", "{tmp}/run"], "--image-every must be a positive integer, got '-5'"),
    (_objnav, ["--episodes", "0", "--out", "{tmp}/run"], "--episodes must be a positive integer"),
    (_objnav, ["--seed", "-1", "--out", "{tmp}/run"], "--seed must be a non-negative integer, got '-1'"),
    (_objnav, ["--habit", "4", "--out", "{tmp}/run"], "argument --habit: invalid choice: 4"),
    (_objnav, ["--method", "homerr", "--out", "{tmp}/run"], "unknown method 'homerr'"),
    (_objnav, ["--method", "tap_lgx", "--search", "belief", "--out", "{tmp}/run"], "tap_lgx explores by itself"),
    (_objnav, ["--method", "no_such_module:build", "--out", "{tmp}/run"], "cannot import no_such_module"),
    (_distributional, ["--homes", "0", "--out", "{tmp}/run"], "--homes must be a positive integer, got '0'"),
    (_distributional, ["--homes", "-1", "--out", "{tmp}/run"], "--homes must be a positive integer, got '-1'"),
    (_distributional, ["--plot", "-1", "--out", "{tmp}/run"], "--plot must be a non-negative integer"),
    (_distributional, ["--seed", "-1", "--out", "{tmp}/run"], "--seed must be a non-negative integer"),
    (_distributional, ["--habit", "5", "--out", "{tmp}/run"], "unknown habit '5'"),
    (_distributional, ["--methods", "tap_lgx", "--out", "{tmp}/run"], "cannot run the distributional protocol"),
    (_accuracy, ["--habit", "1", "--method", "homer", "--homes", "0"], "--homes must be a positive integer"),
    (_accuracy, ["--habit", "1", "--method", "flowmaps"], "flowmaps does not rank receptacles"),
    (
        _objnav,
        ["--data", "{tmp}/folder", "--out", "{tmp}/folder/habit2/run"],
        "would write into the run's input (--data",
    ),
    (_distributional, ["--data", "{tmp}/folder", "--out", "{tmp}/folder"], "would write into the run's input"),
    (_objnav, ["--seeds", "{tmp}/a_file", "--out", "{tmp}/run"], "argument --seeds: {tmp}/a_file: corrupt JSON"),
    (_objnav, ["--seeds", "{tmp}/none.json", "--out", "{tmp}/run"], "{tmp}/none.json: no such file"),
    (_objnav, ["--split", "val", "--out", "{tmp}/run"], "argument --split: invalid choice: 'val'"),
    (_distributional, ["--seeds", "{tmp}/a_file", "--out", "{tmp}/run"], "{tmp}/a_file: corrupt JSON"),
    (_distributional, ["--seeds", "{tmp}/folder", "--out", "{tmp}/run"], "{tmp}/folder: no such file"),
    (_accuracy, ["--habit", "1", "--method", "homer", "--seeds", "{tmp}/a_file"], "{tmp}/a_file: corrupt JSON"),
    (_dataset, ["--habit", "1", "--split", "test", "--val", "3", "--out", "{tmp}/new"], "drop them with --split"),
    (_gym_agents, ["--episodes", "0"], "--episodes must be a positive integer"),
    (_gym_agents, ["--seed", "-1"], "--seed must be a non-negative integer"),
    (_compare, ["{tmp}/folder", "{tmp}/a_file"], "{tmp}/folder holds no per-unit rows"),
    (_compare, ["{tmp}/missing", "{tmp}/folder"], "{tmp}/missing does not exist"),
    (_compare, ["{tmp}/a", "{tmp}/b", "--resamples", "10"], "--resamples must be an integer >= 100, got '10'"),
    (_make_results, ["--tables", "objnav", "nav"], "argument --tables: invalid choice: 'nav'"),
    (_make_results, ["--split", "val"], "argument --split: invalid choice: 'val'"),
    (_make_results, ["--methods", "homerr"], "unknown method 'homerr' for the tables"),
    (_make_results, ["--methods", "naive_llm"], "naive_llm needs an LLM server: run its protocol's command"),
    (_make_results, ["--tables", "receptacle", "--methods", "random"], "has no run in --tables receptacle"),
    (_make_results, ["--homes", "1"], "--homes and --episodes make partial runs: give them a --results folder"),
    (_make_results, ["--workers", "0", "--results", "{tmp}/folder"], "--workers must be a positive integer"),
]


@pytest.mark.parametrize(("command", "argv", "expected"), CASES, ids=lambda v: getattr(v, "__name__", None))
def test_bad_input_is_one_line_with_status_2_and_changes_nothing(command, argv, expected, tmp_path, capsys):
    (tmp_path / "folder").mkdir()
    (tmp_path / "a_file").write_text("keep me\n")
    before = _snapshot(tmp_path)
    argv = [arg.replace("{tmp}", str(tmp_path)) for arg in argv]
    code, err = _run_main(command, argv, capsys)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("error: "), err
    assert expected.replace("{tmp}", str(tmp_path)) in err
    assert _snapshot(tmp_path) == before


@pytest.mark.parametrize("command", [_objnav, _distributional])
@pytest.mark.parametrize("workers", ["0", "-2", "two"])
def test_workers_must_be_a_positive_integer(command, workers, tmp_path, capsys):
    code, err = _run_main(command, ["--habit", "1", "--workers", workers, "--out", str(tmp_path / "out")], capsys)
    assert code == 2
    last = err.strip().splitlines()[-1]  # argparse prints these commands' usage first
    assert f"--workers must be a positive integer, got '{workers}'" in last and "Traceback" not in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("command", "argv"),
    [
        (_objnav, ["--method", "freqprior", "--workers", "1", "--out", "{tmp}/run"]),
        (_distributional, ["--methods", "freqprior", "--workers", "1", "--out", "{tmp}/run"]),
        (_accuracy, ["--method", "freqprior", "--out", "{tmp}/run.json"]),
    ],
    ids=lambda v: getattr(v, "__name__", None),
)
def test_a_seed_file_of_homes_off_the_split_is_one_line_and_generates_nothing(command, argv, tmp_path, capsys):
    """Test homes under the default minival split, and validation homes under --split test."""
    (tmp_path / "test_homes.json").write_text('{"split": "test", "seeds": [2000000]}')
    (tmp_path / "val_homes.json").write_text("[1000030]")
    argv = ["--habit", "1", "--data", "{tmp}/data", *argv]
    for extra, expected in (
        (["--seeds", "{tmp}/test_homes.json"], "home 2000000 is not a validation home"),
        (["--seeds", "{tmp}/val_homes.json", "--split", "test"], "home 1000030 is not one of the test split's homes"),
    ):
        code, err = _run_main(command, [arg.replace("{tmp}", str(tmp_path)) for arg in argv + extra], capsys)
        assert code == 2 and err.count("\n") == 1 and err.startswith("error: ") and expected in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["test_homes.json", "val_homes.json"]


def test_homes_seed_minus_one_in_a_subprocess_has_no_traceback():
    run = subprocess.run(
        [sys.executable, "-m", "sim.homes", "--seed", "-1"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
    )
    assert run.returncode == 2 and run.stderr == "error: --seed must be a non-negative integer, got -1\n"


@pytest.mark.parametrize(
    ("name", "content", "expected"),
    [
        ("minival.json", '{"habit": 1, "seeds": [1000000,', "corrupt JSON"),
        ("minival.json", '{"habit": 1}', "no 'seeds'"),
        ("minival.json", '{"seeds": ["a"]}', "'seeds' is not a list of home seeds"),
        ("freq_prior.json", "{", "corrupt JSON"),
        ("freq_prior.json", '{"table": [[1, 2]]}', "'table' is not a 41 x 17 table"),
    ],
)
def test_a_malformed_data_set_json_names_the_file_and_the_remedy(name, content, expected, tmp_path):
    from sim.dataset import DataError, load_freq_prior, load_minival

    path = tmp_path / "habit1" / name
    path.parent.mkdir()
    path.write_text(content)
    load = load_minival if name == "minival.json" else load_freq_prior
    with pytest.raises(DataError) as error:
        load(tmp_path, 1)
    text = str(error.value)
    assert text.startswith(f"{path}: ") and expected in text and "\n" not in text
    assert "python -m sim.dataset --habit 1" in text
    assert path.read_text() == content


def test_a_malformed_minival_json_stops_objnav_with_one_line(tmp_path, capsys):
    path = tmp_path / "habit1" / "minival.json"
    path.parent.mkdir()
    path.write_text('{"habit": 1, "seeds": [1000000,')
    out = tmp_path / "out"
    argv = ["--habit", "1", "--method", "random", "--data", str(tmp_path), "--workers", "1", "--out", str(out)]
    code, err = _run_main(_objnav, argv, capsys)
    assert code == 2 and err.count("\n") == 1, err
    assert str(path) in err and "python -m sim.dataset --habit 1" in err
    assert path.read_text() == '{"habit": 1, "seeds": [1000000,'  # left as it was
