"""The benchmarks share one harness (benchmarks/harness.py) and import the installed package as it is."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCRIPTS = sorted(p for p in (REPO / "benchmarks").glob("*.py") if p.name != "harness.py")


def test_no_benchmark_edits_the_import_path_or_loads_a_file_as_a_module():
    edits = [
        p.name
        for p in SCRIPTS
        if re.search(r"sys\.path|spec_from_file_location|^\s*(from|import) test", p.read_text(), re.M)
    ]
    assert not edits, f"these benchmarks edit sys.path or import a test: {edits}"


def test_every_benchmark_takes_its_options_and_writes_its_results_through_the_harness():
    own = [
        p.name
        for p in SCRIPTS
        if re.search(
            r"argparse\.ArgumentParser|\.write_text\(json\.dumps|platform\.|lscpu|"
            r"/proc/cpuinfo|add_argument\(\"--(data|habits?)\"",
            p.read_text(),
        )
    ]
    assert not own, f"these benchmarks declare --data/--habit or write and stamp results themselves: {own}"
    assert all(re.search(r"^from harness import", p.read_text(), re.M) or p.name == "tables.py" for p in SCRIPTS)
