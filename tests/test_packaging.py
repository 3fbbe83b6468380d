"""Every data file the code reads from its packages ships in the wheel: a field model
missing from `pip install .` made `ipmcal demo --field` fail on a fresh machine while
the tests, run from the repository, passed."""

from __future__ import annotations

import fnmatch
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("robot_description", "ipm", "estimation", "calibrate")


def _data_files() -> list[Path]:
    return sorted(
        p
        for package in PACKAGES
        for p in (REPO / package).rglob("*")
        if p.is_file() and p.suffix not in (".py", ".pyc") and "__pycache__" not in p.parts
    )


def test_every_data_file_is_package_data() -> None:
    config = tomllib.loads((REPO / "pyproject.toml").read_text())
    patterns = config["tool"]["setuptools"]["package-data"]
    missing = []
    for path in _data_files():
        relative = path.relative_to(REPO)
        covered = False
        for package, globs in patterns.items():
            if package == "*":  # setuptools: every package, the glob on the file's name
                covered |= any(fnmatch.fnmatch(relative.name, g) for g in globs)
                continue
            root = Path(*package.split("."))
            if root in relative.parents:
                inside = relative.relative_to(root).as_posix()
                covered |= any(fnmatch.fnmatch(inside, g) for g in globs)
        if not covered:
            missing.append(str(relative))
    assert _data_files(), "no data files found: the test looks in the wrong place"
    assert not missing, f"not in [tool.setuptools.package-data]: {missing}"
