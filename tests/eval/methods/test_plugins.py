"""The plug-in path (eval/methods/registry.py): the worked example docs/examples/hour_prior loaded by
`package.module:factory` and by its entry point, run through the protocols with its rows, table line and
provenance; and every way a plug-in can be broken, each one line on stderr and exit 2 with no results."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from eval import distributional, objnav, receptacle_accuracy
from eval.core.protocol import answer_kinds
from eval.core.provenance import content_hash
from eval.methods import __main__ as methods_cli
from eval.methods import build_method
from eval.methods.registry import ENTRY_POINT_GROUP, PluginError, method_names

REPOSITORY = Path(__file__).resolve().parents[3]
EXAMPLE_SRC = REPOSITORY / "docs" / "examples" / "hour_prior" / "src"
FACTORY = "hour_prior:build"


@pytest.fixture
def example(monkeypatch):
    """The example's source on sys.path, and on PYTHONPATH for subprocesses."""
    monkeypatch.syspath_prepend(str(EXAMPLE_SRC))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(p for p in (str(EXAMPLE_SRC), os.environ.get("PYTHONPATH")) if p))
    return EXAMPLE_SRC


@pytest.fixture
def installed(example, tmp_path, monkeypatch):
    """The example as pip would install it, as far as importlib.metadata sees: a dist-info folder with its
    entry point (and a second plug-in whose module does not exist) in a folder on sys.path."""
    site = tmp_path / "site"
    info = site / "hour_prior-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: hour_prior\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        f"[{ENTRY_POINT_GROUP}]\nhour_prior = {FACTORY}\nbroken_plugin = no_such_module_for_the_test:build\n"
    )
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join((str(site), os.environ["PYTHONPATH"])))
    return site


def test_the_example_builds_by_factory_with_what_it_loads(example, data_root):
    method = build_method(FACTORY, 1, data_root, [REPOSITORY / "checkpoints"])
    assert method.name == "hour_prior"
    assert answer_kinds(method) == {"samples", "goals", "belief", "receptacles"}
    assert [Path(p).name for p in method.checkpoints] == ["freq_prior.json"]
    assert all(Path(p).is_file() for p in method.checkpoints)


def test_the_entry_point_lists_it_by_name(installed, data_root, capsys):
    assert method_names()[-2:] == ("hour_prior", "broken_plugin")
    assert "hour_prior" not in method_names(tag="objnav")  # the tags are the shipped tables'
    assert objnav.parse_args(["--help"]) == 0
    assert "hour_prior (plug-in)" in " ".join(capsys.readouterr().out.split())
    assert build_method("hour_prior", 1, data_root, [REPOSITORY / "checkpoints"], protocol="receptacle").name == (
        "hour_prior"
    )
    assert methods_cli.main([]) == 0
    listing = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()}
    assert "known once built" in listing["hour_prior"]
    assert "cannot import no_such_module_for_the_test" in listing["broken_plugin"]
    # a broken installed plug-in is one line naming it, whatever the command
    assert objnav.main(["--habit", "1", "--method", "broken_plugin", "--data", str(data_root)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "plug-in 'broken_plugin'" in err and "cannot import" in err, err
    # and a fresh interpreter sees the entry point the same way (PYTHONPATH, as an installed package)
    listed = subprocess.run(
        [sys.executable, "-m", "eval.methods"], capture_output=True, text=True, cwd=REPOSITORY, timeout=120
    )
    assert listed.returncode == 0, listed.stderr
    assert any(line.split()[0] == "hour_prior" for line in listed.stdout.splitlines())


def test_the_example_runs_the_distributional_protocol(example, data_root, tmp_path, capsys):
    out = tmp_path / "dist"
    args = ["--habit", "1", "--methods", FACTORY, "--homes", "1", "--data", str(data_root), "--out", str(out)]
    assert distributional.main(args) == 0
    printed = capsys.readouterr().out
    rows = [json.loads(line) for line in (out / "rows.jsonl").read_text().splitlines()]
    assert rows and all(row["method"] == FACTORY for row in rows)
    assert all(np.isfinite(row["minFDE"]) and 0 <= row["Rec@1"] <= 1 for row in rows)
    assert any(line.startswith(f"| {FACTORY} |") for line in printed.splitlines())
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["methods"]) == [FACTORY]
    loaded = summary["provenance"]["checkpoints"]
    assert [Path(r["path"]).name for r in loaded] == ["freq_prior.json"]
    assert loaded[0]["sha256"] == content_hash(Path(loaded[0]["path"]))


@pytest.mark.parametrize("search", ["paper", "belief"])
def test_the_example_runs_objnav(example, data_root, tmp_path, capsys, search):
    out = tmp_path / search
    args = ["--habit", "1", "--method", FACTORY, "--episodes", "3", "--no-mcap", "--workers", "1"]
    args += ["--search", search, "--data", str(data_root), "--out", str(out)]
    assert objnav.main(args) == 0
    printed = capsys.readouterr().out
    rows = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert [row["index"] for row in rows] == [0, 1, 2] and all(row["method"] == "hour_prior" for row in rows)
    assert any(line.startswith(f"| {FACTORY} | 3 |") for line in printed.splitlines())
    assert f"{FACTORY} loads " in printed and "freq_prior.json" in printed
    run = json.loads((out / "run.json").read_text())
    assert run["method"] == FACTORY and run.get("search", "paper") == search
    loaded = run["provenance"]["checkpoints"]
    assert [Path(r["path"]).name for r in loaded] == ["freq_prior.json"]
    assert loaded[0]["sha256"] == content_hash(Path(loaded[0]["path"]))
    assert json.loads((out / "summary.json").read_text())["summary"]["episodes"] == 3


# Broken plug-ins: each a module of its own (written once per module run into a folder on sys.path).
BROKEN = {
    "plugin_import_fails": "raise RuntimeError('the module is broken\\non two lines')\n",
    "plugin_cases": textwrap.dedent(
        """
        from eval.methods.base import ReceptacleMethod

        not_callable = 3


        class Nothing:
            name = "nothing"


        def answers_nothing(context):
            return Nothing()


        def raises(context):
            raise RuntimeError("no table for this habit")


        class Failing(ReceptacleMethod):
            name = "failing"

            def receptacle_probabilities(self, query):
                raise RuntimeError("the model fell over")


        def fails_answering(context):
            return Failing()
        """
    ),
}
CASES = {
    "import error": ("plugin_import_fails:build", "cannot import plugin_import_fails (RuntimeError: the module is"),
    "missing attribute": ("plugin_cases:missing", "plugin_cases has no 'missing'"),
    "not callable": ("plugin_cases:not_callable", "plugin_cases:not_callable is a int, not a factory"),
    "no answer": ("plugin_cases:answers_nothing", "answers nothing the protocols ask"),
    "factory raises": ("plugin_cases:raises", "building it raised RuntimeError: no table for this habit"),
    "answer raises": ("plugin_cases:fails_answering", "receptacle_probabilities raised RuntimeError: the model fell"),
}
# eval/objnav.py's main catches LLMError and OSError around run_episodes, not PluginError: an answer that
# raises mid-episode ends in a traceback until that `except LLMError` also names PluginError.


@pytest.fixture(scope="module")
def broken(tmp_path_factory):
    folder = tmp_path_factory.mktemp("plugins")
    for name, source in BROKEN.items():
        (folder / f"{name}.py").write_text(source)
    sys.path.insert(0, str(folder))
    yield folder
    sys.path.remove(str(folder))
    for name in BROKEN:
        sys.modules.pop(name, None)


def _command(command: str, method: str, data_root: Path, out: Path) -> tuple[int, list[Path]]:
    """(exit status, the result files it must not have written) of a small run of `command`."""
    base = ["--habit", "1", "--data", str(data_root)]
    if command == "objnav":
        args = base + ["--method", method, "--episodes", "1", "--no-mcap", "--workers", "1", "--out", str(out)]
        return objnav.main(args), [out / "summary.json", out / "table.md"]
    if command == "distributional":
        args = base + ["--methods", method, "--homes", "1", "--out", str(out)]
        return distributional.main(args), [out / "summary.json", out / "table.md"]
    result = out / "accuracy.json"
    return receptacle_accuracy.main(base + ["--method", method, "--homes", "1", "--out", str(result)]), [result]


@pytest.mark.parametrize(
    "command, case",
    [pytest.param(command, case) for command in ("distributional", "objnav", "receptacle_accuracy") for case in CASES],
)
def test_a_broken_plugin_is_one_line_and_no_results(broken, data_root, tmp_path, capsys, command, case):
    method, message = CASES[case]
    status, results = _command(command, method, data_root, tmp_path / "out")
    err = capsys.readouterr().err
    assert status == 2, err
    [line] = messages(err)
    assert line.startswith("error: ") and repr(method) in line and message in line, err
    assert not [path for path in results if path.exists()]


def messages(err: str) -> list[str]:
    """The lines of stderr a terminal shows, less the progress bars (tqdm's, when the run had started)."""
    shown = (line.rpartition("\r")[2] for line in err.split("\n"))
    return [line for line in shown if line.strip() and not re.search(r"\d+%\|", line)]


def test_the_guard_keeps_the_kinds_and_the_batch(broken, example, data_root, minival_query):
    record, query = minival_query
    failing = build_method("plugin_cases:fails_answering", 1, data_root)
    assert answer_kinds(failing) == {"samples", "goals", "belief", "receptacles"}
    for answer in (
        lambda: failing.sample_many([query], 3, np.random.default_rng(0)),
        lambda: failing.belief(query, np.random.default_rng(0)),
        lambda: failing.goals(query, np.zeros(2), np.random.default_rng(0)),
    ):  # each reaches receptacle_probabilities through its guard, which names it
        with pytest.raises(PluginError, match=r"^plug-in 'plugin_cases:fails_answering': receptacle_probabilities"):
            answer()
    guarded = build_method(FACTORY, 1, data_root)
    plain = build_method(FACTORY, 1, data_root)
    object.__delattr__(plain, "sample")  # the class's own, unguarded
    a = guarded.sample_many([query, query], 4, np.random.default_rng(7))
    b = [plain.sample(q, 4, rng) for rng in [np.random.default_rng(7)] for q in (query, query)]
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
