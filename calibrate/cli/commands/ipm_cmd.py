"""``ipmcal ipm``: map every detection of a dataset to the ground (with or without offsets)."""

from __future__ import annotations

import argparse
import io
import logging
import time
from pathlib import Path

from calibrate.cli.options import add_json_argument, offsets_json, print_json

HELP = (
    "map each detection of a dataset to the ground: frame,marker_id,u,v,x,y,valid "
    "(,camera with several cameras)"
)

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", help="dataset directory")
    parser.add_argument(
        "--offsets",
        default=None,
        help="offsets.yaml or calibration.yaml (default: none); a calibration.yaml's refined "
        "intrinsics replace the dataset's",
    )
    parser.add_argument("--out", required=True, help="CSV file to write")
    parser.add_argument("--height", type=float, default=0.0, help="plane height [m] (default 0)")
    parser.add_argument("--robot", default=None, help="override the dataset's robot")
    parser.add_argument("--config", default=None, help="override the dataset's robot config")
    add_json_argument(
        parser, "the file written, the counts, the offsets [deg, m] and the refined cameras"
    )


def ground_table(  # noqa: ANN201
    dataset, offsets: dict[str, float], height: float = 0.0, robot=None, config=None,  # noqa: ANN001
    time_offset: float = 0.0,
):  # fmt: skip
    """(points (N, 3), valid (N,)) of every detection with ``offsets`` [rad, m], the joints
    of a joint stream taken at ``stamp + time_offset`` [s]."""
    import numpy as np

    from calibrate.session.binding import bind, robot_for_dataset
    from ipm.ground import pixels_to_ground

    model = robot_for_dataset(dataset, list(offsets), robot, config)
    bound = bind(dataset, model, time_offset if dataset.joint_stream is not None else 0.0)
    poses = bound.poses(np.array([offsets[name] for name in model.offsets]))
    models = bound.camera_models
    if len(models) == 1:
        return pixels_to_ground(
            dataset.camera,
            poses.R_world_camera,
            poses.t_world_camera,
            dataset.detections.pixels,
            bound.detection_frames,
            height,
        )
    # several cameras: each detection through its own camera's intrinsics
    cameras = bound.camera_index[bound.detection_frames]
    points = np.full((len(cameras), 3), np.nan)
    valid = np.zeros(len(cameras), dtype=bool)
    for c in np.unique(cameras):
        mask = cameras == c
        points[mask], valid[mask] = pixels_to_ground(
            models[c],
            poses.R_world_camera,
            poses.t_world_camera,
            dataset.detections.pixels[mask],
            bound.detection_frames[mask],
            height,
        )
    return points, valid


def _time_offset(path: str) -> float:
    """``time_offset_s`` [s] of an offsets file (a calibration.yaml), 0 when it has none."""
    import math

    from robot_description.exceptions import OffsetError
    from robot_description.plumbing.safe_yaml import read_yaml

    value = read_yaml(Path(path), OffsetError).get("time_offset_s", 0.0) or 0.0
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise OffsetError(f"{path}: time_offset_s must be a number [s], got {value!r}")
    return float(value)


def _refined(dataset, path: str | None):  # noqa: ANN001, ANN202
    """``dataset`` with the refined intrinsics of calibration.yaml ``path`` (if any), and
    the names of its cameras that got them."""
    from calibrate.results import dataset_with_intrinsics
    from ipm.refined_intrinsics import read_refined_intrinsics

    if path is None:
        return dataset, ()
    return dataset_with_intrinsics(dataset, read_refined_intrinsics(path), path)


def dataset_inputs(dataset, *others: str | None) -> list[Path]:  # noqa: ANN001
    """The files a command reads: the dataset's own (images too) and ``others``."""
    files = [Path(p) for p in others if p]
    if dataset.root is not None:
        root = Path(dataset.root)
        files += [root / name for name in ("dataset.yaml", "frames.csv", "detections.csv")]
        files += [root / "imu.csv", root / "joints.csv", root / "carpet.yaml", root / "truth.yaml"]
        for reference in (dataset.robot_urdf, dataset.robot_config):
            if reference:
                files.append(dataset.resolve(reference))
        files += [dataset.resolve(name) for name in (dataset.images or {}).values()]
    return files


def run(args: argparse.Namespace) -> int:
    from calibrate.session.reader import load_dataset
    from robot_description.offsets import read_offsets
    from robot_description.plumbing.files import atomic_write_text, refuse_inputs

    start = time.perf_counter()
    dataset = load_dataset(args.dataset)
    refuse_inputs(args.out, dataset_inputs(dataset, args.offsets, args.robot, args.config))
    log.info(
        "dataset %s: %d frames, %d detections",
        args.dataset, len(dataset.frames), len(dataset.detections),
    )  # fmt: skip
    offsets = read_offsets(args.offsets) if args.offsets else {}
    log.info("offsets: %s", ", ".join(offsets) or "none")
    # a calibration.yaml also holds the camera's time offset (calibrate/solve/latency.py)
    time_offset = _time_offset(args.offsets) if args.offsets else 0.0
    dataset, refined = _refined(dataset, args.offsets)
    intrinsics = f"intrinsics: the refined ones of {args.offsets} ({', '.join(refined)})"
    if not refined:
        log.info("intrinsics: the dataset's")
    elif args.json:  # the JSON names them; the line goes to the log
        log.info("%s", intrinsics)
    points, valid = ground_table(
        dataset, offsets, args.height, args.robot, args.config, time_offset
    )
    d = dataset.detections
    buffer = io.StringIO()
    # several cameras: a last column names each detection's camera
    several = dataset.cameras is not None and len(dataset.cameras) > 1
    buffer.write("frame,marker_id,u,v,x,y,valid" + (",camera\n" if several else "\n"))
    names = dataset.detection_cameras().tolist() if several else [None] * len(d)
    for frame, marker, (u, v), (x, y), ok, name in zip(
        d.frame_ids.tolist(),
        d.marker_ids.tolist(),
        d.pixels.tolist(),
        points[:, :2].tolist(),
        valid.tolist(),
        names,
        strict=True,
    ):
        tail = "" if name is None else f",{name}"
        buffer.write(f"{frame},{marker},{u!r},{v!r},{x!r},{y!r},{int(ok)}{tail}\n")
    atomic_write_text(args.out, buffer.getvalue())
    log.info("wrote %s (%.1f s)", args.out, time.perf_counter() - start)
    if args.json:
        print_json(
            {
                "csv": str(args.out),
                "detections": len(valid),
                "on_ground": int(valid.sum()),
                "height_m": args.height,
                **offsets_json(offsets),
                "time_offset_s": time_offset if dataset.joint_stream is not None else 0.0,
                # the cameras whose refined intrinsics were used (absent: none)
                **({"refined_intrinsics": list(refined)} if refined else {}),
            }
        )
        return 0
    print(f"wrote {args.out}: {len(valid)} detections, {int(valid.sum())} on the ground")
    if refined:
        print(intrinsics)
    return 0
