"""Field calibration of any humanoid: Unitree G1 (no neck, ``offsets: auto``) and
several cameras (the two-camera kidsize variant, Romeo's stereo pair).

For each robot and seed: a simulated field session on the kidsize penalty mark
with the paper's truth and a random placement error (+-4 cm, +-4 cm, +-3 deg),
the field's default protocol (its FIELD_FRAMES frames, the torso bowing 0..45 deg and
leaning +-10 deg while the neck or waist sweeps; ``--no-lean``: standing),
projected (``--render`` off) or rendered with line detection, and the default
field calibration (``calibrate_field``, as ``ipmcal calibrate``). Printed as a
markdown table: the offset set chosen, the worst offset error (and the worst
but the yaw that takes the placement's yaw error on a robot with a neck), the
placement errors, the largest standard error, seconds.

``--hold neck_yaw``: that offset held at the truth (the recalibration case: neck_yaw
from a carpet calibration), so that place_yaw is estimated.

``--all-true``: a G1's five candidate offsets all true (camera_pitch 0.9 deg
too; the other robots have all theirs anyway), the default calibration, which
leaves camera_pitch out on the field: torso_pitch then carries it. The effect
on the robot's ground mapping (every robot): the held-out RMS, a separate projected carpet session (600 frames) of the same robot
and truth, its RMS ground error at the found offsets over that at the truth.

Usage: python tools/field_robots.py [--robots g1 kidsize2 romeo] [--frames N]
                                    [--seeds 1 2] [--render] [--all-true] [--hold NAME]
                                    [--no-lean | --lean BOW SIDE]
Paste the markdown into docs/field.md ("Any humanoid").
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from benchlib import ROBOT_FILES  # noqa: E402

from calibrate.session.binding import bind  # noqa: E402
from calibrate.simulation.settings import SimulationSettings, default_camera  # noqa: E402
from calibrate.simulation.truth import paper_truth  # noqa: E402
from calibrate.solve.outliers import OutlierRule  # noqa: E402
from calibrate.solve.points import CalibrationProblem  # noqa: E402
from calibrate.targets.carpet.simulator import simulate  # noqa: E402
from calibrate.targets.field.defaults import FIELD_FRAMES, FIELD_LEAN_DEG  # noqa: E402
from calibrate.targets.field.model import load_field  # noqa: E402
from calibrate.targets.field.run import calibrate_field  # noqa: E402
from calibrate.targets.field.session import FieldSession  # noqa: E402
from calibrate.targets.field.simulate import FieldSimulationOptions, simulate_field  # noqa: E402
from calibrate.targets.field.solve import FieldSettings  # noqa: E402
from robot_description.model import RobotModel  # noqa: E402

ROBOTS = {"g1": ROBOT_FILES["g1"], "kidsize2": ROBOT_FILES["two cameras"], "romeo": ROBOT_FILES["romeo"]}


def held_out_ratio(
    robot: RobotModel, urdf: str, config: str, truth, found, seed: int, cameras=None
) -> float:
    """RMS ground error of a projected carpet session at ``found`` over that at ``truth``."""
    sim = simulate(
        robot, truth, SimulationSettings(n_frames=600, seed=1000 + seed),
        FieldSimulationOptions(
            robot_reference=str(urdf), robot_config_reference=str(config), cameras=cameras
        ),
    )  # fmt: skip
    problem = CalibrationProblem(bind(sim.dataset, robot), rule=OutlierRule(passes=0))
    x_true = np.array([truth.get(n, 0.0) for n in problem.offsets])
    x = np.array([found.get(n, 0.0) for n in problem.offsets])
    return problem.statistics(x)["rms_m"] / problem.statistics(x_true)["rms_m"]


def one(
    name: str,
    frames: int,
    seed: int,
    render: bool,
    all_true: bool,
    hold: tuple[str, ...] = (),
    lean: tuple[float, float] | None = FIELD_LEAN_DEG,
) -> str:
    urdf, config = ROBOTS[name]
    robot = RobotModel.load(urdf, config)
    if all_true:  # every candidate offset true on the robot; the data decides the set
        robot = RobotModel(dataclasses.replace(robot.config, offsets_auto=False), robot.offsets)
    field = load_field("kidsize")
    cameras = (
        {c: default_camera() for c in robot.camera_names} if robot.config.multi_camera else None
    )
    start = time.perf_counter()
    simulation = simulate_field(
        robot, paper_truth(robot.offsets), field,
        SimulationSettings(n_frames=frames, seed=seed, render=render, lean_sweep_deg=lean),
        FieldSimulationOptions(
            robot_reference=str(urdf), robot_config_reference=str(config), cameras=cameras
        ),
    )  # fmt: skip
    simulated = time.perf_counter() - start
    session = FieldSession(simulation.dataset, field, simulation.points)
    held = {n: simulation.truth[n] for n in hold if n in simulation.truth}
    run = calibrate_field(session, FieldSettings(robot=urdf, config=config, fixed=held))
    seconds = time.perf_counter() - start
    truth = simulation.truth
    errors = {
        n: math.degrees(v - truth.get(n, 0.0)) for n, v in run.offsets.items() if n not in held
    }
    worst = max(errors, key=lambda n: abs(errors[n]))
    yaw = "neck_yaw" if "neck_yaw" in errors else None
    rest = {n: e for n, e in errors.items() if n != yaw}
    worst_rest = max(rest, key=lambda n: abs(rest[n]))
    se = run.standard_errors
    largest_se = max((n for n in run.offsets if n in se), key=lambda n: se[n])
    dx, dy, dyaw = simulation.placement_error
    place = run.values
    yaw_text = (
        f"{math.degrees(place['place_yaw'] - dyaw):+.3f}"
        if "place_yaw" in place
        else f"not estimated (true {math.degrees(dyaw):+.2f})"
    )
    ratio = ""
    if all_true:
        found = held_out_ratio(robot, urdf, config, truth, run.offsets, seed, cameras)
        ratio = f" | {found:.3f}"
    left_out = [n for n in robot.offsets if n not in run.offsets]
    return (
        f"| {name} | {'rendered' if render else 'projected'}"
        f"{'' if lean is None else ', lean'} | {seed} | "
        f"{', '.join(left_out) or '-'} | {abs(errors[worst]):.3f} ({worst}) | "
        f"{abs(rest[worst_rest]):.3f} ({worst_rest}) | "
        f"{100 * (place['place_x'] - dx):+.2f}, {100 * (place['place_y'] - dy):+.2f} | "
        f"{yaw_text} | {math.degrees(se[largest_se]):.3f} ({largest_se}) | "
        f"{len(session.points)} | {simulated:.0f} + {seconds - simulated:.0f}{ratio} |"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=list(ROBOTS))
    parser.add_argument("--frames", type=int, default=FIELD_FRAMES)
    parser.add_argument(
        "--lean",
        type=float,
        nargs=2,
        default=FIELD_LEAN_DEG,
        metavar=("BOW", "SIDE"),
        help="the lean protocol [deg] (default the field's); --no-lean: standing",
    )
    parser.add_argument("--no-lean", action="store_true")
    parser.add_argument("--seeds", nargs="+", type=int, default=[1, 2])
    parser.add_argument("--render", action="store_true")
    parser.add_argument("--all-true", action="store_true", help="G1: all five offsets true")
    parser.add_argument(
        "--hold",
        nargs="+",
        default=(),
        help="offsets held at the truth (e.g. neck_yaw, as "
        "from a carpet calibration): not estimated, not in the errors",
    )
    args = parser.parse_args()
    for name in args.robots:
        if not Path(ROBOTS[name][0]).is_file():
            print(f"skipping {name}: {ROBOTS[name][0]} not found", file=sys.stderr)
    robots = [n for n in args.robots if Path(ROBOTS[n][0]).is_file()]
    print(
        "| robot | session | seed | left out | worst offset error [deg] | worst but neck_yaw "
        "[deg] | place x, y error [cm] | place yaw error [deg] | largest s.e. [deg] | "
        "line points | seconds (simulate + calibrate)"
        + (" | held-out RMS / truth's |" if args.all_true else " |")
    )
    print("|" + "---|" * (11 + args.all_true))
    for name in robots:
        for seed in args.seeds:
            print(
                one(
                    name,
                    args.frames,
                    seed,
                    args.render,
                    args.all_true,
                    tuple(args.hold),
                    None if args.no_lean else tuple(args.lean),
                ),  # fmt: skip
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
