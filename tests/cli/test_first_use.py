"""A new user's first steps: --version, fast start-up, Ctrl-C, logs, --json, apply, paths."""

from __future__ import annotations

import importlib
import json
import math
import shutil
import signal
import subprocess
import sys
import time
from importlib.metadata import version
from pathlib import Path

import pytest
import yaml

from calibrate.cli.program import COMMANDS, build_parser, command_in, main
from calibrate.session.reader import load_dataset
from robot_description.offsets import read_offsets
from tests.calibrate.session.rosbag.bags import small_recording, write_bag
from tests.conftest import REPO

cli_module = importlib.import_module("calibrate.cli.program")

HEAVY = ("numpy", "pinocchio", "cv2", "scipy", "matplotlib", "filterpy", "reportlab", "rosbags")


def python(code: str, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code, *args],
        capture_output=True,
        text=True,
        cwd=cwd or REPO,
        timeout=300,
    )


def ipmcal(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """The console script's entry point in a fresh process (stderr is a pipe, not a tty)."""
    return python("import sys; from calibrate.cli.entry import main; sys.exit(main())", *args, cwd=cwd)


# ------------------------------------------------------------------ --version, start-up


def test_version(capsys) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out == f"ipmcal {version('ipmcal')}\n"


def test_help_imports_nothing_heavy() -> None:
    code = (
        "import sys\n"
        "from calibrate.cli.program import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit as e:\n    assert e.code == 0\n"
        f"print('heavy:', ','.join(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    done = python(code)
    assert done.returncode == 0, done.stderr
    assert "calibrate" in done.stdout and "from-bag" in done.stdout  # every command listed
    assert done.stdout.splitlines()[-1] == "heavy: "  # none of HEAVY imported


def test_command_modules_import_nothing_heavy() -> None:
    modules = ", ".join(repr(f"calibrate.cli.commands.{m}") for m in COMMANDS.values())
    code = (
        "import importlib, sys\n"
        f"for m in ({modules},):\n    importlib.import_module(m)\n"
        "import calibrate, robot_description, ipm, estimation\n"
        f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    done = python(code)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == ""


def test_command_in() -> None:
    assert command_in(["robot"]) == "robot"
    assert command_in(["-vv", "--package-path", "robot", "calibrate", "x"]) == "calibrate"
    assert command_in(["--package-path=/p", "-v", "demo", "--fast"]) == "demo"
    assert command_in(["--help"]) is None and command_in([]) is None
    assert command_in(["--package-path"]) is None  # a parse error: the full parser reports it


def test_every_command_has_its_arguments_when_chosen(capsys) -> None:
    for name in COMMANDS:
        with pytest.raises(SystemExit) as exit_:
            main([name, "--help"])
        assert exit_.value.code == 0
        assert "--package-path" in capsys.readouterr().out, name
    # the full parser (every command's arguments) still builds
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert all("--package-path" in p.format_help() for p in sub.choices.values())


def test_package_reexports_are_lazy_and_complete() -> None:
    import calibrate.targets.carpet.simulator  # noqa: F401 - the submodule first
    from calibrate import simulate

    # the function, as with the eager re-export, even after importing the submodule
    assert callable(simulate)
    assert simulate is sys.modules["calibrate.targets.carpet.simulator"].simulate
    for package in ("calibrate", "robot_description", "ipm", "estimation"):
        module = importlib.import_module(package)
        for name in module.__all__:
            value = getattr(module, name)
            assert value is not None, (package, name)
            assert name in dir(module)
        with pytest.raises(AttributeError):
            module.no_such_name  # noqa: B018


# ------------------------------------------------------------------ Ctrl-C


def test_interrupt_during_imports_is_one_line() -> None:
    code = (
        "import sys\n"
        "class Interrupt:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'calibrate.cli.program':\n"
        "            raise KeyboardInterrupt\n"
        "sys.meta_path.insert(0, Interrupt())\n"
        "from calibrate.cli.entry import main\n"
        "sys.exit(main())\n"
    )
    done = python(code, "--help")
    assert done.returncode == 130
    assert done.stderr == "ipmcal: interrupted\n"


def test_sigint_early_is_one_line(tmp_path) -> None:
    child = subprocess.Popen(
        [sys.executable, "-m", "calibrate.cli.entry", "demo", "--fast", "--out", str(tmp_path / "d")],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # wait until ipmcal is importing its heavy modules (numpy mapped: main() is running;
    # before Python installs its handler a SIGINT would kill it outright, which is not
    # what a user's Ctrl-C a second in meets), then interrupt; a SIGINT can be lost while
    # an extension module swaps handlers during its import: resend until the child reacts
    maps = Path(f"/proc/{child.pid}/maps")
    start = time.monotonic()
    while child.poll() is None and time.monotonic() - start < 60:
        if not maps.exists():  # no /proc: Python is up well within a second
            time.sleep(1.0)
            break
        try:
            if "numpy" in maps.read_text():
                break
        except OSError:
            break
        time.sleep(0.01)
    stderr = ""
    for _ in range(12):
        child.send_signal(signal.SIGINT)
        try:
            stderr = child.communicate(timeout=10)[1]
            break
        except subprocess.TimeoutExpired:
            continue
    else:
        child.kill()
        pytest.fail("the child ignored SIGINT for two minutes")
    assert child.returncode == 130, stderr
    assert "Traceback" not in stderr and stderr.strip().splitlines()[-1] == "ipmcal: interrupted"


def test_reader_gone_is_quiet() -> None:
    """``ipmcal robot | true``: no BrokenPipeError traceback."""
    child = subprocess.Popen(
        [sys.executable, "-m", "calibrate.cli.entry", "robot"],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    child.stdout.close()
    _, stderr = child.communicate(timeout=120)
    assert child.returncode == 1 and b"Traceback" not in stderr, stderr


# ------------------------------------------------------------------ logs, --json, apply


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory) -> tuple[Path, Path]:
    """(dataset, calibration dir): a small simulated dataset and its calibration."""
    root = tmp_path_factory.mktemp("rough")
    data, calib = root / "data", root / "calib"
    assert main(["simulate", "--out", str(data), "--frames", "200", "--seed", "4"]) == 0
    assert main(["calibrate", str(data), "--out", str(calib), "--no-report"]) == 0
    return data, calib


def test_verbose_logs_steps_counts_and_timings(tmp_path, calibrated) -> None:
    data, _ = calibrated
    done = ipmcal("-v", "calibrate", str(data), "--out", str(tmp_path / "c"), "--no-report")
    assert done.returncode == 0, done.stderr
    log = done.stderr
    for text in ("INFO", "dataset", "200 frames", "outliers:", "removed", "solve: lm",
                 "iterations", "wrote"):  # fmt: skip
        assert text in log, text
    debug = ipmcal("-vv", "robot")
    assert debug.returncode == 0 and "DEBUG" in debug.stderr and "INFO" in debug.stderr
    quiet = ipmcal("robot")
    assert quiet.returncode == 0 and quiet.stderr == ""


def test_json_of_every_command(tmp_path, calibrated, capsys) -> None:
    data, calib = calibrated

    def run_json(*args: str) -> dict:
        capsys.readouterr()
        assert main([*args, "--json"]) == 0
        return json.loads(capsys.readouterr().out)

    sim = run_json("simulate", "--out", str(tmp_path / "s"), "--frames", "30", "--seed", "2")
    assert sim["frames"] == 30 and sim["detections"] > 0
    assert sim["truth_deg"]["torso_roll"] == pytest.approx(7.0)

    rendered = tmp_path / "r"
    assert main(["simulate", "--out", str(rendered), "--frames", "4", "--render"]) == 0
    found = run_json("detect", str(rendered))
    assert found["images"] == 4 and found["detections"] > 0
    assert found["detections_file"] == str(rendered / "detections.csv")

    applied = run_json("apply", str(calib / "calibration.yaml"), "--out", str(tmp_path / "a.urdf"))
    saved = read_offsets(calib / "calibration.yaml")
    assert applied["offsets_deg"] == pytest.approx({k: math.degrees(v) for k, v in saved.items()})

    ground = run_json("ipm", str(data), "--out", str(tmp_path / "g.csv"))
    assert ground["detections"] == len(load_dataset(data).detections) >= ground["on_ground"] > 0

    carpet = run_json("carpet", "--out", str(tmp_path / "carpet"), "--page", "A0")
    assert carpet["markers"] == 120 and carpet["sheets"] == 6 and carpet["page"] == "A0"

    report = run_json("report", str(calib), "--out", str(tmp_path / "rep"))
    assert Path(report["report"]).is_file() and report["detections_used"] > 0

    bag = write_bag(tmp_path / "bag", small_recording(), storage="mcap")
    imported = run_json("from-bag", str(bag), "--out", str(tmp_path / "b"), "--robot",
                        "kidsize", "--no-detect")  # fmt: skip
    assert imported["frames"] == 6 and imported["detection"] is None

    capsys.readouterr()
    assert (
        main(["demo", "--fast", "--frames", "200", "--out", str(tmp_path / "demo"), "--json"]) == 0
    )
    out = capsys.readouterr()
    demo = json.loads(out.out)  # stdout is the JSON object only
    assert "[1/3]" in out.err and Path(demo["urdf"]).is_file()
    assert demo["result"]["offsets_deg"]["torso_roll"] == pytest.approx(7.0, abs=0.2)


def test_apply_takes_the_robot_from_calibration_yaml_and_prints_degrees(
    tmp_path, calibrated, capsys
) -> None:
    _, calib = calibrated
    capsys.readouterr()
    assert main(["apply", str(calib / "calibration.yaml"), "--out", str(tmp_path / "a.urdf")]) == 0
    out = capsys.readouterr().out
    assert "deg" in out and " rad" not in out
    assert "torso_roll +7.0" in out or "torso_roll +6.9" in out
    given = tmp_path / "b.urdf"
    args = ["apply", str(calib / "calibration.yaml"), "--out", str(given), "--robot", "kidsize"]
    assert main(args) == 0
    assert (tmp_path / "a.urdf").read_text() == given.read_text()
    # an offsets.yaml names no robot: one line saying to pass --robot, exit 2
    data, _ = calibrated
    capsys.readouterr()
    assert main(["apply", str(data / "truth.yaml"), "--out", str(tmp_path / "c.urdf")]) == 2
    err = capsys.readouterr().err
    assert "--robot" in err and len(err.strip().splitlines()) == 1


# ------------------------------------------------------------------ moved datasets


def test_moved_dataset_still_finds_its_robot(tmp_path, monkeypatch) -> None:
    """Robot paths given relative to the working directory are written relative to the dataset."""
    first = tmp_path / "first"
    (first / "robots").mkdir(parents=True)
    bundled = REPO / "robot_description" / "bundled"
    shutil.copy(bundled / "kidsize.urdf", first / "robots" / "mine.urdf")
    config = yaml.safe_load((bundled / "kidsize.yaml").read_text())
    config["urdf"] = "mine.urdf"
    (first / "robots" / "mine.yaml").write_text(yaml.safe_dump(config))
    monkeypatch.chdir(first)
    common = ["--frames", "20", "--config", "robots/mine.yaml"]
    assert main(["simulate", "--robot", "robots/mine.urdf", "--out", "data/a", *common]) == 0
    assert main(["simulate", "--robot", "kidsize", "--out", "b", *common]) == 0
    moved = tmp_path / "moved"
    first.rename(moved)
    monkeypatch.chdir(tmp_path)
    for name in ("data/a", "b"):
        written = yaml.safe_load((moved / name / "dataset.yaml").read_text())["robot"]
        assert not Path(written["config"]).is_absolute()
        dataset = load_dataset(moved / name)
        assert dataset.resolve(dataset.robot_config).resolve() == moved / "robots" / "mine.yaml"
        out = tmp_path / f"calib-{name.replace('/', '-')}"
        assert main(["calibrate", str(moved / name), "--out", str(out), "--no-report"]) == 0
    urdf = yaml.safe_load((moved / "data" / "a" / "dataset.yaml").read_text())["robot"]["urdf"]
    assert urdf == "../../robots/mine.urdf"


def test_readme_command_table_matches_the_parsers() -> None:
    """Every option the README's command table shows exists on that command, and every
    command has a row (the table was stale: apply --robot, --json, --paper, --loss)."""
    import re

    text = (REPO / "README.md").read_text()
    table = text[text.index("| command | what it does |") : text.index("Every command takes")]
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    seen = set()
    for cell in re.findall(r"^\| `ipmcal ([^`]*)`", table, flags=re.MULTILINE):
        name, *words = cell.split()
        assert name in COMMANDS, name
        seen.add(name)
        options = set(sub.choices[name]._option_string_actions)
        for option in re.findall(r"(--[a-z][a-z-]*)", " ".join(words)):
            assert option in options, f"README: ipmcal {name} has no {option}"
    assert seen == set(COMMANDS), set(COMMANDS) - seen


@pytest.mark.parametrize(
    ("interrupt", "code"), [(KeyboardInterrupt, 130), (cli_module.Terminated, 143)]
)
def test_an_interrupt_inside_an_extension_import_is_one_line(
    monkeypatch, capsys, interrupt, code
) -> None:
    """A signal while a C extension initialises (matplotlib's Agg renderer, imported at the
    report's first figure; seen once in CI) surfaces as ImportError('initialization
    failed') raised from the interrupt: the same one line and exit code, no traceback.
    A plain ImportError is not swallowed."""
    robot_command = importlib.import_module("calibrate.cli.commands.robot")

    def interrupted(args):  # noqa: ANN001, ANN202
        raise ImportError("initialization failed") from interrupt()

    monkeypatch.setattr(robot_command, "run", interrupted)
    assert cli_module.main(["robot"]) == code
    assert capsys.readouterr().err == "ipmcal: interrupted\n"

    def broken(args):  # noqa: ANN001, ANN202
        raise ImportError("no module named nothing")

    monkeypatch.setattr(robot_command, "run", broken)
    with pytest.raises(ImportError, match="nothing"):
        cli_module.main(["robot"])
