"""Every package's public face is one pattern: its ``__init__.pyi`` lists explicit imports
and ``__all__``, its ``__init__.py`` hands them out on first use (attach_stub)."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO

PACKAGES = ("robot_description", "ipm", "estimation", "calibrate")
FACE = (
    "from robot_description.plumbing.faces import attach_stub",
    "__getattr__, __dir__, __all__ = attach_stub(__name__, __file__)",
)


def _package_dirs() -> list[Path]:
    return sorted(
        init.parent
        for top in PACKAGES
        for init in (REPO / top).rglob("__init__.py")
        if "__pycache__" not in init.parts
    )


def _dotted(directory: Path) -> str:
    return ".".join(directory.relative_to(REPO).parts)


@pytest.mark.parametrize("directory", _package_dirs(), ids=_dotted)
def test_the_face_is_the_one_pattern(directory: Path) -> None:
    init = ast.parse((directory / "__init__.py").read_text())
    body = init.body
    assert isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant), (
        "a docstring first"
    )
    assert tuple(ast.unparse(node) for node in body[1:]) == FACE
    stub = directory / "__init__.pyi"
    assert stub.is_file(), f"{stub} lists the package's public names"


@pytest.mark.parametrize("directory", _package_dirs(), ids=_dotted)
def test_every_public_name_resolves_and_none_is_a_submodule(directory: Path) -> None:
    package = importlib.import_module(_dotted(directory))
    submodules = {p.stem for p in directory.glob("*.py")} | {
        p.name for p in directory.iterdir() if (p / "__init__.py").is_file()
    }
    for name in package.__all__:
        # a public name that is also a submodule's would be shadowed by the submodule
        assert name not in submodules, f"{_dotted(directory)}.{name} is also a submodule"
        assert getattr(package, name) is not None
        assert name in dir(package)
    with pytest.raises(AttributeError):
        package.no_such_name  # noqa: B018


def test_importing_the_faces_imports_nothing_heavy() -> None:
    heavy = ("numpy", "pinocchio", "cv2", "scipy", "matplotlib", "filterpy")
    code = (
        "import sys\n"
        + "".join(f"import {_dotted(d)}\n" for d in _package_dirs())
        + f"print(','.join(m for m in {heavy!r} if m in sys.modules))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == ""
