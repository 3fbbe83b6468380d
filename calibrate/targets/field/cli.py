"""The field branch of ``ipmcal simulate``, ``detect``, ``calibrate`` and ``demo``
(a ``target: field`` dataset, calibrate/targets/field/)."""

from __future__ import annotations

import argparse
import functools
import logging
import math
import sys
import time
from pathlib import Path

from calibrate.cli.options import degrees, print_json
from calibrate.exceptions import CalibrationError, ImplausibleResultError

log = logging.getLogger(__name__)

#: What a field calibration writes into ``--out`` (replaced all at once).
FIELD_OUTPUTS = ("calibration.yaml", "calibrated.urdf", "report.md", "figures")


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


def simulate(
    args: argparse.Namespace, robot, truth: dict[str, float], settings, trajectory=None,
    cameras=None,
) -> int:  # noqa: ANN001
    """``ipmcal simulate --target field``: write a field dataset and its truth (``cameras``:
    name -> intrinsics of the cameras that record, a version-2 dataset; None: one camera)."""
    from calibrate.targets.field.model import load_field
    from calibrate.targets.field.simulate import simulate_field, write_field_simulation

    if settings.false_positive_rate > 0:
        raise CalibrationError(
            "--false-frac: false marker detections are a carpet session's; a rendered field "
            "session has its own distractors (--target field --render)"
        )
    start = time.perf_counter()
    field = load_field(args.field)
    simulation = simulate_field(
        robot,
        truth,
        field,
        settings,
        placement=args.placement,
        placement_error=placement_error(args.placement_error),
        robot_reference=str(args.robot),
        robot_config_reference=args.config,
        trajectory=trajectory,
        cameras=cameras,
    )
    write_field_simulation(simulation, args.out)
    log.info("wrote %s (%.1f s)", args.out, time.perf_counter() - start)
    dx, dy, dyaw = simulation.placement_error
    if args.json:
        print_json(
            {
                "dataset": str(args.out),
                "target": "field",
                "field": field.name,
                "frames": settings.n_frames,
                "rendered": bool(settings.render),
                "line_points": len(simulation.points),
                "placement": args.placement,
                "lean_deg": None
                if settings.lean_sweep_deg is None
                else list(settings.lean_sweep_deg),
                "placement_error": {
                    "place_x": dx,
                    "place_y": dy,
                    "place_yaw_deg": math.degrees(dyaw),
                },
                "truth_deg": degrees(simulation.truth),
            }
        )
        return 0
    print(
        f"wrote {args.out}: field {field.name}, {settings.n_frames} frames, "
        f"{len(simulation.points)} line points; "
        + (
            "standing still (no lean: the yaw offset and place_yaw cannot be told apart); "
            if settings.lean_sweep_deg is None
            else f"bowing 0..{settings.lean_sweep_deg[0]:g} deg and leaning "
            f"+-{settings.lean_sweep_deg[1]:g} deg; "
        )
        + f"robot at {args.placement} off by "
        f"{100 * dx:+.1f} cm, {100 * dy:+.1f} cm, {math.degrees(dyaw):+.2f} deg; truth: "
        + ", ".join(f"{k} {math.degrees(v):+.3f} deg" for k, v in simulation.truth.items())
    )
    return 0


def detect(args: argparse.Namespace) -> int:
    """``ipmcal detect`` on a field dataset: line_points.csv."""
    from calibrate.targets.field.detect import detect_field_dataset
    from calibrate.targets.field.session import LINE_POINTS_FILE

    _, report = detect_field_dataset(args.dataset)
    out = Path(args.dataset) / LINE_POINTS_FILE
    if args.json:
        print_json({"line_points_file": str(out), **report.to_mapping()})
        return 0
    print(report.summary())
    print(f"wrote {out}")
    return 0


def truth_of(
    root: Path | None,
) -> tuple[dict[str, float] | None, tuple[float, float, float] | None]:
    """A simulated field dataset's truth.yaml: offsets [rad] and the placement error."""
    from robot_description.offsets import OffsetError, read_offsets
    from robot_description.plumbing.errors import IpmcalError
    from robot_description.plumbing.safe_yaml import read_yaml

    if root is None or not (Path(root) / "truth.yaml").is_file():
        return None, None
    path = Path(root) / "truth.yaml"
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
        log.warning("ignoring %s: %s", path, problem)
        return None, None


def calibrate(args: argparse.Namespace) -> int:
    """``ipmcal calibrate`` on a field dataset."""
    from calibrate.cli.commands.calibrate_cmd import check_out, fixed_offsets
    from calibrate.targets.field.report import write_field_report
    from calibrate.targets.field.run import calibrate_field, summary_table, write_field_results
    from calibrate.targets.field.session import load_field_session
    from robot_description.offsets import read_offsets
    from robot_description.plumbing.files import output_folder

    carpet_only = [
        name
        for name, bad in (
            ("--paper", args.paper),
            ("--residual image", args.residual != "ground"),
            (f"--method {args.method}", args.method not in (None, "lm")),
            ("--f-scale", args.f_scale is not None),
            ("--outlier-passes", args.outlier_passes is not None),
            ("--outlier-sigmas", args.outlier_sigmas is not None),
            ("--global-start/--no-global-start", args.global_start is not None),
            ("--refine/--no-refine", args.refine is not None),
        )
        if bad
    ]
    if carpet_only:
        raise CalibrationError(
            f"{args.dataset}: a field dataset (target: field) is calibrated by the field's staged "
            f"LM; {', '.join(carpet_only)} apply to carpet datasets only"
        )
    start = time.perf_counter()
    session = load_field_session(args.dataset)
    check_out(args.out, session.dataset, args.robot, args.config)
    fixed = read_offsets(args.fix_offsets) if args.fix_offsets else None
    if fixed is not None:  # only the offsets the robot has (a calibration.yaml has them all)
        fixed = {k: v for k, v in fixed.items() if not args.fix_only or k in args.fix_only}
    held = fixed_offsets(args.fix, args.fix_from)  # camera-only mode, as for the carpet
    if held:
        fixed = {**(fixed or {}), **held}
    run_ = calibrate_field(
        session,
        offsets=args.offsets,
        robot=args.robot,
        config=args.config,
        placement=args.estimate_placement,
        fixed=fixed,
        loss=args.loss,
        plausibility_limit_deg=args.plausibility_deg,
        time_offset=0.0 if args.time_offset is None else args.time_offset,
    )
    dataset_path = str(Path(args.dataset).resolve())
    truth, place_truth = truth_of(session.dataset.root)
    out = Path(args.out)
    implausible: ImplausibleResultError | None = None
    with output_folder(out, FIELD_OUTPUTS) as folder:
        try:
            written = write_field_results(
                run_,
                folder,
                dataset_path=dataset_path,
                accept_implausible=args.accept_implausible,
                shown_dir=out,
            )
        except ImplausibleResultError as error:
            implausible, written = error, {}
        if args.report:
            written["report"] = write_field_report(
                run_, folder, truth=truth, placement_truth=place_truth, source=dataset_path
            )
    paths = {key: out / path.relative_to(folder) for key, path in written.items()}
    log.info("field calibration in %.1f s", time.perf_counter() - start)
    if args.json:
        print_json(run_.to_mapping(dataset_path))
    else:
        print(summary_table(run_, truth, place_truth))
        print(f"\nwrote {', '.join(str(p) for p in paths.values())}")
    if implausible is not None:
        raise implausible
    if getattr(args, "strict", False) and not run_.selfcheck.passed:  # as the carpet's
        print(f"ipmcal calibrate: error: {run_.selfcheck.message} (--strict)", file=sys.stderr)
        return 2
    return 0


def demo(args: argparse.Namespace) -> int:
    """``ipmcal demo --field``: simulate, render, detect the lines, calibrate, export, report."""
    from calibrate.simulation.simulate import SimulationSettings, paper_truth
    from calibrate.targets.field.detect import detect_field_dataset
    from calibrate.targets.field.model import load_field
    from calibrate.targets.field.report import write_field_report
    from calibrate.targets.field.run import calibrate_field, summary_table, write_field_results
    from calibrate.targets.field.session import load_field_session
    from calibrate.targets.field.simulate import (
        FIELD_FRAMES,
        FIELD_LEAN_DEG,
        simulate_field,
        write_field_simulation,
    )
    from robot_description.model import RobotModel
    from robot_description.plumbing.files import output_folder

    say = functools.partial(print, file=sys.stderr if args.json else sys.stdout)
    start = time.perf_counter()
    out = Path(args.out)
    robot = RobotModel.load("kidsize")
    truth = paper_truth(robot.offsets)
    field = load_field("kidsize")
    frames = args.frames or (1200 if args.fast else FIELD_FRAMES)
    # the lean protocol: the torso bows and leans while the neck sweeps (docs/field.md)
    settings = SimulationSettings(
        n_frames=frames, render=False, seed=args.seed, lean_sweep_deg=FIELD_LEAN_DEG
    )
    say(
        f"[1/4] simulating {frames} frames of the kidsize robot on the penalty mark of the "
        f"kidsize field, bowing 0..{FIELD_LEAN_DEG[0]:g} deg and leaning +-{FIELD_LEAN_DEG[1]:g} "
        f"deg while the neck sweeps{'' if args.fast else ', rendering each image'}"
    )
    simulation = simulate_field(robot, truth, field, settings)
    if not args.fast:  # render here, detect below from the written images (the real path)
        import numpy as np

        from calibrate.targets.field.render import render_session

        rng = np.random.default_rng(args.seed)
        images = render_session(field, simulation.dataset.camera, simulation.true_poses, rng)
        from calibrate.targets.field.session import LinePoints

        simulation = type(simulation)(
            **{**simulation.__dict__, "images": images, "points": LinePoints.empty()}
        )
    dataset_dir = write_field_simulation(simulation, out / "dataset")
    if args.fast:
        say(f"      {len(simulation.points)} projected line points -> {dataset_dir}")
        say("[2/4] no images (--fast): the projected points are the line points")
    else:
        say("[2/4] detecting the white lines in the images")
        _, report = detect_field_dataset(dataset_dir)
        say(f"      {report.points} line points in {report.frames_with_points} frames")
    say("[3/4] staged Levenberg-Marquardt on the distance to the nearest field line")
    session = load_field_session(dataset_dir)
    run_ = calibrate_field(session)
    source = str(Path(dataset_dir).resolve())
    calibration = out / "calibration"
    with output_folder(calibration, FIELD_OUTPUTS) as folder:
        written = write_field_results(run_, folder, dataset_path=source, shown_dir=calibration)
        written["report"] = write_field_report(
            run_, folder, truth=truth, placement_truth=simulation.placement_error, source=source
        )
    paths = {key: calibration / path.relative_to(folder) for key, path in written.items()}
    seconds = time.perf_counter() - start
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
    say("[4/4] results\n")
    say(summary_table(run_, truth, simulation.placement_error))
    say(f"\nwrote {', '.join(str(p) for p in paths.values())} ({seconds:.1f} s in all)")
    return 0
