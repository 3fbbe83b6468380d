"""Outputs: file modes, outputs that would replace inputs, ``--out``
errors, stale results, and interrupts (SIGINT, SIGTERM) at every step of a write.

The guarantees are described in docs/reliability.md ("Outputs").
"""

from __future__ import annotations

import os
import shutil
import signal
import stat
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

import calibrate.output.report as report_module
import calibrate.pipeline as run_module
import robot_description.plumbing.files as fileio
from calibrate.cli.program import main
from robot_description.plumbing.files import (
    OutputError,
    atomic_path,
    atomic_write_text,
    output_folder,
)
from robot_description.urdf import bundled_path
from tests.conftest import REPO

CALIBRATION_FILES = {"calibration.yaml", "calibrated.urdf", "report.md"}


# ---------------------------------------------------------------- helpers


@pytest.fixture
def umask() -> Iterator[None]:
    """Restore the process umask after a test that sets it."""
    previous = os.umask(0o022)
    os.umask(previous)
    try:
        yield
    finally:
        os.umask(previous)


def simulate(out: Path, *extra: str, frames: int = 40, seed: int = 1) -> None:
    args = ["simulate", "--out", str(out), "--frames", str(frames), "--seed", str(seed), *extra]
    assert main(args) == 0


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file below ``folder`` (relative path -> content)."""
    return {
        p.relative_to(folder).as_posix(): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def leftovers(parent: Path) -> list[str]:
    """Temporary files or folders anywhere below ``parent`` (hidden names, ``.tmp``)."""
    return [
        p.relative_to(parent).as_posix()
        for p in parent.rglob("*")
        if p.name.startswith(".") or ".tmp" in p.name or p.name.endswith(".old")
    ]


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


@pytest.fixture(scope="module")
def datasets(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Two small simulated datasets (different seeds: different results)."""
    root = tmp_path_factory.mktemp("datasets")
    simulate(root / "a", seed=1)
    simulate(root / "b", seed=2)
    return root / "a", root / "b"


# ---------------------------------------------------------------- file modes


@pytest.mark.parametrize("mask", [0o022, 0o077])
def test_output_files_get_the_umask_mode(tmp_path: Path, mask: int, umask: None) -> None:
    os.umask(mask)
    atomic_write_text(tmp_path / "a.txt", "x")
    with atomic_path(tmp_path / "b.png") as tmp:
        tmp.write_bytes(b"png")
    assert mode(tmp_path / "a.txt") == 0o666 & ~mask
    assert mode(tmp_path / "b.png") == 0o666 & ~mask
    with output_folder(tmp_path / "out", ["f.txt"]) as folder:
        atomic_write_text(folder / "f.txt", "new")
    assert mode(tmp_path / "out") == 0o777 & ~mask
    assert mode(tmp_path / "out" / "f.txt") == 0o666 & ~mask
    # a whole command: the dataset folder and every file of it
    simulate(tmp_path / "ds", frames=10)
    assert mode(tmp_path / "ds") == 0o777 & ~mask
    files = [p for p in (tmp_path / "ds").iterdir()]
    assert len(files) >= 5
    assert {mode(p) for p in files} == {0o666 & ~mask}


# ---------------------------------------------------------------- outputs that replace inputs


def test_ipm_refuses_to_overwrite_its_dataset(
    datasets: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data, _ = datasets
    before = snapshot(data)
    capsys.readouterr()
    for target in (data / "frames.csv", data / "detections.csv", data / "dataset.yaml"):
        assert main(["ipm", str(data), "--out", str(target)]) == 2
        assert "is an input" in error_line(capsys)
    # the same file by another name: a hard link, a path through ..
    os.link(data / "frames.csv", tmp_path / "link.csv")
    assert main(["ipm", str(data), "--out", str(tmp_path / "link.csv")]) == 2
    assert "is an input" in error_line(capsys)
    assert main(["ipm", str(data), "--out", str(data / ".." / data.name / "frames.csv")]) == 2
    assert "is an input" in error_line(capsys)
    assert snapshot(data) == before
    assert main(["ipm", str(data), "--out", str(tmp_path / "ground.csv")]) == 0


def test_apply_refuses_to_overwrite_its_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    offsets = tmp_path / "o.yaml"
    offsets.write_text(
        "format: ipm-calibration-offsets\nversion: 1\noffsets_deg:\n  torso_roll: 1.0\n"
    )
    before = offsets.read_bytes()
    capsys.readouterr()
    assert main(["apply", str(offsets), "--robot", "kidsize", "--out", str(offsets)]) == 2
    assert "is an input" in error_line(capsys)
    assert offsets.read_bytes() == before
    urdf = tmp_path / "robot.urdf"
    assert main(["apply", str(offsets), "--robot", "kidsize", "--out", str(urdf)]) == 0
    capsys.readouterr()
    assert main(["apply", str(offsets), "--robot", str(urdf), "--out", str(urdf)]) == 2
    assert "is an input" in error_line(capsys)


def test_calibrate_and_carpet_refuse_their_inputs(
    datasets: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data, _ = datasets
    before = snapshot(data)
    capsys.readouterr()
    assert main(["calibrate", str(data), "--out", str(data), "--no-report"]) == 2
    assert "dataset's directory" in error_line(capsys)
    assert snapshot(data) == before
    # a robot file read that calibrated.urdf would replace
    urdf = tmp_path / "out" / "calibrated.urdf"
    urdf.parent.mkdir()
    shutil.copyfile(bundled_path("kidsize"), urdf)
    assert main(["calibrate", str(data), "--robot", str(urdf), "--out", str(urdf.parent)]) == 2
    assert "is an input" in error_line(capsys)
    # carpet --layout DIR/carpet.yaml --out DIR
    assert main(["carpet", "--out", str(tmp_path / "c")]) == 0
    layout = tmp_path / "c" / "carpet.yaml"
    text = layout.read_bytes()
    capsys.readouterr()
    assert main(["carpet", "--out", str(layout.parent), "--layout", str(layout)]) == 2
    assert "is an input" in error_line(capsys)
    assert layout.read_bytes() == text


def test_simulate_needs_force_over_a_dataset(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "ds"
    simulate(out, seed=1)
    before = snapshot(out)
    capsys.readouterr()
    assert main(["simulate", "--out", str(out), "--frames", "20"]) == 2
    assert "--force" in error_line(capsys)
    assert snapshot(out) == before
    # --force replaces the dataset: an image the new frames.csv does not name goes,
    # a file that is not the simulation's stays
    (out / "images").mkdir()
    (out / "images" / "frame_0999.png").write_bytes(b"stale")
    (out / "notes.txt").write_text("mine")
    simulate(out, "--force", frames=20, seed=3)
    assert not (out / "images").exists()
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "frames.csv").read_text().count("\n") == 21
    assert leftovers(tmp_path) == []


def test_simulate_refuses_to_replace_its_truth(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "ds"
    simulate(out, frames=10)
    truth = out / "truth.yaml"
    before = truth.read_bytes()
    capsys.readouterr()
    args = ["simulate", "--out", str(out), "--truth", str(truth), "--frames", "10", "--force"]
    assert main(args) == 2
    assert "is an input" in error_line(capsys)
    assert truth.read_bytes() == before


# ---------------------------------------------------------------- --out errors


def test_out_errors_are_one_named_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    offsets = tmp_path / "o.yaml"
    offsets.write_text(
        "format: ipm-calibration-offsets\nversion: 1\noffsets_deg:\n  torso_roll: 1.0\n"
    )
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    a_dir = tmp_path / "a_dir"
    a_dir.mkdir()
    capsys.readouterr()
    cases = [
        (["carpet", "--out", str(a_file)], "FileExistsError", a_file),
        (["apply", str(offsets), "--robot", "kidsize", "--out", str(a_dir)], "IsADirectoryError", a_dir),
        (["apply", str(offsets), "--robot", "kidsize", "--out", str(a_file / "x.urdf")],
         "FileExistsError", a_file),
        (["apply", str(offsets), "--robot", "kidsize", "--out", str(a_file / "d" / "x.urdf")],
         "NotADirectoryError", a_file / "d"),
        (["simulate", "--out", str(a_file), "--frames", "5"], "is a file", a_file),
    ]  # fmt: skip
    for argv, kind, path in cases:
        assert main(argv) == 2, argv
        line = error_line(capsys)
        assert kind in line, line
        if path is not None:
            assert str(path) in line, line
    assert a_file.read_text() == "x"
    assert list(a_dir.iterdir()) == []
    assert leftovers(tmp_path) == []


def test_output_error_api(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputError, match="FileExistsError"):
        atomic_write_text(tmp_path / "f" / "x.txt", "y")
    with pytest.raises(OutputError, match="is a file"):
        with output_folder(tmp_path / "f", []):
            pass
    assert leftovers(tmp_path) == []


# ---------------------------------------------------------------- stale results


def test_implausible_rerun_leaves_no_stale_urdf(
    datasets: tuple[Path, Path], tmp_path: Path
) -> None:
    data, _ = datasets
    out = tmp_path / "cal"
    assert main(["calibrate", str(data), "--out", str(out)]) == 0
    assert CALIBRATION_FILES <= set(os.listdir(out))
    (out / "figures" / "old_figure.png").write_bytes(b"stale")
    # the same data, judged implausible: no calibrated.urdf beside the new calibration.yaml
    args = ["calibrate", str(data), "--out", str(out), "--plausibility-deg", "0.001"]
    assert main(args) == 2
    assert not (out / "calibrated.urdf").exists()
    assert "plausibility_limit_deg: 0.001" in (out / "calibration.yaml").read_text()
    assert (out / "report.md").is_file()
    assert not (out / "figures" / "old_figure.png").exists()
    # --no-report: no report of the earlier run left either
    assert main(["calibrate", str(data), "--out", str(out), "--no-report"]) == 0
    assert set(os.listdir(out)) == {"calibration.yaml", "calibrated.urdf"}
    assert leftovers(tmp_path) == []


def test_calibrate_keeps_files_it_does_not_own(datasets: tuple[Path, Path], tmp_path: Path) -> None:
    data, _ = datasets
    shutil.copytree(data, tmp_path / "data")  # the dataset inside --out: kept
    (tmp_path / "notes.txt").write_text("mine")
    (tmp_path / "calibrated.urdf").write_text("stale")
    args = ["calibrate", str(tmp_path / "data"), "--out", str(tmp_path), "--no-report"]
    assert main(args) == 0
    assert (tmp_path / "notes.txt").read_text() == "mine"
    assert (tmp_path / "calibrated.urdf").read_text() != "stale"
    assert (tmp_path / "data" / "dataset.yaml").is_file()
    assert leftovers(tmp_path) == []


def test_write_results_removes_a_stale_urdf(datasets: tuple[Path, Path], tmp_path: Path) -> None:
    from calibrate.exceptions import ImplausibleResultError
    from calibrate.pipeline import CalibrationSettings, calibrate_dataset
    from calibrate.results import write_results
    from calibrate.session.reader import load_dataset

    data, _ = datasets
    run = calibrate_dataset(load_dataset(data), CalibrationSettings(plausibility_limit_deg=0.001))
    (tmp_path / "calibrated.urdf").write_text("stale")
    with pytest.raises(ImplausibleResultError):
        write_results(run, tmp_path)
    assert not (tmp_path / "calibrated.urdf").exists()
    assert (tmp_path / "calibration.yaml").is_file()


# ---------------------------------------------------------------- interrupts


class Interrupt:
    """Send ``sig`` to this process at the ``at``-th step of a calibrate run's writes."""

    def __init__(self, sig: int, at: int) -> None:
        self.sig, self.at, self.step = sig, at, 0

    def tick(self) -> None:
        self.step += 1
        if self.step == self.at:
            os.kill(os.getpid(), self.sig)
            time.sleep(0.01)  # the handler runs at the next bytecode: here


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_interrupted_calibrate_leaves_old_or_new(
    datasets: tuple[Path, Path],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    sig: int,
) -> None:
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signals reach the main thread only")
    previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        _interrupt_at_every_step(datasets, tmp_path, monkeypatch, sig)
    finally:
        signal.signal(signal.SIGINT, previous_int)


def _interrupt_at_every_step(
    datasets: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, sig: int
) -> None:
    data_a, data_b = datasets
    pristine = tmp_path / "pristine"
    assert main(["calibrate", str(data_a), "--out", str(pristine)]) == 0
    old = snapshot(pristine)
    # the new run's solution is computed once; each interrupted run redoes its writes
    real = run_module.calibrate_dataset
    cached = {}
    hook: list[Interrupt | None] = [None]

    def tick() -> None:
        if hook[0] is not None:
            hook[0].tick()

    def calibrate_dataset(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        if "run" not in cached:
            cached["run"] = real(*args, **kwargs)
        tick()  # step 1: the solve
        return cached["run"]

    real_path, real_commit = fileio.atomic_path, fileio._commit

    def atomic_path_hooked(path):  # noqa: ANN001, ANN202
        manager = real_path(path)

        class Hooked:
            def __enter__(self) -> Path:
                tmp = manager.__enter__()
                tick()  # a temporary file exists now
                return tmp

            def __exit__(self, *exc: object) -> bool | None:
                return manager.__exit__(*exc)

        return Hooked()

    def commit_hooked(*args):  # noqa: ANN002, ANN202
        tick()  # deferred until the swap is done: the new result
        return real_commit(*args)

    monkeypatch.setattr(run_module, "calibrate_dataset", calibrate_dataset)
    monkeypatch.setattr(fileio, "atomic_path", atomic_path_hooked)
    monkeypatch.setattr(report_module, "atomic_path", atomic_path_hooked)
    monkeypatch.setattr(fileio, "_commit", commit_hooked)

    out = tmp_path / "work" / "cal"
    reference = tmp_path / "reference"
    assert main(["calibrate", str(data_b), "--out", str(reference)]) == 0
    new = snapshot(reference)
    assert new["calibration.yaml"] != old["calibration.yaml"]
    counter = Interrupt(sig, at=0)
    hook[0] = counter
    assert main(["calibrate", str(data_b), "--out", str(tmp_path / "count")]) == 0
    steps = counter.step
    print(f"interrupt points: {steps}")
    assert steps >= 10  # the solve, every file (temporary file open), the swap
    outcomes = []
    for at in range(1, steps + 1):
        if out.exists():
            shutil.rmtree(out)
        shutil.copytree(pristine, out)
        hook[0] = Interrupt(sig, at)
        code = main(["calibrate", str(data_b), "--out", str(out)])
        assert code == (130 if sig == signal.SIGINT else 143), at
        now = snapshot(out)
        if now == old:
            outcomes.append("old")
        else:
            assert set(now) == set(new), at
            assert now["calibration.yaml"] == new["calibration.yaml"], at
            outcomes.append("new")
        assert leftovers(tmp_path / "work") == [], at
    assert outcomes == ["old"] * (steps - 1) + ["new"]


def test_sigterm_in_a_real_process_removes_the_temporary_figures(
    datasets: tuple[Path, Path], tmp_path: Path
) -> None:
    data, _ = datasets
    out = tmp_path / "cal"
    assert main(["calibrate", str(data), "--out", str(out), "--no-report"]) == 0
    old = snapshot(out)
    process = subprocess.Popen(
        [sys.executable, "-c", "import sys; from calibrate.cli.program import main; sys.exit(main())",
         "calibrate", str(data), "--out", str(out)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )  # fmt: skip
    # wait for the report's figures in the temporary folder, then SIGTERM
    deadline = time.monotonic() + 50
    while time.monotonic() < deadline and process.poll() is None:
        if any(tmp_path.glob(".cal.*.tmp/figures/*")):
            process.send_signal(signal.SIGTERM)
            break
        time.sleep(0.005)
    _, err = process.communicate(timeout=60)
    now = snapshot(out)
    # the previous result or the complete new one, whenever the signal landed
    assert now == old or set(now) >= CALIBRATION_FILES, sorted(now)
    if process.returncode == 143:  # our handler: one line
        assert err.strip() == "ipmcal: interrupted"
    else:
        # 0: finished before the signal; -15: the signal came after main() returned
        # (its handler restored), with the new result complete
        assert process.returncode in (0, -signal.SIGTERM), (process.returncode, err)
        assert set(now) >= CALIBRATION_FILES and now != old
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("where", ["mkstemp", "mkdtemp"])
def test_a_signal_while_the_temporary_is_made_leaves_none(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, where: str
) -> None:
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signals reach the main thread only")
    real = getattr(fileio.tempfile, where)

    def make(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        made = real(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGINT)  # held back until the name is known
        time.sleep(0.01)
        return made

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        monkeypatch.setattr(fileio.tempfile, where, make)
        with pytest.raises(KeyboardInterrupt):
            if where == "mkstemp":
                atomic_write_text(tmp_path / "a.txt", "x")
            else:
                with output_folder(tmp_path / "out", []):
                    pass
        monkeypatch.undo()
    finally:
        signal.signal(signal.SIGINT, previous)
    assert list(tmp_path.iterdir()) == []
