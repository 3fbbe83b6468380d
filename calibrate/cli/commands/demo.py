"""``ipmcal demo``: the whole job on the bundled robot with simulated data.

Simulate the bundled kid-size robot on the paper's carpet with a paper-like
truth (torso roll 7 deg, camera yaw 1.4 deg, small others), render the
images, detect the markers, run the EKF on the raw IMU, calibrate, export the
calibrated URDF and print the summary. ``--fast`` skips rendering (detections
are projected marker centres plus noise): about 11 s of CPU against 27 s
(README.md, "Try it", has the measured wall times).
"""

from __future__ import annotations

import argparse
import functools
import logging
import sys
import time
from pathlib import Path

from calibrate.cli.commands.calibrate_cmd import OUTPUTS
from calibrate.cli.options import add_json_argument, degrees, print_json

HELP = "simulate, render, detect, EKF, calibrate and export on the bundled robot"

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out", default="ipmcal-demo", help="output directory (default ./ipmcal-demo)"
    )
    parser.add_argument(
        "--fast",
        action="store_true",
        help="no rendering: projected detections (under half the time)",
    )
    parser.add_argument(
        "--frames", type=int, default=None, help="images to simulate (default 400, --fast 1600)"
    )
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument(
        "--field",
        action="store_true",
        help="on the kidsize field from its white lines instead of the carpet (render, detect "
        "the lines, calibrate offsets and placement; --fast: projected line points)",
    )
    add_json_argument(
        parser, "the files written and calibration.yaml's content (the steps go to stderr)"
    )


#: Frames the demo simulates by default, and with --fast.
DEMO_FRAMES, FAST_FRAMES = 400, 1600


def demo_settings(frames: int | None = None, fast: bool = False, seed: int = 7):  # noqa: ANN201
    """The demo's SimulationSettings (its sweep lasts ``n_frames * frame_interval`` seconds)."""
    from calibrate.simulation.simulate import SimulationSettings

    return SimulationSettings(
        n_frames=frames or (FAST_FRAMES if fast else DEMO_FRAMES),
        render=not fast,
        orientation="imu",
        seed=seed,
        false_positive_rate=0.02,
    )


def run(args: argparse.Namespace) -> int:
    from calibrate.output.report import write_report
    from calibrate.pipeline import calibrate_dataset, summary_table, write_results
    from calibrate.session.reader import load_dataset
    from calibrate.simulation.simulate import paper_truth, simulate, write_simulation
    from robot_description.model import RobotModel
    from robot_description.plumbing.files import output_folder

    if args.field:
        from calibrate.targets.field import cli as _field

        return _field.demo(args)
    # with --json, stdout is the JSON object only: the step lines go to stderr
    say = functools.partial(print, file=sys.stderr if args.json else sys.stdout)
    start = time.perf_counter()
    out = Path(args.out)
    robot = RobotModel.load("kidsize")
    truth = paper_truth(robot.offsets)
    settings = demo_settings(args.frames, args.fast, args.seed)
    frames = settings.n_frames
    if args.fast:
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
    run_ = calibrate_dataset(dataset, method="lm")
    result = run_.result
    log.info(
        "calibrated: %d of %d detections used; %s, %d iterations, %.2f s in the solver, %.1f s in all",
        run_.problem.n_detections, len(dataset.detections), result.method, result.iterations,
        result.seconds, time.perf_counter() - solve_start,
    )  # fmt: skip
    source = str(dataset_dir.resolve())
    calibration = out / "calibration"
    with output_folder(calibration, OUTPUTS) as folder:  # replaces an earlier demo's at the end
        written = write_results(run_, folder, dataset_path=source, shown_dir=calibration)
        written["report"] = write_report(run_, folder, truth=truth, source=source).markdown
    paths = {key: calibration / path.relative_to(folder) for key, path in written.items()}
    seconds = time.perf_counter() - start
    log.info("wrote %s (%.1f s in all)", ", ".join(str(p) for p in paths.values()), seconds)
    if args.json:
        print_json(
            {
                "dataset": str(dataset_dir),
                **{key: str(path) for key, path in paths.items()},
                "truth_deg": degrees(truth),
                "seconds": round(seconds, 2),
                "result": run_.to_mapping(source),
            }
        )
        return 0
    say("[3/3] results\n")
    say(summary_table(run_, truth))
    say(
        f"\nwrote {paths['calibration']}, {paths['urdf']} and {paths['report']} "
        f"({seconds:.1f} s in all)"
    )
    return 0
