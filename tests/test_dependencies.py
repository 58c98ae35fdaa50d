"""pyproject.toml's ranges and constraints.txt's exact versions agree: every pinned version is one the ranges
admit, every dependency is pinned, and the installed packages are the pinned ones (what `make` installs)."""

from __future__ import annotations

import tomllib
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

REPO = Path(__file__).resolve().parents[1]


def pinned() -> dict[str, Version]:
    lines = (REPO / "constraints.txt").read_text().splitlines()
    pairs = (line.split("==") for line in lines if line.strip() and not line.startswith("#"))
    return {canonicalize_name(name): Version(version) for name, version in pairs}


def requirements() -> list[Requirement]:
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    extras = [r for group in ("dev", "cluster") for r in project["optional-dependencies"][group]]
    return [Requirement(r) for r in project["dependencies"] + extras]


def test_every_dependency_is_pinned_within_its_range():
    versions = pinned()
    for requirement in requirements():
        name = canonicalize_name(requirement.name)
        assert name in versions, f"constraints.txt does not pin {requirement.name}"
        assert requirement.specifier.contains(versions[name], prereleases=True), (
            f"constraints.txt pins {name} {versions[name]}, outside pyproject.toml's {requirement}"
        )


def test_the_installed_stack_is_the_pinned_one():
    for name, version in pinned().items():
        try:
            installed = Version(metadata.version(name))
        except metadata.PackageNotFoundError:
            continue  # a platform-specific pin (none on this machine)
        assert Version(installed.base_version) == Version(version.base_version), (
            f"{name} {installed} is installed, constraints.txt pins {version}: reinstall with make"
        )


def test_dm_controls_own_requirements_admit_the_pinned_mujoco():
    mujoco = pinned()["mujoco"]
    needs = [Requirement(r) for r in metadata.requires("dm-control") or []]
    for requirement in needs:
        if canonicalize_name(requirement.name) == "mujoco":
            assert requirement.specifier.contains(mujoco), f"dm-control needs {requirement}, pinned {mujoco}"
