"""``ipmcal demo``: the whole job on the bundled robot with simulated data.

Simulate the bundled kid-size robot on the paper's carpet with a paper-like
truth (torso roll 7 deg, camera yaw 1.4 deg, small others), render the
images, detect the markers, run the EKF on the raw IMU, calibrate, export the
calibrated URDF and print the summary. ``--fast`` skips rendering (detections
are projected marker centres plus noise) and takes a few seconds.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from calibrate.commands.calibrate_cmd import OUTPUTS
from calibrate.dataset import load_dataset
from calibrate.report import write_report
from calibrate.run import calibrate_dataset, summary_table, write_results
from calibrate.simulate import SimulationSettings, paper_truth, simulate, write_simulation
from robot_description.fileio import output_folder
from robot_description.model import RobotModel

HELP = "simulate, render, detect, EKF, calibrate and export on the bundled robot"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out", default="ipmcal-demo", help="output directory (default ./ipmcal-demo)"
    )
    parser.add_argument(
        "--fast", action="store_true", help="no rendering: projected detections (a few seconds)"
    )
    parser.add_argument(
        "--frames", type=int, default=None, help="images to simulate (default 400, --fast 1600)"
    )
    parser.add_argument("--seed", type=int, default=7)


def run(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    out = Path(args.out)
    robot = RobotModel.load("kidsize")
    truth = paper_truth(robot.offsets)
    frames = args.frames or (1600 if args.fast else 400)
    settings = SimulationSettings(
        n_frames=frames,
        render=not args.fast,
        orientation="imu",
        seed=args.seed,
        false_positive_rate=0.02,
    )
    if args.fast:
        print(
            f"[1/3] simulating {frames} frames of the kidsize robot on the carpet "
            "(projected marker centres + 0.5 px noise)"
        )
    else:
        print(
            f"[1/3] simulating {frames} frames of the kidsize robot on the carpet, "
            "rendering each image and detecting the ArUco markers in it"
        )
    simulation = simulate(robot, truth, settings)
    dataset_dir = write_simulation(simulation, out / "dataset")
    print(
        f"      {len(simulation.dataset.detections)} detections "
        f"({simulation.n_false} false ones injected) -> {dataset_dir}"
    )
    print("[2/3] EKF on the raw IMU, outlier removal, Levenberg-Marquardt")
    dataset = load_dataset(dataset_dir)
    run_ = calibrate_dataset(dataset, method="lm")
    source = str(dataset_dir.resolve())
    calibration = out / "calibration"
    with output_folder(calibration, OUTPUTS) as folder:  # replaces an earlier demo's at the end
        written = write_results(run_, folder, dataset_path=source, shown_dir=calibration)
        written["report"] = write_report(run_, folder, truth=truth, source=source).markdown
    paths = {key: calibration / path.relative_to(folder) for key, path in written.items()}
    print("[3/3] results\n")
    print(summary_table(run_, truth))
    print(
        f"\nwrote {paths['calibration']}, {paths['urdf']} and {paths['report']} "
        f"({time.perf_counter() - start:.1f} s in all)"
    )
    return 0
