"""Does ``ipmcal compare`` flag a knock, and only a knock? Measured over seeds.

For each seed s: two sessions of the same robot with the same true offsets
and fresh noise (sweep jitter, sway, encoder, IMU and pixel noise), each
calibrated with the default estimator; ``compare`` must flag nothing. Then
the second session again with one offset knocked by ``--knock`` degrees (the
offset cycles over the offset set with s); ``compare`` must flag that offset
and only that one. Prints one markdown table row per robot and the largest
|change| in combined s.e. seen between unchanged sessions; then, over the
2 x seeds unchanged sessions, the spread of (calibrated - true) / reported
s.e. per offset (1.0: the standard errors are honest).

    python tools/compare_seeds.py --seeds 20 --frames 400
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from se_honesty import ROBOTS, normal_scale  # noqa: E402

from calibrate.output.compare import joint_change, offset_changes  # noqa: E402
from calibrate.pipeline import (
    CalibrationSettings,
    calibrate_dataset,  # noqa: E402
)
from calibrate.results import calibration_from_mapping  # noqa: E402
from calibrate.simulation.settings import SimulationSettings  # noqa: E402
from calibrate.simulation.truth import paper_truth  # noqa: E402
from calibrate.solve.outliers import OutlierRule  # noqa: E402
from calibrate.targets.carpet.simulator import simulate  # noqa: E402
from robot_description.model import RobotModel  # noqa: E402

DOF: dict[str, np.ndarray] = {}  # seed label -> (K,) degrees of freedom of its s.e.


def calibrated(robot: RobotModel, urdf: str, config: str | None, truth: dict, settings, rule=None):  # noqa: ANN001, ANN201
    """A simulated session calibrated as ``ipmcal calibrate`` does -> compare.Calibration."""
    sim = simulate(robot, truth, settings, robot_reference=urdf, robot_config_reference=config)
    run = calibrate_dataset(sim.dataset, CalibrationSettings(robot=urdf, config=config, rule=rule))
    label = f"seed {settings.seed}"
    DOF[label] = run.selfcheck.uncertainty.degrees_of_freedom
    return calibration_from_mapping(run.to_mapping(), label)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--frames", type=int, default=400)
    parser.add_argument("--knock", type=float, default=0.3, help="[deg]")
    parser.add_argument("--orientation", choices=("frames", "imu"), default="frames")
    parser.add_argument("--robots", default="kidsize", help="comma-separated: kidsize,op3,wolfgang")
    parser.add_argument(
        "--outlier-passes",
        type=int,
        default=None,
        help="passes of the 2-sigma outlier rule (default: until stable, as calibrate; 0: none)",
    )
    args = parser.parse_args()
    rule = None if args.outlier_passes is None else OutlierRule(passes=args.outlier_passes)
    print(
        f"`python tools/compare_seeds.py --seeds {args.seeds} --frames {args.frames} "
        f"--knock {args.knock:g} --orientation {args.orientation} --robots {args.robots}"
        + ("" if rule is None else f" --outlier-passes {args.outlier_passes}")
        + "`\n"
    )
    print(
        "| robot | seeds | unchanged pairs flagged | smallest joint p unchanged "
        "| unchanged pairs with an offset > 3 s.e. alone | largest \\|z\\| unchanged "
        "| knocks flagged | other offsets flagged with a knock | smallest knock z | time [s] |"
    )
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    spreads = {}
    for name in args.robots.split(","):
        urdf, config = ROBOTS[name]
        robot = RobotModel.load(urdf, config)
        truth = paper_truth(robot.offsets)
        start = time.perf_counter()
        false_flags, largest, knocks, collateral, smallest = 0, 0.0, 0, 0, math.inf
        p_smallest, alone = 1.0, 0
        z_true = []  # (calibrated - true) / s.e. of every unchanged session
        u_true = []  # the same on the normal scale (through each s.e.'s t distribution)
        for s in range(args.seeds):

            def settings(seed: int) -> SimulationSettings:
                return SimulationSettings(
                    n_frames=args.frames, orientation=args.orientation, seed=seed
                )

            a = calibrated(robot, urdf, config, truth, settings(10_000 + 2 * s), rule)
            b = calibrated(robot, urdf, config, truth, settings(10_000 + 2 * s + 1), rule)
            for c in (a, b):
                z = np.array(
                    [
                        (c.offsets_deg[k] - math.degrees(truth[k])) / c.standard_errors_deg[k]
                        for k in robot.offsets
                    ]
                )
                z_true.append(z)
                u_true.append(normal_scale(z, DOF.get(c.source)))
            changes = offset_changes(a, b)
            false_flags += any(c.flagged for c in changes)
            alone += any(c.exceeds for c in changes)
            p_smallest = min(p_smallest, joint_change(a, b).p_value)
            largest = max(largest, max(abs(c.change_se) for c in changes))
            knocked = robot.offsets[s % len(robot.offsets)]
            moved = dict(truth, **{knocked: truth[knocked] + math.radians(args.knock)})
            k = calibrated(robot, urdf, config, moved, settings(10_000 + 2 * s + 1), rule)
            changes = offset_changes(a, k)
            hit = next(c for c in changes if c.offset == knocked)
            knocks += hit.flagged
            smallest = min(smallest, abs(hit.change_se))
            collateral += sum(c.flagged for c in changes if c.offset != knocked)
            print(
                f"  seed {s}: unchanged max |z| {max(abs(c.change_se) for c in offset_changes(a, b)):.2f}; "
                f"knock {knocked}: z {hit.change_se:+.1f}",
                file=sys.stderr,
            )
        seconds = time.perf_counter() - start
        print(
            f"| {name} | {args.seeds} | {false_flags} | {p_smallest:.2g} | {alone} | {largest:.2f} "
            f"| {knocks} of {args.seeds} "
            f"| {collateral} | {smallest:.1f} | {seconds:.0f} |"
        )
        spreads[name] = (
            robot.offsets,
            np.std(np.array(z_true), axis=0),
            np.std(np.array(u_true), axis=0),
            len(z_true),
        )
    print(
        "\n| robot: std of (calibrated - true) / s.e. | sessions | per offset: std z | "
        "std u (normal scale, tools/se_honesty.py) |"
    )
    print("| --- | ---: | --- | --- |")
    for name, (offsets, spread, spread_u, n) in spreads.items():
        cells = ", ".join(f"{k} {v:.2f}" for k, v in zip(offsets, spread, strict=True))
        cells_u = ", ".join(f"{v:.2f}" for v in spread_u)
        print(f"| {name} | {n} | {cells} | {cells_u} |")
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    sys.exit(main())
