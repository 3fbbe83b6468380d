"""The field target: the white lines of a RoboCup soccer field, no carpet (docs/field.md).

The ``ipmcal`` commands take the field's steps from :data:`FIELD`: simulate a
session on the field (projected line points, or rendered images), detect the
white line points in a dataset's images, calibrate with the field's staged
solve (:mod:`calibrate.targets.field.run`), write calibration.yaml, the
calibrated URDF and the report, and the demo. ``ipmcal report`` does not
rebuild a field calibration: ``ipmcal calibrate`` writes its report.
"""

from __future__ import annotations

import argparse
import functools
import logging
import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from calibrate.exceptions import CalibrationError
from calibrate.targets.base import Calibrated, Outcome, SimulationRequest
from calibrate.targets.field.defaults import FIELD_FRAMES, FIELD_LEAN_DEG

log = logging.getLogger(__name__)



def placement_error(text: str | None) -> tuple[float, float, float] | None:
    """``DX,DY,DYAW`` [m, m, deg] -> (dx, dy, dyaw [rad]); None stays None."""
    if text is None:
        return None
    parts = text.split(",")
    try:
        dx, dy, dyaw = (float(v) for v in parts)
    except ValueError:
        raise CalibrationError(
            f"--placement-error: expected DX,DY,DYAW (m, m, deg), got {text!r}"
        ) from None
    if not all(math.isfinite(v) for v in (dx, dy, dyaw)):
        raise CalibrationError(f"--placement-error: values must be finite, got {text!r}")
    return dx, dy, math.radians(dyaw)


def truth_of(
    root: Path | None,
) -> tuple[dict[str, float] | None, tuple[float, float, float] | None]:
    """A simulated field dataset's truth.yaml: offsets [rad] and the placement error."""
    from calibrate.simulation.truth import TRUTH_FILE, truth_path
    from robot_description.exceptions import OffsetError
    from robot_description.offsets import read_offsets
    from robot_description.plumbing.errors import IpmcalError
    from robot_description.plumbing.safe_yaml import read_yaml

    path = truth_path(root)
    if path is None:
        return None, None
    try:
        offsets = read_offsets(path)
        error = read_yaml(path, OffsetError).get("placement_error")
        place = None
        if isinstance(error, dict):
            place = (
                float(error["place_x"]),
                float(error["place_y"]),
                math.radians(float(error["place_yaw_deg"])),
            )
        return offsets, place
    except (IpmcalError, KeyError, TypeError, ValueError) as problem:
        log.warning("ignoring %s: %s", Path(root) / TRUTH_FILE, problem)
        return None, None


def in_degrees(offsets: dict[str, float]) -> dict[str, float]:
    """Offsets [rad] -> {name: degrees} for JSON."""
    return {name: math.degrees(float(value)) for name, value in offsets.items()}


class FieldTarget:
    """The soccer field's white lines (:class:`~calibrate.targets.base.Target`)."""

    name = "field"
    summary = "a soccer field's lines"
    default_frames = FIELD_FRAMES
    default_lean_deg = FIELD_LEAN_DEG

    @property
    def simulation_files(self) -> tuple[str, ...]:
        from calibrate.targets.field.simulate import FIELD_SIMULATION_FILES

        return FIELD_SIMULATION_FILES
    #: as a point target's (a rerun removes a carpet calibration's camera files too)
    calibration_outputs = (
        "calibration.yaml", "calibrated.urdf", "camera.yaml", "camera_*.yaml", "report.md",
        "figures",
    )  # fmt: skip
    calibrate_options = "field"

    # -- its part of a dataset -----------------------------------------------------------
    def read_layout(self, root: Path, mapping: Mapping[str, Any]) -> Any:
        """No points at known positions: the field's lines and its line points are read by
        :func:`calibrate.targets.field.session.load_field_session`."""
        from calibrate.session.dataset import DATASET_FILE
        from calibrate.session.target import DatasetTarget

        return DatasetTarget(self.name, None, f"{DATASET_FILE}: (no carpet, target: field)", False)

    def layout_keys(self, dataset: Any) -> dict[str, Any]:
        return {}

    def write_layout(self, dataset: Any, folder: Path) -> None:
        """Nothing: a field session's field.yaml and line points are written by
        :func:`calibrate.targets.field.simulate.write_field_simulation`."""

    # -- the command line --------------------------------------------------------------
    def add_simulate_arguments(self, group: argparse._ArgumentGroup) -> None:
        group.add_argument(
            "--field",
            default="kidsize",
            metavar="kidsize|adultsize|spl|FILE",
            help="--target field: the field (a bundled one or a field.yaml; default kidsize)",
        )
        group.add_argument(
            "--placement",
            default="penalty_mark",
            metavar="penalty_mark|centre",
            help="--target field: where the feet centre stands, facing the +x goal",
        )
        group.add_argument(
            "--placement-error",
            default=None,
            metavar="DX,DY,DYAW",
            help="--target field: the true placement's error [m, m, deg] (default: random "
            "within +-4 cm, +-4 cm, +-3 deg)",
        )

    def add_calibrate_arguments(self, group: argparse._ArgumentGroup) -> None:
        from robot_description.offsets import parse_offset_list

        group.add_argument(
            "--estimate-placement",
            choices=("auto", "xyz", "xy", "none"),
            default="auto",
            help="placement errors to estimate: auto (x, y, and yaw where the data tell it "
            "apart from the robot's yaw offset), xyz, xy or none",
        )
        group.add_argument(
            "--fix-offsets",
            default=None,
            metavar="FILE",
            help="hold offsets at the values of an offsets file / calibration.yaml (e.g. "
            "neck_yaw from a carpet calibration) instead of estimating them",
        )
        group.add_argument(
            "--fix-only",
            type=parse_offset_list,
            default=None,
            metavar="NAMES",
            help="with --fix-offsets: hold only these (comma-separated) of the file's offsets",
        )

    # -- the steps ---------------------------------------------------------------------
    def simulate(self, request: SimulationRequest) -> Outcome:
        from calibrate.targets.field.model import load_field
        from calibrate.targets.field.simulate import (
            FieldSimulationOptions,
            simulate_field,
            write_field_simulation,
        )

        settings, options = request.settings, request.options
        if settings.false_positive_rate > 0:
            raise CalibrationError(
                "--false-frac: false marker detections are a carpet session's; a rendered field "
                "session has its own distractors (--target field --render)"
            )
        if settings.rolling_shutter is not None:
            raise CalibrationError(
                "--rolling-shutter: simulated for point targets (--target carpet); the field's "
                "line points are seen with every row at once"
            )
        start = time.perf_counter()
        field = load_field(options.field)
        setup = FieldSimulationOptions(
            placement=options.placement,
            placement_error=placement_error(options.placement_error),
            robot_reference=request.robot_reference,
            robot_config_reference=request.config_reference,
            trajectory=request.trajectory,
            cameras=request.cameras,
        )
        simulation = simulate_field(request.robot, request.truth, field, settings, setup)
        write_field_simulation(simulation, request.out)
        log.info("wrote %s (%.1f s)", request.out, time.perf_counter() - start)
        dx, dy, dyaw = simulation.placement_error
        mapping = {
            "dataset": str(request.out),
            "target": "field",
            "field": field.name,
            "frames": settings.n_frames,
            "rendered": bool(settings.render),
            "line_points": len(simulation.points),
            "placement": options.placement,
            "lean_deg": None if settings.lean_sweep_deg is None else list(settings.lean_sweep_deg),
            "placement_error": {"place_x": dx, "place_y": dy, "place_yaw_deg": math.degrees(dyaw)},
            "truth_deg": in_degrees(simulation.truth),
        }
        line = (
            f"wrote {request.out}: field {field.name}, {settings.n_frames} frames, "
            f"{len(simulation.points)} line points; "
            + (
                "standing still (no lean: the yaw offset and place_yaw cannot be told apart); "
                if settings.lean_sweep_deg is None
                else f"bowing 0..{settings.lean_sweep_deg[0]:g} deg and leaning "
                f"+-{settings.lean_sweep_deg[1]:g} deg; "
            )
            + f"robot at {options.placement} off by "
            f"{100 * dx:+.1f} cm, {100 * dy:+.1f} cm, {math.degrees(dyaw):+.2f} deg; truth: "
            + ", ".join(f"{k} {math.degrees(v):+.3f} deg" for k, v in simulation.truth.items())
        )
        return Outcome((line,), mapping)

    def detect(self, dataset_dir: Path, options: argparse.Namespace) -> Outcome:
        from calibrate.targets.field.detect import detect_field_dataset
        from calibrate.targets.field.session import LINE_POINTS_FILE

        _, report = detect_field_dataset(dataset_dir)
        out = Path(dataset_dir) / LINE_POINTS_FILE
        return Outcome(
            (report.summary(), f"wrote {out}"),
            {"line_points_file": str(out), **report.to_mapping()},
        )

    def load(self, dataset_dir: Path):  # noqa: ANN201
        from calibrate.targets.field.session import load_field_session

        return load_field_session(dataset_dir)

    def calibrate(self, session: Any, options: argparse.Namespace) -> Calibrated:
        from calibrate.targets.field.run import calibrate_field
        from calibrate.targets.field.solve import FieldSettings
        from robot_description.offsets import read_offsets

        if options.method not in (None, "lm"):
            raise CalibrationError(
                f"{options.dataset}: a field dataset (target: field) is calibrated by the "
                f"field's staged LM; --method {options.method} applies to carpet datasets only"
            )
        fixed = read_offsets(options.fix_offsets) if options.fix_offsets else None
        if fixed is not None:  # only the offsets the robot has (a calibration.yaml has them all)
            fixed = {k: v for k, v in fixed.items() if not options.fix_only or k in options.fix_only}
        if options.held:  # camera-only mode, as for the carpet
            fixed = {**(fixed or {}), **options.held}
        run = calibrate_field(
            session,
            FieldSettings(
                offsets=options.offsets,
                robot=options.robot,
                config=options.config,
                placement=options.estimate_placement,
                fixed=fixed,
                loss=options.loss,
                plausibility_limit_deg=options.plausibility_deg,
                time_offset=0.0 if options.time_offset is None else options.time_offset,
            ),
        )
        dataset_path = str(Path(options.dataset).resolve())
        return Calibrated(
            run,
            dataset_path,
            report=functools.partial(_write_report, run, source=dataset_path),
            summary=functools.partial(_summary, run),
        )

    def report(
        self, calibration_dir: Path, mapping: dict[str, Any], options: argparse.Namespace
    ) -> Outcome:
        from calibrate.results import CALIBRATION_FILE

        raise CalibrationError(
            f"{Path(calibration_dir) / CALIBRATION_FILE}: a field calibration (target: field): "
            "its report.md and figures/ are written by ipmcal calibrate; ipmcal report "
            "rebuilds carpet calibrations only"
        )

    def demo(self, options: argparse.Namespace, say: Callable[[str], None]) -> Outcome:
        import numpy as np

        from calibrate.simulation.settings import SimulationSettings
        from calibrate.simulation.truth import paper_truth
        from calibrate.targets.field.detect import detect_field_dataset
        from calibrate.targets.field.model import load_field
        from calibrate.targets.field.render import render_session
        from calibrate.targets.field.report import write_field_report
        from calibrate.targets.field.run import calibrate_field, summary_table, write_field_results
        from calibrate.targets.field.session import LinePoints, load_field_session
        from calibrate.targets.field.simulate import simulate_field, write_field_simulation
        from robot_description.model import RobotModel
        from robot_description.plumbing.files import output_folder

        start = time.perf_counter()
        out = Path(options.out)
        robot = RobotModel.load("kidsize")
        truth = paper_truth(robot.offsets)
        field = load_field("kidsize")
        frames = options.frames or (1200 if options.fast else FIELD_FRAMES)
        # the lean protocol: the torso bows and leans while the neck sweeps (docs/field.md)
        settings = SimulationSettings(
            n_frames=frames, render=False, seed=options.seed, lean_sweep_deg=FIELD_LEAN_DEG
        )
        say(
            f"[1/4] simulating {frames} frames of the kidsize robot on the penalty mark of the "
            f"kidsize field, bowing 0..{FIELD_LEAN_DEG[0]:g} deg and leaning "
            f"+-{FIELD_LEAN_DEG[1]:g} deg while the neck sweeps"
            f"{'' if options.fast else ', rendering each image'}"
        )
        simulation = simulate_field(robot, truth, field, settings)
        if not options.fast:  # render here, detect below from the written images (the real path)
            rng = np.random.default_rng(options.seed)
            images = render_session(field, simulation.dataset.camera, simulation.true_poses, rng)
            simulation = type(simulation)(
                **{**simulation.__dict__, "images": images, "points": LinePoints.empty()}
            )
        dataset_dir = write_field_simulation(simulation, out / "dataset")
        if options.fast:
            say(f"      {len(simulation.points)} projected line points -> {dataset_dir}")
            say("[2/4] no images (--fast): the projected points are the line points")
        else:
            say("[2/4] detecting the white lines in the images")
            _, report = detect_field_dataset(dataset_dir)
            say(f"      {report.points} line points in {report.frames_with_points} frames")
        say("[3/4] staged Levenberg-Marquardt on the distance to the nearest field line")
        session = load_field_session(dataset_dir)
        run = calibrate_field(session)
        source = str(Path(dataset_dir).resolve())
        calibration = out / "calibration"
        with output_folder(calibration, self.calibration_outputs) as folder:
            written = write_field_results(run, folder, dataset_path=source, shown_dir=calibration)
            written["report"] = write_field_report(
                run, folder, truth=truth, placement_truth=simulation.placement_error, source=source
            )
        paths = {key: calibration / path.relative_to(folder) for key, path in written.items()}
        seconds = time.perf_counter() - start
        mapping = {
            "dataset": str(dataset_dir),
            **{key: str(path) for key, path in paths.items()},
            "truth_deg": in_degrees(truth),
            "seconds": round(seconds, 2),
            "result": run.to_mapping(source),
        }
        lines = (
            "[4/4] results\n",
            summary_table(run, truth, simulation.placement_error),
            f"\nwrote {', '.join(str(p) for p in paths.values())} ({seconds:.1f} s in all)",
        )
        return Outcome(lines, mapping)



def _write_report(run: Any, folder: Path, *, source: str) -> Path:
    """report.md and figures/ of a field run (with a simulation's truths beside)."""
    from calibrate.targets.field.report import write_field_report

    truth, place_truth = truth_of(run.session.dataset.root)
    return write_field_report(
        run, folder, truth=truth, placement_truth=place_truth, source=source
    )


def _summary(run: Any) -> str:
    from calibrate.targets.field.run import summary_table

    truth, place_truth = truth_of(run.session.dataset.root)
    return summary_table(run, truth, place_truth)


FIELD = FieldTarget()
