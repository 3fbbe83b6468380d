"""Are the reported standard errors honest? The spread of (calibrated - true) / s.e.

For each seed, a simulated session (paper-like truth, fresh noise) is
calibrated with the default estimator. Its standard errors are computed two
ways: over the outlier rule's inliers only, and as calibrate reports them
(:func:`calibrate.uncertainty.reported_uncertainty`: a robust fit over every
detection with a ground point). Over the seeds, the standard deviation of
``(calibrated - true) / s.e.`` per offset is 1.0 when the standard errors are
honest; above 1 they are too small. Prints a markdown table.
``--without-rule``: also calibrate each session without the outlier rule
(the robust fit over every detection) and print both fits' scatter around
the truth [deg].

    python tools/se_honesty.py --robot kidsize --seeds 30 --frames 400
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from calibrate.outliers import OutlierRule  # noqa: E402
from calibrate.run import calibrate_dataset  # noqa: E402
from calibrate.selfcheck import run_loss, run_uncertainty  # noqa: E402
from calibrate.simulate import SimulationSettings, paper_truth, simulate  # noqa: E402
from calibrate.uncertainty import offset_uncertainty  # noqa: E402
from robot_description.model import RobotModel  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "urdf"
ROBOTS = {
    "kidsize": ("kidsize", None),
    "op3": (str(SHARED / "robotis_op3/robotis_op3.urdf"), str(REPO / "examples/robots/robotis_op3.yaml")),
    "wolfgang": (str(SHARED / "wolfgang_op/wolfgang.urdf"), str(REPO / "examples/robots/wolfgang.yaml")),
}  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", choices=sorted(ROBOTS), default="kidsize")
    parser.add_argument("--seeds", type=int, default=30)
    parser.add_argument("--frames", type=int, default=400)
    parser.add_argument("--false-frac", type=float, default=0.0)
    parser.add_argument("--false-kind", default="mix")
    parser.add_argument("--without-rule", action="store_true")
    args = parser.parse_args()
    urdf, config = ROBOTS[args.robot]
    robot = RobotModel.load(urdf, config)
    truth = paper_truth(robot.offsets)
    true_x = np.array([truth[k] for k in robot.offsets])
    z_inliers, z_reported = [], []
    errors: dict[str, list[np.ndarray]] = {"with the rule (default)": [], "without the rule": []}
    for s in range(args.seeds):
        settings = SimulationSettings(
            n_frames=args.frames,
            orientation="frames",
            seed=10_000 + s,
            false_positive_rate=args.false_frac,
            false_kind=args.false_kind,
        )
        sim = simulate(robot, truth, settings, robot_reference=urdf, robot_config_reference=config)
        run = calibrate_dataset(sim.dataset, robot=urdf, config=config)
        x = run.result.x
        loss, scale = run_loss(run)
        inliers = offset_uncertainty(run.problem, x, loss=loss, scale=scale).standard_errors
        z_inliers.append((x - true_x) / inliers)
        z_reported.append((x - true_x) / run_uncertainty(run).standard_errors)
        if args.without_rule:
            errors["with the rule (default)"].append(np.degrees(x - true_x))
            plain = calibrate_dataset(
                sim.dataset, robot=urdf, config=config, rule=OutlierRule(passes=0)
            )
            errors["without the rule"].append(np.degrees(plain.result.x - true_x))
    print(
        f"`python tools/se_honesty.py --robot {args.robot} --seeds {args.seeds} "
        f"--frames {args.frames} --false-frac {args.false_frac:g} --false-kind {args.false_kind}`\n"
    )
    print("| s.e. over | " + " | ".join(robot.offsets) + " |")
    print("| --- |" + " ---: |" * len(robot.offsets))
    for name, z in (("inliers only", z_inliers), ("every detection (reported)", z_reported)):
        print(f"| {name} | " + " | ".join(f"{v:.2f}" for v in np.std(z, axis=0)) + " |")
    if args.without_rule:
        print("\n| fit: std of calibrated - true [deg] | " + " | ".join(robot.offsets) + " |")
        print("| --- |" + " ---: |" * len(robot.offsets))
        for name, e in errors.items():
            print(f"| {name} | " + " | ".join(f"{v:.4f}" for v in np.std(e, axis=0)) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
