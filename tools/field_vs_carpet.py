"""Field (white lines) against carpet (markers) calibration, side by side, per robot.

For each robot (the bundled kidsize, OP3 and Wolfgang from ../shared/urdf with
examples/robots/*.yaml) and seed, with the paper's truth and default settings:

- **carpet**: a rendered carpet session (``--frames``), ArUco detection, the
  default estimator (:func:`calibrate.pipeline.calibrate_dataset`);
- **field (default)**: a rendered field session of the same robot and truth,
  as ``ipmcal simulate --target field --render`` makes it by default: the lean
  protocol (the torso bows 0..45 deg and leans +-10 deg at the hips while the
  neck sweeps, :data:`calibrate.targets.field.simulate.FIELD_LEAN_DEG`), 600 frames
  (``--field-frames``), on the kidsize field's penalty mark with a random
  placement error (+-4 cm, +-4 cm, +-3 deg); line detection; the default field
  calibration (:func:`calibrate.targets.field.run.calibrate_field`, ``placement='auto'``:
  place_yaw estimated where the data tells it from the yaw offset);
- **field, standing (no lean)**: the same robot, truth and placement error
  standing still (``--lean 0``), projected line points (``--still-frames``;
  no rendering, to keep the run affordable): the degeneracy the lean removes
  (place_yaw not estimated, its error in neck_yaw, the NOTE).

Reported: the worst offset error [deg] (and which), the placement errors
[cm, deg] and the held-out RMS ratio: the RMS ground error of a separate
projected carpet session (same robot and truth, another seed, 600 frames) at
the found offsets over that at the true offsets (1.00: as good as the truth).

``--yaw-sweep``: instead, the default field calibration of projected kidsize
sessions of a robot *standing still* (no lean) with a placement error of
(2, -2) cm and 0 / 1 / 3 deg of yaw: what the placement's yaw error does to
each offset when it goes into neck_yaw (the degeneracy the lean removes).

``--fields``: the kidsize robot on each bundled field and placement (projected
sessions with the lean protocol, the default field calibration).

``--leans 0 30,10 45,10``: the kidsize robot's projected sessions with each
lean (bow, side [deg]; 0: standing still), ``--estimate-placement xyz``:
the standard errors of neck_yaw and place_yaw, the worst offset error and
the warnings: what the lean buys.

Usage: python tools/field_vs_carpet.py [--frames 300] [--field-frames 600] [--still-frames 300]
           [--seeds 1 2] [--robots kidsize op3 wolfgang]
       python tools/field_vs_carpet.py --yaw-sweep [--frames 300] [--seeds 8]
       python tools/field_vs_carpet.py --fields [--frames 200] [--seeds 4] [--max-range 5]
       python tools/field_vs_carpet.py --leans 0 30,10 45,10 [--frames 600] [--seeds 4 6]
Paste the markdown into docs/field.md.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from benchlib import ROBOT_FILES  # noqa: E402

from calibrate.pipeline import calibrate_dataset  # noqa: E402
from calibrate.session.binding import bind  # noqa: E402
from calibrate.simulation.settings import SimulationSettings  # noqa: E402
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

ROBOTS = {k: ROBOT_FILES[k] for k in ("kidsize", "op3", "wolfgang")}


def held_out_ratio(
    robot: RobotModel, truth: dict[str, float], offsets: dict[str, float], seed: int
):
    """RMS ground error of a separate projected carpet session at ``offsets`` / at the truth."""
    urdf, config = ROBOTS_REF[robot]
    sim = simulate(
        robot, truth, SimulationSettings(n_frames=600, seed=1000 + seed),
        robot_reference=str(urdf), robot_config_reference=None if config is None else str(config),
    )  # fmt: skip
    problem = CalibrationProblem(bind(sim.dataset, robot), rule=OutlierRule(passes=0))
    x_true = np.array([truth[n] for n in problem.offsets])
    x = np.array([offsets[n] for n in problem.offsets])
    return problem.statistics(x)["rms_m"] / problem.statistics(x_true)["rms_m"]


ROBOTS_REF: dict[RobotModel, tuple] = {}


def worst(
    found: dict[str, float], truth: dict[str, float], skip: str | None = None
) -> tuple[float, str]:
    """The largest |error| [deg] over the offsets (but ``skip``) and its name."""
    errors = {n: abs(math.degrees(found[n] - truth[n])) for n in truth if n != skip}
    name = max(errors, key=errors.get)
    return errors[name], name


def yaw_sweep(field, frames: int, seeds: list[int]) -> int:  # noqa: ANN001
    """Offset errors of the default field calibration against the placement's yaw error."""
    robot = RobotModel.load("kidsize")
    truth = paper_truth(robot.offsets)
    print(f"`python tools/field_vs_carpet.py --yaw-sweep --frames {frames} --seeds "
          f"{' '.join(map(str, seeds))}`\n")  # fmt: skip
    print(
        "| seed | placement yaw error [deg] | " + " | ".join(robot.offsets) + " | place x, y [cm] |"
    )
    print("|---|---|" + "---|" * (len(robot.offsets) + 1))
    for seed in seeds:
        for yaw in (0.0, 1.0, 3.0):
            sim = simulate_field(
                robot, truth, field, SimulationSettings(n_frames=frames, seed=seed),
                FieldSimulationOptions(placement_error=(0.02, -0.02, math.radians(yaw))),
            )  # fmt: skip
            run = calibrate_field(FieldSession(sim.dataset, field, sim.points))
            errors = " | ".join(
                f"{math.degrees(run.offsets[n] - truth[n]):+.3f}" for n in robot.offsets
            )
            place = (
                f"{100 * (run.values['place_x'] - 0.02):+.2f}, "
                f"{100 * (run.values['place_y'] + 0.02):+.2f}"
            )
            print(f"| {seed} | {yaw:g} | {errors} | {place} |")
            sys.stdout.flush()
    return 0


def fields(frames: int, seeds: list[int], max_range: float | None = None) -> int:
    """The kidsize robot on every bundled field and placement (projected sessions)."""
    from calibrate.targets.field.model import BUNDLED_FIELDS
    from calibrate.targets.field.placement import PLACEMENTS

    robot = RobotModel.load("kidsize")
    truth = paper_truth(robot.offsets)
    extra = "" if max_range is None else f" --max-range {max_range:g}"
    print(f"`python tools/field_vs_carpet.py --fields --frames {frames} --seeds "
          f"{' '.join(map(str, seeds))}{extra}`\n")  # fmt: skip
    print(
        "| field | placement | seed | worst offset error [deg] | place x, y [cm] | place yaw [deg] "
        "| notes |"
    )
    print("|---|---|---|---|---|---|---|")
    for name in BUNDLED_FIELDS:
        field = load_field(name)
        for placement in PLACEMENTS:
            for seed in seeds:
                settings = SimulationSettings(
                    n_frames=frames, seed=seed, lean_sweep_deg=FIELD_LEAN_DEG
                )
                sim = simulate_field(
                    robot, truth, field, settings, FieldSimulationOptions(placement=placement)
                )
                run = calibrate_field(FieldSession(sim.dataset, field, sim.points))
                error, which = worst(run.offsets, truth)
                dx, dy, dyaw = sim.placement_error
                print(
                    f"| {name} | {placement} | {seed} | {error:.3f} ({which}) | "
                    f"{100 * (run.values['place_x'] - dx):+.2f}, "
                    f"{100 * (run.values['place_y'] - dy):+.2f} | "
                    + (
                        f"{math.degrees(run.values['place_yaw'] - dyaw):+.3f} |"
                        if "place_yaw" in run.values
                        else "not estimated |"
                    )
                    + f" {'; '.join(n[:40] for n in run.notes) or '-'} |"
                )
                sys.stdout.flush()
    return 0


def leans(field, frames: int, seeds: list[int], settings_text: list[str]) -> int:  # noqa: ANN001
    """Standard errors of neck_yaw and place_yaw (both estimated) against the lean."""
    robot = RobotModel.load("kidsize")
    truth = paper_truth(robot.offsets)
    print(f"`python tools/field_vs_carpet.py --leans {' '.join(settings_text)} --frames {frames} "
          f"--seeds {' '.join(map(str, seeds))}`\n")  # fmt: skip
    print("| lean (bow, side) [deg] | seed | s.e. neck_yaw [deg] | s.e. place_yaw [deg] "
          "| neck_yaw error [deg] | place_yaw error [deg] | worst offset error [deg] | warnings |")
    print("|---|---|---|---|---|---|---|---|")
    for text in settings_text:
        lean = None if text == "0" else tuple(float(v) for v in text.split(","))
        for seed in seeds:
            settings = SimulationSettings(n_frames=frames, seed=seed, lean_sweep_deg=lean)
            sim = simulate_field(robot, truth, field, settings)
            run = calibrate_field(FieldSession(sim.dataset, field, sim.points), FieldSettings(placement="xyz"))
            se = run.standard_errors
            error, which = worst(run.offsets, truth)
            yaw_error = math.degrees(run.values["place_yaw"] - sim.placement_error[2])
            warnings = "; ".join(w.message[:70] for w in run.uncertainty.warnings) or "-"
            print(f"| {text} | {seed} | {math.degrees(se['neck_yaw']):.3f} "
                  f"| {math.degrees(se['place_yaw']):.3f} "
                  f"| {math.degrees(run.offsets['neck_yaw'] - truth['neck_yaw']):+.3f} "
                  f"| {yaw_error:+.3f} | {error:.3f} ({which}) | {warnings} |")  # fmt: skip
            sys.stdout.flush()
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=300, help="carpet session frames")
    parser.add_argument("--field-frames", type=int, default=FIELD_FRAMES)
    parser.add_argument("--still-frames", type=int, default=300)
    parser.add_argument(
        "--methods",
        nargs="+",
        default=["carpet", "default", "standing"],
        choices=["carpet", "default", "standing"],
        help="the rows to measure (default all three)",
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=list(ROBOTS))
    parser.add_argument("--yaw-sweep", action="store_true")
    parser.add_argument("--fields", action="store_true")
    parser.add_argument("--leans", nargs="+", default=None, metavar="BOW,SIDE")
    parser.add_argument(
        "--max-range",
        type=float,
        default=None,
        metavar="M",
        help="projected sessions: line points up to M metres from the camera (default 5)",
    )
    args = parser.parse_args()
    if args.max_range is not None:
        import calibrate.targets.field.simulate as field_simulate

        field_simulate.MAX_RANGE_M = args.max_range
    field = load_field("kidsize")
    if args.yaw_sweep:
        return yaw_sweep(field, args.frames, args.seeds)
    if args.fields:
        return fields(args.frames, args.seeds, args.max_range)
    if args.leans:
        return leans(field, args.frames, args.seeds, args.leans)
    methods = "" if len(args.methods) == 3 else f" --methods {' '.join(args.methods)}"
    print(f"`python tools/field_vs_carpet.py --frames {args.frames} --field-frames "
          f"{args.field_frames} --still-frames {args.still_frames}{methods} --seeds "
          f"{' '.join(map(str, args.seeds))} --robots {' '.join(args.robots)}`\n")  # fmt: skip
    print("| robot | seed | method | worst offset error [deg] | worst but the yaw offset [deg] "
          "| place x, y [cm] | place yaw [deg] | held-out RMS / truth's "
          "| line points or detections | seconds | warnings, notes |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name in args.robots:
        urdf, config = ROBOTS[name]
        if name != "kidsize" and not Path(urdf).is_file():
            print(f"| {name} | - | skipped: {urdf} not found | | | | | | | | |")
            continue
        robot = RobotModel.load(urdf, config)
        ROBOTS_REF[robot] = (urdf, config)
        truth = paper_truth(robot.offsets)
        ref = dict(
            robot_reference=str(urdf),
            robot_config_reference=None if config is None else str(config),
        )
        yaw_name = next((n for n in robot.offsets if n.endswith("_yaw")), None)
        for seed in args.seeds:
            begin = time.perf_counter()
            if "carpet" in args.methods:
                carpet_sim = simulate(
                    robot,
                    truth,
                    SimulationSettings(n_frames=args.frames, render=True, seed=seed),
                    **ref,
                )
                carpet = calibrate_dataset(carpet_sim.dataset)
                found = carpet.result.offsets
                error, which = worst(found, truth)
                other, other_name = worst(found, truth, yaw_name)
                ratio = held_out_ratio(robot, truth, found, seed)
                print(f"| {name} | {seed} | carpet | {error:.3f} ({which}) | {other:.3f} ({other_name}) "
                      f"| - | - | {ratio:.3f} | "
                      f"{len(carpet_sim.dataset.detections)} | {time.perf_counter() - begin:.0f} | - |")  # fmt: skip
                sys.stdout.flush()
            sessions = [
                ("field (default)", SimulationSettings(
                    n_frames=args.field_frames, render=True, seed=seed,
                    lean_sweep_deg=FIELD_LEAN_DEG,
                )),
                ("field, standing (no lean), projected", SimulationSettings(
                    n_frames=args.still_frames, seed=seed,
                )),
            ]  # fmt: skip
            wanted = [m in args.methods for m in ("default", "standing")]
            sessions = [row for row, keep in zip(sessions, wanted, strict=True) if keep]
            for label, settings in sessions:
                begin = time.perf_counter()
                sim = simulate_field(
                    robot, truth, field, settings, FieldSimulationOptions(**ref)
                )
                session = FieldSession(sim.dataset, field, sim.points)
                dx, dy, dyaw = sim.placement_error
                run = calibrate_field(session)
                error, which = worst(run.offsets, truth)
                other, other_name = worst(run.offsets, truth, yaw_name)
                place = (
                    f"{100 * (run.values.get('place_x', 0) - dx):+.2f}, "
                    f"{100 * (run.values.get('place_y', 0) - dy):+.2f}"
                )
                yaw = (
                    f"{math.degrees(run.values['place_yaw'] - dyaw):+.3f}"
                    if "place_yaw" in run.values
                    else f"not estimated (true error {math.degrees(dyaw):+.2f})"
                )
                flags = [w.message.split(":")[0] for w in run.uncertainty.warnings]
                flags += ["off the lines" for n in run.notes if n.startswith("WARNING")]
                flags += ["NOTE place_yaw" for n in run.notes if n.startswith("place_yaw not")]
                ratio = held_out_ratio(robot, truth, run.offsets, seed)
                print(f"| {name} | {seed} | {label} | {error:.3f} ({which}) "
                      f"| {other:.3f} ({other_name}) | {place} | {yaw} | "
                      f"{ratio:.3f} | {len(session.points)} | "
                      f"{time.perf_counter() - begin:.0f} | {'; '.join(flags) or '-'} |")  # fmt: skip
                sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
