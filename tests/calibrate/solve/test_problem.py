"""The Problem protocol: the code that takes a problem knows no concrete problem class,
and both problems (the point targets' and the field's) have every member of it."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import numpy as np
import pytest

from calibrate.solve.problem import PointProblem, Problem

REPO = Path(__file__).resolve().parents[3]
#: The modules that take a problem, and the concrete problems they must not know.
PROBLEM_USERS = (
    "calibrate/solve/solvers.py",
    "calibrate/assess/uncertainty.py",
    "calibrate/assess/validation.py",
    "calibrate/solve/offset_selection.py",
)
CONCRETE_MODULES = {"calibrate.solve.points", "calibrate.targets.field.problem"}
CONCRETE_NAMES = {"CalibrationProblem", "FieldProblem"}


def _imports(tree: ast.AST) -> list[tuple[str, str]]:
    """(module, name) of every import anywhere in ``tree`` (functions, TYPE_CHECKING)."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(alias.name, "") for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            found += [(node.module or "", alias.name) for alias in node.names]
    return found


@pytest.mark.parametrize("path", PROBLEM_USERS)
def test_problem_users_import_no_concrete_problem(path: str) -> None:
    tree = ast.parse((REPO / path).read_text(encoding="utf-8"), path)
    for module, name in _imports(tree):
        assert module not in CONCRETE_MODULES, (path, module)
        assert not any(module.startswith(f"{m}.") for m in CONCRETE_MODULES), (path, module)
        assert name not in CONCRETE_NAMES, (path, module, name)
        # nor the module through its package (``from calibrate.solve import points``)
        assert f"{module}.{name}" not in CONCRETE_MODULES, (path, module, name)
    named = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    named |= {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
    assert not named & CONCRETE_NAMES, (path, named & CONCRETE_NAMES)


def _members(protocol: type) -> dict[str, object]:
    """{name: declaration} of every member of ``protocol`` and the protocols it extends
    (annotated attributes as None)."""
    members: dict[str, object] = {}
    for cls in reversed(protocol.__mro__):
        if (
            cls in (object,)
            or not getattr(cls, "_is_protocol", False)
            or cls.__module__ == "typing"
        ):
            continue
        members.update(dict.fromkeys(cls.__dict__.get("__annotations__", {})))
        members.update(
            {n: v for n, v in vars(cls).items() if not n.startswith("_") and callable(v)}
        )
        members.update({n: v for n, v in vars(cls).items() if isinstance(v, property)})
    return members


def test_the_protocols_list_what_their_users_touch() -> None:
    point_only = set(_members(PointProblem)) - set(_members(Problem))
    assert {"residuals", "jacobian", "normal_equations", "frame_subset", "excluding"} <= set(
        _members(Problem)
    )
    assert point_only == {
        "targets", "targets_all", "marker_ids_all", "outlier_x", "rule", "ground_errors",
        "rebuilt",
    }  # fmt: skip


def _check_members(problem: object, protocol: type) -> None:
    for name, declared in _members(protocol).items():
        assert hasattr(problem, name), (type(problem).__name__, name)
        value = getattr(problem, name)
        if isinstance(declared, property) or declared is None:
            assert not inspect.ismethod(value), (type(problem).__name__, name)
            continue
        assert callable(value), (type(problem).__name__, name)
        wanted = list(inspect.signature(declared).parameters.values())[1:]  # without self
        given = inspect.signature(value).parameters
        for parameter in wanted:
            assert parameter.name in given, (type(problem).__name__, name, parameter.name)
            mine = given[parameter.name]
            assert mine.kind == parameter.kind, (type(problem).__name__, name, parameter.name)
            if parameter.default is not inspect.Parameter.empty:
                assert mine.default == parameter.default, (name, parameter.name)
        extra = [p for n, p in given.items() if n not in {w.name for w in wanted}]
        assert all(p.default is not inspect.Parameter.empty for p in extra), (name, extra)


def test_both_problems_have_every_member_of_the_protocol(problem) -> None:  # noqa: ANN001
    _check_members(problem, Problem)
    assert problem.residual_kind in ("ground", "image")
    n, k = problem.n_detections, len(problem.offsets)
    x = np.zeros(k)
    assert problem.residuals(x).shape == (2 * n,)
    assert problem.jacobian(x).shape == (2 * n, k)
    jtj, jtr, residuals = problem.normal_equations(x)
    assert jtj.shape == (k, k) and jtr.shape == (k,) and residuals.shape == (n, 2)
    assert problem.pose_index.shape == problem.marker_ids.shape == (n,)
    points, valid = problem.ground_points(x)
    assert points.shape[0] == valid.shape[0] == n
    assert type(problem.with_residual("ground")) is type(problem)


def test_the_point_problem_has_every_member_of_the_point_protocol(carpet_problem) -> None:  # noqa: ANN001
    _check_members(carpet_problem, PointProblem)
    p = carpet_problem
    assert p.targets.shape == (p.n_detections, 2)
    assert p.targets_all.shape == (len(p.marker_ids_all), 2)
    assert np.array_equal(p.marker_ids, p.marker_ids_all[p.inlier_index])


def test_rebuilt_on_the_same_detections_is_the_same_problem(carpet_problem) -> None:  # noqa: ANN001
    p = carpet_problem
    again = p.rebuilt(p.bound)
    x = np.radians([1.0, -0.5, 0.3, 0.2, -0.4])
    assert again.rule == p.rule and again.residual_kind == p.residual_kind
    assert np.array_equal(again.residuals(x), p.residuals(x))
    image = p.with_residual("image").rebuilt(p.bound)
    assert image.residual_kind == "image"
