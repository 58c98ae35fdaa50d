"""The README's layout section lists every module of the packages, and nothing that is not there."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("sim", "robots", "flowmaps", "eval")


def layout_entries() -> dict[str, str]:
    """'eval/env/world' -> its description, from the indented tree in README.md's ## Layout block."""
    block = REPO.joinpath("README.md").read_text().split("## Layout", 1)[1].split("```")[1]
    entries, parents = {}, []
    for line in block.splitlines():
        match = re.match(r"^( *)(\S+)\s*(.*)$", line)
        if not match:
            continue
        depth, name, text = len(match.group(1)) // 2, match.group(2), match.group(3)
        if depth > len(parents) and entries:  # a description's continuation line
            last = next(reversed(entries))
            entries[last] += " " + line.strip()
            continue
        parents = parents[:depth]
        entries["/".join([*parents, name.rstrip("/")])] = text
        if name.endswith("/"):
            parents.append(name.rstrip("/"))
    return entries


def test_every_module_has_a_line_and_every_line_a_module():
    entries = layout_entries()
    modules = {
        p.relative_to(REPO).with_suffix("").as_posix()
        for package in PACKAGES
        for p in (REPO / package).rglob("*.py")
        if p.stem not in ("__init__", "__main__")
    }
    listed = {name for name in entries if name.split("/")[0] in PACKAGES and not name.endswith("__init__")}
    packages = {name for name in listed if (REPO / name).is_dir()}
    # A subpackage listed on one line names its modules in that line (eval/methods/homer/: config, graph, ...).
    covered = {
        m
        for m in modules
        for package in packages - set(PACKAGES)
        if m.startswith(package + "/") and re.search(rf"\b{m.rsplit('/', 1)[1]}\b", entries[package])
    }
    missing = modules - listed - covered
    assert not missing, f"modules without a line in README.md's layout: {sorted(missing)}"
    stale = {name for name in listed - packages if not (REPO / f"{name}.py").is_file()}
    assert not stale, f"README.md's layout lists modules that do not exist: {sorted(stale)}"
