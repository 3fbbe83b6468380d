"""The carpet target: 120 ArUco markers at known positions (the paper's).

The ``ipmcal`` commands take the carpet's steps from :data:`CARPET`: simulate a
session (projected marker centres, or rendered images and ArUco detection),
detect the markers in a dataset's images, calibrate with the point pipeline
(:mod:`calibrate.pipeline`), write calibration.yaml, the calibrated URDF and
the report, rebuild the report of a saved calibration, and the demo.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from calibrate.exceptions import DatasetError
from calibrate.targets.base import Outcome, SimulationRequest
from calibrate.targets.points import PointTarget, in_degrees

log = logging.getLogger(__name__)

#: Frames the demo simulates by default, and with --fast.
DEMO_FRAMES, FAST_FRAMES = 400, 1600


def demo_settings(frames: int | None = None, fast: bool = False, seed: int = 7):  # noqa: ANN201
    """The demo's SimulationSettings (its sweep lasts ``n_frames * frame_interval`` seconds)."""
    from calibrate.simulation.settings import SimulationSettings

    return SimulationSettings(
        n_frames=frames or (FAST_FRAMES if fast else DEMO_FRAMES),
        render=not fast,
        orientation="imu",
        seed=seed,
        false_positive_rate=0.02,
    )


class CarpetTarget(PointTarget):
    """The carpet of ArUco markers (:class:`~calibrate.targets.base.Target`)."""

    name = "carpet"
    summary = "the marker carpet"
    default_frames = 600
    default_lean_deg = None

    @property
    def simulation_files(self) -> tuple[str, ...]:
        from calibrate.simulation.writer import SIMULATION_FILES

        return SIMULATION_FILES

    # -- its part of a dataset -----------------------------------------------------------
    def read_layout(self, root: Path, mapping: Mapping[str, Any]) -> Any:
        from calibrate.session.dataset import DATASET_FILE
        from calibrate.session.target import DatasetTarget
        from calibrate.targets.carpet.layout import read_carpet_reference

        if "carpet" not in mapping:
            raise DatasetError(
                f"{DATASET_FILE}: missing key 'carpet' (carpet.yaml or inline layout)"
            )
        carpet, name = read_carpet_reference(root, mapping["carpet"])
        return DatasetTarget(self.name, carpet, name, True)

    def layout_keys(self, dataset: Any) -> dict[str, Any]:
        from calibrate.session.dataset import CARPET_FILE

        return {"carpet": CARPET_FILE}

    def write_layout(self, dataset: Any, folder: Path) -> None:
        from calibrate.session.dataset import CARPET_FILE, DETECTIONS_FILE
        from calibrate.session.writer import write_detections
        from calibrate.targets.carpet.layout import carpet_yaml
        from robot_description.plumbing.files import atomic_write_text

        atomic_write_text(folder / CARPET_FILE, carpet_yaml(dataset.carpet))
        write_detections(dataset.detections, folder / DETECTIONS_FILE)

    # -- the command line --------------------------------------------------------------
    def add_simulate_arguments(self, group: argparse._ArgumentGroup) -> None:
        """The carpet has no simulate options of its own (--false-frac is the session's)."""

    # -- the steps ---------------------------------------------------------------------
    def simulate(self, request: SimulationRequest) -> Outcome:
        from calibrate.simulation.writer import write_simulation
        from calibrate.targets.carpet.simulator import simulate
        from robot_description.offsets import shown_offset

        start = time.perf_counter()
        settings = request.settings
        simulation = simulate(
            request.robot,
            request.truth,
            settings,
            robot_reference=request.robot_reference,
            robot_config_reference=request.config_reference,
            trajectory=request.trajectory,
            cameras=request.cameras,
        )
        dataset = simulation.dataset
        log.info(
            "simulated %d frames: %d detections (%d false) (%.1f s)",
            settings.n_frames, len(dataset.detections), simulation.n_false,
            time.perf_counter() - start,
        )  # fmt: skip
        written = write_simulation(simulation, request.out)
        log.info("wrote %s (%.1f s in all)", written, time.perf_counter() - start)
        mapping = {
            "dataset": str(request.out),
            "truth_file": str(Path(request.out) / "truth.yaml"),
            "robot": str(request.robot.config.urdf),
            "frames": len(dataset.frames),
            "rendered": bool(settings.render),
            "orientation": settings.orientation,
            "detections": len(dataset.detections),
            "false_detections": simulation.n_false,
            "false_kind": settings.false_kind,
            "seed": settings.seed,
            "latency_s": settings.latency,
            "joint_stream": dataset.joint_stream is not None,
            "truth_deg": in_degrees(simulation.truth),
            "cameras": list(dataset.camera_names),
        }
        line = (
            f"wrote {request.out}: {len(dataset.frames)} frames"
            + (
                f" ({settings.n_frames} robot states x {len(dataset.camera_names)} cameras"
                f": {', '.join(dataset.camera_names)})"
                if dataset.cameras
                else ""
            )
            + f", {len(dataset.detections)} detections "
            f"({simulation.n_false} false, {settings.false_kind}); truth: "
            + ", ".join(f"{k} {shown_offset(k, v, 3)}" for k, v in simulation.truth.items())
        )
        return Outcome((line,), mapping)

    def detect(self, dataset_dir: Path, options: argparse.Namespace) -> Outcome:
        from calibrate.targets.carpet.detect import detect_dataset

        # a progress line on a terminal only; -v logs the counts and timings instead
        progress = sys.stderr.isatty()
        _, report = detect_dataset(dataset_dir, workers=options.workers, progress=progress)
        out = Path(dataset_dir) / "detections.csv"
        return Outcome(
            (report.summary(), f"wrote {out}"),
            {"detections_file": str(out), **report.to_mapping()},
        )

    def demo(self, options: argparse.Namespace, say: Callable[[str], None]) -> Outcome:
        from calibrate.output.report import write_report
        from calibrate.output.summary import summary_table
        from calibrate.pipeline import CalibrationSettings, calibrate_dataset
        from calibrate.results import write_results
        from calibrate.session.reader import load_dataset
        from calibrate.simulation.truth import paper_truth
        from calibrate.simulation.writer import write_simulation
        from calibrate.targets.carpet.simulator import simulate
        from robot_description.model import RobotModel
        from robot_description.plumbing.files import output_folder

        start = time.perf_counter()
        out = Path(options.out)
        robot = RobotModel.load("kidsize")
        truth = paper_truth(robot.offsets)
        settings = demo_settings(options.frames, options.fast, options.seed)
        frames = settings.n_frames
        if options.fast:
            say(
                f"[1/3] simulating {frames} frames of the kidsize robot on the carpet "
                "(projected marker centres + 0.5 px noise)"
            )
        else:
            say(
                f"[1/3] simulating {frames} frames of the kidsize robot on the carpet, "
                "rendering each image and detecting the ArUco markers in it"
            )
        simulation = simulate(robot, truth, settings)
        log.info(
            "simulated %d frames: %d detections (%.1f s)",
            frames, len(simulation.dataset.detections), time.perf_counter() - start,
        )  # fmt: skip
        dataset_dir = write_simulation(simulation, out / "dataset")
        say(
            f"      {len(simulation.dataset.detections)} detections "
            f"({simulation.n_false} false ones injected) -> {dataset_dir}"
        )
        say("[2/3] EKF on the raw IMU, outlier removal, Levenberg-Marquardt")
        dataset = load_dataset(dataset_dir)
        solve_start = time.perf_counter()
        run = calibrate_dataset(dataset, CalibrationSettings(method="lm"))
        result = run.result
        log.info(
            "calibrated: %d of %d detections used; %s, %d iterations, %.2f s in the solver, "
            "%.1f s in all",
            run.problem.n_detections, len(dataset.detections), result.method, result.iterations,
            result.seconds, time.perf_counter() - solve_start,
        )  # fmt: skip
        source = str(dataset_dir.resolve())
        calibration = out / "calibration"
        # replaces an earlier demo's at the end
        with output_folder(calibration, self.calibration_outputs) as folder:
            written = write_results(run, folder, dataset_path=source, shown_dir=calibration)
            written["report"] = write_report(run, folder, truth=truth, source=source).markdown
        paths = {key: calibration / path.relative_to(folder) for key, path in written.items()}
        seconds = time.perf_counter() - start
        log.info("wrote %s (%.1f s in all)", ", ".join(str(p) for p in paths.values()), seconds)
        mapping = {
            "dataset": str(dataset_dir),
            **{key: str(path) for key, path in paths.items()},
            "truth_deg": in_degrees(truth),
            "seconds": round(seconds, 2),
            "result": run.to_mapping(source),
        }
        lines = (
            "[3/3] results\n",
            summary_table(run, truth),
            f"\nwrote {paths['calibration']}, {paths['urdf']} and {paths['report']} "
            f"({seconds:.1f} s in all)",
        )
        return Outcome(lines, mapping)


CARPET = CarpetTarget()
